"""Position and velocity loop: trajectory set-point -> acceleration -> thrust vector and attitude.

PX4's `PositionControl` in vfc's words: the position error gives a corrective
velocity MPC_XY_P * e (linear; seed 000's tanh cap MPC_XY_P * tanh(sigma e) / sigma
only when VFC_POS_TANH_S > 0), added to the trajectory's velocity and limited to
MPC_XY_VEL_MAX / MPC_Z_VEL_MAX_*. The velocity error gives an acceleration
through a PID, added to the trajectory's acceleration (feed-forward from
differential flatness: seed 002 section 3(a)). The acceleration becomes a
normalized thrust vector through the hover thrust (MPC_THR_HOVER: thrust =
acc * hover / g), tilt-limited (MPC_TILTMAX_AIR) and saturated with vertical
priority (MPC_THR_MIN, MPC_THR_MAX, MPC_THR_XY_MARG). The integrators are not
clamped to a fixed figure: the vertical one stops while the thrust saturates
(conditional integration) and is bounded by g, the horizontal one is bled by
tracking anti-windup (gain 2 / MPC_XY_VEL_P_ACC) only while the tilt- and
thrust-limited output cannot produce what is asked, so the loop holds a steady
disturbance up to the tilt limit.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
from llvmlite import ir
from numba import njit, types
from numba.extending import intrinsic


class PositionGains(NamedTuple):  # a NamedTuple: the compiled loop builds it from the packed vector
    xy_p: float  # MPC_XY_P, 1/s
    z_p: float  # MPC_Z_P, 1/s
    sigma: float  # VFC_POS_TANH_S, 1/m (0: linear, as PX4)
    xy_vel_p: float  # MPC_XY_VEL_P_ACC, 1/s
    xy_vel_i: float  # MPC_XY_VEL_I_ACC, 1/s^2
    xy_vel_d: float  # MPC_XY_VEL_D_ACC, -
    z_vel_p: float
    z_vel_i: float
    z_vel_d: float
    xy_vel_max: float  # m/s
    z_vel_max_up: float  # m/s
    z_vel_max_dn: float  # m/s
    tilt_max: float  # rad
    slung_damp: float  # VFC_SLUNG_DAMP, 1/s
    hover_thrust: float = 0.5  # MPC_THR_HOVER, fraction of the airframe's maximum thrust
    thr_min: float = 0.12  # MPC_THR_MIN
    thr_max: float = 1.0  # MPC_THR_MAX
    thr_xy_marg: float = 0.3  # MPC_THR_XY_MARG
    thrust_max: float = 1.0  # N, the airframe's collective thrust at full throttle
    drag_xy: float = 0.0  # 1/s: the airframe's known horizontal drag (body + rotor at hover) per mass
    drag_z: float = 0.0  # 1/s: its vertical (body) drag per mass
    gravity: float = 9.81


# the loop's memory, one float array (compiled code updates it in place)
ST_IX, ST_IY, ST_IZ = 0, 1, 2  # velocity-error integrals, m/s^2
ST_HAS_V = 3  # 1.0: ST_LAST_V holds the last velocity (for D)
ST_LAST_V = 4  # 4..6
ST_SAT = 7  # 1.0: the last output was tilt- or thrust-limited
ST_ACC = 8  # 8..10 the last acceleration set-point, m/s^2
ST_HAS_F = 11  # 1.0: ST_LAST_F holds the last thrust vector (for the tilt-rate feed-forward)
ST_LAST_F = 12  # 12..14 N
N_ST = 15


class PositionState:
    """The loop's memory: velocity-error integrals (m/s^2), the last velocity (for D), the last thrust."""

    def __init__(self):
        self.v = np.zeros(N_ST)

    def reset(self) -> None:
        v = self.v
        v[ST_IX] = v[ST_IY] = v[ST_IZ] = 0.0
        v[ST_HAS_V] = v[ST_SAT] = v[ST_HAS_F] = 0.0

    @property
    def saturated(self) -> bool:
        return bool(self.v[ST_SAT])

    @property
    def acc(self) -> tuple[float, float, float]:
        return tuple(self.v[ST_ACC:ST_ACC + 3].tolist())


