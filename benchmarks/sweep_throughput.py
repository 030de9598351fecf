"""Throughput of `vfc sweep`: a 200-run hover study (studies/seed001-hover-gusts.toml) on 1 and on 2 workers.

Prints a table, then one JSON line with the same figures.

    python benchmarks/sweep_throughput.py [--runs N]

Both sweeps run in this one invocation, one after the other, as `vfc sweep` subprocesses (1 worker is the
in-process engine, 2 workers the embedded Dask LocalCluster). From each sweep's DIR/sweep.json:
- start-up: reaching the engine and warming its workers (imports, compiled plant), once per sweep;
- flights/s and simulated seconds per wall second over the flying phase (after start-up), and per core;
- overhead: (workers x flying wall time - sum of the runs' own wall time) / sum of the runs' wall time,
  i.e. scheduling, result shipping, journal and table writing;
- speed-up: 2-worker flights/s over 1-worker flights/s.
Targets (issue 10): speed-up >= 1.8, per core >= 300x real time, overhead < 5 %. The machine's load average
is printed too: on a shared machine the second worker may not get a core of its own.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
STUDY = ROOT / "studies" / "seed001-hover-gusts.toml"


def run(spec: Path, out: Path, workers: int) -> dict:
    t0 = time.perf_counter()
    r = subprocess.run([Path(sys.executable).parent / "vfc", "sweep", str(spec), "-o", str(out), "--workers",
                        str(workers), "--quiet", "--no-figures"], capture_output=True, text=True)
    total = time.perf_counter() - t0
    if r.returncode != 0:
        raise SystemExit(f"sweep failed ({r.returncode}): {r.stderr.strip().splitlines()[-1]}")
    st = json.loads((out / "sweep.json").read_text())
    fly_s = st["wall_s"] - st["start_s"]
    rows = [json.loads(line) for line in (out / "runs.jsonl").read_text().splitlines()]
    rtf = [r["sim_time_s"] / r["wall_time_s"] for r in rows if r.get("status") == "ok"]
    return {"workers": workers, "runs": st["flown_now"], "failed": st["failed"], "command_s": total,
            "start_s": st["start_s"], "flying_s": fly_s, "flights_per_s": st["flown_now"] / fly_s,
            "sim_s_per_wall_s": st["run_sim_s"] / fly_s, "per_core_rtf": st["run_sim_s"] / fly_s / workers,
            "per_run_rtf_median": statistics.median(rtf),
            "overhead_pct": 100.0 * (workers * fly_s - st["run_wall_s"]) / st["run_wall_s"],
            "engine": st["engine"]}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--runs", type=int, default=200, help="hover runs per sweep (default 200)")
    args = ap.parse_args()
    load0 = os.getloadavg()[0]
    with tempfile.TemporaryDirectory() as tmp:
        spec = Path(tmp) / "hover.toml"
        text = STUDY.read_text().replace("replicates = 200", f"replicates = {args.runs}")
        spec.write_text(text.replace('"../missions/hover.plan"', json.dumps(str(ROOT / "missions" / "hover.plan"))))
        res = [run(spec, Path(tmp) / f"w{n}", n) for n in (1, 2)]
    load1 = os.getloadavg()[0]
    one, two = res
    speedup = two["flights_per_s"] / one["flights_per_s"]
    print(f"vfc sweep: {args.runs}-run hover study (seed 001 hover, 0.3 m/s gusts), 1 and 2 workers; "
          f"load average {load0:.1f} before, {load1:.1f} after, on {os.cpu_count()} cores")
    print(f"{'figure':44s} {'1 worker':>10s} {'2 workers':>10s} {'target':>10s}")
    rows = [("start-up (engine + warm-up), s", "start_s", "{:10.2f}", ""),
            ("flying phase, s", "flying_s", "{:10.1f}", ""),
            ("flights per second", "flights_per_s", "{:10.3f}", ""),
            ("simulated s per wall s", "sim_s_per_wall_s", "{:10.0f}", ""),
            ("simulated s per wall s, per core", "per_core_rtf", "{:10.0f}", ">= 300"),
            ("per-run real-time factor, median", "per_run_rtf_median", "{:10.0f}", ""),
            ("sweep overhead, % of flying time", "overhead_pct", "{:10.2f}", "< 5"),
            ("whole command incl. Python start, s", "command_s", "{:10.1f}", "")]
    for label, key, fmt, target in rows:
        print(f"{label:44s} {fmt.format(one[key])} {fmt.format(two[key])} {target:>10s}")
    print(f"{'speed-up, 2 workers over 1 (flights/s)':44s} {'':>10s} {speedup:10.2f} {'>= 1.8':>10s}")
    print(json.dumps({"benchmark": "sweep_throughput", "runs": args.runs, "cores": os.cpu_count(),
                      "load_average_before": load0, "load_average_after": load1, "one_worker": one,
                      "two_workers": two, "speedup": speedup,
                      "targets": {"speedup": 1.8, "per_core_rtf": 300, "overhead_pct": 5.0}}))


if __name__ == "__main__":
    main()
