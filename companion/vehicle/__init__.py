"""Vehicle links, chosen by URL (see :func:`open_link`).

A pymavlink URL (``udpin:HOST:PORT``, ``udpout:``, ``tcp:``) or a serial port (``serial:DEV:BAUD``,
``serial:DEV``, a device path ``/dev/ttyACM0``: :mod:`companion.mavlink_endpoint`) opens
:class:`~companion.vehicle.mavlink.MavlinkVehicleLink`; a URL in one of MAVSDK's own schemes
(``udpin://``, ``udpout://``, ``udp://``, ``tcpin://``, ``tcpout://``, ``tcp://``, ``serial://``)
opens :class:`~companion.vehicle.mavsdk_link.MavsdkVehicleLink`. An explicit ``backend`` (the
config's ``vehicle.backend``) overrides the URL: ``mavsdk`` with a pymavlink-style URL translates
it (:func:`~companion.vehicle.mavsdk_link.mavsdk_url`; a serial port becomes ``serial://DEV:BAUD``).
"""

from __future__ import annotations

from typing import Literal

from companion.mavlink_signing import LinkSigning
from companion.vehicle.base import FollowTargetFix, LinkError, VehicleLink, VehicleState
from pvtpp.clock import Clock

__all__ = [
    "MAVSDK_SCHEMES",
    "FollowTargetFix",
    "LinkBackend",
    "LinkError",
    "VehicleLink",
    "VehicleState",
    "is_mavsdk_url",
    "link_backend",
    "open_link",
]

LinkBackend = Literal["pymavlink", "mavsdk"]

#: MAVSDK's connection URL schemes (``scheme://...``); pymavlink never writes ``://``
MAVSDK_SCHEMES = ("udpin", "udpout", "udp", "tcpin", "tcpout", "tcp", "serial")


def is_mavsdk_url(url: str) -> bool:
    """True for a URL in one of MAVSDK's schemes (``udpin://0.0.0.0:14540``, ``serial:///dev/ttyS0:57600``)."""
    scheme, sep, _ = url.partition("://")
    return bool(sep) and scheme in MAVSDK_SCHEMES


def link_backend(url: str, backend: str = "auto") -> LinkBackend:
    """The backend that opens ``url``: ``backend`` when it names one, else the URL's form.

    Raises ValueError for ``backend`` ``pymavlink`` with a MAVSDK URL (pymavlink cannot open it)
    and for an unknown backend name.
    """
    if backend == "auto":
        return "mavsdk" if is_mavsdk_url(url) else "pymavlink"
    if backend == "mavsdk":
        return "mavsdk"
    if backend == "pymavlink":
        if is_mavsdk_url(url):
            raise ValueError(
                f"vehicle URL {url!r} is a MAVSDK URL, but vehicle.backend is pymavlink "
                "(write udpin:HOST:PORT for pymavlink, or leave vehicle.backend at auto)"
            )
        return "pymavlink"
    raise ValueError(f"vehicle backend must be auto, pymavlink or mavsdk, got {backend!r}")


def open_link(
    url: str,
    clock: Clock,
    *,
    backend: str = "auto",
    system_id: int,
    component_id: int,
    autopilot: str = "auto",
    stream_before_mode: int = 10,
    follow_system_id: int | None = None,
    autopilot_system_id: int | None = None,
    signing: LinkSigning | None = None,
    timesync_interval_s: float = 0.0,
) -> VehicleLink:
    """Open the vehicle link ``url`` names (see the module docstring); ``autopilot``,
    ``stream_before_mode`` and ``autopilot_system_id`` (None: learned from the first autopilot
    heartbeat), ``signing`` and ``timesync_interval_s`` (0: no TIMESYNC) are the pymavlink link's: MAVSDK finds the autopilot itself and reads telemetry
    from that system alone."""
    if link_backend(url, backend) == "mavsdk":
        if signing is not None:
            raise LinkError("MAVLink signing is supported on the pymavlink backend only")
        from companion.vehicle.mavsdk_link import MavsdkVehicleLink

        return MavsdkVehicleLink(
            url, clock, system_id=system_id, component_id=component_id, follow_system_id=follow_system_id
        )
    from companion.vehicle.mavlink import MavlinkVehicleLink

    return MavlinkVehicleLink(
        url,
        system_id=system_id,
        component_id=component_id,
        autopilot=autopilot,
        stream_before_mode=stream_before_mode,
        follow_system_id=follow_system_id,
        autopilot_system_id=autopilot_system_id,
        signing=signing,
        timesync_interval_s=timesync_interval_s,
    )
