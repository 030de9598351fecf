"""`ground`: the ground station's command line.

Exit codes (cliutil, docs/cli.md): 0 done, 1 a mission report with a failed verdict, 2 usage error, a
broken file or a bad output path, 3 the vehicle refused (its MAV_RESULT / MAV_MISSION_* code is printed),
4 no answer in time, 5 the connection could not be opened, 130 interrupted.
"""

from __future__ import annotations

import argparse
import json
import math
import re
import struct
import sys
import time
from pathlib import Path

from cliutil import EXIT_INTERRUPTED, EXIT_LINK, EXIT_USAGE, EXIT_VERDICT, Parser
from cliutil.paths import OutputError, atomic_write, check_output

from . import missionfile as mf, plancheck
from .follow import Follower
from .station import GroundError, LinkTimeout, Station, VehicleRefused, mav
from .verdicts import all_passed, evaluate, format_report

DEFAULT_URL = "udpin:0.0.0.0:14550"
# what `ground fly` needs to judge a mission (vehicle time): positions and attitude at 50 Hz
FLY_RATES_HZ = {"LOCAL_POSITION_NED": 50.0, "ATTITUDE": 50.0, "BATTERY_STATUS": 5.0, "EXTENDED_SYS_STATE": 10.0}


class UsageError(GroundError):
    exit_code = EXIT_USAGE


class LinkError(GroundError):
    exit_code = EXIT_LINK


_URL = re.compile(r"^(udpin|udpout|udp|udpbcast|tcp|tcpin):([^:]*):(\d+)$")
FLOAT32_MAX = 3.4028234663852886e38


def check_url(url: str) -> None:
    """A pymavlink URL this station can open, checked before any socket: pymavlink takes anything else for
    a serial device (and then needs pyserial)."""
    m = _URL.match(url)
    if m:
        if not 0 <= int(m.group(3)) <= 65535:
            raise UsageError(f"--url {url}: port {m.group(3)} is outside 0-65535")
        if not m.group(2):
            raise UsageError(f"--url {url}: no host (e.g. udpin:0.0.0.0:14550)")
        return
    if url.startswith("/dev/") or url.upper().startswith("COM"):
        try:
            import serial  # noqa: F401
        except ImportError:
            raise UsageError(f"--url {url}: serial ports need pyserial (pip install pyserial)") from None
        return
    raise UsageError(f"--url {url}: expected udpin:HOST:PORT, udpout:HOST:PORT, tcp:HOST:PORT or a serial device")


def _signing_key(args) -> bytes | None:
    if not getattr(args, "signing_key", None):
        return None
    from vfc.link.connection import load_signing_key

    try:
        return load_signing_key(args.signing_key)
    except (OSError, ValueError) as exc:
        raise UsageError(f"--signing-key {args.signing_key}: {getattr(exc, 'strerror', None) or exc}") from None


_OPEN: list[Station] = []  # the stations this command opened, for the hint on a timeout


def _timeout_hint(args) -> str:
    """What the station did hear, when it timed out: a vehicle that signs (it ignores unsigned commands), or
    vehicles with another system id than --sysid."""
    heard = {sysid: v for st in _OPEN for sysid, v in st.vehicles.items()}
    if args.sysid is not None and heard and args.sysid not in heard:
        return f" (heard vehicle {', '.join(map(str, sorted(heard)))}, not --sysid {args.sysid})"
    if not getattr(args, "signing_key", None) and any(v.signed for v in heard.values()):
        return " (the vehicle signs its messages and ignores unsigned commands: give --signing-key FILE)"
    return ""


def _station(args, on_frame=None) -> Station:
    check_url(args.url)
    key = _signing_key(args)
    try:
        st = Station(args.url, sysid=args.gcs_sysid, on_frame=on_frame, signing_key=key)
        _OPEN.append(st)
        return st
    except GroundError as exc:
        raise LinkError(str(exc)) from None
    except (OSError, OverflowError, ValueError, ImportError) as exc:
        raise LinkError(f"{args.url}: cannot open the connection: {exc}") from None


