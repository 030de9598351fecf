"""Vehicle definitions: dataclasses, TOML loading with one-line errors, derived figures.

A vehicle file states measured or catalogue figures; what the seeds derive
(k_T from the hover speed, inertia from point-mass rotors, w_max from the
motor's full-throttle thrust) is derived here, in one place, the way seed 001
does it, so every figure has a source.
"""

from __future__ import annotations

import math
import tomllib
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

G_DEFAULT = 9.81  # m/s^2, the seeds' value
RHO_DEFAULT = 1.225  # kg/m^3, ISA sea level

# LiPo open-circuit voltage per cell against state of charge 0.0, 0.1, ... 1.0
# (a typical resting-voltage curve for hobby LiPo cells; 3.7 V nominal).
LIPO_OCV = (3.27, 3.61, 3.69, 3.71, 3.73, 3.77, 3.79, 3.82, 3.87, 3.95, 4.20)

VEHICLE_DIR = Path(__file__).parent / "vehicles"


class VehicleError(ValueError):
    """A vehicle definition that cannot fly; str() is one line naming the field."""


@dataclass(frozen=True)
class Rotors:
    """Four identical rotors on arms of `arm_length` in '+' or 'x' layout."""

    layout: str  # "+" (seed 001: rotors 1/3 on the roll axis, 2/4 on pitch) or "x"
    arm_length: float  # m, CoM to rotor hub
    k_thrust: float  # N/(rad/s)^2
    k_drag: float  # N m/(rad/s)^2
    w_min: float  # rad/s
    w_max: float  # rad/s
    time_constant: float  # s, first-order motor lag (0 = ideal)
    prop_radius: float  # m
    power_model: str = "momentum"  # "momentum" (vfc) or "seed-ideal" (seed 001: P = CP w^3, Q = k_drag w^2)
    figure_of_merit: float = 0.70  # ideal induced power / shaft power (momentum model)
    seed_k_drag: float = 0.0  # the file's k_drag: the reaction torque of the seed-ideal model
    rotor_drag: float = 0.0  # N per (rad/s * m/s) of in-plane air velocity, per rotor
    rotor_inertia: float = 0.0  # kg m^2, rotor + motor bell about the shaft
    time_constant_down: float | None = None  # s, motor lag when slowing (None: time_constant)
    top_speed_voltage: float | None = None  # V at which the motor reaches w_max (None: the pack's nominal)

    def positions(self) -> np.ndarray:
        """Rotor hub positions (x forward, y right), shape (4, 2).

        '+': 1 left, 2 front, 3 right, 4 back, so that seed 001 eq. 6-7 hold:
        tau_roll = L k_T (w1^2 - w3^2), tau_pitch = L k_T (w2^2 - w4^2).
        'x': the same numbering turned 45 deg clockwise (1 front-left, 2 front-right,
        3 back-right, 4 back-left).
        """
        base = -math.pi / 2 + (math.pi / 4 if self.layout == "x" else 0.0)
        angles = base + np.arange(4) * math.pi / 2
        return self.arm_length * np.column_stack([np.cos(angles), np.sin(angles)])

    def spins(self) -> np.ndarray:
        """+1 where the reaction torque on the airframe is about +z body (seed 001 eq. 8)."""
        return np.array([1.0, -1.0, 1.0, -1.0])

    def disk_area(self) -> float:
        return math.pi * self.prop_radius**2


@dataclass(frozen=True)
class Battery:
    """A LiPo pack; stored energy E = V_nominal * Q * 3600 as seed 001 eq. III.G."""

    cells: int
    capacity_ah: float
    nominal_voltage: float  # V, pack
    internal_resistance: float  # ohm, pack

    @property
    def energy_j(self) -> float:
        return self.nominal_voltage * self.capacity_ah * 3600.0


@dataclass(frozen=True)
class Load:
    """A point mass on a rigid massless cable from the vehicle CoM (seed 000)."""

    mass: float  # kg
    cable_length: float  # m


