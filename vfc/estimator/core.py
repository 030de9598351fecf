"""The error-state EKF's compiled maths: strapdown mechanisation, covariance prediction, scalar fusion.

Nominal state X (19 floats): quaternion body->world [w x y z] (0..3), velocity NED (4..6),
position NED (7..9), gyro bias rad/s (10..12), accel bias m/s^2 (13..15), GNSS position
bias m (16..18: the receiver's slowly wandering error, a first-order Gauss-Markov process),
barometer bias m (19: its offset from the height datum set at alignment, a random walk).
Error state (19): attitude error in the world frame (R_true = (I + [dth x]) R_est), dv, dp,
dbg, dba, db_gnss, db_baro. Every update is the Joseph form, computed in factored O(n^2) form for a
scalar measurement, then symmetrised; the error is injected into X and reset to zero.
"""

import math

import numpy as np
from numba import njit

from sim.layout import S_QUAT, S_TIME, S_VEL
from sim.sensors.layout import I_ACC, I_DT, I_GYRO, N_BARO, N_IMU, N_MAG, N_RNG
from sim.sensors.suite import N_SCHED
from sim.sensors.models import imu_tick, rot  # noqa: F401  (R body->world, shared with the sensor models)

_CACHE = True

X_Q, X_V, X_P, X_BG, X_BA, X_BN, X_BB = 0, 4, 7, 10, 13, 16, 19
N_X = 20
E_TH, E_V, E_P, E_BG, E_BA, E_BN, E_BB = 0, 3, 6, 9, 12, 15, 18
N_E = 19

# prm slots (filled by vfc.estimator.ekf from the EKF2_* parameters)
K_GYR_NOISE, K_ACC_NOISE, K_GYR_B_NOISE, K_ACC_B_NOISE = 0, 1, 2, 3
K_GPSB_SD, K_GPSB_TAU, K_PREDICT_DT, K_G = 4, 5, 6, 7
K_GYR_B_LIM, K_ACC_B_LIM, K_BARO_BRW = 8, 9, 10
K_ACC_NOISE_NOM = 11  # EKF2_ACC_NOISE (K_ACC_NOISE is BADACC_BIAS_PNOISE while bad_acc_vertical)
N_K = 12


@njit(cache=_CACHE)
def qmul(a, b):
    out = np.empty(4)
    out[0] = a[0] * b[0] - a[1] * b[1] - a[2] * b[2] - a[3] * b[3]
    out[1] = a[0] * b[1] + a[1] * b[0] + a[2] * b[3] - a[3] * b[2]
    out[2] = a[0] * b[2] - a[1] * b[3] + a[2] * b[0] + a[3] * b[1]
    out[3] = a[0] * b[3] + a[1] * b[2] - a[2] * b[1] + a[3] * b[0]
    return out


@njit(cache=_CACHE)
def qexp(v):
    """Quaternion of the rotation vector v."""
    a = math.sqrt(v[0] * v[0] + v[1] * v[1] + v[2] * v[2])
    out = np.empty(4)
    out[0] = math.cos(0.5 * a)
    s = math.sin(0.5 * a) / a if a > 1e-12 else 0.5
    out[1], out[2], out[3] = s * v[0], s * v[1], s * v[2]
    return out


@njit(cache=_CACHE)
def qnorm(q):
    n = math.sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3])
    if q[0] < 0:
        n = -n
    for i in range(4):
        q[i] /= n


@njit(cache=_CACHE)
def _qstep(w, x, y, z, vx, vy, vz):
    """q * exp(v) for a rotation vector v, as four floats (no allocation)."""
    a = math.sqrt(vx * vx + vy * vy + vz * vz)
    c = math.cos(0.5 * a)
    k = math.sin(0.5 * a) / a if a > 1e-12 else 0.5
    hx, hy, hz = k * vx, k * vy, k * vz
    return (w * c - x * hx - y * hy - z * hz, w * hx + x * c + y * hz - z * hy,
            w * hy - x * hz + y * c + z * hx, w * hz + x * hy - y * hx + z * c)


@njit(cache=_CACHE)
def mech3(X, gx, gy, gz, ax, ay, az, dt, g):
    """Strapdown step of q, v, p over dt with bias-corrected IMU averages (mid-interval attitude);
    returns the world-frame delta velocity (gravity included) as three floats. Allocation-free."""
    tx, ty, tz = (gx - X[X_BG]) * dt, (gy - X[X_BG + 1]) * dt, (gz - X[X_BG + 2]) * dt
    ux, uy, uz = (ax - X[X_BA]) * dt, (ay - X[X_BA + 1]) * dt, (az - X[X_BA + 2]) * dt
    w, x, y, z = X[X_Q], X[X_Q + 1], X[X_Q + 2], X[X_Q + 3]
    mw, mx, my, mz = _qstep(w, x, y, z, 0.5 * tx, 0.5 * ty, 0.5 * tz)
    # R(q_mid) u
    dx = (1 - 2 * (my * my + mz * mz)) * ux + 2 * (mx * my - mw * mz) * uy + 2 * (mx * mz + mw * my) * uz
    dy = 2 * (mx * my + mw * mz) * ux + (1 - 2 * (mx * mx + mz * mz)) * uy + 2 * (my * mz - mw * mx) * uz
    dz = 2 * (mx * mz - mw * my) * ux + 2 * (my * mz + mw * mx) * uy + (1 - 2 * (mx * mx + my * my)) * uz + g * dt
    nw, nx, ny, nz = _qstep(w, x, y, z, tx, ty, tz)
    n = math.sqrt(nw * nw + nx * nx + ny * ny + nz * nz)
    if nw < 0:
        n = -n
    X[X_Q], X[X_Q + 1], X[X_Q + 2], X[X_Q + 3] = nw / n, nx / n, ny / n, nz / n
    X[X_P] += (X[X_V] + 0.5 * dx) * dt
    X[X_P + 1] += (X[X_V + 1] + 0.5 * dy) * dt
    X[X_P + 2] += (X[X_V + 2] + 0.5 * dz) * dt
    X[X_V] += dx
    X[X_V + 1] += dy
    X[X_V + 2] += dz
    return dx, dy, dz


