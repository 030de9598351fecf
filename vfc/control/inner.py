"""The inner loops as compiled tasks: attitude (250 Hz) -> rate (400 Hz) -> mixer.

Their state lives in one float array and their gains in another (layouts below:
an array crosses into compiled code in well under a microsecond, a NamedTuple of
tuples in several), so that the same two steps
serve both callers: the scheduler's Python tasks (one tick at a time), and
`run_between`, which flies the plant and these two loops, compiled, from one
Python tick to the next (nothing outside them can change in between: the
navigator, the position loop and the MAVLink layer run only on Python ticks).
"""

from __future__ import annotations

import hashlib
import math
from pathlib import Path

import numpy as np
from numba import njit

import sim.core
import sim.layout
import sim.sensors.layout
import sim.sensors.models
import sim.sensors.suite
from sim.core import borrow, rk4_batch, rk4_run
from sim.layout import MODE_MOTOR, S_QUAT, S_RATE, S_TIME, S_VOLT
from sim.sensors.layout import (
    B_ALT, B_T, I_CLIP, I_DT, I_T, M_FIELD, M_T, N_BARO, N_IMU, N_MAG, N_RNG, R_DIST, R_T, R_VALID,
)
from sim.sensors.suite import N_SCHED, NOISE_BLOCK, SC_GNSS, poll_scalar

from .. import clock
from ..clock import due_tick
from ..estimator import core as ekf_core
from ..estimator import ekf as ekf_py
from ..estimator.core import (
    AF_ACC, AF_BARO, AF_BARO_PRM, AF_BIAS, AF_BUF, AF_EARTH, AF_FK, AF_GA, AF_GRES, AF_GYRO, AF_GZ, AF_HEALTH,
    AF_IMU_PRM, AF_K, AF_MAG, AF_MASK, AF_MNOISE, AF_MOFF, AF_OUT, AF_P, AF_REC, AF_RNG, AF_RNG_PRM, AF_SAMPLE,
    AF_SCHED, AF_VERT, AF_WALK, AF_X, AI_GOT, AI_IDX, AI_IMU, AI_NI, AI_QI, BUF_CAP, GA_DELAY, GA_DUE, GA_REST,
    GA_ROW, GA_T, GNSS_FUSED, H_RNG_D, H_RNG_T, MEAS_BARO, MEAS_CLIP, MEAS_GNSS, MEAS_MAG, MEAS_RNG, N_E, N_F, N_GA,
    N_H, N_K, N_REC, N_V, N_X, PAUSED, X_Q, horizon_reach, imu_predict, queue_push,
)
from ..estimator.ekf import GNSS_DATA_TIMEOUT_S
from . import attitude, mixer, position, rate
from .attitude import AttitudeGains, rate_setpoint
from .mixer import MixerConfig, mix_saturation
from .position import (
    ST_HAS_F, ST_LAST_F, ST_SAT, attitude_from_thrust, collective_thrust, position_control, rate_feedforward,
    unpack_gains,
)
from .rate import RateGains, torque_command

# the inner-loop state vector
L_QSP = 0  # 0..3 attitude set-point quaternion (from the position loop)
L_RATE_FF = 4  # 4..5 tilt-rate feed-forward, rad/s
L_YAW_FF = 6  # yaw-rate feed-forward, rad/s
L_THRUST = 7  # collective thrust set-point, N
L_RATE_SP = 8  # 8..10 body-rate set-point, rad/s
L_INTEG = 11  # 11..13 rate integrators
L_LAST_RATE = 14  # 14..16 rates at the last rate tick (NaN: none yet, no D term)
L_LAST_T = 17  # time of the last rate tick, s (NaN: none yet)
L_SAT = 18  # 18..20 mixer saturation flags of the last tick (+1, -1, 0)
L_TORQUE = 21  # 21..23 normalized torque command
L_MOTOR = 24  # 24..27 rotor speed commands, rad/s
N_LOOP = 28

# the gains vector (packed by `pack_gains` when a parameter changes)
G_ATT = 0  # 0..6 AttitudeGains: roll_p, pitch_p, yaw_p, rate_max (3), yaw_weight
G_RATE = 7  # 7..18 RateGains: p (3), i (3), d (3), int_lim (3)
G_AINV = 19  # 19..34 MixerConfig.a_inv, row-major
G_W2 = 35  # 35..36 MixerConfig w2_min, w2_max
G_TMAX = 37  # 37..39 MixerConfig.torque_max
G_IDLE = 40  # rotor speed when armed on the ground, rad/s
G_KV = 41  # motor top speed per battery volt, rad/s/V (0: no voltage limit)
N_GAINS = 42

