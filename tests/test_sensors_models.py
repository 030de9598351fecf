"""Sensor models: their statistics match their parameters, and they are exact where they should be."""

import math
from dataclasses import replace

import numpy as np
import pytest

from ground.missionfile import local_to_global
from sim import Plant, load_vehicle
from sim.frames import quat_from_euler, rotation_matrix
from sim.layout import S_POS, S_QUAT, S_TIME, S_VEL
from sim.sensors import Fault, GnssConfig, ImuConfig, MagConfig, RangeConfig, Sensors, ned_to_global, profile
from sim.sensors.layout import (
    B_ALT, B_PRESS, G_EPH, G_FIX, G_NED, G_SATS, G_T, G_TARR, G_VEL, I_ACC, I_CLIP, I_GYRO, M_FIELD, R_DIST,
    R_VALID,
)
from sim.sensors.models import isa_pressure

HOME = (47.397742, 8.545594, 488.0)
G = 9.80665
DT = 0.0025


@pytest.fixture(scope="module")
def x0():
    return Plant(load_vehicle("f450")).initial_state()


def at(x, t, pos=None, vel=None, q=None):
    y = x.copy()
    y[S_TIME] = t
    if pos is not None:
        y[S_POS:S_POS + 3] = pos
    if vel is not None:
        y[S_VEL:S_VEL + 3] = vel
    if q is not None:
        y[S_QUAT:S_QUAT + 4] = q
    return y


def imu_series(sensors, x, n, q=None):
    out = np.empty((n, 9))
    prev = at(x, 0.0, q=q)
    for k in range(n):
        cur = at(x, (k + 1) * DT, q=q)
        out[k] = sensors.imu(prev, cur)
        prev = cur
    return out


def test_imu_white_noise_sigma_is_density_over_sqrt_dt_and_mean_is_gravity_in_body(x0):
    imu = ImuConfig(gyro_bias_init=0.0, gyro_bias_rw=0.0, accel_bias_init=0.0, accel_bias_rw=0.0)
    cfg = replace(profile("default"), imu=imu)
    q = quat_from_euler(0.2, -0.1, 1.0)
    s = imu_series(Sensors(cfg, HOME, seed=3), x0, 20000, q)
    gyro, acc = s[:, I_GYRO:I_GYRO + 3], s[:, I_ACC:I_ACC + 3]
    # 20000 samples: the sample sigma is within 2 % (3 sigma of its estimate is 1.5 %)
    np.testing.assert_allclose(gyro.std(axis=0), imu.gyro_noise / math.sqrt(DT), rtol=0.02)
    np.testing.assert_allclose(acc.std(axis=0), imu.accel_noise / math.sqrt(DT), rtol=0.02)
    f_body = rotation_matrix(q).T @ np.array([0.0, 0.0, -G])
    np.testing.assert_allclose(acc.mean(axis=0), f_body, atol=4 * imu.accel_noise / math.sqrt(DT * 20000))
    np.testing.assert_allclose(gyro.mean(axis=0), 0.0, atol=4 * imu.gyro_noise / math.sqrt(DT * 20000))


def test_imu_turn_on_bias_spread_matches_its_sigma(x0):
    biases = np.array([Sensors(profile("default"), HOME, seed=k).imu_bias for k in range(2000)])
    imu = ImuConfig()
    np.testing.assert_allclose(biases[:, :3].std(axis=0), imu.gyro_bias_init, rtol=0.08)
    np.testing.assert_allclose(biases[:, 3:].std(axis=0), imu.accel_bias_init, rtol=0.08)


def _allan(y, dt, m):
    """Overlapping Allan variance of rate samples y at cluster size m."""
    theta = np.cumsum(y) * dt
    tau = m * dt
    d = theta[2 * m:] - 2 * theta[m:-m] + theta[:-2 * m]
    return np.mean(d * d) / (2 * tau * tau)


def test_gyro_allan_variance_shows_white_noise_and_bias_random_walk(x0):
    n_d, k_rw = 2e-3, 2e-3  # rad/s/sqrt(Hz) and rad/s^2/sqrt(Hz): both regions visible in 300 s
    imu = ImuConfig(gyro_noise=n_d, gyro_bias_rw=k_rw, gyro_bias_init=0.0, gyro_lsb=0.0)
    s = imu_series(Sensors(replace(profile("default"), imu=imu), HOME, seed=5), x0, 120000)
    gyro = s[:, I_GYRO:I_GYRO + 3]
    for m, expect in ((40, n_d ** 2 / (40 * DT)), (8000, k_rw ** 2 * 8000 * DT / 3 + n_d ** 2 / (8000 * DT))):
        avar = np.mean([_allan(gyro[:, i], DT, m) for i in range(3)])
        # white region: tight; random-walk region (tau = 20 s in 300 s, 3 axes): loose statistics
        tol = 0.1 if m == 40 else 0.5
        assert abs(avar / expect - 1) < tol, (m, avar, expect)


