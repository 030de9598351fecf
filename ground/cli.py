"""`ground`: the ground station's command line.

Exit codes: 0 done, 1 a mission report with a failed verdict, 2 usage error or a
broken file, 3 the vehicle refused (its MAV_RESULT / MAV_MISSION_* code is
printed), 4 no answer in time.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from pathlib import Path

from . import missionfile as mf, plancheck
from .follow import Follower
from .station import GroundError, LinkTimeout, Station, VehicleRefused, mav
from .verdicts import evaluate, format_report

DEFAULT_URL = "udpin:0.0.0.0:14550"
# what `ground fly` needs to judge a mission (vehicle time): positions and attitude at 50 Hz
FLY_RATES_HZ = {"LOCAL_POSITION_NED": 50.0, "ATTITUDE": 50.0, "BATTERY_STATUS": 5.0, "EXTENDED_SYS_STATE": 10.0}


class UsageError(GroundError):
    exit_code = 2


def _station(args, on_frame=None) -> Station:
    return Station(args.url, sysid=args.gcs_sysid, on_frame=on_frame)


def _load_plan(path: str) -> mf.Mission:
    try:
        plan = mf.load(path)
        plancheck.check(plan, path)
    except mf.MissionFileError as exc:
        raise UsageError(str(exc)) from None
    if not plan.items:
        raise UsageError(f"{path}: the mission has no items")
    return plan


class _Recording:
    """The station's frames into an MCAP log (the logs package owns the file format)."""

    def __init__(self, path: str, url: str, plan_file: str | None = None):
        from logs.writer import Recorder

        self.recorder = Recorder(path, side="gcs", link=url, recording={"url": url, **(
            {"mission": plan_file} if plan_file else {})})
        if plan_file:
            self.recorder.attach_mission(Path(plan_file).read_text(), Path(plan_file).name)

    def frame(self, direction: str, data: bytes, t: float) -> None:
        self.recorder.record_datagram(data, direction, int(t * 1e9))

    def close(self) -> None:
        self.recorder.close()


def _recorder(path: str | None, url: str, plan_file: str | None = None) -> _Recording | None:
    return _Recording(path, url, plan_file) if path else None


# ---- commands ----------------------------------------------------------------------------------
def cmd_status(args) -> int:
    with _station(args) as st:
        v = st.wait_vehicle(args.timeout, args.sysid)
        st.listen(1.5)
        print(json.dumps(_status(st, v)) if args.json else _status_line(_status(st, v)))
    return 0


def _status(st: Station, v) -> dict:
    pos = v.last("GLOBAL_POSITION_INT")
    bat = v.last("BATTERY_STATUS") or v.last("SYS_STATUS")
    hud = v.last("VFR_HUD")
    return {"sysid": v.sysid, "mode": v.mode, "armed": v.armed,
            "lat": pos.lat * 1e-7 if pos else None, "lon": pos.lon * 1e-7 if pos else None,
            "alt_rel_m": pos.relative_alt / 1000.0 if pos else None,
            "groundspeed_m_s": hud.groundspeed if hud else None,
            "battery_pct": getattr(bat, "battery_remaining", None),
            "mission_seq": v.current_seq, "landed_state": v.landed_state,
            "msgs_per_s": round(v.rate(time.monotonic()), 1)}


def _status_line(s: dict) -> str:
    def f(x, fmt):
        return "-" if x is None else format(x, fmt)
    return (f"vehicle {s['sysid']}  {s['mode']:<9s} {'ARMED' if s['armed'] else 'disarmed':<8s} "
            f"lat {f(s['lat'], '.7f')} lon {f(s['lon'], '.7f')} alt {f(s['alt_rel_m'], '6.2f')} m  "
            f"speed {f(s['groundspeed_m_s'], '5.2f')} m/s  battery {f(s['battery_pct'], 'd')} %  "
            f"item {s['mission_seq']}  {s['msgs_per_s']:.0f} msg/s")


