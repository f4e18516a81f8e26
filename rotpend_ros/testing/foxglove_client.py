"""A Foxglove WebSocket viewer for tests and benchmarks: connects to live_node, subscribes, and
keeps what arrives, decoded with the schemas the server advertised.

foxglove-sdk ships the server only, so the client is written here on the ``websockets``
library: JSON control messages (serverInfo, advertise, subscribe) and binary message data
(opcode 1, subscription id, log time, payload), as the protocol specifies.  It offers
``foxglove.websocket.v1`` and ``foxglove.sdk.v1`` (the same protocol under its current name:
foxglove-sdk 0.30 accepts only that one).  CDR payloads are decoded by mcap-ros2-support from
the advertised ros2msg text and protobuf payloads by protobuf from the advertised descriptor
set: nothing of the node's own encoding is reused.
"""
from __future__ import annotations

import base64
import json
import socket
import struct
import threading
import time
from collections import defaultdict
from dataclasses import dataclass
from typing import Any, Callable, Iterable

from websockets.exceptions import ConnectionClosed
from websockets.sync.client import connect
from websockets.typing import Subprotocol

SUBPROTOCOLS = (Subprotocol('foxglove.websocket.v1'), Subprotocol('foxglove.sdk.v1'))
#: binary opcode of message data (server to client)
MESSAGE_DATA = 1


@dataclass
class Received:
    """One message: receive time (monotonic, s), log time (ns) and the raw payload."""

    rx: float
    log_time: int
    payload: bytes


def _decoder(channel: dict[str, Any]) -> Callable[[bytes], Any]:
    """A decoder of the channel's payloads from its advertised schema."""
    if channel['encoding'] == 'cdr' and channel['schemaEncoding'] == 'ros2msg':
        from mcap_ros2._dynamic import generate_dynamic
        decoders = generate_dynamic(channel['schemaName'], channel['schema'])
        return decoders[channel['schemaName']]
    if channel['encoding'] == 'protobuf':
        from google.protobuf import descriptor_pb2, descriptor_pool, message_factory
        files = descriptor_pb2.FileDescriptorSet.FromString(
            base64.b64decode(channel['schema']))
        pool = descriptor_pool.DescriptorPool()
        for proto in files.file:
            pool.Add(proto)
        cls = message_factory.GetMessageClass(
            pool.FindMessageTypeByName(channel['schemaName']))
        return cls.FromString
    raise ValueError(f"channel {channel['topic']}: no decoder for {channel['encoding']} / "
                     f"{channel['schemaEncoding']}")


