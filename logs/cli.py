"""Command-line entry points for logs: `log info|plot|export|import` and `replay`, for the `ground` CLI.

`register(subparsers)` adds the `log` and `replay` subparsers; each sets `func(args) -> exit code`.
A broken or missing file gives one line naming it on stderr and exit code 2.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from cliutil import EXIT_USAGE
from cliutil.paths import OutputError, check_output, check_output_dir, commit, discard, temp_name

from .reader import LogError

EXIT_BAD_INPUT = EXIT_USAGE


def _check_input(path: str) -> None:
    """The input exists and is a readable file, before any output is created."""
    p = Path(path)
    if not p.exists():
        raise LogError(f"{path}: no such file")
    if p.is_dir():
        raise LogError(f"{path}: is a directory")
    try:
        with open(p, "rb"):
            pass
    except OSError as e:
        raise LogError(f"{path}: cannot open: {e.strerror or e}") from None


def _warn_damage(path: str) -> None:
    """One line on stderr when the log is damaged: the tool goes on with the readable chunks."""
    from .reader import LogReader

    with LogReader(path) as r:
        r.verify()
        if r.damage_summary:
            print(f"ground log: {path}: DAMAGED: {r.damage_summary}; using the readable rest", file=sys.stderr)


def _convert(convert, src: str, out: str, force: bool, what: str) -> int:
    """Run convert(src, tmp) into a temporary sibling of out and rename it into place only when complete and
    non-empty: the input is never written, and a failed conversion leaves any existing out byte-identical."""
    _check_input(src)
    check_output(out, "-o", force=force, inputs=[src])
    tmp = temp_name(out)
    try:
        n = convert(src, tmp)
        if n == 0:
            raise LogError(f"{src}: no MAVLink frames to {what}; nothing written")
        commit(tmp, out)
    finally:
        discard(tmp)
    return n


def _info(args: argparse.Namespace) -> int:
    from .info import format_info, log_info
    info = log_info(args.file)
    print(json.dumps(info) if args.json else format_info(info))
    return 0


def _plot(args: argparse.Namespace) -> int:
    from .plots import write_plots
    _check_input(args.file)
    check_output_dir(args.o, "-o")
    _warn_damage(args.file)
    files = write_plots(args.file, args.o)
    if not files:
        raise LogError(f"{args.file}: nothing to plot (no position, attitude or power data in the readable part)")
    for p in files:
        print(p)
    return 0


def _export(args: argparse.Namespace) -> int:
    from .tlog import export_tlog
    src = args.file or args.tlog
    if not src:
        raise LogError("export needs the .mcap log: ground log export FILE.mcap [-o OUT.tlog]")
    out = args.o or str(Path(src).with_suffix(".tlog"))
    directions = ("rx",) if args.rx_only else ("rx", "tx")
    _check_input(src)
    _warn_damage(src)
    n = _convert(lambda a, b: export_tlog(a, b, directions), src, out, args.force, "export")
    print(f"{out}: {n} frames")
    return 0


def _import(args: argparse.Namespace) -> int:
    from .tlog import import_tlog
    out = args.o or str(Path(args.file).with_suffix(".mcap"))
    n = _convert(import_tlog, args.file, out, args.force, "import")
    print(f"{out}: {n} frames")
    return 0


def _replay(args: argparse.Namespace) -> int:
    from .replay import Replay
    _check_input(args.file)
    _warn_damage(args.file)
    rp = Replay(args.file, to=args.to, speed=args.speed, start_s=args.start, until_s=args.until,
                answer=not args.no_answer, vehicle_time=args.vehicle_time)
    print(f"replaying {len(rp.frames)} frames to {rp.target[0]}:{rp.target[1]} at x{args.speed:g}"
          + (" on the vehicle's clock" if args.vehicle_time else "")
          + (" (recovered log)" if rp.recovered else ""), file=sys.stderr)
    try:
        stats = rp.run(linger_s=args.linger)
    except KeyboardInterrupt:
        return 130
    finally:
        rp.close()
    print(json.dumps({"sent": stats.sent, "schedule_error_median_ms": round(stats.median_ms, 3),
                      "schedule_error_p99_ms": round(stats.p99_ms, 3), "answered": stats.answered}))
    return 0


def _guard(func):
    def run(args: argparse.Namespace) -> int:
        try:
            return func(args)
        except BrokenPipeError:
            raise  # the reader of stdout left (`| head`): the entry point ends quietly
        except (LogError, OutputError, ValueError, OSError) as e:
            text = str(e) if not isinstance(e, OSError) or not e.filename else \
                f"{e.filename}: {e.strerror or e}"
            print(f"ground {getattr(args, 'cmd', None) or 'log'}: {text}".splitlines()[0], file=sys.stderr)
            return EXIT_BAD_INPUT
    return run


def register(subparsers: argparse._SubParsersAction, record=None, parents=()) -> None:
    """Add `log` and `replay`. `record(args) -> int`, if given, is the ground station's `log -o FILE.mcap
    [--duration S]` (recording lives in ground/); then the `log` subcommand is optional."""
    log = subparsers.add_parser("log", help="MCAP flight logs: record, info, plots, .tlog export/import",
                                description="Record, inspect, plot and convert MCAP flight logs.",
                                parents=list(parents) if record is not None else [])
    if record is not None:
        log.add_argument("-o", dest="record_to", metavar="FILE.mcap", help="record to this file until Ctrl-C")
        log.add_argument("--duration", type=float, metavar="S", help="stop recording after S seconds")
        log.add_argument("--force", action="store_true", help="replace an existing recording")
        log.add_argument("--foxglove", metavar="[HOST:]PORT",
                         help="also serve the recorded channels live to Foxglove (WebSocket, foxglove.sdk.v1); "
                              "127.0.0.1 unless HOST is given; port 0 picks one")
        log.set_defaults(func=record)
    sub = log.add_subparsers(dest="log_command", metavar="{info,plot,export,import}", required=record is None)
    p = sub.add_parser("info", help="duration, vehicle, message counts and rates, verdicts",
                       description="Print what a log holds: duration, vehicle, messages per type and their "
                                   "rates, whether it was recovered, the mission and its verdicts.")
    p.add_argument("file", help="the .mcap log")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.set_defaults(func=_guard(_info))
    p = sub.add_parser("plot", help="write PNG figures of the flight",
                       description="Write PNG figures (altitude, track, 3D, attitude, velocity, power, energy, "
                                   "landing descent, load swing; on sensors the estimate vs the truth with its "
                                   "1-sigma band, the estimation errors and the innovations) into a directory.")
    p.add_argument("file", help="the .mcap log")
    p.add_argument("-o", metavar="DIR", default="plots", help="output directory (default: plots)")
    p.set_defaults(func=_guard(_plot))
    p = sub.add_parser("export", help="convert to .tlog (QGC, MAVProxy, mavlogdump)",
                       description="Write the log's raw frames as a .tlog. The input is never modified; an "
                                   "existing output is kept unless --force (and never replaced by a failed "
                                   "conversion).")
    p.add_argument("file", nargs="?", help="the .mcap log to export")
    p.add_argument("--tlog", metavar="FILE", help="the .mcap log to export (older spelling of FILE)")
    p.add_argument("-o", metavar="OUT", help="output .tlog (default: FILE with .tlog)")
    p.add_argument("--rx-only", action="store_true", help="only the received frames (default: both directions)")
    p.add_argument("--force", action="store_true", help="replace an existing output file")
    p.set_defaults(func=_guard(_export))
    p = sub.add_parser("import", help="convert a .tlog to MCAP",
                       description="Write a .tlog as an MCAP log with the same layout as a live recording. The "
                                   "input is never modified; an existing output is kept unless --force.")
    p.add_argument("file", help="the .tlog")
    p.add_argument("-o", metavar="OUT", help="output .mcap (default: FILE with .mcap)")
    p.add_argument("--force", action="store_true", help="replace an existing output file")
    p.set_defaults(func=_guard(_import))

    p = subparsers.add_parser("replay", help="send a log's vehicle frames over UDP on the original schedule",
                              description="Replay the vehicle's recorded frames over UDP as if live (absolute "
                                          "monotonic schedule), answering a ground station's handshake "
                                          "(AUTOPILOT_VERSION, parameters, mission) from the recording.")
    p.add_argument("file", help="the .mcap log")
    p.add_argument("--speed", type=float, default=1.0, help="speed factor (default 1; inf = as fast as possible)")
    p.add_argument("--to", default="udpout:127.0.0.1:14550", help="destination (default udpout:127.0.0.1:14550)")
    p.add_argument("--from", dest="start", type=float, metavar="T", help="start T seconds into the log")
    p.add_argument("--until", type=float, metavar="T", help="stop T seconds into the log")
    p.add_argument("--linger", type=float, default=0.0, metavar="S",
                   help="keep answering requests S seconds after the last frame")
    p.add_argument("--no-answer", action="store_true", help="send only; do not answer requests")
    p.add_argument("--vehicle-time", action="store_true",
                   help="pace by the vehicle's clock (log_time) instead of the recorded arrival times: a "
                        "flight recorded at 5x replays at its own pace at --speed 1")
    p.set_defaults(func=_guard(_replay))


def main(argv: list[str] | None = None) -> int:
    """Stand-alone use (`python -m logs.cli ...`) until the lead wires these into `ground`."""
    parser = argparse.ArgumentParser(prog="ground", description="vfc flight logs")
    register(parser.add_subparsers(dest="command", required=True))
    args = parser.parse_args(argv)
    return args.func(args)


if __name__ == "__main__":
    sys.exit(main())
