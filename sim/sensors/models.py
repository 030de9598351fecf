"""Sensor models: compiled pure functions of the true state, the time and normal deviates.

Each function takes the true quantities it needs, its parameters and the standard
normal deviates `w` drawn from that sensor's own stream, and returns a new sample
(or a new internal error state). No I/O, no hidden state: the same inputs give the
same sample, which is what makes runs bit-identical per seed.
"""

import math

import numpy as np
from llvmlite import ir
from numba import njit, types
from numba.extending import intrinsic

from .layout import (
    B_ALT, B_PRESS, B_T, B_TEMP, I_ACC, I_CLIP, I_DT, I_GYRO, I_T, M_FIELD, M_T, N_BARO, N_IMU, N_MAG, N_RNG,
    R_DIST, R_T, R_VALID,
)

_CACHE = True

# ISA troposphere, as PX4's SensorBaroSim: T0 = 288.15 K, lapse 0.0065 K/m, p0 = 101325 Pa,
# exponent g M / (R L) = 5.25588.
ISA_P0 = 101325.0
ISA_T0 = 288.15
ISA_LAPSE = 0.0065
ISA_EXP = 5.25588


@njit(cache=_CACHE)
def isa_pressure(alt_amsl):
    return ISA_P0 * (1.0 - ISA_LAPSE * alt_amsl / ISA_T0) ** ISA_EXP


@njit(cache=_CACHE)
def isa_altitude(pressure):
    return ISA_T0 / ISA_LAPSE * (1.0 - (pressure / ISA_P0) ** (1.0 / ISA_EXP))


@njit(cache=_CACHE)
def rot(q):
    """R (body -> world) of a Hamilton quaternion [w, x, y, z]."""
    r = np.empty((3, 3))
    _rot_into(r, q[0], q[1], q[2], q[3])
    return r


@njit(cache=_CACHE)
def _rot_into(r, w, x, y, z):
    """rot's matrix of the quaternion (w, x, y, z), into r."""
    r[0, 0] = 1 - 2 * (y * y + z * z)
    r[0, 1] = 2 * (x * y - w * z)
    r[0, 2] = 2 * (x * z + w * y)
    r[1, 0] = 2 * (x * y + w * z)
    r[1, 1] = 1 - 2 * (x * x + z * z)
    r[1, 2] = 2 * (y * z - w * x)
    r[2, 0] = 2 * (x * z - w * y)
    r[2, 1] = 2 * (y * z + w * x)
    r[2, 2] = 1 - 2 * (x * x + y * y)


@intrinsic
def fma(typingctx, a, b, c):
    """a * b + c rounded once (LLVM's llvm.fma.f64)."""
    sig = types.float64(types.float64, types.float64, types.float64)

    def codegen(context, builder, signature, args):
        d = ir.DoubleType()
        return builder.call(builder.module.declare_intrinsic("llvm.fma", [d], ir.FunctionType(d, [d, d, d])), args)

    return sig, codegen


@njit(cache=_CACHE)
def rt_times(r, v0, v1, v2):
    """R^T v for a 3x3 R, as three floats, as numba's `r.T @ v` (OpenBLAS's dgemv) computes it: for each column
    of R, r_0i v_0 then two fused multiply-adds (the same bits: checked against `r.T @ v` on 600,000 random
    cases), without its temporary array and BLAS call per IMU sample."""
    return (fma(r[2, 0], v2, fma(r[1, 0], v1, r[0, 0] * v0)), fma(r[2, 1], v2, fma(r[1, 1], v1, r[0, 1] * v0)),
            fma(r[2, 2], v2, fma(r[1, 2], v1, r[0, 2] * v0)))


@njit(cache=_CACHE)
def _delta_rotation3(q0, q1):
    """delta_rotation as three floats."""
    # dq = conj(q0) * q1
    w0, x0, y0, z0 = q0[0], -q0[1], -q0[2], -q0[3]
    w1, x1, y1, z1 = q1[0], q1[1], q1[2], q1[3]
    dw = w0 * w1 - x0 * x1 - y0 * y1 - z0 * z1
    dx = w0 * x1 + x0 * w1 + y0 * z1 - z0 * y1
    dy = w0 * y1 - x0 * z1 + y0 * w1 + z0 * x1
    dz = w0 * z1 + x0 * y1 - y0 * x1 + z0 * w1
    if dw < 0.0:
        dw, dx, dy, dz = -dw, -dx, -dy, -dz
    s = math.sqrt(dx * dx + dy * dy + dz * dz)
    if s < 1e-12:
        return 2 * dx, 2 * dy, 2 * dz
    k = 2.0 * math.atan2(s, dw) / s
    return k * dx, k * dy, k * dz


@njit(cache=_CACHE)
def delta_rotation(q0, q1):
    """Rotation vector (body frame at q0) taking q0 to q1: the exact delta angle of the interval."""
    out = np.empty(3)
    out[0], out[1], out[2] = _delta_rotation3(q0, q1)
    return out


@njit(cache=_CACHE)
def _true_imu6(q0, q1, v0, v1, dt, g):
    """true_imu as six floats (rate x3, specific force x3), without temporary arrays: the same operations."""
    d0, d1, d2 = _delta_rotation3(q0, q1)
    # mid attitude: q0 * exp(dth / 2)
    a = 0.5 * math.sqrt(d0 ** 2 + d1 ** 2 + d2 ** 2)
    c = math.cos(0.5 * a)
    s = 0.5 * (math.sin(0.5 * a) / a if a > 1e-12 else 0.5)
    hx, hy, hz = s * d0, s * d1, s * d2
    r = np.empty((3, 3))
    w = q0[0] * c - q0[1] * hx - q0[2] * hy - q0[3] * hz
    x = q0[0] * hx + q0[1] * c + q0[2] * hz - q0[3] * hy
    y = q0[0] * hy - q0[1] * hz + q0[2] * c + q0[3] * hx
    z = q0[0] * hz + q0[1] * hy - q0[2] * hx + q0[3] * c
    _rot_into(r, w, x, y, z)
    f0, f1, f2 = rt_times(r, (v1[0] - v0[0]) / dt, (v1[1] - v0[1]) / dt, (v1[2] - v0[2]) / dt - g)
    return d0 / dt, d1 / dt, d2 / dt, f0, f1, f2


