"""A subscription read by its own thread, with each message's publisher GID.

One commander (DESIGN.md) needs to know who sent each motor_command. rcl hands the
publisher's GID with every message (``rmw_message_info_t.publisher_gid``), but rclpy 7 (Jazzy)
passes on only the timestamps and sequence numbers, and its events executor cannot call a
callback with the message info at all. So this reader keeps its subscription out of the
executor: it waits on it with rclpy's own wait set (the GIL released while it waits) and takes
each message with ``rcl_take_serialized_message`` through ctypes, which is the one call rclpy
does not expose; no library offers it. The callback runs on the reader's thread, the moment a
message arrives (a command is sent to the device from there, as fast as from the executor).
"""
from __future__ import annotations

import ctypes
import threading
from collections.abc import Callable, Sequence
from typing import Any

from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy
from rclpy.node import Node
from rclpy.qos import QoSProfile
from rclpy.type_support import check_is_valid_msg_type

#: what a subscription's callback takes: the messages of one wake, (CDR bytes, GID) each
Batch = Callable[[list[tuple[bytes, bytes]]], None]
#: rcl_ret_t values (rcl/types.h)
_RCL_RET_OK = 0
_RCL_RET_SUBSCRIPTION_TAKE_FAILED = 401
#: rmw/types.h RMW_GID_STORAGE_SIZE in Jazzy
GID_SIZE = 16
#: the reader's wait, so stop() is prompt without a guard condition race (s)
_WAIT_NS = 100_000_000


class _Allocator(ctypes.Structure):
    """rcutils_allocator_t."""
    _fields_ = [('allocate', ctypes.c_void_p), ('deallocate', ctypes.c_void_p),
                ('reallocate', ctypes.c_void_p), ('zero_allocate', ctypes.c_void_p),
                ('state', ctypes.c_void_p)]


class _Uint8Array(ctypes.Structure):
    """rcutils_uint8_array_t (= rcl_serialized_message_t)."""
    _fields_ = [('buffer', ctypes.POINTER(ctypes.c_uint8)), ('buffer_length', ctypes.c_size_t),
                ('buffer_capacity', ctypes.c_size_t), ('allocator', _Allocator)]


class _MessageInfo(ctypes.Structure):
    """rmw_message_info_t (Jazzy); padded at the end against a later field."""
    _fields_ = [('source_timestamp', ctypes.c_int64), ('received_timestamp', ctypes.c_int64),
                ('publication_sequence_number', ctypes.c_uint64),
                ('reception_sequence_number', ctypes.c_uint64),
                ('gid_implementation', ctypes.c_char_p),
                ('gid', ctypes.c_uint8 * GID_SIZE),
                ('from_intra_process', ctypes.c_bool),
                ('_reserve', ctypes.c_uint8 * 64)]


def _libraries() -> tuple[Any, Any]:
    # rclpy has loaded both already: dlopen by soname returns the loaded copies.
    rcl, rcutils = ctypes.CDLL('librcl.so'), ctypes.CDLL('librcutils.so')
    rcl.rcl_take_serialized_message.argtypes = [ctypes.c_void_p, ctypes.POINTER(_Uint8Array),
                                                ctypes.POINTER(_MessageInfo), ctypes.c_void_p]
    rcl.rcl_take_serialized_message.restype = ctypes.c_int
    rcutils.rcutils_get_default_allocator.restype = _Allocator
    rcutils.rcutils_uint8_array_init.argtypes = [ctypes.POINTER(_Uint8Array), ctypes.c_size_t,
                                                 ctypes.POINTER(_Allocator)]
    rcutils.rcutils_uint8_array_fini.argtypes = [ctypes.POINTER(_Uint8Array)]
    return rcl, rcutils


class CommandReader:
    """Serialised messages of some topics with their publishers' GIDs, on a thread of its own.

    Parameters
    ----------
    node : rclpy.node.Node
        The node the subscriptions belong to (they show in the graph as the node's).
    topics : sequence of (msg_type, topic, qos, on_messages)
        Per subscription: the message class, the topic (relative names resolve in the node's
        namespace), its QoS, and ``on_messages(messages)`` called with every message taken at
        one wake, oldest first, as (CDR bytes, the publisher's 16-byte GID) pairs.
    """

    def __init__(self, node: Node,
                 topics: Sequence[tuple[type, str, QoSProfile, Batch]]) -> None:
        self._rcl, self._rcutils = _libraries()
        self._context = node.context
        self._subs, self._callbacks = [], []
        for msg_type, topic, qos, on_message in topics:
            check_is_valid_msg_type(msg_type)  # imports its type support
            with node.handle:
                self._subs.append(_rclpy.Subscription(node.handle, msg_type, topic,
                                                      qos.get_c_qos_profile()))
            self._callbacks.append(on_message)
        self._buffer = _Uint8Array()
        allocator = self._rcutils.rcutils_get_default_allocator()
        if self._rcutils.rcutils_uint8_array_init(ctypes.byref(self._buffer), 256,
                                                  ctypes.byref(allocator)) != _RCL_RET_OK:
            raise MemoryError('rcutils_uint8_array_init failed')
        self._info = _MessageInfo()
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name='command reader', daemon=True)
        self.taken = 0

    def start(self) -> CommandReader:
        """Start the reader thread; returns self."""
        self._thread.start()
        return self

    def stop(self) -> None:
        """Stop the thread (within one wait, 0.1 s) and destroy the subscriptions."""
        if self._stop.is_set():
            return
        self._stop.set()
        if self._thread.is_alive():
            self._thread.join(timeout=1.0)
        for sub in self._subs:
            sub.destroy_when_not_in_use()
        self._rcutils.rcutils_uint8_array_fini(ctypes.byref(self._buffer))

    def _run(self) -> None:
        with self._context.handle:
            wait_set = _rclpy.WaitSet(len(self._subs), 0, 0, 0, 0, 0, self._context.handle)
        try:
            while not self._stop.is_set() and self._context.ok():
                wait_set.clear_entities()
                for sub in self._subs:
                    wait_set.add_subscription(sub)
                wait_set.wait(_WAIT_NS)
                for index, (sub, callback) in enumerate(zip(self._subs, self._callbacks)):
                    if wait_set.is_ready('subscription', index):
                        self._take_all(sub, callback)
        except Exception:  # noqa: BLE001  (the context went down under the wait: stop quietly)
            if not self._stop.is_set() and self._context.ok():
                raise
        finally:
            wait_set.destroy_when_not_in_use()

    def _take_all(self, sub: Any, callback: Batch) -> None:
        pointer = sub.pointer
        messages = []
        while not self._stop.is_set():
            ret = self._rcl.rcl_take_serialized_message(
                pointer, ctypes.byref(self._buffer), ctypes.byref(self._info), None)
            if ret == _RCL_RET_SUBSCRIPTION_TAKE_FAILED:
                break
            if ret != _RCL_RET_OK:
                raise RuntimeError(f'rcl_take_serialized_message returned {ret}')
            self.taken += 1
            messages.append((ctypes.string_at(self._buffer.buffer, self._buffer.buffer_length),
                             bytes(self._info.gid)))
        if messages:
            callback(messages)


def publishers_by_gid(node: Node, topic: str) -> dict[bytes, str]:
    """The topic's publishers from the graph: GID -> fully qualified node name."""
    names = {}
    for info in node.get_publishers_info_by_topic(node.resolve_topic_name(topic)):
        namespace = info.node_namespace.rstrip('/')
        names[bytes(info.endpoint_gid)[:GID_SIZE]] = f'{namespace}/{info.node_name}'
    return names
