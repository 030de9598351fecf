"""Issue 9, scripted faults in sweep specs: `fail` takes `vfc fly --fail`'s UNIT:TYPE[:INSTANCE]@T[-T2]
syntax, as a fixed key (one fault or a list, all in every run) or an axis (one run per value; [] is no fault).

A two-run study of the L mission (ideal sensors, FD_ACT_EN set): without a fault it completes; with motor 1
stopped at item 3 the run is the crash `vfc fly --fail motor:off:1@item=3` reports, the same row values as
that direct flight. A bad fault spec is one line naming the key, before any run.
"""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

from conftest import fly_args
from vfc.failures import parse_fail
from vfc.fly import fly
from vfc.sweep.spec import SpecError, load_study
from vfc.sweep.table import read_csv

ROOT = Path(__file__).resolve().parent.parent
BIN = Path(sys.executable).parent
L = ROOT / "missions" / "l-flight.plan"

STUDY = f"""
[study]
name = "motor-fault"
mission = "{L}"
seed = 0
[fixed]
FD_ACT_EN = 1
sensors = "ideal"
[axes]
fail = [[], "motor:off:1@item=3"]
"""


def test_a_fail_axis_flies_each_fault_as_vfc_fly_does(tmp_path):
    spec = tmp_path / "study.toml"
    spec.write_text(STUDY)
    study = load_study(spec)
    assert [r.args.fail and [s.label for s in r.args.fail] for r in study.runs] == [None, ["motor:off:1@item=3"]]
    assert study.runs[0].key != study.runs[1].key
    out = tmp_path / "out"
    r = subprocess.run([BIN / "vfc", "sweep", spec, "-o", out, "--workers", "1", "--quiet"],
                       capture_output=True, text=True, timeout=300)
    assert r.returncode in (0, 1), r.stderr  # 1: a run's verdicts failed (the crash)
    clean, faulted = read_csv(out / "table.csv")
    assert clean["crashed"] == "False" and clean["mission_completed_pass"] == "True"
    assert faulted["crashed"] == "True" and faulted["no_crash_pass"] == "False"
    report, _ = fly(fly_args("l-flight.plan", fail=[parse_fail("motor:off:1@item=3")], param=[("FD_ACT_EN", 1.0)],
                             seed=int(faulted["seed"])))
    assert float(faulted["sim_time_s"]) == report["sim_time_s"] and report["crashed"]


def test_fixed_faults_and_bad_specs(tmp_path):
    spec = tmp_path / "fixed.toml"
    spec.write_text(f'[study]\nname = "f"\nmission = "{L}"\n[fixed]\nsensors = "default"\n'
                    f'fail = ["gps:off@30", "mag:stuck@5-9"]\n')
    (run,) = load_study(spec).runs
    assert [(s.unit, s.type, s.t, s.t_end) for s in run.args.fail] == [(4, 1, 30.0, None), (2, 2, 5.0, 9.0)]
    for bad, says in (('"gps:melt@3"', "unknown type"), ('"gps:off"', "expected UNIT:TYPE"),
                      ('["gps:off@3", "rc_signal:off@4"]', "not supported")):
        spec.write_text(f'[study]\nname = "f"\nmission = "{L}"\n[fixed]\nfail = {bad}\n')
        try:
            load_study(spec)
        except SpecError as exc:
            assert says in str(exc) and "fail" in str(exc) and "\n" not in str(exc), exc
        else:
            raise AssertionError(f"{bad} was accepted")