@njit(cache=_CACHE)
def mech(X, gyro, acc, dt, g):
    """mech3 on arrays; returns the world-frame delta velocity as an array."""
    dx, dy, dz = mech3(X, gyro[0], gyro[1], gyro[2], acc[0], acc[1], acc[2], dt, g)
    out = np.empty(3)
    out[0], out[1], out[2] = dx, dy, dz
    return out


@njit(cache=_CACHE)
def predict_cov(P, X, dvw_sum, dt, prm, Q_scale):
    """P <- F P F^T + Q over an accumulated interval dt (F from the world delta velocity and R)."""
    r = rot(X[X_Q:X_Q + 4])
    F = np.eye(N_E)
    # attitude error driven by the gyro bias error: dth' = -R dbg
    for i in range(3):
        for j in range(3):
            F[E_TH + i, E_BG + j] = -r[i, j] * dt
            F[E_V + i, E_BA + j] = -r[i, j] * dt
        F[E_P + i, E_V + i] = dt
    # dv' = -[(R f) x] dth
    ax, ay, az = dvw_sum[0], dvw_sum[1], dvw_sum[2] - prm[K_G] * dt
    F[E_V + 0, E_TH + 1] = az
    F[E_V + 0, E_TH + 2] = -ay
    F[E_V + 1, E_TH + 0] = -az
    F[E_V + 1, E_TH + 2] = ax
    F[E_V + 2, E_TH + 0] = ay
    F[E_V + 2, E_TH + 1] = -ax
    phi = math.exp(-dt / prm[K_GPSB_TAU])
    for i in range(3):
        F[E_BN + i, E_BN + i] = phi
    # FP with F's sparsity, then (FP) F^T
    FP = np.zeros((N_E, N_E))
    for i in range(N_E):
        for k in range(N_E):
            f = F[i, k]
            if f != 0.0:
                for j in range(N_E):
                    FP[i, j] += f * P[k, j]
    Pn = np.zeros((N_E, N_E))
    for j in range(N_E):
        for k in range(N_E):
            f = F[j, k]
            if f != 0.0:
                for i in range(N_E):
                    Pn[i, j] += FP[i, k] * f
    # process noise: EKF2's convention, sigma given at the filter rate (var = (sigma dt)^2 per step of
    # EKF2_PREDICT_US), scaled to the actual interval so the accumulated variance does not depend on it
    h = prm[K_PREDICT_DT]
    qa = (prm[K_GYR_NOISE] * h) ** 2 * dt / h
    qv = (prm[K_ACC_NOISE] * h) ** 2 * dt / h
    qbg = (prm[K_GYR_B_NOISE] * h) ** 2 * dt / h
    qba = (prm[K_ACC_B_NOISE] * h) ** 2 * dt / h
    for i in range(3):
        Pn[E_TH + i, E_TH + i] += qa
        Pn[E_V + i, E_V + i] += qv
        Pn[E_BG + i, E_BG + i] += qbg
        Pn[E_BA + i, E_BA + i] += qba
        sd = prm[K_GPSB_SD] * (2.0 if i == 2 else 1.0)
        Pn[E_BN + i, E_BN + i] += sd * sd * (1.0 - phi * phi)
    Pn[E_BB, E_BB] += prm[K_BARO_BRW] ** 2 * dt
    for i in range(N_E):
        for j in range(i + 1, N_E):
            m = 0.5 * (Pn[i, j] + Pn[j, i])
            Pn[i, j] = m
            Pn[j, i] = m
    P[:, :] = Pn


@njit(cache=_CACHE)
def fuse(X, P, H, innov, R, gate, prm, mask):
    """One scalar measurement: innovation test ratio, and if it passes the gate a Joseph-form update
    with the gain restricted to the states where mask is 1 (all ones: the ordinary EKF update).

    Returns (test ratio = innov^2 / (gate^2 S), innovation variance S, accepted 1/0).
    """
    PH = P @ H
    S = H @ PH + R
    if not S > 0.0:
        return np.inf, S, 0.0
    ratio = innov * innov / (gate * gate * S)
    if ratio > 1.0:
        return ratio, S, 0.0
    K = PH / S * mask
    # Joseph form (I - K H) P (I - K H)^T + K R K^T, factored: M = P - K (H P); P' = M - (M H) K^T + R K K^T
    # (element by element, in place: the same operations as the outer products, without their arrays)
    M = np.empty((N_E, N_E))
    for i in range(N_E):
        for j in range(N_E):
            M[i, j] = P[i, j] - K[i] * PH[j]
    MH = M @ H
    for i in range(N_E):
        for j in range(N_E):
            M[i, j] = (M[i, j] - MH[i] * K[j]) + R * (K[i] * K[j])
    for i in range(N_E):
        for j in range(i + 1, N_E):
            m = 0.5 * (M[i, j] + M[j, i])
            P[i, j] = m
            P[j, i] = m
        d = M[i, i]
        P[i, i] = 1e-18 if d < 1e-18 else d
    inject(X, K * innov, prm)
    return ratio, S, 1.0


@njit(cache=_CACHE)
def inject(X, dx, prm):
    """Add an error-state correction to the nominal state (attitude: q <- exp(dth) q, world frame)."""
    q = qmul(qexp(dx[E_TH:E_TH + 3]), X[X_Q:X_Q + 4])
    qnorm(q)
    X[X_Q:X_Q + 4] = q
    for i in range(3):
        X[X_V + i] += dx[E_V + i]
        X[X_P + i] += dx[E_P + i]
        X[X_BG + i] = min(max(X[X_BG + i] + dx[E_BG + i], -prm[K_GYR_B_LIM]), prm[K_GYR_B_LIM])
        X[X_BA + i] = min(max(X[X_BA + i] + dx[E_BA + i], -prm[K_ACC_B_LIM]), prm[K_ACC_B_LIM])
        X[X_BN + i] += dx[E_BN + i]
    X[X_BB] += dx[E_BB]


