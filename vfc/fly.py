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

from cliutil import EXIT_INTERRUPTED, EXIT_USAGE, EXIT_VERDICT
from cliutil.ctrlc import HeldCtrlC
from cliutil.paths import OutputError, check_output, commit, discard, temp_name
from ground import plancheck
from ground.missionfile import MissionFileError, load
from ground.verdicts import all_passed

from sim import Environment, VehicleError, load_vehicle
from sim.layout import S_ENERGY, S_POS, S_VEL
from sim.sensors import SensorProfileError

from . import mission as mi
from .clock import Pacer
from .estimator.onboard import SENSOR_NAMES, add_sensor_option, choose_profile
from .failures import format_failures, parse_fail
from .flight import Flight
from .modes import Mode
from .params import ParamError, ParamRegistry
from .report import evaluate, format_report


SENSOR_READY_S = 60.0  # sim seconds to wait on the ground for the estimator before giving up


def sensor_name(params) -> str:
    """The sensor profile a flight's parameters say it flies (choose_profile writes it to VFC_SENSORS)."""
    return SENSOR_NAMES[int(params.get("VFC_SENSORS"))]


PROFILE_NOTES = {  # what the report's sensors line says of each profile
    "ideal": "perfect sensing: the autopilot reads the true state",
    "rtk": "RTK GNSS and a range finder through the EKF",
    "default": "a consumer Pixhawk's u-blox GNSS, MEMS IMU, baro and compass through the EKF; seed 001's "
               "centimetre limits assume --sensors ideal",
}


class FlyError(Exception):
    """A run that cannot start; str() is one line."""


def parse_speed(text: str) -> float:
    """A speed factor: a positive number, or 'max' for as fast as the machine allows."""
    if text.lower() in ("max", "inf", "lockstep"):
        return math.inf
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a positive number or 'max', got {text!r}") from None
    if not (value > 0 and math.isfinite(value)):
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


def _number_in(value, name: str, low: float, high: float = math.inf, low_ok: bool = False) -> None:
    """One line for a number outside (low, high] (or [low, high] with low_ok), NaN and inf included."""
    if value is None:
        return
    ok = math.isfinite(value) and (value >= low if low_ok else value > low) and value <= high
    if not ok:
        bound = f">= {low:g}" if low_ok else f"> {low:g}"
        raise FlyError(f"{name}: {value:g} must be {bound}" + (f" and <= {high:g}" if math.isfinite(high) else ""))


def check_args(args: argparse.Namespace) -> None:
    """Every option checked before anything is built or flown (FlyError: one line naming the option)."""
    _number_in(args.load_mass, "--load-mass", 0.0)
    _number_in(getattr(args, "gust", 0.0), "--gust", 0.0, low_ok=True)
    _number_in(getattr(args, "timeout", 1.0), "--timeout", 0.0)
    _number_in(args.drag, "--drag", 0.0, low_ok=True)
    if getattr(args, "seed", 0) is not None and not 0 <= args.seed < 2**32:
        raise FlyError(f"--seed: {args.seed} must be 0 .. 2^32-1")
    if args.battery_soc is not None and not (math.isfinite(args.battery_soc) and 0.0 <= args.battery_soc <= 1.0):
        raise FlyError(f"--battery-soc: {args.battery_soc:g} is outside 0-1")
    force = getattr(args, "force", False)
    trace, log = getattr(args, "trace", None), getattr(args, "log", None)
    if trace is not None and log is not None and Path(trace).absolute() == Path(log).absolute():
        raise FlyError(f"--log {log}: is also the --trace file; give two names")
    for opt, path in (("--trace", trace), ("--log", log)):
        if path is not None:
            try:
                check_output(path, opt, force=force, inputs=[args.mission])
            except OutputError as exc:
                raise FlyError(str(exc)) from None


