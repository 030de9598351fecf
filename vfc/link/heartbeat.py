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

from vfc.modes import Mode

from .mavlink import (
    MODE_PROPERTY_NOT_USER_SELECTABLE,
    STANDARD_ALTITUDE_HOLD,
    STANDARD_LAND,
    STANDARD_MISSION,
    STANDARD_NON_STANDARD,
    STANDARD_ORBIT,
    STANDARD_POSITION_HOLD,
    STANDARD_SAFE_RECOVERY,
    STANDARD_TAKEOFF,
    AvailableModes,
    CurrentMode,
    MAVLinkMessage,
    ProtocolVersionMessage,
    mav,
)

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

_MANUAL = mav.MAV_MODE_FLAG_MANUAL_INPUT_ENABLED | mav.MAV_MODE_FLAG_STABILIZE_ENABLED
_AUTO = mav.MAV_MODE_FLAG_AUTO_ENABLED | mav.MAV_MODE_FLAG_GUIDED_ENABLED | mav.MAV_MODE_FLAG_STABILIZE_ENABLED
# HEARTBEAT base_mode per mode, as PX4's get_mavlink_navigation_mode sets it (CUSTOM_MODE_ENABLED always)
BASE_MODE = {
    Mode.ALTITUDE: _MANUAL,
    Mode.POSITION: _MANUAL | mav.MAV_MODE_FLAG_GUIDED_ENABLED,
    Mode.ORBIT: _MANUAL | mav.MAV_MODE_FLAG_GUIDED_ENABLED,
    Mode.HOLD: _AUTO,
    Mode.MISSION: _AUTO,
    Mode.TAKEOFF: _AUTO,
    Mode.LAND: _AUTO,
    Mode.RETURN: _AUTO,
    Mode.OFFBOARD: _AUTO,
}
# MAV_STANDARD_MODE per mode, as PX4's standard_modes.hpp maps navigation states; Hold and Offboard have none
STANDARD_MODE = {
    Mode.ALTITUDE: STANDARD_ALTITUDE_HOLD,
    Mode.POSITION: STANDARD_POSITION_HOLD,
    Mode.ORBIT: STANDARD_ORBIT,
    Mode.HOLD: STANDARD_NON_STANDARD,
    Mode.MISSION: STANDARD_MISSION,
    Mode.TAKEOFF: STANDARD_TAKEOFF,
    Mode.LAND: STANDARD_LAND,
    Mode.RETURN: STANDARD_SAFE_RECOVERY,
    Mode.OFFBOARD: STANDARD_NON_STANDARD,
}
# Orbit is entered with DO_ORBIT's parameters, not picked from a mode list (PX4 marks it the same way)
MODE_PROPERTIES = {Mode.ORBIT: MODE_PROPERTY_NOT_USER_SELECTABLE}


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
        base = mav.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | BASE_MODE.get(c.mode, _AUTO)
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

    def current_mode(self) -> MAVLinkMessage:
        """CURRENT_MODE: vfc has no failsafe mode of its own, so the intended mode is the flown one."""
        mode = self.ep.flight.ap.commander.mode
        return CurrentMode(mode.custom_mode, mode.custom_mode, STANDARD_MODE.get(mode, STANDARD_NON_STANDARD))

    def available_modes(self, index: int = 0) -> list[MAVLinkMessage]:
        """AVAILABLE_MODES: all modes for index 0, else the one at 1-based `index` (none if out of range)."""
        modes = list(Mode)
        picked = range(1, len(modes) + 1) if index == 0 else [index] if 1 <= index <= len(modes) else []
        return [
            AvailableModes(
                modes[i - 1].custom_mode,
                MODE_PROPERTIES.get(modes[i - 1], 0),
                len(modes),
                i,
                STANDARD_MODE.get(modes[i - 1], STANDARD_NON_STANDARD),
                modes[i - 1].label,
            )
            for i in picked
        ]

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
            mode_changed = self._shown is not None and shown[0] != self._shown[0]
            self._shown = shown
            self._last_sim, self._last_wall = sim_t, wall
            msg = self.message()
            for link in self.ep.links:
                link.send(msg)
            if mode_changed:  # PX4 sends CURRENT_MODE on every mode change
                self.ep.telemetry.send_now(CurrentMode.id)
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
