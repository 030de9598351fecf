"""Validation cases of the plant against analytic solutions and conservation laws.

Each case returns Verdicts (measured figure, limit, pass); `vfc sim-check` prints
them and the tests assert them. The cases are the acceptance list of the physics
issue: seed 002 case 2(a), torque-free tumbling, RK4 against DOP853, the seed 001
hover, allocation, the seed 000 slung load, ground contact.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from typing import Callable

import numpy as np

from .layout import (
    MODE_MOTOR, MODE_WRENCH, S_ENERGY, S_LANDED, S_LOAD_R, S_LOAD_V, S_POS, S_QUAT, S_RATE,
    S_TIME, S_TOUCHDOWN_V, S_VEL,
)
from .plant import Environment, Plant, load_angles
from .vehicle import load_vehicle, seed_ideal


@dataclass(frozen=True)
class Verdict:
    name: str
    value: float
    limit: float
    unit: str
    passed: bool
    detail: str = ""

    @staticmethod
    def at_most(name: str, value: float, limit: float, unit: str = "", detail: str = "") -> "Verdict":
        return Verdict(name, float(value), limit, unit, bool(value <= limit), detail)


def seed002_case_2a(dt: float = 1e-3, t_end: float = 10.0) -> list[Verdict]:
    """u = [m g + sin(pi t), 0, 0, 0] from rest: p3 = (sin(pi t)/pi - t) / (pi m)."""
    v = load_vehicle("enme408")
    plant = Plant(v, Environment(ground=False))
    m, g = v.mass, plant.env.gravity
    x = plant.initial_state()
    u = lambda t: np.array([m * g + math.sin(math.pi * t), 0.0, 0.0, 0.0])  # noqa: E731
    err_p3 = err_p12 = err_euler = 0.0
    for k in range(int(round(t_end / dt))):
        t = k * dt
        x = plant.step(x, u(t), dt, MODE_WRENCH, u(t + dt / 2), u(t + dt))
        t1 = x[S_TIME]
        p3 = (math.sin(math.pi * t1) / math.pi - t1) / (math.pi * m)
        err_p3 = max(err_p3, abs(x[S_POS + 2] - p3))
        err_p12 = max(err_p12, abs(x[S_POS]), abs(x[S_POS + 1]))
        err_euler = max(err_euler, *map(abs, plant.euler(x)))
    return [
        Verdict.at_most("seed002 2(a): max |p3 - analytic|", err_p3, 1e-8, "m"),
        Verdict.at_most("seed002 2(a): max |p1|, |p2|", err_p12, 1e-8, "m"),
        Verdict.at_most("seed002 2(a): max |Euler angle|", err_euler, 1e-8, "rad"),
    ]


def tumbling(dt: float = 1e-3, t_end: float = 10.0) -> list[Verdict]:
    """Torque-free rigid body: world angular momentum and rotational energy are constant."""
    v = load_vehicle("enme408")
    plant = Plant(v, Environment(ground=False, gravity=0.0))
    j = np.array(v.inertia)
    x = plant.initial_state(rates=(1.0, 2.0, 3.0))

    def invariants(s):
        w = s[S_RATE:S_RATE + 3]
        return plant.rotation(s) @ (j @ w), 0.5 * w @ j @ w

    h0, e0 = invariants(x)
    dh = de = dq = 0.0
    zero = np.zeros(4)
    for _ in range(int(round(t_end / dt))):
        x = plant.step(x, zero, dt, MODE_WRENCH)
        h, e = invariants(x)
        dh = max(dh, np.linalg.norm(h - h0) / np.linalg.norm(h0))
        de = max(de, abs(e - e0) / e0)
        dq = max(dq, abs(np.linalg.norm(x[S_QUAT:S_QUAT + 4]) - 1.0))
    return [
        Verdict.at_most("tumbling: angular momentum drift (relative)", dh, 1e-6),
        Verdict.at_most("tumbling: rotational energy drift (relative)", de, 1e-6),
        Verdict.at_most("tumbling: | |q| - 1 |", dq, 1e-9),
    ]


def manoeuvre_inputs(seed: int, hover: float) -> Callable[[float], np.ndarray]:
    """A smooth random motor-speed manoeuvre around hover (smooth so DOP853 can be exact)."""
    rng = np.random.default_rng(seed)
    amp = rng.uniform(10.0, 40.0, (4, 3))
    freq = rng.uniform(0.2, 2.0, (4, 3)) * 2 * math.pi
    phase = rng.uniform(0, 2 * math.pi, (4, 3))
    return lambda t: hover + (amp * np.sin(freq * t + phase)).sum(axis=1)


def rk4_vs_dop853(seed: int = 3, t_end: float = 5.0, dt: float = 1e-3) -> list[Verdict]:
    """The full model (rotor lag and drag, momentum-theory power, battery, load) by RK4 against
    scipy's DOP853 at rtol 1e-12. The seed's manoeuvre keeps the cable taut throughout: a cable
    going slack and snatching taut is a velocity jump by design, which no smooth integrator matches."""
    from scipy.integrate import solve_ivp

    v = load_vehicle("slung").with_load(0.5)
    plant = Plant(v, Environment(ground=False, wind=(1.0, -0.5, 0.0), gust_std=0.5, seed=seed))
    u = manoeuvre_inputs(seed, v.hover_speed)
    x0 = plant.initial_state(position=(0, 0, -10), rotor_speed=None, load_angles_rad=(0.3, -0.4),
                             load_rates=(0.2, 0.1))
    x = x0.copy()
    for k in range(int(round(t_end / dt))):
        t = k * dt
        x = plant.step(x, u(t), dt, MODE_MOTOR, u(t + dt / 2), u(t + dt))

    n = 24
    scratch = x0.copy()

    def f(t, y):
        scratch[:n] = y
        scratch[S_TIME] = t
        return plant.derivative(scratch, u(t))

    sol = solve_ivp(f, (0.0, t_end), x0[:n], method="DOP853", rtol=1e-12, atol=1e-12)
    ref = sol.y[:, -1]
    scale = np.maximum(1.0, np.abs(ref))
    err = float(np.max(np.abs(x[:n] - ref) / scale))
    return [Verdict.at_most("RK4 vs DOP853, 5 s manoeuvre: max state error", err, 1e-5,
                            detail="relative to max(1, |x|)")]


def _no_drag(v):
    """The vehicle without body or rotor drag: the analytic and conservation cases assume none."""
    return replace(v, linear_drag=0.0, rotors=replace(v.rotors, rotor_drag=0.0))


def hover(t_short: float = 10.0, t_long: float = 120.0, dt: float = 1e-3) -> list[Verdict]:
    """Seed 001: the F450 at 400 rad/s holds position and draws ~50.7 W (the seed's ideal power model,
    `seed_ideal`; vfc's momentum model with FM 0.65 draws 78 W, see the momentum case)."""
    v = _no_drag(seed_ideal(load_vehicle("f450")))
    plant = Plant(v, Environment(ground=False))
    x0 = plant.initial_state(position=(0, 0, -1), rotor_speed=400.0)
    cmd = np.full(4, 400.0)
    x = plant.run(x0, cmd, dt, int(round(t_short / dt)))
    drift = float(np.linalg.norm(x[S_POS:S_POS + 3] - x0[S_POS:S_POS + 3]))
    p = plant.power(x0)
    # 2-minute hover: energy left against E - P t with the battery's draw P
    x = x0.copy()
    draw = []
    for _ in range(int(round(t_long))):
        draw.append(plant.battery(x)["power_w"])
        x = plant.run(x, cmd, dt, int(round(1.0 / dt)))
    draw.append(plant.battery(x)["power_w"])
    p_batt = float(np.mean([(a + b) / 2 for a, b in zip(draw, draw[1:])]))
    expected = x0[S_ENERGY] - p_batt * t_long
    e_err = abs(x[S_ENERGY] - expected) / (x0[S_ENERGY] - expected)
    return [
        Verdict.at_most("hover 10 s at 400 rad/s: position drift", drift, 1e-6, "m"),
        Verdict.at_most("hover: rotor power vs seed's 50.7 W (relative)", abs(p - 50.7) / 50.7, 0.01,
                        detail=f"{p:.2f} W"),
        Verdict.at_most("hover 2 min: energy left vs E - P t (relative to used)", e_err, 1e-4,
                        detail=f"{x[S_ENERGY]:.0f} J left, battery draw {p_batt:.2f} W"),
        Verdict("hover 2 min: energy left above the seed's 50 kJ", float(x[S_ENERGY]), 50e3, "J",
                bool(x[S_ENERGY] > 50e3)),
    ]


def allocation() -> list[Verdict]:
    """A A^-1 = I and pure torque commands stay pure."""
    v = load_vehicle("f450")
    a = v.allocation()
    a_inv = np.linalg.inv(a)
    ident = float(np.max(np.abs(a @ a_inv - np.eye(4))))
    w_h = v.hover_speed
    t_h = 4 * v.rotors.k_thrust * w_h**2
    worst = 0.0
    for axis, tau in ((1, 0.05), (2, 0.05), (3, 0.005)):
        u = np.array([t_h, 0.0, 0.0, 0.0])
        u[axis] = tau
        produced = a @ (a_inv @ u)
        off = np.delete(produced - u, 0)
        worst = max(worst, float(np.max(np.abs(off))) / tau)
    return [
        Verdict.at_most("allocation: max |A A^-1 - I|", ident, 1e-12),
        Verdict.at_most("allocation: cross-coupling of pure torques (relative)", worst, 1e-12),
    ]


def pendulum_period(beta0: float = 0.05, dt: float = 1e-3, t_end: float = 20.0) -> list[Verdict]:
    """Vehicle held fixed: the load swings with the period 2 pi sqrt(L / g)."""
    v = load_vehicle("slung").with_load(0.5)
    plant = Plant(v, Environment(ground=False, hold_vehicle=True))
    x = plant.initial_state(position=(0, 0, -5), load_angles_rad=(0.0, beta0))
    crossings = []
    prev = load_angles(x)[1]
    zero = np.zeros(4)
    for _ in range(int(round(t_end / dt))):
        x = plant.step(x, zero, dt, MODE_WRENCH)
        b = load_angles(x)[1]
        if prev < 0.0 <= b or prev > 0.0 >= b:
            # linear interpolation of the zero crossing
            crossings.append(x[S_TIME] - dt * b / (b - prev))
        prev = b
    period = 2 * float(np.mean(np.diff(crossings)))
    expected = 2 * math.pi * math.sqrt(v.load.cable_length / plant.env.gravity)
    return [Verdict.at_most("load: small-swing period vs 2 pi sqrt(L/g) (relative)",
                            abs(period - expected) / expected, 0.005,
                            detail=f"{period:.4f} s vs {expected:.4f} s")]


def _load_momentum(plant: Plant, x: np.ndarray) -> np.ndarray:
    v = x[S_VEL:S_VEL + 3]
    return plant.vehicle.mass * v + plant.vehicle.load.mass * (v + x[S_LOAD_V:S_LOAD_V + 3])


def _load_energy(plant: Plant, x: np.ndarray) -> float:
    """Translational kinetic + potential energy of vehicle and load (NED: V = -m g z)."""
    m_q, m_p, g = plant.vehicle.mass, plant.vehicle.load.mass, plant.env.gravity
    v = x[S_VEL:S_VEL + 3]
    vp = v + x[S_LOAD_V:S_LOAD_V + 3]
    z_q = x[S_POS + 2]
    z_p = z_q + x[S_LOAD_R + 2]
    return 0.5 * m_q * v @ v + 0.5 * m_p * vp @ vp - m_q * g * z_q - m_p * g * z_p


def load_conservation(dt: float = 1e-3, t_end: float = 10.0) -> list[Verdict]:
    """Zero g, no thrust: momentum is conserved. With thrust: dE = work of the thrust."""
    v = _no_drag(load_vehicle("slung").with_load(0.7))
    free = Plant(v, Environment(ground=False, gravity=0.0))
    x = free.initial_state(velocity=(0.3, -0.2, 0.1), load_angles_rad=(0.4, 1.0), load_rates=(1.5, -2.0))
    m0 = _load_momentum(free, x)
    zero = np.zeros(4)
    dm = 0.0
    for _ in range(int(round(t_end / dt))):
        x = free.step(x, zero, dt, MODE_WRENCH)
        dm = max(dm, float(np.linalg.norm(_load_momentum(free, x) - m0)) / float(np.linalg.norm(m0)))

    # constant thrust on a fixed tilted attitude (no torque, no rates): the thrust
    # force F is constant, so its work is exactly F . (p_Q - p_Q0)
    plant = Plant(v, Environment(ground=False))
    x = plant.initial_state(position=(0, 0, -20), euler=(0.1, -0.15, 0.3), load_angles_rad=(0.5, -1.0),
                            load_rates=(0.5, 0.8))
    thrust = 1.1 * (v.mass + v.load.mass) * plant.env.gravity
    force = plant.rotation(x) @ np.array([0.0, 0.0, -thrust])
    e0, p0 = _load_energy(plant, x), x[S_POS:S_POS + 3].copy()
    u = np.array([thrust, 0.0, 0.0, 0.0])
    rel = 0.0
    for _ in range(int(round(t_end / dt))):
        x = plant.step(x, u, dt, MODE_WRENCH)
        work = float(force @ (x[S_POS:S_POS + 3] - p0))
        de = _load_energy(plant, x) - e0
        rel = max(rel, abs(de - work) / max(abs(work), 1e-9))

    # the load straight above the vehicle (seed 000, beta(0) = -pi) at hover thrust, moving sideways:
    # a cable cannot push, so it goes slack, the load falls past the vehicle and the cable snatches
    # taut below it; the vector form has no singular point on the way (the seed's divides by cos alpha)
    up = Plant(v, Environment(ground=False))
    x = up.initial_state(position=(0, 0, -20), load_angles_rad=(0.0, -math.pi), load_rates=(2.0, 0.0))
    hover_u = np.array([(v.mass + v.load.mass) * up.env.gravity, 0.0, 0.0, 0.0])
    ok = True
    shortest = v.load.cable_length
    for _ in range(int(round(t_end / dt))):
        x = up.step(x, hover_u, dt, MODE_WRENCH)
        length = float(np.linalg.norm(x[S_LOAD_R:S_LOAD_R + 3]))
        shortest = min(shortest, length)
        ok = ok and bool(np.all(np.isfinite(x[:24]))) and length <= v.load.cable_length + 1e-9
    ok = ok and shortest < 0.9 * v.load.cable_length and x[S_LOAD_R + 2] > 0.0
    alpha, beta = load_angles(x)
    return [
        Verdict.at_most("load, zero g: total momentum drift (relative)", dm, 1e-9),
        Verdict.at_most("load, thrust: |dE - work| / work", rel, 1e-6),
        Verdict("load, beta(0) = -pi: slack, falls, snatches taut below; |r| <= L, finite", 1.0 if ok else 0.0,
                1.0, "", ok, detail=f"shortest |r| {shortest:.3f} m; ends at alpha {alpha:+.3f}, beta {beta:+.3f} rad"),
    ]


def ground(dt: float = 1e-3) -> list[Verdict]:
    """Dropped from 1 m it lands at sqrt(2 g h) and rests; thrust below weight keeps it landed."""
    v = _no_drag(load_vehicle("f450"))
    plant = Plant(v)
    x = plant.initial_state(position=(0, 0, -1.0), rotor_speed=0.0)
    lowest = -1.0
    zero = np.zeros(4)
    for _ in range(int(round(2.0 / dt))):
        x = plant.step(x, zero, dt)
        lowest = max(lowest, x[S_POS + 2])
    expected = math.sqrt(2 * plant.env.gravity * 1.0)
    td = x[S_TOUCHDOWN_V]
    rest = bool(x[S_LANDED]) and float(np.linalg.norm(x[S_VEL:S_VEL + 3])) == 0.0
    # on the ground with thrust below weight (w = 0.9 w_hover)
    y = plant.initial_state(rotor_speed=0.9 * v.hover_speed)
    stayed = True
    for _ in range(int(round(5.0 / dt))):
        y = plant.step(y, np.full(4, 0.9 * v.hover_speed), dt)
        stayed = stayed and bool(y[S_LANDED]) and y[S_POS + 2] == 0.0
        lowest = max(lowest, y[S_POS + 2])
    return [
        Verdict.at_most("ground: touchdown speed vs sqrt(2 g h) (relative)", abs(td - expected) / expected,
                        0.01, detail=f"{td:.3f} m/s"),
        Verdict("ground: at rest and landed after the drop", 1.0 if rest else 0.0, 1.0, "", rest),
        Verdict("ground: thrust below weight stays landed 5 s", 1.0 if stayed else 0.0, 1.0, "", stayed),
        Verdict.at_most("ground: deepest point below the plane", lowest, 0.0, "m"),
    ]


CASES: dict[str, Callable[[], list[Verdict]]] = {
    "seed002-2a": seed002_case_2a,
    "tumbling": tumbling,
    "rk4-vs-dop853": rk4_vs_dop853,
    "hover": hover,
    "allocation": allocation,
    "pendulum-period": pendulum_period,
    "load-conservation": load_conservation,
    "ground": ground,
}