def prepare(args: argparse.Namespace) -> tuple[Flight, object]:
    """Build the flight for the arguments; raises FlyError with a one-line reason."""
    check_args(args)
    try:
        plan = load(args.mission)
        plan.judged_by = plancheck.requirements(plan, str(args.mission), getattr(args, "requirements", None))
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
    flight = Flight(vehicle, params, home, env, sensors=sensors, sensor_seed=args.seed)
    for spec in getattr(args, "fail", None) or []:
        answer = flight.failures.check(spec.unit, spec.type, spec.instance, scripted=True)
        if answer.result != "accepted":
            raise FlyError(f"--fail {spec.label}: {answer.text}")
        flight.failures.scripted.append(replace(spec))
    c = flight.ap.commander
    airborne = args.load_angles is not None
    if flight.sensing is not None:
        if airborne:
            raise FlyError(f"--load-angles starts in the air: it needs --sensors ideal (the estimator aligns at "
                           f"rest; this run's profile is {sensor_name(params)})")
        # as on a real vehicle: wait on the ground until the estimator has aligned and GNSS passed its checks
        flight.run(until=lambda f: not f.sensing.preflight_failure(), t_max=SENSOR_READY_S)
        if flight.sensing.preflight_failure():
            raise FlyError(f"not ready to arm after {SENSOR_READY_S:g} s: {flight.sensing.preflight_failure()}")
    if airborne:
        if vehicle.load is None:
            raise FlyError(f"--load-angles: vehicle {vehicle.name} has no load (give --load-mass KG or a vehicle "
                           f"with [load])")
        first = plan.items[0]
        alt = -mi.target_of(first, home).down if first.command == mi.NAV_TAKEOFF else 1.0
        flight.start_airborne(alt, tuple(math.radians(a) if args.degrees else a for a in args.load_angles))
    if args.battery_soc is not None:
        if vehicle.battery is None:
            raise FlyError("--battery-soc: the vehicle has no battery")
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

    def __init__(self, total_items: int, enabled: bool, items=()):
        self.total = total_items
        self.items = list(items)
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
        alt = -float(flight.x[S_POS + 2])
        cur = self.items[min(flight.ap.nav.current, len(self.items) - 1)] if self.items else None
        phase = mi.COMMAND_NAMES.get(cur.command, str(cur.command)) if cur is not None else ""
        sys.stderr.write(f"\r[{'#' * fill}{'-' * (n - fill)}] item {done}/{self.total}  t = {flight.t:7.1f} s  "
                         f"alt {alt:6.2f} m  {flight.ap.mode.label:<8s} {phase:<18s}{_to_go(flight, cur):>14s}")
        sys.stderr.flush()

    def close(self) -> None:
        if self.enabled:
            sys.stderr.write("\n")


def _to_go(flight: Flight, item=None) -> str:
    """Time left in the current phase: a timed hold (NAV_LOITER_TIME), the navigator's trajectory segment (a
    leg, a circle), or a descent (altitude over sink rate)."""
    nav = flight.ap.nav
    if item is not None and item.command == mi.NAV_LOITER_TIME:
        reached = [e.t for e in flight.ap.events if e.kind == "item_reached" and e.seq == nav.current]
        if reached:
            left = item.param1 - (flight.t - reached[-1])
            return f"{left:6.1f} s to go" if left > 0 else ""
    try:
        left = nav.segment.duration - (flight.t - nav.seg_t0)
        if not math.isfinite(left):  # a descent lasts until touchdown: altitude / sink rate
            sink, alt = float(flight.x[S_VEL + 2]), -float(flight.x[S_POS + 2])
            left = alt / sink if sink > 1e-3 else math.inf
    except AttributeError:  # the navigator's internals are its own; the bar just shows less
        return ""
    return f"{left:6.1f} s to go" if math.isfinite(left) and left > 0 else ""


_NOT_INPUTS = frozenset(("log", "trace", "json", "progress", "force", "timeout"))


def _inputs(args: argparse.Namespace) -> str:
    """What the flight is a function of, as text (the log's session id): every option but the outputs."""
    return repr(sorted((k, v) for k, v in vars(args).items()
                       if k not in _NOT_INPUTS and isinstance(v, (int, float, str, tuple, list, Path, type(None)))))


def fly(args: argparse.Namespace) -> tuple[dict, Flight]:
    """Fly the mission the arguments name; (report, flight). A SIGINT stops the flight where it is: the
    report, the trace and the log hold what was flown, and report["interrupted_at_s"] says when."""
    flight, plan = prepare(args)
    progress = Progress(len(plan.items), getattr(args, "progress", False) or sys.stderr.isatty(), plan.items)
    pacer = None if math.isinf(args.speed) else Pacer(args.speed)
    ended_with_land = plan.items[-1].command in (mi.NAV_LAND, mi.NAV_RETURN_TO_LAUNCH)
    stop = HeldCtrlC()  # Ctrl-C stops the flight at a navigator tick; everything recorded is still written

    def finished(f: Flight) -> bool:
        progress(f)
        if stop.pressed:
            return True
        if f.crashed and f.ap.commander.landed:
            return True
        if ended_with_land or f.ap.commander.failsafe:
            return f.t > 1.0 and not f.ap.armed
        return f.ap.nav.mission_finished

    if getattr(args, "trace", None) and flight.sensing is not None:
        flight.trace.keep_sensing(flight.sensing)  # the raw samples and innovations beside the estimate
    log = None
    if getattr(args, "log", None):
        from .flightlog import FlightLog

        try:
            log = FlightLog(args.log, flight, mission_file=args.mission, sim_clock=True, speed=args.speed,
                            inputs=_inputs(args))
        except OSError as exc:
            raise FlyError(f"--log {args.log}: {exc.strerror or exc}") from None
    with stop:
        try:
            flight.run(until=finished, t_max=args.timeout, pacer=pacer)
        except KeyboardInterrupt:  # a second Ctrl-C, or one outside the main thread's handler
            stop.pressed = True
    wall = flight.wall_s  # every second flown, the ground wait for the estimator included (sim_time_s's)
    progress.close()
    report = evaluate(flight, args.mission, plan.items, wall, plan.judged_by)
    report["sensors"] = sensor_name(flight.params)  # the profile flown
    if stop.pressed:  # (the flight stops at once: its time is the interrupt's)
        report["interrupted_at_s"] = round(float(flight.t), 3)
    if flight.failures.injected or getattr(args, "fail", None):
        report["failures"] = flight.failures.summary()
        report["outcome"] = flight.failures.outcome()
    if pacer is not None:
        report["loop_timing"] = pacer.stats()
    errors = []
    if log is not None:
        try:
            log.close(report)
            report["log"] = str(args.log)
        except OSError as exc:
            errors.append(f"--log {args.log}: {exc.strerror or exc}")
    if getattr(args, "trace", None):
        tmp = temp_name(args.trace)
        try:
            flight.trace.write_csv(tmp)
            commit(tmp, args.trace)
            report["trace"] = str(args.trace)
        except OSError as exc:
            discard(tmp)
            errors.append(f"--trace {args.trace}: {exc.strerror or exc}")
    if errors:
        report["output_errors"] = errors
    return report, flight