def _output(path, what: str, force: bool, inputs=()) -> None:
    try:
        check_output(path, what, force=force, inputs=inputs)
    except OutputError as exc:
        raise UsageError(str(exc)) from None


def _load_plan(path: str, requirements: str | None = None) -> mf.Mission:
    """The plan, checked offline; its resolved requirements in plan.judged_by (one line and exit 2 if bad)."""
    try:
        plan = mf.load(path)
        plancheck.check(plan, path)
        plan.judged_by = plancheck.requirements(plan, path, requirements)
    except mf.MissionFileError as exc:
        raise UsageError(str(exc)) from None
    except RecursionError:
        raise UsageError(f"{path}: nested too deeply to be a mission file") from None
    if not plan.items:
        raise UsageError(f"{path}: the mission has no items")
    return plan


class _Recording:
    """The station's frames into an MCAP log (the logs package owns the file format), and/or live to
    Foxglove (`foxglove`: a --foxglove [HOST:]PORT option; path None = live only)."""

    def __init__(self, path: str | None, url: str, plan_file: str | None = None, foxglove: str | None = None):
        from logs.writer import Recorder

        self.path = path
        self.frames = 0
        live = None
        if foxglove:
            from logs.live import open_live

            try:
                live = open_live(foxglove, "vfc ground station")
            except ValueError as exc:
                raise UsageError(str(exc)) from None
            print(f"Foxglove live view: {live.url}", file=sys.stderr, flush=True)
        self.recorder = Recorder(path, side="gcs", link=url, live=live, recording={"url": url, **(
            {"mission": plan_file} if plan_file else {})})
        if plan_file:
            self.recorder.attach_mission(Path(plan_file).read_text(), Path(plan_file).name)

    def frame(self, direction: str, data: bytes, t: float) -> None:
        """Stamped by the recorder's own clock (monotonic; `t`, the station's time.time(), is not used)."""
        self.frames += direction == "rx"
        self.recorder.record_datagram(data, direction)

    def close(self, keep_empty: bool = True) -> None:
        """Close the file; one that never received a frame is removed unless keep_empty (nothing to keep)."""
        self.recorder.close()
        if self.recorder.live is not None:
            self.recorder.live.close()
        if not keep_empty and self.frames == 0 and self.path:
            Path(self.path).unlink(missing_ok=True)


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
    live = _Recording(None, args.url, foxglove=args.foxglove) if args.foxglove else None
    try:
        return _watch(args, live)
    finally:
        if live is not None:
            live.close()


