"""Shared fixtures: headless flights of the shipped missions, run once per test session."""

import argparse
import math
import os
import subprocess
import sys
from pathlib import Path

import pytest

from vfc.fly import fly

ROOT = Path(__file__).resolve().parent.parent
MISSIONS = ROOT / "missions"


def fly_args(mission: str, **kw) -> argparse.Namespace:
    """`vfc fly MISSION`'s arguments, on ideal sensors unless `sensors=` says otherwise: the suite's figures
    (seed verdicts, centimetre limits, bit-exact reproductions) are perfect sensing's, while the command
    itself flies `default` (tests/test_default_profile.py)."""
    args = dict(mission=MISSIONS / mission if not Path(mission).is_absolute() else Path(mission),
                vehicle="f450", load_mass=None, load_angles=None, degrees=False, speed=math.inf, seed=0,
                sensors="ideal", wind=None, gust=0.0, drag=None, param=None, battery_soc=None, timeout=1200.0,
                json=False, trace=None, log=None, progress=False)
    args.update(kw)
    return argparse.Namespace(**args)


def verdicts(report: dict) -> dict[str, dict]:
    return {v["name"]: v for v in report["verdicts"]}


def failed(report: dict) -> list[str]:
    return [f"{v['name']}: {v['value']} (limit {v['limit']})" for v in report["verdicts"] if not v["pass"]]


@pytest.fixture(scope="session")
def flown():
    """Cache of (report, flight) per (mission, options) so each mission flies once per session."""
    cache = {}

    def get(mission: str, **kw):
        key = (mission, tuple(sorted((k, str(v)) for k, v in kw.items())))
        if key not in cache:
            cache[key] = fly(fly_args(mission, **kw))
        return cache[key]

    return get


@pytest.fixture(scope="session", autouse=True)
def compiled_code_cached():
    """Compile the plant, sensors and estimator once (or load them from numba's cache) before any test starts
    a `vfc run` subprocess: on a fresh clone the compile takes about 30 s, which a subprocess would spend
    inside its first paced tick and miss the test's heartbeat deadline."""
    fly(fly_args("hover.plan", sensors="default", timeout=1.0))


DEMO_SPEED = 10.0


@pytest.fixture(scope="session")
def demo_run(tmp_path_factory):
    """One `vfc demo --speed 10` for the suite (the 135 s L in about 14 s): tests/test_ground_logging.py checks
    its report, log and plots, tests/test_vehicle_time.py that its time axes are the vehicle's at that speed."""
    out = tmp_path_factory.mktemp("demo")
    res = subprocess.run([sys.executable, "-m", "vfc.cli", "demo", "--speed", f"{DEMO_SPEED:g}", "--instance", "170",
                          "--output-dir", str(out)], capture_output=True, text=True, timeout=240,
                         env={**os.environ, "PYTHONUNBUFFERED": "1"})
    return res, out
