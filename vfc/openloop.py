"""Seed 002 section 3(e)-(f): fly the flatness inputs of the circle open loop, then perturb the start.

(e) The thrust and torques of vfc.flatness drive the plant (ideal wrench, free space, RK4) from
the reference initial state; the vehicle should stay on the circle to integration error.
(f) The same inputs from a perturbed start. The inputs are fixed functions of time and the
plant has no drag and uniform gravity, so the attitude motion is the nominal one whatever the
translation, and the translational error obeys e'' = 0: e(t) = w_pos + w_vel t. A position offset
therefore stays (|e| = |w_pos|) and a velocity error grows linearly (|e| = |w_vel| t); the
study measures both rather than assuming them.

Sigmas: the seed draws w with Matlab's `randn` (sigma 1) yet calls the noise "small"; sigma 1 m
on a 1 m circle is not small, so the defaults are 1 cm and 1 cm/s. Since e is linear in w, the
ratios the verdicts test do not depend on sigma.
"""

from __future__ import annotations

import argparse
import csv
import inspect
import json
import math
import sys
import tomllib
from collections.abc import Sequence
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from sim import MODE_WRENCH, Environment, Plant, load_vehicle
from sim.check import Verdict
from sim.layout import S_POS

from .flatness import Circle, FlatOutput, flat_inputs

CHECKPOINTS = (1.0, 2.0, 5.0, 10.0)  # s, where the deviation is reported (seed: t in [0, 10] s)
NOMINAL_LIMIT = 0.01  # m, the unperturbed run must stay this close (3(e) "tracks")
OFFSET_STAYS = 1.01  # max |e| / |w_pos|: an offset that neither grows nor decays (exactly 1 in theory)
GROWTH_FRACTION = 0.5  # |e(t_end)| / |e(1 s)| must reach this share of t_end / 1 s (its value if |e| = |w| t)
SEED_CIRCLE = Circle()  # R = 1 m, W = 0.1 * 2 pi rad/s, p3 = 0 (seed 3(a))
LINEAR_TOL = 0.01  # | |e(t_end)| / (|w_vel| t_end) - 1 |: the growth is w_vel t


@dataclass(frozen=True)
class Flight:
    """One run on the step grid: reference and flown positions, and the inputs used."""

    t: np.ndarray  # (N+1,)
    reference: np.ndarray  # (N+1, 3) NED, m
    position: np.ndarray  # (N+1, 3)
    wrench: np.ndarray  # (N+1, 4) [T, tau1, tau2, tau3]
    euler: np.ndarray  # (N+1, 3) reference (phi, theta, psi)

    def deviation(self) -> np.ndarray:
        return np.linalg.norm(self.position - self.reference, axis=1)


@dataclass(frozen=True)
class Reference:
    """The flat outputs on the half-step grid t_k = k dt / 2 (RK4 samples the input there)."""

    dt: float
    t: np.ndarray
    position: np.ndarray
    velocity: np.ndarray
    wrench: np.ndarray
    euler: np.ndarray
    rates: np.ndarray


@dataclass(frozen=True)
class RunResult:
    kind: str  # "nominal", "position" (3(f-i)) or "velocity" (3(f-ii))
    seed: int | None
    offset: tuple[float, float, float]  # w: m for position, m/s for velocity
    deviation_at: tuple[float, ...]  # |p - p_ref| at the report's checkpoints, m
    max_deviation: float  # over the whole run, m

    @property
    def offset_norm(self) -> float:
        return math.hypot(*self.offset)

    @property
    def growth(self) -> float:
        """|e(t_end)| / |e(1 s)|: about 1 for an offset, t_end / 1 s for a velocity error."""
        return self.deviation_at[-1] / self.deviation_at[0]


@dataclass(frozen=True)
class OpenLoopReport:
    sigma_pos: float
    sigma_vel: float
    dt: float
    t_end: float
    circle: Circle
    checkpoints: tuple[float, ...]
    nominal: RunResult
    position: tuple[RunResult, ...]
    velocity: tuple[RunResult, ...]
    verdicts: tuple[Verdict, ...]

    @property
    def passed(self) -> bool:
        return all(v.passed for v in self.verdicts)


def seed002_plant() -> Plant:
    """The seed's m = 1 kg, J = diag(0.01, 0.01, 0.02) body in free space (no ground)."""
    return Plant(load_vehicle("enme408"), Environment(ground=False))


