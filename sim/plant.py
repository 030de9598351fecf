"""The plant's public API: configuration -> parameter vector, state helpers, step.

    plant = Plant(load_vehicle("f450"))
    x = plant.initial_state()
    x = plant.step(x, [400.0] * 4, 0.001)

A state is a flat float64 array (layout in sim.layout); `step` returns a new
one and never mutates its argument, so a run is a pure function of the
configuration, the initial state and the inputs.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

import numpy as np

from . import core
from .frames import euler_from_quat, quat_from_euler, rotation_matrix
from .layout import (
    ERR_INPUT, MODE_MOTOR, MODE_WRENCH, N_GUST, N_OCV, N_PARAM, N_STATE, OK, P_AINV,
    P_CP, P_CRASH_V, P_DRAG, P_ECAP, P_FM, P_G, P_GROUND, P_GUST, P_HAS_BATT, P_HOLD, P_INV2RA,
    P_J, P_JINV, P_JROT, P_KD, P_KT, P_KV, P_LOAD_L, P_LOAD_M, P_LOAD_MU, P_MASS, P_NCELL, P_OCV,
    P_RDRAG, P_RHO, P_RINT, P_RX, P_RY, P_SPIN, P_TAU, P_TAU_DN, P_WIND, P_WIND_T, P_WMAX, P_WMIN,
    S_ENERGY, S_LANDED, S_LOAD_R, S_LOAD_REST, S_LOAD_V, S_HOP, S_POS, S_QUAT, S_RATE,
    S_ROTOR, S_TIME, S_TOUCHDOWN_V, S_VEL,
)
from .vehicle import (
    G_DEFAULT, LIPO_OCV, RHO_DEFAULT, Vehicle, allocation_matrix, isa_density, power_coefficient,
)


class PlantInputError(ValueError):
    """A non-finite input or a state that would become non-finite."""


@dataclass(frozen=True)
class Environment:
    """Gravity, air, wind, ground. Gusts are a seeded sum of sinusoids (pure in t)."""

    gravity: float = G_DEFAULT
    air_density: float | None = None  # kg/m^3; None: ISA sea level here, ISA at home altitude in a Flight
    wind: tuple[float, float, float] = (0.0, 0.0, 0.0)  # NED, m/s (the air's velocity)
    gust_std: float = 0.0  # m/s RMS per horizontal axis (vertical: half)
    seed: int = 0
    ground: bool = True
    hold_vehicle: bool = False  # translation fixed, as on a test stand
    load_friction: float = 0.8  # friction coefficient of a load resting on the ground
    extra: dict = field(default_factory=dict)

    @property
    def density(self) -> float:
        return RHO_DEFAULT if self.air_density is None else self.air_density

    def at_altitude(self, altitude_m: float) -> "Environment":
        """This environment with the ISA density of the home altitude, unless a density was given."""
        if self.air_density is not None:
            return self
        return replace(self, air_density=isa_density(altitude_m))


def build_params(vehicle: Vehicle, env: Environment = Environment()) -> np.ndarray:
    """Everything the compiled step needs, as one flat vector."""
    prm = np.zeros(N_PARAM)
    r = vehicle.rotors
    j = np.array(vehicle.inertia, float)
    rho = env.density
    prm[P_MASS] = vehicle.mass
    prm[P_G] = env.gravity
    prm[P_RHO] = rho
    prm[P_J:P_J + 9] = j.ravel()
    prm[P_JINV:P_JINV + 9] = np.linalg.inv(j).ravel()
    # a rotor's thrust at a given speed scales with the air density (T = C_T rho A (w R)^2): the
    # vehicle file's k_T is at sea level (seed 001's 400 rad/s hover)
    kt = r.k_thrust * rho / RHO_DEFAULT
    prm[P_KT] = kt
    prm[P_KD] = r.k_drag
    prm[P_TAU] = r.time_constant
    prm[P_TAU_DN] = r.time_constant if r.time_constant_down is None else r.time_constant_down
    prm[P_WMIN] = r.w_min
    prm[P_WMAX] = r.w_max
    prm[P_CP] = power_coefficient(replace(r, k_thrust=kt), rho)
    prm[P_FM] = r.figure_of_merit if r.power_model == "momentum" else 0.0
    prm[P_INV2RA] = 1.0 / (2.0 * rho * r.disk_area())
    prm[P_KV] = vehicle.kv
    prm[P_RDRAG] = r.rotor_drag
    prm[P_JROT] = r.rotor_inertia
    prm[P_LOAD_MU] = env.load_friction
    pos = r.positions()
    prm[P_RX:P_RX + 4] = pos[:, 0]
    prm[P_RY:P_RY + 4] = pos[:, 1]
    prm[P_SPIN:P_SPIN + 4] = r.spins()
    prm[P_AINV:P_AINV + 16] = np.linalg.inv(allocation_matrix(r)).ravel()
    if vehicle.battery is not None:
        b = vehicle.battery
        prm[P_HAS_BATT] = 1.0
        prm[P_ECAP] = b.energy_j
        prm[P_RINT] = b.internal_resistance
        prm[P_NCELL] = b.cells
        prm[P_OCV:P_OCV + N_OCV] = LIPO_OCV
    prm[P_DRAG] = vehicle.linear_drag
    prm[P_WIND:P_WIND + 3] = env.wind
    prm[P_WIND_T] = math.nan  # (core.wind_now's memo: empty)
    if env.gust_std > 0:
        rng = np.random.default_rng(env.seed)
        for axis in range(3):
            std = env.gust_std * (0.5 if axis == 2 else 1.0)
            omega = 2 * math.pi * rng.uniform(0.05, 1.0, N_GUST)
            phase = rng.uniform(0, 2 * math.pi, N_GUST)
            # N equal sinusoids of amplitude a have RMS a sqrt(N/2)
            amp = np.full(N_GUST, std / math.sqrt(N_GUST / 2))
            base = P_GUST + axis * N_GUST * 3
            prm[base:base + 3 * N_GUST] = np.column_stack([amp, omega, phase]).ravel()
    if vehicle.load is not None:
        prm[P_LOAD_M] = vehicle.load.mass
        prm[P_LOAD_L] = vehicle.load.cable_length
    prm[P_HOLD] = 1.0 if env.hold_vehicle else 0.0
    prm[P_GROUND] = 1.0 if env.ground else 0.0
    prm[P_CRASH_V] = vehicle.crash_speed
    return prm


def load_offset(alpha: float, beta: float, length: float) -> np.ndarray:
    """Seed 000: r_P - r_Q = L [cos a sin b, -sin a, cos a cos b] (NED)."""
    return length * np.array([math.cos(alpha) * math.sin(beta), -math.sin(alpha),
                              math.cos(alpha) * math.cos(beta)])


def load_angles(x: np.ndarray) -> tuple[float, float]:
    """(alpha, beta) of the load as seed 000 defines them; beta in (-pi, pi]."""
    r = x[S_LOAD_R:S_LOAD_R + 3]
    length = float(np.linalg.norm(r))
    if length == 0.0:
        return 0.0, 0.0
    alpha = math.asin(max(-1.0, min(1.0, -r[1] / length)))
    beta = math.atan2(r[0], r[2])
    return alpha, beta


class Plant:
    """A vehicle in an environment; a thin, allocation-free wrapper around sim.core."""

    def __init__(self, vehicle: Vehicle, env: Environment = Environment()):
        self.vehicle = vehicle
        self.env = env
        self.params = build_params(vehicle, env)
        self.allocation = allocation_matrix(vehicle.rotors)
        self.allocation_inv = np.linalg.inv(self.allocation)

    # ---- states ---------------------------------------------------------
    def initial_state(self, position=(0.0, 0.0, 0.0), velocity=(0.0, 0.0, 0.0),
                      euler=(0.0, 0.0, 0.0), rates=(0.0, 0.0, 0.0), rotor_speed: float | None = 0.0,
                      energy: float | None = None, load_angles_rad=(0.0, 0.0),
                      load_rates=(0.0, 0.0)) -> np.ndarray:
        """A state; `rotor_speed=None` starts the rotors at hover speed.

        `load_rates` are (alpha', beta') in rad/s. The vehicle counts as landed
        when it starts on the ground (z >= 0) with the ground enabled.
        """
        x = np.zeros(N_STATE)
        x[S_POS:S_POS + 3] = position
        x[S_VEL:S_VEL + 3] = velocity
        x[S_QUAT:S_QUAT + 4] = quat_from_euler(*euler)
        x[S_RATE:S_RATE + 3] = rates
        x[S_ROTOR:S_ROTOR + 4] = self.vehicle.hover_speed if rotor_speed is None else rotor_speed
        x[S_ENERGY] = self.params[P_ECAP] if energy is None else energy
        x[S_TOUCHDOWN_V] = math.nan
        if self.vehicle.load is not None:
            a, b = load_angles_rad
            da, db = load_rates
            length = self.vehicle.load.cable_length
            x[S_LOAD_R:S_LOAD_R + 3] = load_offset(a, b, length)
            # d/dt of the offset: the partial derivatives in alpha and beta
            x[S_LOAD_V:S_LOAD_V + 3] = length * np.array([
                -math.sin(a) * math.sin(b) * da + math.cos(a) * math.cos(b) * db,
                -math.cos(a) * da,
                -math.sin(a) * math.cos(b) * da - math.cos(a) * math.sin(b) * db,
            ])
        if self.env.ground and not self.env.hold_vehicle and x[S_POS + 2] >= 0.0:
            x[S_POS + 2] = 0.0
            x[S_LANDED] = 1.0
            if self.vehicle.load is not None:
                # on the ground the load rests beside the vehicle with its cable slack
                x[S_LOAD_R:S_LOAD_R + 3] = (-min(0.05, 0.1 * self.vehicle.load.cable_length), 0.0, 0.0)
                x[S_LOAD_V:S_LOAD_V + 3] = 0.0
                x[S_LOAD_REST] = 1.0
        else:
            x[S_HOP] = max(0.0, -x[S_POS + 2])
        core.set_outputs(x, self.params)
        return x

    # ---- stepping -------------------------------------------------------
    def step(self, x: np.ndarray, u, dt: float, mode: int = MODE_MOTOR,
             u_mid=None, u_end=None) -> np.ndarray:
        """One RK4 step. u is held over the step unless u_mid/u_end sample it."""
        u0 = np.asarray(u, dtype=float)
        um = u0 if u_mid is None else np.asarray(u_mid, dtype=float)
        u1 = u0 if u_end is None else np.asarray(u_end, dtype=float)
        xn = np.empty(N_STATE)
        status = core.rk4_step(x, u0, um, u1, mode, self.params, float(dt), xn)
        if status != OK:
            self._raise(status, u0)
        return xn

    def run(self, x: np.ndarray, u, dt: float, steps: int, mode: int = MODE_MOTOR) -> np.ndarray:
        """`steps` steps with u held, in one compiled call (the fast path)."""
        u0 = np.asarray(u, dtype=float)
        xn = np.empty(N_STATE)
        status = core.rk4_run(x, u0, mode, self.params, float(dt), int(steps), xn)
        if status != OK:
            self._raise(status, u0)
        return xn

    @staticmethod
    def _raise(status: int, u: np.ndarray):
        if status == ERR_INPUT:
            raise PlantInputError(f"plant input is not finite: {u.tolist()}")
        raise PlantInputError("the state would become non-finite; step refused")

    # ---- derived outputs ------------------------------------------------
    def derivative(self, x: np.ndarray, u, mode: int = MODE_MOTOR) -> np.ndarray:
        return core.derivative_full(x, np.asarray(u, float), mode, self.params)

    def power(self, x: np.ndarray) -> float:
        """Rotor shaft power, W: momentum theory with the climb inflow over the figure of merit
        (or seed 001 eq. 11 with the seed-ideal model)."""
        return float(core.rotor_power(self.params, x))

    def battery(self, x: np.ndarray) -> dict:
        """Open-circuit and terminal voltage (V), current (A), state of charge, battery power (W)."""
        if self.params[P_HAS_BATT] == 0:
            return {"ocv_v": math.nan, "voltage_v": math.nan, "current_a": 0.0, "soc": math.nan,
                    "power_w": 0.0}
        p = self.power(x) if x[S_ENERGY] > 0 else 0.0
        ocv, v, i = core.battery_terminal(self.params, x[S_ENERGY], p)
        return {"ocv_v": ocv, "voltage_v": v, "current_a": i,
                "soc": x[S_ENERGY] / self.params[P_ECAP], "power_w": ocv * i}

    def wrench(self, x: np.ndarray) -> np.ndarray:
        """[T, tau1, tau2, tau3] of the current rotor speeds."""
        return np.array(core.wrench_from_speeds(self.params, x))

    @staticmethod
    def euler(x: np.ndarray) -> tuple[float, float, float]:
        """3-2-1 Euler angles (roll, pitch, yaw), rad."""
        return euler_from_quat(x[S_QUAT:S_QUAT + 4])

    @staticmethod
    def rotation(x: np.ndarray) -> np.ndarray:
        return rotation_matrix(x[S_QUAT:S_QUAT + 4])

    def landed(self, x: np.ndarray) -> bool:
        return bool(x[S_LANDED])

    def time(self, x: np.ndarray) -> float:
        return float(x[S_TIME])


__all__ = ["Plant", "Environment", "PlantInputError", "build_params", "load_angles", "load_offset",
           "MODE_MOTOR", "MODE_WRENCH"]
