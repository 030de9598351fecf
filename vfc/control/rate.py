"""Rate loop: body-rate error -> normalized torque, as PX4's MC rate controller.

Output u in [-1, 1] per axis is a fraction of the airframe's maximum torque
(the mixer scales it); P on the error, I with a clamp (MC_*_INT_LIM), D on the
measured rate's derivative (no set-point kick).
"""

from __future__ import annotations

import math
from dataclasses import dataclass


@dataclass(frozen=True)
class RateGains:
    p: tuple[float, float, float]  # MC_ROLLRATE_P, MC_PITCHRATE_P, MC_YAWRATE_P
    i: tuple[float, float, float]
    d: tuple[float, float, float]
    int_lim: tuple[float, float, float]


@dataclass
class RateState:
    integ: list[float]
    last_rate: tuple[float, float, float] | None = None

    @classmethod
    def zero(cls) -> "RateState":
        return cls([0.0, 0.0, 0.0])

    def reset(self) -> None:
        self.integ = [0.0, 0.0, 0.0]
        self.last_rate = None


I_FADE_RATE = math.radians(400.0)  # PX4: the integrator gain fades to 0 at a 400 deg/s rate error


def torque_command(rate_sp, rate, g: RateGains, st: RateState, dt: float,
                   integrate: bool = True, saturation=(0, 0, 0)) -> tuple[float, float, float]:
    """Normalized torques; dt is the measured time since the last call (the 400 Hz loop on a
    1 kHz tick runs at 2 and 3 ms). saturation: the mixer's last +1/-1/0 per axis; the
    integrator does not grow into a saturated direction, and fades at large errors (PX4)."""
    out = [0.0, 0.0, 0.0]
    last = st.last_rate
    integ = st.integ
    for i in range(3):
        e = rate_sp[i] - rate[i]
        d = (rate[i] - last[i]) / dt if (last is not None and dt > 0.0) else 0.0
        if integrate and dt > 0.0:
            ei = e
            if (saturation[i] > 0 and ei > 0.0) or (saturation[i] < 0 and ei < 0.0):
                ei = 0.0
            fade = ei / I_FADE_RATE
            v = integ[i] + g.i[i] * max(0.0, 1.0 - fade * fade) * ei * dt
            lim = g.int_lim[i]
            integ[i] = -lim if v < -lim else (lim if v > lim else v)
        u = g.p[i] * e + integ[i] - g.d[i] * d
        out[i] = -1.0 if u < -1.0 else (1.0 if u > 1.0 else u)
    st.last_rate = rate
    return out[0], out[1], out[2]
