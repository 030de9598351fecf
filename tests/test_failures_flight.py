"""Issue 9, acceptance 6 and 7: a stopped motor and a wrong or missing battery reading in flight.

Headless flights of the L mission (`vfc fly` in process) with `--fail` scripts, judged on the true state:
the motor failure is detected and announced within 0.5 s and the vehicle falls as physics dictates (the
report says crashed or landed hard, with the impact speed); a battery reading 6 % (VFC_FAIL_BAT_REM, below
BAT_CRIT_THR) sends the vehicle home by the critical-battery failsafe; a battery that reports nothing
triggers no failsafe. The same fault injected through the command path at the same instant gives the same
reactions at the same times, and a scripted flight is repeatable to the bit.
"""

from __future__ import annotations

import math

import numpy as np

from conftest import fly_args, verdicts
from vfc.failures import parse_fail
from vfc.fly import fly, prepare

MOTOR = "motor:off:1@item=3"


def _times(reactions: list[str], what: str) -> list[float]:
    return [float(r.split(" s:")[0]) for r in reactions if what in r]


def test_motor_off_is_detected_within_half_a_second_and_the_fall_is_reported():
    report, flight = fly(fly_args("l-flight.plan", fail=[parse_fail(MOTOR)], param=[("FD_ACT_EN", 1.0)]))
    (fault,) = report["failures"]
    assert (fault["unit"], fault["type"], fault["instance"]) == ("motor", "off", 1)
    detected = _times(fault["reaction"], "motor 1 failure detected")
    assert detected and 0.0 < detected[0] - fault["t"] <= 0.5, fault
    texts = [e.text for e in flight.ap.events if e.kind == "status"]
    assert "Motor failure detected: motor 1" in texts
    # the plant, not the autopilot, decides: a quadrotor on three rotors falls from 5 m
    tr = flight.trace.as_dict()
    after = tr["t"] >= fault["t"]
    assert tr["w1"][after][-1] < 1.0  # rotor 1 really stopped (rad/s)
    outcome = report["outcome"]
    assert outcome["result"] in ("crashed", "landed hard"), outcome
    # the impact speed is the fall's: the 50 Hz trace's last sample before it is at most one step
    # (20 ms at up to g) slower; NED vz > 0 is down
    fall = np.max(tr["vz"][after])
    assert 0.0 <= outcome["touchdown_speed_ms"] - fall <= 0.25, (outcome, fall)
    assert outcome["result"] == ("crashed" if report["crashed"] else "landed hard")
    assert (outcome["result"] == "crashed") == (not verdicts(report)["no crash"]["pass"])
    assert math.isfinite(fall) and np.all(np.isfinite(tr["z"]))


def test_the_scripted_and_the_commanded_motor_failure_react_alike_and_repeat():
    args = fly_args("l-flight.plan", fail=[parse_fail(MOTOR)], param=[("FD_ACT_EN", 1.0)])
    a, fa = fly(args)
    b, fb = fly(args)
    assert a["failures"] == b["failures"] and a["outcome"] == b["outcome"]
    assert np.array_equal(fa.trace.array("z"), fb.trace.array("z"))
    # the command path (what MAV_CMD_INJECT_FAILURE calls) at the same tick the script fired
    flight, _ = prepare(fly_args("l-flight.plan", param=[("FD_ACT_EN", 1.0), ("SYS_FAILURE_EN", 1.0)]))
    flight.run(until=lambda f: f.ap.nav.last_reached >= 3, t_max=200)
    assert flight.failures.inject(101, 1, 1).result == "accepted"
    flight.run(until=lambda f: f.crashed or f.ap.commander.landed, t_max=flight.t + 20)
    (cmd,) = flight.failures.summary()
    (scr,) = a["failures"]
    assert cmd["t"] == scr["t"] and cmd["source"] == "mavlink" and scr["source"] == "script"
    assert cmd["reaction"] == scr["reaction"]


def test_battery_wrong_triggers_the_critical_battery_return_and_off_reports_no_battery():
    report, flight = fly(fly_args("l-flight.plan", fail=[parse_fail("battery:wrong@15")]))
    texts = [e.text for e in flight.ap.events if e.kind == "status"]
    assert "Critical battery: 6% remaining" in texts
    assert "Failsafe: critical battery, returning" in texts
    assert not report["crashed"] and report["outcome"]["result"] == "landed"
    assert math.hypot(flight.x[0], flight.x[1]) < 0.5  # it came home (the truth, NED x/y)
    assert flight.energy_left / flight.e_cap > 0.5     # on a false reading: the pack is far from low

    report, flight = fly(fly_args("l-flight.plan", fail=[parse_fail("battery:off@15")]))
    assert math.isnan(flight.est().soc) and math.isnan(flight.est().voltage)
    texts = [e.text for e in flight.ap.events if e.kind == "status"]
    assert not any("battery" in t.lower() and "Failure injected" not in t for t in texts), texts
    assert verdicts(report)["mission completed"]["pass"] and not report["crashed"]


