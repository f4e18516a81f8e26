"""Open the transport a driver section describes, for either end of the link."""
from __future__ import annotations

from dataclasses import dataclass, field, replace
from typing import Any

from rotpend_ros.core.wire.params import WireParams
from rotpend_ros.core.schema import ConfigError
from rotpend_ros.core.link.transport import (
    CanTransport, check_can_interface, SerialTransport, Transport)
from rotpend_ros.core.wire import CanIds, WireConfig


@dataclass(frozen=True)
class LinkSpec:
    """Everything needed to open one end of a link.

    Parameters
    ----------
    kind : str
        'serial' or 'can'.
    port : str
        Serial device or pyserial URL.
    baud : int
        Serial line rate, baud.
    interface, channel : str
        python-can interface and channel.
    bitrate : int
        CAN bit rate, bit/s (0: not passed to the interface).
    ids : CanIds
        CAN identifiers.
    wire : WireConfig
        Channel count and counter width.
    options : dict
        Extra ``can.Bus`` arguments (slcan gets ``sleep_after_open=0`` by default).
    """

    kind: str
    port: str = ''
    baud: int = 1000000
    interface: str = 'slcan'
    channel: str = ''
    bitrate: int = 500000
    ids: CanIds = CanIds()
    wire: WireConfig = WireConfig()
    options: dict[str, Any] = field(default_factory=dict)

    @classmethod
    def from_params(cls, p: WireParams, n_channels: int) -> LinkSpec:
        """The link of a driver section (ConfigError for an unknown CAN interface)."""
        spec = cls(p.transport, p.port, p.baud, p.can_interface, p.can_channel, p.can_bitrate,
                   p.can_ids(), p.wire(n_channels))
        spec.check()
        return spec

    def with_endpoint(self, port: str | None = None, channel: str | None = None) -> LinkSpec:
        """The same link opened at another device path or channel (the other end)."""
        return replace(self, port=self.port if port is None else port,
                       channel=self.channel if channel is None else channel)

    def check(self) -> None:
        """Raise ConfigError naming the key of an unusable setting."""
        if self.kind == 'can':
            try:
                check_can_interface(self.interface)
            except ValueError as err:
                raise ConfigError(f"parameter 'driver.can_interface': {err}") from err
        elif self.kind != 'serial':
            raise ConfigError(f"parameter 'driver.transport': {self.kind!r} is not 'serial' "
                              "or 'can'")

    @property
    def name(self) -> str:
        """Human-readable endpoint."""
        return self.port if self.kind == 'serial' else f'{self.interface}:{self.channel}'

    def open(self) -> Transport:
        """Open the transport (TransportError if the port or bus cannot be opened)."""
        if self.kind == 'serial':
            return SerialTransport(self.port, self.baud, self.wire)
        options = dict(self.options)
        if self.interface == 'slcan':
            options.setdefault('sleep_after_open', 0)
        return CanTransport(self.interface, self.channel or None, self.bitrate or None,
                            self.ids, self.wire, **options)
