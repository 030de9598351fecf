"""What the sensor profiles allow (vfc.estimator.bound) beside what the EKF achieves (issue 8, acceptance 4 and 6).

For `rtk` and `default`: the floors on the vertical and horizontal velocity error, the horizontal position, and a
second's mean climb rate; what they mean for the L mission (the chance the true speed at rest is >= 1 cm/s at an
instant, the chance a second of the descent breaks the 1 mm/s margin above the plan's 9 mm/s); and the EKF's own
velocity errors in flight (L mission, airborne, sensor seeds 1-2) with their ratios to the floors. Prints a table,
then one JSON line.

    python studies/estimator_floor.py [--seeds 2]
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

SPEED_LIMIT = 0.01  # acceptance 6: below 1 cm/s at a stop
DESCENT_MARGIN = 0.001  # acceptance 4: 1 cm/s against the plan's 9 mm/s


def ekf_errors(profile: str, seeds: range) -> dict[str, float]:
    """The EKF's velocity errors RMS in flight (vertical; horizontal per axis) and its 1 s mean climb-rate error
    in the final descent, over the L mission's given sensor seeds (the estimate the autopilot flies on vs the truth)."""
    from tests.conftest import fly_args
    from vfc.fly import fly

    ev, eh, e1 = [], [], []
    for seed in seeds:
        _, flight = fly(fly_args("l-flight.plan", sensors=profile, seed=seed))
        d = {k: np.asarray(v) for k, v in flight.trace.as_dict().items()}
        air = d["z"] < -0.3
        ev.append((d["est_vz"] - d["vz"])[air])
        eh += [(d["est_vx"] - d["vx"])[air], (d["est_vy"] - d["vy"])[air]]
        n = round(1.0 / (d["t"][1] - d["t"][0]))
        mean_err = np.convolve(d["est_vz"] - d["vz"], np.ones(n) / n, mode="valid")
        land = max(e.seq for e in flight.ap.events if e.kind == "mission_current")  # the NAV_LAND item
        t_land = next(e.t for e in flight.ap.events if e.kind == "mission_current" and e.seq == land)
        descent = (d["t"][n - 1:] - 1.0 >= t_land) & air[n - 1:]  # whole seconds of the final descent
        e1.append(mean_err[descent])

    def rms(xs):
        return float(np.sqrt(np.mean(np.concatenate(xs) ** 2)))

    return {"v": rms(ev), "h": rms(eh), "mean_1s": rms(e1)}


def floors(profile: str) -> dict[str, float]:
    """The profile's floors and what they mean for acceptance 4 and 6."""
    from sim.sensors.config import PROFILES
    from vfc.estimator.bound import (
        P_POS,
        horizontal_floor,
        mean_climb_rate_floor,
        p_exceeds,
        p_speed_at_least,
        vertical_floor,
    )

    cfg = PROFILES[profile]
    v, h, m = vertical_floor(cfg), horizontal_floor(cfg), mean_climb_rate_floor(cfg)
    return {"v": v, "h": h, "pos_h": horizontal_floor(cfg, P_POS), "mean_1s": m,
            "speed_rms_3d": float(np.sqrt(2 * h * h + v * v)), "p_speed_1cm": p_speed_at_least(SPEED_LIMIT, (h, h, v)),
            "p_second_over_margin": p_exceeds(DESCENT_MARGIN, m)}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--seeds", type=int, default=2, help="sensor seeds of the L mission per profile (default 2)")
    args = ap.parse_args()
    out = {}
    for name in ("rtk", "default"):
        f, e = floors(name), ekf_errors(name, range(1, args.seeds + 1))
        out[name] = {"floor": f, "ekf": e, "ratio_v": e["v"] / f["v"], "ratio_h": e["h"] / f["h"]}
    rows = [("floor: vertical velocity, mm/s", lambda r: 1e3 * r["floor"]["v"]),
            ("floor: horizontal velocity per axis, mm/s", lambda r: 1e3 * r["floor"]["h"]),
            ("floor: horizontal position per axis, m", lambda r: r["floor"]["pos_h"]),
            ("floor: 1 s mean climb rate (smoother), mm/s", lambda r: 1e3 * r["floor"]["mean_1s"]),
            ("floor: 3D speed RMS at rest, mm/s", lambda r: 1e3 * r["floor"]["speed_rms_3d"]),
            ("P(speed >= 1 cm/s) at an instant, at least", lambda r: r["floor"]["p_speed_1cm"]),
            ("P(a second's mean > plan + 1 mm/s), at least", lambda r: r["floor"]["p_second_over_margin"]),
            ("EKF: vertical velocity error RMS, mm/s", lambda r: 1e3 * r["ekf"]["v"]),
            ("EKF: horizontal velocity error RMS, mm/s", lambda r: 1e3 * r["ekf"]["h"]),
            ("EKF: 1 s mean climb-rate error RMS, mm/s", lambda r: 1e3 * r["ekf"]["mean_1s"]),
            ("EKF / floor: vertical, horizontal", lambda r: f"{r['ratio_v']:.3f}, {r['ratio_h']:.3f}")]
    print(f"{'figure':48s} {'rtk':>14s} {'default':>14s}")
    for label, get in rows:
        cells = [get(out[n]) for n in ("rtk", "default")]
        print(f"{label:48s} " + " ".join(f"{c:>14}" if isinstance(c, str) else f"{c:14.4g}" for c in cells))
    print(json.dumps({"study": "estimator_floor", "seeds": args.seeds, "profiles": out}))


if __name__ == "__main__":
    main()
