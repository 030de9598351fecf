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
from numba import config as numba_config
from numba import njit
from numba.core import cgutils
from numba.extending import intrinsic
from numba.np.arrayobj import make_array

from .layout import (
    ERR_INPUT, ERR_STATE, MODE_MOTOR, N_GUST, N_INTEGRATED, N_OCV, OK, P_AINV, P_CP,
    P_CRASH_V, P_DRAG, P_ECAP, P_FM, P_G, P_GROUND, P_GUST, P_HAS_BATT, P_HOLD, P_INV2RA, P_J,
    P_JINV, P_JROT, P_KD, P_KT, P_KV, P_LOAD_L, P_LOAD_M, P_LOAD_MU, P_MASS, P_NCELL, P_OCV,
    P_RDRAG, P_RINT, P_RX, P_RY, P_SPIN, P_TAU, P_TAU_DN, P_WIND, P_WIND_NOW, P_WIND_T, P_WMAX, P_WMIN,
    S_CRASHED, S_EMPTY, S_ENERGY, S_HOP, S_LANDED, S_LOAD_R, S_LOAD_REST, S_LOAD_V, S_POS, S_POWER, S_QUAT,
    S_RATE, S_ROTOR, S_TIME, S_TOUCHDOWN_V, S_VEL, S_VOLT,
)

TAUT_BAND = 1e-3  # relative: a cable this close to its length counts as at its length
SOC_KNEE = 0.05  # below this state of charge the cell voltage collapses linearly to 0 (past cut-off)

_CACHE = True


@intrinsic
def _borrow(typingctx, arr):
    """The same array without its reference count (a view of the same memory, meminfo and parent null), for a
    compiled stretch to hand to the helpers it calls: numba increfs and decrefs every array argument of every
    call that is not inlined (an atomic add each: over half of the plant's time), and skips both on a null
    meminfo. Only while the array it views is alive: within the compiled call that borrows it."""

    def codegen(context, builder, signature, args):
        ty = signature.args[0]
        src = make_array(ty)(context, builder, value=args[0])
        dst = make_array(ty)(context, builder)
        for name in ("nitems", "itemsize", "data", "shape", "strides"):
            setattr(dst, name, getattr(src, name))
        dst.meminfo = cgutils.get_null_value(dst.meminfo.type)
        dst.parent = cgutils.get_null_value(dst.parent.type)
        return dst._getvalue()

    return arr(arr), codegen


if numba_config.DISABLE_JIT:  # (NUMBA_DISABLE_JIT=1: the plant interpreted, e.g. to debug it; no counts to skip)
    def borrow(arr):
        return arr
else:
    borrow = _borrow


@njit(cache=_CACHE)
def ocv_per_cell(prm, soc):
    """Open-circuit cell voltage by linear interpolation of the LiPo curve."""
    scale = 1.0
    if soc < SOC_KNEE:
        # an empty pack fades: the voltage (and with it the motors' top speed) falls to 0
        scale = max(soc, 0.0) / SOC_KNEE
        soc = SOC_KNEE
    s = min(soc, 1.0) * (N_OCV - 1)
    i = min(int(s), N_OCV - 2)
    f = s - i
    return scale * (prm[P_OCV + i] * (1.0 - f) + prm[P_OCV + i + 1] * f)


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


# 2 pi in three parts for the gusts' range reduction (Cody and Waite): the first two have 27 significant bits,
# so k * part is exact for |k| < 2^26 (t up to two years at the gusts' top frequency, 1 Hz)
_TWO_PI_A = 6.283185303211212
_TWO_PI_B = 3.968374295837407e-09
_TWO_PI_C = 2.2884754904439327e-17
_INV_TWO_PI = 0.15915494309189535
# sin r = sum (-1)^k r^(2k+1) / (2k+1)!: 11 terms leave ~1e-18 of truncation on [-pi/2, pi/2]
_SIN_TAYLOR = tuple((-1) ** k / math.factorial(2 * k + 1) for k in range(11))


