"""python-can transports built from configuration, never hard-coded.

* ``socketcan`` on ``can0`` (vehicle) or ``vcan0`` (bench): receive filters go to
  the kernel.
* ``udp_multicast``: cross-process without kernel CAN, allowed only inside a
  private network namespace (``netns.run_in_netns``); ``make_bus`` refuses it when
  this process can see any network interface besides loopback, so a bench can
  never send to a multicast group on a host's real network.
* ``virtual``: in-process, for unit tests and the single-process bench.
"""

from __future__ import annotations

import ipaddress
from dataclasses import dataclass

import can

from ..errors import ConfigError, TransportError

INTERFACES = ("socketcan", "udp_multicast", "virtual")
DEFAULT_MULTICAST_GROUP = "239.74.163.2"    # python-can's default IPv4 group


@dataclass(frozen=True)
class BusConfig:
    """``[bus]`` of the configuration file."""

    interface: str = "virtual"
    channel: str = "pals"
    bitrate: int = 1_000_000

    def __post_init__(self):
        if self.interface not in INTERFACES:
            raise ConfigError(f"bus.interface: {self.interface!r} not one of {', '.join(INTERFACES)}")
        if not 10_000 <= self.bitrate <= 1_000_000:
            raise ConfigError(f"bus.bitrate: {self.bitrate} outside [10000, 1000000] (classic CAN)")
        if self.interface == "udp_multicast":
            try:
                if not ipaddress.ip_address(self.channel).is_multicast:
                    raise ValueError
            except ValueError:
                raise ConfigError(f"bus.channel: {self.channel!r} is not a multicast group address") from None


def non_loopback_interfaces() -> list[str]:
    """Network interfaces of this process's network namespace, loopback excluded
    (/proc/net/dev is per namespace; /sys/class/net is not remounted by unshare)."""
    try:
        lines = open("/proc/net/dev").read().splitlines()[2:]
    except OSError:
        return []
    return sorted(n for n in (line.split(":")[0].strip() for line in lines) if n != "lo")


def make_bus(config: BusConfig, receive_ids=None) -> can.BusABC:
    """Open the bus; on socketcan ``receive_ids`` (frame IDs) become kernel receive
    filters. Elsewhere no filter is installed: python-can filters those in software
    inside ``recv``, and ``recv(timeout=0)`` then returns None after the first
    filtered-out frame, which would stall a loop that drains with it; the
    receive states count or ignore foreign frames instead."""
    filters = None
    if receive_ids is not None and config.interface == "socketcan":
        filters = [{"can_id": i, "can_mask": 0x7FF, "extended": False} for i in receive_ids]
    kwargs = {}
    if config.interface == "udp_multicast":
        others = non_loopback_interfaces()
        if others:
            raise TransportError(
                "udp_multicast is only allowed inside a private network namespace "
                f"(this one has {', '.join(others)}); run it under palsctl.bus.netns")
    if config.interface == "socketcan":
        kwargs["bitrate"] = config.bitrate   # informative: socketcan takes the bitrate from `ip link`
    try:
        bus = can.Bus(interface=config.interface, channel=config.channel, can_filters=filters, **kwargs)
    except (can.CanError, OSError, ImportError) as exc:
        raise TransportError(f"cannot open {config.interface} bus on {config.channel!r}: {exc}") from exc
    return bus


def vcan_available(channel: str = "vcan0") -> bool:
    """True when the kernel has the SocketCAN interface ``channel``."""
    return channel in non_loopback_interfaces()
