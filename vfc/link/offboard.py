"""Set-points and sticks: SET_POSITION_TARGET_LOCAL_NED / _GLOBAL_INT for Offboard, MANUAL_CONTROL.

Set-points go to the commander with the link's clock (wall time), which is how it
judges that a stream is alive (Offboard needs one before it is entered, like PX4,
and falls back when it stops). Set-points whose used fields are non-finite or
absurd (beyond 1000 km, 100 m/s) are counted and dropped, never passed on.
"""

from __future__ import annotations

import math
import time
from typing import TYPE_CHECKING

from ground.missionfile import global_to_local

from .mavlink import INT32_MAX, MAVLinkMessage, mav

if TYPE_CHECKING:
    from .endpoint import Endpoint

POS_IGNORE = (
    mav.POSITION_TARGET_TYPEMASK_X_IGNORE
    | mav.POSITION_TARGET_TYPEMASK_Y_IGNORE
    | mav.POSITION_TARGET_TYPEMASK_Z_IGNORE
)
VEL_IGNORE = (
    mav.POSITION_TARGET_TYPEMASK_VX_IGNORE
    | mav.POSITION_TARGET_TYPEMASK_VY_IGNORE
    | mav.POSITION_TARGET_TYPEMASK_VZ_IGNORE
)
LOCAL_FRAMES = (mav.MAV_FRAME_LOCAL_NED,)
GLOBAL_AMSL = (mav.MAV_FRAME_GLOBAL, mav.MAV_FRAME_GLOBAL_INT)
MAX_DISTANCE_M = 1e6  # set-points beyond these are garbage, not targets
MAX_SPEED_M_S = 100.0
GLOBAL_RELATIVE = (
    mav.MAV_FRAME_GLOBAL_RELATIVE_ALT,
    mav.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
    mav.MAV_FRAME_GLOBAL_TERRAIN_ALT,
    mav.MAV_FRAME_GLOBAL_TERRAIN_ALT_INT,
)


class OffboardService:
    def __init__(self, ep: "Endpoint"):
        self.ep = ep
        self.commander = ep.flight.ap.commander
        self.dropped = 0

    def on_local_ned(self, msg: MAVLinkMessage) -> None:
        if msg.coordinate_frame not in LOCAL_FRAMES:
            self.dropped += 1
            return
        self._setpoint(msg, (msg.x, msg.y, msg.z))

    def on_global_int(self, msg: MAVLinkMessage) -> None:
        frame = msg.coordinate_frame
        if frame not in GLOBAL_AMSL + GLOBAL_RELATIVE or INT32_MAX in (msg.lat_int, msg.lon_int):
            self.dropped += 1
            return
        home = self.ep.flight.home
        n, e, _ = global_to_local(home, msg.lat_int * 1e-7, msg.lon_int * 1e-7, 0.0)
        down = -(msg.alt - home[2]) if frame in GLOBAL_AMSL else -msg.alt
        self._setpoint(msg, (n, e, down))

    def _setpoint(self, msg: MAVLinkMessage, position: tuple[float, float, float]) -> None:
        mask = msg.type_mask
        pos = None if mask & POS_IGNORE else position
        vel = None if mask & VEL_IGNORE else (msg.vx, msg.vy, msg.vz)
        yaw = None if mask & mav.POSITION_TARGET_TYPEMASK_YAW_IGNORE else msg.yaw
        yaw_rate = 0.0 if mask & mav.POSITION_TARGET_TYPEMASK_YAW_RATE_IGNORE else msg.yaw_rate
        used = [*(pos or ()), *(vel or ()), *([yaw] if yaw is not None else []), yaw_rate]
        if (
            (pos is None and vel is None)
            or not all(math.isfinite(v) for v in used)
            or any(abs(v) > MAX_DISTANCE_M for v in pos or ())
            or any(abs(v) > MAX_SPEED_M_S for v in vel or ())
        ):
            self.dropped += 1
            return
        self.commander.offboard_setpoint(
            time.monotonic(), position=pos, velocity=vel, yaw=yaw, yaw_rate=yaw_rate
        )

    def on_manual_control(self, msg: MAVLinkMessage) -> None:
        """Sticks in [-1000, 1000]; z is PX4's throttle 0..1000 with 500 = hold altitude."""
        self.commander.manual_control(msg.x / 1000.0, msg.y / 1000.0, msg.z / 500.0 - 1.0, msg.r / 1000.0)
