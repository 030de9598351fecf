"""What the autopilot can fly: mission item validation and conversion to local NED.

A mission is validated whole before it is accepted (and so before arming), never
half-flown: the first item that cannot be flown is reported with its index, the
reason and the MAV_MISSION_RESULT the MAVLink layer answers with.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from ground import missionfile as mf
from ground.missionfile import MissionItem

# MAV_CMD (common.xml)
NAV_WAYPOINT = mf.CMD_NAV_WAYPOINT
NAV_LOITER_UNLIM = mf.CMD_NAV_LOITER_UNLIM
NAV_LOITER_TURNS = mf.CMD_NAV_LOITER_TURNS
NAV_LOITER_TIME = mf.CMD_NAV_LOITER_TIME
NAV_RETURN_TO_LAUNCH = mf.CMD_NAV_RETURN_TO_LAUNCH
NAV_LAND = mf.CMD_NAV_LAND
NAV_TAKEOFF = mf.CMD_NAV_TAKEOFF
DO_ORBIT = mf.CMD_DO_ORBIT
CONDITION_YAW = mf.CMD_CONDITION_YAW
DO_JUMP = mf.CMD_DO_JUMP
DO_CHANGE_SPEED = mf.CMD_DO_CHANGE_SPEED

NAV_COMMANDS = {NAV_WAYPOINT, NAV_LOITER_UNLIM, NAV_LOITER_TURNS, NAV_LOITER_TIME, NAV_RETURN_TO_LAUNCH,
                NAV_LAND, NAV_TAKEOFF, DO_ORBIT}
SUPPORTED = NAV_COMMANDS | {CONDITION_YAW, DO_JUMP, DO_CHANGE_SPEED}
COMMAND_NAMES = {NAV_WAYPOINT: "NAV_WAYPOINT", NAV_LOITER_UNLIM: "NAV_LOITER_UNLIM",
                 NAV_LOITER_TURNS: "NAV_LOITER_TURNS", NAV_LOITER_TIME: "NAV_LOITER_TIME",
                 NAV_RETURN_TO_LAUNCH: "NAV_RETURN_TO_LAUNCH", NAV_LAND: "NAV_LAND",
                 NAV_TAKEOFF: "NAV_TAKEOFF", DO_ORBIT: "DO_ORBIT", CONDITION_YAW: "CONDITION_YAW",
                 DO_JUMP: "DO_JUMP", DO_CHANGE_SPEED: "DO_CHANGE_SPEED"}

# MAV_FRAME
GLOBAL, LOCAL_NED, MISSION, GLOBAL_RELATIVE_ALT, GLOBAL_INT, GLOBAL_RELATIVE_ALT_INT = 0, 1, 2, 3, 5, 6
POSITION_FRAMES = {GLOBAL, LOCAL_NED, GLOBAL_RELATIVE_ALT, GLOBAL_INT, GLOBAL_RELATIVE_ALT_INT}
# items without a position: QGC sends frame 2; other GCSs send 0 or 3, which PX4 accepts too
NO_POSITION_FRAMES = {MISSION, GLOBAL, GLOBAL_RELATIVE_ALT, GLOBAL_INT, GLOBAL_RELATIVE_ALT_INT}

MAX_ITEMS = 500
MAX_ALTITUDE_M = 500.0  # above home, when no geofence limit is set


class MissionError(ValueError):
    """An item the vehicle cannot fly. str() is one line: 'item N: reason'."""

    def __init__(self, seq: int, reason: str, result: str):
        super().__init__(f"item {seq}: {reason}")
        self.seq = seq
        self.reason = reason
        self.result = result  # MAV_MISSION_RESULT name, e.g. "MAV_MISSION_INVALID_PARAM7"


@dataclass(frozen=True)
class NavTarget:
    """A mission position in local NED metres (NaN north/east = where the vehicle is)."""

    north: float
    east: float
    down: float


def target_of(item: MissionItem, home: tuple[float, float, float]) -> NavTarget:
    """The item's position in local NED relative to home (alt AMSL for GLOBAL frames)."""
    return NavTarget(*mf.local_target(item, home))


def _name(cmd: int) -> str:
    return COMMAND_NAMES.get(cmd, str(cmd))