@njit(cache=_CACHE)
def true_imu(q0, q1, v0, v1, dt, g):
    """(mean body rate, mean specific force) over an interval, from the true states at its ends.

    The rate is the exact delta angle / dt; the specific force is the world-frame
    (dv/dt - g e3) rotated into the body at the interval's mid attitude.
    """
    v = _true_imu6(q0, q1, v0, v1, dt, g)
    rate, f = np.empty(3), np.empty(3)
    rate[0], rate[1], rate[2], f[0], f[1], f[2] = v
    return rate, f


@njit(cache=_CACHE)
def _quantise(v, lsb):
    return round(v / lsb) * lsb if lsb > 0.0 else v


@njit(cache=_CACHE)
def imu_sample(t, dt, q0, q1, v0, v1, g, bias, prm, w):
    """One IMU sample: truth + bias + white noise (density / sqrt(dt)), range-clipped and quantised.

    prm = [gyro_noise, accel_noise, gyro_range, accel_range, gyro_lsb, accel_lsb];
    bias = [gyro bias x3, accel bias x3]; w = 6 standard normals.
    """
    rate = _true_imu6(q0, q1, v0, v1, dt, g)  # (rate x3, specific force x3)
    out = np.zeros(N_IMU)
    out[I_T] = t
    out[I_DT] = dt
    sg = prm[0] / math.sqrt(dt)
    sa = prm[1] / math.sqrt(dt)
    clip = 0
    for i in range(3):
        gy = rate[i] + bias[i] + sg * w[i]
        gy = min(max(gy, -prm[2]), prm[2])
        out[I_GYRO + i] = _quantise(gy, prm[4])
        ac = rate[3 + i] + bias[3 + i] + sa * w[3 + i]
        if abs(ac) > prm[3]:
            clip |= 1 << i
            ac = min(max(ac, -prm[3]), prm[3])
        out[I_ACC + i] = _quantise(ac, prm[5])
    out[I_CLIP] = clip
    return out


@njit(cache=_CACHE)
def imu_tick(t, dt, q0, q1, v0, v1, g, bias, walk, prm, w):
    """Walk the six biases over dt (walk = [gyro, accel] density per sqrt(s)), then sample: w = 12 normals."""
    kg, ka = walk[0] * math.sqrt(dt), walk[1] * math.sqrt(dt)
    for i in range(3):
        bias[i] += kg * w[i]
        bias[3 + i] += ka * w[3 + i]
    return imu_sample(t, dt, q0, q1, v0, v1, g, bias, prm, w[6:])


@njit(cache=_CACHE)
def random_walk(b, sigma_rw, dt, w):
    """A random-walk state after dt: b + sigma_rw sqrt(dt) w (sigma_rw per sqrt(s))."""
    k = sigma_rw * math.sqrt(dt)
    out = np.empty(b.shape[0])
    for i in range(b.shape[0]):
        out[i] = b[i] + k * w[i]
    return out


@njit(cache=_CACHE)
def gauss_markov(e, sigma, tau, dt, w):
    """First-order Gauss-Markov error after dt: stationary sigma, correlation time tau (exact discretisation)."""
    phi = math.exp(-dt / tau)
    k = math.sqrt(1.0 - phi * phi)
    out = np.empty(e.shape[0])
    for i in range(e.shape[0]):
        out[i] = phi * e[i] + sigma[i] * k * w[i]
    return out


@njit(cache=_CACHE)
def baro_sample(t, alt_amsl, drift_m, offset_pa, noise_pa, w0):
    """ISA static pressure at the (drifted) altitude, plus offset and white noise."""
    out = np.zeros(N_BARO)
    p = isa_pressure(alt_amsl + drift_m) + offset_pa + noise_pa * w0
    out[B_T] = t
    out[B_PRESS] = p
    out[B_TEMP] = ISA_T0 - ISA_LAPSE * alt_amsl - 273.15
    out[B_ALT] = isa_altitude(p)
    return out


@njit(cache=_CACHE)
def mag_sample(t, q, earth_field, offset, noise, w):
    """Body-frame field: R^T m_earth + hard-iron offset + white noise (gauss)."""
    r = rot(q)
    m = rt_times(r, earth_field[0], earth_field[1], earth_field[2])
    out = np.zeros(N_MAG)
    out[M_T] = t
    for i in range(3):
        out[M_FIELD + i] = m[i] + offset[i] + noise[i] * w[i]
    return out


@njit(cache=_CACHE)
def range_sample(t, q, down, noise, min_m, max_m, ground_offset, w0):
    """Distance along body +z to the ground plane z = 0, plus the mount offset and noise; valid in range."""
    r22 = 1 - 2 * (q[1] * q[1] + q[2] * q[2])
    out = np.zeros(N_RNG)
    out[R_T] = t
    if r22 < 0.5:  # beyond 60 deg tilt the beam does not see the ground below
        out[R_DIST] = max_m
        return out
    d = max(-down, 0.0) / r22 + ground_offset + noise * w0
    out[R_DIST] = min(max(d, min_m), max_m)
    out[R_VALID] = 1.0 if min_m <= d <= max_m else 0.0
    return out
