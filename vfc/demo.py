"""`vfc demo`: the whole product in one command.

Starts `vfc run` (a separate process, as a user runs it), flies seed 001's L
mission with the ground station at a speed factor that keeps it under a
minute, records everything the station sees to `demo.mcap`, writes the plots,
prints the mission report and where everything is, and shuts the autopilot down.
QGroundControl, if running, sees the same flight live on UDP 14550.
"""

from __future__ import annotations

import argparse
import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

MISSION = Path(__file__).resolve().parent.parent / "missions" / "l-flight.plan"


def _free_port() -> int:
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.bind(("127.0.0.1", 0))
    port = s.getsockname()[1]
    s.close()
    return port


def _cmd(args: argparse.Namespace) -> int:
    from ground.cli import _load_plan, _Recording, fly_mission
    from ground.station import GroundError, Station
    from ground.verdicts import format_report
    from logs.plots import write_plots

    out = Path(args.output_dir)
    out.mkdir(parents=True, exist_ok=True)
    log_path = out / "demo.mcap"
    plot_dir = out / "demo-plots"
    port = _free_port()
    cmd = [sys.executable, "-m", "vfc.cli", "run", "--speed", str(args.speed), "--instance", str(args.instance),
           "--gcs", f"127.0.0.1:{port}", "--gcs", "127.0.0.1:14550"] + (
           ["--sensors", args.sensors] if args.sensors else [])
    print(f"starting the autopilot: vfc run --speed {args.speed} (QGroundControl on UDP 14550 sees it live)")
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                            env=dict(os.environ, PYTHONUNBUFFERED="1"))
    plan = _load_plan(str(args.mission))
    url = f"udpin:127.0.0.1:{port}"
    recording = _Recording(str(log_path), url, str(args.mission))
    recorder = recording.recorder

    rc = 0
    try:
        with Station(url, on_frame=recording.frame) as st:
            fly_args = argparse.Namespace(timeout=30.0, sysid=None, max_time=300.0, progress=False,
                                          file=str(args.mission))
            st.wait_vehicle(30.0)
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
        rc = 4
        report = None
    finally:
        recorder.close()
        if proc.poll() is None:
            proc.send_signal(signal.SIGINT)
            try:
                proc.wait(10)
            except subprocess.TimeoutExpired:
                proc.kill()
    if report is None:
        return rc
    print(format_report(report))
    plots = write_plots(log_path, plot_dir)
    print(f"\nflight log:  {log_path}  (open it in Foxglove: File > Open local file)")
    print(f"plots:       {plot_dir}/  ({len(plots)} PNG files: {', '.join(p.name for p in plots[:4])}, ...)")
    print(f"log summary: ground log info {log_path}")
    return 0 if all(v["pass"] for v in report["verdicts"]) else 1


def register(sub) -> None:
    p = sub.add_parser("demo", help="fly the L mission end to end: vfc run + ground station + log + plots",
                       description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--mission", type=Path, default=MISSION, help="mission file (default missions/l-flight.plan)")
    p.add_argument("--speed", type=float, default=5.0, help="speed factor of the autopilot (default 5: ~30 s)")
    p.add_argument("--instance", type=int, default=0, help="vfc run instance (sysid 1+N)")
    from .estimator.onboard import add_sensor_option

    add_sensor_option(p)
    p.add_argument("--output-dir", default=".", help="where demo.mcap and demo-plots/ go (default: here)")
    p.set_defaults(func=_cmd)