@njit(cache=_CACHE, fastmath={"contract"})
def gust_sin(a):
    """sin(a) within ~1e-15 of libm's, branch-free and inlined: the gusts take twelve at every RK4 stage,
    where libm's calls were a third of the plant's cost (the twelve polynomials run side by side). a is
    reduced to [-pi, pi] by the nearest multiple of 2 pi, folded onto [-pi/2, pi/2] (sin r = sin(pi - r)),
    then a Taylor polynomial in Horner form (fused multiply-adds where the machine has them)."""
    k = math.floor(a * _INV_TWO_PI + 0.5)
    r = ((a - k * _TWO_PI_A) - k * _TWO_PI_B) - k * _TWO_PI_C
    ar = abs(r)
    r = math.copysign(min(ar, math.pi - ar), r)
    r2 = r * r
    c0, c1, c2, c3, c4, c5, c6, c7, c8, c9, c10 = _SIN_TAYLOR
    p = ((((((((((c10 * r2 + c9) * r2 + c8) * r2 + c7) * r2 + c6) * r2 + c5) * r2 + c4) * r2 + c3) * r2 + c2)
          * r2 + c1) * r2 + c0)
    return r * p


@njit(cache=_CACHE)
def wind_at(prm, t, axis):
    """Constant wind plus a seeded sum of sinusoidal gusts (a pure function of t)."""
    w = prm[P_WIND + axis]
    base = P_GUST + axis * N_GUST * 3
    for k in range(N_GUST):
        a = prm[base + 3 * k]
        if a != 0.0:
            w += a * gust_sin(prm[base + 3 * k + 1] * t + prm[base + 3 * k + 2])
    return w


@njit(cache=_CACHE)
def wind_now(prm, t):
    """The wind (N, E, D) at t, remembered in prm's memo slots for the last t asked: RK4 asks for the same
    instant again where a step ends and the next begins (across batches too) and where the outputs are set.
    The memo changes no value (the wind is a pure function of t); it makes prm per plant, per thread."""
    if not windy(prm):
        return 0.0, 0.0, 0.0
    if prm[P_WIND_T] == t:
        return prm[P_WIND_NOW], prm[P_WIND_NOW + 1], prm[P_WIND_NOW + 2]
    wx = wind_at(prm, t, 0)
    wy = wind_at(prm, t, 1)
    wz = wind_at(prm, t, 2)
    prm[P_WIND_NOW] = wx
    prm[P_WIND_NOW + 1] = wy
    prm[P_WIND_NOW + 2] = wz
    prm[P_WIND_T] = t
    return wx, wy, wz


@njit(cache=_CACHE)
def windy(prm):
    """Any constant wind or gust (gusts have all their amplitudes set or none)."""
    return prm[P_WIND] != 0.0 or prm[P_WIND + 1] != 0.0 or prm[P_WIND + 2] != 0.0 or prm[P_GUST] != 0.0


@njit(cache=_CACHE)
def rotor_aero(prm, x, vc):
    """(thrust, tau_x, tau_y, tau_z, shaft power) of the rotors at the state's speeds.

    vc is the axial climb speed of the air through the disks (m/s, up positive). With a figure
    of merit FM > 0 (vfc's model) each rotor's shaft power is momentum theory's ideal power over
    FM, P_i = T_i (vc/2 + sqrt(vc^2/4 + v_h^2)) / FM with v_h^2 = T_i / (2 rho A), and its
    reaction torque is that shaft power over the speed, Q_i = P_i / w_i, so yaw authority and
    energy agree. FM = 0 is seed 001's ideal hover model: P = CP w^3 and Q = k_drag w^2.
    """
    kt = prm[P_KT]
    fm = prm[P_FM]
    thrust = 0.0
    tx = 0.0
    ty = 0.0
    tz = 0.0
    pw = 0.0
    for i in range(4):
        w = x[S_ROTOR + i]
        w2 = w * w
        f = kt * w2
        thrust += f
        tx -= prm[P_RY + i] * f
        ty += prm[P_RX + i] * f
        if fm > 0.0:
            # Q = P / w = k_T w (vc/2 + sqrt(vc^2/4 + v_h^2)) / FM, P = Q w
            q = kt * w * (0.5 * vc + math.sqrt(0.25 * vc * vc + f * prm[P_INV2RA])) / fm
            p = q * w
        else:
            p = prm[P_CP] * w2 * abs(w)
            q = prm[P_KD] * w2
        pw += p
        tz += prm[P_SPIN + i] * q
    return thrust, tx, ty, tz, pw


