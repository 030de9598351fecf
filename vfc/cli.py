"""`vfc` command line: one subcommand per job, each with its own --help."""

from __future__ import annotations

import argparse
import json
import sys
import time


def _cmd_sim_check(args: argparse.Namespace) -> int:
    """Run the plant's validation cases and print a verdict per requirement."""
    from sim.check import CASES

    names = args.case or list(CASES)
    unknown = [n for n in names if n not in CASES]
    if unknown:
        print(f"vfc sim-check: --case {unknown[0]!r} is not a case (cases: {', '.join(CASES)})", file=sys.stderr)
        return 2
    results = []
    failed = 0
    for name in names:
        t0 = time.perf_counter()
        verdicts = CASES[name]()
        wall = time.perf_counter() - t0
        for v in verdicts:
            failed += not v.passed
            results.append({"case": name, "name": v.name, "value": v.value, "limit": v.limit,
                            "unit": v.unit, "pass": v.passed, "detail": v.detail})
            if not args.json:
                mark = "PASS" if v.passed else "FAIL"
                unit = f" {v.unit}" if v.unit else ""
                detail = f"  ({v.detail})" if v.detail else ""
                print(f"{mark}  {v.name}: {v.value:.3e}{unit} (limit {v.limit:g}){detail}")
        if not args.json:
            print(f"      [{name}: {wall:.2f} s]")
    if args.json:
        print(json.dumps({"cases": results, "failed": failed}))
    else:
        print(f"{len(results) - failed} passed, {failed} failed")
    return 1 if failed else 0


def _cmd_params(args: argparse.Namespace) -> int:
    """List the autopilot's parameters offline (PX4 names): type, default, range, unit and meaning."""
    from .params import ParamRegistry

    defs = ParamRegistry().defs()
    wanted = [p.upper() for p in args.prefix or []]
    rows = [d for d in defs if not wanted or any(d.name.startswith(w) for w in wanted)]
    if not rows:
        print(f"vfc params: no parameter starts with {', '.join(wanted)}", file=sys.stderr)
        return 2
    if args.json:
        print(json.dumps([{"name": d.name, "type": d.type, "default": d.default, "min": d.min, "max": d.max,
                           "unit": d.unit, "description": d.description} for d in rows]))
        return 0
    for d in rows:
        if args.names:
            print(d.name)
        else:
            print(f"{d.name:16s} {d.type:6s} default {d.default:<10g} [{d.min:g} .. {d.max:g}] "
                  f"{d.unit:8s} {d.description}")
    return 0


def _cmd_vehicles(args: argparse.Namespace) -> int:
    """List the shipped vehicles (names for --vehicle), with mass, arm length and battery."""
    from sim import load_vehicle
    from sim.vehicle import shipped_vehicles

    for name in shipped_vehicles():
        v = load_vehicle(name)
        load = f", load {v.load.mass:g} kg on {v.load.cable_length:g} m" if v.load else ""
        print(f"{name:10s} {v.mass:g} kg{load}  {v.description}")
    return 0


def build_parser() -> argparse.ArgumentParser:
    from cliutil import Parser

    parser = Parser(
        prog="vfc",
        description="vfc: a virtual PX4-like quadcopter flight controller and its physics.",
    )
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    p = sub.add_parser("sim-check", help="validate the physics against analytic cases and print verdicts",
                       description=_cmd_sim_check.__doc__)
    p.add_argument("--case", action="append", help="run only this case (repeatable)")
    p.add_argument("--json", action="store_true", help="print the verdicts as one JSON object")
    p.set_defaults(func=_cmd_sim_check)
    p = sub.add_parser("params", help="list the autopilot's parameters offline (names for --param)",
                       description=_cmd_params.__doc__)
    p.add_argument("prefix", nargs="*", help="only names starting with these (e.g. MPC_ BAT)")
    p.add_argument("--list", dest="names", action="store_true", help="names only, one per line")
    p.add_argument("--json", action="store_true", help="one JSON array")
    p.set_defaults(func=_cmd_params)
    p = sub.add_parser("vehicles", help="list the shipped vehicles (names for --vehicle)",
                       description=_cmd_vehicles.__doc__)
    p.set_defaults(func=_cmd_vehicles)
    from . import demo, fly, openloop, run

    fly.register(sub)
    run.register(sub)
    openloop.register(sub)
    demo.register(sub)
    from .sweep import cli as sweep_cli

    sweep_cli.register(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    args = None
    try:
        parser = build_parser()  # imports numpy, numba, pymavlink: Ctrl-C may land here
        args = parser.parse_args(argv)
        if not getattr(args, "func", None):
            parser.print_help()
            return 2
        return args.func(args)
    except KeyboardInterrupt:
        name = f" {args.command}" if args is not None and getattr(args, "command", None) else ""
        print(f"vfc{name}: interrupted before anything was written", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
