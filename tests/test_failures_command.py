"""Issue 9, acceptance 1: MAV_CMD_INJECT_FAILURE over real UDP, the whole FAILURE_UNIT x FAILURE_TYPE table.

`vfc run --instance 220 --sensors rtk` (the profile with every sensor, the range finder included) and a
pymavlink station. While SYS_FAILURE_EN = 0 every pair is DENIED; with it set, every pair is ACCEPTED exactly
when the README's failure table lists it and UNSUPPORTED otherwise. Each request, as COMMAND_LONG and as
COMMAND_INT, gets exactly one COMMAND_ACK within 100 ms: from just before the request is sent to the ACK's
arrival in the station's kernel (SO_TIMESTAMPNS), so the station's own scheduling and parsing of the
telemetry flood do not count, and the vehicle's really do.
"""

from __future__ import annotations

import re
import socket
import struct
import time
from pathlib import Path

import pytest
from test_link_control import set_param
from test_link_support import Gcs, Vehicle, mav

from vfc.failures import UNITS

ROOT = Path(__file__).resolve().parent.parent
INJECT = 420
UNIT_NUMBERS = sorted(UNITS) + [9, 150, 200]  # and numbers no FAILURE_UNIT has
TYPE_NUMBERS = list(range(0, 10))             # 9 is no FAILURE_TYPE


SO_TIMESTAMPNS = getattr(socket, "SO_TIMESTAMPNS", 35)  # Linux's value (Python does not export it)


class _StampedSocket:
    """The station's socket, reading with recvmsg to keep each datagram's kernel receive time."""

    def __init__(self, sock: socket.socket):
        self._sock = sock
        sock.setsockopt(socket.SOL_SOCKET, SO_TIMESTAMPNS, 1)
        self.stamp: float | None = None

    def recvfrom(self, size: int):
        data, ancdata, _, addr = self._sock.recvmsg(size, 256)
        self.stamp = None
        for level, kind, raw in ancdata:
            if level == socket.SOL_SOCKET and kind == SO_TIMESTAMPNS:
                sec, nsec = struct.unpack("qq", raw[:16])
                self.stamp = sec + nsec * 1e-9
        return data, addr

    def __getattr__(self, name):
        return getattr(self._sock, name)


class StampedGcs(Gcs):
    """A Gcs whose log times are the kernel's receive times (on the monotonic clock Gcs.command uses)."""

    def __init__(self):
        super().__init__()
        self.sock = _StampedSocket(self.sock)

    def _parse(self, data: bytes, addr) -> None:
        n = len(self.log)
        super()._parse(data, addr)
        if self.sock.stamp is not None:
            t = self.sock.stamp - (time.time() - time.monotonic())
            self.log[n:] = [(t, m) for _, m in self.log[n:]]


def readme_pairs() -> set[tuple[int, int]]:
    """The (unit, type) pairs the README's failure table lists as applied."""
    text = (ROOT / "README.md").read_text()
    pairs = set()
    for unit, types in re.findall(r"^\s*\| [a-z_]+ \((\d+)\) \| ((?:[A-Z]+ \(\d+\)(?:, )?)+) \|$", text, re.M):
        for t in re.findall(r"\((\d+)\)", types):
            pairs.add((int(unit), int(t)))
    return pairs


def run_table(gcs: Gcs, s: int, use_int: bool) -> dict[tuple[int, int], tuple[int, float]]:
    answers = {}
    since = gcs.mark()
    for unit in UNIT_NUMBERS:
        for ftype in TYPE_NUMBERS:
            try:
                ack, latency = gcs.command(s, INJECT, unit, ftype, 0, timeout=2.0, use_int=use_int)
            except AssertionError:
                raise AssertionError(f"no COMMAND_ACK for unit {unit} type {ftype} (COMMAND_INT: {use_int})") from None
            answers[(unit, ftype)] = (ack.result, latency)
        if (unit, 0) in answers and answers[(unit, 0)][0] == mav.MAV_RESULT_ACCEPTED:
            gcs.command(s, INJECT, unit, 0, 0, timeout=2.0, use_int=use_int)  # leave the unit healthy
    gcs.pump(0.3)
    acks = [m for m in gcs.messages("COMMAND_ACK", since, s) if m.command == INJECT]
    sent = len(answers) + sum(1 for (u, t), (r, _) in answers.items() if t == 0 and r == mav.MAV_RESULT_ACCEPTED)
    assert len(acks) == sent, (len(acks), sent)  # exactly one answer per request, never silence
    return answers