def pack_gains(g: PositionGains) -> np.ndarray:
    return np.array(g, dtype=float)


@njit(cache=True)
def unpack_gains(a) -> PositionGains:
    return PositionGains(a[0], a[1], a[2], a[3], a[4], a[5], a[6], a[7], a[8], a[9], a[10], a[11], a[12], a[13],
                         a[14], a[15], a[16], a[17], a[18], a[19], a[20], a[21])


# ---- CPython's float maths, compiled: these laws ran interpreted first, and compiled they must give
# the very same bits (the README's figures are reproduced to the bit). LLVM turns pow(x, 2.0) into
# x * x and numba's hypot is libm's; CPython computes x ** 2 with libm's pow and hypot its own way.
@intrinsic
def _opaque(typingctx, x):
    """x, hidden from the optimizer (an empty asm), so that pow(x, _opaque(2.0)) stays a libm call."""
    def codegen(context, builder, signature, args):
        return builder.asm(ir.FunctionType(ir.DoubleType(), [ir.DoubleType()]), "", "=x,0", [args[0]], False)
    return types.float64(types.float64), codegen


@njit(cache=True)
def _sq(x: float) -> float:
    """x ** 2 as CPython computes it: libm pow(|x|, 2.0)."""
    return math.pow(abs(x), _opaque(2.0))


@njit(cache=True)
def _split(x: float):
    t = x * 134217729.0  # Veltkamp: 2 ** 27 + 1
    hi = t - (t - x)
    return hi, x - hi


@njit(cache=True)
def _mul(x: float, y: float):
    """Dekker's exact product: (hi, lo) with hi + lo = x y."""
    xh, xl = _split(x)
    yh, yl = _split(y)
    p = xh * yh
    q = xh * yl + xl * yh
    z = p + q
    return z, p - z + q + xl * yl


@njit(cache=True)
def _hypot(a: float, b: float) -> float:
    """_hypot(a, b) as CPython 3.10+ computes it (Modules/mathmodule.c vector_norm: scaled exact squares,
    compensated sum, one differential correction)."""
    a, b = abs(a), abs(b)
    mx = b if b > a else a
    if mx == math.inf:
        return mx
    if a != a or b != b:
        return math.nan
    if mx == 0.0:
        return mx
    _, e = math.frexp(mx)
    if e < -1023:
        return _hypot(a, b)  # subnormal: never in these loops
    scale = math.ldexp(1.0, -e)
    csum, frac1, frac2 = 1.0, 0.0, 0.0
    for x in (a, b):
        hi, lo = _mul(x * scale, x * scale)
        s = csum + hi
        frac2 += (csum - s) + hi
        csum = s
        frac1 += lo
    h = math.sqrt(csum - 1.0 + (frac1 + frac2))
    hi, lo = _mul(-h, h)
    s = csum + hi
    frac2 += (csum - s) + hi
    csum = s
    frac1 += lo
    h += (csum - 1.0 + (frac1 + frac2)) / (2.0 * h)
    return h / scale


@njit(cache=True)
def _max(a: float, b: float) -> float:
    return b if b > a else a  # Python's max(a, b), signed zeros and NaN included


@njit(cache=True)
def _min(a: float, b: float) -> float:
    return b if b < a else a


@njit(cache=True)
def _p_term(e: float, gain: float, sigma: float) -> float:
    """Corrective velocity of a position error: linear, or seed 000's tanh when sigma > 0."""
    return gain * (math.tanh(sigma * e) / sigma if sigma > 0.0 else e)