@njit(cache=_CACHE)
def yaw_of(q):
    return math.atan2(2 * (q[1] * q[2] + q[0] * q[3]), 1 - 2 * (q[2] * q[2] + q[3] * q[3]))


@njit(cache=_CACHE)
def mag_heading(q, mag_body, declination):
    """Compass heading fusion: (innovation, H, horizontal field strength).

    The innovation is the declination minus the bearing of the field tilt-compensated with the
    estimated attitude, R_est m_body. A world-frame attitude error dth moves that field by
    m x dth, so H = (-m_x m_z / h^2, -m_y m_z / h^2, 1): at Zurich's 63 deg inclination a tilt
    error moves the measured heading twice as much. The filter uses that H for the innovation
    variance and the covariance, but (see HEADING_MASK) corrects only yaw and its relatives.
    """
    mw = rot(q) @ mag_body
    h2 = mw[0] * mw[0] + mw[1] * mw[1]
    e = declination - math.atan2(mw[1], mw[0])
    H = np.zeros(N_E)
    H[E_TH + 0] = -mw[0] * mw[2] / h2
    H[E_TH + 1] = -mw[1] * mw[2] / h2
    H[E_TH + 2] = 1.0
    return math.atan2(math.sin(e), math.cos(e)), H, math.sqrt(h2)


def heading_mask():
    """Gain mask of the compass update (a Schmidt "consider" update): tilt and the horizontal accel
    biases are not corrected by the compass, as EKF2's heading fusion keeps magnetic disturbances
    out of tilt. The Joseph form holds for any gain, so the covariance stays honest."""
    m = np.ones(N_E)
    m[E_TH + 0] = m[E_TH + 1] = 0.0
    m[E_BA + 0] = m[E_BA + 1] = 0.0
    return m


HEADING_MASK = heading_mask()
ALL_STATES = np.ones(N_E)


@njit(cache=_CACHE)
def reintegrate(X, buf, start, n, cap, g, out):
    """The current-time output state: X (valid at the fusion horizon) run through n buffered IMU samples."""
    out[:] = X
    for k in range(n):
        r = (start + k) % cap
        mech3(out, buf[r, 2], buf[r, 3], buf[r, 4], buf[r, 5], buf[r, 6], buf[r, 7], buf[r, 1], g)


@njit(cache=_CACHE)
def imu_step(X, P, out, buf, idx, acc, gyro, accel, t, dt, horizon_t, meas_t, prm, g):
    """One IMU sample: buffer it, step the output state, and run the fusion-horizon state forward.

    idx = [head, n] of the ring buffer; acc = [sum of world delta-v x3, accumulated dt, horizon time].
    The horizon state runs through buffered samples no newer than horizon_t, predicting the
    covariance every EKF2_PREDICT_US, and stops (returning 1) right after reaching meas_t, where
    a measurement is due; the caller fuses it and calls advance() to go on.
    """
    cap = buf.shape[0]
    h = idx[0]
    buf[h, 0] = t
    buf[h, 1] = dt
    for i in range(3):
        buf[h, 2 + i] = gyro[i]
        buf[h, 5 + i] = accel[i]
    idx[0] = (h + 1) % cap
    idx[1] = min(idx[1] + 1, cap)
    mech3(out, gyro[0], gyro[1], gyro[2], accel[0], accel[1], accel[2], dt, g)
    return advance(X, P, buf, idx, acc, horizon_t, meas_t, prm, g)


@njit(cache=_CACHE)
def advance(X, P, buf, idx, acc, horizon_t, meas_t, prm, g):
    cap = buf.shape[0]
    while idx[1] > 0:
        tail = (idx[0] - idx[1]) % cap
        if buf[tail, 0] > horizon_t:
            return 0
        dx, dy, dz = mech3(X, buf[tail, 2], buf[tail, 3], buf[tail, 4], buf[tail, 5], buf[tail, 6], buf[tail, 7],
                           buf[tail, 1], g)
        acc[0] += dx
        acc[1] += dy
        acc[2] += dz
        acc[3] += buf[tail, 1]
        acc[4] = buf[tail, 0]
        idx[1] -= 1
        due = acc[4] >= meas_t
        if due or acc[3] >= prm[K_PREDICT_DT] - 1e-9:
            predict_cov(P, X, acc[0:3], acc[3], prm, 1.0)
            acc[0] = acc[1] = acc[2] = acc[3] = 0.0
        if due:
            return 1
    return 0


@njit(cache=_CACHE)
def horizon_reach(buf, idx, horizon_t):
    """The time of the newest buffered sample the fusion-horizon state will have run through once the
    horizon moves to horizon_t (-inf: none); every measurement up to it is fused on the way."""
    cap, n = buf.shape[0], idx[1]
    latest = -math.inf
    for j in range(n):
        tj = buf[(idx[0] - n + j) % cap, 0]
        if tj > horizon_t:
            break
        latest = tj
    return latest


# measurement kinds (the estimator's queue) and the scalar fusions' figures (fk, set by Ekf.set_params)
MEAS_BARO, MEAS_MAG, MEAS_GNSS, MEAS_RNG = 0, 1, 2, 3
MEAS_CLIP = 4  # not a measurement: an accelerometer sample that clipped, handled when the horizon reaches it
F_BARO_R, F_BARO_GATE, F_MAG_R, F_HDG_GATE, F_RNG_R, F_RNG_GATE, F_RNG_HMAX, F_MIN_RNG, F_DECL = range(9)
F_GPS_VZ_R = 9  # the vertical GNSS velocity's variance, (1.6 EKF2_GPS_V_NOISE)^2 (a height reset's)
F_GPS_V_NOISE, F_GPS_V_GATE, F_GPS_P_NOISE, F_GPS_P_GATE = 10, 11, 12, 13  # EKF2_GPS_V_NOISE, _V_GATE, _P_NOISE, _P_GATE
F_RESET_RV, F_RESET_RVD, F_RESET_RP = 14, 15, 16  # a reset to GNSS's velocity (horizontal, down), position variances
N_F = 17


