"""`vfc sweep SPEC.toml`: expand a study, fly its runs in parallel, write the table, summary and figures."""

from __future__ import annotations

import argparse
import json
import os
import shutil
import sys
import time
from pathlib import Path

from cliutil.ctrlc import HeldCtrlC

from .spec import SpecError, load_study, vfc_version
from .table import CSV, JOURNAL, PARQUET, Journal, write_tables

TABLE_EVERY_S = 5.0  # rewrite table.csv/.parquet from the journal this often while runs finish


class ProgressBar:
    """Runs done, failures, flights per second and ETA on one line of stderr (a terminal, or forced)."""

    def __init__(self, total: int, done: int, enabled: bool, stream=sys.stderr):
        self.total, self.done, self.failed = total, done, 0
        self.start_done = done
        self.enabled, self.stream = enabled, stream
        self.t0 = time.perf_counter()
        self.last = 0.0

    def update(self, rows: list[dict]) -> None:
        self.done += len(rows)
        self.failed += sum(r.get("status") != "ok" for r in rows)
        now = time.perf_counter()
        if self.enabled and (now - self.last >= 0.1 or self.done == self.total):
            self.last = now
            self.stream.write("\r" + self.line(now))
            self.stream.flush()

    def rate(self, now: float | None = None) -> float:
        dt = (now or time.perf_counter()) - self.t0
        return (self.done - self.start_done) / dt if dt > 0 else 0.0

    def line(self, now: float) -> str:
        rate = self.rate(now)
        left = self.total - self.done
        eta = f"{int(left / rate) // 60}:{int(left / rate) % 60:02d}" if rate > 0 else "?"
        n = 24
        fill = int(n * self.done / max(self.total, 1))
        return (f"[{'#' * fill}{'-' * (n - fill)}] {self.done}/{self.total} runs  {self.failed} failed  "
                f"{rate:.2f} flights/s  ETA {eta}  ")

    def close(self) -> None:
        if self.enabled:
            self.stream.write("\n")
            self.stream.flush()


def _check_dir(out: Path, resume: bool) -> str | None:
    journal = out / JOURNAL
    if journal.exists() and journal.stat().st_size and not resume:
        return f"{out} holds a sweep already ({journal}); add --resume to continue it, or choose another -o"
    if out.exists() and not out.is_dir():
        return f"-o {out}: not a directory"
    return None


