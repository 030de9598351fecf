"""Real-time factor of `vfc fly` (plant + every control loop, no network) and loop jitter when paced.

Prints a table, then one JSON line with the same figures.

    python benchmarks/fly_rtf.py [--repeats N] [--paced-seconds S]

- lockstep: the L mission (missions/l-flight.plan, ~133 s simulated) flown as fast as
  the machine allows, median of N runs; target >= 100x real time.
- paced at 1x: the first S seconds of the hover mission paced to the wall clock; the
  lateness of every scheduler tick against its wall-clock deadline (mean, p99, max)
  and the overruns (ticks later than 2.5 ms); target p99 < 1 ms.
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "tests"))

from conftest import fly_args  # noqa: E402  (the same argument set the tests use)

from vfc.fly import fly  # noqa: E402


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--paced-seconds", type=float, default=10.0)
    args = ap.parse_args()
    fly(fly_args("l-flight.plan", timeout=5.0))  # warm-up: numba cache load, imports
    rtfs, sims, walls = [], [], []
    for _ in range(args.repeats):
        report, _ = fly(fly_args("l-flight.plan"))
        assert all(v["pass"] for v in report["verdicts"])
        rtfs.append(report["realtime_factor"])
        sims.append(report["sim_time_s"])
        walls.append(report["wall_time_s"])
    paced, _ = fly(fly_args("hover.plan", speed=1.0, timeout=args.paced_seconds))
    timing = paced["loop_timing"]
    rtf = statistics.median(rtfs)
    print(f"vfc fly, L mission ({statistics.median(sims):.1f} s simulated), median of {args.repeats} runs")
    print(f"{'figure':40s} {'value':>10s} {'target':>10s}")
    print(f"{'real-time factor, lockstep':40s} {rtf:10.0f}x {'>= 100x':>10s}")
    print(f"{'wall time per mission':40s} {statistics.median(walls):9.2f}s {'':>10s}")
    print(f"{'paced 1x: tick lateness mean':40s} {timing['mean_ms']:8.3f}ms {'':>10s}")
    print(f"{'paced 1x: tick lateness p99':40s} {timing['p99_ms']:8.3f}ms {'< 1 ms':>10s}")
    print(f"{'paced 1x: tick lateness max':40s} {timing['max_ms']:8.3f}ms {'':>10s}")
    print(f"{'paced 1x: overruns (> 2.5 ms late)':40s} {timing['overruns']:10d} {'':>10s}")
    print(f"{'paced 1x: ticks measured':40s} {timing['ticks']:10d} {'':>10s}")
    print(json.dumps({"benchmark": "fly_rtf", "mission": "l-flight.plan", "repeats": args.repeats,
                      "realtime_factor_median": rtf, "realtime_factors": rtfs,
                      "sim_time_s": statistics.median(sims), "wall_time_s_median": statistics.median(walls),
                      "paced_seconds": args.paced_seconds, "paced_lateness_mean_ms": timing["mean_ms"],
                      "paced_lateness_p99_ms": timing["p99_ms"], "paced_lateness_max_ms": timing["max_ms"],
                      "paced_overruns": timing["overruns"], "paced_ticks": timing["ticks"],
                      "targets": {"realtime_factor": 100, "p99_ms": 1.0}}))


if __name__ == "__main__":
    main()
