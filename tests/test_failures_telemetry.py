"""Issue 9, "visible to clients": what a MAVLink client decodes while a fault is active, and `vfc run --fail`.

Each flight runs in this process as fast as it can, with the vehicle's real MAVLink endpoint on an ephemeral
UDP port and a pymavlink station reading it (no `vfc run` instance number, so no fixed ports); messages are
judged by the vehicle time they carry or the vehicle time they were read at (within one 0.2 s chunk).
- GNSS WRONG (a 20 m jump) mid-circle: ESTIMATOR_STATUS carries GPS_GLITCH (1024) exactly while its GNSS
  test ratios are above 1 (nearly the whole fault), never after the fault is cleared, and keeps the absolute
  horizontal position flag (16) throughout; a "GPS glitch" STATUSTEXT arrives and the mission completes.
- Battery OFF: BATTERY_STATUS and SYS_STATUS report no battery (unknown voltage, current and charge); battery
  WRONG: both report VFC_FAIL_BAT_REM (6 %), and BATTERY_STATUS turns CRITICAL as the failsafe acts on it.
- `vfc run --sensors default --fail gps:off@1` (its own argument parsing and set-up): after a MAVLink
  take-off the fault fires once armed, the vehicle announces it, GPS_RAW_INT drops to no fix, and the
  position-loss failsafe lands it blind; a fault the sensors cannot take is exit 2, one line, before any port.
"""

from __future__ import annotations

import subprocess
import sys

import pytest
from conftest import fly_args
from test_link_support import ROOT, Gcs, mav

from vfc.failures import parse_fail
from vfc.fly import prepare
from vfc.link.connection import Link
from vfc.link.endpoint import Endpoint

GPS_GLITCH, POS_HORIZ_ABS = 1024, 16
UINT16_MAX = 65535


class Watched:
    """A flight with its MAVLink endpoint on an ephemeral port and a station reading it between chunks."""

    def __init__(self, flight):
        self.flight = flight
        self.gcs = Gcs(heartbeat=False)
        sysid = int(flight.params.get("MAV_SYS_ID"))
        self.link = Link("gcs", ("127.0.0.1", 0), [("127.0.0.1", self.gcs.port)], sysid)
        self.ep = Endpoint(flight, [self.link], sysid)
        self.gcs.send_to = ("127.0.0.1", self.link.sock.getsockname()[1])
        self.sysid = sysid
        self.at: list[float] = []  # vehicle time each logged message was read at

    def run(self, until, t_max: float, chunk: float = 0.2) -> None:
        f = self.flight
        while f.t < t_max and not until(f):
            f.run(t_max=min(f.t + chunk, t_max))
            self.gcs.pump(0.0)
            self.at.extend([f.t] * (len(self.gcs.log) - len(self.at)))

    def command(self, command: int, *params: float) -> int:
        """COMMAND_LONG, flown until its COMMAND_ACK arrives (at most 2 s of vehicle time): the result."""
        since = self.gcs.mark()
        p = list(params) + [0.0] * (7 - len(params))
        self.gcs.send(mav.MAVLink_command_long_message(self.sysid, 1, command, 0, *p))

        def acked(f) -> bool:
            return any(m.command == command for m in self.gcs.messages("COMMAND_ACK", since))

        self.run(acked, self.flight.t + 2.0, chunk=0.02)
        (ack,) = [m for m in self.gcs.messages("COMMAND_ACK", since) if m.command == command]
        return ack.result

    def timed(self, mtype: str) -> list[tuple[float, object]]:
        return [(t, m) for t, (_, m) in zip(self.at, self.gcs.log) if m.get_type() == mtype]

    def close(self) -> None:
        self.ep.close()
        self.gcs.close()


def test_estimator_status_shows_the_gps_glitch_while_rejected_and_not_after():
    flight, _ = prepare(fly_args("circle.plan", sensors="default", fail=[parse_fail("gps:wrong@20-30")]))
    w = Watched(flight)
    try:
        assert w.command(mav.MAV_CMD_SET_MESSAGE_INTERVAL, mav.MAVLINK_MSG_ID_ESTIMATOR_STATUS, 1e5) == 0
        w.run(lambda f: f.ap.nav.mission_finished and not f.ap.armed, 200.0)
    finally:
        w.close()
    assert flight.ap.nav.mission_finished and not flight.crashed
    status = [(m.time_usec * 1e-6, m) for _, m in w.timed("ESTIMATOR_STATUS")]
    assert len(status) > 500, len(status)  # 10 Hz for the whole flight
    for t, m in status:  # the flag is the innovation check's verdict, message by message
        rejected = m.pos_horiz_ratio > 1.0 or m.vel_ratio > 1.0
        assert bool(m.flags & GPS_GLITCH) == rejected, (t, m.flags, m.pos_horiz_ratio, m.vel_ratio)
    during = [m for t, m in status if 20.5 <= t < 30.0]
    after = [m for t, m in status if t >= 30.5]
    before = [m for t, m in status if t < 20.0]
    share = sum(bool(m.flags & GPS_GLITCH) for m in during) / len(during)
    worst = max(m.pos_horiz_ratio for m in during)
    print(f"GPS_GLITCH in {share:.0%} of ESTIMATOR_STATUS during the fault (test ratio up to {worst:.0f}), "
          f"{len(after)} after it without")
    assert share > 0.95 and worst > 10.0
    assert not any(m.flags & GPS_GLITCH for m in before + after)
    assert all(m.flags & POS_HORIZ_ABS for m in during)  # velocity still fused: the position stays valid
    texts = [m.text for _, m in w.timed("STATUSTEXT")]
    assert any(t.startswith("GPS glitch") for t in texts), texts


