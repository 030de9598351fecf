"""Issue 11 acceptance 1: every time axis is the vehicle's. `vfc demo --speed 10` flies the 135 s L mission in
about 14 s of wall time; its log, its plots and `ground log info` still read 135 s, the landing plot spans the
vehicle's ~111 s descent, and every message's log_time is the vehicle's time_boot_ms (on the Unix epoch)."""

from __future__ import annotations

import pytest
from conftest import DEMO_SPEED
from pymavlink.dialects.v20 import common as mav

from logs.info import log_info
from logs.plots import plot_data
from logs.reader import LogReader


@pytest.fixture(scope="module")
def demo(demo_run):
    res, out = demo_run  # (conftest: `vfc demo --speed 10`, shared with test_ground_logging)
    assert res.returncode == 0, res.stdout[-2000:] + res.stderr[-2000:]
    return out / "demo.mcap"


def test_log_info_and_the_landing_plot_read_vehicle_time(demo):
    info = log_info(demo)
    assert 130.0 < info["duration_s"] < 150.0  # the 135 s flight, plus the connect and the final disarm
    with LogReader(demo) as r:
        wall = (max(f.publish_time for f in r.frames()) - min(f.publish_time for f in r.frames())) * 1e-9
        assert wall < 0.2 * info["duration_s"]  # it really was flown at 10x
        sync = r.metadata["time_sync"]  # the speed factor the station observed, per sender
        assert float(sync["171/1.vehicle_s_per_wall_s"]) == pytest.approx(DEMO_SPEED, rel=0.1)
        data = plot_data(r)
    a, b = data["landing"]["window_s"]
    assert 100.0 < b - a < 125.0  # the ~111 s of NAV_LAND (1 m at 0.9 cm/s and the fast part), not ~22 s
    t, v = data["landing"]["t"], data["landing"]["descent_cm_s"]
    assert t[-1] - t[0] == pytest.approx(b - a, abs=0.5)
    # the velocity the plot shows integrates to the height the altitude plot loses over the same axis
    alt = data["altitude"]
    sel = (alt["t"] >= a) & (alt["t"] <= b)
    drop_m = alt["alt_m"][sel][0] - alt["alt_m"][sel][-1]
    import numpy as np
    assert np.trapezoid(v / 100.0, t) == pytest.approx(drop_m, rel=0.05)


def test_stamps_are_time_boot_ms_within_one_message_period(demo):
    parser = mav.MAVLink(None)
    parser.robust_parsing = True
    with LogReader(demo) as r:
        frames = r.vehicle_frames()
    stamped: list[int] = []  # indexes of frames with a time_boot_ms
    offsets = []
    for i, f in enumerate(frames):  # arrival order
        m = parser.parse_buffer(f.data)[0]
        boot = getattr(m, "time_boot_ms", None)
        usec = getattr(m, "time_usec", None)
        if boot is not None:
            offsets.append(f.log_time - boot * 1_000_000)
            stamped.append(i)
        elif usec is not None and 0 < usec < 10**14:  # MAVLink: a small time_usec is time since boot
            offsets.append(f.log_time - usec * 1000)
            stamped.append(i)
    assert len(offsets) > 5000
    assert max(offsets) == min(offsets)  # log_time = one epoch offset + time_boot_ms (time_usec), exactly
    # HEARTBEAT, SYS_STATUS, ...: between the stamped frames that arrived before and after them, i.e. within
    # one period of the stamped messages. time_boot_ms is whole milliseconds (truncated) while time_usec is
    # microseconds, so of two messages sent on one tick the time_boot_ms one may read up to 1 ms earlier:
    # after a time_usec frame, the next stamped frame can be that much behind it.
    inside = 0
    for a, b in zip(stamped, stamped[1:]):
        for f in frames[a + 1:b]:
            assert frames[a].log_time <= f.log_time <= frames[b].log_time + 1_000_000, (a, b)
            inside += 1
    assert inside > 3000