def sweep(args: argparse.Namespace, out_stream=sys.stdout) -> int:
    t_start = time.perf_counter()
    try:
        study = load_study(args.spec)
    except SpecError as exc:
        print(f"vfc sweep: {exc}", file=sys.stderr)
        return 2
    if args.workers is not None and args.scheduler:
        print("vfc sweep: --workers and --scheduler: choose one (a cluster has its own workers)",
              file=sys.stderr)
        return 2
    if args.workers is not None and args.workers < 1:
        print(f"vfc sweep: --workers: {args.workers} must be at least 1", file=sys.stderr)
        return 2
    out = Path(args.output or f"sweep-{Path(args.spec).stem}")
    problem = _check_dir(out, args.resume)
    if problem:
        print(f"vfc sweep: {problem}", file=sys.stderr)
        return 2
    out.mkdir(parents=True, exist_ok=True)
    shutil.copyfile(args.spec, out / "study.toml")
    journal = Journal(out)
    keys = {r.key for r in study.runs}
    results = {r["key"]: r for r in journal.read() if r.get("key") in keys}
    from .run import Task

    tasks = [Task(r.index, r.key, study.kind, r.args) for r in study.runs if r.key not in results]
    print(f"vfc sweep: {study.name}: {len(study.runs)} runs"
          + (f", {len(results)} already in {out / JOURNAL}, {len(tasks)} to fly" if results else ""),
          file=sys.stderr)
    bar = ProgressBar(len(study.runs), len(results), args.progress or sys.stderr.isatty())
    last_table = [time.perf_counter()]
    flown = [0]
    flown_keys: set[str] = set()

    run_of = {r.key: r for r in study.runs}

    def on_rows(rows: list[dict]) -> None:
        for row in rows:
            row["inputs"] = run_of[row["key"]].inputs
            row["vfc_version"] = vfc_version()
        with HeldCtrlC() as held:  # (a finished run goes into the journal and the results together: an
            journal.append(rows)  # interrupted sweep's table holds exactly what its journal does)
            for row in rows:
                results[row["key"]] = row
        if held.pressed:
            raise KeyboardInterrupt
        flown[0] += len(rows)
        flown_keys.update(r["key"] for r in rows)
        bar.update(rows)
        if time.perf_counter() - last_table[0] > TABLE_EVERY_S:
            write_tables(out, study, results)
            last_table[0] = time.perf_counter()

    info = None
    interrupted = False
    workers = args.workers if args.workers is not None else (None if args.scheduler else os.cpu_count() or 1)
    t_fly = time.perf_counter()
    try:
        if tasks:
            from . import engine

            if workers == 1:
                info = engine.run_in_process(tasks, study.batch, on_rows)
            else:
                info = engine.run_on_dask(tasks, study.batch, on_rows, workers=workers,
                                          scheduler=args.scheduler, connect_timeout=args.connect_timeout)
    except KeyboardInterrupt:
        interrupted = True
    except ConnectionError as exc:
        bar.close()
        print(f"vfc sweep: {exc}", file=sys.stderr)
        return 2
    finally:
        journal.close()
    fly_wall = time.perf_counter() - t_fly
    bar.close()
    rows = write_tables(out, study, results)
    failed = sum(r.get("status") != "ok" for r in rows)
    if interrupted:
        print(f"vfc sweep: interrupted: {len(rows)} of {len(study.runs)} runs in {out / CSV}; "
              f"run the same command with --resume to fly the rest", file=sys.stderr)
        return 130
    stats = {"runs": len(study.runs), "flown_now": flown[0], "failed": failed, "wall_s": fly_wall,
             "engine": info.where if info else "none (every run was already done)",
             "workers": info.workers if info else 0, "start_s": info.start_s if info else 0.0,
             "total_s": time.perf_counter() - t_start}
    now = [r for r in rows if r["key"] in flown_keys]
    stats["run_wall_s"] = sum(r.get("wall_time_s") or 0.0 for r in now)
    stats["run_cpu_s"] = sum(r.get("cpu_time_s") or 0.0 for r in now)
    stats["run_sim_s"] = sum(r.get("sim_time_s") or 0.0 for r in now if r.get("status") == "ok")
    (out / "sweep.json").write_text(json.dumps(stats, indent=1) + "\n")
    from .summary import write_summary

    text = write_summary(out, study, rows, stats, figures=not args.no_figures)
    if not args.quiet:
        print(text, file=out_stream)
    print(f"vfc sweep: {len(rows)} runs ({failed} failed) in {out / CSV}, {out / PARQUET}, "
          f"{out / 'summary.md'}", file=sys.stderr)
    return 1 if failed else 0


def register(sub) -> None:
    p = sub.add_parser(
        "sweep", help="fly a study (grid, list, random or Latin-hypercube axes) on every core or a cluster",
        description="Expand a TOML study spec into runs, each with its own derived seed, fly them headless "
                    "in parallel (an embedded Dask LocalCluster by default, --workers 1 in this process, "
                    "--scheduler for a running cluster), and write a row per run to DIR/table.csv and "
                    "DIR/table.parquet (journal DIR/runs.jsonl, written as runs finish), DIR/summary.md and "
                    "DIR/figures/. Runs fly `vfc fly`'s defaults for what the spec does not set: the "
                    "`default` sensor profile unless it sets sensors (or VFC_SENSORS). Exit 0 when every run "
                    "ran, 1 when a run failed (its row holds the error), "
                    "2 for a bad spec or option (one line naming the key), 130 when interrupted "
                    "(--resume flies the rest). See docs/sweeps.md.")
    p.add_argument("spec", type=Path, help="study spec (TOML), e.g. studies/seed000-payload.toml")
    p.add_argument("-o", "--output", type=Path, metavar="DIR",
                   help="output folder (default sweep-<spec name>)")
    p.add_argument("--workers", type=int, metavar="N",
                   help="worker processes of the embedded cluster (default: one per core); 1 runs in-process")
    p.add_argument("--scheduler", metavar="ADDRESS",
                   help="use a running Dask cluster: tcp://HOST:PORT or a scheduler JSON file")
    p.add_argument("--connect-timeout", type=float, default=30.0, metavar="S",
                   help="how long to wait for --scheduler and its first worker (default 30 s)")
    p.add_argument("--resume", action="store_true",
                   help="continue a sweep in DIR: fly only the runs missing from its journal "
                        "(keyed by a hash of each run's inputs and the vfc version)")
    p.add_argument("--progress", action="store_true",
                   help="show the progress bar even when not on a terminal")
    p.add_argument("--no-figures", action="store_true", help="skip the PNG figures")
    p.add_argument("--quiet", action="store_true", help="do not print the summary")
    p.set_defaults(func=sweep)
