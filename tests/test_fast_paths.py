"""The compiled stretches between Python ticks fly the same flight as the Python tasks, to the bit.

vfc.flight runs the attitude and rate loops (and, on simulated sensors, the sensors and the EKF's IMU
ticks with their barometer, compass, range and zero-velocity fusions, clipped samples, EKF2's height
timeout and bad-accelerometer checks, and the GNSS fixes' arrival) compiled between the Python ticks;
whatever they do not cover takes the Python path. Flown both ways (Flight.compiled), the trace, the report
and the estimator's status agree.
"""

from __future__ import annotations

import random

import numpy as np
import pytest

from conftest import fly_args
from vfc.estimator.onboard import Sensing
from vfc.flight import Flight
from vfc.fly import fly

TIMING = ("wall_time_s", "realtime_factor", "loop_timing")


CASES = {  # the L mission on each profile; the slung vehicle's take-off snatch (clipping, a bad vertical
    # accelerometer, the range finder near the ground)
    "ideal": ("l-flight.plan", dict(sensors="ideal", seed=7, timeout=40.0)),
    "default": ("l-flight.plan", dict(sensors="default", seed=7, timeout=40.0)),
    "rtk": ("l-flight.plan", dict(sensors="rtk", seed=7, timeout=40.0)),
    "rtk-snatch": ("payload-setpoint.plan", dict(vehicle="slung", sensors="rtk", seed=0, timeout=14.0)),
}


@pytest.mark.parametrize("case", list(CASES))
def test_compiled_stretches_fly_the_python_ticks_flight(case, monkeypatch):
    mission, args = CASES[case]
    fast_report, fast = fly(fly_args(mission, **args))
    monkeypatch.setattr(Flight, "compiled", False)
    slow_report, slow = fly(fly_args(mission, **args))
    a, b = fast.trace.as_dict(), slow.trace.as_dict()
    assert len(fast.trace) == len(slow.trace) > 12 * 50
    assert a["z"].min() < -0.9  # it took off and flew
    for name in fast.trace.columns:
        if name != "mode":
            np.testing.assert_array_equal(a[name], b[name], err_msg=name)
    assert list(a["mode"]) == list(b["mode"])
    assert {k: v for k, v in fast_report.items() if k not in TIMING} == \
        {k: v for k, v in slow_report.items() if k not in TIMING}
    if fast.sensing is not None:
        a, b = vars(fast.sensing.ekf.status), vars(slow.sensing.ekf.status)
        assert a == b
        if case == "rtk-snatch":  # what this case is for: the snatch clipped and the filter saw it
            assert a["clipped"] >= 1 and a["bad_acc_vertical"] and a["last_range"] is not None


def test_python_stretches_at_any_tick_fly_the_same_flight(monkeypatch):
    """The compiled path refused at a random seventh of the ticks it is asked about: the flight goes on in
    Python from there, and the attitude and rate steps a Python tick left to the compiled stretch (Flight.run)
    run first thing instead (some 200 times here); the same flight, to the bit."""
    mission, args = CASES["default"]
    fast_report, fast = fly(fly_args(mission, **args))
    ok, draw = Sensing.compiled_ok, random.Random(1).random
    monkeypatch.setattr(Sensing, "compiled_ok", lambda self, tick: ok(self, tick) and draw() > 1 / 7)
    mixed_report, mixed = fly(fly_args(mission, **args))
    a, b = fast.trace.as_dict(), mixed.trace.as_dict()
    assert len(fast.trace) == len(mixed.trace) > 12 * 50
    for name in fast.trace.columns:
        if name != "mode":
            np.testing.assert_array_equal(a[name], b[name], err_msg=name)
    assert {k: v for k, v in fast_report.items() if k not in TIMING} == \
        {k: v for k, v in mixed_report.items() if k not in TIMING}
    assert vars(fast.sensing.ekf.status) == vars(mixed.sensing.ekf.status)
