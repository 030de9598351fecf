"""Geofence shapes from FENCE mission items (MAV_CMD_NAV_FENCE_*), in local metres about home."""

from __future__ import annotations

import math
from dataclasses import dataclass

from ground.missionfile import (
    CMD_FENCE_CIRCLE_EXCLUSION, CMD_FENCE_CIRCLE_INCLUSION, CMD_FENCE_POLYGON_EXCLUSION,
    CMD_FENCE_POLYGON_INCLUSION, CMD_FENCE_RETURN_POINT, MissionItem, global_to_local,
)
from pymavlink.dialects.v20 import common as mav

from . import mission as mi

# ---- geofence shapes (FENCE mission items, MAVLink's MAV_CMD_NAV_FENCE_*) -------------------------------
FENCE_RETURN_POINT, FENCE_POLYGON_INCLUSION, FENCE_POLYGON_EXCLUSION = (
    CMD_FENCE_RETURN_POINT, CMD_FENCE_POLYGON_INCLUSION, CMD_FENCE_POLYGON_EXCLUSION)
FENCE_CIRCLE_INCLUSION, FENCE_CIRCLE_EXCLUSION = CMD_FENCE_CIRCLE_INCLUSION, CMD_FENCE_CIRCLE_EXCLUSION
# global frames; the flat ground makes their altitudes irrelevant here
FENCE_FRAMES = {mav.MAV_FRAME_GLOBAL, mav.MAV_FRAME_GLOBAL_RELATIVE_ALT, mav.MAV_FRAME_GLOBAL_INT,
                mav.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT}


@dataclass(frozen=True)
class FenceShape:
    """An inclusion or exclusion area in local metres: a polygon (n, e) list or a circle."""

    inclusion: bool
    vertices: tuple[tuple[float, float], ...] = ()
    centre: tuple[float, float] = (0.0, 0.0)
    radius: float = 0.0

    def contains(self, n: float, e: float) -> bool:
        if not self.vertices:
            return math.hypot(n - self.centre[0], e - self.centre[1]) <= self.radius
        inside = False
        v = self.vertices
        for (n1, e1), (n2, e2) in zip(v, v[1:] + v[:1]):
            if (e1 > e) != (e2 > e) and n < n1 + (e - e1) * (n2 - n1) / (e2 - e1):
                inside = not inside
        return inside


def fence_from_items(items: list[MissionItem], home) -> list[FenceShape]:
    """Fence shapes from FENCE items; raises MissionError naming the first bad item and its MAV_MISSION code."""
    shapes: list[FenceShape] = []
    polygon: list[tuple[float, float]] = []
    for seq, it in enumerate(items):
        if it.command not in (FENCE_RETURN_POINT, FENCE_POLYGON_INCLUSION, FENCE_POLYGON_EXCLUSION,
                              FENCE_CIRCLE_INCLUSION, FENCE_CIRCLE_EXCLUSION):
            raise mi.MissionError(seq, f"command {it.command} is not a fence item", "MAV_MISSION_UNSUPPORTED")
        if it.frame not in FENCE_FRAMES:
            raise mi.MissionError(seq, f"fence frame {it.frame} is not supported", "MAV_MISSION_UNSUPPORTED_FRAME")
        for value, lim, code in ((it.x, 90.0, "MAV_MISSION_INVALID_PARAM5"),
                                 (it.y, 180.0, "MAV_MISSION_INVALID_PARAM6")):
            if not (math.isfinite(value) and abs(value) <= lim):
                raise mi.MissionError(seq, f"fence position {value} is invalid", code)
        n, e, _ = global_to_local(home, it.x, it.y, 0.0)
        if it.command == FENCE_RETURN_POINT:
            continue
        if it.command in (FENCE_CIRCLE_INCLUSION, FENCE_CIRCLE_EXCLUSION):
            if polygon:
                raise mi.MissionError(seq, "polygon ends before all its vertices", "MAV_MISSION_INVALID_PARAM1")
            if not (math.isfinite(it.param1) and it.param1 > 0):
                raise mi.MissionError(seq, f"circle radius {it.param1} must be positive",
                                  "MAV_MISSION_INVALID_PARAM1")
            shapes.append(FenceShape(it.command == FENCE_CIRCLE_INCLUSION, centre=(n, e), radius=it.param1))
            continue
        count = it.param1
        if not (math.isfinite(count) and count == int(count) and count >= 3):
            raise mi.MissionError(seq, f"polygon vertex count {count} must be 3 or more",
                                  "MAV_MISSION_INVALID_PARAM1")
        if polygon and (it.command != items[seq - 1].command or count != items[seq - 1].param1):
            raise mi.MissionError(seq, "polygon ends before all its vertices", "MAV_MISSION_INVALID_PARAM1")
        polygon.append((n, e))
        if len(polygon) == int(count):
            shapes.append(FenceShape(it.command == FENCE_POLYGON_INCLUSION, vertices=tuple(polygon)))
            polygon = []
    if polygon:
        raise mi.MissionError(len(items) - 1, "the last polygon is incomplete", "MAV_MISSION_INVALID_PARAM1")
    return shapes
