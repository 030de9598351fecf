"""Attitude loop: quaternion error -> body-rate set-point (PX4's reduced-attitude scheme).

Tilt is corrected first and yaw with the weight MC_YAW_WEIGHT-like `yaw_weight`,
because a multicopter turns its thrust much faster than it yaws. Seed 000's angle
loop (omega_cmd = k (angle_cmd - angle)) is the small-angle form of this.
"""

from __future__ import annotations

import math
from typing import NamedTuple

from numba import njit


class AttitudeGains(NamedTuple):  # a NamedTuple: the compiled loop takes it as it is
    roll_p: float  # MC_ROLL_P, 1/s
    pitch_p: float  # MC_PITCH_P
    yaw_p: float  # MC_YAW_P
    rate_max: tuple[float, float, float]  # rad/s, MC_*RATE_MAX
    yaw_weight: float = 0.4


@njit(cache=True)
def qmul(a, b):
    aw, ax, ay, az = a
    bw, bx, by, bz = b
    return (aw * bw - ax * bx - ay * by - az * bz,
            aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw)


@njit(cache=True)
def qconj(q):
    return (q[0], -q[1], -q[2], -q[3])


@njit(cache=True)
def _body_z(q):
    w, x, y, z = q
    return (2 * (x * z + w * y), 2 * (y * z - w * x), 1 - 2 * (x * x + y * y))


@njit(cache=True)
def _shortest_rotation(a, b):
    """(found, quaternion rotating unit vector a onto unit vector b); not found when opposite."""
    cx = a[1] * b[2] - a[2] * b[1]
    cy = a[2] * b[0] - a[0] * b[2]
    cz = a[0] * b[1] - a[1] * b[0]
    d = a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
    if d < -0.99999:  # opposite: any perpendicular axis
        return False, (1.0, 0.0, 0.0, 0.0)
    w = 1.0 + d
    n = math.sqrt(w * w + cx * cx + cy * cy + cz * cz)
    return True, (w / n, cx / n, cy / n, cz / n)


@njit(cache=True)
def rate_setpoint(q, q_sp, yaw_rate_ff: float, g: AttitudeGains,
                  rate_ff=(0.0, 0.0)) -> tuple[float, float, float]:
    """Body rates (rad/s) that turn q towards q_sp, plus the yaw-rate and tilt-rate feed-forward.
    q, q_sp: float 4-tuples (compiled: run at 250 Hz)."""
    ez = _body_z(q)
    ez_d = _body_z(q_sp)
    found, red = _shortest_rotation(ez, ez_d)
    if not found:
        qd = q_sp
    else:
        qd_red = qmul(red, q)
        mix = qmul(qconj(qd_red), q_sp)
        if mix[0] < 0.0:
            mix = (-mix[0], -mix[1], -mix[2], -mix[3])
        w = math.cos(g.yaw_weight * math.acos(max(-1.0, min(1.0, mix[0]))))
        z = math.sin(g.yaw_weight * math.asin(max(-1.0, min(1.0, mix[3]))))
        qd = qmul(qd_red, (w, 0.0, 0.0, z))
    qe = qmul(qconj(q), qd)
    s = 2.0 if qe[0] >= 0.0 else -2.0
    rx = s * qe[1] * g.roll_p + rate_ff[0]
    ry = s * qe[2] * g.pitch_p + rate_ff[1]
    # PX4 divides the yaw gain by the yaw weight, so MC_YAW_P alone sets the yaw response
    k_yaw = g.yaw_p / g.yaw_weight if g.yaw_weight > 1e-4 else g.yaw_p
    rz = s * qe[3] * k_yaw
    if yaw_rate_ff != 0.0:
        # world z expressed in the body frame carries the yaw-rate feed-forward
        w_, x_, y_, z_ = q
        zb = (2 * (x_ * z_ - w_ * y_), 2 * (y_ * z_ + w_ * x_), 1 - 2 * (x_ * x_ + y_ * y_))
        rx += zb[0] * yaw_rate_ff
        ry += zb[1] * yaw_rate_ff
        rz += zb[2] * yaw_rate_ff
    mx, my, mz = g.rate_max
    return (min(max(rx, -mx), mx), min(max(ry, -my), my), min(max(rz, -mz), mz))