@dataclass(frozen=True)
class Vehicle:
    name: str
    mass: float  # kg, without the slung load
    inertia: tuple[tuple[float, float, float], ...]  # kg m^2, FRD body
    rotors: Rotors
    battery: Battery | None = None
    load: Load | None = None
    linear_drag: float = 0.0  # N/(m/s)
    crash_speed: float = 3.0  # m/s, touchdown faster than this is a crash
    description: str = ""
    sources: dict[str, str] = field(default_factory=dict)

    @property
    def hover_speed(self) -> float:
        """Rotor speed at which four rotors carry the vehicle and its load."""
        m = self.mass + (self.load.mass if self.load else 0.0)
        return math.sqrt(m * G_DEFAULT / (4.0 * self.rotors.k_thrust))

    @property
    def kv(self) -> float:
        """Motor top speed per terminal volt on this prop, rad/s/V (0: no battery, no voltage limit)."""
        if self.battery is None:
            return 0.0
        v = self.rotors.top_speed_voltage or self.battery.nominal_voltage
        return self.rotors.w_max / v

    @property
    def has_drag(self) -> bool:
        return self.linear_drag > 0.0 or self.rotors.rotor_drag > 0.0

    def allocation(self) -> np.ndarray:
        """Seed 001 eq. 29: [T, tau1, tau2, tau3] = A [w1^2 .. w4^2]."""
        return allocation_matrix(self.rotors)

    def with_load(self, mass: float, cable_length: float | None = None) -> "Vehicle":
        length = cable_length if cable_length is not None else (self.load.cable_length if self.load else 0.5)
        v = replace(self, load=Load(mass, length) if mass > 0 else None)
        validate(v)
        return v


def allocation_matrix(rotors: Rotors) -> np.ndarray:
    """A with rows thrust, roll, pitch, yaw torque: from each rotor's hub and spin.

    Roll torque is -y_i k_T w_i^2 and pitch torque x_i k_T w_i^2 (r x F with the
    thrust along -z body); for the '+' layout this is exactly seed 001 eq. 29.
    """
    pos = rotors.positions()
    kt, kd = rotors.k_thrust, rotors.k_drag
    a = np.vstack([
        np.full(4, kt),
        -pos[:, 1] * kt,
        pos[:, 0] * kt,
        rotors.spins() * kd,
    ])
    a[np.abs(a) < 1e-15 * kt] = 0.0
    return a


def speeds_for_wrench(a_inv: np.ndarray, wrench, w_min: float, w_max: float) -> np.ndarray:
    """Rotor speeds for [T, tau1, tau2, tau3] (seed 001 eq. 30-31), clipped to the motor's limits.

    W = A^-1 u can ask for a negative w^2 when the torque demand exceeds what the
    thrust allows; clipping W to [w_min^2, w_max^2] before the square root keeps
    every speed real and in range (vfc's mixer does better: it gives attitude
    priority over thrust).
    """
    w2 = a_inv @ np.asarray(wrench, dtype=float)
    return np.sqrt(np.clip(w2, w_min**2, w_max**2))


def power_coefficient(rotors: Rotors, rho: float = RHO_DEFAULT) -> float:
    """Seed 001 eq. 11: CP = k_T^1.5 / sqrt(2 rho A_disk) (ideal momentum theory)."""
    return rotors.k_thrust**1.5 / math.sqrt(2.0 * rho * rotors.disk_area())


def reaction_torque_coefficient(rotors: Rotors) -> float:
    """k_Q with Q = k_Q w^2 at hover: the shaft power over the speed, CP / FM (momentum model),
    so that the yaw torque and the power the battery pays agree; the file's k_drag for seed-ideal."""
    if rotors.power_model == "seed-ideal":
        return rotors.seed_k_drag
    return power_coefficient(rotors) / rotors.figure_of_merit


def seed_ideal(vehicle: "Vehicle") -> "Vehicle":
    """The same vehicle with seed 001's ideal power model (50.7 W hover for the F450, k_drag = 1e-6):
    for reproducing the seed's figures (`vfc sim-check`)."""
    r = replace(vehicle.rotors, power_model="seed-ideal")
    return replace(vehicle, rotors=replace(r, k_drag=reaction_torque_coefficient(r)))


def isa_density(altitude_m: float) -> float:
    """ISA troposphere air density, kg/m^3, at a geopotential altitude (1.225 at 0 m, 1.058 at 1500 m)."""
    return RHO_DEFAULT * (1.0 - 2.25577e-5 * altitude_m) ** 4.2559


def _num(table: dict, key: str, where: str, default=None) -> float:
    if key not in table:
        if default is not None:
            return default
        raise VehicleError(f"{where}.{key}: missing")
    value = table[key]
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise VehicleError(f"{where}.{key}: expected a number, got {value!r}")
    if not math.isfinite(value):
        raise VehicleError(f"{where}.{key}: {value} is not finite")
    return float(value)