VOLTAGE_MARGIN = 0.98  # the mixer plans below Kv x V: the voltage sags further as the command rises


def new_state() -> np.ndarray:
    s = np.zeros(N_LOOP)
    s[L_QSP] = 1.0
    reset_rate(s)
    s[L_LAST_T] = math.nan
    return s


def reset_rate(s: np.ndarray) -> None:
    """Clear the rate loop's memory (integrators, last rate), as on the ground."""
    s[L_INTEG:L_INTEG + 3] = 0.0
    s[L_LAST_RATE:L_LAST_RATE + 3] = math.nan


def pack_gains(att: AttitudeGains, rate: RateGains, mixer: MixerConfig, idle: float, kv: float) -> np.ndarray:
    g = np.empty(N_GAINS)
    g[G_ATT:G_RATE] = (att.roll_p, att.pitch_p, att.yaw_p, *att.rate_max, att.yaw_weight)
    g[G_RATE:G_AINV] = (*rate.p, *rate.i, *rate.d, *rate.int_lim)
    g[G_AINV:G_W2] = np.array(mixer.a_inv, dtype=float).ravel()
    g[G_W2:G_TMAX] = (mixer.w2_min, mixer.w2_max)
    g[G_TMAX:G_IDLE] = mixer.torque_max
    g[G_IDLE], g[G_KV] = idle, kv
    return g


@njit(cache=True)
def _t3(s, i):
    return (s[i], s[i + 1], s[i + 2])


@njit(cache=True)
def _t4(s, i):
    return (s[i], s[i + 1], s[i + 2], s[i + 3])


@njit(cache=True)
def att_gains(g) -> AttitudeGains:
    return AttitudeGains(g[G_ATT], g[G_ATT + 1], g[G_ATT + 2], _t3(g, G_ATT + 3), g[G_ATT + 6])


@njit(cache=True)
def rate_gains(g) -> RateGains:
    return RateGains(_t3(g, G_RATE), _t3(g, G_RATE + 3), _t3(g, G_RATE + 6), _t3(g, G_RATE + 9))


@njit(cache=True)
def mixer_config(g) -> MixerConfig:
    a = (_t4(g, G_AINV), _t4(g, G_AINV + 4), _t4(g, G_AINV + 8), _t4(g, G_AINV + 12))
    return MixerConfig(a, g[G_W2], g[G_W2 + 1], _t3(g, G_TMAX))


@njit(cache=True)
def position_step(s, st, sp, pos, vel, q, has_load: bool, load_rel_vel, yaw: float, yaw_rate: float, dt: float,
                  integrate: bool, pg) -> None:
    """The 50 Hz task in flight: the thrust vector for set-point sp = (p, v, a), then the inner loops'
    set-points (attitude, tilt-rate and yaw-rate feed-forward, collective thrust) into s.
    st: the position loop's state vector (vfc.control.position ST_*); pg: its packed gains."""
    f = position_control(sp, pos, vel, unpack_gains(pg), st, dt, integrate, has_load, load_rel_vel)
    q_sp = attitude_from_thrust(f, yaw)
    s[L_QSP], s[L_QSP + 1], s[L_QSP + 2], s[L_QSP + 3] = q_sp
    s[L_YAW_FF] = yaw_rate
    # tilt-rate feed-forward from the commanded thrust vector itself (its change since the last
    # position tick): it turns the attitude as fast as the tilt- and thrust-limited set-point turns,
    # never faster, so it cannot push past MPC_TILTMAX_AIR (a feed-forward of the trajectory's jerk
    # would, whenever the feedback or a limit makes the command differ from the trajectory)
    if st[ST_HAS_F] != 0.0 and dt > 0.0 and st[ST_SAT] == 0.0:
        f_dot = ((f[0] - st[ST_LAST_F]) / dt, (f[1] - st[ST_LAST_F + 1]) / dt, (f[2] - st[ST_LAST_F + 2]) / dt)
        s[L_RATE_FF], s[L_RATE_FF + 1] = rate_feedforward(f, f_dot, q_sp)
    else:
        s[L_RATE_FF] = s[L_RATE_FF + 1] = 0.0
    st[ST_LAST_F], st[ST_LAST_F + 1], st[ST_LAST_F + 2] = f
    st[ST_HAS_F] = 1.0
    s[L_THRUST] = collective_thrust(f, q)


