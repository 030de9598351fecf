"""The compiled stretches between Python ticks fly the same flight as the Python tasks, to the bit.

vfc.flight runs the attitude and rate loops (and, on simulated sensors, the sensors and the EKF's IMU
ticks with their barometer, compass and range fusions) compiled between the Python ticks; whatever they
do not cover takes the Python path. Flown both ways (Flight.compiled), the trace and the report agree.
"""

from __future__ import annotations

import numpy as np
import pytest

from conftest import fly_args
from vfc.flight import Flight
from vfc.fly import fly

TIMING = ("wall_time_s", "realtime_factor", "loop_timing")


@pytest.mark.parametrize("sensors", ["ideal", "default", "rtk"])
def test_compiled_stretches_fly_the_python_ticks_flight(sensors, monkeypatch):
    args = dict(sensors=sensors, seed=7, timeout=40.0)
    fast_report, fast = fly(fly_args("l-flight.plan", **args))
    monkeypatch.setattr(Flight, "compiled", False)
    slow_report, slow = fly(fly_args("l-flight.plan", **args))
    a, b = fast.trace.as_dict(), slow.trace.as_dict()
    assert len(fast.trace) == len(slow.trace) > 30 * 50
    assert a["z"].min() < -0.9  # it took off and flew
    for name in fast.trace.columns:
        if name != "mode":
            np.testing.assert_array_equal(a[name], b[name], err_msg=name)
    assert list(a["mode"]) == list(b["mode"])
    assert {k: v for k, v in fast_report.items() if k not in TIMING} == \
        {k: v for k, v in slow_report.items() if k not in TIMING}