def _cmd(args: argparse.Namespace) -> int:
    try:
        report, _ = fly(args)
    except FlyError as exc:
        print(f"vfc fly: {exc}", file=sys.stderr)
        return EXIT_USAGE
    if args.json:
        print(json.dumps(report))
    else:
        header, _, rest = format_report(report).partition("\n")
        print(f"{header}\nsensors: {report['sensors']} ({PROFILE_NOTES[report['sensors']]})\n{rest}")
        for line in format_failures(report):
            print(line)
        if report.get("trace"):
            print(f"trace written to {args.trace}")
        if report.get("log"):
            print(f"log written to {args.log}")
    for line in report.get("output_errors", []):
        print(f"vfc fly: {line}", file=sys.stderr)
    if "interrupted_at_s" in report:
        print(f"vfc fly: interrupted at t = {report['interrupted_at_s']:.1f} s", file=sys.stderr)
        return EXIT_INTERRUPTED
    if report.get("output_errors"):
        return EXIT_USAGE
    return 0 if all_passed(report) else EXIT_VERDICT


def register(sub) -> None:
    p = sub.add_parser(
        "fly", help="fly a mission headless and print its report",
        description="Fly a QGC .plan or WPL 110 mission with the autopilot and the plant (no network) and "
                    "print a mission report: a verdict per requirement with the measured figure, energy used "
                    "and left, the autopilot's messages. The requirements are the plan's own (its vfc block) "
                    "or --requirements NAME. Exit status 0 when every verdict passes, 1 when one fails, 2 "
                    "when the run cannot start (bad file, refused mission, bad option or output path), 130 "
                    "when interrupted (the report, trace and log hold what was flown).")
    p.add_argument("mission", type=Path, help="mission file (.plan or QGC WPL 110)")
    p.add_argument("--vehicle", default="f450",
                   help="shipped vehicle name or TOML file (default f450; `vfc vehicles` lists them)")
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
    p.add_argument("--trace", type=Path, metavar="FILE.csv",
                   help="write the true state at 50 Hz as CSV (on sensors also est_* columns: the estimate and its "
                        "1-sigma; the newest raw samples imu_*, baro_*, mag_*, rng_*, gnss_*; innov_*, innov_sd_* "
                        "and ratio_* of each innovation fused since the row before)")
    p.add_argument("--log", type=Path, metavar="FILE.mcap",
                   help="write an MCAP flight log (true state, set-points, motors, power, load; Foxglove-readable)")
    p.add_argument("--fail", type=parse_fail_arg, action="append", metavar="UNIT:TYPE[:N]@T[-T2]",
                   help="inject a failure T s into the flight (or @item=N when mission item N is reached), "
                        "cleared at T2 if given; e.g. gps:off@30, motor:off:1@item=3 (repeatable; the pairs "
                        "are MAV_CMD_INJECT_FAILURE's, see docs/failures.md)")
    p.add_argument("--progress", action="store_true", help="show the progress bar even when not on a terminal")
    p.add_argument("--requirements", metavar="NAME",
                   help="judge the flight by this requirement set (default: the plan's vfc block; sets: "
                        "hover, circle, l-flight, payload-setpoint, payload-ellipse)")
    p.add_argument("--force", action="store_true", help="overwrite an existing --trace or --log file")
    p.set_defaults(func=_cmd)
