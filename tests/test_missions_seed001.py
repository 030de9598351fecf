"""Seed 001's three missions (ER3), flown headless on the F450, judged on the measured trace."""

import numpy as np
import pytest

from conftest import failed, verdicts


def test_hover_mission_holds_1m_within_1cm_and_leaves_the_energy_the_power_model_integrates(flown):
    report, flight = flown("hover.plan")
    v = verdicts(report)
    assert not failed(report), failed(report)
    assert v["hover: altitude error after the climb settles"]["value"] < 0.01
    assert v["hover: horizontal drift"]["value"] < 0.01
    assert v["hover: duration"]["value"] >= 120.0
    assert report["energy_left_j"] > 50e3
    # energy left = E0 - integral of the battery power, recomputed here from the trace
    tr = flight.trace.as_dict()
    integrated = tr["energy_j"][0] - np.trapezoid(tr["power_w"], tr["t"])
    assert report["energy_left_j"] == pytest.approx(integrated, rel=1e-4)
    # momentum theory over the figure of merit at the home's ISA density: seed 001's ideal 50.7 W
    # becomes 50.7 / FM (0.70) * sqrt(rho0 / rho) at 488 m = 74.1 W of shaft power (the battery
    # delivers a little more); the seed's own figure is `vfc sim-check --case hover` (seed-ideal model)
    hovering = (tr["t"] > 20) & (tr["t"] < 100)
    assert np.median(tr["power_w"][hovering]) == pytest.approx(50.7 / 0.70 * (1.225 / 1.1686) ** 0.5, rel=0.02)


def test_circle_mission_radius_rms_under_1cm_speed_within_5cm_s(flown):
    report, flight = flown("circle.plan")
    v = verdicts(report)
    assert not failed(report), failed(report)
    assert v["circle: radius error RMS"]["value"] <= 0.01
    assert v["circle: altitude peak error"]["value"] <= 0.05
    assert v["circle: ground speed error vs 0.5 m/s after the first 5 s"]["value"] <= 0.05
    assert v["circle: duration"]["value"] >= 60.0
    # the circle is flown clockwise seen from above (positive NAV_LOITER_TURNS radius)
    tr = flight.trace.as_dict()
    w = (tr["t"] > 20) & (tr["t"] < 60)
    heading = np.unwrap(np.arctan2(tr["y"][w], tr["x"][w]))
    assert heading[-1] > heading[0]


def test_l_mission_legs_turn_and_landing_meet_seed_001(flown):
    report, flight = flown("l-flight.plan")
    v = verdicts(report)
    assert not failed(report), failed(report)
    for leg in (1, 2):
        assert abs(v[f"leg {leg}: length between stops"]["value"] - 5.0) <= 0.05
        assert abs(v[f"leg {leg}: average speed while moving"]["value"] - 1.0) <= 0.05
    assert abs(v["yaw change between the legs (left is negative)"]["value"] + 90.0) <= 1.0
    assert v["final descent: vertical speed, max"]["value"] <= 0.01
    assert v["touchdown vertical speed"]["value"] <= 0.01
    assert v["landing point vs the last stop"]["value"] <= 0.10
    assert not flight.ap.armed
    tr = flight.trace.as_dict()
    assert tr["x"][-1] == pytest.approx(5.0, abs=0.1) and tr["y"][-1] == pytest.approx(-5.0, abs=0.1)


def test_same_seed_gives_the_same_report_to_the_bit(flown):
    a, _ = flown("l-flight.plan", gust=0.3, drag=0.2, seed=11)
    b, _ = flown("l-flight.plan", gust=0.3, drag=0.2, seed=11, timeout=1199.0)  # a second, independent run
    c, _ = flown("l-flight.plan", gust=0.3, drag=0.2, seed=12)
    strip = lambda r: {k: val for k, val in r.items() if k not in ("wall_time_s", "realtime_factor")}  # noqa: E731
    assert strip(a) == strip(b)
    assert strip(a)["verdicts"] != strip(c)["verdicts"]
