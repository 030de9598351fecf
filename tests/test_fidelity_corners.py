"""Issue 12: waypoints without a hold are flown through within their acceptance radius; stops stay where asked."""

from dataclasses import replace

import numpy as np

from conftest import MISSIONS, failed, fly_args, verdicts
from ground.missionfile import CMD_NAV_WAYPOINT, load, save_plan
from vfc.fly import fly

LOAD = dict(vehicle="slung", load_mass=0.5, load_angles=(1.2, 1.2))


def _lap(report, flight):
    tr = flight.trace.as_dict()
    seq, t = tr["mission_seq"], tr["t"]
    t0, t1 = t[np.argmax(seq >= 3)], t[np.argmax(seq >= 39)]  # first ellipse leg done -> the landing item
    # tracking error over the lap once the initial 69-deg swing has had 10 s (as the seed's "after 10 s")
    on = (t >= max(t0, 10.0)) & (t <= t1)
    err = np.hypot(tr["x"] - tr["sp_x"], tr["y"] - tr["sp_y"])[on]
    return t1 - t0, float(np.sqrt(np.mean(err**2))), float(err.max())


def test_the_payload_ellipse_flies_through_its_vertices_at_least_twice_as_fast_and_as_accurately(tmp_path):
    plan = load(MISSIONS / "payload-ellipse.plan")
    # the same mission with a (1 ms) hold at every vertex: rest-to-rest, as every waypoint used to be flown
    stops = replace(plan, items=[replace(it, param1=0.001) if it.command == CMD_NAV_WAYPOINT else it
                                 for it in plan.items])
    save_plan(stops, tmp_path / "payload-ellipse.plan")  # the plan's vfc block: judged as the ellipse
    through = fly(fly_args("payload-ellipse.plan", **LOAD))
    stopping = fly(fly_args(tmp_path / "payload-ellipse.plan", **LOAD))
    assert not failed(through[0]), failed(through[0])
    lap_t, rms_t, max_t = _lap(*through)
    lap_s, rms_s, max_s = _lap(*stopping)
    assert lap_s >= 2.0 * lap_t
    assert rms_t <= rms_s and max_t <= max_s
    v_t, v_s = verdicts(through[0]), verdicts(stopping[0])
    name = "ellipse: max distance from the set-point"  # the mission's own figure, whole flight
    assert v_t[name]["value"] <= v_s[name]["value"] + 1e-9
    tr = through[1].trace.as_dict()
    on = (tr["mission_seq"] >= 3) & (tr["mission_seq"] <= 37) & (tr["t"] >= 10.0)
    assert np.hypot(tr["vx"], tr["vy"])[on].min() > 0.3  # no stop on the way round (0.5 m/s asked)


def test_the_l_mission_still_stops_at_its_corner():
    report, flight = fly(fly_args("l-flight.plan"))
    assert not failed(report), failed(report)
    tr = flight.trace.as_dict()
    corner = np.hypot(tr["x"] - 5.0, tr["y"]) < 0.05
    assert np.hypot(tr["vx"], tr["vy"])[corner].min() < 0.01  # stopped there (its hold and heading ask for it)
