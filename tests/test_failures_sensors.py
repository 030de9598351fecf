"""Issue 9, acceptance 3, 4 and 5: GNSS, barometer, compass, gyro and accelerometer faults with `--sensors default`.

Headless flights (`vfc fly` in process) with `--fail` scripts; every figure is measured on the true state.
- GNSS OFF at the far end of the L mission's first leg, 20 seeds: the vehicle keeps its set-point within 2 m
  while the EKF dead-reckons, the position is declared invalid EKF2_NOAID_TOUT after the last fused fix, the
  position-loss failsafe lands it blind, with no crash.
- GNSS WRONG (a 20 m jump, then 0.2 m/s drift) mid-circle for 10 s: the gates reject it (the true track moves
  less than 1 m against the same flight without the fault), a glitch STATUSTEXT appears, the mission completes.
- Baro OFF in a 10 m hover: the height is held within 0.5 m on GNSS height. Compass OFF: the L mission
  completes, the heading error is reported. Gyro OFF, accelerometer OFF: the estimator stops, the vehicle
  falls and the crash is recorded, with a finite state and a bounded run.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from conftest import fly_args, verdicts
from fidelity_flights import LAND, LOITER, TKO, mission, nav, write
from vfc.failures import parse_fail
from vfc.fly import fly

SEEDS = range(20)
NOAID = 5.0  # EKF2_NOAID_TOUT's default, s


def _at(reactions: list[str], what: str) -> float:
    return next(float(r.split(" s:")[0]) for r in reactions if what in r)


def _fly(mission_path, spec: str, seed: int = 0, **kw):
    return fly(fly_args(mission_path, sensors="default", seed=seed, fail=[parse_fail(spec)] if spec else None, **kw))


def test_gnss_off_dead_reckons_then_lands_blind_on_every_seed():
    rows = []
    for seed in SEEDS:
        report, flight = _fly("l-flight.plan", "gps:off@item=2", seed)
        (fault,) = report["failures"]
        stopped = _at(fault["reaction"], "GNSS data fusion stopped")
        lost = _at(fault["reaction"], "position invalid")
        assert "blind land" in next(r for r in fault["reaction"] if "position invalid" in r)
        tr = flight.trace.as_dict()
        window = (tr["t"] >= fault["t"]) & (tr["t"] <= lost)
        err = np.hypot(tr["x"][window] - tr["sp_x"][window], tr["y"][window] - tr["sp_y"][window])
        texts = [e.text for e in flight.ap.events if e.kind == "status"]
        rows.append((seed, stopped - fault["t"], lost - fault["t"], float(err.max()), report["outcome"]))
        assert "Failsafe: blind land" in texts and "GNSS data fusion stopped" in texts
        assert NOAID - 0.5 <= lost - fault["t"] <= NOAID + 1.0, rows[-1]
        assert err.max() <= 2.0, rows[-1]
        assert not report["crashed"] and report["outcome"]["result"] == "landed", rows[-1]
        assert not flight.ap.armed
    for seed, detect, lost, err, outcome in rows:
        print(f"seed {seed:2d}: fusion stopped after {detect:.2f} s, position invalid after {lost:.2f} s, "
              f"worst set-point error {err:.2f} m, landed {outcome['position_error_m']:.2f} m from its estimate")


def test_gnss_wrong_is_rejected_by_the_gates_and_the_mission_goes_on():
    clean, fc = _fly("circle.plan", "")
    report, fw = _fly("circle.plan", "gps:wrong@20-30")
    wrong, ok = report["failures"]
    assert (wrong["type"], ok["type"]) == ("wrong", "ok")
    assert any("GPS glitch" in r for r in wrong["reaction"])
    assert any(e.text.startswith("GPS glitch") for e in fw.ap.events if e.kind == "status")
    a, b = fc.trace.as_dict(), fw.trace.as_dict()
    n = min(len(a["t"]), len(b["t"]))
    moved = np.hypot(a["x"][:n] - b["x"][:n], a["y"][:n] - b["y"][:n])
    print(f"true track moved {moved.max():.3f} m at most")
    assert moved.max() < 1.0
    assert verdicts(report)["mission completed"]["pass"] and not report["crashed"]
    assert not any("position invalid" in r for r in wrong["reaction"] + ok["reaction"])


@pytest.fixture(scope="module")
def hover10(tmp_path_factory):
    plan = mission(nav(TKO, 0, 0, 10), nav(LOITER, 0, 0, 10, p1=40), nav(LAND, 0, 0, 0))
    return write(plan, tmp_path_factory.mktemp("hover"), "hover10")


def test_baro_off_holds_height_on_gnss(hover10):
    report, flight = _fly(hover10, "baro:off@item=1")
    (fault,) = report["failures"]
    tr = flight.trace.as_dict()
    window = (tr["t"] >= fault["t"] + 2.0) & (tr["t"] <= fault["t"] + 35.0)
    height_err = np.abs(tr["z"][window] - tr["sp_z"][window])
    print(f"baro off: height error on GNSS at most {height_err.max():.3f} m")
    assert height_err.max() <= 0.5
    assert not report["crashed"] and report["outcome"]["result"] == "landed"


def test_compass_off_completes_the_mission_and_reports_the_heading_error():
    report, flight = _fly("l-flight.plan", "mag:off@5")
    assert verdicts(report)["mission completed"]["pass"] and not report["crashed"]
    (fault,) = report["failures"]
    assert 1.0 < _at(fault["reaction"], "compass lost") - fault["t"] < 1.2  # the warning, 1 s without samples
    assert "Compass Sensor 0 missing" in [e.text for e in flight.ap.events if e.kind == "status"]
    heading = report["outcome"]["heading_error_deg"]
    print(f"compass off: heading error at the end {heading:+.2f} deg")
    assert math.isfinite(heading) and abs(heading) < 30.0


@pytest.mark.parametrize("unit", ["gyro", "accel"])
def test_imu_loss_crashes_and_is_recorded(hover10, unit):
    report, flight = _fly(hover10, f"{unit}:off@item=1", timeout=200.0)
    (fault,) = report["failures"]
    assert report["crashed"] and report["outcome"]["result"] == "crashed", report["outcome"]
    assert not verdicts(report)["no crash"]["pass"]
    assert flight.t < fault["t"] + 60.0  # the run ended with the crash, not at the timeout
    assert np.all(np.isfinite(flight.x)) and np.all(np.isfinite(flight.trace.array("z")))
    assert any(e.text.startswith("Crash detected") for e in flight.ap.events if e.kind == "status")


@pytest.mark.parametrize("unit,ftype", [(0, 1), (0, 2), (0, 8), (1, 1), (1, 2), (1, 8), (2, 1), (2, 2), (3, 1),
                                        (3, 2), (4, 1), (4, 2), (4, 4), (4, 5), (4, 6), (4, 7), (7, 1), (7, 2)])
def test_ok_restores_the_unit_and_the_estimator_reconverges(unit, ftype):
    """On the ground, aligned (`--sensors rtk`: every sensor), a fault for 3 s, then OK: every test ratio
    the estimator reports is below 1 again within 10 s."""
    from sim import load_vehicle
    from vfc.estimator.onboard import choose_profile
    from vfc.flight import Flight
    from vfc.params import ParamRegistry

    params = ParamRegistry()
    params.set("SYS_FAILURE_EN", 1)
    flight = Flight(load_vehicle("f450"), params, sensors=choose_profile("rtk", params), sensor_seed=3)
    flight.run(until=lambda f: not f.sensing.preflight_failure(), t_max=60.0)
    st = flight.sensing.ekf.status
    assert flight.failures.inject(unit, ftype, 0).result == "accepted"
    flight.run(t_max=flight.t + 3.0)
    assert flight.failures.inject(unit, 0, 0).result == "accepted"
    t_ok = flight.t

    def converged(f) -> bool:
        ratios = (st.vel_test_ratio, st.pos_test_ratio, st.hgt_test_ratio, st.hdg_test_ratio, st.rng_test_ratio)
        return max(ratios) < 1.0 and f.sensing.ekf.t - t_ok > 1.0

    flight.run(until=converged, t_max=t_ok + 10.0)
    assert converged(flight), (unit, ftype, st)
    assert np.all(np.isfinite(flight.sensing.ekf.P))
    assert not flight.failures.active


@pytest.mark.parametrize("seed", [1, 3])
def test_accel_stuck_then_ok_reconverges_for_good_whatever_sample_freezes(seed):
    """Accelerometer STUCK for 3 s on the ground, then OK, started at six instants 0.35 s apart: the frozen
    sample differs each time (one in five, learned as tilt, held the GNSS position out of rtk's gate for 12 s
    before the filter flagged a stale accelerometer). Flagged stale, and handled as clipped, every test ratio
    is below 1 for good within 10 s of the OK, and the flag clears with the fault."""
    from sim import load_vehicle
    from vfc.estimator.onboard import choose_profile
    from vfc.flight import Flight
    from vfc.params import ParamRegistry

    late = []
    for pre in (0.0, 0.35, 0.7, 1.05, 1.4, 1.75):
        params = ParamRegistry()
        params.set("SYS_FAILURE_EN", 1)
        flight = Flight(load_vehicle("f450"), params, sensors=choose_profile("rtk", params), sensor_seed=seed)
        flight.run(until=lambda f: not f.sensing.preflight_failure(), t_max=60.0)
        flight.run(t_max=flight.t + pre)
        st = flight.sensing.ekf.status
        assert flight.failures.inject(1, 2, 0).result == "accepted"
        flight.run(t_max=flight.t + 3.0)
        assert st.accel_stale
        assert flight.failures.inject(1, 0, 0).result == "accepted"
        t_ok, bad = flight.t, []
        while flight.t < t_ok + 15.0:
            flight.run(t_max=flight.t + 0.05)
            if max(st.vel_test_ratio, st.pos_test_ratio, st.hgt_test_ratio, st.rng_test_ratio) >= 1.0:
                bad.append(flight.t - t_ok)
        assert not st.accel_stale
        late.append(bad[-1] if bad else 0.0)
    print(f"seed {seed}: ratios below 1 for good from {max(late):.2f} s after the OK at the latest")
    assert max(late) < 10.0, late


def test_scripted_gnss_off_repeats_for_a_seed_and_matches_the_command_path():
    from vfc.fly import prepare

    a, fa = _fly("l-flight.plan", "gps:off@30", seed=7)
    b, fb = _fly("l-flight.plan", "gps:off@30", seed=7)
    assert a["failures"] == b["failures"] and a["outcome"] == b["outcome"]
    assert np.array_equal(fa.trace.array("x"), fb.trace.array("x"))
    flight, _ = prepare(fly_args("l-flight.plan", sensors="default", seed=7, param=[("SYS_FAILURE_EN", 1.0)]))
    flight.run(until=lambda f: f.t >= 30.0, t_max=60.0)
    assert flight.failures.inject(4, 1, 0).result == "accepted"
    flight.run(until=lambda f: not f.ap.armed, t_max=flight.t + 60.0)
    (cmd,) = flight.failures.summary()
    (scr,) = a["failures"]
    assert cmd["t"] == scr["t"] and cmd["reaction"] == scr["reaction"], (cmd, scr)


def test_imu_drift_grows_the_bias_linearly_and_the_estimator_follows_it():
    """Gyro DRIFT (beyond PX4): every IMU sample's rates are off by VFC_FAIL_GYR_DRF x (t - t0) on each axis,
    exactly (same seed with and without the fault); at rest the EKF's gyro bias estimate moves towards it,
    lagging the ramp (its bias model is a random walk: EKF2_GYR_B_NOISE)."""
    from sim import load_vehicle
    from sim.sensors.layout import I_GYRO, I_T
    from vfc.estimator.onboard import choose_profile
    from vfc.flight import Flight
    from vfc.params import ParamRegistry

    def grounded(drift: bool):
        params = ParamRegistry()
        params.set("SYS_FAILURE_EN", 1)
        f = Flight(load_vehicle("f450"), params, sensors=choose_profile("default", params), sensor_seed=5)
        f.run(until=lambda fl: not fl.sensing.preflight_failure(), t_max=60.0)
        f.run(t_max=f.t + 1.0)
        samples = []
        real_imu = f.sensing.sensors.imu

        def tap(x0, x1):
            s = real_imu(x0, x1)
            samples.append(s.copy())
            return s

        f.sensing.sensors.imu = tap
        t0 = f.t
        if drift:
            assert f.failures.inject(0, 8, 0).result == "accepted"
        f.run(t_max=t0 + 20.0)
        return f, np.array(samples), t0

    clean, a, _ = grounded(False)
    drifting, b, t0 = grounded(True)
    rate = drifting.params.get("VFC_FAIL_GYR_DRF")
    expect = rate * np.clip(b[:, I_T] - t0, 0.0, None)
    for axis in range(3):
        assert np.allclose(b[:, I_GYRO + axis] - a[:, I_GYRO + axis], expect, atol=1e-12)
    injected = rate * 20.0
    est = drifting.sensing.gyro_bias - clean.sensing.gyro_bias
    print(f"gyro drift: injected bias {injected:.4f} rad/s, estimated {est}")
    assert np.all((est > 0.0) & (est < injected)), est


def test_gnss_slow_and_intermittent_degrade_without_losing_the_position():
    """Beyond PX4: GNSS SLOW (1 Hz fixes) and INTERMITTENT (2 s on, 2 s off) for 30 s of the circle: the
    fixes the estimator gets follow the pattern, the position stays valid (the gaps are shorter than
    EKF2_NOAID_TOUT), fusion stopped/started is announced for the gaps, and the mission completes."""
    from vfc.fly import prepare

    for spec, expect in (("gps:slow@10-40", "slow"), ("gps:intermittent@10-40", "intermittent")):
        flight, _ = prepare(fly_args("circle.plan", sensors="default", seed=2, fail=[parse_fail(spec)]))
        arrivals = []
        real = flight.sensing.ekf.gnss

        def tap(s, now, real=real, arrivals=arrivals):
            arrivals.append(now)
            return real(s, now)

        flight.sensing.ekf.gnss = tap
        flight.run(until=lambda f: f.ap.nav.mission_finished and not f.ap.armed, t_max=200.0)
        t = np.array(arrivals)
        window = t[(t > 11.0) & (t < 39.0)]
        gaps = np.diff(window)
        reactions = flight.failures.summary()[0]["reaction"]
        assert not any("position invalid" in r for r in reactions), reactions
        assert flight.ap.nav.mission_finished and not flight.crashed
        if expect == "slow":
            assert np.all(np.abs(gaps - 1.0) < 0.06), gaps  # one fix a second (the receiver's 5 Hz grid)
            assert not any("stopped" in r for r in reactions)
        else:
            assert 1.9 < gaps.max() < 2.3 and np.median(gaps) < 0.25, gaps
            assert sum("GNSS data fusion stopped" in r for r in reactions) >= 5
            assert sum("GNSS data fusion started" in r for r in reactions) >= 5
        print(f"{spec}: {len(window)} fixes in 28 s, longest gap {gaps.max():.2f} s")


def test_gnss_delayed_adds_its_delay_to_every_fix():
    """Beyond PX4: GNSS DELAYED for 30 s of the circle. Each fix reaches the estimator VFC_FAIL_GPS_DLY (0.5 s)
    later than normal, rounded up to the receiver's next 5 Hz arrival (0.6 s), still stamped with its own time
    of validity and still at 5 Hz; the estimator, expecting EKF2_GPS_DELAY, keeps a valid position and the
    mission completes."""
    from sim.sensors.layout import G_T
    from vfc.fly import prepare

    flight, _ = prepare(fly_args("circle.plan", sensors="default", seed=2, fail=[parse_fail("gps:delayed@10-40")]))
    ages = []
    real = flight.sensing.ekf.gnss

    def tap(s, now):
        ages.append((now, now - s[G_T]))  # how old each fix is when the estimator gets it
        return real(s, now)

    flight.sensing.ekf.gnss = tap
    flight.run(until=lambda f: f.ap.nav.mission_finished and not f.ap.armed, t_max=200.0)
    a = np.array(ages)
    normal = a[a[:, 0] < 9.9, 1]
    late = a[(a[:, 0] > 10.8) & (a[:, 0] < 39.9)]
    extra = late[:, 1] - np.median(normal)
    print(f"gps:delayed@10-40: fixes {np.median(normal):.2f} s old normally, {np.median(late[:, 1]):.2f} s delayed")
    assert np.all(np.abs(extra - 0.6) < 0.005), extra
    assert np.all(np.abs(np.diff(late[:, 0]) - 0.2) < 0.005)
    reactions = [r for f in flight.failures.summary() for r in f["reaction"]]
    assert not any("position invalid" in r for r in reactions), reactions
    assert flight.ap.nav.mission_finished and not flight.crashed


def test_a_persistent_gnss_jump_is_accepted_by_a_reset_after_twice_reset_timeout_max():
    """EKF2's shouldResetGpsFusion: GNSS WRONG on the ground (`rtk`) keeps failing the position gate while its
    velocity is fused, so the filter holds its own position for 2 x reset_timeout_max (14 s) after the last
    fused position, then resets to the fix (PX4 does the same: a glitch that lasts is believed); the report
    records the reset, and the ratios are below 1 after it."""
    from sim import load_vehicle
    from vfc.estimator.onboard import choose_profile
    from vfc.flight import Flight
    from vfc.params import ParamRegistry

    params = ParamRegistry()
    params.set("SYS_FAILURE_EN", 1)
    flight = Flight(load_vehicle("f450"), params, sensors=choose_profile("rtk", params), sensor_seed=3)
    flight.run(until=lambda f: not f.sensing.preflight_failure(), t_max=60.0)
    ekf = flight.sensing.ekf
    assert flight.failures.inject(4, 4, 0).result == "accepted"
    t0 = flight.t
    flight.run(until=lambda f: ekf.status.resets > 0, t_max=t0 + 20.0)
    t_reset = flight.t - t0
    jump = flight.params.get("VFC_FAIL_GPS_JMP")
    print(f"gnss wrong on the ground: reset to GNSS {t_reset:.2f} s after the jump; estimate {ekf.pos[0]:.2f} m north")
    assert 13.8 <= t_reset <= 14.5 and ekf.status.resets == 1
    assert abs(ekf.pos[0] - jump - flight.params.get("VFC_FAIL_GPS_DRF") * t_reset) < 1.0  # on the wrong fix now
    flight.run(t_max=flight.t + 2.0)
    assert ekf.status.pos_test_ratio < 1.0 and ekf.status.resets == 1
    assert any("estimator reset: velocity and position to GNSS" in r for r in flight.failures.summary()[0]["reaction"])
