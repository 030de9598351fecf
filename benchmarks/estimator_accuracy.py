"""Estimator accuracy and consistency over 20 sensor seeds of each seed 001 mission (issue 8, acceptance 2-3).

The same flights and figures as tests/test_estimator_ekf.py, printed as a table, then one JSON line.

    python benchmarks/estimator_accuracy.py [--seeds N]
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np
from scipy.stats import chi2

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from tests.test_estimator_ekf import MISSIONS, fly_truth, pooled, run_seed  # noqa: E402


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--seeds", type=int, default=20)
    args = ap.parse_args()
    n_seeds = args.seeds
    lo, hi = chi2.ppf(0.025, 3 * n_seeds) / n_seeds, chi2.ppf(0.975, 3 * n_seeds) / n_seeds
    out = {}
    for m in MISSIONS:
        truth = fly_truth(m)
        runs = [run_seed(truth, s) for s in range(n_seeds)]
        n = min(len(r["t"]) for r in runs)
        fig = {k: pooled(runs, k) for k in ("att_rms", "vel_rms", "hgt_rms", "hpos_rms", "rx_rms")}
        fig["att_rms_worst_seed"] = max(r["att_rms"] for r in runs)
        fig["att_max"] = max(r["att_max"] for r in runs)
        for b in ("pos", "vel", "att"):
            avg = np.mean([r["nees"][b][:n] for r in runs], axis=0)
            fig[f"nees_{b}_inside"] = float(np.mean((avg > lo) & (avg < hi)))
            fig[f"nees_{b}_mean"] = float(avg.mean())
        fig["pos_h_accuracy_ratio"] = pooled(runs, "err_pos_h") / pooled(runs, "sd_pos_h")
        fig["vel_accuracy_ratio"] = pooled(runs, "err_vel") / pooled(runs, "sd_vel")
        ratios: dict[str, list] = {}
        for r in runs:
            for kind, _, _, _, ratio in r["innovations"]:
                ratios.setdefault(kind.rstrip("012"), []).append(ratio)
        for kind, v in ratios.items():
            v = np.array(v)
            fig[f"ratio_{kind}_mean"] = float(v.mean())
            fig[f"ratio_{kind}_below_1"] = float(np.mean(v < 1.0))
        out[m] = fig
    names = list(out[MISSIONS[0]])
    print(f"default sensors, {n_seeds} seeds per mission, in flight, errors on the true state")
    print(f"{'figure':28s}" + "".join(f"{m:>16s}" for m in MISSIONS))
    for k in names:
        print(f"{k:28s}" + "".join(f"{out[m][k]:16.4f}" for m in MISSIONS))
    print(json.dumps({"benchmark": "estimator_accuracy", "seeds": n_seeds, "nees_interval": [lo, hi],
                      "missions": out}))


if __name__ == "__main__":
    main()