def _inertia(body: dict, rotors_tbl: dict) -> tuple[tuple[float, ...], ...]:
    if "inertia" in body:
        raw = body["inertia"]
        if not isinstance(raw, list) or len(raw) not in (3, 9) or not all(
                isinstance(v, (int, float)) and not isinstance(v, bool) for v in raw):
            raise VehicleError("body.inertia: expected 3 diagonal or 9 row-major numbers")
        j = np.diag(raw) if len(raw) == 3 else np.array(raw, float).reshape(3, 3)
    elif "rotor_point_mass" in body:
        # seed 001 III.F: each motor+prop a point mass at the arm tip; the central
        # body is treated as a point at the CoM (the seed's simplification, which
        # under-estimates a real F450's inertia by roughly 30 %)
        m_r = _num(body, "rotor_point_mass", "body")
        arm = _num(rotors_tbl, "arm_length", "rotors")
        i_r = m_r * arm**2
        j = np.diag([2 * i_r, 2 * i_r, 4 * i_r])
    else:
        raise VehicleError("body.inertia: missing (give inertia or rotor_point_mass)")
    return tuple(tuple(float(v) for v in row) for row in j)


def vehicle_from_dict(data: dict, name: str = "vehicle") -> Vehicle:
    """Build and validate a Vehicle from a parsed TOML table."""
    for section in ("body", "rotors"):
        if not isinstance(data.get(section), dict):
            raise VehicleError(f"{section}: missing section")
    body, rt = data["body"], data["rotors"]
    mass = _num(body, "mass", "body")
    layout = rt.get("layout", "+")
    if layout not in ("+", "x"):
        raise VehicleError(f"rotors.layout: expected '+' or 'x', got {layout!r}")
    load_tbl = data.get("load")
    load = None
    if isinstance(load_tbl, dict):
        load = Load(_num(load_tbl, "mass", "load"), _num(load_tbl, "cable_length", "load"))
    if "k_thrust" in rt:
        kt = _num(rt, "k_thrust", "rotors")
    else:
        # seed 001 eq. 5: T = 4 k_T w_hover^2 = m g (vehicle alone)
        w_h = _num(rt, "hover_speed", "rotors")
        if w_h <= 0:
            raise VehicleError(f"rotors.hover_speed: {w_h} must be positive")
        kt = mass * G_DEFAULT / (4.0 * w_h**2)
    if "w_max" in rt:
        w_max = _num(rt, "w_max", "rotors")
    else:
        # the motor's full-throttle static thrust (kgf) sets the top speed
        f_max = _num(rt, "max_thrust_kg", "rotors") * G_DEFAULT
        w_max = math.sqrt(f_max / kt) if kt > 0 else 0.0
    model = rt.get("power_model", "momentum")
    if model not in ("momentum", "seed-ideal"):
        raise VehicleError(f"rotors.power_model: expected 'momentum' or 'seed-ideal', got {model!r}")
    tau = _num(rt, "time_constant", "rotors", 0.0)
    rotors = Rotors(
        layout=layout,
        arm_length=_num(rt, "arm_length", "rotors"),
        k_thrust=kt,
        k_drag=0.0,
        w_min=_num(rt, "w_min", "rotors", 0.0),
        w_max=w_max,
        time_constant=tau,
        prop_radius=_num(rt, "prop_radius", "rotors"),
        power_model=model,
        figure_of_merit=_num(rt, "figure_of_merit", "rotors", 0.70),
        seed_k_drag=_num(rt, "k_drag", "rotors", 0.0 if model == "momentum" else None),
        rotor_drag=_num(rt, "rotor_drag", "rotors", 0.0),
        rotor_inertia=_num(rt, "rotor_inertia", "rotors", 0.0),
        time_constant_down=_num(rt, "time_constant_down", "rotors", tau),
        top_speed_voltage=_num(rt, "top_speed_voltage", "rotors", -1.0),
    )
    if rotors.top_speed_voltage == -1.0:
        rotors = replace(rotors, top_speed_voltage=None)
    rotors = replace(rotors, k_drag=reaction_torque_coefficient(rotors)) if rotors.figure_of_merit > 0 \
        and rotors.k_thrust > 0 and rotors.prop_radius > 0 else rotors
    battery = None
    bt = data.get("battery")
    if isinstance(bt, dict):
        cells = bt.get("cells", 3)
        if not isinstance(cells, int) or isinstance(cells, bool):
            raise VehicleError(f"battery.cells: expected an integer, got {cells!r}")
        battery = Battery(
            cells=cells,
            capacity_ah=_num(bt, "capacity_ah", "battery"),
            nominal_voltage=_num(bt, "nominal_voltage", "battery", 3.7 * cells),
            internal_resistance=_num(bt, "internal_resistance", "battery", 0.0),
        )
    meta = data.get("vehicle", {})
    v = Vehicle(
        name=str(meta.get("name", name)),
        mass=mass,
        inertia=_inertia(body, rt),
        rotors=rotors,
        battery=battery,
        load=load,
        linear_drag=_num(body, "linear_drag", "body", 0.0),
        crash_speed=_num(body, "crash_speed", "body", 3.0),
        description=str(meta.get("description", "")),
        sources={str(k): str(s) for k, s in data.get("sources", {}).items()},
    )
    validate(v)
    return v


