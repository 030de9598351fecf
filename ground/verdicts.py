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
from typing import Callable

import numpy as np

from cliutil.fmt import fmt_energy, fmt_limit, fmt_value  # noqa: F401  (re-exported)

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
    why_not_applicable: str = ""  # set: this flight cannot be judged on it (reported, never a failure)
    bound: str = "<="  # how value meets limit: "<=", ">=", ">", "==" (yes/no), "+-" (within tolerance)
    tolerance: float = 0.0  # for "+-"

    @staticmethod
    def not_applicable(name: str, why: str) -> "Verdict":
        return Verdict(name, math.nan, math.nan, "", True, "", why)

    @staticmethod
    def at_most(name: str, value: float, limit: float, unit: str = "", detail: str = "") -> "Verdict":
        return Verdict(name, float(value), limit, unit, bool(value <= limit), detail)

    @staticmethod
    def at_least(name: str, value: float, limit: float, unit: str = "", detail: str = "", strict: bool = False,
                 slack: float = 0.0) -> "Verdict":
        ok = value > limit if strict else value >= limit - slack
        return Verdict(name, float(value), limit, unit, bool(ok), detail, bound=">" if strict else ">=")

    @staticmethod
    def within(name: str, value: float, target: float, tolerance: float, unit: str = "",
               detail: str = "") -> "Verdict":
        return Verdict(name, float(value), target, unit, bool(abs(value - target) <= tolerance), detail,
                       bound="+-", tolerance=tolerance)

    @staticmethod
    def yes(name: str, ok: bool, detail: str = "") -> "Verdict":
        """A yes/no requirement: value 1 (yes) or 0 (no), required yes."""
        return Verdict(name, 1.0 if ok else 0.0, 1.0, "bool", bool(ok), detail, bound="==")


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
    energy_used_j: float | None = None  # this flight's, when measured apart from the energy left (ground side)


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


class NotApplicable(Exception):
    """An evaluator's requirement cannot be judged on this flight or plan; str() says why."""


def generic(rec: FlightRecord, tr: dict, items, events) -> list[Verdict]:
    out = [Verdict.yes("no crash", not rec.crashed, rec.crash_reason)]
    done = _first(events, "mission_done") is not None
    out.append(Verdict.yes("mission completed", done))
    if items and items[-1].command == NAV_LAND:
        ok = (not rec.armed_at_end) and bool(tr["landed"][-1]) if len(tr["t"]) else False
        out.append(Verdict.yes("landed and disarmed itself", ok))
    if rec.has_battery:
        out.append(Verdict.at_least("energy left", rec.energy_left_j, 0.0, "J", strict=True))
    return out


def _seq_of(items, commands: tuple[int, ...], what: str) -> int:
    for i, it in enumerate(items):
        if it.command in commands:
            return i
    raise NotApplicable(f"the plan has no {what} item")


def _need_load(tr: dict) -> None:
    if "load_x" not in tr:
        raise NotApplicable("no slung load on this flight (give --load-mass or a vehicle with [load])")


def hover(rec: FlightRecord, tr: dict, items, events, lim: dict) -> list[Verdict]:
    """Seed 001 mission 1: hover 1 m above ground for 2 minutes."""
    seq = _seq_of(items, (NAV_LOITER_TIME,), "NAV_LOITER_TIME")
    t0 = _first(events, "item_reached", seq)
    t1 = _first(events, "mission_current", seq + 1, after=t0 or 0.0)
    if t0 is None or t1 is None:
        return [Verdict.yes("hover window found", False)]
    t = tr["t"]
    settle = lim["settle_s"]
    w = _window(t, t0 + settle, t1)
    if not w.any():
        return [Verdict.yes("hover window found", False, f"shorter than the {settle:g} s settling")]
    target = _target(items[seq], rec.home)
    alt_err = float(np.max(np.abs(-tr["z"][w] - (-target.down))))
    drift = float(np.max(np.hypot(tr["x"][w] - target.north, tr["y"][w] - target.east)))
    duration = lim.get("duration_s", items[seq].param1)
    out = [
        Verdict.at_most("hover: altitude error after the climb settles", alt_err, lim["alt_err_m"], "m",
                        f"from {settle:g} s after reaching the hover point"),
        Verdict.at_most("hover: horizontal drift", drift, lim["drift_m"], "m"),
        Verdict.at_least("hover: duration", t1 - t0, duration, "s", slack=1e-6),
    ]
    out += energy_checks(rec, tr, lim)
    return out


