"""Mixer: thrust and normalized torques -> rotor speed commands, attitude before thrust.

Inverse allocation (seed 001 eq. 30-31) W = A^-1 [T, tau], then, when a rotor
would leave [w_min^2, w_max^2]: roll/pitch first (scaled down only if they alone
do not fit), the collective shifted to make room for them (thrust gives way),
and yaw last, scaled into what headroom is left, as PX4's mixer prioritises.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
from numba import njit


class MixerConfig(NamedTuple):  # a NamedTuple: the compiled loop takes it as it is
    a_inv: tuple[tuple[float, ...], ...]  # 4x4 inverse allocation
    w2_min: float
    w2_max: float
    torque_max: tuple[float, float, float]  # N m at |u| = 1, per axis

    @classmethod
    def from_allocation(cls, a: np.ndarray, w_min: float, w_max: float) -> "MixerConfig":
        a_inv = np.linalg.inv(a)
        # the torque one axis gets when its rotors go from w_min to w_max in opposition
        tmax = tuple(float(np.sum(np.abs(a[k])) * (w_max**2 - w_min**2) / 2) for k in (1, 2, 3))
        return cls(tuple(tuple(float(v) for v in row) for row in a_inv), w_min**2, w_max**2, tmax)


@njit(cache=True)
def _sign(v: float) -> int:
    """-1, 0 or 1 (for saturation flags)."""
    return 1 if v > 0 else (-1 if v < 0 else 0)


@njit(cache=True)
def mix(thrust: float, u_torque, cfg: MixerConfig) -> tuple[float, float, float, float]:
    """Rotor speed commands (rad/s) for thrust (N) and normalized torques."""
    return mix_saturation(thrust, u_torque, cfg)[0]


@njit(cache=True)
def mix_saturation(thrust: float, u_torque, cfg: MixerConfig, w_top: float = math.inf):
    """(rotor speed commands, saturation) where saturation[k] is +1 (-1) when more positive
    (negative) torque on axis k could not be produced: the rate loop's integrators stop
    integrating into it (PX4's control-allocator saturation feedback). Compiled: 400 Hz.

    w_top: the top speed the motors can reach now (Kv x the battery voltage), if below w_max:
    a sagging pack then costs thrust, never attitude (inf or NaN: no such limit)."""
    lo, hi = cfg.w2_min, cfg.w2_max
    if w_top * w_top < hi:
        hi = max(w_top * w_top, lo)
    a = cfg.a_inv
    tr = u_torque[0] * cfg.torque_max[0]
    tp = u_torque[1] * cfg.torque_max[1]
    ty = u_torque[2] * cfg.torque_max[2]
    rp = np.empty(4)
    for i in range(4):
        rp[i] = a[i][1] * tr + a[i][2] * tp
    spread = rp.max() - rp.min()
    sat0, sat1, sat2 = 0, 0, 0
    if spread > hi - lo:
        k = (hi - lo) / spread
        for i in range(4):
            rp[i] = rp[i] * k
        sat0 = _sign(tr)
        sat1 = _sign(tp)
    w2 = np.empty(4)
    for i in range(4):
        w2[i] = a[i][0] * thrust + rp[i]
    # shift the collective so roll/pitch fit (A^-1's thrust column is the same for every rotor)
    low, high = w2.min(), w2.max()
    if low < lo:
        for i in range(4):
            w2[i] = w2[i] + lo - low
    elif high > hi:
        for i in range(4):
            w2[i] = w2[i] + hi - high
    # yaw into the remaining headroom
    k = 1.0
    yaw = np.empty(4)
    for i in range(4):
        yaw[i] = a[i][3] * ty
    for i in range(4):
        y = yaw[i]
        if y > 0.0 and w2[i] + y > hi:
            k = min(k, max(0.0, (hi - w2[i]) / y))
        elif y < 0.0 and w2[i] + y < lo:
            k = min(k, max(0.0, (lo - w2[i]) / y))
    if k < 1.0:
        sat2 = _sign(ty)
    out = np.empty(4)
    for i in range(4):
        v = w2[i] + k * yaw[i]
        v = lo if v < lo else (hi if v > hi else v)
        out[i] = math.sqrt(v)
    return (out[0], out[1], out[2], out[3]), (sat0, sat1, sat2)
