"""`vfc demo`: the whole product in one command.

Starts `vfc run` (a separate process, as a user runs it), flies seed 001's L
mission with the ground station at a speed factor that keeps it under a
minute, records everything the station sees to `demo.mcap`, writes the plots,
prints the mission report and where everything is, and shuts the autopilot down.
QGroundControl, if running, sees the same flight live on UDP 14550.

It flies on ideal sensors unless --sensors says otherwise (every other command
flies `default`): seed 001's requirements are centimetres and assume perfect
state knowledge, which a consumer Pixhawk's GNSS (0.5 m of wander) does not give.
"""

from __future__ import annotations

import argparse
import math
import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

MISSION = Path(__file__).resolve().parent.parent / "missions" / "l-flight.plan"
SENSORS = "ideal"  # seed 001's L verdicts are centimetres: on `default` GNSS half of them fail
IDEAL_WHY = ("seed 001's requirements assume perfect state knowledge; --sensors default flies a consumer "
             "Pixhawk's sensors")  # why the demo flies `ideal`; other profiles say what vfc fly's report says


def _free_port() -> int:
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.bind(("127.0.0.1", 0))
    port = s.getsockname()[1]
    s.close()
    return port


def _child_output(proc: subprocess.Popen) -> str:
    """The last line the child `vfc run` printed (its own one-line reason when it could not start)."""
    try:
        out = proc.communicate(timeout=2)[0] or ""
    except subprocess.TimeoutExpired:
        return ""
    lines = [line for line in out.splitlines() if line.strip()]
    return lines[-1] if lines else ""


def _wait_vehicle(st, proc: subprocess.Popen, timeout: float):
    """The vehicle's heartbeat, or GroundError with the child's own error if it exited first."""
    from ground.station import GroundError, LinkTimeout

    end = time.monotonic() + timeout
    while True:
        try:
            return st.wait_vehicle(0.5)
        except LinkTimeout:
            if proc.poll() is not None:
                reason = _child_output(proc) or f"exit status {proc.returncode}"
                err = GroundError(f"the autopilot (vfc run) stopped: {reason}")
                err.exit_code = 2
                raise err from None
            if time.monotonic() > end:
                raise


