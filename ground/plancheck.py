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


def requirements(plan: Mission, name: str, override: str | None = None) -> dict:
    """The requirements a flight of this plan is judged by (ground.verdicts.resolve), or MissionFileError."""
    from .verdicts import RequirementsError, resolve

    try:
        return resolve(plan.requirements, override, name)
    except RequirementsError as exc:
        raise MissionFileError(name, str(exc).removeprefix(f"{name}: ")) from None


FAR_FIRST_WAYPOINT_M = 10_000.0  # a first waypoint this far from home is almost certainly a typo


def vehicle_check(plan: Mission, name: str) -> list[str]:
    """The vfc vehicle's own mission validation (vfc.mission.validate with default parameters), offline;
    raises MissionFileError for what it would refuse; returns warnings (a first waypoint kilometres away)."""
    from vfc.mission import MissionError, target_of, validate
    from vfc.params import ParamRegistry

    home = plan.home or (47.397742, 8.545594, 488.0)
    try:
        validate(plan.items, home, ParamRegistry())
    except MissionError as exc:
        raise MissionFileError(name, f"the vehicle would refuse it ({exc.result}): {exc}") from None
    warnings = []
    for it in plan.items:  # the first position kilometres away: the vehicle would fly there until its battery
        t = target_of(it, home)
        if it.command < CMD_NAV_LAST and it.command != CMD_NAV_RETURN_TO_LAUNCH and math.isfinite(t.north):
            dist = math.hypot(t.north, t.east)
            if dist > FAR_FIRST_WAYPOINT_M:
                warnings.append(f"{name}: item {it.seq}: warning: first waypoint {dist / 1000:.0f} km from home "
                                f"(is the home position or a coordinate wrong?)")
                break
    return warnings