def _watch(args, live) -> int:
    with _station(args, live.frame if live else None) as st:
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
        plan = _load_plan(args.file, getattr(args, "requirements", None))
        try:
            warnings = plancheck.vehicle_check(plan, args.file)
        except mf.MissionFileError as exc:
            raise UsageError(str(exc)) from None
        for it in plan.items:
            n, e, d = mf.local_target(it, plan.home or (0.0, 0.0, 0.0))
            where = "" if math.isnan(n) else f"  {n:8.2f} N {e:8.2f} E {-d:7.2f} m up"
            print(f"{it.seq:3d}  {_cmd_name(it.command):24s} frame {it.frame}  "
                  f"p1..p4 {it.param1:g} {it.param2:g} {it.param3:g} {it.param4:g}{where}")
        req = plan.judged_by
        print(f"requirements: {req['name'] or '-'} ({req['from']})"
              + ("".join(f"\n  {k} {v:g}" for k, v in req["limits"].items())))
        for w in warnings:
            print(w, file=sys.stderr)
        print(f"{args.file}: {len(plan.items)} items, {len(plan.fence)} fence, {len(plan.rally)} rally: ok"
              + " (the vfc vehicle's validation accepts it)")
        return 0
    plan = _load_plan(args.file) if args.action == "upload" else None
    if args.action == "download":
        _output(args.file, "mission download", args.force)
    with _station(args) as st:
        st.wait_vehicle(args.timeout, args.sysid)
        if args.action == "upload":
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
            try:
                text = mf.dumps_plan(plan, args.file) if args.file.endswith(".plan") else mf.dumps_wpl(plan, args.file)
                with atomic_write(args.file, encoding="utf-8") as fh:
                    fh.write(text)
            except (mf.MissionFileError, OSError) as exc:
                raise UsageError(f"{args.file}: cannot write: {getattr(exc, 'strerror', None) or exc}") from None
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
    action = args.command
    if action == "takeoff" and args.altitude is not None and math.isinf(args.altitude):
        raise UsageError(f"altitude {args.altitude} m is not a number of metres")
    if action == "goto":
        if not (math.isfinite(args.lat) and abs(args.lat) <= 90):
            raise UsageError(f"latitude {args.lat:g} is outside -90..90 deg")
        if not (math.isfinite(args.lon) and abs(args.lon) <= 180):
            raise UsageError(f"longitude {args.lon:g} is outside -180..180 deg")
        if not math.isfinite(args.alt):
            raise UsageError(f"altitude {args.alt:g} m is not a finite number")
    with _station(args) as st:
        st.wait_vehicle(args.timeout, args.sysid)
        if action == "arm":
            st.arm(args.force, args.sysid)
        elif action == "disarm":
            st.disarm(args.force, args.sysid)
        elif action == "takeoff":
            alt = None if args.altitude is None or math.isnan(args.altitude) else args.altitude
            st.takeoff(alt, args.sysid)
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


def _param_value(name: str, value: float) -> None:
    if not math.isfinite(value):
        return  # the vehicle answers NaN and inf itself (and names the parameter)
    if abs(value) > FLOAT32_MAX:
        raise UsageError(f"{name}: {value:g} does not fit a MAVLink parameter (float32, at most 3.4e38)")


def _set(st: Station, name: str, value: float, sysid) -> float:
    try:
        return st.param_set(name, value, sysid)
    except (OverflowError, struct.error):
        raise UsageError(f"{name}: {value:g} is out of range for the parameter's type") from None
    except GroundError as exc:
        if type(exc) is GroundError:  # "not an integer": a bad value, not a vehicle's refusal
            raise UsageError(str(exc)) from None
        raise


def _read_params_file(path: str) -> list[tuple[int, str, float]]:
    """(line number, name, value) of every parameter line, all checked before anything is sent."""
    p = Path(path)
    if p.is_dir():
        raise UsageError(f"{path}: is a directory")
    try:
        text = p.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise UsageError(f"{path}: no such file") from None
    except OSError as exc:
        raise UsageError(f"{path}: cannot read: {exc.strerror or exc}") from None
    except UnicodeDecodeError as exc:
        raise UsageError(f"{path}: not a text parameter file ({exc.reason} at byte {exc.start})") from None
    out = []
    for lineno, line in enumerate(text.splitlines(), 1):
        if not line.strip() or line.lstrip().startswith("#"):
            continue
        cols = line.split()
        if len(cols) < 4:
            raise UsageError(f"{path}:{lineno}: expected 'sysid compid name value type'")
        try:
            value = float(cols[3])
        except ValueError:
            raise UsageError(f"{path}:{lineno}: {cols[2]}: {cols[3]!r} is not a number") from None
        try:
            _param_value(cols[2], value)
        except UsageError as exc:
            raise UsageError(f"{path}:{lineno}: {exc}") from None
        out.append((lineno, cols[2], value))
    return out


