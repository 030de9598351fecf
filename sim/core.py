"""The compiled plant: equations of motion, RK4 step and ground contact.

Scalar code on flat arrays compiled with numba (see benchmarks/plant_step.py for
why: plain numpy costs ~100 us per RK4 step, this ~2 us). The order of one
step follows ArduPilot SITL's pipeline: wind -> rotor forces -> battery ->
rigid-body dynamics -> slung load -> ground.

Equations (seed 002 section 1(c), in quaternion form):
    p' = v
    m v' = R(q) [0, 0, -T] + m g e3 - c_d (v - v_wind) + tension
    q' = 1/2 q (x) [0, w]                (Poisson's equation)
    J w' = tau - w x J w                 (Euler's equation, full J)
Slung load (seed 000, re-derived singularity-free): the load P hangs from the
vehicle CoM on a rigid massless cable, r = r_P - r_Q, |r| = L. With n = r / L
and cable tension Tc (pulling the vehicle towards the load):
    m_Q a_Q = F_Q + Tc n,    m_P a_P = m_P g e3 - Tc n
and the constraint's second derivative, r . r'' + |r'|^2 = 0, gives
    Tc = mu (n . (g e3 - F_Q / m_Q) + |r'|^2 / L),   mu = m_P m_Q / (m_P + m_Q).
No angle appears, so the load straight above (beta = -pi) is an ordinary state.
"""

import math

import numpy as np
from numba import njit

from .layout import (
    ERR_INPUT, ERR_STATE, MODE_MOTOR, N_GUST, N_INTEGRATED, N_OCV, OK, P_AINV, P_CP,
    P_CRASH_V, P_DRAG, P_ECAP, P_G, P_GROUND, P_GUST, P_HAS_BATT, P_HOLD, P_J, P_JINV,
    P_KD, P_KT, P_LOAD_L, P_LOAD_M, P_MASS, P_NCELL, P_OCV, P_RINT, P_RX, P_RY, P_SPIN,
    P_TAU, P_WIND, P_WMAX, P_WMIN, S_CRASHED, S_EMPTY, S_ENERGY, S_HOP, S_LANDED, S_LOAD_R,
    S_LOAD_V, S_POS, S_QUAT, S_RATE, S_ROTOR, S_TIME, S_TOUCHDOWN_V, S_VEL,
)

_CACHE = True


@njit(cache=_CACHE)
def ocv_per_cell(prm, soc):
    """Open-circuit cell voltage by linear interpolation of the LiPo curve."""
    s = min(max(soc, 0.0), 1.0) * (N_OCV - 1)
    i = min(int(s), N_OCV - 2)
    f = s - i
    return prm[P_OCV + i] * (1.0 - f) + prm[P_OCV + i + 1] * f


@njit(cache=_CACHE)
def battery_terminal(prm, energy, power):
    """(open-circuit V, terminal V, current A) for a load power in W.

    V = OCV - I R with I = P / V gives V^2 - OCV V + P R = 0; the larger root is
    the stable operating point. Past the pack's maximum power (OCV^2 / 4R) the
    voltage collapses to OCV / 2.
    """
    soc = energy / prm[P_ECAP] if prm[P_ECAP] > 0.0 else 0.0
    ocv = ocv_per_cell(prm, soc) * prm[P_NCELL]
    r = prm[P_RINT]
    disc = ocv * ocv - 4.0 * power * r
    if disc < 0.0:
        disc = 0.0
    v = 0.5 * (ocv + math.sqrt(disc))
    i = power / v if v > 0.0 else 0.0
    return ocv, v, i


@njit(cache=_CACHE)
def wind_at(prm, t, axis):
    """Constant wind plus a seeded sum of sinusoidal gusts (a pure function of t)."""
    w = prm[P_WIND + axis]
    base = P_GUST + axis * N_GUST * 3
    for k in range(N_GUST):
        a = prm[base + 3 * k]
        if a != 0.0:
            w += a * math.sin(prm[base + 3 * k + 1] * t + prm[base + 3 * k + 2])
    return w


@njit(cache=_CACHE)
def wrench_from_speeds(prm, x):
    """Total thrust and body torques of the rotors' current speeds (allocation A w^2)."""
    kt = prm[P_KT]
    kd = prm[P_KD]
    thrust = 0.0
    tx = 0.0
    ty = 0.0
    tz = 0.0
    for i in range(4):
        w2 = x[S_ROTOR + i] * x[S_ROTOR + i]
        f = kt * w2
        thrust += f
        tx -= prm[P_RY + i] * f
        ty += prm[P_RX + i] * f
        tz += prm[P_SPIN + i] * kd * w2
    return thrust, tx, ty, tz


