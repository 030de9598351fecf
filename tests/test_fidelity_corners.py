"""Issue 12: waypoints without a hold are flown through within their acceptance radius; stops stay where asked."""

from dataclasses import replace

import numpy as np

from conftest import MISSIONS, failed, fly_args, verdicts
from ground.missionfile import CMD_NAV_WAYPOINT, load, save_plan
from vfc.fly import fly
from vfc.navigator import Est, Navigator
from vfc.params import ParamRegistry

LOAD = dict(vehicle="slung", load_mass=0.5, load_angles=(1.2, 1.2))


def _lap(report, flight):
    tr = flight.trace.as_dict()
    seq, t = tr["mission_seq"], tr["t"]
    t0, t1 = t[np.argmax(seq >= 3)], t[np.argmax(seq >= 39)]  # first ellipse leg done -> the landing item
    # tracking error over the whole lap, its start (the initial 69-deg swing) included
    on = (t >= t0) & (t <= t1)
    err = np.sqrt((tr["x"] - tr["sp_x"]) ** 2 + (tr["y"] - tr["sp_y"]) ** 2 + (tr["z"] - tr["sp_z"]) ** 2)[on]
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
    assert lap_t <= 50.2 / 2.0  # and twice as fast as the lap flown before corners were blended (rest to rest)
    assert rms_t <= rms_s and max_t <= max_s
    # ... and no worse than that old lap's whole-lap figures (0.0289 m RMS, 0.0555 m max, measured with the
    # same plan and load on the trajectory of 3620fee, where every vertex was a full stop)
    assert rms_t <= 0.0289 and max_t <= 0.0555
    v_t, v_s = verdicts(through[0]), verdicts(stopping[0])
    name = "ellipse: max distance from the set-point"  # the mission's own figure, whole flight
    assert v_t[name]["value"] <= v_s[name]["value"] + 1e-9
    tr = through[1].trace.as_dict()
    on = (tr["mission_seq"] >= 3) & (tr["mission_seq"] <= 37) & (tr["t"] >= 10.0)
    assert np.hypot(tr["vx"], tr["vy"])[on].min() > 0.3  # no stop on the way round (0.5 m/s asked)


def _setpoints(mission: str, until_seq: int, dt: float = 0.002):
    """Fly the navigator alone on a mission, the vehicle exactly on its set-point: (t, seq, p, v, a)."""
    plan = load(MISSIONS / mission)
    nav = Navigator(ParamRegistry(), plan.home, [])
    nav.load_mission(plan.items)

    def est(t, p=(0.0, 0.0, 0.0), v=(0.0, 0.0, 0.0)):
        return Est(t, p, v, (1.0, 0.0, 0.0, 0.0), (0.0, 0.0, 0.0), 0.0, 1.0, False)

    nav.start_mission(est(0.0))
    rows, t = [], 0.0
    for n in range(int(600 / dt)):
        t = n * dt
        (p, v, a), _, _ = nav.setpoint(t)
        if n % round(0.05 / dt) == 0:  # the 20 Hz navigator
            nav.update(est(t, p, v), landed=False)
        if nav.current >= until_seq:
            break
        rows.append((t, nav.current, *p, *v, *a))
    return np.array(rows), nav


def test_corners_are_entered_and_left_without_an_acceleration_step():
    """PX4's corner is jerk-limited: through every blended vertex of the ellipse the set-point's
    acceleration is continuous, within MPC_ACC_HOR, and changes no faster than MPC_JERK_AUTO."""
    rows, nav = _setpoints("payload-ellipse.plan", until_seq=39)
    lap = rows[rows[:, 1] >= 2]  # from the leg to the first vertex to the last vertex's stop
    assert lap[-1, 1] == 38 and np.hypot(lap[:, 5], lap[:, 6]).max() > 0.45  # round at about 0.5 m/s
    acc = lap[:, 8:10]
    jerk = np.hypot(*np.diff(acc, axis=0).T) / np.diff(lap[:, 0])
    assert np.hypot(acc[:, 0], acc[:, 1]).max() <= nav.speeds.accel * 1.001
    assert jerk.max() <= nav.speeds.jerk * 1.01  # an acceleration step would be a jerk of (step / 2 ms)
    # the set-point stops nowhere on the way round (the old rest-to-rest lap stopped at all 36 vertices)
    moving = (lap[:, 1] >= 4) & (lap[:, 1] <= 37)
    assert np.hypot(lap[moving, 5], lap[moving, 6]).min() > 0.2
