"""Throughput of `vfc sweep`: a 200-run hover study (studies/seed001-hover-gusts.toml) on 1 and on 2 workers,
and the seed 001 missions (hover, circle, L) with ideal sensing over gust seeds.

Prints a table, then one JSON line with the same figures.

    python benchmarks/sweep_throughput.py [--runs N] [--mission-runs N]

Every sweep runs in this one invocation, one after the other, as `vfc sweep` subprocesses (1 worker is the
in-process engine, 2 workers the embedded Dask LocalCluster). From each sweep's DIR/sweep.json:
- start-up: reaching the engine and warming its workers (imports, compiled plant), once per sweep;
- flights/s and simulated seconds per wall second over the flying phase (after start-up), and per core;
- per core on CPU time: the runs' simulated seconds over the CPU seconds their threads used (each row's
  cpu_time_s). On a machine other jobs share, a worker's wall time counts their turns on its core too;
  the CPU time is what the flights cost a core;
- overhead: (workers x flying wall time - sum of the runs' own wall time) / sum of the runs' wall time,
  i.e. scheduling, result shipping, journal and table writing;
- speed-up: 2-worker flights/s over 1-worker flights/s.
The missions sweep (axes.mission = hover, circle, L; each with --mission-runs gust seeds at the hover study's
0.3 m/s RMS and 0.25 N/(m/s) drag, --sensors ideal) gives each mission's real-time factor per run, median
on wall and on CPU time: whether the hover study stands for all three.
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
MISSIONS = ("hover.plan", "circle.plan", "l-flight.plan")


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
    ok = [r for r in rows if r.get("status") == "ok"]
    rtf = [r["sim_time_s"] / r["wall_time_s"] for r in ok]
    return {"workers": workers, "runs": st["flown_now"], "failed": st["failed"], "command_s": total,
            "start_s": st["start_s"], "flying_s": fly_s, "flights_per_s": st["flown_now"] / fly_s,
            "sim_s_per_wall_s": st["run_sim_s"] / fly_s, "per_core_rtf": st["run_sim_s"] / fly_s / workers,
            "per_core_rtf_cpu": st["run_sim_s"] / st["run_cpu_s"],
            "per_run_rtf_median": statistics.median(rtf),
            "overhead_pct": 100.0 * (workers * fly_s - st["run_wall_s"]) / st["run_wall_s"],
            "engine": st["engine"], "rows": ok}


def missions_spec(runs: int) -> str:
    """The seed 001 missions with ideal sensing, `runs` gust seeds each, as the hover study flies them."""
    paths = ", ".join(json.dumps(str(ROOT / "missions" / m)) for m in MISSIONS)
    return (f'[study]\nname = "seed001-missions-gusts"\nvehicle = "f450"\nseed = 1\nreplicates = {runs}\n'
            f'[fixed]\ndrag = 0.25\ngust = 0.3\nsensors = "ideal"\n[axes]\nmission = [{paths}]\n')


def per_mission(rows: list[dict]) -> dict:
    out = {}
    for m in MISSIONS:
        mine = [r for r in rows if Path(str(r["inputs"]["mission"])).name == m]
        out[m] = {"runs": len(mine), "sim_time_s": statistics.median(r["sim_time_s"] for r in mine),
                  "rtf_median": statistics.median(r["sim_time_s"] / r["wall_time_s"] for r in mine),
                  "rtf_cpu_median": statistics.median(r["sim_time_s"] / r["cpu_time_s"] for r in mine),
                  "all_pass": sum(bool(r["all_pass"]) for r in mine)}
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--runs", type=int, default=200, help="hover runs per sweep (default 200)")
    ap.add_argument("--mission-runs", type=int, default=5,
                    help="gust seeds per mission in the missions sweep, on 1 worker (default 5; 0 skips it)")
    args = ap.parse_args()
    load0 = os.getloadavg()[0]
    with tempfile.TemporaryDirectory() as tmp:
        spec = Path(tmp) / "hover.toml"
        text = STUDY.read_text().replace("replicates = 200", f"replicates = {args.runs}")
        spec.write_text(text.replace('"../missions/hover.plan"', json.dumps(str(ROOT / "missions" / "hover.plan"))))
        res = [run(spec, Path(tmp) / f"w{n}", n) for n in (1, 2)]
        missions = None
        if args.mission_runs > 0:
            mspec = Path(tmp) / "missions.toml"
            mspec.write_text(missions_spec(args.mission_runs))
            missions = per_mission(run(mspec, Path(tmp) / "missions", 1)["rows"])
    load1 = os.getloadavg()[0]
    one, two = res
    speedup = two["flights_per_s"] / one["flights_per_s"]
    print(f"vfc sweep: {args.runs}-run hover study (seed 001 hover, 0.3 m/s gusts), 1 and 2 workers; "
          f"load average {load0:.1f} before, {load1:.1f} after, on {os.cpu_count()} cores")
    print(f"{'figure':47s} {'1 worker':>10s} {'2 workers':>10s} {'target':>10s}")
    rows = [("start-up (engine + warm-up), s", "start_s", "{:10.2f}", ""),
            ("flying phase, s", "flying_s", "{:10.1f}", ""),
            ("flights per second", "flights_per_s", "{:10.3f}", ""),
            ("simulated s per wall s", "sim_s_per_wall_s", "{:10.0f}", ""),
            ("simulated s per wall s, per core", "per_core_rtf", "{:10.0f}", ">= 300"),
            ("simulated s per CPU s of the flights, per core", "per_core_rtf_cpu", "{:10.0f}", ">= 300"),
            ("per-run real-time factor, median", "per_run_rtf_median", "{:10.0f}", ""),
            ("sweep overhead, % of flying time", "overhead_pct", "{:10.2f}", "< 5"),
            ("whole command incl. Python start, s", "command_s", "{:10.1f}", "")]
    for label, key, fmt, target in rows:
        print(f"{label:47s} {fmt.format(one[key])} {fmt.format(two[key])} {target:>10s}")
    print(f"{'speed-up, 2 workers over 1 (flights/s)':47s} {'':>10s} {speedup:10.2f} {'>= 1.8':>10s}")
    if missions:
        print(f"seed 001 missions, --sensors ideal, 0.3 m/s gusts, {args.mission_runs} gust seeds each, 1 worker")
        print(f"{'mission':47s} {'sim s':>10s} {'RTF wall':>10s} {'RTF CPU':>10s} {'all pass':>10s}")
        for m, f in missions.items():
            print(f"{m:47s} {f['sim_time_s']:10.1f} {f['rtf_median']:10.0f} {f['rtf_cpu_median']:10.0f} "
                  f"{f['all_pass']:>6d}/{f['runs']:<3d}")
    for r in res:
        del r["rows"]
    print(json.dumps({"benchmark": "sweep_throughput", "runs": args.runs, "cores": os.cpu_count(),
                      "load_average_before": load0, "load_average_after": load1, "one_worker": one,
                      "two_workers": two, "speedup": speedup, "missions": missions,
                      "targets": {"speedup": 1.8, "per_core_rtf": 300, "overhead_pct": 5.0}}))


if __name__ == "__main__":
    main()