@njit(cache=True)
def attitude_step(s, q, idling: bool, g) -> None:
    """The 250 Hz task: body-rate set-point from the attitude (q, a float 4-tuple); g: the gains vector."""
    if idling:
        s[L_RATE_SP] = s[L_RATE_SP + 1] = s[L_RATE_SP + 2] = 0.0
        return
    q_sp = (s[L_QSP], s[L_QSP + 1], s[L_QSP + 2], s[L_QSP + 3])
    r = rate_setpoint(q, q_sp, s[L_YAW_FF], att_gains(g), (s[L_RATE_FF], s[L_RATE_FF + 1]))
    s[L_RATE_SP], s[L_RATE_SP + 1], s[L_RATE_SP + 2] = r[0], r[1], r[2]


@njit(cache=True)
def rate_step(s, rates, t: float, voltage: float, dt: float, armed: bool, idling: bool, landed: bool,
              g) -> None:
    """The 400 Hz task: torque from the rate error, rotor speeds from the mixer, into s[L_MOTOR:].
    The PID runs on the measured interval (2 or 3 ms for 400 Hz on a 1 kHz tick), not the nominal dt.
    g: the gains vector."""
    last_t = s[L_LAST_T]
    if last_t == last_t and t > last_t:
        dt = t - last_t
    s[L_LAST_T] = t
    if not armed:
        s[L_MOTOR] = s[L_MOTOR + 1] = s[L_MOTOR + 2] = s[L_MOTOR + 3] = 0.0
        return
    if idling:
        s[L_MOTOR] = s[L_MOTOR + 1] = s[L_MOTOR + 2] = s[L_MOTOR + 3] = g[G_IDLE]
        return
    sat = (int(s[L_SAT]), int(s[L_SAT + 1]), int(s[L_SAT + 2]))
    u, integ = torque_command(_t3(s, L_RATE_SP), rates, _t3(s, L_LAST_RATE), _t3(s, L_INTEG), rate_gains(g), dt,
                              not landed, sat)
    s[L_INTEG], s[L_INTEG + 1], s[L_INTEG + 2] = integ[0], integ[1], integ[2]
    s[L_LAST_RATE], s[L_LAST_RATE + 1], s[L_LAST_RATE + 2] = rates[0], rates[1], rates[2]
    s[L_TORQUE], s[L_TORQUE + 1], s[L_TORQUE + 2] = u[0], u[1], u[2]
    kv = g[G_KV]
    w_top = kv * voltage * VOLTAGE_MARGIN if kv > 0.0 else math.inf  # NaN voltage: no limit either
    w, sat = mix_saturation(s[L_THRUST], u, mixer_config(g), w_top)
    s[L_MOTOR], s[L_MOTOR + 1], s[L_MOTOR + 2], s[L_MOTOR + 3] = w[0], w[1], w[2], w[3]
    s[L_SAT], s[L_SAT + 1], s[L_SAT + 2] = sat[0], sat[1], sat[2]


@njit(cache=True)
def _inner_tasks(s, g, k, att, att_hz, rate, rate_hz, physics_hz, q, rates, t, voltage, armed, idling, landed):
    """The attitude and rate tasks due at tick k, in that order, on the attitude q and the rates given."""
    if att[1] == k:
        attitude_step(s, q, idling, g)
        att[0] += 1
        att[1] = due_tick(att[0], physics_hz, att_hz)
    if rate[1] == k:
        rate_step(s, rates, t, voltage, 1.0 / rate_hz, armed, idling, landed, g)
        rate[0] += 1
        rate[1] = due_tick(rate[0], physics_hz, rate_hz)


@njit(cache=True)
def _physics(x, buf, u, s, prm, dt, steps, work):
    for i in range(4):
        u[i] = s[L_MOTOR + i]
    status = rk4_batch(x, u, MODE_MOTOR, prm, dt, steps, buf, work)
    x[:] = buf
    return status


