"""Issue 8 acceptance 6: after each leg of the L mission the vehicle settles (speed < 1 cm/s, within 2 cm
of its stop) within 0.5 s of its set-point stopping, with no creep back, and its heading overshoots the
90 deg turn by at most 1 deg. Figures on the true state against the set-point the autopilot flew."""

import numpy as np

from conftest import failed

STOPS = ((5.0, 0.0), (5.0, -5.0))  # the L's two waypoints, m north/east


def _settling(tr, stop):
    """(set-point stop time, settle time after it, max speed and distance from +0.5 s to the next move)."""
    t = tr["t"]
    sx, sy, sz = tr["sp_x"], tr["sp_y"], tr["sp_z"]
    at = np.hypot(sx - stop[0], sy - stop[1]) < 1e-9
    i = int(np.argmax(at))
    assert at[i], f"the set-point never reached {stop}"
    # the window the vehicle should stand still in: until the set-point moves again (next leg or descent)
    moving = ~at | (sz > sz[i] + 1e-6)
    later = np.nonzero(moving & (t > t[i]))[0]
    t_end = t[later[0]] if len(later) else t[-1]
    w = (t >= t[i]) & (t < t_end)
    speed = np.sqrt(tr["vx"] ** 2 + tr["vy"] ** 2 + tr["vz"] ** 2)
    dist = np.hypot(tr["x"] - stop[0], tr["y"] - stop[1])
    off = w & ((speed >= 0.01) | (dist > 0.02))
    settle = float(t[off].max() - t[i]) if off.any() else 0.0
    after = w & (t >= t[i] + 0.5)
    assert t_end - t[i] >= 0.9, "the stop is too short to judge"
    return t[i], settle, float(speed[after].max()), float(dist[after].max())


def _yaw_overshoot_deg(tr):
    """How far the heading goes past the end of the set-point's turn, deg (after the turn ends)."""
    t = tr["t"]
    yaw, sp = np.unwrap(tr["yaw"]), np.unwrap(tr["sp_yaw"])
    turning = np.nonzero(np.abs(np.diff(sp)) > 1e-9)[0]
    i0, i1 = turning[0], turning[-1] + 1
    sign = np.sign(sp[i1] - sp[i0])
    assert abs(np.degrees(sp[i1] - sp[i0]) + 90.0) < 0.5  # the 90 deg left turn
    after = (t >= t[i1]) & (np.hypot(tr["sp_x"] - 5.0, tr["sp_y"]) < 1e-9)  # until the second leg starts
    return float(np.degrees(np.max(sign * (yaw[after] - sp[i1]))))


def test_the_l_mission_settles_at_each_stop_without_creep_and_its_yaw_does_not_overshoot(flown):
    # ideal sensing (the default profile): with rtk the estimate's centimetre noise alone moves the
    # vehicle by more than 1 cm/s at rest, which is the estimator's to meet, not the trajectory's
    report, flight = flown("l-flight.plan")
    assert not failed(report), failed(report)
    tr = flight.trace.as_dict()
    for stop in STOPS:
        t_stop, settle, v_after, d_after = _settling(tr, stop)
        assert settle <= 0.5, f"{stop}: settled {settle:.2f} s after the set-point stopped at {t_stop:.2f} s"
        assert v_after < 0.01 and d_after <= 0.02, (stop, v_after, d_after)  # no creep back
    assert _yaw_overshoot_deg(tr) <= 1.0
