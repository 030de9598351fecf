"""What a ground station sees of the sensors: GPS_RAW_INT from the simulated receiver, SYS_STATUS bits and
ESTIMATOR_STATUS from the estimator (PX4's conventions), and arming refused with PX4's pre-flight text until
the estimator is ready."""

import math
import time

from pymavlink import mavutil

from tests.vehicle_proc import VehicleProcess

INSTANCE = 241  # every test file has its own instances (the suite runs files in parallel)
SYS = 1 + INSTANCE
SPEED = 2.0


def test_gps_raw_int_follows_the_receiver_and_arming_waits_for_the_estimator():
    with VehicleProcess(INSTANCE, speed=SPEED, extra=["--sensors", "default", "--seed", "3"]) as v:
        gcs = mavutil.mavlink_connection(v.url, source_system=255, source_component=190)
        try:
            gps, texts, acks, sys_status, est_status, gpos, lpos, imu, press = [], [], [], [], [], [], [], [], []
            asked = False
            armed_ok = None
            end = time.monotonic() + 60.0  # start-up (imports, compiled-code cache) included
            sent_early, next_late = False, 9.0
            while time.monotonic() < end and (armed_ok is None or not gps or gps[-1].time_usec < 12e6):
                m = gcs.recv_match(blocking=True, timeout=0.2)
                if m is None:
                    continue
                kind = m.get_type()
                if kind == "HEARTBEAT" and m.get_srcSystem() == SYS:
                    gcs.mav.heartbeat_send(6, 8, 0, 0, 0)
                    if not asked:  # ESTIMATOR_STATUS at 5 Hz, SYS_STATUS at 5 Hz
                        gcs.mav.command_long_send(SYS, 1, 511, 0, 230, 200000, 0, 0, 0, 0, 0)
                        gcs.mav.command_long_send(SYS, 1, 511, 0, 1, 200000, 0, 0, 0, 0, 0)
                        gcs.mav.command_long_send(SYS, 1, 511, 0, 105, 100000, 0, 0, 0, 0, 0)
                        gcs.mav.command_long_send(SYS, 1, 511, 0, 29, 100000, 0, 0, 0, 0, 0)
                        asked = True
                elif kind == "SYS_STATUS":
                    sys_status.append((gps[-1].time_usec if gps else 0, m))
                elif kind == "ESTIMATOR_STATUS":
                    est_status.append(m)
                elif kind == "HIGHRES_IMU":
                    imu.append(m)
                elif kind == "SCALED_PRESSURE":
                    press.append(m)
                elif kind == "LOCAL_POSITION_NED":
                    lpos.append(gps[-1].time_usec if gps else 0)
                elif kind == "GLOBAL_POSITION_INT":
                    gpos.append((gps[-1].time_usec if gps else 0, m))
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
                if armed_ok is None and t_sim > next_late:  # retried each simulated second, as a GCS does
                    gcs.mav.command_long_send(SYS, 1, 400, 1, 1, 0, 0, 0, 0, 0, 0)
                    next_late = t_sim + 1.0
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


    # SYS_STATUS: GPS present only once the EKF fuses GNSS (PX4's EstimatorChecks); PREARM_CHECK healthy then
    gps_bit, prearm = 0x20, 0x10000000
    early = [m for t, m in sys_status if 1e6 < t < 6e6]
    late = [m for t, m in sys_status if t > 8.5e6]
    assert early and all(not m.onboard_control_sensors_present & gps_bit for m in early)
    assert all(m.onboard_control_sensors_enabled & gps_bit and not m.onboard_control_sensors_health & prearm
               for m in early)
    assert late and all(m.onboard_control_sensors_present & gps_bit and m.onboard_control_sensors_health & gps_bit
                        for m in late)
    # ESTIMATOR_STATUS: EKF2's solution flags and 1-sigma accuracies
    ready = 1 | 2 | 4 | 8 | 16 | 32 | 256 | 512
    e_early = [m for m in est_status if 1.5e6 < m.time_usec < 6e6]
    e_late = [m for m in est_status if m.time_usec > 8.5e6]
    assert e_early and all(m.flags & 1 and not m.flags & 16 for m in e_early)
    assert e_late and all(m.flags & ready == ready for m in e_late)
    assert all(0.05 < m.pos_horiz_accuracy < 1.5 and m.pos_vert_accuracy < 0.2 for m in e_late)
    assert all(m.vel_ratio < 1 and m.pos_horiz_ratio < 1 for m in e_late)
    # HIGHRES_IMU (bias-corrected, abs_pressure in Pa as PX4 sends it) and SCALED_PRESSURE (hPa) at rest at home
    from pygeomag import GeoMag

    from sim.sensors.models import isa_pressure

    field = GeoMag().calculate(glat=47.397742, glon=8.545594, alt=0.488, time=2026.0)
    p_home = isa_pressure(488.0)
    settled = [m for m in imu if m.time_usec > 2e6]
    assert len(settled) > 20
    for m in settled:
        assert abs(m.zacc + 9.80665) < 0.4 and abs(m.xacc) < 0.4 and abs(m.yacc) < 0.4
        assert max(abs(m.xgyro), abs(m.ygyro), abs(m.zgyro)) < 0.03
        assert abs(m.xmag - field.x * 1e-5) < 0.03 and abs(m.zmag - field.z * 1e-5) < 0.04
        assert abs(m.abs_pressure - p_home) < 8 and abs(m.pressure_alt - 488.0) < 0.7
        assert m.fields_updated & 0x3F == 0x3F
    assert any(m.fields_updated & 0x1C0 == 0x1C0 for m in settled)
    assert press and all(abs(m.press_abs - p_home / 100) < 0.08 and 1000 < m.temperature < 1300 for m in press)
    # LOCAL_POSITION_NED only while the local position is valid (PX4: xy_valid and v_xy_valid)
    assert lpos and all(t > 7.0e6 for t in lpos)
    # GLOBAL_POSITION_INT is the estimate: on the ground at home it sits where GNSS puts it, not at home
    g_late = [m for t, m in gpos if t > 9e6]
    fix = after[-1]
    assert g_late and any((m.lat, m.lon) != (473977420, 85455940) for m in g_late)
    assert all(abs(m.lat - fix.lat) < 60 and abs(m.lon - fix.lon) < 90 for m in g_late)  # within ~0.7 m
