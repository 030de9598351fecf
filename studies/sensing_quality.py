"""Flight quality on each sensor profile over N sensor seeds (issue 8, acceptance 4 and 5), on the true state.

For every seed of every seed 001 mission (hover, circle, L) on `ideal`, `rtk` and `default`: the mission's own
verdicts (vfc fly's), plus the figures the issue asks for that no verdict gives: the hover's altitude and
horizontal error RMS against the hover point, the receiver's own horizontal position error RMS over the same
window (each fix against the true position at its time of validity), and the final descent's true vertical
speed averaged over 1 s (with where in the descent its worst second falls, and the estimate's own worst 1 s
climb-rate error there: the floor a loop on the estimate cannot beat), and the L mission's settling at each stop
(acceptance 6, measured as tests/test_tracking_settle.py measures it). Prints a table per profile (worst seed and
median), then one JSON line.

    python studies/sensing_quality.py [--seeds N] [--profiles rtk,default] [--missions l-flight.plan] [--jobs 2]
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from multiprocessing import Pool
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

MISSIONS = ("hover.plan", "circle.plan", "l-flight.plan")


def _args(mission: str, profile: str, seed: int):
    from tests.conftest import fly_args

    return fly_args(mission, sensors=profile, seed=seed)


def fly_one(job: tuple[str, str, int]) -> dict:
    """One flight: its verdicts by name and the extra figures."""
    import vfc.fly as vf
    from sim.sensors.layout import G_NED, G_T

    mission, profile, seed = job
    fixes: list[tuple[float, float, float, float, float]] = []  # t, fix n, e, true n, e (interpolated later)
    prepare = vf.prepare

    def probed(args):
        flight, plan = prepare(args)
        s = flight.sensing
        if s is not None:
            last = [None]

            def probe(_t):
                f = s.last_fix
                if f is not None and f is not last[0]:
                    last[0] = f
                    fixes.append((f[G_T], f[G_NED], f[G_NED + 1]))

            flight.add_task("probe", 100.0, probe)
        return flight, plan

    vf.prepare = probed
    try:
        report, flight = vf.fly(_args(mission, profile, seed))
    finally:
        vf.prepare = prepare
    d = flight.trace.as_dict()
    t = d["t"]
    out = {"mission": mission, "profile": profile, "seed": seed,
           "verdicts": {v["name"]: (v["value"], bool(v["pass"])) for v in report["verdicts"]}}
    if fixes:
        ft = np.array([f[0] for f in fixes])
        keep = (ft > t[0]) & (ft < t[-1])
        ft = ft[keep]
        fn = np.array([f[1] for f in fixes])[keep] - np.interp(ft, t, d["x"])
        fe = np.array([f[2] for f in fixes])[keep] - np.interp(ft, t, d["y"])
    if mission == "hover.plan":
        events = flight.ap.events
        t0 = next(e.t for e in events if e.kind == "item_reached" and e.seq == 1)
        t1 = next(e.t for e in events if e.kind == "mission_current" and e.seq == 2 and e.t >= t0)
        w = (t >= t0 + 5.0) & (t <= t1)  # the verdict's window (settle_s 5 s) to the end of the hover
        sp = d["sp_x"][w][0], d["sp_y"][w][0], d["sp_z"][w][0]
        out["hover_alt_rms"] = float(np.sqrt(np.mean((d["z"][w] - sp[2]) ** 2)))
        out["hover_h_rms"] = float(np.sqrt(np.mean((d["x"][w] - sp[0]) ** 2 + (d["y"][w] - sp[1]) ** 2)))
        if fixes:
            wf = (ft >= t0 + 5.0) & (ft <= t1)
            out["rx_h_rms"] = float(np.sqrt(np.mean(fn[wf] ** 2 + fe[wf] ** 2)))
    if mission == "l-flight.plan":
        last = max(e.seq for e in flight.ap.events if e.kind == "mission_current")  # the NAV_LAND item
        land = [e.t for e in flight.ap.events if e.kind == "mission_current" and e.seq == last]
        down = [e.t for e in flight.ap.events if e.kind == "landed"]
        if land and down:
            dt = t[1] - t[0]
            n = int(round(1.0 / dt))
            avg = np.convolve(d["vz"], np.ones(n) / n, mode="valid")
            ta = t[n - 1:]  # each average ends here
            w = (ta - 1.0 >= land[0] - 1e-9) & (ta <= down[-1])
            out["descent_1s_max"] = float(avg[w].max())
            i = int(np.nonzero(w)[0][np.argmax(avg[w])])
            out["descent_worst_at_s"] = float(ta[i] - land[0])  # the worst second ends this long into the descent
            out["descent_worst_height"] = float(-d["z"][i + n - 1])  # at this true height, m
            if "est_vz" in d:  # the estimate's climb rate, averaged over the same seconds, against the truth
                err = np.convolve(d["est_vz"] - d["vz"], np.ones(n) / n, mode="valid")
                out["descent_est_1s_err"] = float(np.abs(err[w]).max())
        out.update(_settling_figures(d))
    return out


def _settling_figures(d: dict) -> dict:
    """Acceptance 6 on the true state: at each stop of the L, the settle time after the set-point stops and the
    fastest speed from 0.5 s after it until the next move (the creep), with tests/test_tracking_settle.py's own
    measure; and how far the heading overshoots the 90 deg turn within 3 s of the turn's end (that test's window,
    until the second leg starts, is empty on sensors: the heading is within MIS_YAW_ERR at once and the leg
    starts as the turn ends)."""
    sys.path.insert(0, str(ROOT / "tests"))
    from test_tracking_settle import STOPS, _settling

    out = {}
    for k, stop in enumerate(STOPS, start=1):
        _, settle, v_after, d_after = _settling(d, stop)
        out[f"settle_{k}"], out[f"creep_{k}"], out[f"stop_dist_{k}"] = settle, v_after, d_after
    t, yaw, sp = d["t"], np.unwrap(d["yaw"]), np.unwrap(d["sp_yaw"])
    turning = np.nonzero(np.abs(np.diff(sp)) > 1e-9)[0]
    i0, i1 = turning[0], turning[-1] + 1
    after = (t >= t[i1]) & (t <= t[i1] + 3.0)
    out["yaw_overshoot"] = float(np.degrees(np.max(np.sign(sp[i1] - sp[i0]) * (yaw[after] - sp[i1]))))
    return out


FIGURES = [  # (label, key or verdict name, how to pick the worst: max / min / maxabs-dev from a target)
    ("hover alt err max, m", ("hover.plan", "hover: altitude error after the climb settles"), "max"),
    ("hover alt err RMS, m", ("hover.plan", "hover_alt_rms"), "max"),
    ("hover horiz err RMS, m", ("hover.plan", "hover_h_rms"), "max"),
    ("receiver horiz err RMS, m", ("hover.plan", "rx_h_rms"), "min"),
    ("hover horiz / receiver", ("hover.plan", "h_over_rx"), "max"),
    ("circle radius RMS, m", ("circle.plan", "circle: radius error RMS"), "max"),
    ("circle alt peak err, m", ("circle.plan", "circle: altitude peak error"), "max"),
    ("circle speed err, m/s", ("circle.plan", "circle: ground speed error vs 0.5 m/s after the first 5 s"), "max"),
    ("L leg 1 length, m", ("l-flight.plan", "leg 1: length between stops"), 5.0),
    ("L leg 2 length, m", ("l-flight.plan", "leg 2: length between stops"), 5.0),
    ("L leg 1 speed, m/s", ("l-flight.plan", "leg 1: average speed while moving"), 1.0),
    ("L leg 2 speed, m/s", ("l-flight.plan", "leg 2: average speed while moving"), 1.0),
    ("L yaw change, deg", ("l-flight.plan", "yaw change between the legs (left is negative)"), -90.0),
    ("L descent vz max, m/s", ("l-flight.plan", "final descent: vertical speed, max"), "max"),
    ("L descent vz 1 s avg max", ("l-flight.plan", "descent_1s_max"), "max"),
    ("L touchdown, m/s", ("l-flight.plan", "touchdown vertical speed"), "max"),
    ("L descent est vz 1 s err max", ("l-flight.plan", "descent_est_1s_err"), "max"),
    ("L descent worst 1 s at, s", ("l-flight.plan", "descent_worst_at_s"), "max"),
    ("L descent worst 1 s height, m", ("l-flight.plan", "descent_worst_height"), "min"),
    ("L stop 1 settle, s", ("l-flight.plan", "settle_1"), "max"),
    ("L stop 1 creep, m/s", ("l-flight.plan", "creep_1"), "max"),
    ("L stop 1 dist after, m", ("l-flight.plan", "stop_dist_1"), "max"),
    ("L stop 2 settle, s", ("l-flight.plan", "settle_2"), "max"),
    ("L stop 2 creep, m/s", ("l-flight.plan", "creep_2"), "max"),
    ("L stop 2 dist after, m", ("l-flight.plan", "stop_dist_2"), "max"),
    ("L yaw overshoot, deg", ("l-flight.plan", "yaw_overshoot"), "max"),
]
OK_NAMES = ("no crash", "mission completed", "landed and disarmed itself")


def value(run: dict, key: str) -> float:
    if key == "h_over_rx":
        return run["hover_h_rms"] / run["rx_h_rms"] if "rx_h_rms" in run else math.nan
    if key in run:
        return run[key]
    return run["verdicts"].get(key, (math.nan,))[0]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--seeds", type=int, default=20)
    ap.add_argument("--profiles", default="ideal,rtk,default")
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--missions", default=",".join(MISSIONS), help="a subset of " + ",".join(MISSIONS))
    args = ap.parse_args()
    missions = args.missions.split(",")
    profiles = args.profiles.split(",")
    seeds = [0] if args.seeds < 1 else list(range(1, args.seeds + 1))
    jobs = [(m, p, s) for p in profiles for m in missions for s in (seeds if p != "ideal" else [0])]
    with Pool(args.jobs) as pool:
        runs = pool.map(fly_one, jobs, chunksize=1)
    table: dict[str, dict] = {}
    for p in profiles:
        mine = [r for r in runs if r["profile"] == p]
        fig = {}
        for label, (mission, key), worst in FIGURES:
            rs = [r for r in mine if r["mission"] == mission]
            if not rs:
                fig[label] = {"worst": math.nan, "median": math.nan, "worst_seed": None}
                continue
            v = np.array([value(r, key) for r in rs], dtype=float)
            if np.isnan(v).all():
                fig[label] = {"worst": math.nan, "median": math.nan, "worst_seed": None}
                continue
            if isinstance(worst, float):
                i = int(np.nanargmax(np.abs(v - worst)))
            else:
                i = int(np.nanargmax(v) if worst == "max" else np.nanargmin(v))
            fig[label] = {"worst": float(v[i]), "median": float(np.nanmedian(v)), "worst_seed": rs[i]["seed"]}
        fails = [f"{r['mission']} seed {r['seed']}: {n}" for r in mine for n in OK_NAMES
                 if n in r["verdicts"] and not r["verdicts"][n][1]]
        fig["completed, landed, disarmed, no crash"] = f"{len(mine) - len({f.split(':')[0] for f in fails})}/{len(mine)}"
        fig["_failures"] = fails
        table[p] = fig
    n = len(seeds)
    print(f"flight quality on the true state; rtk/default: {n} sensor seeds per mission (worst seed / median); "
          "ideal: one flight; (seed of the worst)")
    print(f"{'figure':30s}" + "".join(f"{p:>26s}" for p in profiles))
    for label, _, _ in FIGURES:
        print(f"{label:30s}" + "".join(f"{table[p][label]['worst']:11.4f} /{table[p][label]['median']:8.4f}"
                                        f" ({table[p][label]['worst_seed']!s:>2s})" for p in profiles))
    key = "completed, landed, disarmed, no crash"
    print(f"{key:30s}" + "".join(f"{table[p][key]:>26s}" for p in profiles))
    for p in profiles:
        for f in table[p]["_failures"]:
            print(f"  {p}: {f}")
    print(json.dumps({"study": "sensing_quality", "seeds": n, "profiles": table}))


if __name__ == "__main__":
    main()