def test_every_pair_is_answered_once_within_100_ms_as_the_readme_lists():
    pairs = readme_pairs()
    assert (4, 1) in pairs and (101, 1) in pairs and (4, 4) in pairs and len(pairs) >= 20, pairs
    gcs = StampedGcs()
    vehicle = Vehicle(220, gcs.port, speed="1", extra=("--sensors", "rtk"))
    s = vehicle.sysid
    try:
        gcs.wait_vehicle(s)
        denied = run_table(gcs, s, use_int=False)
        assert {r for r, _ in denied.values()} == {mav.MAV_RESULT_DENIED}
        since = gcs.mark()
        gcs.command(s, INJECT, 4, 1, 0)
        text = gcs.wait("STATUSTEXT", lambda m: "SYS_FAILURE_EN" in m.text, 2.0, since, s)
        assert text.severity <= mav.MAV_SEVERITY_WARNING

        set_param(gcs, s, "SYS_FAILURE_EN", 1, "INT32")
        for use_int in (False, True):
            answers = run_table(gcs, s, use_int)
            accepted = {p for p, (r, _) in answers.items() if r == mav.MAV_RESULT_ACCEPTED}
            assert accepted == pairs, (use_int, accepted ^ pairs)
            others = {r for p, (r, _) in answers.items() if p not in pairs}
            assert others == {mav.MAV_RESULT_UNSUPPORTED}, (use_int, others)
            # the vehicle reads the request while it waits for the wall clock, or at the latest in its next
            # 250 Hz service tick, and answers at once
            lat = sorted(latency for _, latency in answers.values())
            print(f"COMMAND_INT {use_int}: median {lat[len(lat) // 2] * 1e3:.1f} ms, "
                  f"95th {lat[int(0.95 * len(lat))] * 1e3:.1f} ms, worst {lat[-1] * 1e3:.1f} ms")
            slow = {p: round(lt * 1e3, 1) for p, (_, lt) in answers.items() if lt >= 0.1}
            assert not slow, slow  # every pair, as the acceptance says
            assert gcs.sock.stamp is not None  # the times were the kernel's

        # instances: motor 4 exists, motor 5 does not; a sensor has one instance
        assert gcs.command(s, INJECT, 101, 1, 4)[0].result == mav.MAV_RESULT_ACCEPTED
        assert gcs.command(s, INJECT, 101, 0, 4)[0].result == mav.MAV_RESULT_ACCEPTED
        assert gcs.command(s, INJECT, 101, 1, 5)[0].result == mav.MAV_RESULT_DENIED
        assert gcs.command(s, INJECT, 4, 1, 2)[0].result == mav.MAV_RESULT_DENIED
        assert gcs.command(s, INJECT, 4, 1, 0.5)[0].result == mav.MAV_RESULT_DENIED
    finally:
        vehicle.stop()
        gcs.close()
    assert vehicle.proc.returncode == 0 and "Traceback" not in vehicle.stderr


def test_sensor_faults_need_simulated_sensors():
    """With perfect sensing (`--sensors ideal`) there is no sensor to break: UNSUPPORTED, saying why;
    the motor and the battery still fail."""
    gcs = Gcs()
    vehicle = Vehicle(221, gcs.port, speed="1", extra=("--sensors", "ideal"))
    s = vehicle.sysid
    try:
        gcs.wait_vehicle(s)
        set_param(gcs, s, "SYS_FAILURE_EN", 1, "INT32")
        since = gcs.mark()
        assert gcs.command(s, INJECT, 4, 1, 0)[0].result == mav.MAV_RESULT_UNSUPPORTED
        gcs.wait("STATUSTEXT", lambda m: "needs simulated sensors" in m.text, 2.0, since, s)
        assert gcs.command(s, INJECT, 101, 1, 1)[0].result == mav.MAV_RESULT_ACCEPTED
        assert gcs.command(s, INJECT, 100, 4, 0)[0].result == mav.MAV_RESULT_ACCEPTED
    finally:
        vehicle.stop()
        gcs.close()
    assert vehicle.proc.returncode == 0 and "Traceback" not in vehicle.stderr


