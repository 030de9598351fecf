"""Position and velocity loop: trajectory set-point -> acceleration -> thrust vector and attitude.

Seed 000's cascade (tanh-saturated position error, velocity damping, force =
m a - m g) in PX4's form: the position error gives a corrective velocity
MPC_XY_P * tanh(sigma e) / sigma (slope MPC_XY_P, saturating at MPC_XY_P / sigma),
added to the trajectory's velocity; the velocity error gives an acceleration
through a PID, added to the trajectory's acceleration (feed-forward from
differential flatness: seed 002 section 3(a)).
"""

from __future__ import annotations

import math
from dataclasses import dataclass


@dataclass(frozen=True)
class PositionGains:
    xy_p: float  # MPC_XY_P, 1/s
    z_p: float  # MPC_Z_P, 1/s
    sigma: float  # VFC_POS_TANH_S, 1/m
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
    gravity: float = 9.81


@dataclass
class PositionState:
    """The loop's memory: velocity-error integrals and the last velocity (for D)."""

    ix: float = 0.0
    iy: float = 0.0
    iz: float = 0.0
    last_v: tuple[float, float, float] | None = None

    def reset(self) -> None:
        self.ix = self.iy = self.iz = 0.0
        self.last_v = None


def _tanh_sat(e: float, sigma: float) -> float:
    return math.tanh(sigma * e) / sigma


def acceleration_setpoint(sp, pos, vel, g: PositionGains, st: PositionState, dt: float,
                          integrate: bool = True, load_rel_vel=None) -> tuple[float, float, float]:
    """Desired acceleration (NED, m/s^2) to follow set-point sp = (p, v, a) tuples.

    sp.p components may be NaN: that axis is then velocity-controlled only; a NaN
    horizontal velocity makes the horizontal axes acceleration-controlled only.
    load_rel_vel: the slung load's velocity relative to the vehicle (the cable
    angle rate sensor); moving the suspension point with the swing damps it.
    """
    (px, py, pz), (vx_ff, vy_ff, vz_ff), (ax_ff, ay_ff, az_ff) = sp
    ex = 0.0 if math.isnan(px) else px - pos[0]
    ey = 0.0 if math.isnan(py) else py - pos[1]
    ez = 0.0 if math.isnan(pz) else pz - pos[2]
    exy = math.hypot(ex, ey)
    k = g.xy_p * (_tanh_sat(exy, g.sigma) / exy if exy > 1e-9 else 1.0)
    vsx = (0.0 if math.isnan(vx_ff) else vx_ff) + k * ex
    vsy = (0.0 if math.isnan(vy_ff) else vy_ff) + k * ey
    vsz = vz_ff + g.z_p * _tanh_sat(ez, g.sigma)
    vh = math.hypot(vsx, vsy)
    if vh > g.xy_vel_max > 0.0:
        vsx *= g.xy_vel_max / vh
        vsy *= g.xy_vel_max / vh
    vsz = min(max(vsz, -g.z_vel_max_up), g.z_vel_max_dn)
    evx = vsx - vel[0]
    evy = vsy - vel[1]
    evz = vsz - vel[2]
    if st.last_v is None or dt <= 0.0:
        dvx = dvy = dvz = 0.0
    else:
        dvx = (vel[0] - st.last_v[0]) / dt
        dvy = (vel[1] - st.last_v[1]) / dt
        dvz = (vel[2] - st.last_v[2]) / dt
    st.last_v = (vel[0], vel[1], vel[2])
    if integrate:
        st.ix += evx * dt
        st.iy += evy * dt
        st.iz += evz * dt
        # anti-windup: the integrators alone may not ask for more than 3 m/s^2
        lim_xy = 3.0 / g.xy_vel_i if g.xy_vel_i > 0 else 0.0
        lim_z = 3.0 / g.z_vel_i if g.z_vel_i > 0 else 0.0
        st.ix = min(max(st.ix, -lim_xy), lim_xy)
        st.iy = min(max(st.iy, -lim_xy), lim_xy)
        st.iz = min(max(st.iz, -lim_z), lim_z)
    # D acts on the derivative of the velocity error (a_ff - a), so it damps without
    # fighting the trajectory's own acceleration
    ax = ax_ff + g.xy_vel_p * evx + g.xy_vel_i * st.ix + g.xy_vel_d * (ax_ff - dvx)
    ay = ay_ff + g.xy_vel_p * evy + g.xy_vel_i * st.iy + g.xy_vel_d * (ay_ff - dvy)
    az = az_ff + g.z_vel_p * evz + g.z_vel_i * st.iz + g.z_vel_d * (az_ff - dvz)
    if math.isnan(vx_ff):  # acceleration-only axes (Altitude mode's sticks)
        ax, ay = ax_ff, ay_ff
        st.ix = st.iy = 0.0
    if load_rel_vel is not None and g.slung_damp > 0.0:
        ax += g.slung_damp * load_rel_vel[0]
        ay += g.slung_damp * load_rel_vel[1]
    return ax, ay, az