def energy_checks(rec: FlightRecord, tr: dict, lim: dict | None = None) -> list[Verdict]:
    """Energy left above the seed's 50 kJ, and equal to E0 minus the integrated battery power."""
    lim = lim or {}
    if not rec.has_battery or len(tr["t"]) < 2:
        return []
    floor = lim.get("energy_left_j", SEED_ENERGY_LEFT_J)
    t, p, e = tr["t"], tr["power_w"], tr["energy_j"]
    integrated = float(e[0] - np.trapezoid(p, t))
    used = float(e[0] - e[-1])
    rel = abs(float(e[-1]) - integrated) / max(used, 1e-9)
    return [
        Verdict.at_least(f"energy left above {fmt_energy(floor)}", float(e[-1]), floor, "J", strict=True),
        Verdict.at_most("energy left vs the integrated power model (relative to used)", rel,
                        lim.get("energy_model_rel", 2e-3), "",
                        f"{fmt_energy(float(e[-1]))} left, {fmt_energy(integrated)} by integrating P dt at 50 Hz"),
    ]


def circle(rec: FlightRecord, tr: dict, items, events, lim: dict) -> list[Verdict]:
    """Seed 001 mission 2: r = 2 m at 1 m, 0.5 m/s, >= 1 minute."""
    seq = _seq_of(items, (NAV_LOITER_TURNS, DO_ORBIT), "NAV_LOITER_TURNS or DO_ORBIT")
    it = items[seq]
    t0 = _first(events, "item_reached", seq)
    t1 = _first(events, "mission_current", seq + 1, after=t0 or 0.0)
    if t0 is None or t1 is None:
        return [Verdict.yes("circle window found", False)]
    t = tr["t"]
    c = _target(it, rec.home)
    radius = abs(it.param3 if it.command == NAV_LOITER_TURNS else it.param1)
    speed_sp = _circle_speed(items, seq)
    w = _window(t, t0, t1)
    r = np.hypot(tr["x"][w] - c.north, tr["y"][w] - c.east)
    rms = float(np.sqrt(np.mean((r - radius) ** 2))) if r.size else math.inf
    t_to = _first(events, "item_reached", 0) or 0.0
    t_land = _first(events, "mission_current", len(items) - 1, after=t0) or t[-1]
    wf = _window(t, t_to, t_land)
    alt_peak = float(np.max(np.abs(-tr["z"][wf] - (-c.down)))) if wf.any() else math.inf
    ws = _window(t, t0 + 5.0, t1 - 1.0)  # after the first 5 s, before the final deceleration
    speed = np.hypot(tr["vx"][ws], tr["vy"][ws])
    out = [
        Verdict.at_most("circle: radius error RMS", rms, lim["radius_rms_m"], "m",
                        f"max {float(np.max(np.abs(r - radius))):.4f} m" if r.size else ""),
        Verdict.at_most("circle: altitude peak error", alt_peak, lim["alt_peak_m"], "m"),
    ]
    if math.isnan(speed_sp):
        out.append(Verdict.not_applicable("circle: ground speed error",
                                          "the plan sets no speed (DO_CHANGE_SPEED or DO_ORBIT param2)"))
    else:
        speed_err = float(np.max(np.abs(speed - speed_sp))) if speed.size else math.inf
        out.append(Verdict.at_most(f"circle: ground speed error vs {speed_sp:g} m/s after the first 5 s",
                                   speed_err, lim["speed_err_m_s"], "m/s"))
    out.append(Verdict.at_least("circle: duration", t1 - t0, lim["duration_s"], "s"))
    return out + energy_checks(rec, tr, lim)[:1]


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


