"""Flight logs end to end: `ground fly --log` keeps every received frame byte for byte; vehicle-side logs;
`vfc demo`."""

import json
import socket
import subprocess
import sys
import threading
import time

import numpy as np
from conftest import MISSIONS
from ground.cli import main as ground
from logs.reader import LogReader
from vehicle_proc import free_udp_port


class Tap:
    """A UDP relay on the port the vehicle sends to: it forwards to the station, keeps every datagram it
    hands the station, and passes the station's answers back to the vehicle."""

    def __init__(self, port: int, station_port: int):
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", port))
        self.sock.settimeout(0.2)
        self.to_station = ("127.0.0.1", station_port)
        self.vehicle_peer = None
        self.to_station_frames: list[bytes] = []
        self.to_station_times: list[float] = []
        self.running = True
        self.thread = threading.Thread(target=self._run, daemon=True)
        self.thread.start()

    def _run(self):
        while self.running:
            try:
                data, addr = self.sock.recvfrom(65535)
            except socket.timeout:
                continue
            except OSError:
                return
            if addr == self.to_station:
                if self.vehicle_peer:
                    self.sock.sendto(data, self.vehicle_peer)
            else:
                self.vehicle_peer = addr
                self.to_station_frames.append(data)
                self.to_station_times.append(time.monotonic())
                self.sock.sendto(data, self.to_station)

    def close(self):
        self.running = False
        self.thread.join(2)
        self.sock.close()


def test_ground_fly_log_holds_every_received_frame_byte_for_byte(tmp_path, capsys):
    station_port = free_udp_port()
    tap_port = free_udp_port()
    tap = None
    proc = subprocess.Popen([sys.executable, "-m", "vfc.cli", "run", "--instance", "47", "--speed", "8", "--sensors", "ideal",
                             "--gcs", f"127.0.0.1:{tap_port}"], stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                            text=True)
    try:
        tap = Tap(tap_port, station_port)
        log = tmp_path / "f.mcap"
        rc = ground(["fly", str(MISSIONS / "l-flight.plan"), "--url", f"udpin:127.0.0.1:{station_port}",
                     "--log", str(log), "--json", "--max-time", "120"])
        t_closed = time.monotonic()  # the station has closed its socket and its log
        out = capsys.readouterr().out.strip().splitlines()
        report = json.loads(next(line for line in out if line.startswith("{")))
        assert rc == 0, [v for v in report["verdicts"] if not v["pass"]]
    finally:
        proc.terminate()
        proc.wait(10)
        if tap:
            tap.close()
    with LogReader(log) as r:
        logged = [f.data for f in r.frames(["rx"])]
    tapped = b"".join(tap.to_station_frames)
    assert len(logged) > 5000
    joined = b"".join(logged)
    assert tapped.startswith(joined)  # the same bytes in the same order
    # only what the tap relayed as the station was closing is missing (however loaded the machine)
    sizes = np.cumsum([len(d) for d in tap.to_station_frames])
    first_missing = int(np.searchsorted(sizes, len(joined), side="right"))
    print(f"log closed {t_closed - tap.to_station_times[min(first_missing, len(sizes) - 1)]:.3f} s after the first frame it misses")
    assert first_missing == len(sizes) or tap.to_station_times[first_missing] > t_closed - 2.0


def test_vehicle_side_logs_carry_the_internal_channels(tmp_path):
    log = tmp_path / "fly.mcap"
    res = subprocess.run([sys.executable, "-m", "vfc.cli", "fly", str(MISSIONS / "hover.plan"), "--sensors", "ideal", "--log", str(log)],
                         capture_output=True, text=True, timeout=120)
    assert res.returncode == 0, res.stdout + res.stderr
    with LogReader(log) as r:
        topics = r.topics
        for name in ("/vfc/true_state", "/vfc/setpoint", "/vfc/motors", "/vfc/power"):
            assert topics.get(name, 0) > 5000, (name, topics)
        state = r.json_messages("/vfc/true_state")
        power = r.json_messages("/vfc/power")
    alt = max(-m["z"] for _, m in state)
    assert abs(alt - 1.0) < 0.02  # the hover at 1 m
    assert power[-1][1]["energy_left_j"] > 50e3 and abs(power[0][1]["capacity_j"] - 59940.0) < 1e-6
    span = (state[-1][0] - state[0][0]) / 1e9
    assert abs(span - 126.9) < 1.0  # log time is simulated time, though it flew in about a second


def test_vfc_demo_flies_reports_and_leaves_the_log_and_plots(demo_run):
    res, tmp_path = demo_run  # (conftest: `vfc demo --speed 10`, shared with test_vehicle_time)
    assert res.returncode == 0, res.stdout[-3000:] + res.stderr[-3000:]
    assert "passed, 0 failed" in res.stdout
    # it flies ideal unless told (every other command flies `default`) and says why, in one line
    assert res.stdout.count("sensors: ideal (seed 001's requirements assume perfect state knowledge; "
                            "--sensors default flies a consumer Pixhawk's sensors)\n") == 1, res.stdout[:600]
    assert (tmp_path / "demo.mcap").stat().st_size > 100_000
    pngs = sorted(p.name for p in (tmp_path / "demo-plots").glob("*.png"))
    assert {"altitude.png", "track_xy.png", "landing_descent.png", "energy.png"} <= set(pngs)
    assert str(tmp_path / "demo.mcap") in res.stdout