@njit(cache=_CACHE)
def rotor_power(prm, x):
    """Seed 001 eq. 11: P = sum CP w_i^3."""
    p = 0.0
    for i in range(4):
        w = x[S_ROTOR + i]
        p += prm[P_CP] * w * w * abs(w)
    return p


@njit(cache=_CACHE)
def derivative(x, u, mode, prm, out):
    """dx/dt of the integrated slots 0..23 for input u held at this instant."""
    qw = x[S_QUAT]
    qx = x[S_QUAT + 1]
    qy = x[S_QUAT + 2]
    qz = x[S_QUAT + 3]
    # third column of R(q): where body +z points in the world
    r02 = 2.0 * (qx * qz + qw * qy)
    r12 = 2.0 * (qy * qz - qw * qx)
    r22 = 1.0 - 2.0 * (qx * qx + qy * qy)

    empty = prm[P_HAS_BATT] > 0.0 and x[S_ENERGY] <= 0.0
    tau = prm[P_TAU]
    if mode == MODE_MOTOR:
        for i in range(4):
            cmd = min(max(u[i], prm[P_WMIN]), prm[P_WMAX])
            if empty:
                cmd = 0.0
            out[S_ROTOR + i] = (cmd - x[S_ROTOR + i]) / tau if tau > 0.0 else 0.0
        thrust, tx, ty, tz = wrench_from_speeds(prm, x)
    else:
        for i in range(4):
            out[S_ROTOR + i] = 0.0
        thrust = u[0]
        tx = u[1]
        ty = u[2]
        tz = u[3]
        if empty:
            thrust = 0.0
            tx = 0.0
            ty = 0.0
            tz = 0.0

    # battery: the pack delivers the rotor power at its terminal voltage and
    # loses OCV * I of stored energy (so I^2 R heat is paid too)
    if prm[P_HAS_BATT] > 0.0 and x[S_ENERGY] > 0.0:
        ocv, v, i = battery_terminal(prm, x[S_ENERGY], rotor_power(prm, x))
        out[S_ENERGY] = -ocv * i
    else:
        out[S_ENERGY] = 0.0

    m = prm[P_MASS]
    g = prm[P_G]
    t = x[S_TIME]
    cd = prm[P_DRAG]
    fx = -thrust * r02
    fy = -thrust * r12
    fz = -thrust * r22 + m * g
    if cd != 0.0:
        fx -= cd * (x[S_VEL] - wind_at(prm, t, 0))
        fy -= cd * (x[S_VEL + 1] - wind_at(prm, t, 1))
        fz -= cd * (x[S_VEL + 2] - wind_at(prm, t, 2))

    inv_mq = 0.0 if prm[P_HOLD] > 0.0 else 1.0 / m
    mp = prm[P_LOAD_M]
    if mp > 0.0:
        length = prm[P_LOAD_L]
        rx = x[S_LOAD_R]
        ry = x[S_LOAD_R + 1]
        rz = x[S_LOAD_R + 2]
        vx = x[S_LOAD_V]
        vy = x[S_LOAD_V + 1]
        vz = x[S_LOAD_V + 2]
        nx = rx / length
        ny = ry / length
        nz = rz / length
        mu = 1.0 / (1.0 / mp + inv_mq)
        tc = mu * (nx * (-fx * inv_mq) + ny * (-fy * inv_mq) + nz * (g - fz * inv_mq)
                   + (vx * vx + vy * vy + vz * vz) / length)
        aqx = (fx + tc * nx) * inv_mq
        aqy = (fy + tc * ny) * inv_mq
        aqz = (fz + tc * nz) * inv_mq
        out[S_LOAD_R] = vx
        out[S_LOAD_R + 1] = vy
        out[S_LOAD_R + 2] = vz
        out[S_LOAD_V] = -tc * nx / mp - aqx
        out[S_LOAD_V + 1] = -tc * ny / mp - aqy
        out[S_LOAD_V + 2] = g - tc * nz / mp - aqz
    else:
        aqx = fx * inv_mq
        aqy = fy * inv_mq
        aqz = fz * inv_mq
        for k in range(6):
            out[S_LOAD_R + k] = 0.0

    out[S_POS] = x[S_VEL]
    out[S_POS + 1] = x[S_VEL + 1]
    out[S_POS + 2] = x[S_VEL + 2]
    out[S_VEL] = aqx
    out[S_VEL + 1] = aqy
    out[S_VEL + 2] = aqz

    p = x[S_RATE]
    q = x[S_RATE + 1]
    r = x[S_RATE + 2]
    out[S_QUAT] = 0.5 * (-qx * p - qy * q - qz * r)
    out[S_QUAT + 1] = 0.5 * (qw * p + qy * r - qz * q)
    out[S_QUAT + 2] = 0.5 * (qw * q + qz * p - qx * r)
    out[S_QUAT + 3] = 0.5 * (qw * r + qx * q - qy * p)

    jwx = prm[P_J] * p + prm[P_J + 1] * q + prm[P_J + 2] * r
    jwy = prm[P_J + 3] * p + prm[P_J + 4] * q + prm[P_J + 5] * r
    jwz = prm[P_J + 6] * p + prm[P_J + 7] * q + prm[P_J + 8] * r
    hx = tx - (q * jwz - r * jwy)
    hy = ty - (r * jwx - p * jwz)
    hz = tz - (p * jwy - q * jwx)
    out[S_RATE] = prm[P_JINV] * hx + prm[P_JINV + 1] * hy + prm[P_JINV + 2] * hz
    out[S_RATE + 1] = prm[P_JINV + 3] * hx + prm[P_JINV + 4] * hy + prm[P_JINV + 5] * hz
    out[S_RATE + 2] = prm[P_JINV + 6] * hx + prm[P_JINV + 7] * hy + prm[P_JINV + 8] * hz


