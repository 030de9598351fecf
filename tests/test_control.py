"""The controller's parts in isolation: trajectories, mixer, attitude error, scheduler, live gains."""

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from sim import load_vehicle
from vfc.clock import Scheduler, Task
from vfc.control.attitude import AttitudeGains, rate_setpoint
from vfc.control.mixer import MixerConfig, mix
from vfc.control.position import attitude_from_thrust
from vfc.flight import Flight
from vfc.params import ParamRegistry
from vfc.trajectory import Circle, Line, Profile, YawMove

F450 = load_vehicle("f450")
MIXER = MixerConfig.from_allocation(F450.allocation(), F450.rotors.w_min, F450.rotors.w_max)


@pytest.mark.parametrize("length,speed,accel,jerk", [(5.0, 1.3, 3.0, 4.0), (0.2, 2.0, 3.0, 4.0), (30, 5, 3, 80)])
def test_profile_respects_speed_acceleration_and_jerk_limits_and_ends_at_rest(length, speed, accel, jerk):
    p = Profile.plan(length, speed, accel, jerk)
    t = np.linspace(0, p.duration, 20001)
    s, v, a = np.array([p.sample(x) for x in t]).T
    dt = t[1] - t[0]
    assert s[-1] == pytest.approx(length, abs=1e-12) and v[-1] == 0.0
    assert v.max() <= speed + 1e-9 and np.abs(a).max() <= accel + 1e-9
    assert np.abs(np.diff(a) / dt).max() <= jerk * 1.001
    np.testing.assert_allclose(np.diff(s) / dt, (v[1:] + v[:-1]) / 2, atol=1e-6)  # v is ds/dt


def test_circle_segment_holds_exact_radius_and_speed():
    c = Circle((1.0, -2.0), -1.0, 2.0, 0.5, 1.0, 0.3, 2.5, 3.0, 4.0)
    for t in np.linspace(2.0, c.duration - 2.0, 50):
        p, v, a = c.sample(t)
        assert math.hypot(p[0] - 1.0, p[1] + 2.0) == pytest.approx(2.0, abs=1e-12)
        assert math.hypot(v[0], v[1]) == pytest.approx(0.5, abs=1e-12)
        assert math.hypot(a[0], a[1]) == pytest.approx(0.5**2 / 2.0, abs=1e-12)  # centripetal only
    assert c.duration == pytest.approx(2.5 * 2 * math.pi * 2.0 / 0.5 + (c.profile.t_ramp + c.profile.t_down) / 2)


def test_line_respects_the_vertical_speed_limit():
    line = Line((0, 0, 0), (0, 0, -10), 5.0, 1.5, 1.0, 3.0, 4.0)
    speeds = [abs(line.sample(t)[1][2]) for t in np.linspace(0, line.duration, 500)]
    assert max(speeds) == pytest.approx(1.5, abs=1e-9)


def test_yaw_move_turns_left_by_90_degrees_at_the_rate_limit():
    move = YawMove(0.0, -math.pi / 2, math.radians(60))
    rates = [move.sample(t)[1] for t in np.linspace(0, move.duration, 1001)]
    assert move.sample(move.duration)[0] == pytest.approx(-math.pi / 2)
    assert min(rates) == pytest.approx(-math.radians(60), rel=1e-4)


@settings(max_examples=300, deadline=None)
@given(st.floats(0, 40), st.floats(-3, 3), st.floats(-3, 3), st.floats(-3, 3))
def test_mixer_never_leaves_the_motor_limits(thrust, u1, u2, u3):
    w = mix(thrust, (u1, u2, u3), MIXER)
    assert all(F450.rotors.w_min - 1e-9 <= x <= F450.rotors.w_max + 1e-9 for x in w)


def test_mixer_is_exact_when_nothing_saturates():
    a = F450.allocation()
    w = np.array(mix(9.0, (0.02, -0.01, 0.03), MIXER))
    produced = a @ w**2
    expected = [9.0, 0.02 * MIXER.torque_max[0], -0.01 * MIXER.torque_max[1], 0.03 * MIXER.torque_max[2]]
    np.testing.assert_allclose(produced, expected, rtol=1e-9, atol=1e-12)