def test_battery_status_and_sys_status_show_the_faulted_monitor():
    flight, _ = prepare(fly_args("l-flight.plan", fail=[parse_fail("battery:off@5-10"), parse_fail("battery:wrong@12")]))
    w = Watched(flight)
    try:
        w.run(lambda f: not f.ap.armed, 150.0)
    finally:
        w.close()
    bat = w.timed("BATTERY_STATUS")
    sys_status = w.timed("SYS_STATUS")
    healthy = [m for t, m in bat if t < 4.5]
    off = [m for t, m in bat if 5.3 <= t < 10.0]
    wrong = [m for t, m in bat if t >= 12.3]
    assert healthy and off and wrong, (len(healthy), len(off), len(wrong))
    assert all(m.battery_remaining > 90 and m.voltages[0] < UINT16_MAX for m in healthy)
    assert all(m.battery_remaining == -1 and m.voltages[0] == UINT16_MAX and m.current_battery == -1
               for m in off)
    assert all(m.battery_remaining == 6 and m.voltages[0] < UINT16_MAX for m in wrong)
    assert wrong[-1].charge_state == mav.MAV_BATTERY_CHARGE_STATE_CRITICAL
    s_off = [m for t, m in sys_status if 5.3 <= t < 10.0]
    s_wrong = [m for t, m in sys_status if t >= 12.3]
    assert s_off and all(m.voltage_battery == UINT16_MAX and m.battery_remaining == -1 and m.current_battery == -1
                         for m in s_off)
    assert s_wrong and all(m.battery_remaining == 6 for m in s_wrong)
    texts = [m.text for _, m in w.timed("STATUSTEXT")]
    assert "Failsafe: critical battery, returning" in texts, texts
    assert flight.energy_left / flight.e_cap > 0.5  # the pack itself is far from empty


def test_vfc_run_fail_fires_once_armed_and_reacts_as_the_command():
    from vfc.cli import build_parser
    from vfc.run import prepare_run

    args = build_parser().parse_args(["run", "--sensors", "default", "--fail", "gps:off@1"])
    flight, _, _ = prepare_run(args)
    w = Watched(flight)
    try:
        w.run(lambda f: not f.sensing.preflight_failure(), 60.0)
        assert not flight.failures.injected  # not armed yet: the script waits
        assert w.command(mav.MAV_CMD_SET_MESSAGE_INTERVAL, mav.MAVLINK_MSG_ID_ESTIMATOR_STATUS, 1e5) == 0
        assert w.command(mav.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, float("nan"), float("nan"), float("nan"), 488.0 + 5.0) == 0
        w.run(lambda f: f.failures.injected and not f.ap.armed, flight.t + 60.0)
    finally:
        w.close()
    (fault,) = flight.failures.summary()
    assert (fault["unit"], fault["type"], fault["source"]) == ("gps", "off", "script")
    texts = [m.text for _, m in w.timed("STATUSTEXT")]
    for expect in ("Failure injected: gps off", "GNSS data fusion stopped", "Failsafe: blind land"):
        assert expect in texts, (expect, texts)
    nofix = [t for t, m in w.timed("GPS_RAW_INT") if m.fix_type == 0 and t > fault["t"]]
    assert nofix and nofix[0] - fault["t"] < 2.0
    # ESTIMATOR_STATUS: GNSS fusion ends 1 s after the last fix (PRED_POS_HORIZ_ABS 512 clears), the absolute
    # position (16) EKF2_NOAID_TOUT (5 s) after it; the stale test ratios never raise GPS_GLITCH
    status = [(m.time_usec * 1e-6 - fault["t"], m.flags) for _, m in w.timed("ESTIMATOR_STATUS")]
    assert all(flags & 512 and flags & POS_HORIZ_ABS for dt, flags in status if dt < 0.5)
    assert all(not flags & 512 for dt, flags in status if dt > 1.5)
    assert all(not flags & POS_HORIZ_ABS for dt, flags in status if dt > 5.5)
    assert any(flags & POS_HORIZ_ABS for dt, flags in status if 1.5 < dt < 4.5)  # still dead-reckoning
    assert not any(flags & GPS_GLITCH for _, flags in status)
    # HEARTBEAT: CRITICAL (a failsafe running) from the position loss until the blind landing disarms
    lost = fault["t"] + next(dt for dt, text in _reactions(fault) if text.startswith("position invalid"))
    beats = [(t, m.system_status) for t, m in w.timed("HEARTBEAT") if m.get_srcComponent() == 1]
    assert all(s == mav.MAV_STATE_ACTIVE for t, s in beats if fault["t"] < t < lost - 0.2)
    assert any(s == mav.MAV_STATE_CRITICAL for t, s in beats if t > lost)
    assert beats[-1][1] == mav.MAV_STATE_STANDBY
    assert not flight.ap.armed and not flight.crashed and flight.ap.commander.landed