@njit(cache=_CACHE)
def fuse_scalar(kind, d0, d1, d2, X, P, prm, fk, mask):
    """Fuse one barometer height (d0, m above the datum), compass field (d0..d2, body, gauss) or range
    finder distance (d0, m) at the fusion horizon. Returns (fused, innovation, its variance, test ratio,
    passed the gate); fused is False only for a range reading the filter does not use (too tilted, too high).
    mask: the states a height fusion may correct (Ekf._mask: accel bias axes out while their learning is
    inhibited); the compass corrects the heading only."""
    H = np.zeros(N_E)
    if kind == MEAS_BARO:
        H[E_P + 2] = -1.0
        H[E_BB] = 1.0
        innov = d0 + X[X_P + 2] - X[X_BB]
        ratio, var, ok = fuse(X, P, H, innov, fk[F_BARO_R], fk[F_BARO_GATE], prm, mask)
        return True, innov, var, ratio, ok
    if kind == MEAS_MAG:
        m = np.empty(3)
        m[0], m[1], m[2] = d0, d1, d2
        innov, H, _ = mag_heading(X[X_Q:X_Q + 4], m, fk[F_DECL])
        ratio, var, ok = fuse(X, P, H, innov, fk[F_MAG_R], fk[F_HDG_GATE], prm, HEADING_MASK)
        return True, innov, var, ratio, ok
    r22 = rot(X[X_Q:X_Q + 4])[2, 2]
    if r22 < 0.7 or -X[X_P + 2] > fk[F_RNG_HMAX]:
        return False, 0.0, 0.0, 0.0, False
    H[E_P + 2] = -1.0 / r22
    # flat ground at the home height; no clamp at the ground: an estimate below it must be pulled up
    # (a clamped prediction agreed with every on-ground reading while the height sank away)
    innov = d0 - (-X[X_P + 2] / r22 + fk[F_MIN_RNG])
    ratio, var, ok = fuse(X, P, H, innov, fk[F_RNG_R], fk[F_RNG_GATE], prm, mask)
    return True, innov, var, ratio, ok


# ---- the measurement queue: rows (t, kind, d0..d5) in time order (ties: arrival order), rows qi[0] to qi[1]
# pending; one array that the Python tick (Ekf._push, Ekf.imu) and the compiled IMU ticks share
Q_T, Q_KIND, Q_DATA = 0, 1, 2
N_Q = 8


@njit(cache=_CACHE)
def queue_push(queue, qi, t, kind, d0, d1, d2, d3, d4, d5):
    """Insert a measurement after every pending one of the same or an earlier time (moving the pending rows
    to the front when the array's end is reached). Returns False, having done nothing, if it is full."""
    head, end = qi[0], qi[1]
    if end == queue.shape[0]:
        if head == 0:
            return False
        for i in range(end - head):
            queue[i, :] = queue[head + i, :]
        head, end = 0, end - head
        qi[0] = head
    pos = end
    while pos > head and queue[pos - 1, Q_T] > t:
        pos -= 1
    for i in range(end, pos, -1):
        queue[i, :] = queue[i - 1, :]
    queue[pos, 0], queue[pos, 1], queue[pos, 2], queue[pos, 3] = t, kind, d0, d1
    queue[pos, 4], queue[pos, 5], queue[pos, 6], queue[pos, 7] = d2, d3, d4, d5
    qi[1] = end + 1
    return True


@njit(cache=_CACHE)
def queue_next_t(queue, qi):
    """The time of the oldest pending measurement (inf: none)."""
    return queue[qi[0], Q_T] if qi[0] < qi[1] else math.inf


# ---- EKF2's height-aiding timeout, bad vertical accelerometer and clipping checks ------------------------
# Their state lives in one float array (Ekf.health, slots H_*) and the newest vertical innovations in another
# (Ekf.vert, rows V_*: time, innovation, variance), so that the Python tick (Ekf._fuse) and the compiled IMU
# ticks (imu_predict) run the same code on the same state.
HGT_FUSION_TIMEOUT_S = 5.0  # hgt_fusion_timeout_max: every height source rejected this long -> reset to baro
# EKF2's bad vertical accelerometer check (checkVerticalAccelerationHealth): two height references of
# different kinds disagree with the inertial height the same way, one beyond VERT_INNOV_TEST_LIM sigma and
# the other beyond VERT_INNOV_TEST_MIN: the accelerometer is bad. Then its process noise is BADACC_BIAS_PNOISE
# for at least BADACC_PROBATION_S, and BAD_ACC_RESET_DELAY_S of it resets the height to the barometer.
# vfc declares it only once the disagreement has lasted BADACC_PERSIST_S: its filter is tuned to the sensors'
# true noise (PX4's default noises are several times larger), so single 3-sigma samples are not rare here.
VERT_INNOV_TEST_MIN, VERT_INNOV_TEST_LIM = 1.0, 3.0
BADACC_PERSIST_S = 0.5
BADACC_BIAS_PNOISE = 4.9      # m/s^2
BADACC_PROBATION_S = 10.0
BAD_ACC_RESET_DELAY_S = 0.5
# EKF2's accelerometer clipping (imuSample.delta_vel_clipping): the clipped axis's delta velocity gets
# BADACC_BIAS_PNOISE instead of EKF2_ACC_NOISE for that sample, and that axis's accel bias is not learned
# during its filter step (nor any axis while bad_acc_vertical: EKF2's do_inhibit_all_accel_axes). A clip
# counter (+1 per clipped filter step, -1 per clean one, at most one second's worth) sets bad_acc_clipping
# above half of it. Clipping is the evidence that lets EKF2 declare a bad vertical accelerometer without
# independent height references; vfc also lets it skip BADACC_PERSIST_S (a clip is not noise) while the
# latest clip is under CLIP_RECENT_S old (EKF2's counter spans 1 s). A snatch of a slung load (the cable
# going taut: tens of g for milliseconds) is such a case: the accelerometer misses most of the velocity step.
CLIP_RECENT_S = 1.0

