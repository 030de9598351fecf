"""Ctrl-C is clean: SIGINT early, mid-flight and during the landing of `vfc fly --trace --log`, `vfc demo` and
`ground fly --log` exits 130 with one line, leaves a readable trace and a clean (not recovered) log up to the
interrupt; `ground fly` says what the vehicle is doing and how to bring it home, and refuses to take over an
airborne vehicle. Two `ground fly` on one `vfc run` report the same energy used. Instances 150-159."""

from __future__ import annotations

import csv
import json
import os
import re
import signal
import subprocess
import sys
import threading
import time

import pytest

from conftest import MISSIONS
from logs.reader import LogReader
from vehicle_proc import VehicleProcess

BAR = re.compile(r"item (\d+)/(\d+)\s+(?:alt\s+\S+ m\s+)?t =\s*([\d.]+) s(?:\s+alt\s+(-?[\d.]+) m)?")


class Interrupted:
    """Run a command; send SIGINT once `when(state)` is true, where state holds the latest progress-bar item,
    total and time, the wall time since start and the stdout seen so far."""

    def __init__(self, cmd: list[str], when, timeout: float = 120.0):
        self.p = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, bufsize=1,
                                  env=dict(os.environ, PYTHONUNBUFFERED="1"),
                                  preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
        self.out: list[str] = []
        self.err = ""
        self.state = {"item": -1, "total": 0, "t": 0.0, "wall": 0.0, "out": ""}
        t_out = threading.Thread(target=self._read_out, daemon=True)
        t_err = threading.Thread(target=self._read_err, daemon=True)
        t_out.start()
        t_err.start()
        t0 = time.monotonic()
        sent = False
        while self.p.poll() is None and time.monotonic() - t0 < timeout:
            self.state["wall"] = time.monotonic() - t0
            self.state["out"] = "".join(self.out)
            if not sent and when(self.state):
                self.p.send_signal(signal.SIGINT)
                sent = True
            time.sleep(0.02)
        self.sent = sent
        self.p.wait(30)
        t_out.join(5)
        t_err.join(5)
        self.rc = self.p.returncode
        self.stdout = "".join(self.out)

    def _read_out(self) -> None:
        for line in self.p.stdout:
            self.out.append(line)

    def _read_err(self) -> None:
        while True:
            c = self.p.stderr.read(64)
            if not c:
                return
            self.err += c
            bars = BAR.findall(self.err[-400:])
            if bars:
                item, total, t, _ = bars[-1]
                self.state.update(item=int(item), total=int(total), t=float(t))

    @property
    def lines(self) -> list[str]:
        """stderr's lines without the progress bar."""
        return [seg for line in self.err.split("\n") for seg in [line.split("\r")[-1]]
                if seg.strip() and not seg.lstrip().startswith("[")]


def _trace(path):
    with open(path) as fh:
        header = fh.readline()
        rows = list(csv.reader(fh))
    t = [float(r[0]) for r in rows]
    assert header.startswith("t,") and all(b > a for a, b in zip(t, t[1:]))
    return t


def _interrupted_t(line: str) -> float:
    m = re.search(r"interrupted at t = ([\d.]+) s", line)
    assert m, line
    return float(m.group(1))


# exit status 130, or death by SIGINT, which a shell reports as the same $? = 130 (a CI run ended that way, after
# the one-line message, when the Ctrl-C landed while `vfc demo` imported its libraries)
INTERRUPTED = (130, -signal.SIGINT)
VFC = [sys.executable, "-m", "cliutil.entry", "vfc"]
GROUND = [sys.executable, "-m", "cliutil.entry", "ground"]

# l-flight.plan: two legs, then a 110 s landing at 0.9 cm/s (item 6); paced at 20x it lasts about 7 s
FLY_POINTS = {"early": lambda s: s["item"] >= 0 and s["wall"] > 1.0,
              "mid-flight": lambda s: s["item"] in (2, 4) and s["t"] > 6.0,
              "landing": lambda s: s["item"] == 6 and s["t"] > 40.0}


@pytest.mark.parametrize("point", list(FLY_POINTS))
def test_vfc_fly_interrupted(tmp_path, point):
    trace, log = tmp_path / "t.csv", tmp_path / "t.mcap"
    run = Interrupted([*VFC, "fly", str(MISSIONS / "l-flight.plan"), "--sensors", "ideal", "--speed", "20", "--progress",
                       "--trace", str(trace), "--log", str(log)], FLY_POINTS[point])
    assert run.sent and run.rc in INTERRUPTED, (run.stdout[-1500:], run.err[-1500:])
    assert len(run.lines) == 1 and "Traceback" not in run.err
    t_stop = _interrupted_t(run.lines[0])
    t = _trace(trace)
    assert abs(t[-1] - t_stop) <= 0.1  # the 50 Hz trace up to the interrupt
    with LogReader(log) as r:
        assert not r.recovered and r.damage_summary == ""
        assert abs(r.duration_s - t_stop) < 0.1
        assert "report" in r.metadata
    assert "FAIL  mission completed: no" in run.stdout  # the partial report is printed
    if point == "landing":
        assert 40.0 < t_stop < 130.0


