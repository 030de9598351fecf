"""Rate loop: body-rate error -> normalized torque, as PX4's MC rate controller.

Output u in [-1, 1] per axis is a fraction of the airframe's maximum torque
(the mixer scales it); P on the error, I with a clamp (MC_*_INT_LIM), D on the
measured rate's derivative (no set-point kick).
"""

from __future__ import annotations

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


def torque_command(rate_sp, rate, g: RateGains, st: RateState, dt: float,
                   integrate: bool = True) -> tuple[float, float, float]:
    out = [0.0, 0.0, 0.0]
    last = st.last_rate
    integ = st.integ
    for i in range(3):
        e = rate_sp[i] - rate[i]
        d = (rate[i] - last[i]) / dt if last is not None else 0.0
        if integrate:
            v = integ[i] + g.i[i] * e * dt
            lim = g.int_lim[i]
            integ[i] = -lim if v < -lim else (lim if v > lim else v)
        u = g.p[i] * e + integ[i] - g.d[i] * d
        out[i] = -1.0 if u < -1.0 else (1.0 if u > 1.0 else u)
    st.last_rate = rate
    return out[0], out[1], out[2]