@njit(cache=True)
def velocity_setpoint(sp, pos, g: PositionGains) -> tuple[float, float, float]:
    """Trajectory velocity plus the position P, limited as PX4 limits it (xy norm, z up/down)."""
    (px, py, pz), (vx_ff, vy_ff, vz_ff), _ = sp
    ex = 0.0 if math.isnan(px) else px - pos[0]
    ey = 0.0 if math.isnan(py) else py - pos[1]
    ez = 0.0 if math.isnan(pz) else pz - pos[2]
    exy = _hypot(ex, ey)
    k = _p_term(exy, g.xy_p, g.sigma) / exy if exy > 1e-9 else g.xy_p
    vsx = (0.0 if math.isnan(vx_ff) else vx_ff) + k * ex
    vsy = (0.0 if math.isnan(vy_ff) else vy_ff) + k * ey
    vsz = vz_ff + _p_term(ez, g.z_p, g.sigma)
    # the limits cap the set-point, but never below the trajectory's own speed: after a limit is
    # lowered in flight the trajectory ramps down to it within the acceleration limit, and the loop
    # follows that ramp instead of braking on its own (and leaving the set-point behind)
    vh = _hypot(vsx, vsy)
    vh_max = _max(g.xy_vel_max, _hypot(0.0 if math.isnan(vx_ff) else vx_ff, 0.0 if math.isnan(vy_ff) else vy_ff))
    if vh > vh_max > 0.0:
        vsx *= vh_max / vh
        vsy *= vh_max / vh
    vsz = _min(_max(vsz, -_max(g.z_vel_max_up, -vz_ff)), _max(g.z_vel_max_dn, vz_ff))
    return vsx, vsy, vsz


@njit(cache=True)
def limit_tilt(bx: float, by: float, bz: float, tilt_max: float) -> tuple[float, float, float]:
    """Unit body-z (down) direction turned back onto the cone of half-angle tilt_max around +z."""
    if bz >= math.cos(tilt_max):
        return bx, by, bz
    h = _hypot(bx, by)
    if h < 1e-12:
        return 0.0, 0.0, 1.0
    s = math.sin(tilt_max)
    return bx / h * s, by / h * s, math.cos(tilt_max)


@njit(cache=True)
def thrust_setpoint(acc, g: PositionGains) -> tuple[float, float, float, bool, int]:
    """Acceleration set-point (NED, m/s^2) -> (normalized thrust vector, limited, vertical saturation).

    limited: the tilt or a thrust limit cut the vector; vertical saturation is +1 at MPC_THR_MAX
    (more climb impossible), -1 at MPC_THR_MIN (less thrust impossible), else 0.

    PX4's _accelerationControl and saturation: body z from (-a_x, -a_y, g - a_z), tilt-limited;
    thrust = a * hover / g projected on it, at least MPC_THR_MIN; then vertical priority within
    MPC_THR_MAX, keeping MPC_THR_XY_MARG for the horizontal part.
    """
    ax, ay, az = acc
    gr = g.gravity
    hov = g.hover_thrust
    bx, by, bz = -ax, -ay, gr - az
    n = math.sqrt(bx * bx + by * by + bz * bz)
    if n < 1e-9:
        bx, by, bz = 0.0, 0.0, 1.0
    else:
        bx, by, bz = bx / n, by / n, bz / n
    limited = bz < math.cos(g.tilt_max)
    bx, by, bz = limit_tilt(bx, by, bz, g.tilt_max)
    thr_ned_z = az * hov / gr - hov
    collective = thr_ned_z / bz
    vsat = 0
    if collective > -g.thr_min:
        collective = -g.thr_min
        limited = True
        vsat = -1
    tx, ty, tz = bx * collective, by * collective, bz * collective
    txy = _hypot(tx, ty)
    tmax2 = g.thr_max * g.thr_max
    alloc_xy = _min(txy, g.thr_xy_marg)
    tz_min = -math.sqrt(_max(tmax2 - alloc_xy * alloc_xy, 0.0))
    if tz <= tz_min:
        tz = tz_min
        limited = True
        vsat = 1
    txy_max = math.sqrt(_max(tmax2 - tz * tz, 0.0))
    if txy > txy_max:
        tx *= txy_max / txy
        ty *= txy_max / txy
        limited = True
    return tx, ty, tz, limited, vsat


