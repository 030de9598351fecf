"""Mission reports: a verdict per requirement, measured from a flight record.

Requirements come from the seeds: seed 001's three missions (ER3) and seed 000's
slung-load scenarios; every mission also gets the generic ones (no crash,
mission completed, landed and disarmed, energy left). A FlightRecord is what
was measured: the autopilot's own 50 Hz true-state trace for `vfc fly`, or the
telemetry a ground station received for `ground fly`; the same evaluators judge
both, and no figure is taken from a set-point.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from . import missionfile as mf

NAV_WAYPOINT, NAV_LOITER_TIME, NAV_LOITER_TURNS = mf.CMD_NAV_WAYPOINT, mf.CMD_NAV_LOITER_TIME, mf.CMD_NAV_LOITER_TURNS
NAV_LAND, NAV_RETURN_TO_LAUNCH, DO_ORBIT = mf.CMD_NAV_LAND, mf.CMD_NAV_RETURN_TO_LAUNCH, mf.CMD_DO_ORBIT
DO_CHANGE_SPEED = mf.CMD_DO_CHANGE_SPEED

@dataclass(frozen=True)
class Verdict:
    name: str
    value: float
    limit: float
    unit: str
    passed: bool
    detail: str = ""

    @staticmethod
    def at_most(name: str, value: float, limit: float, unit: str = "", detail: str = "") -> "Verdict":
        return Verdict(name, float(value), limit, unit, bool(value <= limit), detail)


@dataclass
class Event:
    t: float
    kind: str  # "status", "item_reached", "mission_current", "mission_done", "landed", "takeoff"
    seq: int = -1
    text: str = ""


@dataclass
class FlightRecord:
    """What a flight measured. trace: columns t, x, y, z (NED m), vx, vy, vz, yaw, power_w, energy_j,
    landed, and optionally sp_x, sp_y, sp_z (set-point) and load_x, load_y, load_z."""

    vehicle: str
    home: tuple[float, float, float]
    trace: dict
    events: list
    sim_time_s: float
    touchdown_speed: float = math.nan
    crashed: bool = False
    crash_reason: str = ""
    armed_at_end: bool = False
    has_battery: bool = True
    energy_left_j: float = 0.0


MOVING_M_S = 0.01  # a leg lasts while the vehicle moves at >= 1 cm/s
SEED_ENERGY_LEFT_J = 50e3  # seed 001: "more than 50 kJ" after the 2-minute hover


def _target(item, home):
    n, e, d = mf.local_target(item, home)
    return _T(n, e, d)


@dataclass(frozen=True)
class _T:
    north: float
    east: float
    down: float


def _first(events, kind: str, seq: int | None = None, after: float = -math.inf) -> float | None:
    for e in events:
        if e.kind == kind and (seq is None or e.seq == seq) and e.t >= after:
            return e.t
    return None


def _window(t: np.ndarray, a: float, b: float) -> np.ndarray:
    return (t >= a) & (t <= b)


def _wrap(a):
    return (a + math.pi) % (2 * math.pi) - math.pi


def generic(rec: FlightRecord, tr: dict, items, events) -> list[Verdict]:
    out = [Verdict("no crash", 1.0 if rec.crashed else 0.0, 0.0, "", not rec.crashed, rec.crash_reason)]
    done = _first(events, "mission_done") is not None
    out.append(Verdict("mission completed", 1.0 if done else 0.0, 1.0, "", done))
    if items and items[-1].command == NAV_LAND:
        ok = (not rec.armed_at_end) and bool(tr["landed"][-1]) if len(tr["t"]) else False
        out.append(Verdict("landed and disarmed itself", 1.0 if ok else 0.0, 1.0, "", ok))
    if rec.has_battery:
        left = rec.energy_left_j
        out.append(Verdict("energy left", left, 0.0, "J", left > 0.0))
    return out


def hover(rec: FlightRecord, tr: dict, items, events) -> list[Verdict]:
    """Seed 001 mission 1: hover 1 m above ground for 2 minutes."""
    seq = next(i for i, it in enumerate(items) if it.command == NAV_LOITER_TIME)
    t0 = _first(events, "item_reached", seq)
    t1 = _first(events, "mission_current", seq + 1, after=t0 or 0.0)
    if t0 is None or t1 is None:
        return [Verdict("hover window found", 0.0, 1.0, "", False)]
    t = tr["t"]
    settle = 5.0
    w = _window(t, t0 + settle, t1)
    target = _target(items[seq], rec.home)
    alt_err = float(np.max(np.abs(-tr["z"][w] - (-target.down))))
    drift = float(np.max(np.hypot(tr["x"][w] - target.north, tr["y"][w] - target.east)))
    out = [
        Verdict.at_most("hover: altitude error after the climb settles", alt_err, 0.01, "m",
                        f"from {settle:g} s after reaching the hover point"),
        Verdict.at_most("hover: horizontal drift", drift, 0.01, "m"),
        Verdict("hover: duration", t1 - t0, items[seq].param1, "s", t1 - t0 >= items[seq].param1 - 1e-6),
    ]
    out += energy_checks(rec, tr)
    return out


def energy_checks(rec: FlightRecord, tr: dict) -> list[Verdict]:
    """Energy left above the seed's 50 kJ, and equal to E0 minus the integrated battery power."""
    if not rec.has_battery or len(tr["t"]) < 2:
        return []
    t, p, e = tr["t"], tr["power_w"], tr["energy_j"]
    integrated = float(e[0] - np.trapezoid(p, t))
    used = float(e[0] - e[-1])
    rel = abs(float(e[-1]) - integrated) / max(used, 1e-9)
    return [
        Verdict("energy left above the seed's 50 kJ", float(e[-1]), SEED_ENERGY_LEFT_J, "J",
                float(e[-1]) > SEED_ENERGY_LEFT_J),
        Verdict.at_most("energy left vs the integrated power model (relative to used)", rel, 2e-3, "",
                        f"{float(e[-1]):.0f} J left, {integrated:.0f} J by integrating P dt at 50 Hz"),
    ]


