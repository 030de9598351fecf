"""The MAVLink endpoint: the links and the microservices, attached to a Flight as one scheduler task.

Each service tick (SERVICE_HZ of simulated time) reads a bounded number of
datagrams per link, drops what is not for us (another target_system, or a component
other than the autopilot), hands each message to its service, then runs the
periodic parts: heartbeat and GCS watch, parameter list pacing, mission retries,
telemetry streams, and the autopilot's new events (STATUSTEXT, mission progress).
No exception from a handler escapes into the control loop: it is counted and the
first few are printed.
"""

from __future__ import annotations

import sys
import traceback
from pathlib import Path
from typing import Callable

from vfc.flight import Flight

from .command import CommandService
from .connection import Link
from .heartbeat import Heartbeat
from .mavlink import COMP_AUTOPILOT, MAVLinkMessage, mav
from .mission import MissionService
from .offboard import OffboardService
from .params import ParamService
from .telemetry import Telemetry
from .timesync import TimesyncService

SERVICE_HZ = 250.0
MAX_DATAGRAMS_PER_TICK = 64  # per link; the kernel buffer holds the rest, or drops them under a flood
STATUSTEXT_LEN = 50
MAX_PRINTED_ERRORS = 5


class Endpoint:
    def __init__(
        self,
        flight: Flight,
        links: list[Link],
        sysid: int,
        instance: int = 0,
        params_file: Path | None = None,
        service_hz: float = SERVICE_HZ,
    ):
        self.flight = flight
        self.links = links
        shared = {}
        for link in links:  # one stream table and one outgoing timestamp per key, for every link
            if link.signing is not None:
                link.use_signing(shared.setdefault(link.signing.key, link.signing))
        self.sysid = sysid
        self.handler_errors = 0
        self.ignored = 0
        self._event_cursor = len(flight.ap.events)
        self._statustext_id = 0
        self.heartbeat = Heartbeat(self, instance)
        self.mission = MissionService(self)
        self.telemetry = Telemetry(self)
        self.commands = CommandService(self)
        self.params = ParamService(self, params_file)
        self.offboard = OffboardService(self)
        self.timesync = TimesyncService(self)
        m, c, p = self.mission, self.commands, self.params
        self.dispatch: dict[int, Callable[[MAVLinkMessage, Link], None]] = {
            mav.MAVLINK_MSG_ID_HEARTBEAT: self._on_heartbeat,
            mav.MAVLINK_MSG_ID_COMMAND_LONG: c.on_command_long,
            mav.MAVLINK_MSG_ID_COMMAND_INT: c.on_command_int,
            mav.MAVLINK_MSG_ID_SET_MODE: c.on_set_mode,
            mav.MAVLINK_MSG_ID_PARAM_REQUEST_LIST: p.on_request_list,
            mav.MAVLINK_MSG_ID_PARAM_REQUEST_READ: p.on_request_read,
            mav.MAVLINK_MSG_ID_PARAM_SET: p.on_set,
            mav.MAVLINK_MSG_ID_MISSION_COUNT: self._partner(m.on_count),
            mav.MAVLINK_MSG_ID_MISSION_ITEM_INT: self._partner(m.on_item_int),
            mav.MAVLINK_MSG_ID_MISSION_ITEM: self._partner(m.on_item),
            mav.MAVLINK_MSG_ID_MISSION_REQUEST_LIST: self._partner(m.on_request_list),
            mav.MAVLINK_MSG_ID_MISSION_REQUEST_INT: self._partner(m.on_request_int),
            mav.MAVLINK_MSG_ID_MISSION_REQUEST: self._partner(m.on_request),
            mav.MAVLINK_MSG_ID_MISSION_ACK: self._partner(m.on_ack),
            mav.MAVLINK_MSG_ID_MISSION_CLEAR_ALL: self._partner(m.on_clear_all),
            mav.MAVLINK_MSG_ID_MISSION_SET_CURRENT: self._partner(m.on_set_current),
            mav.MAVLINK_MSG_ID_SET_POSITION_TARGET_LOCAL_NED: lambda msg, lk: self.offboard.on_local_ned(msg),
            mav.MAVLINK_MSG_ID_SET_POSITION_TARGET_GLOBAL_INT: lambda msg, lk: self.offboard.on_global_int(
                msg
            ),
            mav.MAVLINK_MSG_ID_MANUAL_CONTROL: lambda msg, lk: self.offboard.on_manual_control(msg),
            mav.MAVLINK_MSG_ID_TIMESYNC: self.timesync.on_timesync,
            mav.MAVLINK_MSG_ID_PING: self.timesync.on_ping,
        }
        flight.add_task("mavlink", service_hz, self.service)

    # ---- the service tick -------------------------------------------------------------------
    def service(self, sim_t: float) -> None:
        self.poll()
        self._guarded(self.heartbeat.tick, sim_t)
        self._guarded(self.params.tick)
        self._guarded(self.mission.tick)
        self._guarded(self._events)
        self._guarded(self.telemetry.tick, sim_t)

    def poll(self, max_datagrams: int = MAX_DATAGRAMS_PER_TICK) -> None:
        """Read and handle what has arrived (bounded per link); also called between ticks while the
        pacer waits for the wall clock, so a reply need not wait for the next service tick."""
        for link in self.links:
            for msg, _addr in link.receive(max_datagrams):
                self._handle(msg, link)

    def _handle(self, msg: MAVLinkMessage, link: Link) -> None:
        handler = self.dispatch.get(msg.get_msgId())
        if handler is None:
            return
        target = getattr(msg, "target_system", getattr(msg, "target", 0))
        comp = getattr(msg, "target_component", 0)
        if target not in (0, self.sysid) or comp not in (0, COMP_AUTOPILOT):
            self.ignored += 1
            return
        self._guarded(handler, msg, link)

    def _guarded(self, fn: Callable, *args) -> None:
        try:
            fn(*args)
        except Exception:
            self.handler_failed()

    def handler_failed(self) -> None:
        """Count (and print the first few of) the exception being handled."""
        self.handler_errors += 1
        if self.handler_errors <= MAX_PRINTED_ERRORS:
            print(f"vfc run: MAVLink handler error (dropped):\n{traceback.format_exc()}", file=sys.stderr)

    @staticmethod
    def _partner(
        fn: Callable[[MAVLinkMessage, Link, tuple[int, int]], None],
    ) -> Callable[[MAVLinkMessage, Link], None]:
        def handler(msg: MAVLinkMessage, link: Link) -> None:
            h = msg.get_header()
            fn(msg, link, (h.srcSystem, h.srcComponent))

        return handler

    def _on_heartbeat(self, msg: MAVLinkMessage, link: Link) -> None:
        # on a signed vehicle only a correctly signed heartbeat is a ground station (Signing refuses
        # unsigned ones anyway; this keeps it so if UNSIGNED_ALLOWED ever grows)
        if msg.type == mav.MAV_TYPE_GCS and (link.signing is None or getattr(msg, "_signed", False)):
            self.heartbeat.on_gcs_heartbeat(link)

    # ---- events and STATUSTEXT ---------------------------------------------------------------
    def _events(self) -> None:
        events = self.flight.ap.events
        while self._event_cursor < len(events):
            ev = events[self._event_cursor]
            self._event_cursor += 1
            if ev.kind == "status":
                self.say(ev.text, ev.severity)
            elif ev.kind == "item_reached":
                self.mission.on_item_reached(ev.seq)
            elif ev.kind in ("mission_current", "mission_done"):
                self.telemetry.send_now(mav.MAVLINK_MSG_ID_MISSION_CURRENT)
            elif ev.kind in ("takeoff", "landed"):
                self.telemetry.send_now(mav.MAVLINK_MSG_ID_EXTENDED_SYS_STATE)

    def say(self, text: str, severity: int = mav.MAV_SEVERITY_INFO) -> None:
        """STATUSTEXT on every link; texts over 50 characters go in chunks with one id (MAVLink 2)."""
        data = text.encode("utf-8", errors="replace")
        chunks = [data[i : i + STATUSTEXT_LEN] for i in range(0, len(data), STATUSTEXT_LEN)] or [b""]
        if len(chunks) > 1:
            self._statustext_id = self._statustext_id % 65535 + 1
            if len(chunks[-1]) == STATUSTEXT_LEN:
                chunks.append(b"")  # a full last chunk needs an empty one to say the text has ended
        text_id = self._statustext_id if len(chunks) > 1 else 0
        for seq, chunk in enumerate(chunks):
            msg = mav.MAVLink_statustext_message(severity, chunk, text_id, seq)
            for link in self.links:
                link.send(msg)

    # ---- facts ----------------------------------------------------------------------------------
    def stats(self) -> dict[str, int]:
        out = {
            "handler_errors": self.handler_errors,
            "ignored": self.ignored,
            "offboard_dropped": self.offboard.dropped,
        }
        for link in self.links:
            for k, v in vars(link.stats).items():
                out[f"{link.name}_{k}"] = v
        return out

    def close(self) -> None:
        for link in self.links:
            link.close()