def cmd_watch(args) -> int:
    with _station(args) as st:
        st.wait_vehicle(args.timeout, args.sysid)
        end = time.monotonic() + args.duration if args.duration else math.inf
        try:
            while time.monotonic() < end:
                st.listen(0.2)
                lines = [_status_line(_status(st, v)) for v in st.vehicles.values()]
                sys.stdout.write("\x1b[2J\x1b[H" + "\n".join(lines) + "\n" if sys.stdout.isatty()
                                 else "\n".join(lines) + "\n")
                sys.stdout.flush()
                st.listen(0.8)
        except KeyboardInterrupt:
            pass
    return 0


def cmd_mission(args) -> int:
    if args.action == "check":
        plan = _load_plan(args.file)
        for it in plan.items:
            n, e, d = mf.local_target(it, plan.home or (0.0, 0.0, 0.0))
            where = "" if math.isnan(n) else f"  {n:8.2f} N {e:8.2f} E {-d:7.2f} m up"
            print(f"{it.seq:3d}  {_cmd_name(it.command):24s} frame {it.frame}  "
                  f"p1..p4 {it.param1:g} {it.param2:g} {it.param3:g} {it.param4:g}{where}")
        print(f"{args.file}: {len(plan.items)} items, {len(plan.fence)} fence, {len(plan.rally)} rally: ok")
        return 0
    with _station(args) as st:
        st.wait_vehicle(args.timeout, args.sysid)
        if args.action == "upload":
            plan = _load_plan(args.file)
            st.mission_upload(plan.items, 0, args.sysid)
            if plan.fence:
                st.mission_upload(plan.fence, 1, args.sysid)
            if plan.rally:
                st.mission_upload(plan.rally, 2, args.sysid)
            print(f"uploaded {len(plan.items)} items ({len(plan.fence)} fence, {len(plan.rally)} rally)")
        elif args.action == "download":
            items = st.mission_download(0, args.sysid)
            fence = st.mission_download(1, args.sysid)
            rally = st.mission_download(2, args.sysid)
            home = st.home(args.sysid)
            plan = mf.Mission(items=items, home=home, fence=fence, rally=rally)
            if args.file.endswith(".plan"):
                mf.save_plan(plan, args.file)
            else:
                mf.save_wpl(plan, args.file)
            print(f"downloaded {len(items)} items to {args.file}")
        elif args.action == "clear":
            for t in (0, 1, 2):
                st.mission_clear(t, args.sysid)
            print("mission, fence and rally cleared")
        elif args.action == "start":
            st.set_mode("Mission", args.sysid)
            st.mission_start(args.sysid)
            print("mission started")
    return 0


def _cmd_name(cmd: int) -> str:
    entry = mav.enums["MAV_CMD"].get(cmd)
    return entry.name.replace("MAV_CMD_", "") if entry else str(cmd)


def cmd_action(args) -> int:
    with _station(args) as st:
        st.wait_vehicle(args.timeout, args.sysid)
        action = args.command
        if action == "arm":
            st.arm(args.force, args.sysid)
        elif action == "disarm":
            st.disarm(args.force, args.sysid)
        elif action == "takeoff":
            st.takeoff(args.altitude, args.sysid)
        elif action == "land":
            st.land(args.sysid)
        elif action == "rtl":
            st.rtl(args.sysid)
        elif action == "hold":
            st.hold(args.sysid)
        elif action == "mode":
            try:
                st.set_mode(args.name, args.sysid)
            except ValueError as exc:
                raise UsageError(str(exc)) from None
        elif action == "goto":
            st.goto(args.lat, args.lon, args.alt, args.sysid)
        print(f"{action}: accepted")
    return 0