def circle(rec: FlightRecord, tr: dict, items, events) -> list[Verdict]:
    """Seed 001 mission 2: r = 2 m at 1 m, 0.5 m/s, >= 1 minute."""
    seq = next(i for i, it in enumerate(items) if it.command in (NAV_LOITER_TURNS, DO_ORBIT))
    it = items[seq]
    t0 = _first(events, "item_reached", seq)
    t1 = _first(events, "mission_current", seq + 1, after=t0 or 0.0)
    if t0 is None or t1 is None:
        return [Verdict("circle window found", 0.0, 1.0, "", False)]
    t = tr["t"]
    c = _target(it, rec.home)
    radius = abs(it.param3 if it.command == NAV_LOITER_TURNS else it.param1)
    speed_sp = _circle_speed(items, seq)
    w = _window(t, t0, t1)
    r = np.hypot(tr["x"][w] - c.north, tr["y"][w] - c.east)
    rms = float(np.sqrt(np.mean((r - radius) ** 2)))
    t_to = _first(events, "item_reached", 0) or 0.0
    t_land = _first(events, "mission_current", len(items) - 1, after=t0) or t[-1]
    wf = _window(t, t_to, t_land)
    alt_peak = float(np.max(np.abs(-tr["z"][wf] - (-c.down))))
    ws = _window(t, t0 + 5.0, t1 - 1.0)  # after the first 5 s, before the final deceleration
    speed = np.hypot(tr["vx"][ws], tr["vy"][ws])
    speed_err = float(np.max(np.abs(speed - speed_sp))) if speed.size else math.inf
    return [
        Verdict.at_most("circle: radius error RMS", rms, 0.01, "m", f"max {float(np.max(np.abs(r - radius))):.4f} m"),
        Verdict.at_most("circle: altitude peak error", alt_peak, 0.05, "m"),
        Verdict.at_most(f"circle: ground speed error vs {speed_sp:g} m/s after the first 5 s", speed_err, 0.05,
                        "m/s"),
        Verdict("circle: duration", t1 - t0, 60.0, "s", t1 - t0 >= 60.0),
    ] + energy_checks(rec, tr)[:1]


def _circle_speed(items, seq: int) -> float:
    speed = math.nan
    for it in items[:seq]:
        if it.command == DO_CHANGE_SPEED and int(it.param1) in (0, 1) and it.param2 > 0:
            speed = it.param2
    it = items[seq]
    if it.command == DO_ORBIT and math.isfinite(it.param2) and it.param2:
        speed = abs(it.param2)
    return speed


def _main_motion(t, speed, a: float, b: float) -> tuple[int, int] | None:
    """Indices of the longest run at >= MOVING_M_S inside [a, b]."""
    idx = np.where(_window(t, a, b) & (speed >= MOVING_M_S))[0]
    if idx.size == 0:
        return None
    breaks = np.where(np.diff(idx) > 1)[0]
    starts = np.concatenate([[0], breaks + 1])
    ends = np.concatenate([breaks, [idx.size - 1]])
    k = int(np.argmax(ends - starts))
    return int(idx[starts[k]]), int(idx[ends[k]])


