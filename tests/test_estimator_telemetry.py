"""What a ground station sees of the sensors: GPS_RAW_INT from the simulated receiver (PX4's conventions)
and arming refused over MAVLink with PX4's pre-flight text until the estimator is ready."""

import math
import time

from pymavlink import mavutil

from tests.vehicle_proc import VehicleProcess

INSTANCE = 200
SYS = 1 + INSTANCE
SPEED = 2.0


def test_gps_raw_int_follows_the_receiver_and_arming_waits_for_the_estimator():
    with VehicleProcess(INSTANCE, speed=SPEED, extra=["--sensors", "default", "--seed", "3"]) as v:
        gcs = mavutil.mavlink_connection(v.url, source_system=255, source_component=190)
        try:
            gps, texts, acks = [], [], []
            armed_ok = None
            end = time.monotonic() + 30.0
            sent_early = sent_late = False
            while time.monotonic() < end and armed_ok is None:
                m = gcs.recv_match(blocking=True, timeout=0.2)
                if m is None:
                    continue
                kind = m.get_type()
                if kind == "HEARTBEAT" and m.get_srcSystem() == SYS:
                    gcs.mav.heartbeat_send(6, 8, 0, 0, 0)
                elif kind == "GPS_RAW_INT":
                    gps.append(m)
                elif kind == "STATUSTEXT":
                    texts.append(m.text)
                elif kind == "COMMAND_ACK" and m.command == 400:
                    acks.append(m.result)
                    if m.result == 0:
                        armed_ok = gps[-1].time_usec * 1e-6 if gps else None
                t_sim = gps[-1].time_usec * 1e-6 if gps else 0.0
                if not sent_early and 3.0 < t_sim < 6.0:
                    gcs.mav.command_long_send(SYS, 1, 400, 0, 1, 0, 0, 0, 0, 0, 0)
                    sent_early = True
                if not sent_late and t_sim > 9.0:
                    gcs.mav.command_long_send(SYS, 1, 400, 1, 1, 0, 0, 0, 0, 0, 0)
                    sent_late = True
        finally:
            gcs.close()
    assert acks and acks[0] != 0  # refused while GNSS checks run
    assert any(t.startswith("Preflight Fail: ") for t in texts), texts
    assert armed_ok is not None and 9.0 < armed_ok < 12.0
    before = [m for m in gps if 0.3e6 < m.time_usec < 2.0e6]  # fixes delivered before the 2 s lock (+ 110 ms)
    after = [m for m in gps if m.time_usec > 2.5e6]
    assert before and all(m.fix_type == 1 and m.satellites_visible == 0 for m in before)
    assert after and all(m.fix_type == 3 and m.satellites_visible == 14 for m in after)
    for m in after:
        assert (m.eph, m.epv) == (70, 110)  # HDOP / VDOP x 100, as PX4 sends them
        assert m.h_acc == round(1000 * math.sqrt(2 * (0.5 ** 2 + 0.03 ** 2)))  # the receiver's eph, mm
        assert m.v_acc == round(1000 * math.sqrt(1.0 ** 2 + 0.06 ** 2))
        assert m.vel_acc == round(1000 * math.sqrt(2) * 0.05)
        # within 4 m of home: the receiver's error, not a constant
        assert abs(m.lat - 473977420) < 400 and abs(m.lon - 85455940) < 600
    assert len({(m.lat, m.lon) for m in after}) > 1