def _cmd(args: argparse.Namespace) -> int:
    from cliutil import EXIT_INTERRUPTED, EXIT_USAGE, EXIT_VERDICT
    from cliutil.paths import OutputError, check_output, check_output_dir, free_name
    from ground.cli import _load_plan, _Recording, fly_mission
    from ground.station import GroundError, Station
    from ground.verdicts import all_passed, format_report
    from logs.plots import write_plots

    def fail(text: str) -> int:
        print(f"vfc demo: {text}", file=sys.stderr)
        return EXIT_USAGE

    if not 0 <= args.instance <= 249:
        return fail(f"--instance {args.instance} must be 0-249")
    try:
        plan = _load_plan(str(args.mission), args.requirements)
        out = check_output_dir(args.output_dir, "--output-dir")
        out.mkdir(parents=True, exist_ok=True)
        log_path = out / "demo.mcap"
        if log_path.exists() and not args.force:
            log_path = free_name(log_path)
            print(f"{out / 'demo.mcap'} exists: recording to {log_path} (--force replaces it)")
        check_output(log_path, "--output-dir", force=True)
    except GroundError as exc:
        return fail(str(exc))
    except OutputError as exc:
        return fail(str(exc))
    plot_dir = out / "demo-plots"
    port = _free_port()
    speed = "max" if math.isinf(args.speed) else f"{args.speed:g}"
    cmd = [sys.executable, "-m", "vfc.cli", "run", "--speed", speed, "--instance", str(args.instance),
           "--gcs", f"127.0.0.1:{port}", "--gcs", "127.0.0.1:14550", "--sensors", args.sensors]
    print(f"starting the autopilot: vfc run --speed {speed} --sensors {args.sensors} "
          f"(QGroundControl on UDP 14550 sees it live)")
    from .fly import PROFILE_NOTES

    print(f"sensors: {args.sensors} ({IDEAL_WHY if args.sensors == 'ideal' else PROFILE_NOTES[args.sensors]})")
    url = f"udpin:127.0.0.1:{port}"
    rc = 0
    report = None
    proc = None
    recording = None
    try:
        proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                                env=dict(os.environ, PYTHONUNBUFFERED="1"))
        with Station(url) as st:
            fly_args = argparse.Namespace(timeout=30.0, sysid=None, max_time=300.0, progress=args.progress,
                                          file=str(args.mission), force=False)
            _wait_vehicle(st, proc, 30.0)
            recording = _Recording(str(log_path), url, str(args.mission))  # only once there is a vehicle
            recorder = recording.recorder
            st.on_frame = recording.frame
            try:
                recorder.write_parameters(st.param_list())
            except GroundError:
                pass
            print(f"flying {args.mission} ...")
            deadline = time.monotonic() + 60.0
            while True:  # on sensors the vehicle refuses to arm ("Preflight Fail: ...") until its EKF is ready
                try:
                    report = fly_mission(st, plan, fly_args)
                    break
                except GroundError as exc:
                    if "Preflight Fail" not in str(exc) or time.monotonic() > deadline:
                        raise
                    time.sleep(0.5)
            recorder.write_report(report)
    except GroundError as exc:
        print(f"vfc demo: {exc}", file=sys.stderr)
        rc = exc.exit_code
    except KeyboardInterrupt:
        rc = EXIT_INTERRUPTED
    finally:
        if recording is not None:
            recording.close()
        if proc is not None and proc.poll() is None:
            proc.send_signal(signal.SIGINT)
            try:
                proc.wait(10)
            except subprocess.TimeoutExpired:
                proc.kill()
    if report is None:
        if rc == EXIT_INTERRUPTED:
            print("vfc demo: interrupted before the flight started"
                  + (f"; log closed: {log_path}" if recording is not None else ""), file=sys.stderr)
        return rc
    print(format_report(report))
    if "interrupted_at_s" in report:
        print(f"vfc demo: interrupted at t = {report['interrupted_at_s']:.1f} s; log closed: {log_path}",
              file=sys.stderr)
        return EXIT_INTERRUPTED
    plots = write_plots(log_path, plot_dir)
    print(f"\nflight log:  {log_path}  (open it in Foxglove: File > Open local file)")
    print(f"plots:       {plot_dir}/  ({len(plots)} PNG files: {', '.join(p.name for p in plots[:4])}, ...)")
    print(f"log summary: ground log info {log_path}")
    return 0 if all_passed(report) else EXIT_VERDICT


def register(sub) -> None:
    from .fly import parse_speed

    p = sub.add_parser("demo", help="fly the L mission end to end: vfc run + ground station + log + plots",
                       description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--mission", type=Path, default=MISSION, help="mission file (default missions/l-flight.plan)")
    p.add_argument("--requirements", metavar="NAME", help="judge by this requirement set (default: the plan's)")
    p.add_argument("--speed", type=parse_speed, default=5.0, metavar="X|max",
                   help="speed factor of the autopilot (default 5: ~30 s)")
    p.add_argument("--instance", type=int, default=0, help="vfc run instance (sysid 1+N, 0-249)")
    from .estimator.onboard import add_sensor_option

    add_sensor_option(p, SENSORS, ", as seed 001's requirements assume perfect state knowledge; every other "
                                  "command flies default")
    p.add_argument("--output-dir", default=".", help="where demo.mcap and demo-plots/ go (default: here)")
    p.add_argument("--force", action="store_true", help="replace an existing demo.mcap (default: a free name)")
    p.add_argument("--progress", action="store_true", help="show the progress bar even when not on a terminal")
    p.set_defaults(func=_cmd)