def test_vfc_run_refuses_a_fault_it_cannot_apply():
    r = subprocess.run([sys.executable, "-m", "vfc.cli", "run", "--sensors", "ideal", "--fail", "gps:off@5"], cwd=ROOT,
                       capture_output=True, text=True, timeout=60)
    assert r.returncode == 2 and r.stderr.count("\n") == 1, r.stderr
    assert "--fail gps:off@5" in r.stderr and "needs simulated sensors" in r.stderr and "Traceback" not in r.stderr
    r = subprocess.run([sys.executable, "-m", "vfc.cli", "run", "--fail", "gps:off"], cwd=ROOT,
                       capture_output=True, text=True, timeout=60)
    assert r.returncode == 2 and "expected UNIT:TYPE" in r.stderr and "Traceback" not in r.stderr


def _reactions(summary: dict) -> list[tuple[float, str]]:
    """A fault's reactions as (seconds after the fault, text)."""
    out = []
    for r in summary["reaction"]:
        t, text = r.split(" s: ", 1)
        out.append((float(t) - summary["t"], text))
    return out


def test_a_scripted_fault_reacts_as_the_mavlink_command():
    """Acceptance 7 over the wire: `--fail gps:off@30` and `--fail motor:off:1@item=3` against the same flight
    (same seed) given MAV_CMD_INJECT_FAILURE by a station at that moment: the same reactions in the same order,
    at the same delays after the fault (within 50 ms: the command lands at the next MAVLink service tick), and
    the same outcome; the command's path adds nothing of its own to the flight."""
    from vfc.fly import fly

    cases = (("gps:off@30", dict(sensors="default", seed=7), lambda f: f.t >= 30.0, (4, 1, 0)),
             ("motor:off:1@item=3", dict(param=[("FD_ACT_EN", 1.0)]), lambda f: f.ap.nav.last_reached >= 3,
              (101, 1, 1)))
    for spec, kw, due, (unit, ftype, inst) in cases:
        report, _ = fly(fly_args("l-flight.plan", fail=[parse_fail(spec)], **kw))
        (scripted,) = report["failures"]
        param = kw.get("param", []) + [("SYS_FAILURE_EN", 1.0)]
        flight, _ = prepare(fly_args("l-flight.plan", **{**kw, "param": param}))
        w = Watched(flight)
        try:
            w.run(due, 200.0, chunk=0.02)
            assert w.command(420, unit, ftype, inst) == mav.MAV_RESULT_ACCEPTED
            w.run(lambda f: not f.ap.armed, flight.t + 120.0)
        finally:
            w.close()
        (commanded,) = flight.failures.summary()
        assert commanded["source"] == "mavlink" and abs(commanded["t"] - scripted["t"]) < 0.1, (commanded, scripted)
        a, b = _reactions(scripted), _reactions(commanded)
        print(f"{spec}: scripted {a}\n{' ' * len(spec)}  commanded {b}")
        assert [text.split(" (")[0] for _, text in a] == [text.split(" (")[0] for _, text in b]
        assert all(abs(ta - tb) <= 0.05 for (ta, _), (tb, _) in zip(a, b)), (a, b)
        assert flight.failures.outcome()["result"] == report["outcome"]["result"]