@njit(cache=True)
def run_between(x, buf, prm, dt, tick, end, physics_hz, att, att_hz, rate, rate_hz, s, armed, idling, landed,
                g):
    """Fly from tick `tick` (its tasks done) to tick `end` (physics only: its tasks are the caller's):
    RK4 batches with the rotor commands held, the attitude and rate tasks on every tick they are due
    in between, in that order. att and rate: int arrays [count, next_tick] of those tasks, updated in place;
    s, g: the loops' state and gains vectors; x is advanced in place (buf is scratch).
    Returns the plant's status (0: fine)."""
    # the arguments are borrowed (sim.core.borrow: no reference counting below; Python holds them for the call)
    x, buf, prm, att, rate, s, g = borrow(x), borrow(buf), borrow(prm), borrow(att), borrow(rate), borrow(s), borrow(g)
    u, work = np.empty(4), np.empty((6, x.shape[0]))
    while True:
        k = min(att[1], rate[1], end)
        if k > tick:
            status = _physics(x, buf, u, s, prm, dt, k - tick, work)
            if status != 0:
                return status
            tick = k
        if k >= end:
            return 0
        _inner_tasks(s, g, k, att, att_hz, rate, rate_hz, physics_hz, _t4(x, S_QUAT), _t3(x, S_RATE), x[S_TIME],
                     x[S_VOLT], armed, idling, landed)


