"""Identity and heartbeat: who vfc says it is, and whether a ground station is listening.

vfc claims to be a PX4 quadrotor (QGC's PX4 plugin, MAVSDK's PX4 quirks), compid 1.
HEARTBEAT goes out at 1 Hz of simulated time, but at least once per wall second so
a slow speed factor cannot look like a lost vehicle, plus once right after every
mode or arming change (QGC checks the new mode within 1.3 s). GCS heartbeats are
tracked per link on wall time: losing every link for COM_DL_LOSS_T calls the
commander's data-link-loss failsafe, as PX4 does, only once a GCS has been seen.
"""

from __future__ import annotations

import time
from typing import TYPE_CHECKING

from .mavlink import MAVLinkMessage, ProtocolVersionMessage, mav

if TYPE_CHECKING:
    from .endpoint import Endpoint

CAPABILITIES = (
    mav.MAV_PROTOCOL_CAPABILITY_MISSION_FLOAT
    | mav.MAV_PROTOCOL_CAPABILITY_PARAM_FLOAT
    | mav.MAV_PROTOCOL_CAPABILITY_MISSION_INT
    | mav.MAV_PROTOCOL_CAPABILITY_COMMAND_INT
    | mav.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_BYTEWISE
    | mav.MAV_PROTOCOL_CAPABILITY_MAVLINK2
    | mav.MAV_PROTOCOL_CAPABILITY_MISSION_FENCE
    | mav.MAV_PROTOCOL_CAPABILITY_MISSION_RALLY
    | mav.MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_LOCAL_NED
    | mav.MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_GLOBAL_INT
)
FLIGHT_SW_VERSION = (
    (1 << 24) | (15 << 16) | (0 << 8) | 255
)  # 1.15.0 official (FIRMWARE_VERSION_TYPE_OFFICIAL)
UID_BASE = 0x5646_4300_0000_0000  # "VFC\0" + instance + 1
WALL_HEARTBEAT_S = 1.0


class Heartbeat:
    def __init__(self, ep: "Endpoint", instance: int):
        self.ep = ep
        self.uid = UID_BASE + instance + 1
        self._last_sim = -1.0
        self._last_wall = 0.0
        self._shown: tuple | None = None
        self._gcs_seen = False
        self._lost = False

    # ---- messages ---------------------------------------------------------------------
    def message(self) -> MAVLinkMessage:
        c = self.ep.flight.ap.commander
        base = (
            mav.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
            | mav.MAV_MODE_FLAG_STABILIZE_ENABLED
            | mav.MAV_MODE_FLAG_GUIDED_ENABLED
            | mav.MAV_MODE_FLAG_AUTO_ENABLED
        )
        if c.armed:
            base |= mav.MAV_MODE_FLAG_SAFETY_ARMED
        if c.crashed:
            status = mav.MAV_STATE_EMERGENCY
        elif c.failsafe and c.armed:
            status = mav.MAV_STATE_CRITICAL
        else:
            status = mav.MAV_STATE_ACTIVE if c.armed else mav.MAV_STATE_STANDBY
        return mav.MAVLink_heartbeat_message(
            mav.MAV_TYPE_QUADROTOR, mav.MAV_AUTOPILOT_PX4, base, c.mode.custom_mode, status, 3
        )

    def autopilot_version(self) -> MAVLinkMessage:
        uid2 = list(self.uid.to_bytes(8, "little")) + [0] * 10
        return mav.MAVLink_autopilot_version_message(
            CAPABILITIES,
            FLIGHT_SW_VERSION,
            0,
            0,
            0,
            list(b"vfc\0\0\0\0\0"),
            [0] * 8,
            [0] * 8,
            0,
            0,
            self.uid,
            uid2,
        )

    def protocol_version(self) -> MAVLinkMessage:
        return ProtocolVersionMessage(200, 100, 200, [0] * 8, [0] * 8)

    # ---- periodic -----------------------------------------------------------------------
    def tick(self, sim_t: float) -> None:
        """Heartbeat at 1 Hz sim and >= 1 Hz wall, at once on a mode/arming change; watch GCS links."""
        c = self.ep.flight.ap.commander
        wall = time.monotonic()
        shown = (c.mode, c.armed)
        if (
            shown != self._shown
            or sim_t - self._last_sim >= 1.0 - 1e-9
            or wall - self._last_wall >= WALL_HEARTBEAT_S
        ):
            self._shown = shown
            self._last_sim, self._last_wall = sim_t, wall
            msg = self.message()
            for link in self.ep.links:
                link.send(msg)
        self._watch_gcs(wall)

    def on_gcs_heartbeat(self, link) -> None:
        link.gcs_heartbeat = time.monotonic()
        self._gcs_seen = True

    def _watch_gcs(self, wall: float) -> None:
        if not self._gcs_seen:
            return
        timeout = self.ep.flight.params.get("COM_DL_LOSS_T")
        alive = any(
            lk.gcs_heartbeat is not None and wall - lk.gcs_heartbeat <= timeout for lk in self.ep.links
        )
        c = self.ep.flight.ap.commander
        if not alive and not self._lost:
            self._lost = True
            c.on_link_lost()
        elif alive and self._lost:
            self._lost = False
            c.on_link_regained()