def reference(plant: Plant, circle: Circle, t_end: float, dt: float) -> Reference:
    """Flat outputs of `circle` with psi = 0 (seed 3(b)) at every RK4 sample time."""
    steps = round(t_end / dt)
    t = np.arange(2 * steps + 1) * (dt / 2)
    j = np.array(plant.vehicle.inertia, float)
    derivs = [circle.at(tk) for tk in t]
    flats: list[FlatOutput] = [flat_inputs(d, 0.0, 0.0, 0.0, plant.vehicle.mass, j, plant.env.gravity)
                               for d in derivs]
    return Reference(dt=dt, t=t, position=np.array([d.p for d in derivs]),
                     velocity=np.array([d.v for d in derivs]),
                     wrench=np.array([f.wrench() for f in flats]),
                     euler=np.array([f.euler for f in flats]), rates=np.array([f.rates for f in flats]))


def fly(plant: Plant, ref: Reference, w_pos=(0.0, 0.0, 0.0), w_vel=(0.0, 0.0, 0.0)) -> Flight:
    """The open-loop run from the reference state at t = 0 plus (w_pos, w_vel)."""
    x = plant.initial_state(position=ref.position[0] + w_pos, velocity=ref.velocity[0] + w_vel,
                            euler=tuple(ref.euler[0]), rates=tuple(ref.rates[0]))
    steps = (len(ref.t) - 1) // 2
    pos = np.empty((steps + 1, 3))
    pos[0] = x[S_POS:S_POS + 3]
    u = ref.wrench
    for k in range(steps):
        x = plant.step(x, u[2 * k], ref.dt, MODE_WRENCH, u[2 * k + 1], u[2 * k + 2])
        pos[k + 1] = x[S_POS:S_POS + 3]
    return Flight(t=ref.t[::2], reference=ref.position[::2], position=pos, wrench=u[::2],
                  euler=ref.euler[::2])


def checkpoints_for(t_end: float) -> tuple[float, ...]:
    return tuple(t for t in CHECKPOINTS if t < t_end) + (t_end,)


def summarise(flight: Flight, kind: str, seed: int | None, offset, checkpoints, dt: float) -> RunResult:
    dev = flight.deviation()
    return RunResult(kind=kind, seed=seed, offset=tuple(float(v) for v in offset),
                     deviation_at=tuple(float(dev[round(tc / dt)]) for tc in checkpoints),
                     max_deviation=float(dev.max()))


def judge(nominal: RunResult, position: Sequence[RunResult], velocity: Sequence[RunResult],
          t_end: float) -> tuple[Verdict, ...]:
    """3(e) tracks; 3(f-i) the offset stays; 3(f-ii) the velocity error grows, linearly."""
    out = [Verdict.at_most("3(e) nominal: max |p - p_ref|", nominal.max_deviation, NOMINAL_LIMIT, "m")]
    if position:
        worst = max(r.max_deviation / r.offset_norm for r in position)
        out.append(Verdict.at_most("3(f-i) position offset stays: worst max|e| / |w_pos|", worst,
                                   OFFSET_STAYS, "", f"{len(position)} seeds"))
    if velocity:
        least, need = min(r.growth for r in velocity), GROWTH_FRACTION * t_end
        out.append(Verdict(f"3(f-ii) velocity error grows: least |e({t_end:g} s)| / |e(1 s)|", least,
                           need, "", bool(least >= need), f"at least; {len(velocity)} seeds"))
        lin = max(abs(r.deviation_at[-1] / (r.offset_norm * t_end) - 1.0) for r in velocity)
        out.append(Verdict.at_most("3(f-ii) growth is w_vel t: worst | |e| / (|w_vel| t) - 1 |", lin,
                                   LINEAR_TOL, "", f"at t = {t_end:g} s"))
    return tuple(out)


def run_study(sigma_pos: float = 0.01, sigma_vel: float = 0.01, seeds: Sequence[int] = range(5),
              t_end: float = 10.0, dt: float = 1e-3, circle: Circle = SEED_CIRCLE) -> OpenLoopReport:
    """The nominal run and, per seed, one position- and one velocity-perturbed run (none at sigma 0).

    Seed s draws w_pos = sigma_pos randn(3), then w_vel = sigma_vel randn(3) from
    numpy.random.default_rng(s), so a report is a pure function of its arguments.
    """
    if t_end <= 1.0:
        raise ValueError(f"t_end must exceed 1 s (growth is measured from 1 s), got {t_end}")
    plant = seed002_plant()
    ref = reference(plant, circle, t_end, dt)
    cps = checkpoints_for(t_end)
    nominal = summarise(fly(plant, ref), "nominal", None, (0.0, 0.0, 0.0), cps, dt)
    position, velocity = [], []
    for s in seeds:
        rng = np.random.default_rng(s)
        w_pos = sigma_pos * rng.standard_normal(3)
        w_vel = sigma_vel * rng.standard_normal(3)
        # seed eq. (4) writes p_i(0) for what are velocities, and drops the nominal p2'(0) = R W;
        # read as velocities about the reference: p'(0) = p'_ref(0) + w (the sign of w2 is moot)
        if sigma_pos:
            position.append(summarise(fly(plant, ref, w_pos=w_pos), "position", s, w_pos, cps, dt))
        if sigma_vel:
            velocity.append(summarise(fly(plant, ref, w_vel=w_vel), "velocity", s, w_vel, cps, dt))
    return OpenLoopReport(sigma_pos=sigma_pos, sigma_vel=sigma_vel, dt=dt, t_end=t_end, circle=circle,
                          checkpoints=cps, nominal=nominal, position=tuple(position),
                          velocity=tuple(velocity), verdicts=judge(nominal, position, velocity, t_end))