@njit(cache=True)
def run_between_sensing(x, buf, prm, dt, tick, end, physics_hz, att, att_hz, rate, rate_hz, s, armed, idling,
                        landed, g, fa, ia, imu_hz, x_prev, g_true, noise, gnss_due_t, mag_rate, rng_rate, bnoise, mbuf,
                        rbuf, baro_ref, horizon, queue, can_fuse, g_ekf, gnss_t, gnss_fusing):
    """run_between on simulated sensors: on every IMU tick, as the Python tick would run it (replay.feed),
    the barometer, compass and range samples due (sim.sensors.suite.poll_scalar) queued for the filter,
    the IMU sample and the EKF's step with the fusions the horizon reaches (vfc.estimator.core.imu_predict),
    then the inner loops on the estimate (EKF output attitude, bias-corrected rates); at `end` only the IMU
    tick, which the Python tick would run first (its first est() call).

    It stops early, physics done, at an IMU tick that needs Python:
    - a GNSS fix arriving (gnss_due_t; or the fix prepared in fa's GA_ slots with the queue nearly full): imu[4] = 1,
      nothing of that tick done; the caller hands the fix to the filter and calls again from that tick
      (Sensing.python_part). The prepared fix (GA_) arriving is queued here, at its time of validity (Ekf.gnss), its
      arrival tick's time and at-rest flag (imu[3] on entry: the status's) left for its checks (Ekf.gnss_queued);
    - a GNSS fix reached by the fusion horizon: imu[4] = imu_predict's PAUSED code, the IMU tick done up to
      that fix, its tasks not; the caller fuses the fix, finishes the filter's step and calls again;
    - else, nothing of that tick done, for the Python path: a GNSS fix due to be sampled at a tick but `end` (at
      `end` the caller samples it after: Sensors.sample_gnss), the horizon passing gnss_t (the newest fix's time
      of validity) + GNSS_DATA_TIMEOUT_S while GNSS fuses (EKF2's "GNSS data stopped"), any fusion unless can_fuse, a noise block used up
      (noise, ni = [deviates used] for the IMU: one block, or two to run on into the next; poll_scalar's for
      the others), the IMU buffer or the queue full.
    imu: [count, next_tick] of the IMU schedule, imu[2]: the IMU ticks flown here, imu[3]: the last one's at-rest
    flag. queue, qi, rec, hh, vert, mask: see imu_predict (new measurements: core.queue_push); got and rec are
    cleared first.
    fa, ia: the arrays that stay the same (the sensors', the filter's, Sensing's), as views of one float and one int
    array (vfc.estimator.core.ARENA_F, ARENA_I: cheaper to pass than each of them).
    Returns (plant status, the tick reached)."""
    # the arguments are borrowed (sim.core.borrow: no reference counting below; Python holds them for the call)
    x, buf, prm, att, rate, s, g, fa, ia = (borrow(x), borrow(buf), borrow(prm), borrow(att), borrow(rate), borrow(s),
                                            borrow(g), borrow(fa), borrow(ia))
    x_prev, noise, bnoise, mbuf, rbuf, queue = (borrow(x_prev), borrow(noise), borrow(bnoise), borrow(mbuf),
                                                borrow(rbuf), borrow(queue))
    bias, walk, imu_prm = fa[AF_BIAS:AF_BIAS + 6], fa[AF_WALK:AF_WALK + 2], fa[AF_IMU_PRM:AF_IMU_PRM + 6]
    sched, bp = fa[AF_SCHED:AF_SCHED + N_SCHED], fa[AF_BARO_PRM:AF_BARO_PRM + 5]
    earth, moff, mnoise = fa[AF_EARTH:AF_EARTH + 3], fa[AF_MOFF:AF_MOFF + 3], fa[AF_MNOISE:AF_MNOISE + 3]
    rp = fa[AF_RNG_PRM:AF_RNG_PRM + 4]
    baro_out, mag_out, rng_out = fa[AF_BARO:AF_BARO + N_BARO], fa[AF_MAG:AF_MAG + N_MAG], fa[AF_RNG:AF_RNG + N_RNG]
    sample, gyro_est = fa[AF_SAMPLE:AF_SAMPLE + N_IMU], fa[AF_GYRO:AF_GYRO + 3]
    X, out = fa[AF_X:AF_X + N_X], fa[AF_OUT:AF_OUT + N_X]
    P = fa[AF_P:AF_P + N_E * N_E].reshape((N_E, N_E))
    ebuf = fa[AF_BUF:AF_BUF + BUF_CAP * 8].reshape((BUF_CAP, 8))
    acc, kprm, fk = fa[AF_ACC:AF_ACC + 5], fa[AF_K:AF_K + N_K], fa[AF_FK:AF_FK + N_F]
    rec = fa[AF_REC:AF_REC + N_REC * 5].reshape((N_REC, 5))
    hh, vert = fa[AF_HEALTH:AF_HEALTH + N_H], fa[AF_VERT:AF_VERT + N_V * 3].reshape((N_V, 3))
    mask = fa[AF_MASK:AF_MASK + N_E]
    gres, gz, ga = fa[AF_GRES:AF_GRES + 24].reshape((6, 4)), fa[AF_GZ:AF_GZ + 6], fa[AF_GA:AF_GA + N_GA]
    imu, ni, bi = ia[AI_IMU:AI_IMU + 5], ia[AI_NI:AI_NI + 1], ia[AI_NI + 1:AI_NI + 2]
    mi, ri = ia[AI_NI + 2:AI_NI + 3], ia[AI_NI + 3:AI_NI + 4]
    got, idx, qi = ia[AI_GOT:AI_GOT + 3], ia[AI_IDX:AI_IDX + 2], ia[AI_QI:AI_QI + 2]
    u, work = np.empty(4), np.empty((6, x.shape[0]))
    imu[2] = 0
    got[:] = 0
    rec[:, 4] = 0.0
    while True:
        k = min(att[1], rate[1], imu[1], end)
        if k > tick:
            status = _physics(x, buf, u, s, prm, dt, k - tick, work)
            if status != 0:
                return status, k
            tick = k
        if imu[1] == k:  # (at `end` too: the Python tick's first est() would sample it before any task runs)
            t = x[S_TIME]
            if ni[0] < NOISE_BLOCK < ni[0] + 12 and noise.shape[0] > NOISE_BLOCK:
                ni[0] = NOISE_BLOCK  # on to the next block (NoiseStream.take; noise: NoiseStream.two_blocks)
            if t + 1e-9 >= ga[GA_DUE] and qi[1] - qi[0] + 5 <= queue.shape[0]:
                # the prepared fix arrives: into the queue as Ekf.gnss puts it (its checks: Ekf.gnss_queued, after)
                tv = t - ga[GA_DELAY]
                if tv >= acc[4]:
                    queue_push(queue, qi, tv, MEAS_GNSS, ga[GA_ROW], ga[GA_ROW + 1], ga[GA_ROW + 2], ga[GA_ROW + 3],
                               ga[GA_ROW + 4], ga[GA_ROW + 5])
                gnss_t = tv
                ga[GA_T], ga[GA_REST] = t, imu[3]
                ga[GA_DUE] = math.inf
            if t + 1e-9 >= ga[GA_DUE] or t + 1e-9 >= gnss_due_t:  # a fix arrives: the caller delivers it
                imu[4] = 1  # (Sensing.python_part) and calls again from this tick
                return 0, k
            if ((k != end and t + 1e-9 >= sched[SC_GNSS]) or ni[0] + 12 > noise.shape[0]
                    or idx[1] >= ebuf.shape[0] - 1 or qi[1] - qi[0] + 4 > queue.shape[0]):
                return 0, k
            latest = horizon_reach(ebuf, idx, t - horizon)
            if gnss_fusing and max(latest, acc[4]) - gnss_t > GNSS_DATA_TIMEOUT_S:
                return 0, k
            if not can_fuse and qi[0] < qi[1] and queue[qi[0], 0] <= latest:  # a fusion due
                return 0, k
            n_baro, n_mag, n_rng = got[0], got[1], got[2]
            if not poll_scalar(x, sched, mag_rate, rng_rate, bp, bnoise, bi, earth, moff, mnoise, mbuf, mi, rp, rbuf,
                               ri, baro_out, mag_out, rng_out, got):
                return 0, k
            if got[0] != n_baro:  # Ekf.baro, .mag, .rng (aligned): into the queue, in that order
                queue_push(queue, qi, baro_out[B_T], MEAS_BARO, baro_out[B_ALT] - baro_ref, 0.0, 0.0, 0.0, 0.0, 0.0)
            if got[1] != n_mag:
                queue_push(queue, qi, mag_out[M_T], MEAS_MAG, mag_out[M_FIELD], mag_out[M_FIELD + 1],
                           mag_out[M_FIELD + 2], 0.0, 0.0, 0.0)
            if got[2] != n_rng and rng_out[R_VALID] > 0:
                queue_push(queue, qi, rng_out[R_T], MEAS_RNG, rng_out[R_DIST], 0.0, 0.0, 0.0, 0.0, 0.0)
                hh[H_RNG_T], hh[H_RNG_D] = rng_out[R_T], rng_out[R_DIST]  # (EkfStatus.last_range)
            code = imu_predict(x_prev, x, g_true, bias, walk, imu_prm, noise[ni[0]:ni[0] + 12], landed,
                               sample, gyro_est, X, P, out, ebuf, idx, acc, horizon, queue, qi, kprm, fk, g_ekf,
                               rec, hh, vert, mask, gnss_fusing, gres, gz)
            gnss_fusing = (code & GNSS_FUSED) != 0
            if sample[I_CLIP] != 0.0:  # Ekf.imu's clipped-sample entry, handled at the horizon
                queue_push(queue, qi, sample[I_T], MEAS_CLIP, sample[I_CLIP], sample[I_DT], 0.0, 0.0, 0.0, 0.0)
            ni[0] += 12
            x_prev[:] = x
            imu[0] += 1
            imu[1] = due_tick(imu[0], physics_hz, imu_hz)
            imu[2] += 1
            imu[3] = code & 1
            if code & PAUSED:  # at a GNSS fix: the caller fuses it (Sensing.python_part), then calls again
                imu[4] = code  # from this tick, its IMU tick done, its tasks not yet
                return 0, k
        if k >= end:
            return 0, end
        _inner_tasks(s, g, k, att, att_hz, rate, rate_hz, physics_hz, _t4(out, X_Q), _t3(gyro_est, 0), x[S_TIME],
                     x[S_VOLT], armed, idling, landed)


