"""Write the shipped .plan files, so every coordinate in them is reproducible from this script.

Run from the repository root: python3 -m missions.make_missions
Positions are given in metres north/east of home and converted with PX4's projection
(logs.geodesy, through ground.missionfile); all altitudes are relative to home (frame 3) unless stated.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import replace
from pathlib import Path

from ground.missionfile import (
    CMD_CONDITION_YAW,
    CMD_DO_CHANGE_SPEED,
    CMD_NAV_LAND,
    CMD_NAV_LOITER_TIME,
    CMD_NAV_LOITER_TURNS,
    CMD_NAV_TAKEOFF,
    CMD_NAV_WAYPOINT,
    FRAME_GLOBAL_RELATIVE_ALT,
    FRAME_MISSION,
    Mission,
    MissionItem,
    local_to_global,
    save_plan,
)

HOME = (47.397742, 8.545594, 488.0)  # PX4 SITL default home: lat deg, lon deg, m AMSL
NAN = math.nan
SPEED_GROUND = 1.0  # DO_CHANGE_SPEED param1: speed type "ground speed"
YAW_RELATIVE = 1.0  # CONDITION_YAW param4: angle is relative to the current heading
YAW_COUNTER_CLOCKWISE = -1.0  # CONDITION_YAW param3 direction (-1 = counter-clockwise = left)

ELLIPSE_A_M = 2.0  # semi-axis along north
ELLIPSE_B_M = 1.0  # semi-axis along east
ELLIPSE_ALT_M = 1.5
ELLIPSE_STEPS = 36  # 10 degree parameter steps
ELLIPSE_SPEED_M_S = 0.5
ELLIPSE_ACCEPTANCE_M = 0.3


def nav(command: int, north: float, east: float, alt: float, p1: float = 0.0, p2: float = 0.0,
        p3: float = 0.0, p4: float = NAN) -> MissionItem:
    """A NAV item at a point given in metres from home; yaw (p4) NaN = leave it to the autopilot."""
    lat, lon, _ = local_to_global(HOME, north, east, 0.0)
    return MissionItem(0, FRAME_GLOBAL_RELATIVE_ALT, command, 0, 1, p1, p2, p3, p4, lat, lon, alt)


def change_speed(ground_speed: float) -> MissionItem:
    """DO_CHANGE_SPEED as QGC writes it: throttle -1 (no change), absolute speed."""
    return MissionItem(0, FRAME_MISSION, CMD_DO_CHANGE_SPEED, 0, 1, SPEED_GROUND, ground_speed, -1.0, 0.0)


def mission(*items: MissionItem, requirements: str | None = None) -> Mission:
    """A mission from home with the items numbered from 0; QGC's default planning speeds; the requirement set
    (ground.verdicts.REQUIREMENTS) that judges it, declared in the plan's "vfc" block (none: generic verdicts)."""
    numbered = [replace(item, seq=seq) for seq, item in enumerate(items)]
    return Mission(items=numbered, home=HOME, cruise_speed=15.0, hover_speed=5.0,
                   requirements={"requirements": requirements, "limits": {}} if requirements else None)


def hover() -> Mission:
    """Seed 001 mission 1: hover 1 m above ground for 2 minutes."""
    return mission(
        nav(CMD_NAV_TAKEOFF, 0.0, 0.0, 1.0),
        nav(CMD_NAV_LOITER_TIME, 0.0, 0.0, 1.0, p1=120.0, p3=0.0, p4=0.0),
        nav(CMD_NAV_LAND, 0.0, 0.0, 0.0),
        requirements="hover",
    )


def circle() -> Mission:
    """Seed 001 mission 2: circle of radius 2 m at 1 m altitude at 0.5 m/s for at least 1 minute.

    2.5 turns of 2*pi*2 m at 0.5 m/s take 62.8 s. Radius +2 m: positive = clockwise seen from
    above (MAVLink NAV_LOITER_TURNS param3).
    """
    return mission(
        nav(CMD_NAV_TAKEOFF, 0.0, 0.0, 1.0),
        change_speed(0.5),
        nav(CMD_NAV_LOITER_TURNS, 0.0, 0.0, 1.0, p1=2.5, p3=2.0, p4=0.0),
        nav(CMD_NAV_LAND, 0.0, 0.0, 0.0),
        requirements="circle",
    )


L_LEG_M = 5.0
L_AVERAGE_M_S = 1.0
L_ACC_HOR = 3.0  # MPC_ACC_HOR's default, m/s^2
L_JERK = 4.0  # MPC_JERK_AUTO's default, m/s^3
L_DESCENT_M_S = 0.009  # "no more than 1 cm/s", with a 10 % margin for tracking
# each stop: the vehicle settles within 0.5 s of its set-point stopping (issue 8), so 1 s is a stop a
# log shows as one; longer holds only cost energy against seed 001's 50 kJ floor
L_HOLD_S = 1.0
L_MOVING_M_S = 0.01  # a leg lasts while the vehicle moves at 1 cm/s or more (as vfc's report measures it)
# ... but the vehicle trails its set-point's slow start (a jerk-continuous ramp spends 0.4 s below 3 cm/s) and
# its report counts its own 1 cm/s: planned on the set-point's time at >= 3 cm/s, the flown legs average
# 1.011 m/s (f450), 0.982 / 1.014 (slung), 1.014 (enme408); on 1 cm/s they flew 1.04 / 1.019 / 1.053 / 1.04
L_PLAN_MOVING_M_S = 0.03