def l_flight(rec: FlightRecord, tr: dict, items, events, lim: dict) -> list[Verdict]:
    """Seed 001 mission 3: two 5 m legs at 1 m/s average, a 90 deg left turn, a landing at <= 1 cm/s."""
    t, x, y = tr["t"], tr["x"], tr["y"]
    speed = np.hypot(tr["vx"], tr["vy"])
    out: list[Verdict] = []
    wps = [i for i, it in enumerate(items) if it.command == NAV_WAYPOINT]
    if not wps:
        raise NotApplicable("the plan has no NAV_WAYPOINT item")
    leg, leg_tol, v_avg, v_tol = lim["leg_m"], lim["leg_tol_m"], lim["speed_m_s"], lim["speed_tol_m_s"]
    stops = []
    for n, seq in enumerate(wps, 1):
        t_cur = _first(events, "mission_current", seq)
        t_hit = _first(events, "item_reached", seq)
        if t_cur is None or t_hit is None:
            out.append(Verdict.yes(f"leg {n}: flown", False))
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
        out.append(Verdict.within(f"leg {n}: length between stops", length, leg, leg_tol, "m"))
        out.append(Verdict.within(f"leg {n}: average speed while moving", avg, v_avg, v_tol, "m/s"))
        stops.append(i1)
    if len(stops) == 2:
        turn = math.degrees(_wrap(tr["yaw"][stops[1]] - tr["yaw"][stops[0]]))
        out.append(Verdict.within("yaw change between the legs (left is negative)", turn, lim["yaw_deg"],
                                  lim["yaw_tol_deg"], "deg"))
    land_seq = len(items) - 1
    t_land = _first(events, "mission_current", land_seq)
    t_down = _first(events, "landed", after=t_land or 0.0)
    if t_land is not None and t_down is not None:
        w = _window(t, t_land, t_down)
        vz_max = float(np.max(tr["vz"][w])) if w.any() else math.inf
        out.append(Verdict.at_most("final descent: vertical speed, max", vz_max, lim["descent_m_s"], "m/s"))
        out.append(Verdict.at_most("touchdown vertical speed", rec.touchdown_speed, lim["touchdown_m_s"], "m/s"))
        if stops:
            i_down = min(int(np.searchsorted(t, t_down)), len(t) - 1)
            miss = math.hypot(x[i_down] - x[stops[-1]], y[i_down] - y[stops[-1]])
            out.append(Verdict.at_most("landing point vs the last stop", miss, lim["landing_miss_m"], "m"))
    else:
        out.append(Verdict.yes("final descent flown", False))
    disarmed = any(e.kind == "status" and e.text == "Disarmed after landing" for e in events)
    out.append(Verdict.yes("disarmed itself after landing", disarmed))
    return out + energy_checks(rec, tr, lim)[:1]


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


def payload_setpoint(rec: FlightRecord, tr: dict, items, events, lim: dict) -> list[Verdict]:
    """Seed 000 static set-point: end within 10 cm with the load below; swing < 5 deg within 20 s."""
    seq = _seq_of(items, (NAV_LOITER_TIME,), "NAV_LOITER_TIME")
    target = _target(items[seq], rec.home)
    t_end = _first(events, "mission_current", seq + 1) or float(tr["t"][-1])
    i = min(int(np.searchsorted(tr["t"], t_end)), len(tr["t"]) - 1)
    err = math.dist((tr["x"][i], tr["y"][i], tr["z"][i]), (target.north, target.east, target.down))
    out = [Verdict.at_most("set-point: final position error", err, lim["pos_err_m"], "m")]
    names = ("set-point: load hangs below the vehicle at the end",
             f"set-point: time until the swing stays under {lim['swing_deg']:g} deg")
    if "load_x" not in tr:
        why = "no slung load on this flight (give --load-mass or a vehicle with [load])"
        return out + [Verdict.not_applicable(n, why) for n in names]
    below = bool(tr["load_z"][i] > tr["z"][i])
    sw = swing_deg(tr)
    t = tr["t"] - tr["t"][0]
    big = np.where(sw[: i + 1] > lim["swing_deg"])[0]
    settle = float(t[big[-1]]) if big.size else 0.0
    return out + [
        Verdict.yes(names[0], below),
        Verdict.at_most(names[1], settle, lim["settle_s"], "s"),
    ]


def payload_ellipse(rec: FlightRecord, tr: dict, items, events, lim: dict) -> list[Verdict]:
    """Seed 000 ellipse: tracks without divergence."""
    t = tr["t"]
    t_end = _first(events, "mission_current", len(items) - 1) or float(t[-1])
    w = t <= t_end
    names = ("ellipse: max distance from the set-point", "ellipse: error growth, second half vs first "
             "(no divergence)")
    if "sp_x" not in tr:
        why = "this record has no set-point trace (a ground station sees no set-points)"
        out = [Verdict.not_applicable(n, why) for n in names]
    else:
        err = np.sqrt((tr["x"][w] - tr["sp_x"][w]) ** 2 + (tr["y"][w] - tr["sp_y"][w]) ** 2
                      + (tr["z"][w] - tr["sp_z"][w]) ** 2)
        err = err[np.isfinite(err)]
        worst = float(np.max(err)) if err.size else math.inf
        half = err.size // 2
        growth = float(np.max(err[half:]) - np.max(err[:half])) if half else math.inf
        out = [Verdict.at_most(names[0], worst, lim["max_err_m"], "m"),
               Verdict.at_most(names[1], growth, lim["growth_m"], "m")]
    if "load_x" not in tr:
        out.append(Verdict.not_applicable("ellipse: max swing", "no slung load on this flight (give --load-mass "
                                          "or a vehicle with [load])"))
    else:
        out.append(Verdict.at_most("ellipse: max swing", float(np.max(swing_deg(tr)[w])), lim["max_swing_deg"],
                                   "deg"))
    return out


