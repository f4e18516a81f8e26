"""Message transports over real libraries: pyserial with the serial codec, python-can with the
CAN codec. Both expose one small interface (:class:`Transport`) and raise one exception type,
:class:`TransportError`, for every failure of the link itself (port vanished, bus error), so a
driver can fault and reconnect. Configuration mistakes (unknown CAN interface, bad parameter)
raise ValueError instead, because reconnecting cannot fix them.
"""
from __future__ import annotations

import io
import os
import select
import time
from types import TracebackType
from typing import Any, Protocol

import can
from can.exceptions import error_check
from can.interfaces.slcan import slcanBus
import serial

from rotpend_ros.core.wire import (
    CAN_SEQ_BITS, CanFrame, CanFrameDecoder, CanIds, DecodeStats, encode_can, encode_serial,
    Message, SERIAL_SEQ_BITS, SerialFrameDecoder, WireConfig)


class TransportError(Exception):
    """The link failed: the port or bus could not be opened, vanished, or reported an error."""


class Transport(Protocol):
    """What a driver or a device emulator needs from a link."""

    seq_bits: int
    decode_stats: DecodeStats

    def send(self, msg: Message) -> None:
        """Send one message; raises TransportError if the link failed."""

    def poll(self, timeout_s: float) -> list[Message]:
        """Messages received, waiting up to ``timeout_s`` s for the first; [] on timeout."""

    def close(self) -> None:
        """Release the port or bus; idempotent, never raises."""

    def counters(self) -> dict[str, int]:
        """Traffic and decoder counters by name, for diagnostics."""


class _TransportBase:
    """Counters, closed-state checks and the context-manager protocol shared by transports."""

    seq_bits = 0

    def __init__(self, decode_stats: DecodeStats) -> None:
        self.decode_stats = decode_stats
        self.messages_sent = 0
        self.messages_received = 0
        self.rx_errors = 0
        self.closed = False

    def __enter__(self) -> _TransportBase:
        return self

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        self.close()

    def close(self) -> None:
        self.closed = True

    def counters(self) -> dict[str, int]:
        """Traffic and decoder counters by name, for diagnostics."""
        return {'messages_sent': self.messages_sent, 'messages_received': self.messages_received,
                'rx_errors': self.rx_errors, 'decode_errors': self.decode_stats.errors,
                **self.decode_stats.as_dict()}

    def _check_open(self) -> None:
        if self.closed:
            raise TransportError(f'{type(self).__name__} is closed')


class SerialTransport(_TransportBase):
    """Wire messages over a serial port with the serial framing of core.wire.

    Parameters
    ----------
    port : str
        Device path (/dev/ttyUSB0, a pty) or pyserial URL (``loop://``, ``socket://host:port``).
    baudrate : int
        Line rate in baud (ignored by ptys and USB CDC devices).
    wire : WireConfig
        Channel count and counter width of the device.
    write_timeout_s : float
        Longest a send may block on a full output buffer before it fails, s.
    """

    seq_bits = SERIAL_SEQ_BITS

    def __init__(self, port: str, baudrate: int = 115200, wire: WireConfig = WireConfig(),
                 write_timeout_s: float = 0.1) -> None:
        self._decoder = SerialFrameDecoder(wire)
        super().__init__(self._decoder.stats)
        self.wire = wire
        self.port_name = port
        self.write_timeout_s = write_timeout_s
        try:
            self._port = serial.serial_for_url(port, baudrate=baudrate, timeout=0,
                                               write_timeout=write_timeout_s)
        except (serial.SerialException, OSError) as exc:
            raise TransportError(f'cannot open serial port {port!r}: {exc}') from exc
        try:
            self._fd: int | None = self._port.fileno()
        except (AttributeError, io.UnsupportedOperation):
            self._fd = None  # URL handlers such as loop:// have no descriptor to select on

    def send(self, msg: Message) -> None:
        """Send one message as a serial frame.

        Raises
        ------
        TransportError
            If the port failed or the write timed out.
        """
        self._check_open()
        frame = encode_serial(msg, self.wire)
        try:
            self._write(frame)
        except (serial.SerialException, OSError) as exc:
            raise TransportError(f'serial write to {self.port_name!r} failed: {exc}') from exc
        self.messages_sent += 1

    def send_raw(self, data: bytes) -> None:
        """Write bytes as they are (fault injection: corrupt frames, line noise).

        Raises
        ------
        TransportError
            If the port failed or the write timed out.
        """
        self._check_open()
        try:
            self._write(data)
        except (serial.SerialException, OSError) as exc:
            raise TransportError(f'serial write to {self.port_name!r} failed: {exc}') from exc

    def poll(self, timeout_s: float) -> list[Message]:
        """Messages received, waiting up to ``timeout_s`` s for the first (all those complete)."""
        self._check_open()
        deadline = time.monotonic() + timeout_s
        try:
            msgs = self._decoder.feed(self._read_available())
            while not msgs:
                remaining = deadline - time.monotonic()
                if remaining <= 0:
                    break
                msgs = self._decoder.feed(self._wait_and_read(remaining))
        except (serial.SerialException, OSError, ValueError) as exc:
            # ValueError: select on a descriptor pyserial closed after a failure.
            raise TransportError(f'serial read from {self.port_name!r} failed: {exc}') from exc
        self.messages_received += len(msgs)
        return msgs

    def close(self) -> None:
        """Close the port; a port that already vanished is closed quietly."""
        if not self.closed:
            super().close()
            try:
                self._port.close()
            except (serial.SerialException, OSError):
                pass  # the device is gone; there is nothing left to release

    def _write(self, data: bytes) -> None:
        """Write all of ``data``; fail once ``write_timeout_s`` s were spent waiting for a
        full output buffer to drain.

        pyserial's ``write`` starts its timeout before the first ``os.write`` and checks it
        after that write, even one that took every byte: a stall of this thread longer than
        the timeout (a loaded or shared host) failed a frame the port had taken, and the
        driver declared the link lost. Here only the time blocked on the port counts.
        """
        if self._fd is None:  # URL handlers (loop://, socket://) keep pyserial's write
            self._port.write(data)
            return
        pending, waited = memoryview(data), 0.0
        while pending:
            try:
                pending = pending[os.write(self._fd, pending):]  # the port is non-blocking
            except BlockingIOError:
                pass
            if not pending:
                return
            if waited >= self.write_timeout_s:
                raise serial.SerialTimeoutException('Write timeout')
            began = time.monotonic()
            select.select([], [self._fd], [], self.write_timeout_s - waited)
            waited += time.monotonic() - began

    def _read_available(self) -> bytes:
        return self._port.read(4096)

    def _wait_and_read(self, timeout_s: float) -> bytes:
        if self._fd is not None:
            ready, _, _ = select.select([self._fd], [], [], timeout_s)
            return self._read_available() if ready else b''
        # Without a descriptor, block in read(); reconfiguring these handlers is free.
        self._port.timeout = timeout_s
        try:
            first = self._port.read(1)
        finally:
            self._port.timeout = 0
        return first + self._read_available() if first else b''