H_HGT_T = 0                   # horizon time a height reference last passed its gate
H_VA_BAD_T, H_VA_GOOD_T = 1, 2  # last time the vertical accelerometer was judged bad, good
H_CLIP_T = 3                  # 3..5 horizon time of each body axis's latest clipped sample
H_CLIP_N, H_CLIP_STEP = 6, 7  # EKF2's clip counter, and the filter step it last counted
H_BAD_VERT, H_BAD_CLIP = 8, 9  # bad_acc_vertical, bad_acc_clipping (1/0)
H_CLIPPED = 10                # accelerometer samples that clipped since the start
H_RESETS, H_RESET_T = 11, 12  # height resets to the barometer, and the time of the latest
H_GNSS_V, H_GNSS_VZ = 13, 14  # 1 while GNSS fuses and a fix was fused (then its vertical velocity): set by Ekf
H_RNG_T, H_RNG_D = 15, 16     # the range finder's last valid reading: time, distance (EkfStatus.last_range)
H_HPOS_T, H_HVEL_T = 17, 18   # horizon time GNSS horizontal position, velocity last passed their gates (resets)
N_H = 19
# the vertical innovation sources: the reference kind (pressure, GNSS, ground) and the sign making "up" positive
V_BARO, V_GPS_POS, V_GPS_VEL, V_RNG = 0, 1, 2, 3
V_KIND = (0, 1, 1, 2)
V_SIGN = (1.0, -1.0, -1.0, 1.0)
N_V = 4


def new_health() -> np.ndarray:
    h = np.zeros(N_H)
    h[H_HGT_T] = h[H_VA_BAD_T] = h[H_CLIP_STEP] = h[H_RESET_T] = -math.inf
    h[H_CLIP_T:H_CLIP_T + 3] = -math.inf
    h[H_VA_GOOD_T] = math.inf  # none yet: not bad
    h[H_RNG_T] = h[H_HPOS_T] = h[H_HVEL_T] = -math.inf
    return h


def new_vert() -> np.ndarray:
    v = np.zeros((N_V, 3))
    v[:, 0] = -math.inf
    return v


@njit(cache=_CACHE)
def update_clip_status(hh, mask, prm, now):
    """bad_acc_clipping (more than half of the past second's filter steps clipped) and the fusion gain mask:
    the accel bias of an axis that clipped in this filter step, and every axis while bad_acc_vertical,
    is not learned (EKF2's _accel_bias_inhibit; the Joseph update keeps the covariance honest)."""
    h = prm[K_PREDICT_DT]
    t_step = hh[H_CLIP_STEP]
    left = hh[H_CLIP_N] - int((now - t_step) / h) if t_step > -math.inf else 0.0
    hh[H_BAD_CLIP] = 1.0 if left > 0.5 * round(1.0 / h) else 0.0
    bad = hh[H_BAD_VERT] != 0.0
    for i in range(N_E):
        mask[i] = 1.0
    for i in range(3):
        if bad or now - hh[H_CLIP_T + i] < h:
            mask[E_BA + i] = 0.0


@njit(cache=_CACHE)
def accel_clipped(hh, mask, X, P, prm, axes, dt, now):
    """A sample (of length dt, now at the fusion horizon) whose accelerometer clipped on the body axes
    set in `axes`: its delta velocity along each such axis gets BADACC_BIAS_PNOISE (the prediction just
    gave it EKF2_ACC_NOISE: the difference is added, in the same per-filter-step convention as
    predict_cov), and the axis's accel bias is kept out of the fusions of this filter step."""
    h = prm[K_PREDICT_DT]
    hh[H_CLIPPED] += 1.0
    extra = max(BADACC_BIAS_PNOISE ** 2 - prm[K_ACC_NOISE] ** 2, 0.0) * h * dt
    r = rot(X[X_Q:X_Q + 4])
    for i in range(3):
        if axes & (1 << i):
            hh[H_CLIP_T + i] = now
            for a in range(3):
                for b in range(3):
                    P[E_V + a, E_V + b] += extra * (r[a, i] * r[b, i])
    n, t_step = hh[H_CLIP_N], hh[H_CLIP_STEP]
    steps = int((now - t_step) / h + 0.5) if t_step > -math.inf else 1 << 30
    if steps >= 1:  # a new clipped filter step: the clean steps since the last one count down
        hh[H_CLIP_N] = min(max(n - (steps - 1), 0.0) + 1.0, float(round(1.0 / h)))
        hh[H_CLIP_STEP] = now
    update_clip_status(hh, mask, prm, now)


@njit(cache=_CACHE)
def check_vertical_accel(hh, vert, mask, prm, now):
    """EKF2's bad vertical accelerometer check on the newest (< 1 s old) vertical innovations."""
    r = np.zeros(N_V)
    seen = np.zeros(N_V, np.bool_)
    beyond_lim = False
    for s in range(N_V):
        if now - vert[s, 0] < 1.0 and vert[s, 2] > 0.0:
            r[s] = V_SIGN[s] * vert[s, 1] / math.sqrt(vert[s, 2])
            seen[s] = True
            beyond_lim = beyond_lim or abs(r[s]) > VERT_INNOV_TEST_LIM
    clipping = now - max(hh[H_CLIP_T], max(hh[H_CLIP_T + 1], hh[H_CLIP_T + 2])) < CLIP_RECENT_S
    pair = False
    for a in range(N_V):
        for b in range(N_V):
            if (seen[a] and seen[b] and V_KIND[a] != V_KIND[b] and abs(r[a]) > VERT_INNOV_TEST_LIM
                    and abs(r[b]) > VERT_INNOV_TEST_MIN and r[a] * r[b] > 0):
                pair = True
    bad = beyond_lim and (clipping or pair)
    hh[H_VA_BAD_T if bad else H_VA_GOOD_T] = now
    was = hh[H_BAD_VERT] != 0.0
    if was:
        now_bad = now - hh[H_VA_BAD_T] < BADACC_PROBATION_S
    else:
        now_bad = (bad and clipping) or now - hh[H_VA_GOOD_T] >= BADACC_PERSIST_S
    hh[H_BAD_VERT] = 1.0 if now_bad else 0.0
    if now_bad != was:
        prm[K_ACC_NOISE] = BADACC_BIAS_PNOISE if now_bad else prm[K_ACC_NOISE_NOM]
    update_clip_status(hh, mask, prm, now)


