"""NED/FRD (MAVLink) to ENU/FLU (Foxglove, ROS) conversion.

Position: (E, N, U) = (y, x, -z). Attitude: q_enu_flu = q(0, √½, √½, 0) ⊗ q_ned_frd ⊗ q(0, 1, 0, 0), i.e.
the world axes are swapped (x<->y, z flipped) and the body's y and z are flipped. Negating y and z alone
gives NWU, not ENU. Quaternions are (w, x, y, z), Hamilton, body -> world.
"""

from __future__ import annotations

import math

Quat = tuple[float, float, float, float]

_H = math.sqrt(0.5)


def qmul(a: Quat, b: Quat) -> Quat:
    aw, ax, ay, az = a
    bw, bx, by, bz = b
    return (aw * bw - ax * bx - ay * by - az * bz,
            aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw)


def euler_to_quat(roll: float, pitch: float, yaw: float) -> Quat:
    """3-2-1 (yaw, pitch, roll) Euler angles to the body->world quaternion."""
    cr, sr = math.cos(roll / 2), math.sin(roll / 2)
    cp, sp = math.cos(pitch / 2), math.sin(pitch / 2)
    cy, sy = math.cos(yaw / 2), math.sin(yaw / 2)
    return (cr * cp * cy + sr * sp * sy, sr * cp * cy - cr * sp * sy,
            cr * sp * cy + sr * cp * sy, cr * cp * sy - sr * sp * cy)


def quat_to_euler(q: Quat) -> tuple[float, float, float]:
    """3-2-1 Euler angles (roll, pitch, yaw) of a body->world quaternion; the inverse of euler_to_quat."""
    w, x, y, z = q
    roll = math.atan2(2 * (w * x + y * z), 1 - 2 * (x * x + y * y))
    pitch = math.asin(max(-1.0, min(1.0, 2 * (w * y - z * x))))
    yaw = math.atan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))
    return roll, pitch, yaw


def ned_frd_to_enu_flu(q: Quat) -> Quat:
    """The attitude in ENU world / FLU body axes from the NED/FRD one."""
    w, x, y, z = qmul(qmul((0.0, _H, _H, 0.0), q), (0.0, 1.0, 0.0, 0.0))
    return (w, x, y, z) if w >= 0 else (-w, -x, -y, -z)  # same rotation; w >= 0 reads better


def ned_to_enu(x: float, y: float, z: float) -> tuple[float, float, float]:
    return y, x, -z