class FoxgloveViewer:
    """One connection; a thread reads it unless ``read`` is False (a viewer that never reads:
    once its small receive queue is full, the socket is not read any more).

    Parameters
    ----------
    url : str
        ``ws://host:port`` of the server.
    read : bool
        Read and keep messages (True), or never read after the advertisement.
    keep : iterable of str, optional
        Topics whose messages are kept (default: every subscribed one).
    """

    def __init__(self, url: str, read: bool = True, keep: Iterable[str] | None = None,
                 timeout_s: float = 10.0) -> None:
        sock = None
        if not read:  # a small receive buffer: the kernel holds little of what is not read
            host, port = url.split('//', 1)[1].rsplit(':', 1)
            sock = socket.socket(socket.AF_INET6 if host.startswith('[') else socket.AF_INET)
            sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 4096)
            sock.settimeout(timeout_s)
            sock.connect((host.strip('[]'), int(port)))
        self.ws = connect(url, sock=sock, subprotocols=SUBPROTOCOLS, compression=None,
                          proxy=None,
                          open_timeout=timeout_s, close_timeout=2.0, max_size=None,
                          ping_interval=None,
                          max_queue=16 if read else (2, 1))
        self.subprotocol = self.ws.subprotocol
        self.server_info = json.loads(self.ws.recv(timeout_s))
        self.channels: dict[int, dict[str, Any]] = {}
        self.by_topic: dict[str, dict[str, Any]] = {}
        self.subscriptions: dict[int, str] = {}
        self.messages: dict[str, list[Received]] = defaultdict(list)
        self.keep = None if keep is None else set(keep)
        self.lock = threading.Lock()
        self.error: BaseException | None = None
        self.reads = read
        self._next_id = 0
        self._decoders: dict[str, Callable[[bytes], Any]] = {}
        self._advertised = threading.Event()
        self._reader: threading.Thread | None = None
        if read:
            self._reader = threading.Thread(target=self._read, daemon=True)
            self._reader.start()
        else:
            while not self.channels:  # the advertisement, then nothing more is read
                self._handle(self.ws.recv(timeout_s))

    def _read(self) -> None:
        try:
            for frame in self.ws:
                self._handle(frame)
        except ConnectionClosed:
            pass
        except Exception as err:  # noqa: BLE001  (kept for the test to report)
            self.error = err

    def _handle(self, frame: str | bytes) -> None:
        if isinstance(frame, bytes):
            if frame[0] != MESSAGE_DATA:
                return
            sub, log_time = struct.unpack_from('<IQ', frame, 1)
            topic = self.subscriptions.get(sub)
            if topic is not None and (self.keep is None or topic in self.keep):
                with self.lock:
                    self.messages[topic].append(Received(time.monotonic(), log_time,
                                                         frame[13:]))
            return
        message = json.loads(frame)
        if message.get('op') == 'advertise':
            with self.lock:
                for channel in message['channels']:
                    self.channels[channel['id']] = channel
                    self.by_topic[channel['topic']] = channel
            self._advertised.set()

    def wait_advertised(self, topics: Iterable[str], timeout_s: float = 10.0) -> None:
        """Until every topic in ``topics`` is advertised (TimeoutError naming the missing)."""
        deadline = time.monotonic() + timeout_s
        while True:
            with self.lock:
                missing = [t for t in topics if t not in self.by_topic]
            if not missing:
                return
            if time.monotonic() > deadline:
                raise TimeoutError(f'not advertised within {timeout_s} s: {missing}')
            time.sleep(0.02)

    def subscribe(self, topics: Iterable[str]) -> list[int]:
        """Subscribe to ``topics``; returns the subscription ids."""
        topics = list(topics)
        if self._reader is not None:
            self.wait_advertised(topics)
        ids, subs = [], []
        for topic in topics:
            self._next_id += 1
            self.subscriptions[self._next_id] = topic
            subs.append({'id': self._next_id, 'channelId': self.by_topic[topic]['id']})
            ids.append(self._next_id)
        self.ws.send(json.dumps({'op': 'subscribe', 'subscriptions': subs}))
        return ids

    def unsubscribe(self, ids: Iterable[int]) -> None:
        """End subscriptions by id."""
        self.ws.send(json.dumps({'op': 'unsubscribe', 'subscriptionIds': list(ids)}))

    def received(self, topic: str) -> list[Received]:
        """A copy of what arrived on ``topic`` so far."""
        with self.lock:
            return list(self.messages.get(topic, ()))

    def decode(self, topic: str, payload: bytes) -> Any:
        """A payload of ``topic`` decoded with its advertised schema."""
        if topic not in self._decoders:
            self._decoders[topic] = _decoder(self.by_topic[topic])
        return self._decoders[topic](payload)

    def wait_for(self, predicate: Callable[['FoxgloveViewer'], Any], timeout_s: float,
                 what: str) -> Any:
        """Poll ``predicate(self)`` until truthy; TimeoutError naming ``what`` otherwise."""
        deadline = time.monotonic() + timeout_s
        while True:
            value = predicate(self)
            if value:
                return value
            if self.error is not None:
                raise RuntimeError(f'viewer failed while waiting for {what}: {self.error!r}')
            if time.monotonic() > deadline:
                raise TimeoutError(f'timed out after {timeout_s} s waiting for {what}')
            time.sleep(0.02)

    def abort(self) -> None:
        """Drop the TCP connection without a closing handshake (a viewer that crashed)."""
        sock = self.ws.socket
        sock.setsockopt(socket.SOL_SOCKET, socket.SO_LINGER, struct.pack('ii', 1, 0))  # RST
        try:
            sock.shutdown(socket.SHUT_RD)  # wakes the reader; sends nothing
        except OSError:
            pass  # already gone
        sock.close()
        if self._reader is not None:
            self._reader.join(5.0)

    def close(self) -> None:
        """Close cleanly and stop the reader (a viewer that never reads: drop the connection,
        no closing handshake can get through)."""
        if not self.reads:
            self.abort()
            return
        try:
            self.ws.close()
        except OSError:
            pass
        if self._reader is not None:
            self._reader.join(5.0)

    def __enter__(self) -> 'FoxgloveViewer':
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