@njit(cache=_CACHE)
def wrench_from_speeds(prm, x):
    """Total thrust and body torques of the rotors' current speeds in still air (allocation A w^2)."""
    thrust, tx, ty, tz, pw = rotor_aero(prm, x, 0.0)
    return thrust, tx, ty, tz


@njit(cache=_CACHE)
def climb_speed(prm, x):
    """Axial speed of the air through the rotor disks, m/s, up positive: -(v - wind) . body z."""
    qw = x[S_QUAT]
    qx = x[S_QUAT + 1]
    qy = x[S_QUAT + 2]
    qz = x[S_QUAT + 3]
    r02 = 2.0 * (qx * qz + qw * qy)
    r12 = 2.0 * (qy * qz - qw * qx)
    r22 = 1.0 - 2.0 * (qx * qx + qy * qy)
    wx, wy, wz = wind_now(prm, x[S_TIME])
    return -((x[S_VEL] - wx) * r02 + (x[S_VEL + 1] - wy) * r12 + (x[S_VEL + 2] - wz) * r22)


@njit(cache=_CACHE)
def rotor_power(prm, x):
    """Shaft power of the rotors, W (momentum theory with the climb inflow, or seed 001 eq. 11)."""
    return rotor_aero(prm, x, climb_speed(prm, x))[4]


@njit(cache=_CACHE)
def derivative(x, u, mode, prm, out):
    """dx/dt of the integrated slots 0..23 for input u held at this instant."""
    wx, wy, wz = wind_now(prm, x[S_TIME])
    derivative_in_wind(x, u, mode, prm, out, wx, wy, wz)