def test_accel_clips_at_its_range_and_is_quantised(x0):
    s = Sensors(profile("default"), HOME, seed=1)
    imu = ImuConfig()
    hard = s.imu(at(x0, 0.0), at(x0, DT, vel=(0.0, 0.0, -1.0)))  # 400 m/s^2 up in one interval
    assert int(hard[I_CLIP]) & 4 and hard[I_ACC + 2] == pytest.approx(-imu.accel_range)
    calm = imu_series(s, x0, 50)
    for col, lsb in ((I_GYRO, imu.gyro_lsb), (I_ACC, imu.accel_lsb)):
        counts = calm[:, col:col + 3] / lsb
        np.testing.assert_allclose(counts, np.round(counts), atol=1e-6)


def test_imu_rate_and_specific_force_are_exact_without_noise(x0):
    imu = ImuConfig(gyro_noise=0, accel_noise=0, gyro_bias_init=0, accel_bias_init=0, gyro_bias_rw=0,
                    accel_bias_rw=0, gyro_lsb=0, accel_lsb=0)
    s = Sensors(replace(profile("default"), imu=imu), HOME)
    w = np.array([0.3, -0.2, 0.5])  # constant body rate for one interval
    q0 = quat_from_euler(0.1, 0.05, 0.3)
    ang = np.linalg.norm(w) * DT
    dq = np.r_[math.cos(ang / 2), math.sin(ang / 2) * w / np.linalg.norm(w)]
    from sim.frames import quat_mul
    q1 = quat_mul(q0, dq)
    a_world = np.array([1.0, -2.0, -3.0])
    out = s.imu(at(x0, 0.0, q=q0), at(x0, DT, q=q1, vel=a_world * DT))
    np.testing.assert_allclose(out[I_GYRO:I_GYRO + 3], w, rtol=1e-9)
    q_mid = quat_mul(q0, np.r_[math.cos(ang / 4), math.sin(ang / 4) * w / np.linalg.norm(w)])
    f = rotation_matrix(q_mid).T @ (a_world - [0, 0, G])
    np.testing.assert_allclose(out[I_ACC:I_ACC + 3], f, rtol=1e-9)


def test_baro_is_isa_with_its_noise_and_follows_a_climb(x0):
    s = Sensors(profile("default"), HOME, seed=2)
    p = []
    for k in range(2000):
        b = s.poll(at(x0, k * 0.02, pos=(0, 0, 0))).baro
        if b is not None:
            p.append(b[B_PRESS])
    p = np.array(p)
    assert len(p) == 2000  # 50 Hz on a 50 Hz poll
    # ISA at 488 m AMSL: 95601 Pa (1976 US Standard Atmosphere table: 95461 Pa at 500 m)
    assert isa_pressure(500.0) == pytest.approx(95461, abs=2)
    assert p.mean() == pytest.approx(isa_pressure(488.0), abs=0.2)
    assert p.std() == pytest.approx(1.2, rel=0.06)
    b = s.poll(at(x0, 100.0, pos=(0, 0, -10.0))).baro
    assert b[B_ALT] == pytest.approx(498.0, abs=0.5)


def test_gnss_fix_arrives_after_its_delay_and_is_the_truth_at_its_time_of_validity(x0):
    gn = GnssConfig(pos_gm_sigma_h=0, pos_gm_sigma_v=0, pos_white_h=0, pos_white_v=0, vel_noise_h=0,
                    vel_noise_v=0)
    s = Sensors(replace(profile("default"), gnss=gn), HOME)
    fixes = []
    for k in range(4000):  # 10 s at 400 Hz, moving north at 2 m/s
        t = k * DT
        for f in s.poll(at(x0, t, pos=(2.0 * t, 0, -1.0), vel=(2.0, 0, 0))).gnss or []:
            fixes.append((t, f))
    assert len(fixes) == pytest.approx(10 * gn.rate_hz, abs=1)
    for t_arr, f in fixes:
        assert t_arr - f[G_T] == pytest.approx(gn.delay_s, abs=DT)
        assert f[G_TARR] == pytest.approx(f[G_T] + gn.delay_s)
        assert f[G_NED] == pytest.approx(2.0 * f[G_T], abs=1e-9)  # truth at validity, not at arrival
        assert f[G_VEL] == pytest.approx(2.0)
    ts = np.array([f[G_T] for _, f in fixes])
    np.testing.assert_allclose(np.diff(ts), 1 / gn.rate_hz, atol=DT)
    locked = [f for _, f in fixes if f[G_T] >= gn.lock_time_s]
    unlocked = [f for _, f in fixes if f[G_T] < gn.lock_time_s]
    assert unlocked and all(f[G_FIX] == 1 and f[G_SATS] == 0 for f in unlocked)
    assert all(f[G_FIX] == 3 and f[G_SATS] == 14 for f in locked)


