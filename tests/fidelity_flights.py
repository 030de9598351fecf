"""Shared flights for the fidelity tests (issue 12): plans written on the fly, true-state traces."""

from __future__ import annotations

import math
import sys
from pathlib import Path

import numpy as np

from ground.missionfile import (
    CMD_NAV_LAND, CMD_NAV_LOITER_TIME, CMD_NAV_LOITER_TURNS, CMD_NAV_TAKEOFF, CMD_NAV_WAYPOINT, save_plan,
)

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))
from missions.make_missions import change_speed, mission, nav  # noqa: E402

TKO, WP, LAND, LOITER, TURNS = CMD_NAV_TAKEOFF, CMD_NAV_WAYPOINT, CMD_NAV_LAND, CMD_NAV_LOITER_TIME, CMD_NAV_LOITER_TURNS


def square100():
    """Take off to 20 m, 12 m/s, a 100 m square, land (the controls review's square100)."""
    return mission(nav(TKO, 0, 0, 20), change_speed(12), nav(WP, 100, 0, 20), nav(WP, 100, 100, 20),
                   nav(WP, 0, 100, 20), nav(WP, 0, 0, 20), nav(LAND, 0, 0, 0))


def leg100():
    return mission(nav(TKO, 0, 0, 10), nav(WP, 100, 0, 10), nav(LAND, 100, 0, 0))


def climb30():
    return mission(nav(TKO, 0, 0, 30), nav(LOITER, 0, 0, 30, p1=10), nav(LAND, 0, 0, 0))


def orbit2(speed: float = 5.0):
    """Two turns of a 2 m orbit asked at `speed` (5 m/s needs 12.5 m/s^2: beyond g tan 45 deg)."""
    return mission(nav(TKO, 0, 0, 10), change_speed(speed), nav(TURNS, 0, 0, 10, p1=2, p3=2),
                   nav(LAND, 0, 0, 0))


def write(plan, tmp_path: Path, name: str) -> Path:
    path = tmp_path / f"{name}.plan"
    save_plan(plan, path)
    return path


def tilt_deg(tr: dict) -> np.ndarray:
    """Angle between body z and the vertical, deg."""
    return np.degrees(np.arccos(np.clip(np.cos(tr["roll"]) * np.cos(tr["pitch"]), -1.0, 1.0)))


def collective_fraction(tr: dict, vehicle) -> np.ndarray:
    """Collective thrust over the airframe's full-throttle thrust, from the rotor speeds."""
    w2 = sum(tr[f"w{i}"] ** 2 for i in range(1, 5))
    return w2 / (4.0 * vehicle.rotors.w_max**2)


def wrap_deg(a):
    return (np.asarray(a) + 180.0) % 360.0 - 180.0


__all__ = ["square100", "leg100", "climb30", "orbit2", "write", "tilt_deg", "collective_fraction", "wrap_deg",
           "math"]