def test_mixer_gives_roll_priority_over_yaw_and_thrust_when_saturated():
    a = F450.allocation()
    w = np.array(mix(4 * F450.rotors.k_thrust * 600**2, (0.3, 0.0, 1.0), MIXER))
    produced = a @ w**2
    assert produced[1] == pytest.approx(0.3 * MIXER.torque_max[0], rel=1e-9)  # roll delivered in full
    assert -1e-9 <= produced[3] < 1.0 * MIXER.torque_max[2]  # yaw cut to what fits
    assert produced[0] < 4 * F450.rotors.k_thrust * 600**2 + 1e-9  # thrust gave way


def test_attitude_error_gives_the_matching_rate_and_none_when_aligned():
    g = AttitudeGains(6.0, 6.0, 3.0, (3.0, 3.0, 2.0), 1.0)
    q = attitude_from_thrust((0.0, 0.0, -9.81), 0.0)
    assert rate_setpoint(q, q, 0.0, g) == pytest.approx((0, 0, 0), abs=1e-12)
    roll = (math.cos(0.05), math.sin(0.05), 0.0, 0.0)  # 0.1 rad of roll
    p, qr, r = rate_setpoint(q, roll, 0.0, g)
    assert p == pytest.approx(6.0 * 2 * math.sin(0.05), rel=1e-9) and qr == pytest.approx(0) and r == pytest.approx(0)


def test_scheduler_runs_each_loop_at_its_rate_on_simulated_time():
    counts = {}
    tasks = [Task(n, r, lambda t, n=n: counts.__setitem__(n, counts.get(n, 0) + 1))
             for n, r in (("rate", 400), ("attitude", 250), ("position", 50), ("navigator", 20))]
    sch = Scheduler(1000.0, tasks)
    k = 0
    while k < 1000:
        k = sch.next_tick()
        if k >= 1000:
            break
        sch.run_due(k)
    assert counts == {"rate": 400, "attitude": 250, "position": 50, "navigator": 20}


def test_a_parameter_set_changes_the_live_gains():
    params = ParamRegistry()
    flight = Flight(F450, params, (47.4, 8.5, 400.0))
    params.set("MPC_XY_P", 1.5)
    params.set("MC_ROLLRATE_P", 0.2)
    assert flight.ap.pos_gains.xy_p == pytest.approx(1.5)
    assert flight.ap.rate_gains.p[0] == pytest.approx(0.2)


def test_the_compiled_inner_loops_fly_exactly_as_the_scheduler_ticks_them_one_by_one():
    """Flight.run flies the attitude and rate loops compiled between Python ticks; with those two tasks
    replaced by plain Python calls it ticks them one by one: the L mission's take-off, first leg and
    turn must come out the same to the last bit (same laws, same order, same physics batches)."""
    import sys
    from pathlib import Path

    sys.path.insert(0, str(Path(__file__).parent))
    from conftest import fly_args

    from vfc.fly import prepare

    fast, _ = prepare(fly_args("l-flight.plan"))
    slow, _ = prepare(fly_args("l-flight.plan"))
    sch = slow.scheduler
    sch.tasks[2].fn = lambda t: slow.ap.attitude_task(slow.est())
    sch.tasks[3].fn = lambda t: slow.ap.rate_task(slow.est(), 1.0 / 400)
    assert fast._compiled_inner() and not slow._compiled_inner()
    for f in (fast, slow):
        f.run(t_max=40.0)
    assert fast.scheduler.achieved_rates() == slow.scheduler.achieved_rates()
    assert fast.ap.motor == slow.ap.motor and fast.ap.nav.current == slow.ap.nav.current >= 2
    np.testing.assert_array_equal(fast.x, slow.x)
    for col in ("x", "y", "z", "roll", "pitch", "yaw", "w1", "w4", "energy_j"):
        np.testing.assert_array_equal(fast.trace.array(col), slow.trace.array(col))
    assert np.ptp(fast.trace.array("x")) > 4.0  # it flew the leg, not only a hover
