"""Offline checks of a loaded plan beyond its syntax: what any MAVLink vehicle would refuse.

The file readers check structure and numbers; this adds the MAVLink meaning:
every command is one MAVLink defines, and every NAV item's coordinates are on the
globe and its altitude a number. Whether a particular vehicle can fly the plan
is still that vehicle's answer (MAV_MISSION_* on upload).
"""

from __future__ import annotations

import math
import os

os.environ.setdefault("MAVLINK20", "1")

from pymavlink import mavutil  # noqa: E402

from .missionfile import (  # noqa: E402
    CMD_NAV_LAND, CMD_NAV_LAST, CMD_NAV_RETURN_TO_LAUNCH, CMD_NAV_TAKEOFF, GLOBAL_FRAMES, Mission, MissionFileError,
)

KNOWN_COMMANDS = frozenset(mavutil.mavlink.enums["MAV_CMD"])
HERE_OK = {CMD_NAV_LAND, CMD_NAV_TAKEOFF}  # NaN latitude/longitude means "where the vehicle is"


def check(plan: Mission, name: str) -> None:
    """Raise MissionFileError (one line: file, item, field) for the first item no vehicle can fly."""
    for it in plan.items:
        where = f"item {it.seq}"
        if it.command not in KNOWN_COMMANDS:
            raise MissionFileError(name, f"command {it.command} is not a MAVLink command", where)
        if it.command >= CMD_NAV_LAST or it.frame not in GLOBAL_FRAMES or it.command == CMD_NAV_RETURN_TO_LAUNCH:
            continue
        for value, label, limit in ((it.x, "latitude (x)", 90.0), (it.y, "longitude (y)", 180.0)):
            if math.isnan(value) and it.command in HERE_OK:
                continue
            if not math.isfinite(value) or abs(value) > limit:
                raise MissionFileError(name, f"{value} is outside +-{limit:g} deg", where, label)
        if not math.isfinite(it.z):
            raise MissionFileError(name, f"{it.z} is not a number", where, "altitude (z)")
