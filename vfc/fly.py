"""`vfc fly`: fly a mission headless (no network) and print its report.

The autopilot and the plant run on the same scheduler as `vfc run`, as fast as
the machine allows (`--speed max`, the default) or paced to the wall clock.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from dataclasses import replace
from pathlib import Path

from ground.missionfile import MissionFileError, load

from sim import Environment, VehicleError, load_vehicle
from sim.sensors import SensorProfileError
from sim.layout import S_ENERGY

from . import mission as mi
from .clock import Pacer
from .estimator.onboard import add_sensor_option, choose_profile
from .failures import format_failures, parse_fail
from .flight import Flight
from .modes import Mode
from .params import ParamError, ParamRegistry
from .report import evaluate, format_report


SENSOR_READY_S = 60.0  # sim seconds to wait on the ground for the estimator before giving up


class FlyError(Exception):
    """A run that cannot start; str() is one line."""


def parse_speed(text: str) -> float:
    if text.lower() in ("max", "inf", "lockstep"):
        return math.inf
    value = float(text)
    if not value > 0:
        raise argparse.ArgumentTypeError(f"speed must be positive or 'max', got {text!r}")
    return value


def parse_floats(n: int):
    def parse(text: str) -> tuple[float, ...]:
        try:
            values = tuple(float(v) for v in text.split(","))
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected {n} comma-separated numbers, got {text!r}") from None
        if len(values) != n or not all(math.isfinite(v) for v in values):
            raise argparse.ArgumentTypeError(f"expected {n} comma-separated finite numbers, got {text!r}")
        return values
    return parse


def parse_fail_arg(text: str):
    try:
        return parse_fail(text)
    except ValueError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None


def parse_param(text: str) -> tuple[str, float]:
    name, sep, value = text.partition("=")
    if not sep:
        raise argparse.ArgumentTypeError(f"expected NAME=VALUE, got {text!r}")
    try:
        return name.strip().upper(), float(value)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{name}: {value!r} is not a number") from None


def prepare(args: argparse.Namespace) -> tuple[Flight, object]:
    """Build the flight for the arguments; raises FlyError with a one-line reason."""
    try:
        plan = load(args.mission)
    except MissionFileError as exc:
        raise FlyError(str(exc)) from None
    if not plan.items:
        raise FlyError(f"{args.mission}: the mission has no items")
    home = plan.home or (47.397742, 8.545594, 488.0)
    try:
        vehicle = load_vehicle(args.vehicle)
        if args.load_mass is not None:
            vehicle = vehicle.with_load(args.load_mass)
        if args.drag is not None:
            if not (math.isfinite(args.drag) and args.drag >= 0):
                raise FlyError(f"--drag: {args.drag} must be a non-negative number")
            vehicle = replace(vehicle, linear_drag=args.drag)
    except VehicleError as exc:
        raise FlyError(str(exc)) from None
    params = ParamRegistry()
    try:
        for name, value in args.param or []:
            params.set(name, value)
        sensors = choose_profile(getattr(args, "sensors", None), params, {n for n, _ in args.param or []})
    except (ParamError, SensorProfileError) as exc:
        raise FlyError(str(exc)) from None
    env = Environment(wind=args.wind or (0.0, 0.0, 0.0), gust_std=args.gust, seed=args.seed)
    if getattr(args, "fail", None):
        params.set("SYS_FAILURE_EN", 1)  # the operator scripted the faults: the MAVLink gate does not apply
    flight = Flight(vehicle, params, home, env, sensors=sensors, sensor_seed=args.seed)
    for spec in getattr(args, "fail", None) or []:
        answer = flight.failures.check(spec.unit, spec.type, spec.instance)
        if answer.result != "accepted":
            raise FlyError(f"--fail {spec.label}: {answer.text}")
        flight.failures.scripted.append(replace(spec))
    c = flight.ap.commander
    airborne = args.load_angles is not None
    if flight.sensing is not None:
        if airborne:
            raise FlyError("--load-angles starts in the air: it needs --sensors ideal (the estimator aligns at rest)")
        # as on a real vehicle: wait on the ground until the estimator has aligned and GNSS passed its checks
        flight.run(until=lambda f: not f.sensing.preflight_failure(), t_max=SENSOR_READY_S)
        if flight.sensing.preflight_failure():
            raise FlyError(f"not ready to arm after {SENSOR_READY_S:g} s: {flight.sensing.preflight_failure()}")
    if airborne:
        if vehicle.load is None:
            raise FlyError("--load-angles needs a vehicle with a load (give --load-mass or a vehicle with [load])")
        first = plan.items[0]
        alt = -mi.target_of(first, home).down if first.command == mi.NAV_TAKEOFF else 1.0
        flight.start_airborne(alt, tuple(math.radians(a) if args.degrees else a for a in args.load_angles))
    if args.battery_soc is not None:
        if vehicle.battery is None:
            raise FlyError("--battery-soc: the vehicle has no battery")
        if not 0.0 <= args.battery_soc <= 1.0:
            raise FlyError(f"--battery-soc: {args.battery_soc} is outside 0-1")
        x = flight.x.copy()
        x[S_ENERGY] = args.battery_soc * flight.e_cap
        flight.set_state(x)
    reply = c.set_mission(plan.items, home)
    if not reply.ok:
        raise FlyError(f"{args.mission}: mission refused: {reply.reason}")
    if airborne and plan.items[0].command == mi.NAV_TAKEOFF and len(plan.items) > 1:
        flight.ap.nav.current = 1  # already at the take-off altitude
    reply = c.set_mode(Mode.MISSION)
    if reply.ok and not c.armed:
        reply = c.arm()
    if not reply.ok:
        raise FlyError(reply.reason)
    return flight, plan


class Progress:
    """A one-line progress bar on stderr (only on a terminal, or when forced)."""

    def __init__(self, total_items: int, enabled: bool):
        self.total = total_items
        self.enabled = enabled
        self.last = 0.0

    def __call__(self, flight: Flight) -> None:
        now = time.monotonic()
        if not self.enabled or now - self.last < 0.1:
            return
        self.last = now
        done = min(flight.ap.nav.current + (1 if flight.ap.nav.mission_finished else 0), self.total)
        n = 24
        fill = int(n * done / max(self.total, 1))
        sys.stderr.write(f"\r[{'#' * fill}{'-' * (n - fill)}] item {done}/{self.total}  t = {flight.t:7.1f} s  "
                         f"{flight.ap.mode.label:<8s}")
        sys.stderr.flush()

    def close(self) -> None:
        if self.enabled:
            sys.stderr.write("\n")


def fly(args: argparse.Namespace) -> tuple[dict, Flight]:
    flight, plan = prepare(args)
    progress = Progress(len(plan.items), args.progress or sys.stderr.isatty())
    pacer = None if math.isinf(args.speed) else Pacer(args.speed)
    ended_with_land = plan.items[-1].command in (mi.NAV_LAND, mi.NAV_RETURN_TO_LAUNCH)

    def finished(f: Flight) -> bool:
        progress(f)
        if f.crashed and f.ap.commander.landed:
            return True
        if ended_with_land or f.ap.commander.failsafe:
            return f.t > 1.0 and not f.ap.armed
        return f.ap.nav.mission_finished

    log = None
    if args.log:
        from .flightlog import FlightLog

        log = FlightLog(args.log, flight, mission_file=args.mission)
    t0 = time.perf_counter()
    flight.run(until=finished, t_max=args.timeout, pacer=pacer)
    wall = time.perf_counter() - t0
    progress.close()
    report = evaluate(flight, args.mission, plan.items, wall)
    if flight.failures.injected or getattr(args, "fail", None):
        report["failures"] = flight.failures.summary()
        report["outcome"] = flight.failures.outcome()
    if log is not None:
        log.close(report)
        report["log"] = str(args.log)
    if pacer is not None:
        report["loop_timing"] = pacer.stats()
    if args.trace:
        flight.trace.write_csv(args.trace)
        report["trace"] = str(args.trace)
    return report, flight


def _cmd(args: argparse.Namespace) -> int:
    try:
        report, _ = fly(args)
    except FlyError as exc:
        print(f"vfc fly: {exc}", file=sys.stderr)
        return 2
    if args.json:
        print(json.dumps(report))
    else:
        print(format_report(report))
        for line in format_failures(report):
            print(line)
        if args.trace:
            print(f"trace written to {args.trace}")
        if args.log:
            print(f"log written to {args.log}")
    return 0 if all(v["pass"] for v in report["verdicts"]) else 1


def register(sub) -> None:
    p = sub.add_parser(
        "fly", help="fly a mission headless and print its report",
        description="Fly a QGC .plan or WPL 110 mission with the autopilot and the plant (no network) and "
                    "print a mission report: a verdict per requirement with the measured figure, energy used "
                    "and left. Exit status 0 when every verdict passes, 1 when one fails, 2 when the run "
                    "cannot start (bad file, refused mission, bad option).")
    p.add_argument("mission", type=Path, help="mission file (.plan or QGC WPL 110)")
    p.add_argument("--vehicle", default="f450", help="shipped vehicle name or TOML file (default f450)")
    p.add_argument("--load-mass", type=float, metavar="KG", help="hang a slung load of this mass")
    p.add_argument("--load-angles", type=parse_floats(2), metavar="A,B",
                   help="start airborne with the load at seed 000's (alpha, beta), rad (see --degrees)")
    p.add_argument("--degrees", action="store_true", help="--load-angles are in degrees")
    p.add_argument("--speed", type=parse_speed, default=math.inf, metavar="X|max",
                   help="speed factor against the wall clock; 'max' (default) runs as fast as it can")
    p.add_argument("--seed", type=int, default=0, help="seed for the wind gusts and the sensor noise (default 0)")
    add_sensor_option(p)
    p.add_argument("--wind", type=parse_floats(3), metavar="N,E,D", help="constant wind, m/s")
    p.add_argument("--gust", type=float, default=0.0, metavar="STD", help="gust RMS, m/s (default 0)")
    p.add_argument("--drag", type=float, metavar="N_PER_M_S",
                   help="linear body drag, N/(m/s); wind and gusts act through it (default: the vehicle's)")
    p.add_argument("--param", type=parse_param, action="append", metavar="NAME=VALUE",
                   help="set an autopilot parameter before the flight (repeatable)")
    p.add_argument("--battery-soc", type=float, metavar="F", help="start with the battery at this state of charge")
    p.add_argument("--timeout", type=float, default=3600.0, metavar="S", help="stop after this much sim time")
    p.add_argument("--json", action="store_true", help="print the report as one JSON object")
    p.add_argument("--trace", type=Path, metavar="FILE.csv", help="write the true state at 50 Hz as CSV")
    p.add_argument("--log", type=Path, metavar="FILE.mcap",
                   help="write an MCAP flight log (true state, set-points, motors, power, load; Foxglove-readable)")
    p.add_argument("--fail", type=parse_fail_arg, action="append", metavar="UNIT:TYPE[:N]@T[-T2]",
                   help="inject a failure T s into the flight (or @item=N when mission item N is reached), "
                        "cleared at T2 if given; e.g. gps:off@30, motor:off:1@item=3 (repeatable; the pairs "
                        "are MAV_CMD_INJECT_FAILURE's, see docs/failures.md)")
    p.add_argument("--progress", action="store_true", help="show the progress bar even when not on a terminal")
    p.set_defaults(func=_cmd)