def test_faults_are_events_on_their_own_log_channel_and_marked_in_the_plots(tmp_path):
    from logs import topics
    from logs.plots import plot_data, write_plots
    from logs.reader import LogReader

    log = tmp_path / "faults.mcap"
    report, flight = fly(fly_args("l-flight.plan", fail=[parse_fail("battery:off@3-4"), parse_fail(MOTOR)],
                                  param=[("FD_ACT_EN", 1.0)], log=log))
    with LogReader(log) as r:
        got = r.json_topics([topics.FAILURES])[topics.FAILURES]
        marks = plot_data(r)["failures"]
        t0 = r.start_ns
    faults = report["failures"]
    assert [(v["unit"], v["type"], v["instance"]) for _, v in got] == [(f["unit"], f["type"], f["instance"])
                                                                      for f in faults]
    assert [v["type"] for _, v in got] == ["off", "ok", "off"]
    # the mark sits at the fault's vehicle time (log time is simulated time from the flight's start)
    assert np.allclose(marks["t"] - marks["t"][0], [f["t"] - faults[0]["t"] for f in faults], atol=1e-6)
    assert marks["label"] == ["battery off", "battery ok", "motor 1 off"]
    assert all(t > 0 for t, _ in got) and t0 > 0
    files = write_plots(log, tmp_path / "plots")
    assert any(p.name == "altitude.png" for p in files)


def test_motor_off_in_a_10_m_hover_is_detected_and_the_fall_is_reported(tmp_path):
    """Acceptance 6 as written: motor 1 OFF while hovering at 10 m (F450, FD_ACT_EN 1, COM_ACT_FAIL_ACT 2 Land):
    announced within 0.5 s; the quadrotor cannot fly on three rotors, so it falls, and the report says so."""
    from fidelity_flights import LAND, LOITER, TKO, mission, nav, write

    plan = write(mission(nav(TKO, 0, 0, 10), nav(LOITER, 0, 0, 10, p1=20), nav(LAND, 0, 0, 0)), tmp_path, "hover")
    report, flight = fly(fly_args(plan, fail=[parse_fail("motor:off:1@item=1")],
                                  param=[("FD_ACT_EN", 1.0), ("COM_ACT_FAIL_ACT", 2.0)]))
    (fault,) = report["failures"]
    tr = flight.trace.as_dict()
    at = np.searchsorted(tr["t"], fault["t"])
    assert abs(tr["z"][at] + 10.0) < 0.3 and np.hypot(tr["vx"][at], tr["vy"][at]) < 0.2  # really hovering
    detected = _times(fault["reaction"], "motor 1 failure detected")
    print(f"hover: detected {detected[0] - fault['t']:.2f} s after the fault; {report['outcome']}")
    assert detected and 0.0 < detected[0] - fault["t"] <= 0.5
    assert "Motor failure detected: motor 1" in [e.text for e in flight.ap.events if e.kind == "status"]
    outcome = report["outcome"]
    assert outcome["result"] in ("crashed", "landed hard") and outcome["touchdown_speed_ms"] > 1.0, outcome
    assert outcome["result"] == ("crashed" if report["crashed"] else "landed hard")


def test_a_battery_reading_10_percent_returns_home_once_that_is_critical():
    """Acceptance 6's "reads 10 %": with PX4's BAT_CRIT_THR (7 %) a 10 % reading is only "Low battery" (as PX4:
    the low threshold warns), so VFC_FAIL_BAT_REM defaults to 6 %; with BAT_CRIT_THR at 10 % (its maximum) the
    same 10 % reading is critical and the failsafe returns the vehicle home."""
    report, flight = fly(fly_args("l-flight.plan", fail=[parse_fail("battery:wrong@15")],
                                  param=[("VFC_FAIL_BAT_REM", 0.10)]))
    texts = [e.text for e in flight.ap.events if e.kind == "status"]
    assert "Low battery: 10% remaining" in texts and not any(t.startswith("Failsafe") for t in texts), texts
    assert verdicts(report)["mission completed"]["pass"]
    report, flight = fly(fly_args("l-flight.plan", fail=[parse_fail("battery:wrong@15")],
                                  param=[("VFC_FAIL_BAT_REM", 0.10), ("BAT_CRIT_THR", 0.10)]))
    texts = [e.text for e in flight.ap.events if e.kind == "status"]
    assert "Critical battery: 10% remaining" in texts and "Failsafe: critical battery, returning" in texts
    assert not report["crashed"] and math.hypot(flight.x[0], flight.x[1]) < 0.5


def test_ok_restores_the_motor_and_the_battery_monitor():
    """Acceptance 1's "OK restores each unit" for the units without sensors, in flight on the L: motor 2 OFF for
    0.1 s spins down and, after OK, back up to its neighbours' speed (too short for FD_ACT_EN's 0.3 s: no
    failure declared, no crash); battery WRONG for 5 s, then OK: the monitor reads the true pack again (the
    critical-battery Return it caused stays taken, as PX4's latched failsafe does)."""
    report, flight = fly(fly_args("l-flight.plan", fail=[parse_fail("motor:off:2@20-20.1"),
                                                         parse_fail("battery:wrong@25-30")],
                                  param=[("FD_ACT_EN", 1.0)]))
    motor_off, motor_ok, bat_wrong, bat_ok = report["failures"]
    assert [f["type"] for f in report["failures"]] == ["off", "ok", "wrong", "ok"]
    tr = flight.trace.as_dict()
    out = (tr["t"] > 20.0) & (tr["t"] <= 20.1)
    back = (tr["t"] > 20.6) & (tr["t"] < 21.0)
    assert tr["w2"][out].min() < 0.2 * tr["w1"][out].min()  # it really stopped (its spin-down lag)
    assert np.all(np.abs(tr["w2"][back] / tr["w1"][back] - 1.0) < 0.1)
    assert not motor_off["reaction"] and not report["crashed"]
    assert flight.est().soc == flight.energy_left / flight.e_cap > 0.5  # the truth again
    texts = [e.text for e in flight.ap.events if e.kind == "status"]
    assert "Failsafe: critical battery, returning" in texts and math.hypot(flight.x[0], flight.x[1]) < 0.5
