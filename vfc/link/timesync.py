"""TIMESYNC and PING (timesync.md, ping.md): the two clock exchanges a companion computer relies on.

TIMESYNC with tc1 = 0 is a request: the answer carries tc1 = the vehicle's time in nanoseconds and the
request's ts1 unchanged. The vehicle's time is simulated time since boot, the clock every time_boot_ms
in its telemetry counts on (PX4 answers from hrt_absolute_time, its boot clock, for the same reason:
MAVROS and the ROS 2 bridges map time_boot_ms through this offset). A TIMESYNC with tc1 != 0 is an
answer to a request vfc never sends, and is ignored.

PING with target 0/0 is a request (ping.md), answered with the same time and seq, addressed to the
sender. PX4 answers only that form; vfc also answers a PING addressed to it (target_system = its sysid),
which the acceptance asks for and which cannot start a ping-pong, since vfc never sends a PING request.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from .connection import Link
from .mavlink import MAVLinkMessage, mav

if TYPE_CHECKING:
    from .endpoint import Endpoint


class TimesyncService:
    def __init__(self, ep: "Endpoint"):
        self.ep = ep

    def on_timesync(self, msg: MAVLinkMessage, link: Link) -> None:
        if msg.tc1 != 0:
            return
        link.send(mav.MAVLink_timesync_message(int(round(self.ep.flight.t * 1e9)), msg.ts1))

    def on_ping(self, msg: MAVLinkMessage, link: Link) -> None:
        if msg.target_system not in (0, self.ep.sysid):
            return
        h = msg.get_header()
        link.send(mav.MAVLink_ping_message(msg.time_usec, msg.seq, h.srcSystem, h.srcComponent))
