"""Rotations: Hamilton quaternions [w, x, y, z] (body FRD -> world NED) and 3-2-1 Euler angles.

Seed 002 section 1(a) writes the 3-2-1 sequence F_A -psi(3)-> F_B -theta(2)-> F_C -phi(1)-> F_D,
so R_world<-body = O3(psi)^T O2(theta)^T O1(phi)^T. (Seed 001 calls 3-2-1 "yaw-roll-pitch";
it is yaw-pitch-roll.) Attitude is integrated as a quaternion; Euler angles are only an
output, so pitch +-90 deg is no singularity for the plant.
"""

import math

import numpy as np


def quat_from_euler(roll: float, pitch: float, yaw: float) -> np.ndarray:
    cr, sr = math.cos(roll / 2), math.sin(roll / 2)
    cp, sp = math.cos(pitch / 2), math.sin(pitch / 2)
    cy, sy = math.cos(yaw / 2), math.sin(yaw / 2)
    return np.array([
        cr * cp * cy + sr * sp * sy,
        sr * cp * cy - cr * sp * sy,
        cr * sp * cy + sr * cp * sy,
        cr * cp * sy - sr * sp * cy,
    ])


def rotation_matrix(q) -> np.ndarray:
    """R such that v_world = R v_body."""
    w, x, y, z = q
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
        [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
        [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
    ])


def euler_from_quat(q) -> tuple[float, float, float]:
    """(roll phi, pitch theta, yaw psi) of the 3-2-1 sequence, rad."""
    w, x, y, z = q
    r20 = 2 * (x * z - w * y)
    roll = math.atan2(2 * (y * z + w * x), 1 - 2 * (x * x + y * y))
    pitch = -math.asin(max(-1.0, min(1.0, r20)))
    yaw = math.atan2(2 * (x * y + w * z), 1 - 2 * (y * y + z * z))
    return roll, pitch, yaw


def quat_mul(a, b) -> np.ndarray:
    aw, ax, ay, az = a
    bw, bx, by, bz = b
    return np.array([
        aw * bw - ax * bx - ay * by - az * bz,
        aw * bx + ax * bw + ay * bz - az * by,
        aw * by - ax * bz + ay * bw + az * bx,
        aw * bz + ax * by - ay * bx + az * bw,
    ])