def l_flight(rec: FlightRecord, tr: dict, items, events) -> list[Verdict]:
    """Seed 001 mission 3: two 5 m legs at 1 m/s average, a 90 deg left turn, a landing at <= 1 cm/s."""
    t, x, y = tr["t"], tr["x"], tr["y"]
    speed = np.hypot(tr["vx"], tr["vy"])
    out: list[Verdict] = []
    wps = [i for i, it in enumerate(items) if it.command == NAV_WAYPOINT]
    stops = []
    for n, seq in enumerate(wps, 1):
        t_cur = _first(events, "mission_current", seq)
        t_hit = _first(events, "item_reached", seq)
        if t_cur is None or t_hit is None:
            out.append(Verdict(f"leg {n}: flown", 0.0, 1.0, "", False))
            continue
        t_end = t_hit + max(items[seq].param1, 0.0)
        i0 = int(np.searchsorted(t, t_cur))
        i1 = min(int(np.searchsorted(t, t_end)), len(t) - 1)
        length = math.hypot(x[i1] - x[i0], y[i1] - y[i0])
        run = _main_motion(t, speed, t_cur, t_end)
        avg = math.nan
        if run is not None:
            a, b = run
            path = float(np.sum(np.hypot(np.diff(x[a:b + 1]), np.diff(y[a:b + 1]))))
            avg = path / (t[b] - t[a])
        out.append(Verdict(f"leg {n}: length between stops", length, 5.0, "m", abs(length - 5.0) <= 0.05,
                           "limit 5 +- 0.05 m"))
        out.append(Verdict(f"leg {n}: average speed while moving", avg, 1.0, "m/s", abs(avg - 1.0) <= 0.05,
                           "limit 1.0 +- 0.05 m/s"))
        stops.append(i1)
    if len(stops) == 2:
        turn = math.degrees(_wrap(tr["yaw"][stops[1]] - tr["yaw"][stops[0]]))
        out.append(Verdict("yaw change between the legs (left is negative)", turn, -90.0, "deg",
                           abs(turn + 90.0) <= 1.0, "limit -90 +- 1 deg"))
    land_seq = len(items) - 1
    t_land = _first(events, "mission_current", land_seq)
    t_down = _first(events, "landed", after=t_land or 0.0)
    if t_land is not None and t_down is not None:
        w = _window(t, t_land, t_down)
        vz_max = float(np.max(tr["vz"][w]))
        out.append(Verdict.at_most("final descent: vertical speed, max", vz_max, 0.01, "m/s"))
        out.append(Verdict.at_most("touchdown vertical speed", rec.touchdown_speed, 0.01, "m/s"))
        if stops:
            i_down = min(int(np.searchsorted(t, t_down)), len(t) - 1)
            miss = math.hypot(x[i_down] - x[stops[-1]], y[i_down] - y[stops[-1]])
            out.append(Verdict.at_most("landing point vs the last stop", miss, 0.10, "m"))
    else:
        out.append(Verdict("final descent flown", 0.0, 1.0, "", False))
    disarmed = _first(events, "status") is not None and any(
        e.kind == "status" and e.text == "Disarmed after landing" for e in events)
    out.append(Verdict("disarmed itself after landing", 1.0 if disarmed else 0.0, 1.0, "", disarmed))
    return out + energy_checks(rec, tr)[:1]


def swing_deg(tr: dict) -> np.ndarray:
    """Cable angle from the vertical, deg (0 = hanging straight down)."""
    length = np.sqrt((tr["load_x"] - tr["x"]) ** 2 + (tr["load_y"] - tr["y"]) ** 2 + (tr["load_z"] - tr["z"]) ** 2)
    return np.degrees(np.arccos(np.clip((tr["load_z"] - tr["z"]) / length, -1.0, 1.0)))


def swing_series(tr: dict, every_s: float = 1.0) -> list[tuple[float, float]]:
    """(t, swing amplitude over the preceding interval) pairs: the swing envelope over time."""
    t, sw = tr["t"], swing_deg(tr)
    out = []
    edges = np.arange(t[0], t[-1] + every_s, every_s)
    for a, b in zip(edges, edges[1:]):
        w = (t >= a) & (t < b)
        if w.any():
            out.append((round(float(b - t[0]), 3), round(float(np.max(sw[w])), 3)))
    return out