@njit(cache=_CACHE)
def reset_state(X, P, ix, ie, value, var):
    """Set one error state's nominal value and make it uncorrelated with variance var (EKF2's resetXxxTo
    and its covariance reset); the output predictor follows at the next reintegration."""
    X[ix] = value
    P[ie, :] = 0.0
    P[:, ie] = 0.0
    P[ie, ie] = var


@njit(cache=_CACHE)
def reset_height(X, P, hh, fk, baro_h, now):
    """Height to the barometer (EKF2 resetHeightToBaro) and the vertical velocity to the newest GNSS
    velocity, else zero, after HGT_FUSION_TIMEOUT_S with every height source rejected."""
    gnss = hh[H_GNSS_V] != 0.0
    reset_state(X, P, X_P + 2, E_P + 2, X[X_BB] - baro_h, fk[F_BARO_R])
    reset_state(X, P, X_V + 2, E_V + 2, hh[H_GNSS_VZ] if gnss else 0.0, fk[F_GPS_VZ_R] if gnss else 0.5 ** 2)
    hh[H_HGT_T] = hh[H_VA_GOOD_T] = now
    hh[H_RESETS] += 1.0
    hh[H_RESET_T] = now


@njit(cache=_CACHE)
def before_fusion(hh, mask, prm, now):
    """Every fusion starts here: the clip inhibition lasts one filter step."""
    if hh[H_CLIPPED] > 0.0 or mask[E_BA] == 0.0 or mask[E_BA + 1] == 0.0 or mask[E_BA + 2] == 0.0:
        update_clip_status(hh, mask, prm, now)


@njit(cache=_CACHE)
def fuse_queued(kind, d0, d1, d2, X, P, prm, fk, hh, vert, mask, now):
    """Ekf._fuse of a queued barometer, compass or range measurement, or a clipped sample (d0 its axes, d1
    its dt), at the fusion horizon `now`: the fusion (fuse_scalar), then for a height reference EKF2's height
    timeout and bad vertical accelerometer check, and the barometer's height reset when due. Returns
    (fused, innovation, its variance, test ratio) for the status (Ekf.record_scalar)."""
    before_fusion(hh, mask, prm, now)
    if kind == MEAS_CLIP:
        accel_clipped(hh, mask, X, P, prm, int(d0), d1, now)
        return False, 0.0, 0.0, 0.0
    fused, innov, var, ratio, ok = fuse_scalar(kind, d0, d1, d2, X, P, prm, fk, mask)
    if not fused or kind == MEAS_MAG:
        return fused, innov, var, ratio
    src = V_BARO if kind == MEAS_BARO else V_RNG
    vert[src, 0], vert[src, 1], vert[src, 2] = now, innov, var
    if ok:
        hh[H_HGT_T] = now
    check_vertical_accel(hh, vert, mask, prm, now)
    if kind == MEAS_BARO and (now - hh[H_HGT_T] > HGT_FUSION_TIMEOUT_S
                              or now - hh[H_VA_GOOD_T] > BAD_ACC_RESET_DELAY_S):
        reset_height(X, P, hh, fk, d0, now)
    return fused, innov, var, ratio


@njit(cache=_CACHE)
def fuse_zero_velocity(X, P, prm, mask):
    """At rest and not yet aided (PX4 fuses fake data then): the velocity is zero, 0.1 m/s."""
    for i in range(3):
        H = np.zeros(N_E)
        H[E_V + i] = 1.0
        fuse(X, P, H, -X[X_V + i], 0.01, 5.0, prm, mask)

@njit(cache=_CACHE)
def fuse_gnss(X, P, z, v_noise, v_gate, p_noise, p_gate, prm, mask, res):
    """A fix's six fusions (Ekf._fuse_gnss): velocity N, E, D (noise x 1.6 down), then position N, E, D (noise
    x 2 down, against position + the receiver's bias); z = (n, e, d, vn, ve, vd). Row i of res: (innovation,
    its variance, test ratio, accepted 1/0), velocities in rows 0..2, positions in 3..5."""
    for i in range(3):
        H = np.zeros(N_E)
        H[E_V + i] = 1.0
        innov = z[3 + i] - X[X_V + i]
        r = v_noise * (1.6 if i == 2 else 1.0)
        ratio, var, ok = fuse(X, P, H, innov, r * r, v_gate, prm, mask)
        res[i, 0], res[i, 1], res[i, 2], res[i, 3] = innov, var, ratio, ok
    for i in range(3):
        H = np.zeros(N_E)
        H[E_P + i] = 1.0
        H[E_BN + i] = 1.0
        innov = z[i] - X[X_P + i] - X[X_BN + i]
        r = p_noise * (2.0 if i == 2 else 1.0)
        ratio, var, ok = fuse(X, P, H, innov, r * r, p_gate, prm, mask)
        res[3 + i, 0], res[3 + i, 1], res[3 + i, 2], res[3 + i, 3] = innov, var, ratio, ok


# EKF2's aiding timeouts (constants in PX4's ekf): reset_timeout_max: GNSS velocity and position both rejected this
# long (or the position alone for twice as long) -> reset velocity and horizontal position to GNSS
RESET_TIMEOUT_S = 7.0