def cmd_param(args) -> int:
    if args.action == "set":
        _param_value(args.name, args.value)
    if args.action == "save":
        _output(args.file, "param save", args.force)
    lines = _read_params_file(args.file) if args.action == "load" else []
    with _station(args) as st:
        st.wait_vehicle(args.timeout, args.sysid)
        if args.action == "list":
            params = st.param_list(args.sysid)
            for name in sorted(params):
                value, _ = params[name]
                print(f"{name:16s} {value:g}")
        elif args.action == "get":
            try:
                value, _ = st.param_get(args.name, args.sysid)
            except LinkTimeout as exc:
                raise LinkTimeout(f"{exc} (is {args.name} one of its parameters? `ground param list` shows "
                                  f"them)") from None
            print(f"{args.name} {value:g}")
        elif args.action == "set":
            print(f"{args.name} {_set(st, args.name, args.value, args.sysid):g}")
        elif args.action == "save":
            params = st.param_list(args.sysid)
            v = st.vehicle(args.sysid)
            try:
                with atomic_write(args.file) as fh:
                    fh.write("# Onboard parameters for Vehicle %d\n#\n# Vehicle-Id Component-Id Name Value Type\n"
                             % v.sysid)
                    for name in sorted(params):
                        value, ptype = params[name]
                        fh.write(f"{v.sysid}\t{v.compid}\t{name}\t{value:.18g}\t{ptype}\n")
            except OSError as exc:
                raise UsageError(f"{args.file}: cannot write: {exc.strerror or exc}") from None
            print(f"saved {len(params)} parameters to {args.file}")
        elif args.action == "load":
            failed = []
            worst = None
            for lineno, name, value in lines:
                try:
                    _set(st, name, value, args.sysid)
                except GroundError as exc:
                    failed.append(f"line {lineno} {exc}")
                    worst = exc if worst is None or exc.exit_code > worst.exit_code else worst
            if failed:
                raise type(worst)(f"{args.file}: set {len(lines) - len(failed)} of {len(lines)} parameters; "
                                  f"failed: {'; '.join(failed)}")
            print(f"loaded {len(lines)} parameters from {args.file}")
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
    plan = _load_plan(args.file, args.requirements)
    if args.max_time is not None and not (math.isfinite(args.max_time) and args.max_time > 0):
        raise UsageError(f"--max-time: {args.max_time:g} must be > 0")
    if args.log:
        _output(args.log, "--log", args.force, inputs=[args.file])
    st = _station(args)  # before the log file exists: a bad URL leaves nothing behind
    recorder = None
    report = None
    new_log = bool(args.log) and not Path(args.log).exists()
    try:
        with st:
            recorder = _recorder(args.log, args.url, args.file)
            if recorder:
                st.on_frame = recorder.frame
                st.wait_vehicle(args.timeout, args.sysid)
                recorder.recorder.write_parameters(st.param_list(args.sysid))  # the log's parameter snapshot
            report = fly_mission(st, plan, args)
            if recorder:
                recorder.recorder.write_report(report)
    except KeyboardInterrupt:
        report = None
    finally:
        if recorder:
            recorder.close(keep_empty=False)
        elif new_log:  # interrupted while the recorder was opening its file: nothing recorded
            Path(args.log).unlink(missing_ok=True)
    if report is not None:
        print(json.dumps(report) if args.json else format_report(report))
        if args.log:
            print(f"log written to {args.log}")
    if report is None or "interrupted_at_s" in report:
        print(f"ground fly: {_interrupted_line(report)}", file=sys.stderr)
        return EXIT_INTERRUPTED
    return 0 if all_passed(report) else EXIT_VERDICT


def _interrupted_line(report: dict | None) -> str:
    if report is None:
        return "interrupted before the flight started"
    s = report.get("vehicle_at_interrupt", {})
    t = f"interrupted at t = {report['interrupted_at_s']:.1f} s"
    if not s.get("armed"):
        return f"{t}; vehicle {s.get('sysid', '?')} is disarmed in {s.get('mode', '?')}"
    return (f"{t}; vehicle {s['sysid']} is still armed in {s['mode']} at {s['alt_m']:.1f} m "
            f"(`ground rtl` brings it home, `ground land` lands it here)")