@njit(cache=True)
def position_control(sp, pos, vel, g: PositionGains, st, dt: float, integrate: bool, has_load: bool,
                     load_rel_vel) -> tuple[float, float, float]:
    """Thrust vector (NED, N) to follow set-point sp = (p, v, a) tuples; st: the state vector (ST_*).

    sp.p components may be NaN: that axis is then velocity-controlled only; a NaN
    horizontal velocity makes the horizontal axes acceleration-controlled only.
    load_rel_vel (when has_load): the slung load's velocity relative to the vehicle (the cable
    angle rate sensor); moving the suspension point with the swing damps it.
    st[ST_SAT] tells the caller whether the output was limited.
    """
    _, (vx_ff, vy_ff, vz_ff), (ax_ff, ay_ff, az_ff) = sp
    vsx, vsy, vsz = velocity_setpoint(sp, pos, g)
    # model-based feed-forward of the airframe's own drag at the trajectory's speed (still air;
    # wind is left to the integrators); not part of the D term's acceleration reference
    dxf = g.drag_xy * vx_ff if g.drag_xy > 0.0 and not math.isnan(vx_ff) else 0.0
    dyf = g.drag_xy * vy_ff if g.drag_xy > 0.0 and not math.isnan(vy_ff) else 0.0
    dzf = g.drag_z * vz_ff if g.drag_z > 0.0 and not math.isnan(vz_ff) else 0.0
    evx = vsx - vel[0]
    evy = vsy - vel[1]
    evz = vsz - vel[2]
    if st[ST_HAS_V] == 0.0 or dt <= 0.0:
        dvx = dvy = dvz = 0.0
    else:
        dvx = (vel[0] - st[ST_LAST_V]) / dt
        dvy = (vel[1] - st[ST_LAST_V + 1]) / dt
        dvz = (vel[2] - st[ST_LAST_V + 2]) / dt
    st[ST_LAST_V], st[ST_LAST_V + 1], st[ST_LAST_V + 2] = vel[0], vel[1], vel[2]
    st[ST_HAS_V] = 1.0
    accel_only = math.isnan(vx_ff)  # Altitude mode's sticks
    if accel_only:
        st[ST_IX] = st[ST_IY] = 0.0
    # D acts on the derivative of the velocity error (a_ff - a), so it damps without
    # fighting the trajectory's own acceleration
    ax = ax_ff + dxf + g.xy_vel_p * evx + st[ST_IX] + g.xy_vel_d * (ax_ff - dvx)
    ay = ay_ff + dyf + g.xy_vel_p * evy + st[ST_IY] + g.xy_vel_d * (ay_ff - dvy)
    az = az_ff + dzf + g.z_vel_p * evz + st[ST_IZ] + g.z_vel_d * (az_ff - dvz)
    if accel_only:
        ax, ay = ax_ff, ay_ff
    if has_load and g.slung_damp > 0.0:
        ax += g.slung_damp * load_rel_vel[0]
        ay += g.slung_damp * load_rel_vel[1]

    tx, ty, tz, limited, vsat = thrust_setpoint((ax, ay, az), g)
    if (vsat < 0 and evz >= 0.0) or (vsat > 0 and evz <= 0.0):
        evz = 0.0  # vertical anti-windup: no integration into a saturated thrust
    gr, hov = g.gravity, g.hover_thrust

    # tracking anti-windup (Rundqwist 1990) on the horizontal integrators
    if integrate:
        pax, pay = tx * gr / hov, ty * gr / hov  # the horizontal acceleration the output produces
        if ax * ax + ay * ay > pax * pax + pay * pay:
            arw = 2.0 / g.xy_vel_p
            evx -= arw * (ax - pax)
            evy -= arw * (ay - pay)
        st[ST_IX] += g.xy_vel_i * evx * dt
        st[ST_IY] += g.xy_vel_i * evy * dt
        st[ST_IZ] += g.z_vel_i * evz * dt
        st[ST_IZ] = _min(_max(st[ST_IZ], -gr), gr)
    st[ST_SAT] = 1.0 if limited else 0.0
    st[ST_ACC], st[ST_ACC + 1], st[ST_ACC + 2] = ax, ay, az
    k = g.thrust_max
    return tx * k, ty * k, tz * k