@njit(cache=_CACHE)
def fuse_gnss_queued(z0, z1, z2, z3, z4, z5, X, P, prm, fk, hh, vert, mask, res, now):
    """Ekf._fuse of a queued GNSS fix z = (n, e, d, vn, ve, vd) at the fusion horizon `now`: its six fusions
    (fuse_gnss, results in res), the vertical ones' innovations for the bad vertical accelerometer check, the
    gated times (hh: H_HVEL_T, H_HPOS_T, H_HGT_T), that check, and EKF2's reset of the velocity and horizontal
    position to the fix after RESET_TIMEOUT_S of rejected GNSS (shouldResetGpsFusion; only once GNSS fusion
    ran). Leaves the fix's vertical velocity for a height reset (H_GNSS_V, H_GNSS_VZ). Returns True if it reset
    (the status, the records and the counters are Ekf.gnss_fused's)."""
    before_fusion(hh, mask, prm, now)
    z = np.empty(6)
    z[0], z[1], z[2], z[3], z[4], z[5] = z0, z1, z2, z3, z4, z5
    fuse_gnss(X, P, z, fk[F_GPS_V_NOISE], fk[F_GPS_V_GATE], fk[F_GPS_P_NOISE], fk[F_GPS_P_GATE], prm, mask, res)
    vert[V_GPS_VEL, 0], vert[V_GPS_VEL, 1], vert[V_GPS_VEL, 2] = now, res[2, 0], res[2, 1]
    vert[V_GPS_POS, 0], vert[V_GPS_POS, 1], vert[V_GPS_POS, 2] = now, res[5, 0], res[5, 1]
    if res[0, 3] > 0 and res[1, 3] > 0:
        hh[H_HVEL_T] = now
    if res[3, 3] > 0 and res[4, 3] > 0:
        hh[H_HPOS_T] = now
    if res[5, 3] > 0:
        hh[H_HGT_T] = now
    check_vertical_accel(hh, vert, mask, prm, now)
    hh[H_GNSS_V], hh[H_GNSS_VZ] = 1.0, z5
    hpos, hvel = hh[H_HPOS_T], hh[H_HVEL_T]
    if not (hpos > -math.inf and (min(now - hpos, now - hvel) > RESET_TIMEOUT_S or now - hpos > 2 * RESET_TIMEOUT_S)):
        return False
    # (EKF2 resetVelocityToGnss, resetHorizontalPositionToGnss)
    reset_state(X, P, X_V, E_V, z3, fk[F_RESET_RV])
    reset_state(X, P, X_V + 1, E_V + 1, z4, fk[F_RESET_RV])
    reset_state(X, P, X_V + 2, E_V + 2, z5, fk[F_RESET_RVD])
    p0, p1 = z0 - X[X_BN], z1 - X[X_BN + 1]
    reset_state(X, P, X_P, E_P, p0, fk[F_RESET_RP])
    reset_state(X, P, X_P + 1, E_P + 1, p1, fk[F_RESET_RP])
    hh[H_HPOS_T] = hh[H_HVEL_T] = now
    return True


@njit(cache=_CACHE)
def still(gyro, acc, g) -> bool:
    """The IMU's at-rest test (with the land detector's verdict, EKF2's at-rest flag): rates under 0.05 rad/s
    and specific force within 0.5 m/s^2 of g."""
    return (gyro[0] * gyro[0] + gyro[1] * gyro[1] + gyro[2] * gyro[2] < 0.05 ** 2
            and abs(math.sqrt(acc[0] * acc[0] + acc[1] * acc[1] + acc[2] * acc[2]) - g) < 0.5)


PAUSED, CORRECTED, GNSS_FUSED = 2, 4, 8  # imu_predict's return bits


@njit(cache=_CACHE)
def imu_predict(x0, x1, g_true, bias, walk, imu_prm, w, landed, sample, gyro_est, X, P, out, buf, idx,
                acc, horizon, queue, qi, prm, fk, g, rec, hh, vert, mask, gnss_fusing, gres, gz):
    """One IMU tick: the sensor's sample for the interval between the true states x0 and x1
    (sim.sensors.suite.Sensors.imu with 12 deviates w), then the aligned filter's step (vfc.estimator.ekf.
    Ekf.imu): prediction, every queued barometer, compass and range measurement and clipped sample the horizon
    reaches (fuse_queued; queue, qi: Ekf's, see queue_push) and one GNSS fix (fuse_gnss_queued: its rows in gres,
    the fix in gz, rec[MEAS_GNSS] = (horizon time, reset 1/0, -, -, 1)), at rest before GNSS fuses
    the zero-velocity fusion, the output recomputed after a correction.
    The same calls in the same order. The sample goes into `sample`, the bias-corrected rates into gyro_est,
    each fusion's (horizon time, innovation, variance, test ratio, 1) into rec[kind]. Returns the at-rest flag
    (bit 0), GNSS_FUSED while GNSS fuses, plus PAUSED if it stopped at a second GNSS fix the horizon reached (the
    rest of the step is Ekf.resume's, in Python: the fix's fusion, then on as Ekf.imu goes; CORRECTED: a fusion
    before it corrected the state)."""
    t = x1[S_TIME]
    s = imu_tick(t, t - x0[S_TIME], x0[S_QUAT:S_QUAT + 4], x1[S_QUAT:S_QUAT + 4], x0[S_VEL:S_VEL + 3],
                 x1[S_VEL:S_VEL + 3], g_true, bias, walk, imu_prm, w)
    sample[:] = s
    at_rest = landed and still(s[I_GYRO:I_GYRO + 3], s[I_ACC:I_ACC + 3], g)
    for i in range(3):
        gyro_est[i] = s[I_GYRO + i] - X[X_BG + i]
    horizon_t = t - horizon
    due = imu_step(X, P, out, buf, idx, acc, s[I_GYRO:I_GYRO + 3], s[I_ACC:I_ACC + 3], t, s[I_DT], horizon_t,
                   queue_next_t(queue, qi), prm, g)
    corrected = False
    while due:
        td = acc[4]
        if at_rest and not gnss_fusing:
            fuse_zero_velocity(X, P, prm, mask)
        while qi[0] < qi[1] and queue[qi[0], 0] <= td:
            j = qi[0]
            kind = int(queue[j, 1])
            if kind == MEAS_GNSS:
                if rec[MEAS_GNSS, 4] != 0.0:  # a second fix this stretch: Ekf.resume goes on from here, in Python
                    return (1 if at_rest else 0) | PAUSED | (CORRECTED if corrected else 0) | (
                        GNSS_FUSED if gnss_fusing else 0)
                qi[0] += 1
                for i in range(6):
                    gz[i] = queue[j, 2 + i]
                reset = fuse_gnss_queued(gz[0], gz[1], gz[2], gz[3], gz[4], gz[5], X, P, prm, fk, hh, vert, mask, gres,
                                         td)
                rec[MEAS_GNSS, 0], rec[MEAS_GNSS, 1], rec[MEAS_GNSS, 4] = td, 1.0 if reset else 0.0, 1.0
                gnss_fusing = True  # (Ekf.gnss_fused keeps the status)
                corrected = True
                continue
            qi[0] += 1
            fused, innov, var, ratio = fuse_queued(kind, queue[j, 2], queue[j, 3], queue[j, 4], X, P, prm, fk, hh,
                                                   vert, mask, td)
            if fused:
                rec[kind, 0], rec[kind, 1], rec[kind, 2], rec[kind, 3], rec[kind, 4] = td, innov, var, ratio, 1.0
            corrected = corrected or kind != MEAS_CLIP
        due = advance(X, P, buf, idx, acc, horizon_t, queue_next_t(queue, qi), prm, g)
    if corrected:
        m = idx[1]
        reintegrate(X, buf, (idx[0] - m) % buf.shape[0], m, buf.shape[0], g, out)
    return (1 if at_rest else 0) | (GNSS_FUSED if gnss_fusing else 0)