@njit(cache=_CACHE)
def derivative_in_wind(x, u, mode, prm, out, wx, wy, wz):
    """derivative() with the wind at this instant given (RK4's two mid-point stages share theirs)."""
    qw = x[S_QUAT]
    qx = x[S_QUAT + 1]
    qy = x[S_QUAT + 2]
    qz = x[S_QUAT + 3]
    # third column of R(q): where body +z points in the world
    r02 = 2.0 * (qx * qz + qw * qy)
    r12 = 2.0 * (qy * qz - qw * qx)
    r22 = 1.0 - 2.0 * (qx * qx + qy * qy)
    # the vehicle's velocity through the air, and its component up through the rotor disks
    vax = x[S_VEL]
    vay = x[S_VEL + 1]
    vaz = x[S_VEL + 2]
    if windy(prm):
        vax -= wx
        vay -= wy
        vaz -= wz
    vc = -(vax * r02 + vay * r12 + vaz * r22)

    has_batt = prm[P_HAS_BATT] > 0.0
    empty = has_batt and x[S_ENERGY] <= 0.0
    thrust, tx, ty, tz, pw = rotor_aero(prm, x, vc)
    # battery: the pack delivers the shaft power at its terminal voltage and loses OCV * I of
    # stored energy (so I^2 R heat is paid too); the terminal voltage caps the motors' top speed
    wcap = prm[P_WMAX]
    if has_batt and x[S_ENERGY] > 0.0:
        ocv, v, i = battery_terminal(prm, x[S_ENERGY], pw)
        out[S_ENERGY] = -ocv * i
        if prm[P_KV] > 0.0:
            wcap = min(wcap, prm[P_KV] * v)
    else:
        out[S_ENERGY] = 0.0
    if mode == MODE_MOTOR:
        tau = prm[P_TAU]
        tau_dn = prm[P_TAU_DN]
        jr = prm[P_JROT]
        for i in range(4):
            cmd = min(max(u[i], prm[P_WMIN]), wcap)
            if empty:
                cmd = 0.0
            w = x[S_ROTOR + i]
            tc_i = tau if cmd >= w else tau_dn
            wd = (cmd - w) / tc_i if tc_i > 0.0 else 0.0
            out[S_ROTOR + i] = wd
            # the motor's torque also spins the rotor up: J_r w' reacts on the airframe
            tz += prm[P_SPIN + i] * jr * wd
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

    m = prm[P_MASS]
    g = prm[P_G]
    cd = prm[P_DRAG]
    fx = -thrust * r02
    fy = -thrust * r12
    fz = -thrust * r22 + m * g
    if cd != 0.0:
        fx -= cd * vax
        fy -= cd * vay
        fz -= cd * vaz
    crd = prm[P_RDRAG]
    if crd != 0.0:
        # rotor drag (blade flapping / induced drag, as PX4's Gazebo and RotorPy model it):
        # -c w_i times the air velocity in the rotor plane, summed over the rotors
        sw = 0.0
        for i in range(4):
            sw += abs(x[S_ROTOR + i])
        k = crd * sw
        fx -= k * (vax + vc * r02)
        fy -= k * (vay + vc * r12)
        fz -= k * (vaz + vc * r22)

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
        r2 = rx * rx + ry * ry + rz * rz
        resting = x[S_LOAD_REST] > 0.0
        tc = 0.0
        nx = 0.0
        ny = 0.0
        nz = 0.0
        rn = length  # n = r / L (not r / |r|) keeps d^2 |r|^2 / dt^2 = 0 exact off the sphere too
        if r2 >= (length * (1.0 - TAUT_BAND)) ** 2:
            # the cable is at its length: taut if it has to pull (a cable cannot push). The band
            # covers RK4's stage states, which sit up to ~(dt |v|)^2 / L inside the sphere
            nx = rx / rn
            ny = ry / rn
            nz = rz / rn
            u2 = vx * vx + vy * vy + vz * vz
            if resting:
                if inv_mq > 0.0:
                    # the ground holds the load: the cable tethers the vehicle to a fixed point
                    tc = u2 / (rn * inv_mq) - (nx * fx + ny * fy + nz * fz)
                    if tc * (-nz) > mp * g:
                        resting = False  # the cable's pull beats the load's weight: lift-off
                    elif tc < 0.0:
                        tc = 0.0
                else:
                    tc = 0.0
            if not resting:
                mu = 1.0 / (1.0 / mp + inv_mq)
                tc = mu * (nx * (-fx * inv_mq) + ny * (-fy * inv_mq) + nz * (g - fz * inv_mq) + u2 / rn)
                if tc < 0.0:
                    tc = 0.0
        aqx = (fx + tc * nx) * inv_mq
        aqy = (fy + tc * ny) * inv_mq
        aqz = (fz + tc * nz) * inv_mq
        out[S_LOAD_R] = vx
        out[S_LOAD_R + 1] = vy
        out[S_LOAD_R + 2] = vz
        if resting:
            # on the ground: Coulomb friction mu N against the sliding (or against the cable's
            # horizontal pull, which moves the load only once it beats mu N)
            apx = 0.0
            apy = 0.0
            normal = mp * g - tc * (-nz)
            fric = prm[P_LOAD_MU] * (normal if normal > 0.0 else 0.0)
            sx = vx + x[S_VEL]
            sy = vy + x[S_VEL + 1]
            sv = math.sqrt(sx * sx + sy * sy)
            hx = -tc * nx
            hy = -tc * ny
            if sv > 1e-4:
                apx = (hx - fric * sx / sv) / mp
                apy = (hy - fric * sy / sv) / mp
            else:
                hn = math.sqrt(hx * hx + hy * hy)
                if hn > fric:
                    apx = hx * (1.0 - fric / hn) / mp
                    apy = hy * (1.0 - fric / hn) / mp
            out[S_LOAD_V] = apx - aqx
            out[S_LOAD_V + 1] = apy - aqy
            out[S_LOAD_V + 2] = -aqz
        else:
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
def set_outputs(x, prm):
    """The algebraic battery slots of a state: battery power (OCV * I) and terminal voltage."""
    pw = rotor_power(prm, x)
    if prm[P_HAS_BATT] > 0.0:
        if x[S_ENERGY] > 0.0:
            ocv, v, i = battery_terminal(prm, x[S_ENERGY], pw)
            x[S_POWER] = ocv * i
            x[S_VOLT] = v
        else:
            x[S_POWER] = 0.0
            x[S_VOLT] = 0.0
    else:
        x[S_POWER] = pw
        x[S_VOLT] = 0.0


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
    # a load resting on the ground weighs nothing on the vehicle (its cable is slack or pulls on the ground)
    weight = (prm[P_MASS] + (0.0 if x[S_LOAD_REST] > 0.0 else prm[P_LOAD_M])) * prm[P_G]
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
def _cable(xn, prm):
    """The cable's and the ground's constraints on the load after a step.

    Longer than L: back onto the sphere, and the relative velocity along the cable removed by an
    impulse that keeps the total momentum (an inelastic snatch when a slack cable goes taut; only
    the O(dt^5) drift of RK4 when it was taut). The load at or below the ground plane rests on it:
    put on the plane with no vertical speed (sliding against friction, see derivative) until the
    derivative's lift-off test lets it rise.
    """
    length = prm[P_LOAD_L]
    mp = prm[P_LOAD_M]
    held = prm[P_HOLD] > 0.0
    resting = xn[S_LOAD_REST] > 0.0
    rn = math.sqrt(xn[S_LOAD_R] ** 2 + xn[S_LOAD_R + 1] ** 2 + xn[S_LOAD_R + 2] ** 2)
    if rn > length:
        # past the cable's length: back onto the sphere, and an outward relative speed removed
        # (a snatch when the cable was slack, RK4's O(dt^5) drift when it was taut)
        radial = 0.0
        for k in range(3):
            xn[S_LOAD_R + k] *= length / rn
            radial += xn[S_LOAD_V + k] * xn[S_LOAD_R + k] / length
        if radial > 0.0:
            # share of the impulse the vehicle takes: all of it against a resting load, m_P / (m_P + m_Q) else
            share = 0.0 if held else (1.0 if resting else mp / (mp + prm[P_MASS]))
            for k in range(3):
                nk = xn[S_LOAD_R + k] / length
                xn[S_LOAD_V + k] -= radial * nk
                xn[S_VEL + k] += share * radial * nk
    if prm[P_GROUND] > 0.0 and not held:
        zp = xn[S_POS + 2] + xn[S_LOAD_R + 2]
        # a resting load leaves the ground only on a taut cable (the derivative's lift-off test);
        # anything else that moved it up is the vehicle's own ground contact, not a lift
        taut = math.sqrt(xn[S_LOAD_R] ** 2 + xn[S_LOAD_R + 1] ** 2 + xn[S_LOAD_R + 2] ** 2) >= length * (1.0 - TAUT_BAND)
        if zp >= 0.0 or (resting and not taut):
            xn[S_LOAD_R + 2] = -xn[S_POS + 2]
            xn[S_LOAD_V + 2] = -xn[S_VEL + 2]  # on the ground: no vertical speed (an inelastic touchdown)
            # sliding that friction has (all but) stopped stays stopped: no creep from the RK4 stages
            sx = xn[S_LOAD_V] + xn[S_VEL]
            sy = xn[S_LOAD_V + 1] + xn[S_VEL + 1]
            if resting and sx * sx + sy * sy < 1e-8:
                xn[S_LOAD_V] = -xn[S_VEL]
                xn[S_LOAD_V + 1] = -xn[S_VEL + 1]
            xn[S_LOAD_REST] = 1.0
        elif resting:
            xn[S_LOAD_REST] = 0.0