def fly_mission(st: Station, plan: mf.Mission, args) -> dict:
    """Upload, arm, start, follow to the landing and the disarm; the mission report. Ctrl-C during the
    flight returns the report of what was flown, with "interrupted_at_s" and what the vehicle is doing."""
    v = st.wait_vehicle(args.timeout, args.sysid)
    st.listen(0.5)
    pos = v.last("GLOBAL_POSITION_INT")
    airborne = v.landed_state in (2, 3, 4) or (v.landed_state == 0 and pos is not None and pos.relative_alt > 500)
    if v.armed and airborne and not getattr(args, "force", False):
        raise UsageError(f"vehicle {v.sysid} is armed and airborne in {v.mode}; land it first "
                         f"(`ground land`) or give --force to take it over")
    cells = st.param_get("BAT1_N_CELLS", v.sysid)[0]
    capacity = st.param_get("BAT1_CAPACITY", v.sysid)[0]
    energy0 = 3.7 * cells * capacity / 1000.0 * 3600.0  # seed 001's E = V_nominal Q 3600
    st.request_rates(FLY_RATES_HZ, v.sysid)
    follower = Follower(v, energy0)
    unsubscribe = st.subscribe(follower)
    t_wall = time.monotonic()
    interrupted = False
    bar = args.progress or sys.stderr.isatty()
    try:
        st.mission_upload(plan.items, 0, v.sysid)
        st.set_mode("Mission", v.sysid)
        st.arm(False, v.sysid)
        follower.begin()
        st.mission_start(v.sysid)
        total = len(plan.items)
        deadline = time.monotonic() + args.max_time
        shown = 0.0
        armed_seen = False
        while True:
            st.pump(0.1)
            armed_seen = armed_seen or v.armed
            now = time.monotonic()
            if bar and now - shown > 0.2:
                shown = now
                done = max(v.current_seq, 0)
                fill = int(24 * done / total)
                pos = v.last("GLOBAL_POSITION_INT")
                alt = f"alt {pos.relative_alt / 1000.0:6.2f} m  " if pos else ""
                item = plan.items[min(done, total - 1)]
                phase = _cmd_name(item.command)
                sys.stderr.write(f"\r[{'#' * fill}{'-' * (24 - fill)}] item {done}/{total}  {alt}"
                                 f"t = {follower.t:7.1f} s  {v.mode:<8s} {phase:<18s}"
                                 f"{_to_go(v, item, done, follower):>14s}")
            if armed_seen and not v.armed and follower.landed:
                break
            if now > deadline:
                raise LinkTimeout(f"mission not finished within {args.max_time:g} s")
        st.listen(0.3)
    except KeyboardInterrupt:
        interrupted = True
        _default_rates(st, v.sysid)
    finally:
        if bar:
            sys.stderr.write("\n")
        unsubscribe()
    name = f"sysid {v.sysid}"
    home = v.home or (math.nan, math.nan, math.nan)
    if not interrupted:
        home = st.home(v.sysid)
    record = follower.record(name, home, v.armed)
    report = evaluate(record, args.file, plan.items, time.monotonic() - t_wall, getattr(plan, "judged_by", None))
    if interrupted:
        pos = v.last("GLOBAL_POSITION_INT")
        report["interrupted_at_s"] = round(follower.t, 3)
        report["vehicle_at_interrupt"] = {"sysid": v.sysid, "armed": v.armed, "mode": v.mode,
                                          "alt_m": pos.relative_alt / 1000.0 if pos else math.nan}
    return report


def _to_go(v, item: mf.MissionItem, seq: int, follower: Follower) -> str:
    """Time left in the current phase, from telemetry: a timed hold, or a descent (altitude over sink rate)."""
    left = math.nan
    if item.command == mf.CMD_NAV_LOITER_TIME:
        reached = [e.t for e in follower.events if e.kind == "item_reached" and e.seq == seq]
        if reached:
            left = item.param1 - (follower.t - reached[-1])
    elif item.command == mf.CMD_NAV_LAND:
        pos = v.last("LOCAL_POSITION_NED")
        if pos is not None and pos.vz > 1e-3:
            left = -pos.z / pos.vz
    return f"{left:6.1f} s to go" if math.isfinite(left) and left > 0 else ""


