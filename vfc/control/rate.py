"""Rate loop: body-rate error -> normalized torque, as PX4's MC rate controller.

Output u in [-1, 1] per axis is a fraction of the airframe's maximum torque
(the mixer scales it); P on the error, I with a clamp (MC_*_INT_LIM), D on the
measured rate's derivative (no set-point kick). Compiled: it runs at 400 Hz.
"""

from __future__ import annotations

import math
from typing import NamedTuple

from numba import njit


class RateGains(NamedTuple):  # a NamedTuple: the compiled loop takes it as it is
    p: tuple[float, float, float]  # MC_ROLLRATE_P, MC_PITCHRATE_P, MC_YAWRATE_P
    i: tuple[float, float, float]
    d: tuple[float, float, float]
    int_lim: tuple[float, float, float]


I_FADE_RATE = math.radians(400.0)  # PX4: the integrator gain fades to 0 at a 400 deg/s rate error
NO_RATE = (math.nan, math.nan, math.nan)  # no previous measurement yet: no D term
ZERO3 = (0.0, 0.0, 0.0)


@njit(cache=True)
def _axis(sp, rate, last, integ, kp, ki, kd, lim, dt, integrate, sat):
    """One axis: (u, new integrator)."""
    e = sp - rate
    d = (rate - last) / dt if (last == last and dt > 0.0) else 0.0
    if integrate and dt > 0.0:
        ei = e
        if (sat > 0 and ei > 0.0) or (sat < 0 and ei < 0.0):
            ei = 0.0
        fade = ei / I_FADE_RATE
        v = integ + ki * max(0.0, 1.0 - fade * fade) * ei * dt
        integ = -lim if v < -lim else (lim if v > lim else v)
    u = kp * e + integ - kd * d
    return (-1.0 if u < -1.0 else (1.0 if u > 1.0 else u)), integ


@njit(cache=True)
def torque_command(rate_sp, rate, last_rate, integ, g: RateGains, dt: float,
                   integrate: bool = True, saturation=(0, 0, 0)):
    """(normalized torques, new integrators). last_rate: the rates of the last call (NO_RATE at
    the first); dt is the measured time since then (the 400 Hz loop on a 1 kHz tick runs at 2
    and 3 ms). saturation: the mixer's last +1/-1/0 per axis; the integrator does not grow into
    a saturated direction, and fades at large errors (PX4)."""
    u0, i0 = _axis(rate_sp[0], rate[0], last_rate[0], integ[0], g.p[0], g.i[0], g.d[0], g.int_lim[0], dt,
                   integrate, saturation[0])
    u1, i1 = _axis(rate_sp[1], rate[1], last_rate[1], integ[1], g.p[1], g.i[1], g.d[1], g.int_lim[1], dt,
                   integrate, saturation[1])
    u2, i2 = _axis(rate_sp[2], rate[2], last_rate[2], integ[2], g.p[2], g.i[2], g.d[2], g.int_lim[2], dt,
                   integrate, saturation[2])
    return (u0, u1, u2), (i0, i1, i2)
