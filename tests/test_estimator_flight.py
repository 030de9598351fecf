"""The autopilot on its sensors: `ideal` is today's flight to the bit; otherwise it arms only when the
estimator is ready (PX4's messages), flies on the estimate, and repeats itself per seed."""

import math

import numpy as np
import pytest

from sim import load_vehicle
from sim.layout import S_POS
from sim.sensors import profile
from tests.conftest import fly_args
from vfc.fly import FlyError, fly, prepare
from vfc.flight import Flight
from vfc.params import ParamRegistry

HOME = (47.397742, 8.545594, 488.0)


def test_ideal_profile_is_the_perfect_sensing_flight_to_the_bit(tmp_path):
    a, b = tmp_path / "a.csv", tmp_path / "b.csv"
    ra, _ = fly(fly_args("circle.plan", trace=a))
    rb, fb = fly(fly_args("circle.plan", trace=b, sensors="ideal"))
    assert fb.sensing is None
    assert a.read_bytes() == b.read_bytes()
    assert ra["verdicts"] == rb["verdicts"]


def ready_time(**params) -> tuple[float, list[str]]:
    """Sim time at which arming first succeeds with `default` sensors, and the refusals seen before."""
    reg = ParamRegistry()
    for k, v in params.items():
        reg.set(k, v)
    f = Flight(load_vehicle("f450"), reg, HOME, sensors=profile("default"), sensor_seed=1)
    c = f.ap.commander
    refusals = []
    while f.t < 30.0:
        reply = c.arm()
        if reply.ok:
            return f.t, refusals
        if not refusals or refusals[-1] != reply.reason:
            refusals.append(reply.reason)
        f.run(t_max=f.t + 0.25)
    return math.inf, refusals


def test_arming_is_refused_with_px4_messages_until_aligned_and_gnss_checked_within_10_s():
    t, refusals = ready_time()
    assert t <= 10.0
    assert refusals[0] == "Preflight Fail: ekf2 missing data"  # before the 1 s tilt alignment
    assert "Preflight Fail: GPS fix too low" in refusals  # before the receiver's 2 s lock
    assert refusals[-1] == "Preflight Fail: Estimator not using GPS"  # checks passing, EKF2_REQ_GPS_H running
    # lock (2 s) + EKF2_REQ_GPS_H (5 s) + the 110 ms delay: not before 7 s
    assert t >= 7.0


def test_ekf2_req_gps_h_sets_how_long_gnss_must_pass_before_arming():
    t_short, _ = ready_time(EKF2_REQ_GPS_H=1.0)
    t_long, _ = ready_time(EKF2_REQ_GPS_H=12.0)
    assert 3.0 <= t_short <= 4.0  # 2 s lock, 1 s of checks, the delay and one fix interval
    assert 14.0 <= t_long <= 15.0


def test_the_autopilot_holds_its_estimate_so_the_truth_wanders_with_the_gnss_error():
    """Hovering on `default` sensors, the vehicle keeps its *estimated* position on the set-point;
    its true position is off by the estimate's error (the receiver's slowly wandering error)."""
    flight, _ = prepare(fly_args("hover.plan", sensors="default", seed=2))
    rows = []
    flight.add_task("probe", 10.0, lambda t: rows.append((flight.est().pos, tuple(flight.x[S_POS:S_POS + 3]),
                                                          flight.ap.sp[0])))
    flight.run(t_max=flight.t + 60.0)
    est, true, sp = (np.array([r[i] for r in rows[150:]]) for i in range(3))  # the last 45 s, hovering
    est_err, true_err = est[:, :2] - sp[:, :2], true[:, :2] - sp[:, :2]
    rms = lambda a: float(np.sqrt(np.mean(np.sum(a * a, axis=1))))  # noqa: E731
    assert rms(est_err) < 0.1  # the loops track the estimate (to the ideal flight's few cm)
    assert rms(true_err) > 0.2  # the truth is where GNSS error puts it
    assert rms(true_err - (true[:, :2] - est[:, :2])) < 0.1  # true - sp = (true - est) + the tracking error


@pytest.mark.parametrize("name", ["default", "rtk"])
def test_l_mission_completes_lands_and_disarms_on_sensors(name):
    report, flight = fly(fly_args("l-flight.plan", sensors=name, seed=4))
    v = {x["name"]: x for x in report["verdicts"]}
    assert not flight.crashed
    assert v["mission completed"]["pass"] and v["landed and disarmed itself"]["pass"]


def test_same_seed_same_trace_other_seed_other_trace(tmp_path):
    paths = [tmp_path / f"{i}.csv" for i in range(3)]
    for p, seed in zip(paths, (5, 5, 6)):
        fly(fly_args("circle.plan", sensors="default", seed=seed, trace=p))
    assert paths[0].read_bytes() == paths[1].read_bytes()
    assert paths[0].read_bytes() != paths[2].read_bytes()


def test_an_in_air_start_needs_ideal_sensing():
    with pytest.raises(FlyError, match="needs --sensors ideal"):
        prepare(fly_args("payload-setpoint.plan", vehicle="slung", load_mass=1.0, load_angles=(0.0, -3.14),
                         sensors="default"))