DEMO_POINTS = {"early": lambda s: s["wall"] > 1.0,
               "mid-flight": lambda s: "flying" in s["out"] and 2 <= s["item"] <= 4,
               "landing": lambda s: s["item"] == 6 and s["t"] > 60.0}


@pytest.mark.parametrize("point,instance", [("early", 150), ("mid-flight", 151), ("landing", 152)])
def test_vfc_demo_interrupted(tmp_path, point, instance):
    speed = ["--speed", "10"] if point == "landing" else []  # (the landing's 60 s in 6 s; the others at the default)
    run = Interrupted([*VFC, "demo", "--instance", str(instance), "--output-dir", str(tmp_path), "--progress", *speed],
                      DEMO_POINTS[point])
    assert run.sent and run.rc in INTERRUPTED, (run.stdout[-1500:], run.err[-1500:])
    assert len(run.lines) == 1 and "Traceback" not in run.err, run.err
    assert "interrupted" in run.lines[0]
    log = tmp_path / "demo.mcap"
    if point == "early" and not log.exists():
        return  # stopped before the vehicle answered: nothing was recorded, nothing claimed
    t_stop = _interrupted_t(run.lines[0])
    with LogReader(log) as r:
        assert not r.recovered and r.damage_summary == ""
        assert r.duration_s > 1.0 and r.topics.get("/mavlink/rx", 0) > 100
    assert not list(tmp_path.glob("demo-plots/*.png"))  # no plots claimed for a half flight


def _ground_fly(vehicle, log, when, *extra):
    # --timeout 30: on a loaded machine the vehicle can take more than the default 10 s to answer
    return Interrupted([*GROUND, "fly", str(MISSIONS / "circle.plan"), "--url", vehicle.url, "--log", str(log),
                        "--progress", "--timeout", "30", *extra], when)


GROUND_POINTS = {"early": lambda s: s["wall"] > 1.0,
                 "mid-flight": lambda s: s["item"] == 2 and s["t"] > 30.0,
                 "landing": lambda s: s["item"] == 3}


@pytest.mark.parametrize("point,instance", [("early", 153), ("mid-flight", 154), ("landing", 155)])
def test_ground_fly_interrupted_says_what_the_vehicle_does(tmp_path, point, instance):
    # (the landing at 10x; mid-flight at 5x leaves the second `ground fly` time to find the vehicle airborne)
    with VehicleProcess(instance, speed=10.0 if point == "landing" else 5.0) as vehicle:
        log = tmp_path / "g.mcap"
        run = _ground_fly(vehicle, log, GROUND_POINTS[point])
        assert run.sent and run.rc in INTERRUPTED, (run.stdout[-1500:], run.err[-1500:])
        assert len(run.lines) == 1 and "Traceback" not in run.err, run.err
        line = run.lines[0]
        assert re.match(r"ground( fly)?: interrupted", line), line
        if point == "mid-flight":
            assert f"vehicle {1 + instance} is still armed in Mission" in line
            assert "`ground rtl` brings it home" in line
            # the vehicle is airborne: a new `ground fly` refuses to take it over
            again = subprocess.run([*GROUND, "fly", str(MISSIONS / "hover.plan"), "--url", vehicle.url],
                                   capture_output=True, text=True, timeout=60)
            err = again.stderr.strip().splitlines()
            assert again.returncode == 2 and len(err) == 1
            assert "is armed and airborne" in err[0] and "--force" in err[0]
        if log.exists():
            with LogReader(log) as r:
                assert not r.recovered and r.damage_summary == ""
                assert r.topics.get("/mavlink/rx", 0) > 0


def test_two_flights_on_one_vfc_run_report_the_same_energy(tmp_path):
    with VehicleProcess(156, speed=10.0) as vehicle:
        used, reports = [], []
        for n in range(2):  # --timeout 30: a loaded machine can be slow to start the vehicle
            out = subprocess.run([*GROUND, "fly", str(MISSIONS / "circle.plan"), "--url", vehicle.url,
                                  "--json", "--timeout", "30"], capture_output=True, text=True, timeout=180)
            assert out.returncode in (0, 1) and out.stdout.strip(), out.stderr
            report = json.loads(out.stdout.strip().splitlines()[-1])
            reports.append(report)
            used.append(report["energy_used_j"])
            failed = [v["name"] for v in report["verdicts"] if not v["pass"]]
            if n == 0:
                assert out.returncode == 0 and failed == [], failed
            else:
                # the battery is not recharged between flights: the second starts with what the first left, and
                # the circle's requirement of more than the seed's 50 kJ left (for a flight on a full pack) fails
                # on it and nothing else does
                assert out.returncode == 1 and failed == ["energy left above 50.00 kJ"], failed
                assert report["energy_left_j"] < reports[0]["energy_left_j"] - 0.99 * used[1]
        assert used[0] > 1000.0
        print(f"energy used per flight: {used[0]:.1f} J, {used[1]:.1f} J")
        assert abs(used[1] - used[0]) <= 0.01 * used[0], used
