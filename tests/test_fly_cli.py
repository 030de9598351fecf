"""`vfc fly` as a user runs it: JSON report fields, the trace CSV, one-line errors, exit codes."""

import csv
import json
import subprocess
import sys

import numpy as np

from conftest import MISSIONS
from vfc.cli import main

REQUIRED_TRACE = ["t", "x", "y", "z", "vx", "vy", "vz", "roll", "pitch", "yaw", "p", "q", "r", "w1", "w2", "w3",
                  "w4", "power_w", "energy_j", "voltage_v", "mode", "mission_seq", "landed"]


def test_json_report_and_50hz_trace_csv(tmp_path, capsys):
    trace = tmp_path / "t.csv"
    rc = main(["fly", str(MISSIONS / "hover.plan"), "--sensors", "ideal", "--json", "--trace", str(trace)])
    out = capsys.readouterr().out.strip().splitlines()
    assert rc == 0 and len(out) == 1
    report = json.loads(out[0])
    for key in ("mission", "vehicle", "sim_time_s", "wall_time_s", "energy_used_j", "energy_left_j", "crashed",
                "verdicts"):
        assert key in report
    assert report["vehicle"] == "f450" and report["crashed"] is False
    assert all({"name", "value", "limit", "unit", "pass"} <= set(v) for v in report["verdicts"])
    assert abs(report["energy_used_j"] + report["energy_left_j"] - 59940.0) < 1e-6
    with open(trace) as fh:
        rows = list(csv.DictReader(fh))
    assert set(REQUIRED_TRACE) <= set(rows[0])
    t = np.array([float(r["t"]) for r in rows])
    assert np.allclose(np.diff(t), 0.02, atol=1e-9)  # 50 Hz
    assert rows[-1]["mode"] in ("Mission", "Hold") and float(rows[-1]["landed"]) == 1.0
    assert abs(float(rows[-1]["energy_j"]) - report["energy_left_j"]) < 10.0


def test_load_run_trace_has_the_load_columns(tmp_path, capsys):
    trace = tmp_path / "load.csv"
    main(["fly", str(MISSIONS / "payload-setpoint.plan"), "--sensors", "ideal", "--vehicle", "slung", "--load-mass", "0.3",
          "--load-angles", "0,-90", "--degrees", "--trace", str(trace)])
    header = trace.read_text().splitlines()[0].split(",")
    assert {"load_alpha", "load_beta", "load_x", "load_y", "load_z"} <= set(header)
    first = dict(zip(header, trace.read_text().splitlines()[1].split(",")))
    assert abs(float(first["load_beta"]) + np.pi / 2) < 1e-6  # started where asked


def test_console_script_help_lists_subcommands_and_bad_input_is_one_line(tmp_path):
    out = subprocess.run([sys.executable, "-m", "vfc.cli", "--help"], capture_output=True, text=True, timeout=60)
    assert all(cmd in out.stdout for cmd in ("sim-check", "fly", "openloop"))
    broken = tmp_path / "broken.plan"
    broken.write_text('{"fileType": "Plan", "mission": {')
    res = subprocess.run([sys.executable, "-m", "vfc.cli", "fly", str(broken)], capture_output=True, text=True,
                         timeout=60)
    assert res.returncode == 2 and len(res.stderr.strip().splitlines()) == 1 and "broken.plan" in res.stderr
    res = subprocess.run([sys.executable, "-m", "vfc.cli", "fly", str(MISSIONS / "hover.plan"), "--param",
                          "MPC_XY_P=nan"], capture_output=True, text=True, timeout=60)
    assert res.returncode == 2 and "MPC_XY_P" in res.stderr and len(res.stderr.strip().splitlines()) == 1
