"""`vfc sweep` on every engine: in-process, the embedded LocalCluster, and a real `dask scheduler` with
two `dask worker` processes on 127.0.0.1. The same spec gives the same table on all three (wall-time
columns apart), and each row is what a direct `vfc fly` of the same run measures."""

import contextlib
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from conftest import fly_args
from vfc.cli import main
from vfc.fly import fly
from vfc.sweep.run import slug
from vfc.sweep.table import read_csv

ROOT = Path(__file__).resolve().parent.parent
BIN = Path(sys.executable).parent
SETPOINT = ROOT / "missions" / "payload-setpoint.plan"

GRID = f"""
[study]
name = "grid-2x3"
mission = "{SETPOINT}"
vehicle = "slung"
seed = 3
[fixed]
load_alpha = 0.0
gust = 0.3
sensors = "ideal"  # airborne starts need perfect sensing
[axes]
load_mass = [0.3, 1.0]
load_beta = [-0.5, -1.571, -3.14]
"""


@pytest.fixture(scope="module")
def spec(tmp_path_factory) -> Path:
    p = tmp_path_factory.mktemp("grid") / "grid.toml"
    p.write_text(GRID)
    return p


@pytest.fixture(scope="module")
def in_process(spec, tmp_path_factory):
    out = tmp_path_factory.mktemp("w1") / "out"
    r = subprocess.run([BIN / "vfc", "sweep", spec, "-o", out, "--workers", "1", "--progress", "--quiet"],
                       capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    return out, r.stderr


def test_in_process_table_has_a_row_per_run_matching_a_direct_fly(in_process):
    out, stderr = in_process
    rows = read_csv(out / "table.csv")
    assert [(float(r["load_mass"]), float(r["load_beta"])) for r in rows] == [
        (m, b) for m in (0.3, 1.0) for b in (-0.5, -1.571, -3.14)]
    assert all(r["status"] == "ok" for r in rows)
    assert len({r["seed"] for r in rows}) == 6  # each run its own gust seed
    r = rows[5]
    report, _ = fly(fly_args(SETPOINT, vehicle="slung", load_mass=1.0, load_angles=(0.0, -3.14), gust=0.3,
                             seed=int(r["seed"])))
    for v in report["verdicts"]:
        assert float(r[slug(v["name"])]) == v["value"], v["name"]
    assert float(r["energy_used_j"]) == report["energy_used_j"]
    # the live progress bar: runs done, failures, flights per second, ETA
    last = stderr.replace("\r", "\n").splitlines()
    assert any("6/6 runs  0 failed" in line and "flights/s" in line and "ETA" in line for line in last)


def test_each_run_records_the_cpu_time_it_cost_and_sweep_json_sums_it(in_process):
    """cpu_time_s: the run's own thread CPU time (what a flight costs a core on a shared machine): positive,
    never above the run's wall time, summed in sweep.json; a timing column, like wall_time_s."""
    out, _ = in_process
    rows = [json.loads(line) for line in (out / "runs.jsonl").read_text().splitlines()]
    assert len(rows) == 6
    for r in rows:
        assert 0.0 < r["cpu_time_s"] <= r["wall_time_s"] + 1e-3
        assert r["sim_time_s"] / r["cpu_time_s"] > 10.0  # flown headless, far faster than real time
    stats = json.loads((out / "sweep.json").read_text())
    assert stats["run_cpu_s"] == pytest.approx(sum(r["cpu_time_s"] for r in rows), rel=1e-9)
    assert "cpu_time_s" not in read_csv(out / "table.csv")[0]
    assert "cpu_time_s" in read_csv(out / "table.csv", drop_wall=False)[0]


def test_embedded_cluster_of_two_workers_gives_the_same_table(spec, in_process, tmp_path):
    out = tmp_path / "out"
    r = subprocess.run([BIN / "vfc", "sweep", spec, "-o", out, "--workers", "2", "--quiet"],
                       capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    assert read_csv(out / "table.csv") == read_csv(in_process[0] / "table.csv")
    import pyarrow.parquet as pq

    table = pq.read_table(out / "table.parquet").to_pylist()
    assert [t["seed"] for t in table] == [int(x["seed"]) for x in read_csv(out / "table.csv")]
    assert "embedded LocalCluster, 2 worker processes" in (out / "summary.md").read_text()


def wait_for(predicate, timeout: float, what: str, proc=None):
    """Poll until predicate() holds; fail after `timeout` s, or at once if `proc` ended first."""
    t_end = time.monotonic() + timeout
    while time.monotonic() < t_end:
        if predicate():
            return
        if proc is not None and proc.poll() is not None:
            raise AssertionError(f"the sweep ended (exit {proc.returncode}) before {what}")
        time.sleep(0.05)
    raise AssertionError(f"timed out waiting for {what}")


@contextlib.contextmanager
def dask_cluster(tmp_path: Path, nworkers: int, env: dict | None = None):
    """A real `dask scheduler` and N `dask worker` processes on 127.0.0.1 (free ports); yields the address.
    Each is stopped, with its children, by process group at the end."""
    from distributed import Client

    sched_file = tmp_path / "scheduler.json"
    procs = []
    quiet = dict(stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True, env=env)
    try:
        procs.append(subprocess.Popen([BIN / "dask", "scheduler", "--host", "127.0.0.1", "--port", "0",
                                       "--no-dashboard", "--scheduler-file", sched_file], **quiet))
        wait_for(lambda: sched_file.exists() and sched_file.stat().st_size > 0, 60, "the scheduler file")
        address = json.loads(sched_file.read_text())["address"]
        assert address.startswith("tcp://127.0.0.1:")
        for _ in range(nworkers):  # one `dask worker` command per worker process, as on separate nodes
            procs.append(subprocess.Popen([BIN / "dask", "worker", "--scheduler-file", sched_file,
                                           "--nthreads", "1", "--host", "127.0.0.1", "--no-dashboard"], **quiet))
        with Client(address, timeout=30) as c:
            c.wait_for_workers(nworkers, timeout=60)
        yield address
    finally:
        for p in reversed(procs):
            try:
                os.killpg(p.pid, signal.SIGTERM)
                p.wait(timeout=20)
            except (ProcessLookupError, subprocess.TimeoutExpired):
                os.killpg(p.pid, signal.SIGKILL)
                p.wait(timeout=10)


def test_external_dask_scheduler_and_workers_give_the_same_table(spec, in_process, tmp_path):
    with dask_cluster(tmp_path, 2) as address:
        out = tmp_path / "out"
        r = subprocess.run([BIN / "vfc", "sweep", spec, "-o", out, "--scheduler", address, "--quiet"],
                           capture_output=True, text=True, timeout=300)
        assert r.returncode == 0, r.stderr
        assert read_csv(out / "table.csv") == read_csv(in_process[0] / "table.csv")
        assert f"cluster at {address}" in (out / "summary.md").read_text()


def test_unreachable_scheduler_is_one_line(spec, tmp_path, capsys):
    import socket

    with socket.socket() as s:  # a port nobody listens on
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    code = main(["sweep", str(spec), "-o", str(tmp_path / "o"), "--scheduler", f"tcp://127.0.0.1:{port}",
                 "--connect-timeout", "2"])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and err[-1].startswith("vfc sweep: --scheduler tcp://127.0.0.1:") and "Traceback" not in err[-1]


def test_summary_reports_pass_rates_and_means_per_axis_and_draws_the_figures(in_process):
    out, _ = in_process
    rows = read_csv(out / "table.csv")
    text = (out / "summary.md").read_text()
    passed = sum(r["all_pass"] == "True" for r in rows)
    assert f"{passed} of 6 runs passed every verdict" in text
    section = text.split("## Against load_mass", 1)[1].split("##", 1)[0]
    for m in ("0.3", "1.0"):
        sel = [r for r in rows if r["load_mass"] == m]
        mean = sum(float(r["swing_max_deg"]) for r in sel) / len(sel)
        rate = 100 * sum(r["all_pass"] == "True" for r in sel) / len(sel)
        line = next(line for line in section.splitlines() if line.startswith(f"| {float(m):.4g} |"))
        assert f"| 3 | {rate:.0f} % |" in line and f"| {mean:.4g} |" in line
    figures = sorted(p.name for p in (out / "figures").iterdir())
    assert "axis_load_mass.png" in figures and "axis_load_beta.png" in figures
    assert any(f.startswith("heatmap_swing_max_deg") for f in figures)  # two grid axes: a heat map
    assert all((out / "figures" / f).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" for f in figures)
