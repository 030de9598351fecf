"""The payload missions on sensors over N sensor seeds (issue 8, acceptance 5), figures on the true state.

Each payload mission (payload-setpoint, payload-ellipse) flies with `--vehicle slung` from the ground, as every
flight on sensors does: the estimator aligns at rest with the load lying beside the vehicle, the take-off lifts
the load when the cable goes taut (the snatch clips the accelerometer). Per flight: the mission's own verdicts,
the take-off's worst estimate errors after the snatch (height and vertical speed, estimate minus truth, from 1 s
after the cable went taut to the end of the climb), the EKF resets and the last touchdown's true speed. Prints one
row per flight, a summary per (mission, profile), then one JSON line.

    python studies/sensing_payload.py [--seeds N] [--profiles rtk,default] [--missions setpoint,ellipse] [--jobs 1]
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

MISSIONS = {"setpoint": "payload-setpoint.plan", "ellipse": "payload-ellipse.plan"}
REQUIRED = ("no crash", "mission completed", "landed and disarmed itself")


def fly_one(job: tuple[str, str, int]) -> dict:
    """One flight from the ground on `profile`: verdicts by name and the snatch figures."""
    from tests.conftest import fly_args
    from vfc.fly import fly

    mission, profile, seed = job
    report, flight = fly(fly_args(mission, vehicle="slung", sensors=profile, seed=seed, timeout=600.0))
    return {"mission": mission, "profile": profile, "seed": seed, **snatch_figures(flight),
            "verdicts": {v["name"]: (v["value"], bool(v["pass"])) for v in report["verdicts"]},
            "t_end": round(float(flight.t), 2)}


def snatch_figures(flight) -> dict:
    """When the cable first went taut (the load leaves the ground), and the estimate's worst height and vertical
    speed errors from 1 s after that to 5 s after it; the EKF's reset count; the true descent speed at the
    vehicle's last touchdown."""
    d = flight.trace.as_dict()
    t = d["t"]
    out = {"taut_t": math.nan, "dz_max": math.nan, "dvz_max": math.nan, "resets": 0}
    s = flight.sensing
    if s is not None:
        out["resets"] = s.ekf.status.resets
    r = np.stack([d["load_x"] - d["x"], d["load_y"] - d["y"], d["load_z"] - d["z"]])
    length = flight.plant.vehicle.load.cable_length
    taut = np.flatnonzero((np.linalg.norm(r, axis=0) >= length - 1e-3) & (d["armed"] > 0))
    if len(taut) and "est_z" in d:
        t0 = t[taut[0]]
        w = (t >= t0 + 1.0) & (t <= t0 + 5.0)
        out["taut_t"] = round(float(t0), 2)
        out["dz_max"] = round(float(np.max(np.abs(d["est_z"][w] - d["z"][w]))), 4)
        out["dvz_max"] = round(float(np.max(np.abs(d["est_vz"][w] - d["vz"][w]))), 4)
    out["touchdown"] = round(float(flight.touchdown_speed), 3)
    return out


def ok(row: dict) -> bool:
    """Completion, landing, disarm and no crash: the issue's acceptance 5 for a shipped mission."""
    return all(row["verdicts"].get(name, (None, False))[1] for name in REQUIRED)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=20)
    ap.add_argument("--first-seed", type=int, default=0)
    ap.add_argument("--profiles", default="rtk,default")
    ap.add_argument("--missions", default="setpoint,ellipse",
                    help="setpoint, ellipse, or any missions/NAME.plan flown on the slung vehicle")
    ap.add_argument("--jobs", type=int, default=1)
    a = ap.parse_args(argv)
    jobs = [(MISSIONS.get(m, f"{m}.plan"), p, s) for m in a.missions.split(",") for p in a.profiles.split(",")
            for s in range(a.first_seed, a.first_seed + a.seeds)]
    with Pool(a.jobs) if a.jobs > 1 else _Serial() as pool:
        rows = list(pool.imap(fly_one, jobs))
    print(f"{'mission':22s} {'profile':8s} {'seed':>4s} {'ok':>3s} {'t_end':>7s} {'taut_t':>6s} {'|dz|max':>8s} "
          f"{'|dvz|max':>8s} {'resets':>6s} {'td m/s':>6s}  failed verdicts")
    for r in rows:
        bad = [f"{k}={v[0]}" for k, v in r["verdicts"].items() if not v[1]]
        print(f"{r['mission']:22s} {r['profile']:8s} {r['seed']:4d} {'yes' if ok(r) else 'NO':>3s} {r['t_end']:7.1f} "
              f"{r['taut_t']:6.2f} {r['dz_max']:8.3f} {r['dvz_max']:8.3f} {r['resets']:6d} {r['touchdown']:6.3f}  {'; '.join(bad)}")
    summary = {}
    print()
    for m in dict.fromkeys(r["mission"] for r in rows):
        for p in dict.fromkeys(r["profile"] for r in rows):
            sel = [r for r in rows if r["mission"] == m and r["profile"] == p]
            if not sel:
                continue
            n_ok = sum(ok(r) for r in sel)
            dz = max(r["dz_max"] for r in sel)
            dvz = max(r["dvz_max"] for r in sel)
            verdict_fails: dict[str, int] = {}
            for r in sel:
                for k, v in r["verdicts"].items():
                    if not v[1]:
                        verdict_fails[k] = verdict_fails.get(k, 0) + 1
            summary[f"{m}/{p}"] = {"ok": n_ok, "n": len(sel), "dz_max": dz, "dvz_max": dvz,
                                   "verdict_fails": verdict_fails}
            print(f"{m:22s} {p:8s} complete+landed+disarmed, no crash: {n_ok}/{len(sel)}; worst |dz| {dz:.3f} m, "
                  f"|dvz| {dvz:.3f} m/s (1-5 s after the cable went taut); failing verdicts: {verdict_fails or 'none'}")
    print(json.dumps(summary))
    return 0 if all(ok(r) for r in rows) else 1


class _Serial:
    def __enter__(self):
        return self

    def __exit__(self, *exc):
        return False

    imap = staticmethod(map)


if __name__ == "__main__":
    sys.exit(main())