def l_cruise_speed(leg: float = L_LEG_M, average: float = L_AVERAGE_M_S, accel: float = L_ACC_HOR,
                   jerk: float = L_JERK) -> float:
    """The cruise speed whose rest-to-rest leg, as vfc flies it, averages `average` while moving.

    vfc ramps speed with jerk- and acceleration-limited smooth ramps (vfc.trajectory),
    so a leg takes longer than leg / cruise; bisect for the cruise speed whose
    set-point spends leg / average at >= L_PLAN_MOVING_M_S.
    """
    from vfc.trajectory import leg_time

    lo, hi = average, 3.0 * average
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if leg_time(leg, mid, accel, jerk, L_PLAN_MOVING_M_S) > leg / average else (lo, mid)
    return hi


def l_flight() -> Mission:
    """Seed 001 mission 3: 5 m north, stop, yaw 90 deg left, 5 m west, stop, land vertically.

    The cruise speed (1.358 m/s) makes each 5 m leg average 1.0 m/s while moving, with its
    jerk-limited ramps; the descent speed (DO_CHANGE_SPEED type 3) sets the landing.
    """
    return mission(
        nav(CMD_NAV_TAKEOFF, 0.0, 0.0, 1.0, p4=0.0),
        change_speed(round(l_cruise_speed(), 3)),
        nav(CMD_NAV_WAYPOINT, 5.0, 0.0, 1.0, p1=L_HOLD_S, p4=0.0),
        MissionItem(0, FRAME_MISSION, CMD_CONDITION_YAW, 0, 1,
                    90.0, 0.0, YAW_COUNTER_CLOCKWISE, YAW_RELATIVE),
        nav(CMD_NAV_WAYPOINT, 5.0, -5.0, 1.0, p1=L_HOLD_S, p4=270.0),
        MissionItem(0, FRAME_MISSION, CMD_DO_CHANGE_SPEED, 0, 1, 3.0, L_DESCENT_M_S, -1.0, 0.0),
        nav(CMD_NAV_LAND, 5.0, -5.0, 0.0),
        requirements="l-flight",
    )


def payload_setpoint() -> Mission:
    """Seed 000 static set-point: hold 1 m north, 1 m east, 2 m up for 30 s."""
    return mission(
        nav(CMD_NAV_TAKEOFF, 0.0, 0.0, 1.0),
        nav(CMD_NAV_WAYPOINT, 1.0, 1.0, 2.0),
        nav(CMD_NAV_LOITER_TIME, 1.0, 1.0, 2.0, p1=30.0, p4=0.0),
        nav(CMD_NAV_LAND, 1.0, 1.0, 0.0),
        requirements="payload-setpoint",
    )


def ellipse_point(k: int) -> tuple[float, float]:
    """(north, east) of vertex k: counter-clockwise seen from above, starting at the north vertex."""
    theta = 2.0 * math.pi * (k % ELLIPSE_STEPS) / ELLIPSE_STEPS
    return ELLIPSE_A_M * math.cos(theta), -ELLIPSE_B_M * math.sin(theta)


def payload_ellipse() -> Mission:
    """Seed 000 elliptical trajectory: one lap of a 2 m x 1 m ellipse about home at 1.5 m.

    36 equal parameter steps give 37 waypoints; the last one is the start vertex again.
    """
    laps = [nav(CMD_NAV_WAYPOINT, *ellipse_point(k), ELLIPSE_ALT_M, p2=ELLIPSE_ACCEPTANCE_M)
            for k in range(ELLIPSE_STEPS + 1)]
    return mission(
        nav(CMD_NAV_TAKEOFF, 0.0, 0.0, ELLIPSE_ALT_M),
        change_speed(ELLIPSE_SPEED_M_S),
        *laps,
        nav(CMD_NAV_LAND, 0.0, 0.0, 0.0),
        requirements="payload-ellipse",
    )


MISSIONS: dict[str, Callable[[], Mission]] = {
    "hover.plan": hover,
    "circle.plan": circle,
    "l-flight.plan": l_flight,
    "payload-setpoint.plan": payload_setpoint,
    "payload-ellipse.plan": payload_ellipse,
}


def main() -> None:
    here = Path(__file__).resolve().parent
    for filename, build in MISSIONS.items():
        save_plan(build(), here / filename)
        print(here / filename)


if __name__ == "__main__":
    main()