def test_reposition_flies_its_param1_ground_speed():
    """DO_REPOSITION over MAVLink (vfc/link/command.py): param1 is the ground speed of the leg, as PX4's
    navigator flies it; unset, the leg is flown at MPC_XY_CRUISE (and a refused one changes no speed)."""
    import math

    from vfc.cli import build_parser
    from vfc.run import prepare_run

    flight, _, _ = prepare_run(build_parser().parse_args(["run", "--sensors", "ideal"]))
    w = Watched(flight)
    lat0, lon0, alt0 = flight.home
    nan = float("nan")
    peaks = []

    def arrived(f, north: float) -> bool:  # true state: NED position 0..2, velocity 3..5
        peaks[-1] = max(peaks[-1], math.hypot(f.x[3], f.x[4]))
        return abs(f.x[0] - north) < 0.2 and math.hypot(f.x[3], f.x[4]) < 0.05

    try:
        assert w.command(mav.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, nan, nan, nan, alt0 + 5.0) == 0
        w.run(lambda f: -f.x[2] > 4.9 and abs(f.x[5]) < 0.05, flight.t + 30.0)
        for speed, north in ((2.0, 40.0), (nan, 0.0)):
            peaks.append(0.0)
            lat = lat0 + north / 111320.0 * (1 if north else 0)
            assert w.command(mav.MAV_CMD_DO_REPOSITION, speed, 0, 0, nan, lat, lon0, alt0 + 5.0) == 0
            w.run(lambda f, n=north: arrived(f, n), flight.t + 40.0, chunk=0.02)
            assert abs(flight.x[0] - north) < 0.5, (north, flight.x[0])
        assert w.command(mav.MAV_CMD_DO_REPOSITION, 3.0, 0, 0, nan, lat0, lon0, alt0 + 5000.0) != 0
        assert flight.ap.nav.speeds.cruise == flight.params.get("MPC_XY_CRUISE")
    finally:
        w.close()
    cruise = flight.params.get("MPC_XY_CRUISE")
    print(f"reposition: peak ground speed {peaks[0]:.2f} m/s at param1 2, {peaks[1]:.2f} m/s unset (cruise {cruise:g})")
    assert abs(peaks[0] - 2.0) < 0.2
    assert abs(peaks[1] - cruise) < 0.3


def test_accel_stuck_then_ok_as_a_client_sees_it():
    """Acceptance 1's re-convergence through the link: accelerometer STUCK for 3 s on the ground (`vfc run
    --sensors rtk`, every sensor), commanded over MAVLink, then OK. ESTIMATOR_STATUS shows the fault (ACCEL_ERROR:
    the stale accelerometer is handled as a clipping one) while it lasts, and within 10 s of the OK every test ratio it carries
    is below 1 again: for good for the 5-sigma gates (GNSS, baro, range), and in 95 % of the messages for the
    compass's 2.6-sigma gate (EKF2_HDG_GATE: about 1 % of a healthy filter's heading samples fail it)."""
    from vfc.cli import build_parser
    from vfc.run import prepare_run

    flight, _, _ = prepare_run(build_parser().parse_args(["run", "--sensors", "rtk", "--seed", "3"]))
    flight.params.set("SYS_FAILURE_EN", 1)
    w = Watched(flight)
    try:
        w.run(lambda f: not f.sensing.preflight_failure(), 60.0)
        assert w.command(mav.MAV_CMD_SET_MESSAGE_INTERVAL, mav.MAVLINK_MSG_ID_ESTIMATOR_STATUS, 1e5) == 0
        w.run(lambda f: False, flight.t + 1.0)
        assert w.command(420, 1, 2, 0) == mav.MAV_RESULT_ACCEPTED
        t_fault = flight.t
        w.run(lambda f: False, t_fault + 3.0)
        assert w.command(420, 1, 0, 0) == mav.MAV_RESULT_ACCEPTED
        t_ok = flight.t
        w.run(lambda f: False, t_ok + 20.0)
    finally:
        w.close()
    status = [(m.time_usec * 1e-6, m) for _, m in w.timed("ESTIMATOR_STATUS")]

    def worst(m) -> float:
        return max(m.vel_ratio, m.pos_horiz_ratio, m.pos_vert_ratio, m.hagl_ratio)

    # the fault is seen: after ACC_STALE_COUNT identical samples the filter flags the accelerometer stale and
    # treats its samples as clipped (bad_acc_clipping: ACCEL_ERROR) until they move again
    assert any(m.flags & 2048 for t, m in status if t_fault < t < t_ok + 0.5)
    assert not any(m.flags & 2048 for t, m in status if t < t_fault or t > t_ok + 2.0)
    bad = [t for t, m in status if t > t_ok and worst(m) >= 1.0]
    settled = (bad[-1] if bad else t_ok) - t_ok
    late = [m.mag_ratio for t, m in status if t > t_ok + 10.0]
    mag_ok = sum(r < 1.0 for r in late) / len(late)
    print(f"accel stuck 3 s then OK: GNSS/baro/range ratios below 1 from {settled:.2f} s after the OK on; "
          f"heading ratio below 1 in {mag_ok:.0%} of the messages after 10 s")
    assert settled < 10.0 and status[-1][0] > t_ok + 19.0 and mag_ok >= 0.95