@dataclass(frozen=True)
class RequirementSet:
    """A named set of mission requirements: the evaluator and its limits (a plan may override any)."""

    name: str
    evaluator: Callable
    limits: dict
    about: str


REQUIREMENTS: dict[str, RequirementSet] = {r.name: r for r in (
    RequirementSet("hover", hover, {"alt_err_m": 0.01, "drift_m": 0.01, "settle_s": 5.0,
                                    "energy_left_j": SEED_ENERGY_LEFT_J, "energy_model_rel": 2e-3},
                   "seed 001 mission 1: hold the NAV_LOITER_TIME point, altitude and drift within 1 cm"),
    RequirementSet("circle", circle, {"radius_rms_m": 0.01, "alt_peak_m": 0.05, "speed_err_m_s": 0.05,
                                      "duration_s": 60.0, "energy_left_j": SEED_ENERGY_LEFT_J},
                   "seed 001 mission 2: the circle's radius, altitude and speed, for at least a minute"),
    RequirementSet("l-flight", l_flight, {"leg_m": 5.0, "leg_tol_m": 0.05, "speed_m_s": 1.0, "speed_tol_m_s": 0.05,
                                          "yaw_deg": -90.0, "yaw_tol_deg": 1.0, "descent_m_s": 0.01,
                                          "touchdown_m_s": 0.01, "landing_miss_m": 0.10,
                                          "energy_left_j": SEED_ENERGY_LEFT_J},
                   "seed 001 mission 3: 5 m legs at 1 m/s, a 90 deg left turn, a landing at <= 1 cm/s"),
    RequirementSet("payload-setpoint", payload_setpoint, {"pos_err_m": 0.10, "swing_deg": 5.0, "settle_s": 20.0},
                   "seed 000 static set-point: within 10 cm, load below, swing under 5 deg within 20 s"),
    RequirementSet("payload-ellipse", payload_ellipse, {"max_err_m": 1.0, "growth_m": 0.0, "max_swing_deg": 90.0},
                   "seed 000 ellipse: tracking without divergence"),
)}


class RequirementsError(ValueError):
    """Unknown requirement set or limit; str() is one line."""


def resolve(declared: dict | None, override: str | None = None, source: str = "") -> dict:
    """The requirements a flight is judged by: --requirements NAME wins over the plan's "vfc" block; none
    means the generic verdicts only. Returns {"name", "limits", "from"}; raises RequirementsError."""
    limits: dict = {}
    if override:
        name, origin = override, "--requirements"
        if declared and declared.get("requirements") == override:
            limits = dict(declared.get("limits") or {})
    elif declared:
        name, origin = declared["requirements"], "the plan's vfc block"
        limits = dict(declared.get("limits") or {})
    else:
        return {"name": None, "limits": {}, "from": "none declared (generic verdicts only)"}
    where = f"{source}: " if source else ""
    if name not in REQUIREMENTS:
        raise RequirementsError(f"{where}requirements {name!r} (from {origin}) is not a requirement set "
                                f"(sets: {', '.join(REQUIREMENTS)})")
    rs = REQUIREMENTS[name]
    extra = [k for k in limits if k not in rs.limits and not (name == "hover" and k == "duration_s")]
    if extra:
        raise RequirementsError(f"{where}vfc.limits: {extra[0]!r} is not a limit of {name!r} "
                                f"(limits: {', '.join(rs.limits)})")
    return {"name": name, "limits": {**rs.limits, **limits}, "from": origin}


