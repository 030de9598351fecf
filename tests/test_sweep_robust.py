"""Nothing lost, nothing twice: a worker process SIGKILLed mid-study, a run that raises, a sweep interrupted
and resumed. Both studies end with the same table as each other."""

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import psutil
import pytest

from test_sweep_engine import dask_cluster, wait_for  # noqa: I001  (the real-cluster helpers)
from vfc.sweep.spec import load_study
from vfc.sweep.table import read_csv

ROOT = Path(__file__).resolve().parent.parent
BIN = Path(sys.executable).parent
SETPOINT = ROOT / "missions" / "payload-setpoint.plan"

STUDY = f"""
[study]
name = "robust"
mission = "{SETPOINT}"
vehicle = "slung"
[fixed]
load_alpha = 0.0
sensors = "ideal"  # airborne starts need perfect sensing
[axes]  # 15 runs of 0.1-0.2 s: a kill or a Ctrl-C after the first few lands mid-study with a second to spare
load_mass = [0.3, 0.6, 1.0]
load_beta = [-0.5, -1.0, -1.571, -2.3, -3.14]
[[cases]]
name = "unflyable"
mission = "unsupported.waypoints"
load_mass = 0.5
load_beta = -1.0
"""
# a mission file that parses but that the autopilot refuses when the run sets it up (vfc fly exits 2)
UNSUPPORTED = ("QGC WPL 110\n0\t1\t0\t16\t0\t0\t0\t0\t47.397742\t8.545594\t488.0\t1\n"
               "1\t0\t3\t22\t0\t0\t0\t0\t47.397742\t8.545594\t1.0\t1\n"
               "2\t0\t3\t31000\t0\t0\t0\t0\t0\t0\t0\t1\n")


@pytest.fixture(scope="module")
def spec(tmp_path_factory) -> Path:
    p = tmp_path_factory.mktemp("robust") / "robust.toml"
    p.write_text(STUDY)
    (p.parent / "unsupported.waypoints").write_text(UNSUPPORTED)
    return p


def journal_lines(out: Path) -> list[dict]:
    path = out / "runs.jsonl"
    if not path.exists():
        return []
    return [json.loads(line) for line in path.read_text().splitlines(keepends=True) if line.endswith("\n")]


def stop(proc):
    if proc.poll() is None:
        proc.kill()
    proc.wait(timeout=30)


def check_complete(spec: Path, out: Path) -> list[dict]:
    """Every run of the spec exactly once in the journal and the table, in run order."""
    study = load_study(spec)
    lines = journal_lines(out)
    assert sorted(r["key"] for r in lines) == sorted(r.key for r in study.runs)  # none lost, none twice
    rows = read_csv(out / "table.csv")
    assert [int(r["index"]) for r in rows] == list(range(len(study.runs)))
    bad = [r for r in rows if r["status"] != "ok"]
    assert [r["case"] for r in bad] == ["unflyable"]
    assert bad[0]["error"].startswith("FlyError: ")
    assert bad[0]["error"].endswith("mission refused: item 1: command 31000 is not supported")
    return rows


