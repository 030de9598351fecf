"""The mission of a QGC .plan file as MAVLink mission items: for the replay's mission download and the
planned path of the plots. Only what a log needs: SimpleItems (ComplexItems are skipped), no validation
(the ground station validated the plan before upload).
"""

from __future__ import annotations

import json
import math
import os
from dataclasses import dataclass

os.environ.setdefault("MAVLINK20", "1")

from pymavlink.dialects.v20 import common as mav  # noqa: E402

from . import geodesy  # noqa: E402

GLOBAL_FRAMES = {mav.MAV_FRAME_GLOBAL, mav.MAV_FRAME_GLOBAL_RELATIVE_ALT, mav.MAV_FRAME_GLOBAL_INT,
                 mav.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, mav.MAV_FRAME_GLOBAL_TERRAIN_ALT,
                 mav.MAV_FRAME_GLOBAL_TERRAIN_ALT_INT}
RELATIVE_FRAMES = {mav.MAV_FRAME_GLOBAL_RELATIVE_ALT, mav.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
                   mav.MAV_FRAME_GLOBAL_TERRAIN_ALT, mav.MAV_FRAME_GLOBAL_TERRAIN_ALT_INT}  # altitude above home
LOCAL_FRAMES = {mav.MAV_FRAME_LOCAL_NED}  # x, y in metres, sent as 1e4-scaled ints


@dataclass(frozen=True)
class PlanItem:
    seq: int
    command: int
    frame: int
    params: tuple[float, float, float, float]
    x: float
    y: float
    z: float
    autocontinue: int

    @property
    def has_position(self) -> bool:
        return self.frame in GLOBAL_FRAMES and (self.x, self.y) != (0.0, 0.0)

    @property
    def lat(self) -> float:
        return self.x

    @property
    def lon(self) -> float:
        return self.y

    def int_xy(self) -> tuple[int, int]:
        """x and y as MISSION_ITEM_INT carries them."""
        scale = 1e7 if self.frame in GLOBAL_FRAMES else 1e4 if self.frame in LOCAL_FRAMES else 1.0
        return int(round(self.x * scale)), int(round(self.y * scale))


def _num(v: object) -> float:
    return float("nan") if v is None else float(v)  # QGC writes null for NaN


def plan_items(text: str) -> list[PlanItem]:
    """The mission items of a .plan, numbered from 0 as the vehicle stores them (no home item)."""
    doc = json.loads(text)
    items = []
    for obj in doc.get("mission", {}).get("items", []):
        if obj.get("type") != "SimpleItem":
            continue
        p = [_num(v) for v in obj.get("params", [])] + [0.0] * 7
        items.append(PlanItem(len(items), int(obj["command"]), int(obj.get("frame", mav.MAV_FRAME_GLOBAL)), tuple(p[:4]),
                              0.0 if math.isnan(p[4]) else p[4], 0.0 if math.isnan(p[5]) else p[5],
                              0.0 if math.isnan(p[6]) else p[6], int(bool(obj.get("autoContinue", True)))))
    return items


def planned_home(text: str) -> tuple[float, float, float] | None:
    home = json.loads(text).get("mission", {}).get("plannedHomePosition")
    if isinstance(home, list) and len(home) >= 2 and None not in home[:2]:
        return float(home[0]), float(home[1]), float(home[2] or 0.0) if len(home) > 2 else 0.0
    return None


def to_local(lat: float, lon: float, home_lat: float, home_lon: float) -> tuple[float, float]:
    """North, east (m) of a point from home, by PX4's projection (logs.geodesy)."""
    return geodesy.project(home_lat, home_lon, lat, lon)