def cmd_param(args) -> int:
    with _station(args) as st:
        st.wait_vehicle(args.timeout, args.sysid)
        if args.action == "list":
            params = st.param_list(args.sysid)
            for name in sorted(params):
                value, _ = params[name]
                print(f"{name:16s} {value:g}")
        elif args.action == "get":
            value, _ = st.param_get(args.name, args.sysid)
            print(f"{args.name} {value:g}")
        elif args.action == "set":
            print(f"{args.name} {st.param_set(args.name, args.value, args.sysid):g}")
        elif args.action == "save":
            params = st.param_list(args.sysid)
            v = st.vehicle(args.sysid)
            with open(args.file, "w") as fh:
                fh.write("# Onboard parameters for Vehicle %d\n#\n# Vehicle-Id Component-Id Name Value Type\n" % v.sysid)
                for name in sorted(params):
                    value, ptype = params[name]
                    fh.write(f"{v.sysid}\t{v.compid}\t{name}\t{value:.18g}\t{ptype}\n")
            print(f"saved {len(params)} parameters to {args.file}")
        elif args.action == "load":
            n = 0
            for lineno, line in enumerate(Path(args.file).read_text().splitlines(), 1):
                if not line.strip() or line.startswith("#"):
                    continue
                cols = line.split()
                if len(cols) < 4:
                    raise UsageError(f"{args.file}:{lineno}: expected 'sysid compid name value type'")
                try:
                    value = float(cols[3])
                except ValueError:
                    raise UsageError(f"{args.file}:{lineno}: {cols[3]!r} is not a number") from None
                st.param_set(cols[2], value, args.sysid)
                n += 1
            print(f"loaded {n} parameters from {args.file}")
    return 0


def _failure_enum(kind: str, text: str) -> int:
    """A FAILURE_UNIT / FAILURE_TYPE by number or by name: gps, sensor_gps, FAILURE_UNIT_SENSOR_GPS, motor, off."""
    names = {}
    for value, entry in mav.enums[kind].items():
        if entry.name.endswith("ENUM_END"):
            continue
        full = entry.name[len(kind) + 1:].lower()
        names.update({full: value, full.split("_", 1)[-1]: value, entry.name.lower(): value})
    key = text.strip().lower()
    if key.isdigit():
        return int(key)
    if key not in names:
        raise UsageError(f"unknown {kind.lower().replace('_', ' ')} {text!r} (choose from "
                         f"{', '.join(sorted(k for k in names if not k.startswith('failure_')))} or a number)")
    return names[key]


def cmd_failure(args) -> int:
    unit, ftype = _failure_enum("FAILURE_UNIT", args.unit), _failure_enum("FAILURE_TYPE", args.type)
    what = f"{args.unit} {args.type}" + (f" (instance {args.instance})" if args.instance else "")
    with _station(args) as st:
        st.wait_vehicle(args.timeout, args.sysid)
        if args.enable:
            st.param_set("SYS_FAILURE_EN", 1, args.sysid)
        try:
            st.command(mav.MAV_CMD_INJECT_FAILURE, (unit, ftype, args.instance), args.sysid)
        except VehicleRefused as exc:
            raise VehicleRefused(f"{what}: refused ({exc})") from None
        print(f"{what}: accepted, the vehicle applies it")
    return 0


def cmd_fly(args) -> int:
    plan = _load_plan(args.file)
    recorder = _recorder(args.log, args.url, args.file)
    try:
        with _station(args, recorder.frame if recorder else None) as st:
            if recorder:
                st.wait_vehicle(args.timeout, args.sysid)
                recorder.recorder.write_parameters(st.param_list(args.sysid))  # the log's parameter snapshot
            report = fly_mission(st, plan, args)
            if recorder:
                recorder.recorder.write_report(report)
    finally:
        if recorder:
            recorder.close()
    print(json.dumps(report) if args.json else format_report(report))
    if args.log:
        print(f"log written to {args.log}")
    return 0 if all(v["pass"] for v in report["verdicts"]) else 1


