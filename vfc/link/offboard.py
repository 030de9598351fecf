"""Set-points and sticks: SET_POSITION_TARGET_LOCAL_NED / _GLOBAL_INT for Offboard, MANUAL_CONTROL.

Set-points go to the commander with the link's clock (wall time), which is how it
judges that a stream is alive (Offboard needs one before it is entered, like PX4,
and falls back when it stops). Set-points whose used fields are non-finite or
absurd (beyond 1000 km, 100 m/s) are counted and dropped, never passed on.

Local frames, as common.xml defines them and PX4's receiver turns them into local NED:
LOCAL_NED as is; LOCAL_OFFSET_NED adds the current position to x/y/z; BODY_NED (deprecated)
keeps x/y/z in local NED and rotates the velocity by the current yaw; BODY_OFFSET_NED
(deprecated, "the same as BODY_FRD") and BODY_FRD rotate both by the current yaw and add the
current position to the position. Only the yaw rotates them (the set-point is a horizontal
one; tilting it with roll and pitch would make a level command climb). The yaw set-point is
absolute in every frame. An offset is taken from the position when the set-point arrives, so a
stream of the same offset keeps moving the target, as on PX4. Other frames are dropped.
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
LOCAL_FRAMES = (
    mav.MAV_FRAME_LOCAL_NED,
    mav.MAV_FRAME_LOCAL_OFFSET_NED,
    mav.MAV_FRAME_BODY_NED,
    mav.MAV_FRAME_BODY_OFFSET_NED,
    mav.MAV_FRAME_BODY_FRD,
)
BODY_FRAMES = (mav.MAV_FRAME_BODY_NED, mav.MAV_FRAME_BODY_OFFSET_NED, mav.MAV_FRAME_BODY_FRD)
OFFSET_FRAMES = (mav.MAV_FRAME_LOCAL_OFFSET_NED, mav.MAV_FRAME_BODY_OFFSET_NED, mav.MAV_FRAME_BODY_FRD)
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
        frame = msg.coordinate_frame
        est = self.commander.est
        if frame not in LOCAL_FRAMES or (frame != mav.MAV_FRAME_LOCAL_NED and est is None):
            self.dropped += 1
            return
        pos, vel = (msg.x, msg.y, msg.z), (msg.vx, msg.vy, msg.vz)
        if frame in BODY_FRAMES:
            vel = _yawed(vel, est.yaw)
            if frame in OFFSET_FRAMES:
                pos = _yawed(pos, est.yaw)
        if frame in OFFSET_FRAMES:
            pos = (est.pos[0] + pos[0], est.pos[1] + pos[1], est.pos[2] + pos[2])
        self._setpoint(msg, pos, vel)

    def on_global_int(self, msg: MAVLinkMessage) -> None:
        frame = msg.coordinate_frame
        if frame not in GLOBAL_AMSL + GLOBAL_RELATIVE or INT32_MAX in (msg.lat_int, msg.lon_int):
            self.dropped += 1
            return
        home = self.ep.flight.home
        n, e, _ = global_to_local(home, msg.lat_int * 1e-7, msg.lon_int * 1e-7, 0.0)
        down = -(msg.alt - home[2]) if frame in GLOBAL_AMSL else -msg.alt
        self._setpoint(msg, (n, e, down), (msg.vx, msg.vy, msg.vz))

    def _setpoint(self, msg: MAVLinkMessage, position: tuple[float, float, float],
                  velocity: tuple[float, float, float]) -> None:
        mask = msg.type_mask
        pos = None if mask & POS_IGNORE else position
        vel = None if mask & VEL_IGNORE else velocity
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


def _yawed(v: tuple[float, float, float], yaw: float) -> tuple[float, float, float]:
    """A forward/right/down vector in north/east/down, turned by the heading `yaw` (radians)."""
    c, s = math.cos(yaw), math.sin(yaw)
    return (c * v[0] - s * v[1], s * v[0] + c * v[1], v[2])