@njit(cache=_CACHE)
def _set_algebraic_rotors(x, u, mode, prm):
    """Rotor speeds that are not integrated: ideal motors, or wrench-mode bookkeeping."""
    empty = prm[P_HAS_BATT] > 0.0 and x[S_ENERGY] <= 0.0
    if mode == MODE_MOTOR:
        if prm[P_TAU] <= 0.0:
            for i in range(4):
                x[S_ROTOR + i] = 0.0 if empty else min(max(u[i], prm[P_WMIN]), prm[P_WMAX])
    elif prm[P_KT] > 0.0:
        # the speeds A^-1 u would need, so power and battery follow the wrench
        for i in range(4):
            w2 = 0.0
            for j in range(4):
                w2 += prm[P_AINV + 4 * i + j] * u[j]
            x[S_ROTOR + i] = 0.0 if (empty or w2 <= 0.0) else math.sqrt(w2)


@njit(cache=_CACHE)
def _ground(x, prm):
    """Flat ground at z = 0 (NED, positive down): no sinking, a landed state, touchdown speed."""
    if x[S_POS + 2] < 0.0 and x[S_LANDED] == 0.0:
        if -x[S_POS + 2] > x[S_HOP]:
            x[S_HOP] = -x[S_POS + 2]
        return
    if x[S_LANDED] == 0.0:
        # first contact this step: stop on the skids; record the downward speed unless this
        # was only a sub-millimetre hop (thrust equal to weight chatters at the contact)
        if x[S_HOP] > 1e-3:
            x[S_TOUCHDOWN_V] = x[S_VEL + 2]
            if x[S_VEL + 2] > prm[P_CRASH_V]:
                x[S_CRASHED] = 1.0
        x[S_HOP] = 0.0
        x[S_LANDED] = 1.0
    # lift-off once the thrust's upward component beats the weight
    thrust, tx, ty, tz = wrench_from_speeds(prm, x)
    qx = x[S_QUAT + 1]
    qy = x[S_QUAT + 2]
    up = thrust * (1.0 - 2.0 * (qx * qx + qy * qy))
    weight = (prm[P_MASS] + prm[P_LOAD_M]) * prm[P_G]
    if up > weight and x[S_VEL + 2] < 0.0:
        x[S_LANDED] = 0.0
        return
    # resting: on the plane, no velocity, level on its skids, yaw kept
    x[S_POS + 2] = 0.0
    for k in range(3):
        x[S_VEL + k] = 0.0
        x[S_RATE + k] = 0.0
    qw = x[S_QUAT]
    qz = x[S_QUAT + 3]
    n = math.sqrt(qw * qw + qz * qz)
    if n > 0.0:
        x[S_QUAT] = qw / n
        x[S_QUAT + 3] = qz / n
    else:
        x[S_QUAT] = 1.0
        x[S_QUAT + 3] = 0.0
    x[S_QUAT + 1] = 0.0
    x[S_QUAT + 2] = 0.0