def thrust_vector(acc, mass: float, g: PositionGains) -> tuple[float, float, float]:
    """Force the rotors must produce (NED, N): m (a - g e3), tilt-limited.

    m a = F + m g e3, so F = m (a - g e3); F points up (negative z). The tilt
    limit keeps the vertical part and shortens the horizontal one.
    """
    fx = mass * acc[0]
    fy = mass * acc[1]
    fz = mass * (acc[2] - g.gravity)
    fz = min(fz, -0.1 * mass * g.gravity)  # never ask to be pulled down: keep some thrust
    fh = math.hypot(fx, fy)
    fh_max = -fz * math.tan(g.tilt_max)
    if fh > fh_max:
        fx *= fh_max / fh
        fy *= fh_max / fh
    return fx, fy, fz


def attitude_from_thrust(f, yaw: float) -> tuple[float, float, float, float]:
    """Attitude quaternion whose body -z points along f with the given heading (PX4's bodyz-to-attitude)."""
    n = math.sqrt(f[0] ** 2 + f[1] ** 2 + f[2] ** 2)
    zx, zy, zz = -f[0] / n, -f[1] / n, -f[2] / n  # body z (down) in the world
    # y of the heading frame
    yx, yy = -math.sin(yaw), math.cos(yaw)
    # body x = y_c x z, normalised
    bx = (yy * zz, -yx * zz, yx * zy - yy * zx)
    nb = math.sqrt(bx[0] ** 2 + bx[1] ** 2 + bx[2] ** 2)
    bx = (bx[0] / nb, bx[1] / nb, bx[2] / nb)
    # body y = z x x
    by = (zy * bx[2] - zz * bx[1], zz * bx[0] - zx * bx[2], zx * bx[1] - zy * bx[0])
    return dcm_to_quat(bx[0], by[0], zx, bx[1], by[1], zy, bx[2], by[2], zz)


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


def collective_thrust(f, q) -> float:
    """The thrust magnitude: f projected on the current body -z (PX4 does the same)."""
    w, x, y, z = q
    bz = (2 * (x * z + w * y), 2 * (y * z - w * x), 1 - 2 * (x * x + y * y))
    return max(0.0, -(f[0] * bz[0] + f[1] * bz[1] + f[2] * bz[2]))


def rate_feedforward(f, f_dot, q_sp) -> tuple[float, float]:
    """Body roll and pitch rates that turn the thrust axis as fast as the trajectory turns it.

    Differential flatness (seed 002 section 3(c)): the body z axis is b3 = -f/|f|;
    its derivative is b3' = -(f' - n (n . f')) / |f| with n = f/|f|, and with the
    set-point's axes b1, b2: p = -b2 . b3', q = b1 . b3'.
    """
    n = math.sqrt(f[0] ** 2 + f[1] ** 2 + f[2] ** 2)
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