def _drop_stale_cache() -> None:
    """numba keys a cached function on its own file only, but these loops compile the laws of
    attitude/rate/mixer/position, the schedule of vfc.clock, the plant of sim.core, the sensor models and
    the estimator into their own machine code (and the estimator's and the sensor suite's compiled ticks
    compile the sensor models into theirs): when any of those files changes, drop those modules' caches so
    that they are compiled afresh (once)."""
    digest = hashlib.sha1()
    for module in (sim.core, sim.layout, sim.sensors.layout, sim.sensors.models, sim.sensors.suite, clock, ekf_core,
                   ekf_py, attitude, mixer, position, rate):  # (ekf_py: GNSS_DATA_TIMEOUT_S)
        digest.update(Path(module.__file__).read_bytes())
    owners = {__name__: globals(), ekf_core.__name__: vars(ekf_core), sim.sensors.suite.__name__: vars(sim.sensors.suite)}
    compiled = [f for name, space in owners.items() for f in space.values()
                if getattr(getattr(f, "py_func", None), "__module__", None) == name]
    try:
        stamp = Path(run_between._cache._cache_path) / "inner.depends"
        if stamp.exists() and stamp.read_text() == digest.hexdigest():
            return
        for f in compiled:
            f._cache.flush()
        stamp.write_text(digest.hexdigest())
    except OSError:  # a read-only cache: numba then keeps nothing either
        pass


_drop_stale_cache()