class BulkReadSlcanBus(slcanBus):
    """python-can's slcan bus, reading what the port holds in one call.

    python-can 4.6's ``slcanBus._read`` takes one byte per ``read(1)`` (a select and a read
    system call per byte, 20-30 per frame) and polls the port's 1 ms timeout while idle: at
    1 kHz that was a third of driver_node's I/O thread.  This reads every waiting byte at once
    and waits on the descriptor itself; the line rule is python-can's (a line ends at CR, or
    BEL for an error), and so is its error path (``error_check``, a non-ASCII line raising
    with the UnicodeDecodeError as its cause).  Hand-written because python-can has no bulk
    reading slcan interface.
    """

    _TERMINATORS = (slcanBus._OK[0], slcanBus._ERROR[0])

    def _read(self, timeout: float | None) -> str | None:
        deadline = None if timeout is None else time.monotonic() + timeout
        port = self.serialPortOrig
        with error_check('Could not read from serial device'):
            while True:
                line = self._take_line()
                if line is not None:
                    return line
                remaining = None if deadline is None else deadline - time.monotonic()
                # read at least once, so a zero timeout takes what is already waiting
                chunk = self._wait_and_read(port, None if remaining is None
                                            else max(0.0, remaining))
                if chunk:
                    self._buffer.extend(chunk)
                elif remaining is not None and remaining <= 0:
                    return None

    def _take_line(self) -> str | None:
        buffer = self._buffer
        ends = [i for i in (buffer.find(t) for t in self._TERMINATORS) if i >= 0]
        if not ends:
            return None
        end = min(ends) + 1
        line = bytes(buffer[:end])
        del buffer[:end]
        return line.decode()

    @staticmethod
    def _wait_and_read(port: Any, timeout_s: float | None) -> bytes:
        waiting = port.in_waiting
        if not waiting:
            try:
                fd = port.fileno()
            except (AttributeError, io.UnsupportedOperation, serial.SerialException):
                fd = None
            if fd is None:
                return port.read(1)  # blocks up to the port's own timeout, as python-can does
            ready, _, _ = select.select([fd], [], [], timeout_s)
            if not ready:
                return b''
        # pyserial raises when a readable descriptor returns nothing (the port vanished)
        return port.read(max(1, port.in_waiting))


def check_can_interface(interface: str) -> None:
    """Raise ValueError naming ``interface`` unless python-can knows it.

    Raises
    ------
    ValueError
        With the list of valid interface names.
    """
    valid = sorted(can.interfaces.VALID_INTERFACES)
    if interface not in valid:
        raise ValueError(f'unknown CAN interface {interface!r}; python-can {can.__version__} '
                         f'knows: {", ".join(valid)}')


def _to_frame(msg: can.Message) -> CanFrame:
    return CanFrame(msg.arbitration_id, bytes(msg.data), extended=msg.is_extended_id,
                    remote=msg.is_remote_frame, fd=msg.is_fd, error=msg.is_error_frame)