@njit(cache=_CACHE)
def rk4_step(x, u0, um, u1, mode, prm, dt, xn, outputs=True):
    """One classic RK4 step of dt into xn. Inputs sampled at t, t+dt/2, t+dt.

    Returns a status code (layout.OK, ERR_INPUT, ERR_STATE); on an error xn is
    left equal to x so nothing is poisoned.
    """
    return _rk4_step(x, u0, um, u1, mode, prm, dt, xn, outputs, np.empty((5, x.shape[0])))


@njit(cache=_CACHE)
def _rk4_step(x, u0, um, u1, mode, prm, dt, xn, outputs, work):
    """rk4_step with its scratch given (work: 5 state-sized rows or more, the four stages and the stage state), so a
    batch allocates it once, not at every step."""
    for i in range(4):
        if not (math.isfinite(u0[i]) and math.isfinite(um[i]) and math.isfinite(u1[i])):
            for k in range(x.shape[0]):
                xn[k] = x[k]
            return ERR_INPUT
    n = N_INTEGRATED
    for k in range(x.shape[0]):
        xn[k] = x[k]
    _set_algebraic_rotors(xn, u0, mode, prm)
    k1 = work[0]
    k2 = work[1]
    k3 = work[2]
    k4 = work[3]
    xs = work[4]
    for k in range(x.shape[0]):
        xs[k] = xn[k]
    t0 = x[S_TIME]
    # the wind at the start (a batch's previous step ended there: wind_now remembers it), the mid-point (once
    # for both mid-point stages) and the end
    wx, wy, wz = wind_now(prm, t0)
    derivative_in_wind(xn, u0, mode, prm, k1, wx, wy, wz)
    for k in range(n):
        xs[k] = xn[k] + 0.5 * dt * k1[k]
    xs[S_TIME] = t0 + 0.5 * dt
    wx, wy, wz = wind_now(prm, xs[S_TIME])
    derivative_in_wind(xs, um, mode, prm, k2, wx, wy, wz)
    for k in range(n):
        xs[k] = xn[k] + 0.5 * dt * k2[k]
    derivative_in_wind(xs, um, mode, prm, k3, wx, wy, wz)
    for k in range(n):
        xs[k] = xn[k] + dt * k3[k]
    xs[S_TIME] = t0 + dt
    wx, wy, wz = wind_now(prm, xs[S_TIME])
    derivative_in_wind(xs, u1, mode, prm, k4, wx, wy, wz)
    for k in range(n):
        xn[k] = xn[k] + dt / 6.0 * (k1[k] + 2.0 * k2[k] + 2.0 * k3[k] + k4[k])
    xn[S_TIME] = t0 + dt
    _set_algebraic_rotors(xn, u1, mode, prm)

    # projections onto the constraint manifolds (RK4 drifts off them at O(dt^5))
    qn = math.sqrt(xn[S_QUAT] ** 2 + xn[S_QUAT + 1] ** 2 + xn[S_QUAT + 2] ** 2 + xn[S_QUAT + 3] ** 2)
    for k in range(4):
        xn[S_QUAT + k] /= qn
    if prm[P_HAS_BATT] > 0.0 and xn[S_ENERGY] <= 0.0:
        xn[S_ENERGY] = 0.0
        xn[S_EMPTY] = 1.0
    if prm[P_HOLD] > 0.0:
        for k in range(3):
            xn[S_POS + k] = x[S_POS + k]
            xn[S_VEL + k] = 0.0
    elif prm[P_GROUND] > 0.0:
        _ground(xn, prm)
    if prm[P_LOAD_M] > 0.0:
        _cable(xn, prm)

    for k in range(n):
        if not math.isfinite(xn[k]):
            for j in range(x.shape[0]):
                xn[j] = x[j]
            return ERR_STATE
    if outputs:
        set_outputs(xn, prm)
    return OK