def _finite(item: MissionItem, attr: str, seq: int, what: str) -> float:
    v = getattr(item, attr)
    if not math.isfinite(v):
        n = {"param1": 1, "param2": 2, "param3": 3, "param4": 4, "x": 5, "y": 6, "z": 7}[attr]
        raise MissionError(seq, f"{_name(item.command)}: {what} is {v}", f"MAV_MISSION_INVALID_PARAM{n}")
    return v


def validate(items: list[MissionItem], home: tuple[float, float, float], params) -> None:
    """Raise MissionError for the first item the vehicle cannot fly."""
    if len(items) > MAX_ITEMS:
        raise MissionError(MAX_ITEMS, f"{len(items)} items; the vehicle stores at most {MAX_ITEMS}",
                           "MAV_MISSION_NO_SPACE")
    max_alt = params.get("GF_MAX_VER_DIST") or MAX_ALTITUDE_M
    max_dist = params.get("GF_MAX_HOR_DIST") or math.inf
    first_wp = params.get("MIS_DIST_1WP")
    seen_nav = False
    for seq, it in enumerate(items):
        if it.seq != seq:
            raise MissionError(seq, f"sequence number {it.seq}, expected {seq}", "MAV_MISSION_INVALID_SEQUENCE")
        cmd = it.command
        if cmd not in SUPPORTED:
            raise MissionError(seq, f"command {cmd} is not supported", "MAV_MISSION_UNSUPPORTED")
        positional = cmd in NAV_COMMANDS and cmd != NAV_RETURN_TO_LAUNCH
        frames = POSITION_FRAMES if positional else NO_POSITION_FRAMES
        if it.frame not in frames:
            raise MissionError(seq, f"{_name(cmd)}: frame {it.frame} is not supported",
                               "MAV_MISSION_UNSUPPORTED_FRAME")
        if positional:
            _check_position(it, seq, home, max_alt, max_dist, first_wp if not seen_nav else None)
            seen_nav = True
        _check_params(it, seq, items, params)


def _check_position(it: MissionItem, seq: int, home, max_alt: float, max_dist: float, first_wp) -> None:
    cmd = it.command
    here_ok = cmd in (NAV_TAKEOFF, NAV_LAND)  # NaN or 0/0 lat/lon: "where the vehicle is"
    for attr, lim, what in (("x", 90.0, "latitude"), ("y", 180.0, "longitude")):
        v = getattr(it, attr)
        if it.frame == LOCAL_NED:
            what = "north" if attr == "x" else "east"
            _finite(it, attr, seq, what)
        elif math.isnan(v) and here_ok:
            continue
        else:
            _finite(it, attr, seq, what)
            if abs(v) > lim:
                raise MissionError(seq, f"{_name(cmd)}: {what} {v} is outside +-{lim:g} deg",
                                   f"MAV_MISSION_INVALID_PARAM{5 if attr == 'x' else 6}")
    _finite(it, "z", seq, "altitude")
    t = target_of(it, home)
    alt = -t.down
    if cmd == NAV_TAKEOFF and alt <= 0.0:
        raise MissionError(seq, f"NAV_TAKEOFF: altitude {alt:g} m above home must be positive",
                           "MAV_MISSION_INVALID_PARAM7")
    if cmd != NAV_LAND and alt < 0.0:
        raise MissionError(seq, f"{_name(cmd)}: altitude {alt:g} m is below home", "MAV_MISSION_INVALID_PARAM7")
    if alt > max_alt:
        raise MissionError(seq, f"{_name(cmd)}: altitude {alt:g} m is above the {max_alt:g} m limit",
                           "MAV_MISSION_INVALID_PARAM7")
    if not math.isnan(t.north):
        dist = math.hypot(t.north, t.east)
        if dist > max_dist:
            raise MissionError(seq, f"{_name(cmd)}: {dist:.0f} m from home, beyond GF_MAX_HOR_DIST {max_dist:g} m",
                               "MAV_MISSION_INVALID_PARAM5")
        if first_wp is not None and first_wp > 0 and dist > first_wp:
            raise MissionError(seq, f"{_name(cmd)}: first waypoint {dist:.0f} m from home, beyond MIS_DIST_1WP "
                               f"{first_wp:g} m", "MAV_MISSION_INVALID_PARAM5")