def validate(v: Vehicle) -> None:
    """Refuse a vehicle that cannot exist or cannot hover, naming the field."""
    if not 0.1 <= v.mass <= 10.0:
        raise VehicleError(f"body.mass: {v.mass} kg is outside 0.1-10 kg (seed 001 ER4)")
    r = v.rotors
    for name in ("arm_length", "k_thrust", "prop_radius"):
        if getattr(r, name) <= 0:
            raise VehicleError(f"rotors.{name}: {getattr(r, name)} must be positive")
    if r.power_model == "seed-ideal" and r.seed_k_drag <= 0:
        raise VehicleError(f"rotors.k_drag: {r.seed_k_drag} must be positive")
    if not 0.0 < r.figure_of_merit <= 1.0:
        raise VehicleError(f"rotors.figure_of_merit: {r.figure_of_merit} must be in (0, 1] (momentum theory)")
    for name in ("rotor_drag", "rotor_inertia"):
        if getattr(r, name) < 0:
            raise VehicleError(f"rotors.{name}: {getattr(r, name)} must be >= 0")
    if r.time_constant_down is not None and r.time_constant_down < 0:
        raise VehicleError(f"rotors.time_constant_down: {r.time_constant_down} must be >= 0")
    if r.top_speed_voltage is not None and r.top_speed_voltage <= 0:
        raise VehicleError(f"rotors.top_speed_voltage: {r.top_speed_voltage} must be positive")
    if r.time_constant < 0:
        raise VehicleError(f"rotors.time_constant: {r.time_constant} must be >= 0")
    if r.w_min < 0:
        raise VehicleError(f"rotors.w_min: {r.w_min} must be >= 0")
    j = np.array(v.inertia)
    if not np.allclose(j, j.T, rtol=0, atol=1e-12):
        raise VehicleError("body.inertia: the matrix is not symmetric")
    if np.any(np.linalg.eigvalsh(j) <= 0):
        raise VehicleError("body.inertia: not positive definite (every principal moment must be > 0)")
    hover = v.hover_speed
    if r.w_max <= hover:
        raise VehicleError(
            f"rotors.w_max: {r.w_max:.1f} rad/s is not above the hover speed {hover:.1f} rad/s")
    if r.w_min >= hover:
        raise VehicleError(f"rotors.w_min: {r.w_min:.1f} rad/s is not below the hover speed {hover:.1f} rad/s")
    if v.battery is not None:
        b = v.battery
        if b.cells < 1:
            raise VehicleError(f"battery.cells: {b.cells} must be >= 1")
        if b.capacity_ah <= 0:
            raise VehicleError(f"battery.capacity_ah: {b.capacity_ah} must be positive")
        if b.nominal_voltage <= 0:
            raise VehicleError(f"battery.nominal_voltage: {b.nominal_voltage} must be positive")
        if b.internal_resistance < 0:
            raise VehicleError(f"battery.internal_resistance: {b.internal_resistance} must be >= 0")
    if v.load is not None:
        if v.load.mass <= 0:
            raise VehicleError(f"load.mass: {v.load.mass} must be positive")
        if v.load.cable_length <= 0:
            raise VehicleError(f"load.cable_length: {v.load.cable_length} must be positive")
    if v.linear_drag < 0:
        raise VehicleError(f"body.linear_drag: {v.linear_drag} must be >= 0")
    if v.crash_speed <= 0:
        raise VehicleError(f"body.crash_speed: {v.crash_speed} must be positive")


def load_vehicle(name_or_path: str | Path) -> Vehicle:
    """A shipped vehicle by name ('f450', 'enme408', 'slung') or a TOML file path."""
    path = Path(name_or_path)
    if not path.suffix:
        path = VEHICLE_DIR / f"{name_or_path}.toml"
    if not path.exists():
        shipped = ", ".join(sorted(p.stem for p in VEHICLE_DIR.glob("*.toml")))
        raise VehicleError(f"{name_or_path}: no such vehicle file (shipped: {shipped})")
    try:
        data = tomllib.loads(path.read_text())
    except tomllib.TOMLDecodeError as exc:
        raise VehicleError(f"{path}: {exc}") from None
    try:
        return vehicle_from_dict(data, path.stem)
    except VehicleError as exc:
        raise VehicleError(f"{path.name}: {exc}") from None


def shipped_vehicles() -> list[str]:
    return sorted(p.stem for p in VEHICLE_DIR.glob("*.toml"))