def payload_setpoint(rec: FlightRecord, tr: dict, items, events) -> list[Verdict]:
    """Seed 000 static set-point: end within 10 cm with the load below; swing < 5 deg within 20 s."""
    seq = next(i for i, it in enumerate(items) if it.command == NAV_LOITER_TIME)
    target = _target(items[seq], rec.home)
    t_end = _first(events, "mission_current", seq + 1) or float(tr["t"][-1])
    i = min(int(np.searchsorted(tr["t"], t_end)), len(tr["t"]) - 1)
    err = math.dist((tr["x"][i], tr["y"][i], tr["z"][i]), (target.north, target.east, target.down))
    below = bool(tr["load_z"][i] > tr["z"][i])
    sw = swing_deg(tr)
    t = tr["t"] - tr["t"][0]
    big = np.where(sw[: i + 1] > 5.0)[0]
    settle = float(t[big[-1]]) if big.size else 0.0
    return [
        Verdict.at_most("set-point: final position error", err, 0.10, "m"),
        Verdict("set-point: load hangs below the vehicle at the end", 1.0 if below else 0.0, 1.0, "", below),
        Verdict.at_most("set-point: time until the swing stays under 5 deg", settle, 20.0, "s"),
    ]


def payload_ellipse(rec: FlightRecord, tr: dict, items, events) -> list[Verdict]:
    """Seed 000 ellipse: tracks without divergence."""
    t = tr["t"]
    t_end = _first(events, "mission_current", len(items) - 1) or float(t[-1])
    w = t <= t_end
    err = np.sqrt((tr["x"][w] - tr["sp_x"][w]) ** 2 + (tr["y"][w] - tr["sp_y"][w]) ** 2
                  + (tr["z"][w] - tr["sp_z"][w]) ** 2)
    err = err[np.isfinite(err)]
    worst = float(np.max(err)) if err.size else math.inf
    half = err.size // 2
    growth = float(np.max(err[half:]) - np.max(err[:half])) if half else math.inf
    return [Verdict.at_most("ellipse: max distance from the set-point", worst, 1.0, "m"),
            Verdict.at_most("ellipse: error growth, second half vs first (no divergence)", growth, 0.0, "m"),
            Verdict.at_most("ellipse: max swing", float(np.max(swing_deg(tr)[w])), 90.0, "deg")]


EVALUATORS = {"hover": hover, "circle": circle, "l-flight": l_flight, "payload-setpoint": payload_setpoint,
              "payload-ellipse": payload_ellipse}


def evaluate(rec: FlightRecord, mission_path: str, items, wall_time_s: float) -> dict:
    """The mission report as a JSON-ready dict."""
    tr = rec.trace
    events = rec.events
    name = Path(mission_path).stem
    verdicts = generic(rec, tr, items, events)
    if name in EVALUATORS and len(tr["t"]):
        verdicts += EVALUATORS[name](rec, tr, items, events)
    e0 = float(tr["energy_j"][0]) if len(tr["t"]) else rec.energy_left_j
    report = {
        "mission": str(mission_path),
        "vehicle": rec.vehicle,
        "sim_time_s": round(rec.sim_time_s, 6),
        "wall_time_s": wall_time_s,
        "realtime_factor": rec.sim_time_s / wall_time_s if wall_time_s > 0 else math.inf,
        "energy_used_j": float(e0 - rec.energy_left_j) if rec.has_battery else 0.0,
        "energy_left_j": float(rec.energy_left_j) if rec.has_battery else 0.0,
        "crashed": bool(rec.crashed),
        "verdicts": [{"name": v.name, "value": float(v.value), "limit": float(v.limit), "unit": v.unit,
                      "pass": bool(v.passed),
                      **({"detail": v.detail} if v.detail else {})} for v in verdicts],
        "messages": [f"{e.t:8.2f} s  {e.text}" for e in events if e.kind == "status"],
    }
    if "load_x" in tr and len(tr["t"]):
        report["load_swing_deg"] = swing_series(tr)
    return report


def format_report(report: dict) -> str:
    lines = [f"mission {report['mission']} on {report['vehicle']}: {report['sim_time_s']:.1f} s simulated in "
             f"{report['wall_time_s']:.2f} s ({report['realtime_factor']:.0f}x real time)"]
    if report.get("energy_left_j"):
        lines.append(f"energy used {report['energy_used_j']:.0f} J, left {report['energy_left_j']:.0f} J")
    for v in report["verdicts"]:
        mark = "PASS" if v["pass"] else "FAIL"
        unit = f" {v['unit']}" if v["unit"] else ""
        detail = f"  ({v['detail']})" if v.get("detail") else ""
        lines.append(f"  {mark}  {v['name']}: {v['value']:.4g}{unit} (limit {v['limit']:g}{unit}){detail}")
    if "load_swing_deg" in report:
        env = report["load_swing_deg"]
        picks = [p for p in env if p[0] in (1, 2, 5, 10, 15, 20, 30, 45, 60)]
        lines.append("  load swing (deg, max per second): " + ", ".join(f"{t:g} s {a:.1f}" for t, a in picks))
    passed = sum(v["pass"] for v in report["verdicts"])
    lines.append(f"{passed} passed, {len(report['verdicts']) - passed} failed")
    return "\n".join(lines)