@njit(cache=_CACHE)
def rk4_run(x, u, mode, prm, dt, steps, xn):
    """`steps` RK4 steps with u held (zero-order hold) into xn; returns a status code."""
    return rk4_batch(x, u, mode, prm, dt, steps, xn, np.empty((6, x.shape[0])))


@njit(cache=_CACHE)
def rk4_batch(x, u, mode, prm, dt, steps, xn, work):
    """rk4_run with its scratch given (work: 6 state-sized rows), so that a compiled stretch of many batches
    allocates it once. Every array is borrowed (see `borrow`): the caller holds them for the call."""
    x, u, prm, xn, work = borrow(x), borrow(u), borrow(prm), borrow(xn), borrow(work)
    cur = work[5]
    for k in range(x.shape[0]):
        cur[k] = x[k]
        xn[k] = x[k]
    for j in range(steps):
        status = _rk4_step(cur, u, u, u, mode, prm, dt, xn, False, work)
        if status != OK:
            for k in range(x.shape[0]):
                xn[k] = cur[k]
            return status
        for k in range(x.shape[0]):
            cur[k] = xn[k]
    set_outputs(xn, prm)
    return OK


@njit(cache=_CACHE)
def derivative_full(x, u, mode, prm):
    """dx/dt as a new array (for scipy's solve_ivp and tests; not the hot path)."""
    out = np.zeros(N_INTEGRATED)
    derivative(x, u, mode, prm, out)
    return out