def _check_params(it: MissionItem, seq: int, items: list[MissionItem], params) -> None:
    cmd = it.command
    name = _name(cmd)
    if cmd == NAV_WAYPOINT:
        if _finite(it, "param1", seq, "hold time") < 0:
            raise MissionError(seq, f"{name}: hold time {it.param1:g} s is negative", "MAV_MISSION_INVALID_PARAM1")
        if not math.isnan(it.param4) and not math.isfinite(it.param4):
            raise MissionError(seq, f"{name}: yaw is {it.param4}", "MAV_MISSION_INVALID_PARAM4")
    elif cmd == NAV_LOITER_TIME:
        if _finite(it, "param1", seq, "loiter time") < 0:
            raise MissionError(seq, f"{name}: loiter time {it.param1:g} s is negative", "MAV_MISSION_INVALID_PARAM1")
    elif cmd == NAV_LOITER_TURNS:
        turns = _finite(it, "param1", seq, "turns")
        if turns <= 0:
            raise MissionError(seq, f"{name}: {turns:g} turns; must be positive", "MAV_MISSION_INVALID_PARAM1")
        radius = _finite(it, "param3", seq, "radius")
        if not 0.1 <= abs(radius) <= 1000.0:
            raise MissionError(seq, f"{name}: radius {radius:g} m is outside 0.1-1000 m", "MAV_MISSION_INVALID_PARAM3")
    elif cmd == DO_ORBIT:
        radius = _finite(it, "param1", seq, "radius")
        if not 0.1 <= abs(radius) <= 1000.0:
            raise MissionError(seq, f"{name}: radius {radius:g} m is outside 0.1-1000 m", "MAV_MISSION_INVALID_PARAM1")
        speed = it.param2
        if not math.isnan(speed) and not 0.0 < abs(speed) <= params.get("MPC_XY_VEL_MAX"):
            raise MissionError(seq, f"{name}: speed {speed:g} m/s is out of range", "MAV_MISSION_INVALID_PARAM2")
        if not math.isnan(it.param4) and (not math.isfinite(it.param4) or it.param4 < 0):
            raise MissionError(seq, f"{name}: orbits {it.param4}", "MAV_MISSION_INVALID_PARAM4")
    elif cmd == DO_CHANGE_SPEED:
        kind = _finite(it, "param1", seq, "speed type")
        if kind not in (0, 1, 2, 3):
            raise MissionError(seq, f"{name}: speed type {kind:g} is not 0-3", "MAV_MISSION_INVALID_PARAM1")
        speed = _finite(it, "param2", seq, "speed")
        limit = {0: "MPC_XY_VEL_MAX", 1: "MPC_XY_VEL_MAX", 2: "MPC_Z_VEL_MAX_UP", 3: "MPC_Z_VEL_MAX_DN"}[int(kind)]
        if speed != -1 and not 0.0 < speed <= params.get(limit):
            raise MissionError(seq, f"{name}: speed {speed:g} m/s is outside (0, {params.get(limit):g}] ({limit})",
                               "MAV_MISSION_INVALID_PARAM2")
    elif cmd == CONDITION_YAW:
        angle = _finite(it, "param1", seq, "angle")
        if not 0.0 <= angle <= 360.0:
            raise MissionError(seq, f"{name}: angle {angle:g} deg is outside 0-360", "MAV_MISSION_INVALID_PARAM1")
        if _finite(it, "param2", seq, "rate") < 0:
            raise MissionError(seq, f"{name}: rate {it.param2:g} deg/s is negative", "MAV_MISSION_INVALID_PARAM2")
        if _finite(it, "param3", seq, "direction") not in (-1, 0, 1):
            raise MissionError(seq, f"{name}: direction {it.param3:g} is not -1, 0 or 1", "MAV_MISSION_INVALID_PARAM3")
        if _finite(it, "param4", seq, "relative flag") not in (0, 1):
            raise MissionError(seq, f"{name}: relative flag {it.param4:g} is not 0 or 1", "MAV_MISSION_INVALID_PARAM4")
    elif cmd == DO_JUMP:
        target = _finite(it, "param1", seq, "target")
        if target != int(target) or not 0 <= target < len(items) or target == seq:
            raise MissionError(seq, f"{name}: target item {target:g} does not exist", "MAV_MISSION_INVALID_SEQUENCE")
        repeat = _finite(it, "param2", seq, "repeat count")
        if repeat != int(repeat) or repeat < -1:
            raise MissionError(seq, f"{name}: repeat count {repeat:g} is invalid", "MAV_MISSION_INVALID_PARAM2")