def _run_dict(r: RunResult) -> dict:
    return {"kind": r.kind, "seed": r.seed, "offset": list(r.offset), "offset_norm": r.offset_norm,
            "deviation_at": list(r.deviation_at), "max_deviation": r.max_deviation,
            "growth": None if r.kind == "nominal" else r.growth}


def report_dict(report: OpenLoopReport) -> dict:
    """The report as plain JSON types."""
    return {
        "sigma_pos_m": report.sigma_pos, "sigma_vel_m_per_s": report.sigma_vel, "dt_s": report.dt,
        "t_end_s": report.t_end, "circle": asdict(report.circle), "checkpoints_s": list(report.checkpoints),
        "nominal": _run_dict(report.nominal),
        "position": [_run_dict(r) for r in report.position],
        "velocity": [_run_dict(r) for r in report.velocity],
        "verdicts": [{"name": v.name, "value": v.value, "limit": v.limit, "pass": v.passed,
                      "detail": v.detail} for v in report.verdicts],
        "pass": report.passed,
    }


def format_report(report: OpenLoopReport) -> str:
    """A table per run kind, then one verdict per claim."""
    c = report.circle
    head = (f"seed 002 3(e)-(f): flatness inputs of the circle R = {c.radius:g} m, W = {c.omega:.4f} rad/s, "
            f"flown open loop for {report.t_end:g} s (RK4 dt = {report.dt:g} s, free space)")
    cols = "".join(f"{f'|e({t:g} s)|':>12}" for t in report.checkpoints)
    lines = [head, "", f"{'run':<9}{'seed':>5}{'|w|':>11}{cols}{'max |e|':>12}{'max/|w|':>10}{'growth':>9}"]

    def row(r: RunResult) -> str:
        seed = "-" if r.seed is None else str(r.seed)
        ratio = f"{r.max_deviation / r.offset_norm:10.4f}" if r.offset_norm > 0 else f"{'-':>10}"
        growth = f"{r.growth:9.3f}" if r.kind != "nominal" else f"{'-':>9}"
        devs = "".join(f"{d:12.3e}" for d in r.deviation_at)
        return f"{r.kind:<9}{seed:>5}{r.offset_norm:11.3e}{devs}{r.max_deviation:12.3e}{ratio}{growth}"

    lines.append(row(report.nominal))
    lines += [row(r) for r in report.position]
    lines += [row(r) for r in report.velocity]
    lines += ["", (f"|w|: m for position runs (sigma {report.sigma_pos:g} m), m/s for velocity runs "
                   f"(sigma {report.sigma_vel:g} m/s, so max/|w| is in s);"),
              "growth = |e(t_end)| / |e(1 s)|; |e| = |p - p_ref|, m", ""]
    for v in report.verdicts:
        detail = f"  ({v.detail})" if v.detail else ""
        lines.append(f"{'PASS' if v.passed else 'FAIL'}  {v.name}: {v.value:.6g} (limit {v.limit:g}){detail}")
    return "\n".join(lines)


CSV_COLUMNS = ("t", "p1_ref", "p2_ref", "p3_ref", "p1", "p2", "p3", "T", "tau1", "tau2", "tau3",
               "phi_ref", "theta_ref")


def write_csv(path: str, flight: Flight) -> None:
    """The nominal run's time series, one row per step (angles are the flatness ones, 3(b))."""
    table = np.column_stack([flight.t, flight.reference, flight.position, flight.wrench, flight.euler[:, :2]])
    with open(path, "w", newline="") as fh:
        out = csv.writer(fh)
        out.writerow(CSV_COLUMNS)
        out.writerows(table.tolist())


