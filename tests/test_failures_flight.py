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