def fly_mission(st: Station, plan: mf.Mission, args) -> dict:
    """Upload, arm, start, follow to the landing and the disarm; the mission report."""
    v = st.wait_vehicle(args.timeout, args.sysid)
    st.listen(0.5)
    cells = st.param_get("BAT1_N_CELLS", v.sysid)[0]
    capacity = st.param_get("BAT1_CAPACITY", v.sysid)[0]
    energy0 = 3.7 * cells * capacity / 1000.0 * 3600.0  # seed 001's E = V_nominal Q 3600
    st.request_rates(FLY_RATES_HZ, v.sysid)
    follower = Follower(v, energy0)
    unsubscribe = st.subscribe(follower)
    t_wall = time.monotonic()
    st.mission_upload(plan.items, 0, v.sysid)
    st.set_mode("Mission", v.sysid)
    st.arm(False, v.sysid)
    st.mission_start(v.sysid)
    total = len(plan.items)
    deadline = time.monotonic() + args.max_time
    shown = 0.0
    armed_seen = False
    while True:
        st.pump(0.1)
        armed_seen = armed_seen or v.armed
        now = time.monotonic()
        if args.progress or sys.stderr.isatty():
            if now - shown > 0.2:
                shown = now
                done = max(v.current_seq, 0)
                fill = int(24 * done / total)
                sys.stderr.write(f"\r[{'#' * fill}{'-' * (24 - fill)}] item {done}/{total}  "
                                 f"t = {follower.t:7.1f} s  {v.mode:<8s}")
        if armed_seen and not v.armed and follower.landed:
            break
        if now > deadline:
            raise LinkTimeout(f"mission not finished within {args.max_time:g} s")
    if args.progress or sys.stderr.isatty():
        sys.stderr.write("\n")
    st.listen(0.3)
    unsubscribe()
    name = f"sysid {v.sysid}"
    record = follower.record(name, st.home(v.sysid), v.armed)
    return evaluate(record, args.file, plan.items, time.monotonic() - t_wall)


def cmd_log(args) -> int:
    """Record every frame to MCAP until Ctrl-C or --duration."""
    if not args.record_to:
        raise UsageError("log needs -o FILE.mcap to record, or a subcommand: info, plot, export, import")
    recorder = _recorder(args.record_to, args.url)
    n = 0
    try:
        with _station(args, recorder.frame) as st:
            end = time.monotonic() + args.duration if args.duration else math.inf
            try:
                while time.monotonic() < end:
                    n += st.pump(0.1)
            except KeyboardInterrupt:
                pass
    finally:
        recorder.close()
    print(f"recorded {n} messages to {args.record_to}")
    return 0