@njit(cache=_CACHE)
def rk4_step(x, u0, um, u1, mode, prm, dt, xn):
    """One classic RK4 step of dt into xn. Inputs sampled at t, t+dt/2, t+dt.

    Returns a status code (layout.OK, ERR_INPUT, ERR_STATE); on an error xn is
    left equal to x so nothing is poisoned.
    """
    for i in range(4):
        if not (math.isfinite(u0[i]) and math.isfinite(um[i]) and math.isfinite(u1[i])):
            for k in range(x.shape[0]):
                xn[k] = x[k]
            return ERR_INPUT
    n = N_INTEGRATED
    for k in range(x.shape[0]):
        xn[k] = x[k]
    _set_algebraic_rotors(xn, u0, mode, prm)
    k1 = np.empty(n)
    k2 = np.empty(n)
    k3 = np.empty(n)
    k4 = np.empty(n)
    xs = xn.copy()
    t0 = x[S_TIME]
    derivative(xn, u0, mode, prm, k1)
    for k in range(n):
        xs[k] = xn[k] + 0.5 * dt * k1[k]
    xs[S_TIME] = t0 + 0.5 * dt
    derivative(xs, um, mode, prm, k2)
    for k in range(n):
        xs[k] = xn[k] + 0.5 * dt * k2[k]
    derivative(xs, um, mode, prm, k3)
    for k in range(n):
        xs[k] = xn[k] + dt * k3[k]
    xs[S_TIME] = t0 + dt
    derivative(xs, u1, mode, prm, k4)
    for k in range(n):
        xn[k] = xn[k] + dt / 6.0 * (k1[k] + 2.0 * k2[k] + 2.0 * k3[k] + k4[k])
    xn[S_TIME] = t0 + dt
    _set_algebraic_rotors(xn, u1, mode, prm)

    # projections onto the constraint manifolds (RK4 drifts off them at O(dt^5))
    qn = math.sqrt(xn[S_QUAT] ** 2 + xn[S_QUAT + 1] ** 2 + xn[S_QUAT + 2] ** 2 + xn[S_QUAT + 3] ** 2)
    for k in range(4):
        xn[S_QUAT + k] /= qn
    if prm[P_LOAD_M] > 0.0:
        length = prm[P_LOAD_L]
        rn = math.sqrt(xn[S_LOAD_R] ** 2 + xn[S_LOAD_R + 1] ** 2 + xn[S_LOAD_R + 2] ** 2)
        radial = 0.0
        for k in range(3):
            xn[S_LOAD_R + k] *= length / rn
            radial += xn[S_LOAD_V + k] * xn[S_LOAD_R + k] / length
        for k in range(3):
            xn[S_LOAD_V + k] -= radial * xn[S_LOAD_R + k] / length
    if prm[P_HAS_BATT] > 0.0 and xn[S_ENERGY] <= 0.0:
        xn[S_ENERGY] = 0.0
        xn[S_EMPTY] = 1.0
    if prm[P_HOLD] > 0.0:
        for k in range(3):
            xn[S_POS + k] = x[S_POS + k]
            xn[S_VEL + k] = 0.0
    elif prm[P_GROUND] > 0.0:
        _ground(xn, prm)

    for k in range(n):
        if not math.isfinite(xn[k]):
            for j in range(x.shape[0]):
                xn[j] = x[j]
            return ERR_STATE
    return OK


@njit(cache=_CACHE)
def rk4_run(x, u, mode, prm, dt, steps, xn):
    """`steps` RK4 steps with u held (zero-order hold) into xn; returns a status code."""
    cur = x.copy()
    for _ in range(steps):
        status = rk4_step(cur, u, u, u, mode, prm, dt, xn)
        if status != OK:
            for k in range(x.shape[0]):
                xn[k] = cur[k]
            return status
        for k in range(x.shape[0]):
            cur[k] = xn[k]
    return OK


@njit(cache=_CACHE)
def derivative_full(x, u, mode, prm):
    """dx/dt as a new array (for scipy's solve_ivp and tests; not the hot path)."""
    out = np.zeros(N_INTEGRATED)
    derivative(x, u, mode, prm, out)
    return out