class CanTransport(_TransportBase):
    """Wire messages over any python-can interface with the CAN encoding of core.wire.

    Parameters
    ----------
    interface : str
        python-can interface name: socketcan, slcan, pcan, kvaser, udp_multicast, virtual, ...
    channel : str or int or None
        Interface channel: can0, a serial device for slcan, a multicast group, a virtual name.
    bitrate : int or None
        Bus bit rate in bit/s, passed to the interface when given.
    ids : CanIds
        Identifiers of the protocol's frames.
    wire : WireConfig
        Channel count and counter width of the device.
    send_timeout_s : float
        Longest a send may wait for room in the transmit queue, s.
    **bus_kwargs
        Passed to ``can.Bus`` (for slcan: ``sleep_after_open=0`` skips its 2 s start-up wait).

    Raises
    ------
    ValueError
        If ``interface`` is unknown to python-can (the message names it).
    TransportError
        If the bus cannot be opened.

    Notes
    -----
    ``udp_multicast`` delivers a bus's own frames back to it (multicast loopback), so a host
    sees its own Commands among the received messages; receivers act on the types they expect.
    For ``slcan`` over a pty, the device side is another slcan bus or firmware that ignores or
    acknowledges the host's set-up lines (see core.ptybridge).
    """

    seq_bits = CAN_SEQ_BITS

    def __init__(self, interface: str, channel: str | int | None, bitrate: int | None = None,
                 ids: CanIds = CanIds(), wire: WireConfig = WireConfig(),
                 send_timeout_s: float = 0.1, **bus_kwargs: Any) -> None:
        check_can_interface(interface)
        self._decoder = CanFrameDecoder(ids, wire)
        super().__init__(self._decoder.stats)
        self.ids = ids
        self.wire = wire
        self.send_timeout_s = send_timeout_s
        self.name = f'{interface}:{channel}'
        if bitrate is not None:
            bus_kwargs['bitrate'] = bitrate
        try:
            if interface == 'slcan':
                self._bus = BulkReadSlcanBus(channel=channel, **bus_kwargs)
            else:
                self._bus = can.Bus(interface=interface, channel=channel, **bus_kwargs)
        except (can.CanError, OSError, serial.SerialException) as exc:
            raise TransportError(f'cannot open CAN bus {self.name}: {exc}') from exc

    def send(self, msg: Message) -> None:
        """Send one message as its CAN frames.

        Raises
        ------
        TransportError
            If the bus failed or its transmit queue stayed full.
        """
        self._check_open()
        for frame in encode_can(msg, self.ids, self.wire):
            self.send_frame(frame)
        self.messages_sent += 1

    def send_frame(self, frame: CanFrame) -> None:
        """Send one CAN frame as it is (fault injection: wrong DLC, unknown id).

        Raises
        ------
        TransportError
            If the bus failed or its transmit queue stayed full.
        """
        self._check_open()
        out = can.Message(arbitration_id=frame.can_id, data=frame.data,
                          is_extended_id=frame.extended)
        try:
            self._bus.send(out, timeout=self.send_timeout_s)
        except (can.CanError, OSError, serial.SerialException) as exc:
            raise TransportError(f'CAN send on {self.name} failed: {exc}') from exc

    def poll(self, timeout_s: float) -> list[Message]:
        """The next message, waiting up to ``timeout_s`` s for it; [] on timeout.

        Returns as soon as one message is complete, so frames stay in the interface's queue
        until asked for; call again with 0 to drain.
        """
        self._check_open()
        deadline = time.monotonic() + timeout_s
        while True:
            received = self._recv(deadline)
            if received is None:
                return []
            msg = self._decoder.decode(_to_frame(received))
            if msg is not None:
                self.messages_received += 1
                return [msg]

    def close(self) -> None:
        """Shut the bus down; a bus that already failed is shut down quietly."""
        if not self.closed:
            super().close()
            try:
                self._bus.shutdown()
            except (can.CanError, OSError, serial.SerialException):
                # python-can 4.6 slcan writes 'C' before closing its port, so a vanished port
                # raises there and stays open: close it here, or its descriptors leak.
                if isinstance(self._bus, slcanBus):
                    self._bus.serialPortOrig.close()

    def _recv(self, deadline: float) -> can.Message | None:
        while True:
            try:
                return self._bus.recv(timeout=max(0.0, deadline - time.monotonic()))
            except (can.CanError, OSError, serial.SerialException) as exc:
                if not self._recover_slcan_line(exc):
                    raise TransportError(f'CAN receive on {self.name} failed: {exc}') from exc
            except ValueError:
                # python-can's slcan parser raises on a malformed frame line; count it, read on.
                self.rx_errors += 1
            if time.monotonic() >= deadline:
                return None

    def _recover_slcan_line(self, exc: Exception) -> bool:
        """Survive a non-ASCII byte on an slcan line; True if recovered.

        python-can 4.6 reports it as CanOperationError and keeps the byte in its line buffer,
        so every later read would fail too; slcanBus.flush() clears that buffer.
        """
        if not (isinstance(self._bus, slcanBus) and isinstance(exc.__cause__, UnicodeDecodeError)):
            return False
        self.rx_errors += 1
        try:
            self._bus.flush()
        except can.CanError as flush_exc:
            raise TransportError(f'CAN receive on {self.name} failed: {flush_exc}') from exc
        return True