# ---- the parser ----------------------------------------------------------------------------------
def build_parser() -> argparse.ArgumentParser:
    common = argparse.ArgumentParser(add_help=False)
    common.add_argument("--url", default=DEFAULT_URL,
                        help=f"pymavlink connection URL (default {DEFAULT_URL}, where a vehicle sends to QGC)")
    common.add_argument("--sysid", type=int, default=None, help="the vehicle's system id (default: the first seen)")
    common.add_argument("--gcs-sysid", type=int, default=255, help="this station's system id (default 255)")
    common.add_argument("--timeout", type=float, default=10.0, help="seconds to wait for the vehicle (default 10)")
    p = argparse.ArgumentParser(prog="ground", description="The vfc ground station: missions, commands, "
                                "parameters, telemetry and flight logs over MAVLink 2 (works with PX4 too).")
    sub = p.add_subparsers(dest="cmd", metavar="COMMAND")
    s = sub.add_parser("status", parents=[common], help="one line of the vehicle's state")
    s.add_argument("--json", action="store_true")
    s.set_defaults(func=cmd_status)
    s = sub.add_parser("watch", parents=[common], help="a live table: mode, armed, position, battery, msgs/s")
    s.add_argument("--duration", type=float, default=0.0, help="stop after this many seconds")
    s.set_defaults(func=cmd_watch)
    s = sub.add_parser("mission", parents=[common], help="upload, download, clear, start or check a mission")
    s.add_argument("action", choices=["upload", "download", "clear", "start", "check"])
    s.add_argument("file", nargs="?", help=".plan or WPL 110 file (upload, download, check)")
    s.set_defaults(func=cmd_mission)
    for name, text in (("arm", "arm the motors"), ("disarm", "disarm the motors"), ("land", "land here"),
                       ("rtl", "return to launch"), ("hold", "hold position")):
        s = sub.add_parser(name, parents=[common], help=text)
        if name in ("arm", "disarm"):
            s.add_argument("--force", action="store_true", help="skip the pre-arm checks / disarm in flight")
        s.set_defaults(func=cmd_action, command=name)
    s = sub.add_parser("takeoff", parents=[common], help="take off to ALT m above home (default MIS_TAKEOFF_ALT)")
    s.add_argument("altitude", nargs="?", type=float)
    s.set_defaults(func=cmd_action, command="takeoff")
    s = sub.add_parser("mode", parents=[common], help="change flight mode (Hold, Mission, Return, Land, ...)")
    s.add_argument("name")
    s.set_defaults(func=cmd_action, command="mode")
    s = sub.add_parser("goto", parents=[common], help="fly to LAT LON (deg) at ALT m above home and hold")
    s.add_argument("lat", type=float)
    s.add_argument("lon", type=float)
    s.add_argument("alt", type=float)
    s.set_defaults(func=cmd_action, command="goto")
    s = sub.add_parser("param", parents=[common], help="list, get, set, save or load parameters")
    s.add_argument("action", choices=["list", "get", "set", "save", "load"])
    s.add_argument("name", nargs="?", help="parameter name (get, set) or file (save, load)")
    s.add_argument("value", nargs="?", type=float, help="value (set)")
    s.set_defaults(func=cmd_param)
    s = sub.add_parser("fly", parents=[common], help="upload, arm, start, follow to landing; print the report")
    s.add_argument("file")
    s.add_argument("--log", metavar="FILE.mcap", help="record every frame to this MCAP file")
    s.add_argument("--json", action="store_true", help="print the report as one JSON object")
    s.add_argument("--max-time", type=float, default=900.0, help="give up after this many wall seconds")
    s.add_argument("--progress", action="store_true", help="show the progress bar even when not on a terminal")
    s.set_defaults(func=cmd_fly)
    s = sub.add_parser("failure", parents=[common], help="inject a failure (MAV_CMD_INJECT_FAILURE): UNIT TYPE",
                       description="Ask the vehicle to fail a unit (gyro, accel, mag, baro, gps, distance_sensor, "
                                   "battery, motor, ... or a FAILURE_UNIT number) in a way (ok, off, stuck, wrong, "
                                   "... or a FAILURE_TYPE number); 'ok' restores it. Prints the vehicle's answer; "
                                   "exit 3 when it refuses (DENIED: SYS_FAILURE_EN is 0, use --enable; "
                                   "UNSUPPORTED: it cannot apply that pair).")
    s.add_argument("unit", help="FAILURE_UNIT name or number (gps, motor, ...)")
    s.add_argument("type", help="FAILURE_TYPE name or number (ok, off, stuck, wrong, ...)")
    s.add_argument("--instance", type=int, default=0, help="instance, 1-based (default 0: all)")
    s.add_argument("--enable", action="store_true", help="set SYS_FAILURE_EN to 1 first")
    s.set_defaults(func=cmd_failure)
    from logs.cli import register as register_logs

    register_logs(sub, record=cmd_log, parents=[common])
    return p


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if not getattr(args, "func", None):
        parser.print_help()
        return 2
    if args.cmd == "mission" and args.action in ("upload", "download", "check") and not args.file:
        parser.error(f"mission {args.action} needs a FILE")
    if args.cmd == "param":
        if args.action in ("get", "set", "save", "load") and not args.name:
            parser.error(f"param {args.action} needs a NAME or FILE")
        if args.action == "set" and args.value is None:
            parser.error("param set needs a VALUE")
        if args.action in ("save", "load"):
            args.file = args.name
    try:
        return args.func(args)
    except GroundError as exc:
        print(f"ground {args.cmd}: {exc}", file=sys.stderr)
        return exc.exit_code
    except KeyboardInterrupt:
        return 130


if __name__ == "__main__":
    sys.exit(main())