def _cmd_openloop(args: argparse.Namespace) -> int:
    """Seed 002 3(e)-(f): fly the differential-flatness inputs of the 1 m circle open loop.

    The nominal run starts on the reference state and must stay within 1 cm of the circle for
    the whole run (exit code 0, else 1). Then, per seed, the start is perturbed in position
    (3(f-i): the error stays at its initial size) and in velocity (3(f-ii): the error grows as
    w t), and the deviation from the circle is reported at 1, 2, 5, 10 s and its maximum.
    """
    from cliutil.paths import OutputError, check_output

    problems = [(args.sigma_pos, "--sigma-pos", 0.0, True), (args.sigma_vel, "--sigma-vel", 0.0, True),
                (args.t_end, "--t-end", 1.0, False), (args.dt, "--dt", 0.0, False)]
    for value, name, low, low_ok in problems:
        if not (math.isfinite(value) and (value >= low if low_ok else value > low)):
            print(f"vfc openloop: {name}: {value:g} must be {'>=' if low_ok else '>'} {low:g}", file=sys.stderr)
            return 2
    if args.dt > args.t_end / 10 or args.seeds < 0 or args.seed < 0:
        bad = (f"--dt: {args.dt:g} s must be at most a tenth of --t-end" if args.dt > args.t_end / 10 else
               f"--seeds: {args.seeds} must be >= 0" if args.seeds < 0 else f"--seed: {args.seed} must be >= 0")
        print(f"vfc openloop: {bad}", file=sys.stderr)
        return 2
    if args.csv:
        try:
            check_output(args.csv, "--csv", force=getattr(args, "force", False))
        except OutputError as exc:
            print(f"vfc openloop: {exc}", file=sys.stderr)
            return 2
    seeds = range(args.seed, args.seed + args.seeds)
    try:
        circle = load_circle(args.trajectory)
    except (OSError, ValueError, KeyError, TypeError) as exc:
        print(f"vfc openloop: {args.trajectory}: {exc}", file=sys.stderr)
        return 2
    report = run_study(args.sigma_pos, args.sigma_vel, seeds, args.t_end, args.dt, circle=circle)
    if args.csv:
        plant = seed002_plant()
        write_csv(args.csv, fly(plant, reference(plant, report.circle, args.t_end, args.dt)))
    print(json.dumps(report_dict(report)) if args.json else format_report(report))
    return 0 if report.nominal.max_deviation <= NOMINAL_LIMIT else 1


SHIPPED_CIRCLE = Path(__file__).resolve().parent.parent / "missions" / "openloop-circle.toml"


def load_circle(path: str | Path | None) -> Circle:
    """The circle of a TOML file's [circle] table (the seed's when no file is given or shipped)."""
    if path is None:
        if not SHIPPED_CIRCLE.exists():
            return SEED_CIRCLE
        path = SHIPPED_CIRCLE
    table = tomllib.loads(Path(path).read_text())["circle"]
    circle = Circle(radius=float(table["radius"]), omega=float(table["omega"]),
                    centre=tuple(float(v) for v in table.get("centre", (0.0, 0.0))),
                    altitude=float(table.get("altitude", 0.0)), phase=float(table.get("phase", 0.0)))
    if not (circle.radius > 0 and math.isfinite(circle.omega) and circle.omega != 0):
        raise ValueError("radius must be positive and omega non-zero")
    return circle


def register(subparsers) -> None:
    """Add `openloop` to an argparse subparsers object."""
    p = subparsers.add_parser(
        "openloop", help="seed 002 3(e)-(f): fly the flatness inputs of a circle open loop, perturb the start",
        description=inspect.cleandoc(_cmd_openloop.__doc__), formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--sigma-pos", type=float, default=0.01, metavar="M",
                   help="std of the initial position noise per axis, m (default 0.01)")
    p.add_argument("--sigma-vel", type=float, default=0.01, metavar="M_PER_S",
                   help="std of the initial velocity noise per axis, m/s (default 0.01)")
    p.add_argument("--seeds", type=int, default=5, metavar="N", help="perturbed runs of each kind (default 5)")
    p.add_argument("--seed", type=int, default=0, metavar="S", help="first seed; runs use S .. S+N-1 (default 0)")
    p.add_argument("--t-end", type=float, default=10.0, metavar="S", help="run length, s, > 1 (default 10)")
    p.add_argument("--dt", type=float, default=1e-3, metavar="S", help="RK4 step, s (default 0.001)")
    p.add_argument("--trajectory", metavar="FILE.toml", default=None,
                   help="the circle to fly ([circle] radius, omega, centre, altitude, phase); "
                        "default missions/openloop-circle.toml, the seed's")
    p.add_argument("--json", action="store_true", help="print the report as one JSON object")
    p.add_argument("--force", action="store_true", help="replace an existing --csv file")
    p.add_argument("--csv", metavar="FILE", help="write the nominal run's time series (t, reference and "
                   "flown p1..p3, T, tau1..3, phi_ref, theta_ref) to FILE")
    p.set_defaults(func=_cmd_openloop)