def _default_rates(st: Station, sysid: int) -> None:
    """Give the telemetry streams `ground fly` raised back their default rates (interval 0), without waiting
    for the acknowledgements: an interrupted user should not wait for a link."""
    for name in FLY_RATES_HZ:
        msg_id = getattr(mav, f"MAVLINK_MSG_ID_{name}")
        try:
            st.send(st.conn.mav.command_long_encode(sysid, 1, mav.MAV_CMD_SET_MESSAGE_INTERVAL, 0, msg_id, 0,
                                                    0, 0, 0, 0, 0))
        except OSError:
            return


def cmd_log(args) -> int:
    """Record every frame to MCAP until Ctrl-C or --duration."""
    if not args.record_to and not args.foxglove:
        raise UsageError("log needs -o FILE.mcap to record (or --foxglove to serve live), or a subcommand: "
                         "info, plot, export, import")
    if args.duration is not None and not (math.isfinite(args.duration) and args.duration > 0):
        raise UsageError(f"--duration: {args.duration:g} must be > 0 seconds")
    if args.record_to:
        _output(args.record_to, "-o", args.force)
    st = _station(args)
    recorder = _Recording(args.record_to, args.url, foxglove=args.foxglove)
    st.on_frame = recorder.frame
    n = 0
    try:
        with st:
            t0 = time.monotonic()
            end = t0 + args.duration if args.duration else math.inf
            shown = t0
            live = sys.stderr.isatty()
            try:
                while time.monotonic() < end:
                    n += st.pump(0.1)
                    if live and time.monotonic() - shown >= 1.0:
                        shown = time.monotonic()
                        sys.stderr.write(f"\rrecording {args.record_to}: {n} messages, {shown - t0:.0f} s")
            except KeyboardInterrupt:
                pass
            if live:
                sys.stderr.write("\n")
    finally:
        recorder.close()
    print(f"recorded {n} messages" + (f" to {args.record_to}" if args.record_to else ""))
    if n == 0:
        print(f"ground log: no MAVLink message arrived on {args.url} (is the vehicle sending to it?)",
              file=sys.stderr)
        return LinkTimeout.exit_code
    return 0


# ---- the parser ----------------------------------------------------------------------------------
_Parser = Parser


def _number(kind: str):
    """A float option that names itself in the error (argparse would say 'invalid float value')."""
    def parse(text: str) -> float:
        try:
            return float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from None
    parse.__name__ = kind
    return parse


def _positive(kind: str):
    def parse(text: str) -> float:
        value = _number(kind)(text)
        if not (math.isfinite(value) and value > 0):
            raise argparse.ArgumentTypeError(f"{text} must be a positive number")
        return value
    return parse


