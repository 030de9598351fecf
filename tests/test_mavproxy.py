"""Issue 4 acceptance 2: MAVProxy (PyPI `mavproxy`) flies the L mission from a QGC WPL 110 file.

`vfc run --instance 56 --speed 8 --gcs 127.0.0.1:PORT` sends to MAVProxy's `--master udpin:` port.
MAVProxy reads commands from its stdin (not --non-interactive/--daemon, which stop reading it), so the
test pipes them in once it prints "online system N": `wp load FILE` (written by
ground.missionfile.save_wpl from missions/l-flight.plan; for a PX4 vehicle MAVProxy uploads every row,
the home row 0 too, so the vehicle gets 8 items), `arm throttle`, `long DO_SET_MODE 1 4 4` (Mission;
its `mode MISSION` is broken for PX4) and `watch MISSION_ITEM_REACHED`. Everything is asserted from
MAVProxy's own output: the upload ACK, the arming ACK and ARMED, the mode, the waypoint numbers it
announces from MISSION_CURRENT, every MISSION_ITEM_REACHED, the vehicle's STATUSTEXTs (landing detected, disarmed after landing).
"""

from __future__ import annotations

import os
import queue
import re
import shutil
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

from vehicle_proc import VehicleProcess

from ground.missionfile import global_to_local, load, save_wpl

ROOT = Path(__file__).resolve().parent.parent
INSTANCE = 56
SYSID = INSTANCE + 1
SPEED = 8


def mavproxy_command() -> list[str]:
    exe = Path(sys.executable).with_name("mavproxy.py")
    found = str(exe) if exe.exists() else shutil.which("mavproxy.py")
    if not found:  # fail, never skip: the test extra installs mavproxy
        raise AssertionError("tests/test_mavproxy.py needs PyPI 'mavproxy' (pip install mavproxy): no mavproxy.py")
    return [sys.executable, found]


class MavProxy:
    """MAVProxy as a subprocess: stdin for commands, every output line kept with its wall time."""

    def __init__(self, master: str, cwd: Path):
        env = dict(os.environ, PYTHONUNBUFFERED="1", HOME=str(cwd))  # no ~/.mavinit.scr of the user's
        self.proc = subprocess.Popen(
            [*mavproxy_command(), "--master", master, "--no-state", "--nowait"],
            stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
            text=True, bufsize=1, cwd=cwd, env=env,
        )
        self.lines: list[tuple[float, str]] = []
        self._new: queue.Queue = queue.Queue()
        self._reader = threading.Thread(target=self._read, daemon=True)
        self._reader.start()

    def _read(self) -> None:
        for line in self.proc.stdout:
            self.lines.append((time.monotonic(), line.rstrip()))

    def send(self, command: str) -> int:
        mark = len(self.lines)
        self.proc.stdin.write(command + "\n")
        self.proc.stdin.flush()
        return mark

    def wait(self, pattern: str, timeout: float, since: int = 0) -> re.Match:
        rx = re.compile(pattern)
        end = time.monotonic() + timeout
        i = since
        while True:
            while i < len(self.lines):
                m = rx.search(self.lines[i][1])
                i += 1
                if m:
                    return m
            if time.monotonic() > end or self.proc.poll() is not None:
                raise AssertionError(f"MAVProxy printed no {pattern!r} within {timeout} s; output:\n{self.text()}")
            time.sleep(0.02)

    def text(self) -> str:
        return "\n".join(line for _, line in self.lines)

    def stop(self) -> None:
        if self.proc.poll() is None:
            try:
                self.proc.stdin.close()  # EOF on stdin ends MAVProxy
            except OSError:
                pass
            try:
                self.proc.wait(5)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait(5)
        self._reader.join(2)


def arm_when_ready(mp: MavProxy, timeout: float) -> int:
    """`arm throttle` until the vehicle accepts (on sensors it refuses until the estimator is ready, as PX4)."""
    end = time.monotonic() + timeout
    while True:
        mark = mp.send("arm throttle")
        ack = mp.wait(r"Got COMMAND_ACK: COMPONENT_ARM_DISARM: (\w+)", 5, mark)
        if ack.group(1) == "ACCEPTED":
            return mark
        assert time.monotonic() < end, f"still refused after {timeout} s: {mp.text()}"
        time.sleep(0.5)


@pytest.mark.parametrize("sensors", ["ideal", "default"])
def test_mavproxy_flies_wpl_mission(tmp_path, sensors):
    mission = load(ROOT / "missions" / "l-flight.plan")
    wpl = tmp_path / "l-flight.txt"
    save_wpl(mission, wpl)
    rows = len(mission.items) + 1  # the home row is uploaded as item 0 to a PX4 vehicle
    assert wpl.read_text().startswith("QGC WPL 110\n")

    with VehicleProcess(INSTANCE, speed=SPEED, extra=["--sensors", sensors, "--seed", "1"]) as vehicle:
        mp = MavProxy(vehicle.url, tmp_path)
        try:
            mp.wait(rf"online system {SYSID}\b", 30)
            mark = mp.send(f"wp load {wpl}")
            mp.wait(rf"Loaded {rows} waypoints from", 10, mark)
            mp.wait(rf"Sent all {rows} waypoints", 10, mark)
            mp.wait(r"Got MISSION_ACK: TYPE_MISSION: ACCEPTED", 10, mark)

            mark = mp.send("watch MISSION_ITEM_REACHED")
            mark = arm_when_ready(mp, 10)  # sim time at 8x: 80 s, the estimator needs < 10
            mp.wait(r"\bARMED\b", 5, mark)
            mark = mp.send("long DO_SET_MODE 1 4 4")
            mp.wait(r"Got COMMAND_ACK: DO_SET_MODE: ACCEPTED", 5, mark)

            # the mission advances item by item to the landing (seq rows-1), then the auto-disarm
            start = mark
            last = rows - 1
            mp.wait(rf"MISSION_ITEM_REACHED \{{seq : {last}\b", 60, start)
            mp.wait(r"AP: Landing detected", 10, start)
            mp.wait(r"\bDISARMED\b", 15, start)
            mp.wait(r"AP: Disarmed after landing", 5, start)
            out = "\n".join(line for _, line in mp.lines[start:])
            # where it landed, from MAVProxy's last GLOBAL_POSITION_INT
            mark = mp.send("status GLOBAL_POSITION_INT")
            pos = mp.wait(r"GLOBAL_POSITION_INT \{.*lat : (-?\d+), lon : (-?\d+),.*relative_alt : (-?\d+)", 5, mark)
        finally:
            mp.stop()

    assert re.search(r"Mode MISSION|MISSION>", out), "MAVProxy never showed Mission mode"
    # every item but the two DO_CHANGE_SPEEDs (rows 2 and 6, which act at once, as in PX4) is reached
    nav = [i for i in range(rows) if i == 0 or mission.items[i - 1].command != 178]
    reached = [int(s) for s in re.findall(r"MISSION_ITEM_REACHED \{seq : (\d+)", out)]
    assert reached == nav, f"reached {reached}, expected {nav}"
    announced = [int(s) for s in re.findall(r"\bwaypoint (\d+)\b", out)]
    assert announced == sorted(announced) and len(set(announced)) >= 4 and announced[-1] == last, announced
    north, east, _ = global_to_local(mission.home, int(pos[1]) * 1e-7, int(pos[2]) * 1e-7, 0.0)
    assert abs(north - 5.0) < 0.2 and abs(east + 5.0) < 0.2 and abs(int(pos[3])) < 50, (north, east, pos[3])
    assert out.index("Landing detected") < out.index("DISARMED"), "disarmed before landing"