# ---- the arrays the compiled IMU ticks keep (vfc.control.inner.run_between_sensing), as views of two arrays ----
# Sensing (vfc.estimator.onboard) moves these arrays of the sensors, the filter and its own into one float and one
# int array and leaves views of them in their places: one argument each instead of some thirty (a compiled call
# costs ~0.15 us per array argument). Each entry: (owner, attribute, size); the owner is "sensors", "ekf" or
# "sensing". The compiled side slices them out again at the offsets below.
BUF_CAP = 512          # the filter's IMU ring buffer, samples (>= horizon x IMU rate)
# Sensing._ga: the next GNSS fix, for the compiled IMU tick it arrives at to queue (Sensing.compiled_args): its
# arrival time (inf: none), EKF2_GPS_DELAY s, its queue row (Ekf.gnss_row); out: the tick's time, at-rest flag
GA_DUE, GA_DELAY, GA_ROW, GA_T, GA_REST = 0, 1, 2, 8, 9
N_GA = 10
N_REC = 4              # imu_predict's rec rows (one per measurement kind)
ARENA_F = (
    ("sensors", "imu_bias", 6), ("sensors", "imu_walk", 2), ("sensors", "imu_prm", 6), ("sensors", "sched", N_SCHED),
    ("sensors", "baro_prm", 5), ("sensors", "earth_field", 3), ("sensors", "mag_offset", 3),
    ("sensors", "mag_noise", 3), ("sensors", "rng_prm", 4), ("sensing", "_baro", N_BARO), ("sensing", "_mag", N_MAG),
    ("sensing", "_rng", N_RNG), ("sensing", "_sample", N_IMU), ("sensing", "_gyro", 3), ("ekf", "X", N_X),
    ("ekf", "P", N_E * N_E), ("ekf", "out", N_X), ("ekf", "buf", BUF_CAP * 8), ("ekf", "_acc", 5), ("ekf", "k", N_K),
    ("ekf", "fk", N_F), ("sensing", "_rec", N_REC * 5), ("ekf", "health", N_H), ("ekf", "vert", N_V * 3),
    ("ekf", "_mask", N_E), ("ekf", "_gnss_res", 24), ("sensing", "_gz", 6), ("sensing", "_ga", N_GA))
ARENA_I = (("sensing", "_imu", 5), ("sensing", "_ni", 4), ("sensing", "_got", 3), ("ekf", "idx", 2), ("ekf", "qi", 2))


def _offsets(layout) -> tuple[int, ...]:
    out, o = [], 0
    for _, _, n in layout:
        out.append(o)
        o += n
    return (*out, o)


(AF_BIAS, AF_WALK, AF_IMU_PRM, AF_SCHED, AF_BARO_PRM, AF_EARTH, AF_MOFF, AF_MNOISE, AF_RNG_PRM, AF_BARO, AF_MAG, AF_RNG,
 AF_SAMPLE, AF_GYRO, AF_X, AF_P, AF_OUT, AF_BUF, AF_ACC, AF_K, AF_FK, AF_REC, AF_HEALTH, AF_VERT, AF_MASK,
 AF_GRES, AF_GZ, AF_GA, N_AF) = _offsets(ARENA_F)
AI_IMU, AI_NI, AI_GOT, AI_IDX, AI_QI, N_AI = _offsets(ARENA_I)


def adopt(owners: dict, layout, dtype) -> np.ndarray:
    """One array holding the arrays of `layout` (their values), each owner's attribute then a view of it."""
    arena = np.zeros(_offsets(layout)[-1], dtype)
    o = 0
    for owner, name, n in layout:
        obj = owners[owner]
        a = getattr(obj, name)
        if a.size != n or a.dtype != arena.dtype:
            raise ValueError(f"{owner}.{name}: {a.size} x {a.dtype}, the arena's layout has {n} x {arena.dtype}")
        view = arena[o:o + n].reshape(a.shape)
        view[...] = a
        setattr(obj, name, view)
        o += n
    return arena