def _sysid(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a system id 1-255, got {text!r}") from None
    if not 1 <= value <= 255:
        raise argparse.ArgumentTypeError(f"system id {value} is outside 1-255")
    return value


def common_options() -> argparse.ArgumentParser:
    common = _Parser(add_help=False)
    g = common.add_argument_group("connection")
    g.add_argument("--url", default=DEFAULT_URL,
                   help=f"pymavlink connection URL (default {DEFAULT_URL}, where a vehicle sends to QGC)")
    g.add_argument("--sysid", type=_sysid, default=None, help="the vehicle's system id (default: the first seen)")
    g.add_argument("--gcs-sysid", type=_sysid, default=255, help="this station's system id (default 255)")
    g.add_argument("--timeout", type=_positive("--timeout"), default=10.0,
                   help="seconds to wait for the vehicle (default 10)")
    g.add_argument("--signing-key", metavar="FILE",
                   help="MAVLink 2 signing key (32 bytes, 64 hex digits or a passphrase, as `vfc run "
                        "--signing-key`): sign everything sent; a signing vehicle ignores unsigned commands")
    return common


def build_parser() -> argparse.ArgumentParser:
    common = common_options()
    p = _Parser(prog="ground", description="The vfc ground station: missions, commands, "
                "parameters, telemetry and flight logs over MAVLink 2 (works with PX4 too). Exit codes: 0 done, "
                "1 a verdict failed, 2 usage or bad file/path, 3 refused, 4 no answer, 5 cannot open the "
                "connection, 130 interrupted (docs/cli.md).")
    sub = p.add_subparsers(dest="cmd", metavar="COMMAND", parser_class=_Parser)

    def add(name, help_text, description=None, **kw):
        return sub.add_parser(name, parents=[common], help=help_text, description=description or help_text, **kw)

    s = add("status", "one line of the vehicle's state",
            "Wait for the vehicle's heartbeat and print one line: mode, armed, position, altitude, speed, "
            "battery, mission item and messages per second.")
    s.add_argument("--json", action="store_true", help="print the state as one JSON object")
    s.set_defaults(func=cmd_status)
    s = add("watch", "a live table: mode, armed, position, battery, msgs/s",
            "Print every vehicle's status line once a second until Ctrl-C or --duration.")
    s.add_argument("--duration", type=_positive("--duration"), default=0.0, help="stop after this many seconds")
    s.add_argument("--foxglove", metavar="[HOST:]PORT",
                   help="also serve what the station receives live to Foxglove (WebSocket, foxglove.sdk.v1), with "
                        "the channels of a ground log; 127.0.0.1 unless HOST is given; port 0 picks one")
    s.set_defaults(func=cmd_watch)

    m = sub.add_parser("mission", help="upload, download, clear, start or check a mission",
                       description="The MAVLink mission protocol for mission, fence and rally; `check` validates "
                                   "a file offline.")
    msub = m.add_subparsers(dest="action", metavar="ACTION", required=True, parser_class=_Parser)
    for action, text in (("upload", "send a .plan or WPL 110 file's mission, fence and rally to the vehicle"),
                         ("download", "read the vehicle's mission, fence and rally into a file"),
                         ("clear", "clear the vehicle's mission, fence and rally"),
                         ("start", "switch to Mission mode and start the mission"),
                         ("check", "validate a file offline as the vfc vehicle would, and show its items and "
                                   "requirements")):
        s = msub.add_parser(action, parents=[common], help=text, description=text)
        if action in ("upload", "download", "check"):
            s.add_argument("file", help=".plan or WPL 110 file" + (" (written atomically; .plan by extension, "
                                                                   "else WPL)" if action == "download" else ""))
        if action == "download":
            s.add_argument("--force", action="store_true", help="replace an existing file")
        if action == "check":
            s.add_argument("--requirements", metavar="NAME", help="show this requirement set instead of the plan's")
        s.set_defaults(func=cmd_mission, cmd="mission", action=action)

    for name, text, about in (
            ("arm", "arm the motors", "Arm the motors (MAV_CMD_COMPONENT_ARM_DISARM); the vehicle's pre-arm checks "
                                      "name what fails."),
            ("disarm", "disarm the motors", "Disarm the motors; refused in flight unless --force."),
            ("land", "land here", "Land where the vehicle is (MAV_CMD_NAV_LAND) and disarm after touchdown."),
            ("rtl", "return to launch and land", "Return to the launch point and land (MAV_CMD_NAV_RETURN_TO_LAUNCH)."),
            ("hold", "hold position (Hold mode)", "Stop and hold the current position (PX4's Hold mode).")):
        s = add(name, text, about)
        if name in ("arm", "disarm"):
            s.add_argument("--force", action="store_true", help="skip the pre-arm checks / disarm in flight")
        s.set_defaults(func=cmd_action, command=name)
    s = add("takeoff", "take off to ALT m above home (default MIS_TAKEOFF_ALT)",
            "Arm if needed and take off to ALT metres above home (MAV_CMD_NAV_TAKEOFF); the vehicle refuses "
            "altitudes outside its limits.")
    s.add_argument("altitude", nargs="?", type=_number("altitude"), metavar="ALT",
                   help="metres above home (default: the vehicle's MIS_TAKEOFF_ALT)")
    s.set_defaults(func=cmd_action, command="takeoff")
    s = add("mode", "change flight mode (Hold, Mission, Return, Land, ...)",
            "Change the flight mode by its PX4 name: Hold, Position, Altitude, Mission, Takeoff, Land, Return, "
            "Offboard, Orbit.")
    s.add_argument("name", help="PX4 mode name")
    s.set_defaults(func=cmd_action, command="mode")
    s = add("goto", "fly to LAT LON (deg, WGS-84) at ALT m above home and hold",
            "Fly to a point and hold there (MAV_CMD_DO_REPOSITION): latitude and longitude in degrees (WGS-84), "
            "altitude in metres above home.")
    s.add_argument("lat", type=_number("lat"), help="latitude, degrees")
    s.add_argument("lon", type=_number("lon"), help="longitude, degrees")
    s.add_argument("alt", type=_number("alt"), help="altitude, metres above home")
    s.set_defaults(func=cmd_action, command="goto")

    m = sub.add_parser("param", help="list, get, set, save or load parameters",
                       description="The MAVLink parameter protocol (PX4's byte-wise INT32 encoding).")
    psub = m.add_subparsers(dest="action", metavar="ACTION", required=True, parser_class=_Parser)
    for action, text in (("list", "print every parameter"), ("get", "print one parameter"),
                         ("set", "set one parameter and confirm the vehicle's echo"),
                         ("save", "write every parameter to a QGC parameter file (atomically)"),
                         ("load", "check a QGC parameter file whole, then set each parameter; reports any that "
                                  "failed")):
        s = psub.add_parser(action, parents=[common], help=text, description=text)
        if action in ("get", "set"):
            s.add_argument("name", help="parameter name, e.g. MPC_XY_P")
        if action == "set":
            s.add_argument("value", type=_number("value"), help="the new value")
        if action in ("save", "load"):
            s.add_argument("file", help="QGC parameter file")
        if action == "save":
            s.add_argument("--force", action="store_true", help="replace an existing file")
        s.set_defaults(func=cmd_param, cmd="param", action=action)

    s = add("fly", "upload, arm, start, follow to landing; print the report",
            "Upload the mission, arm, start it, follow it with a progress bar to the landing and the disarm, and "
            "print the mission report judged on the telemetry (the plan's declared requirements, or "
            "--requirements). Refuses a vehicle that is already armed and airborne unless --force. Ctrl-C says "
            "what the vehicle is doing and how to bring it home.")
    s.add_argument("file", help="mission file (.plan or QGC WPL 110)")
    s.add_argument("--requirements", metavar="NAME",
                   help="judge the flight by this requirement set (default: the plan's vfc block)")
    s.add_argument("--log", metavar="FILE.mcap", help="record every frame to this MCAP file")
    s.add_argument("--json", action="store_true", help="print the report as one JSON object")
    s.add_argument("--max-time", type=_positive("--max-time"), default=900.0,
                   help="give up after this many wall seconds")
    s.add_argument("--progress", action="store_true", help="show the progress bar even when not on a terminal")
    s.add_argument("--force", action="store_true",
                   help="replace an existing --log file; take over a vehicle that is already flying")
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
    try:
        parser = build_parser()
    except KeyboardInterrupt:
        print("ground: interrupted while starting; nothing was done", file=sys.stderr)
        return EXIT_INTERRUPTED
    args = parser.parse_args(argv)
    if not getattr(args, "func", None):
        parser.print_help()
        return EXIT_USAGE
    _OPEN.clear()  # one command's stations (main may run many times in one process)
    try:
        return args.func(args)
    except GroundError as exc:
        hint = _timeout_hint(args) if isinstance(exc, LinkTimeout) else ""
        print(f"ground {args.cmd}: {exc}{hint}", file=sys.stderr)
        return exc.exit_code
    except KeyboardInterrupt:
        print(f"ground {args.cmd}: interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED


if __name__ == "__main__":
    sys.exit(main())