def test_gnss_position_error_is_gauss_markov_with_its_sigma_and_correlation_time(x0):
    gn = GnssConfig(pos_white_h=0.0, pos_white_v=0.0, pos_gm_tau=2.0, lock_time_s=0.0)
    s = Sensors(replace(profile("default"), gnss=gn), HOME, seed=11)
    errs = []
    for k in range(20000):  # 4000 s at 5 Hz
        t = k * 0.2
        for f in s.poll(at(x0, t)).gnss or []:
            errs.append(f[G_NED:G_NED + 3])
    e = np.array(errs)
    np.testing.assert_allclose(e.std(axis=0), [0.5, 0.5, 1.0], rtol=0.08)
    lag = int(gn.pos_gm_tau * gn.rate_hz)
    rho = np.mean([np.corrcoef(e[:-lag, i], e[lag:, i])[0, 1] for i in range(3)])
    assert rho == pytest.approx(math.exp(-1), abs=0.05)
    f = s.poll(at(x0, 4000.2)).gnss
    assert f is None or f[0][G_EPH] == pytest.approx(math.sqrt(2 * (0.5 ** 2)), rel=1e-9)


def test_gnss_latlon_uses_the_mission_files_projection():
    for ned in ((12.0, -7.5, -3.0), (-150.0, 230.0, 5.0)):
        lat, lon, alt = ned_to_global(HOME, ned)
        assert (lat, lon, alt) == pytest.approx(local_to_global(HOME, ned[0], ned[1], -ned[2]), abs=1e-12)


def test_mag_field_is_the_world_magnetic_model_at_home_rotated_into_the_body(x0):
    from pygeomag import GeoMag

    ref = GeoMag().calculate(glat=HOME[0], glon=HOME[1], alt=HOME[2] / 1000, time=2026.0)
    s = Sensors(profile("default"), HOME, seed=4)
    q = quat_from_euler(0.0, 0.0, math.radians(90.0))
    m = np.array([s.poll(at(x0, k * 0.02, q=q)).mag[M_FIELD:M_FIELD + 3] for k in range(5000)])
    expect = rotation_matrix(q).T @ (np.array([ref.x, ref.y, ref.z]) * 1e-5)
    np.testing.assert_allclose(m.mean(axis=0), expect, atol=4 * 0.03 / math.sqrt(5000))
    np.testing.assert_allclose(m.std(axis=0), MagConfig().noise, rtol=0.06)
    # the compass heading (level: atan2(-m_y, m_x)) plus the WMM declination is the true yaw, 90 deg
    mean = m.mean(axis=0)
    assert math.degrees(math.atan2(-mean[1], mean[0])) + ref.d == pytest.approx(90.0, abs=0.3)
    assert 0.45 < np.linalg.norm(expect) < 0.50  # ~48 uT at Zurich


def test_range_finder_reads_height_over_cos_tilt_plus_mount_offset(x0):
    cfg = replace(profile("default"), rng=RangeConfig(enabled=True, noise=0.0))
    s = Sensors(cfg, HOME)
    r = s.poll(at(x0, 0.0, pos=(0, 0, -3.0), q=quat_from_euler(math.radians(30), 0, 0))).rng
    assert r[R_VALID] == 1.0 and r[R_DIST] == pytest.approx(3.0 / math.cos(math.radians(30)) + 0.1)
    r = s.poll(at(x0, 0.1, pos=(0, 0, -50.0))).rng
    assert r[R_VALID] == 0.0
    r = s.poll(at(x0, 0.2)).rng
    assert r[R_VALID] == 1.0 and r[R_DIST] == pytest.approx(0.1)


def test_same_seed_same_samples_different_seed_different_and_streams_independent(x0):
    def run(seed, poll_others=True):
        s = Sensors(profile("default"), HOME, seed=seed)
        imu, other = [], []
        prev = at(x0, 0.0)
        for k in range(1, 800):
            cur = at(x0, k * DT, pos=(0.01 * k, 0, -0.001 * k))
            imu.append(s.imu(prev, cur))
            prev = cur
            if poll_others:
                got = s.poll(cur)
                other.extend(v for v in (got.baro, got.mag) if v is not None)
                other.extend(got.gnss or [])
        return np.array(imu), np.concatenate(other) if other else None

    a_imu, a_other = run(7)
    b_imu, b_other = run(7)
    assert a_imu.tobytes() == b_imu.tobytes() and a_other.tobytes() == b_other.tobytes()
    c_imu, _ = run(8)
    assert not np.array_equal(a_imu[:, I_GYRO], c_imu[:, I_GYRO])
    d_imu, _ = run(7, poll_others=False)  # the IMU's stream is its own
    assert a_imu.tobytes() == d_imu.tobytes()


def test_fault_table_switches_a_sensor_off_freezes_it_or_offsets_it(x0):
    s = Sensors(profile("default"), HOME, seed=1)
    first = s.poll(at(x0, 0.0)).baro
    s.faults.set("baro", Fault("stuck"))
    stuck = s.poll(at(x0, 1.0, pos=(0, 0, -20))).baro
    assert stuck[B_PRESS] == first[B_PRESS] and stuck[0] == 1.0
    s.faults.set("baro", Fault("offset", (100.0,)))
    off = s.poll(at(x0, 2.0)).baro
    assert off[B_PRESS] - isa_pressure(488.0) == pytest.approx(100.0, abs=6)
    s.faults.set("mag", Fault("off"))
    assert s.poll(at(x0, 3.0)).mag is None
    s.faults.set("mag", None)
    assert s.poll(at(x0, 4.0)).mag is not None