@pytest.fixture(scope="module")
def killed_worker(spec, tmp_path_factory):
    """The study on 2 workers, one worker process SIGKILLed while it flies."""
    out = tmp_path_factory.mktemp("kill") / "out"
    proc = subprocess.Popen([BIN / "vfc", "sweep", spec, "-o", out, "--workers", "2", "--quiet"],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        wait_for(lambda: len(journal_lines(out)) >= 2, 120, "two finished runs", proc)
        workers = [c for c in psutil.Process(proc.pid).children()
                   if "spawn_main" in " ".join(c.cmdline())]
        assert len(workers) == 2, [c.cmdline() for c in psutil.Process(proc.pid).children()]
        done_before = len(journal_lines(out))
        os.kill(workers[0].pid, signal.SIGKILL)
        _, stderr = proc.communicate(timeout=240)
    finally:
        stop(proc)
    return out, proc.returncode, stderr, done_before


def test_killed_worker_loses_no_run_and_duplicates_none(spec, killed_worker):
    out, code, stderr, done_before = killed_worker
    assert done_before < len(load_study(spec).runs)  # it really died mid-study
    assert code == 1, stderr  # 1: one run (the unflyable case) failed
    check_complete(spec, out)


def test_interrupted_sweep_resumes_flying_only_the_missing_runs(spec, killed_worker, tmp_path):
    out = tmp_path / "out"
    cmd = [BIN / "vfc", "sweep", spec, "-o", out, "--workers", "1", "--quiet", "--no-figures"]  # (journal and table)
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        wait_for(lambda: len(journal_lines(out)) >= 3, 120, "three finished runs", proc)
        proc.send_signal(signal.SIGINT)
        _, stderr = proc.communicate(timeout=60)
    finally:
        stop(proc)
    assert proc.returncode == 130 and "--resume" in stderr, stderr
    done = journal_lines(out)
    total = len(load_study(spec).runs)
    assert 3 <= len(done) < total
    assert len(read_csv(out / "table.csv")) == len(done)  # the table holds what finished
    with open(out / "runs.jsonl", "a") as fh:  # a line cut short, as a kill during a write leaves it
        fh.write('{"index": 9, "key": "')
    again = subprocess.run(cmd, capture_output=True, text=True, timeout=60)
    assert again.returncode == 2 and "--resume" in again.stderr  # never overwrites a sweep
    resumed = subprocess.run(cmd + ["--resume"], capture_output=True, text=True, timeout=240)
    assert resumed.returncode == 1, resumed.stderr
    assert f"{total} runs, {len(done)} already in" in resumed.stderr
    assert f"{total - len(done)} to fly" in resumed.stderr
    lines = journal_lines(out)
    assert lines[:len(done)] == done and len(lines) == total  # flew only the missing ones
    rows = check_complete(spec, out)
    # and the table is the one the uninterrupted, worker-killed study wrote
    assert rows == read_csv(killed_worker[0] / "table.csv")
    again = subprocess.run(cmd + ["--resume"], capture_output=True, text=True, timeout=60)
    assert again.returncode == 1 and f"{total} already in" in again.stderr and len(journal_lines(out)) == total


def test_a_run_whose_worker_keeps_dying_is_retried_a_bounded_number_of_times_then_a_failed_row(tmp_path):
    """A real cluster (scheduler allowed-failures = 1: two deaths; worker-saturation 1.0 as vfc's embedded
    cluster); the test SIGKILLs whichever worker process is flying the victim run, as an out-of-memory
    killer would; the other run is unharmed."""
    from distributed import Client

    spec = tmp_path / "two.toml"  # two hovers of about a second each: time to catch the first in flight
    spec.write_text(f'[study]\nmission = "{ROOT / "missions" / "hover.plan"}"\n[fixed]\ndrag = 0.25\nsensors = "ideal"\n'
                    f'[axes]\ngust = [0.0, 0.5]\n')
    study = load_study(spec)
    victim = study.runs[0]
    env = dict(os.environ, DASK_DISTRIBUTED__SCHEDULER__ALLOWED_FAILURES="1",
               DASK_DISTRIBUTED__SCHEDULER__WORKER_SATURATION="1.0")  # as vfc's embedded cluster
    with dask_cluster(tmp_path, 1, env=env) as address, Client(address, timeout=30) as c:
        out = tmp_path / "out"
        sweep = subprocess.Popen([BIN / "vfc", "sweep", spec, "-o", out, "--scheduler", address, "--quiet"],
                                 stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        try:
            kills = 0
            t_end = time.monotonic() + 180
            while sweep.poll() is None and time.monotonic() < t_end:
                # the worker flying the victim alone: a death counts against every task processing on the
                # worker, and the other run may be assigned there for a moment too
                busy = [w for w, keys in c.processing().items() if list(keys) == [f"vfc-run-{victim.key}"]]
                if busy:
                    pid = c.run(os.getpid, workers=busy)[busy[0]]
                    time.sleep(0.1)  # inside the flight
                    os.kill(pid, signal.SIGKILL)
                    kills += 1
                    wait_for(lambda: busy[0] not in c.scheduler_info()["workers"], 30, "the worker to go")
                time.sleep(0.05)
            _, stderr = sweep.communicate(timeout=60)
        finally:
            stop(sweep)
    assert sweep.returncode == 1, stderr
    assert kills == 2  # allowed-failures = 1: the second death ends the retries
    rows = read_csv(out / "table.csv")
    assert [r["status"] for r in rows] == ["error", "ok"]
    assert rows[0]["error"].startswith("worker process died running this (KilledWorker")
    assert len(journal_lines(out)) == 2