@njit(cache=True)
def attitude_from_thrust(f, yaw: float) -> tuple[float, float, float, float]:
    """Attitude quaternion whose body -z points along f with the given heading (PX4's bodyz-to-attitude)."""
    n = math.sqrt(_sq(f[0]) + _sq(f[1]) + _sq(f[2]))
    zx, zy, zz = -f[0] / n, -f[1] / n, -f[2] / n  # body z (down) in the world
    # y of the heading frame
    yx, yy = -math.sin(yaw), math.cos(yaw)
    # body x = y_c x z, normalised
    bx = (yy * zz, -yx * zz, yx * zy - yy * zx)
    nb = math.sqrt(_sq(bx[0]) + _sq(bx[1]) + _sq(bx[2]))
    bx = (bx[0] / nb, bx[1] / nb, bx[2] / nb)
    # body y = z x x
    by = (zy * bx[2] - zz * bx[1], zz * bx[0] - zx * bx[2], zx * bx[1] - zy * bx[0])
    return dcm_to_quat(bx[0], by[0], zx, bx[1], by[1], zy, bx[2], by[2], zz)


@njit(cache=True)
def dcm_to_quat(r00, r01, r02, r10, r11, r12, r20, r21, r22) -> tuple[float, float, float, float]:
    """Rotation matrix (columns = body axes in the world) to a unit quaternion [w, x, y, z]."""
    tr = r00 + r11 + r22
    if tr > 0.0:
        s = 2.0 * math.sqrt(tr + 1.0)
        q = (0.25 * s, (r21 - r12) / s, (r02 - r20) / s, (r10 - r01) / s)
    elif r00 > r11 and r00 > r22:
        s = 2.0 * math.sqrt(1.0 + r00 - r11 - r22)
        q = ((r21 - r12) / s, 0.25 * s, (r01 + r10) / s, (r02 + r20) / s)
    elif r11 > r22:
        s = 2.0 * math.sqrt(1.0 + r11 - r00 - r22)
        q = ((r02 - r20) / s, (r01 + r10) / s, 0.25 * s, (r12 + r21) / s)
    else:
        s = 2.0 * math.sqrt(1.0 + r22 - r00 - r11)
        q = ((r10 - r01) / s, (r02 + r20) / s, (r12 + r21) / s, 0.25 * s)
    if q[0] < 0.0:
        q = (-q[0], -q[1], -q[2], -q[3])
    return q


@njit(cache=True)
def collective_thrust(f, q) -> float:
    """The thrust magnitude: f projected on the current body -z (PX4 does the same)."""
    w, x, y, z = q
    bz = (2 * (x * z + w * y), 2 * (y * z - w * x), 1 - 2 * (x * x + y * y))
    return _max(0.0, -(f[0] * bz[0] + f[1] * bz[1] + f[2] * bz[2]))


@njit(cache=True)
def rate_feedforward(f, f_dot, q_sp) -> tuple[float, float]:
    """Body roll and pitch rates that turn the thrust axis as fast as the trajectory turns it.

    Differential flatness (seed 002 section 3(c)): the body z axis is b3 = -f/|f|;
    its derivative is b3' = -(f' - n (n . f')) / |f| with n = f/|f|, and with the
    set-point's axes b1, b2: p = -b2 . b3', q = b1 . b3'.
    """
    n = math.sqrt(_sq(f[0]) + _sq(f[1]) + _sq(f[2]))
    if n < 1e-6:
        return 0.0, 0.0
    ux, uy, uz = f[0] / n, f[1] / n, f[2] / n
    dot = ux * f_dot[0] + uy * f_dot[1] + uz * f_dot[2]
    bx = -(f_dot[0] - ux * dot) / n
    by = -(f_dot[1] - uy * dot) / n
    bz = -(f_dot[2] - uz * dot) / n
    w, x, y, z = q_sp
    b1 = (1 - 2 * (y * y + z * z), 2 * (x * y + w * z), 2 * (x * z - w * y))
    b2 = (2 * (x * y - w * z), 1 - 2 * (x * x + z * z), 2 * (y * z + w * x))
    return -(b2[0] * bx + b2[1] * by + b2[2] * bz), b1[0] * bx + b1[1] * by + b1[2] * bz