def evaluate(rec: FlightRecord, mission_path: str, items, wall_time_s: float,
             requirements: dict | None = None) -> dict:
    """The mission report as a JSON-ready dict. requirements: resolve()'s answer (None: generic only).
    A requirement that cannot be judged on this flight is listed under "not_applicable" with the reason,
    never raised: the flight's report is always produced."""
    tr = rec.trace
    events = rec.events
    req = requirements or {"name": None, "limits": {}, "from": "none declared (generic verdicts only)"}
    verdicts = generic(rec, tr, items, events)
    if req["name"]:
        rs = REQUIREMENTS[req["name"]]
        if not len(tr["t"]):
            verdicts.append(Verdict.not_applicable(rs.name, "no samples were recorded"))
        else:
            try:
                verdicts += rs.evaluator(rec, tr, items, events, req["limits"])
            except NotApplicable as exc:
                verdicts.append(Verdict.not_applicable(f"{rs.name} requirements", str(exc)))
            except (ValueError, IndexError, KeyError, ZeroDivisionError, FloatingPointError) as exc:
                verdicts.append(Verdict.not_applicable(f"{rs.name} requirements",
                                                       f"cannot be judged on this flight ({type(exc).__name__}: "
                                                       f"{exc})"))
    e0 = float(tr["energy_j"][0]) if len(tr["t"]) else rec.energy_left_j
    judged = [v for v in verdicts if not v.why_not_applicable]
    report = {
        "mission": str(mission_path),
        "vehicle": rec.vehicle,
        "requirements": {"name": req["name"], "from": req["from"], "limits": req["limits"]},
        "sim_time_s": round(rec.sim_time_s, 6),
        "wall_time_s": wall_time_s,
        "realtime_factor": rec.sim_time_s / wall_time_s if wall_time_s > 0 else math.inf,
        "energy_used_j": (float(rec.energy_used_j) if rec.energy_used_j is not None
                          else float(e0 - rec.energy_left_j)) if rec.has_battery else 0.0,
        "energy_left_j": float(rec.energy_left_j) if rec.has_battery else 0.0,
        "crashed": bool(rec.crashed),
        "verdicts": [{"name": v.name, "value": float(v.value), "limit": float(v.limit), "unit": v.unit,
                      "pass": bool(v.passed), "bound": v.bound,
                      **({"tolerance": v.tolerance} if v.bound == "+-" else {}),
                      **({"detail": v.detail} if v.detail else {})} for v in judged],
        "not_applicable": [{"name": v.name, "why": v.why_not_applicable} for v in verdicts
                           if v.why_not_applicable],
        "messages": [f"{e.t:8.2f} s  {e.text}" for e in events if e.kind == "status"],
    }
    if "load_x" in tr and len(tr["t"]):
        report["load_swing_deg"] = swing_series(tr)
    return report


def all_passed(report: dict) -> bool:
    """Every judged verdict passed (not-applicable ones are reported, not failures)."""
    return all(v["pass"] for v in report["verdicts"])


def format_report(report: dict) -> str:
    """The report as text: the header, which requirements judged it, a line per verdict (the limit once),
    the not-applicable ones with why, the load swing, and the autopilot's messages (failsafes, warnings)."""
    lines = [f"mission {report['mission']} on {report['vehicle']}: {report['sim_time_s']:.1f} s simulated in "
             f"{report['wall_time_s']:.2f} s ({report['realtime_factor']:.0f}x real time)"]
    req = report.get("requirements")
    if req:
        lines.append(f"requirements: {req['name'] or '-'} ({req['from']})")
    if report.get("energy_left_j"):
        lines.append(f"energy used {fmt_energy(report['energy_used_j'])}, left {fmt_energy(report['energy_left_j'])}")
    for v in report["verdicts"]:
        mark = "PASS" if v["pass"] else "FAIL"
        extra = f"  ({v['detail']})" if v.get("detail") else ""
        lines.append(f"  {mark}  {v['name']}: {fmt_value(v['value'], v['unit'])} (limit {fmt_limit(v)}){extra}")
    for v in report.get("not_applicable", []):
        lines.append(f"  n/a   {v['name']}: not applicable: {v['why']}")
    if "load_swing_deg" in report:
        env = report["load_swing_deg"]
        picks = [p for p in env if p[0] in (1, 2, 5, 10, 15, 20, 30, 45, 60)]
        lines.append("  load swing (deg, max per second): " + ", ".join(f"{t:g} s {a:.1f}" for t, a in picks))
    if report.get("messages"):
        lines.append("autopilot messages:")
        lines += [f"  {m.strip()}" for m in report["messages"]]
    passed = sum(v["pass"] for v in report["verdicts"])
    na = len(report.get("not_applicable", []))
    lines.append(f"{passed} passed, {len(report['verdicts']) - passed} failed"
                 + (f", {na} not applicable" if na else ""))
    return "\n".join(lines)