@pytest.mark.parametrize("unit,instance", [(0, 226), (1, 228)], ids=["gyro", "accel"])
def test_imu_off_in_flight_crashes_and_the_link_reports_it(unit, instance):
    """Acceptance 5's network half: gyro or accelerometer OFF at 5 m over MAVLink; the crash is announced,
    HEARTBEAT's system_status turns EMERGENCY, and the vehicle keeps answering (heartbeats and a command)."""
    gcs = Gcs()
    vehicle = Vehicle(instance, gcs.port, speed="4", extra=("--sensors", "default"))  # (no wall-clock figure here)
    s = vehicle.sysid
    try:
        gcs.wait_vehicle(s)
        set_param(gcs, s, "SYS_FAILURE_EN", 1, "INT32")
        for _ in range(60):  # the estimator aligns and GNSS passes its checks first (TEMPORARILY_REJECTED/FAILED)
            if gcs.command(s, mav.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, float("nan"), float("nan"), float("nan"),
                           488.0 + 5.0)[0].result == mav.MAV_RESULT_ACCEPTED:
                break
            gcs.pump(0.5)
        gcs.wait("GLOBAL_POSITION_INT", lambda m: m.relative_alt > 4000, 30.0, sysid=s)
        since = gcs.mark()
        assert gcs.command(s, INJECT, unit, 1, 0)[0].result == mav.MAV_RESULT_ACCEPTED
        gcs.wait("STATUSTEXT", lambda m: m.text.startswith("Crash detected"), 20.0, since, s)
        gcs.wait("HEARTBEAT", lambda m: m.get_srcComponent() == 1 and m.system_status == mav.MAV_STATE_EMERGENCY,
                 5.0, since, s)
        later = gcs.mark()
        gcs.pump(2.0)
        beats = [m for m in gcs.messages("HEARTBEAT", later, s) if m.get_srcComponent() == 1]
        assert len(beats) >= 3 and all(b.system_status == mav.MAV_STATE_EMERGENCY for b in beats)
        assert gcs.command(s, INJECT, unit, 0, 0)[0].result == mav.MAV_RESULT_ACCEPTED
    finally:
        vehicle.stop()
        gcs.close()
    assert vehicle.proc.returncode == 0 and "Traceback" not in vehicle.stderr


def test_gnss_off_shows_in_gps_raw_int_and_sys_status():
    """GNSS OFF on the ground: GPS_RAW_INT drops to no fix and SYS_STATUS's GPS health bit clears; OK restores."""
    gcs = Gcs()
    vehicle = Vehicle(227, gcs.port, speed="2", extra=("--sensors", "default"))
    s = vehicle.sysid
    gps = mav.MAV_SYS_STATUS_SENSOR_GPS
    try:
        gcs.wait_vehicle(s)
        gcs.wait("GPS_RAW_INT", lambda m: m.fix_type >= 3, 30.0, sysid=s)
        gcs.wait("SYS_STATUS", lambda m: m.onboard_control_sensors_health & gps, 30.0, sysid=s)
        set_param(gcs, s, "SYS_FAILURE_EN", 1, "INT32")
        since = gcs.mark()
        assert gcs.command(s, INJECT, 4, 1, 0)[0].result == mav.MAV_RESULT_ACCEPTED
        gcs.wait("GPS_RAW_INT", lambda m: m.fix_type == 0 and m.satellites_visible == 0, 10.0, since, s)
        gcs.wait("SYS_STATUS", lambda m: not m.onboard_control_sensors_health & gps, 10.0, since, s)
        since = gcs.mark()
        assert gcs.command(s, INJECT, 4, 0, 0)[0].result == mav.MAV_RESULT_ACCEPTED
        gcs.wait("GPS_RAW_INT", lambda m: m.fix_type >= 3, 10.0, since, s)
        gcs.wait("SYS_STATUS", lambda m: m.onboard_control_sensors_health & gps, 10.0, since, s)
    finally:
        vehicle.stop()
        gcs.close()
    assert vehicle.proc.returncode == 0 and "Traceback" not in vehicle.stderr
