"""Issue 8, acceptance 8: what a MAVLink client decodes of the sensors and the estimator, message by message,
against the vehicle's own sensor and estimator state at the instant the message was built.

One in-process vehicle on `default` sensors (the Flight and its Endpoint, real UDP on loopback), a pymavlink
client on the API link asking for every message at 25 Hz; a probe task after the MAVLink task records the
sensor samples and the EKF state on every service tick, keyed by the message's own timestamp.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from pymavlink import mavutil
from vehicle_proc import free_udp_port

from sim import load_vehicle
from sim.layout import S_TIME
from sim.sensors import profile
from sim.sensors.layout import (
    B_ALT, B_PRESS, B_TEMP, G_ALT, G_EPH, G_EPV, G_FIX, G_HDOP, G_LAT, G_LON, G_SACC, G_SATS, G_VDOP, I_ACC,
    I_GYRO, I_T, M_FIELD,
)
from vfc.estimator.core import E_P, E_TH, E_V, X_BA, X_BG, rot
from vfc.flight import Flight
from vfc.link.connection import Link
from vfc.link.endpoint import Endpoint
from vfc.link.mavlink import mav
from vfc.params import ParamRegistry

HOME = (47.397742, 8.545594, 488.0)
SYS = 1
G0 = 9.80665
IDS = {"GPS_RAW_INT": 24, "SYS_STATUS": 1, "ESTIMATOR_STATUS": 230, "HIGHRES_IMU": 105, "SCALED_IMU": 26,
       "ODOMETRY": 331}



@pytest.fixture(scope="module")
def session():
    """(messages by type, probe records by time_usec): 14 s of sim time, past alignment and GNSS checks,
    through arming and the first seconds of a take-off, so every flag has changed at least once."""
    flight = Flight(load_vehicle("f450"), ParamRegistry(), HOME, trace_hz=0.0, sensors=profile("default"),
                    sensor_seed=3)
    client_port = free_udp_port()
    link = Link("api", ("127.0.0.1", 0), [("127.0.0.1", client_port)], SYS, link_id=1)
    client = mavutil.mavlink_connection(f"udpin:127.0.0.1:{client_port}", source_system=255, source_component=190)
    ep = Endpoint(flight, [link], SYS)
    s = flight.sensing
    probe: dict[int, dict] = {}

    def record(_t):
        e = s.ekf
        # keyed by the time of the sensing step the telemetry reports (x_prev: the last IMU tick)
        probe[int(round(s.x_prev[S_TIME] * 1e6)) if s.x_prev is not None else -1] = dict(t_ms=flight.t * 1e3,
            pos=e.pos.copy(), vel=e.vel.copy(), q=e.q.copy(), gyro=e.gyro.copy(), P=e.P.copy(), X=e.X.copy(),
            imu=None if s.last_imu is None else s.last_imu.copy(), mag=None if s.last_mag is None else s.last_mag.copy(),
            baro=None if s.last_baro is None else s.last_baro.copy(), fix=None if s.last_fix is None else s.last_fix.copy(),
            st=dict(vars(e.status)), local=e.local_position_valid, armed=flight.ap.commander.armed,
            prearm=flight.ap.commander.prearm_failure())

    flight.add_task("probe", 250.0, record)  # after the MAVLink task: the same tick's state
    got: dict[str, list] = {k: [] for k in IDS}

    def drain():
        while (m := client.recv_match(blocking=False)) is not None:
            if m.get_type() in got:
                got[m.get_type()].append(m)

    try:
        flight.run(t_max=0.5)
        drain()  # the vehicle has learned nothing of us yet: say hello and ask for every message at 25 Hz
        client.mav.heartbeat_send(6, 8, 0, 0, 0)
        flight.run(t_max=1.0)
        for mid in IDS.values():
            client.mav.command_long_send(SYS, 1, mav.MAV_CMD_SET_MESSAGE_INTERVAL, 0, mid, 40000, 0, 0, 0, 0, 0)
        while flight.t < 14.0:
            flight.run(t_max=flight.t + 0.5)
            drain()
            if flight.t > 11.0 and not flight.ap.commander.armed:
                flight.ap.commander.takeoff(2.0)
                flight.ap.commander.arm()
        drain()
    finally:
        ep.close()
        client.close()
    return got, probe


def _at(probe, t_us: int) -> dict:
    assert t_us in probe, f"no probe at {t_us} us"
    return probe[t_us]


def test_gps_raw_int_is_the_receivers_last_fix_in_px4_units(session):
    got, probe = session
    msgs = got["GPS_RAW_INT"]
    assert len(msgs) > 100
    seen_fix = 0
    for m in msgs:
        f = _at(probe, m.time_usec)["fix"]
        if f is None:
            assert m.fix_type == 0 and m.eph == 0xFFFF
            continue
        seen_fix += 1
        assert m.fix_type == int(f[G_FIX]) and m.satellites_visible == int(f[G_SATS])
        assert (m.lat, m.lon) == (round(f[G_LAT] * 1e7), round(f[G_LON] * 1e7))
        assert m.alt == round(f[G_ALT] * 1000)
        assert (m.eph, m.epv) == (round(f[G_HDOP] * 100), round(f[G_VDOP] * 100))  # DOP x 100, not metres
        assert (m.h_acc, m.v_acc, m.vel_acc) == (round(f[G_EPH] * 1000), round(f[G_EPV] * 1000),
                                                  round(f[G_SACC] * 1000))
    assert seen_fix > 50
    assert {m.fix_type for m in msgs} >= {1, 3}  # no fix during the receiver's lock time, then 3D


def test_sys_status_bits_follow_the_estimator(session):
    got, probe = session
    times = np.array(sorted(probe))
    gps, ahrs, xy, prearm = 0x20, 0x200000, 0x4000, 0x10000000
    checked = 0
    # SYS_STATUS carries no time: judge the first 20 (all before GNSS fusion) and the last 20 (after)
    msgs = got["SYS_STATUS"]
    assert len(msgs) > 100
    # the first messages: before GNSS fusion (GPS not present but enabled, XY not healthy, not armable)
    early, late = msgs[:20], msgs[-20:]
    early_state = [probe[t] for t in times[:int(0.3 * len(times))]]
    assert all(not p["st"]["gnss_fusing"] for p in early_state[:50])
    for m in early:
        assert not m.onboard_control_sensors_present & gps and m.onboard_control_sensors_enabled & gps
        assert not m.onboard_control_sensors_health & xy and not m.onboard_control_sensors_health & prearm
        checked += 1
    last = probe[times[-1]]
    assert last["st"]["gnss_fusing"] and last["local"]
    for m in late:
        assert m.onboard_control_sensors_present & gps and m.onboard_control_sensors_health & gps
        assert m.onboard_control_sensors_health & (ahrs | xy) == ahrs | xy
        checked += 1
    # PREARM_CHECK health tracks the commander's verdict: unhealthy in the window before it could arm
    n_unarmable = sum(1 for t in times if probe[t]["prearm"])
    assert 0 < n_unarmable < len(times)
    assert any(m.onboard_control_sensors_health & prearm for m in msgs)
    assert checked == 40


def test_estimator_status_flags_and_accuracies_are_the_ekfs(session):
    got, probe = session
    msgs = got["ESTIMATOR_STATUS"]
    assert len(msgs) > 100
    for m in msgs:
        p = _at(probe, m.time_usec)
        st = p["st"]
        aligned = st["tilt_aligned"] and st["yaw_aligned"]
        assert bool(m.flags & 1) == aligned                      # ATTITUDE
        assert bool(m.flags & 2) == bool(m.flags & 8) == p["local"]  # VELOCITY_HORIZ, POS_HORIZ_REL
        assert bool(m.flags & 128) == st["at_rest"]              # CONST_POS_MODE: vehicle at rest
        assert bool(m.flags & 512) == st["gnss_fusing"]          # PRED_POS_HORIZ_ABS
        assert bool(m.flags & 1024) == (st["vel_test_ratio"] > 1 or st["pos_test_ratio"] > 1)  # GPS_GLITCH
        assert m.vel_ratio == pytest.approx(st["vel_test_ratio"], rel=1e-6, abs=1e-30)
        assert m.pos_horiz_ratio == pytest.approx(st["pos_test_ratio"], rel=1e-6, abs=1e-30)
        assert m.pos_vert_ratio == pytest.approx(st["hgt_test_ratio"], rel=1e-6, abs=1e-30)
        if st["tilt_aligned"]:
            d = np.diag(p["P"])
            assert m.pos_horiz_accuracy == pytest.approx(math.sqrt(d[E_P] + d[E_P + 1]), rel=1e-6)
            assert m.pos_vert_accuracy == pytest.approx(math.sqrt(d[E_P + 2]), rel=1e-6)
    flags = {m.flags for m in msgs}
    assert any(f & 128 for f in flags) and any(not f & 128 for f in flags)  # at rest, then taking off
    assert any(f & 512 for f in flags) and any(not f & 512 for f in flags)


def test_highres_imu_is_the_imu_minus_the_ekf_biases_and_the_raw_compass_and_baro(session):
    got, probe = session
    msgs = [m for m in got["HIGHRES_IMU"] if m.time_usec > 1.5e6]
    assert len(msgs) > 100
    for m in msgs:
        # the message carries the IMU sample's own time; find the probe tick that held that sample
        p = next(probe[t] for t in sorted(probe) if probe[t]["imu"] is not None
                 and int(round(probe[t]["imu"][I_T] * 1e6)) == m.time_usec)
        imu, X = p["imu"], p["X"]
        acc = imu[I_ACC:I_ACC + 3] - X[X_BA:X_BA + 3]
        gyr = imu[I_GYRO:I_GYRO + 3] - X[X_BG:X_BG + 3]
        assert (m.xacc, m.yacc, m.zacc) == pytest.approx(tuple(acc), abs=1e-5)
        assert (m.xgyro, m.ygyro, m.zgyro) == pytest.approx(tuple(gyr), abs=1e-6)
        assert (m.xmag, m.ymag, m.zmag) == pytest.approx(tuple(p["mag"][M_FIELD:M_FIELD + 3]), abs=1e-6)
        assert m.abs_pressure == pytest.approx(p["baro"][B_PRESS], rel=1e-6)  # Pa, as PX4 sends it
        assert m.pressure_alt == pytest.approx(p["baro"][B_ALT], abs=1e-3)
        assert m.temperature == pytest.approx(p["baro"][B_TEMP], abs=1e-4)
        assert m.fields_updated & 0x3F == 0x3F


def test_scaled_imu_is_the_sensor_reading_in_milli_units(session):
    got, probe = session
    msgs = [m for m in got["SCALED_IMU"] if m.time_boot_ms > 1500]
    assert len(msgs) > 100
    by_ms = {int(round(p["t_ms"])): p for p in probe.values()}
    for m in msgs:
        p = by_ms[m.time_boot_ms]
        imu, mag = p["imu"], p["mag"]
        # no EKF bias removed: the accelerometer's own turn-on bias is in it (PX4's sensor_accel instance 0)
        assert (m.xacc, m.yacc, m.zacc) == tuple(round(a * 1000 / G0) for a in imu[I_ACC:I_ACC + 3])
        assert (m.xgyro, m.ygyro, m.zgyro) == tuple(round(w * 1000) for w in imu[I_GYRO:I_GYRO + 3])
        assert (m.xmag, m.ymag, m.zmag) == tuple(round(b * 1000) for b in mag[M_FIELD:M_FIELD + 3])
        assert m.temperature == round(p["baro"][B_TEMP] * 100)
    at_rest = [m for m in msgs if m.time_boot_ms < 10000]
    assert all(abs(m.zacc + 1000) < 50 for m in at_rest)  # -1 g on a level vehicle, in mG


def test_odometry_is_the_estimate_in_local_ned_with_body_frd_velocity_and_its_variances(session):
    got, probe = session
    msgs = [m for m in got["ODOMETRY"] if m.time_usec > 1.5e6]
    assert len(msgs) > 100
    moving = 0
    for m in msgs:
        p = _at(probe, m.time_usec)
        assert (m.frame_id, m.child_frame_id, m.estimator_type) == (mav.MAV_FRAME_LOCAL_NED, mav.MAV_FRAME_BODY_FRD,
                                                                    mav.MAV_ESTIMATOR_TYPE_AUTOPILOT)
        assert (m.x, m.y, m.z) == pytest.approx(tuple(p["pos"]), abs=1e-5)
        assert tuple(m.q) == pytest.approx(tuple(p["q"]), abs=1e-6)
        v_body = rot(p["q"]).T @ p["vel"]
        assert (m.vx, m.vy, m.vz) == pytest.approx(tuple(v_body), abs=1e-6)
        assert (m.rollspeed, m.pitchspeed, m.yawspeed) == pytest.approx(tuple(p["gyro"]), abs=1e-6)
        d = np.diag(p["P"])
        # PX4's indices of the 6x6 upper triangle: x, y, z variances at 0, 6, 11, roll/pitch/yaw at 15, 18, 20
        assert [m.pose_covariance[i] for i in (0, 6, 11)] == pytest.approx(list(d[E_P:E_P + 3]), rel=1e-5)
        assert [m.pose_covariance[i] for i in (15, 18, 20)] == pytest.approx(list(d[E_TH:E_TH + 3]), rel=1e-5)
        pv = rot(p["q"]).T @ p["P"][E_V:E_V + 3, E_V:E_V + 3] @ rot(p["q"])
        assert [m.velocity_covariance[i] for i in (0, 6, 11)] == pytest.approx(list(np.diag(pv)), rel=1e-5)
        assert math.isnan(m.pose_covariance[1])  # off-diagonal: not given
        moving += abs(m.vz) > 0.2
    assert moving > 5  # the take-off: body velocity is the estimate's, not zero
