"""Logs acceptance 3 (issue 11 acceptance 8): a recorder killed with SIGKILL mid-recording leaves a file from
which everything but at most the last 2 s reads back (chunks close by size or after 1.5 s), that names its
vehicle, and that `log info` says was recovered."""

from __future__ import annotations

import os
import signal
import socket
import subprocess
import sys
import time

from logs import synthetic
from logs.info import log_info
from logs.reader import LogReader

RECORDER = """
import socket, sys
from logs.writer import Recorder
s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
s.bind(("127.0.0.1", 0))
rec = Recorder(sys.argv[1], link="udp")
print(s.getsockname()[1], flush=True)
while True:
    data, _ = s.recvfrom(65535)
    rec.record_datagram(data)
"""


def test_sigkill_loses_at_most_the_last_2_s_and_keeps_the_vehicle(tmp_path):
    path = tmp_path / "killed.mcap"
    proc = subprocess.Popen([sys.executable, "-c", RECORDER, str(path)], stdout=subprocess.PIPE, text=True)
    try:
        port = int(proc.stdout.readline())
        datagrams = [d for d in synthetic.flight(60.0) if d.direction == "rx"]
        out = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        sent: list[tuple[float, bytes]] = []
        t_start = time.monotonic()
        t0 = datagrams[0].t_ns
        for d in datagrams:  # 5 s of flight at its real rate (about 100 frames/s)
            due = t_start + (d.t_ns - t0) * 1e-9
            if due > t_start + 5.0:
                break
            time.sleep(max(0.0, due - time.monotonic()))
            out.sendto(d.data, ("127.0.0.1", port))
            sent.append((time.monotonic(), d.data))
        killed_at = time.monotonic()
        proc.send_signal(signal.SIGKILL)
        proc.wait(timeout=10)
    finally:
        if proc.poll() is None:
            proc.kill()
    with LogReader(path) as r:
        assert r.recovered
        frames = [f.data for f in r.frames(["rx"])]
        vehicle = r.metadata.get("vehicle", {})
    assert (vehicle.get("sysid"), vehicle.get("type"), vehicle.get("autopilot")) == \
        ("1", "MAV_TYPE_QUADROTOR", "MAV_AUTOPILOT_PX4")
    must_have = [data for t, data in sent if t <= killed_at - 2.0]
    assert len(must_have) > 250
    assert frames == [data for _, data in sent][:len(frames)]  # a prefix, byte-exact, in order
    assert len(frames) >= len(must_have)
    info = log_info(path)
    assert info["recovered"] is True and info["frames"]["rx"] == len(frames)
    text = subprocess.run([sys.executable, "-m", "logs.cli", "log", "info", str(path)], capture_output=True,
                          text=True, timeout=60, env={**os.environ})
    assert text.returncode == 0 and "RECOVERED" in text.stdout
