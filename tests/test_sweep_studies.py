"""The shipped studies: seed 000's payload grid reproduces, cell for cell, what a direct `vfc fly` measures for
the cases the README names, and prints the mass x angle x damping table; seed 002's Monte Carlo error matches
w_pos + w_vel t within the Monte Carlo standard error."""

import csv
import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq
import pytest

from ground.verdicts import all_passed
from vfc import openloop
from vfc.sweep.run import late_swing_in_air
from vfc.sweep.spec import load_study
from vfc.sweep.summary import openloop_stats

ROOT = Path(__file__).resolve().parent.parent
BIN = Path(sys.executable).parent
STUDIES = ROOT / "studies"
SETTLE = "set_point_time_until_the_swing_stays_under_5_deg"
FINAL = "set_point_final_position_error"


def sweep(spec: Path, out: Path) -> str:
    r = subprocess.run([BIN / "vfc", "sweep", spec, "-o", out, "--workers", "2", "--no-figures"],
                       capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stderr
    return r.stdout


@pytest.fixture(scope="module")
def seed000(tmp_path_factory):
    out = tmp_path_factory.mktemp("s0") / "out"
    printed = sweep(STUDIES / "seed000-payload.toml", out)
    return printed, {r["case"]: r for r in pq.read_table(out / "table.parquet").to_pylist() if r["case"]}, \
        pq.read_table(out / "table.parquet").to_pylist()


def direct_fly(*argv) -> subprocess.Popen:
    return subprocess.Popen([BIN / "vfc", "fly", *map(str, argv), "--sensors", "ideal", "--json"], stdout=subprocess.PIPE, text=True)


def read_trace(path: Path) -> dict[str, np.ndarray]:
    """The numeric columns of a `vfc fly --trace` CSV (floats written with repr: exact)."""
    with open(path) as fh:
        rows = list(csv.DictReader(fh))
    return {c: np.array([float(r[c]) for r in rows]) for c in ("t", "x", "y", "z", "load_x", "load_y", "load_z")}


def test_seed000_study_reproduces_a_direct_vfc_fly_for_the_cells_the_readme_names(seed000, tmp_path):
    _, cases, rows = seed000
    study = load_study(STUDIES / "seed000-payload.toml")
    assert len(rows) == len(study.runs) == 5 * 7 * 2 + 4
    assert len(cases) == 9  # seed 000's seven named cases and the two damped ones
    grid_cases = [c for c, r in cases.items() if r["index"] < 70]
    assert sorted(grid_cases) == sorted(c for c in cases if c.startswith("set-point"))  # cells of the grid
    setpoint, ellipse = ROOT / "missions" / "payload-setpoint.plan", ROOT / "missions" / "payload-ellipse.plan"
    named = {
        "set-point 1.0 kg, beta0 = -3.14": (setpoint, "0,-3.14", 1.0, 0.0),
        "set-point 1.0 kg, beta0 = -3.14, damped": (setpoint, "0,-3.14", 1.0, 3.0),
        "ellipse 0.5 kg, alpha0 = beta0 = 1.2": (ellipse, "1.2,1.2", 0.5, 0.0),
        "ellipse 0.5 kg, alpha0 = beta0 = 1.2, damped": (ellipse, "1.2,1.2", 0.5, 3.0),
    }
    traces = {c: tmp_path / f"{i}.csv" for i, c in enumerate(named)}
    procs = {c: direct_fly(m, "--vehicle", "slung", "--load-mass", mass, "--load-angles", ang, "--param",
                           f"VFC_SLUNG_DAMP={d}", "--seed", cases[c]["seed"], "--trace", traces[c])
             for c, (m, ang, mass, d) in named.items()}
    reports = {}
    for c, p in procs.items():
        stdout, _ = p.communicate(timeout=120)
        reports[c] = json.loads(stdout)
    for c in named:
        row, rep = cases[c], reports[c]
        assert row["all_pass"] == all_passed(rep), c
        assert row["energy_used_j"] == rep["energy_used_j"]
        # the mean swing after 10 s while the load is in the air (on the ground its angle means nothing)
        assert row["swing_mean_after_10s_deg"] == pytest.approx(late_swing_in_air(read_trace(traces[c])),
                                                                rel=1e-12), c
        if c.startswith("set-point"):
            v = {x["name"]: x["value"] for x in rep["verdicts"]}
            assert row[FINAL] == v["set-point: final position error"]
            assert row[SETTLE] == v["set-point: time until the swing stays under 5 deg"]
    # the README's claims for these cells: within 10 cm, settled within 20 s, damping halves the swing
    assert cases["set-point 1.0 kg, beta0 = -3.14"][FINAL] <= 0.10
    assert cases["set-point 1.0 kg, beta0 = -3.14, damped"][SETTLE] <= 20.0
    assert (cases["ellipse 0.5 kg, alpha0 = beta0 = 1.2, damped"]["swing_mean_after_10s_deg"]
            < 0.6 * cases["ellipse 0.5 kg, alpha0 = beta0 = 1.2"]["swing_mean_after_10s_deg"])


def test_seed000_study_prints_the_full_mass_by_angle_by_damping_table(seed000):
    printed, _, rows = seed000
    masses, betas = [0.1, 0.3, 0.5, 0.7, 1.0], [-0.5, -1.0, -1.5, -1.571, -2.0, -2.5, -3.14]
    for metric in (SETTLE, FINAL, "swing_max_deg"):
        for damp in (0.0, 3.0):
            head = f"### {metric} (VFC_SLUNG_DAMP = {damp})"
            assert head in printed, head
            block = printed.split(head, 1)[1].strip().splitlines()
            assert block[0] == "| load_mass \\ load_beta | " + " | ".join(map(str, betas)) + " |"
            body = block[2:2 + len(masses)]
            for m, line in zip(masses, body):
                cells = [c.strip() for c in line.strip("|").split("|")]
                assert float(cells[0]) == m
                for b, cell in zip(betas, cells[1:]):
                    row = next(r for r in rows if r["index"] < 70 and r["load_mass"] == m
                               and r["load_beta"] == b and r["VFC_SLUNG_DAMP"] == damp)
                    assert cell == f"{row[metric]:.4g}", (metric, m, b, damp)


def test_seed002_study_error_matches_w_pos_plus_w_vel_t_within_the_standard_error(tmp_path):
    out = tmp_path / "out"
    printed = sweep(STUDIES / "seed002-openloop.toml", out)
    rows = pq.read_table(out / "table.parquet").to_pylist()
    stats = openloop_stats(rows)
    assert {(s["sigma_pos"], s["t"]) for s in stats} == {(sg, t) for sg in (0.01, 1.0) for t in (1.0, 2.0, 5.0, 10.0)}
    for s in stats:
        assert s["n"] >= 1000
        # against w_pos + w_vel t of the same draws: far inside one standard error
        assert abs(s["mean_e"] - s["mean_analytic"]) <= 1e-6 * s["se"], s
        # against its expectation over the distribution, 2 sqrt(2/pi) sqrt(sp^2 + sv^2 t^2): 3 standard errors
        assert abs(s["z"]) <= 3.0, s
        assert s["residual_max"] < 1e-9 * max(1.0, s["sigma_pos"])
        assert s["se"] < 0.02 * s["mean_e"]  # the study is large enough to say something
    assert "Error growth against w_pos + w_vel t" in printed
    # each draw is `vfc openloop --seed S`'s: w_pos then w_vel from default_rng(S)
    r = rows[0]
    ref = openloop.run_study(r["sigma_pos"], r["sigma_vel"], seeds=[r["seed"]], t_end=10.0, dt=0.005)
    assert ref.position[0].offset == (r["w_pos_n"], r["w_pos_e"], r["w_pos_d"])
    assert ref.velocity[0].offset == (r["w_vel_n"], r["w_vel_e"], r["w_vel_d"])
    assert math.isclose(r["e_10s"], float(np.linalg.norm(np.add(ref.position[0].offset,
                                                               10.0 * np.array(ref.velocity[0].offset)))),
                        rel_tol=1e-9)
