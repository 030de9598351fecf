"""`ground log -o` recording a live vehicle, killed with SIGKILL: the file reads back but for the last 2 s
(chunks close by size or after 1.5 s, issue 11 acceptance 8) and names its vehicle."""

import signal
import subprocess
import sys
import time

from logs.reader import LogReader
from vehicle_proc import VehicleProcess, wait_until


def _record_then_kill(tmp_path, instance: int, seconds: float):
    """`ground log -o` a live `vfc run` for a while, then SIGKILL it; (log path, kill time in ns)."""
    log = tmp_path / "live.mcap"
    with VehicleProcess(instance=instance, speed=1.0) as vp:
        rec = subprocess.Popen([sys.executable, "-m", "ground.cli", "log", "--url", vp.url, "-o", str(log)],
                               stdout=subprocess.PIPE, stderr=subprocess.STDOUT)
        assert wait_until(lambda: log.exists() and log.stat().st_size > 20_000, 20.0)
        time.sleep(seconds)
        killed_at = time.time_ns()
        rec.send_signal(signal.SIGKILL)
        rec.wait(5)
    return log, killed_at


def test_sigkilled_ground_recorder_leaves_a_recovered_log(tmp_path):
    log, killed_at = _record_then_kill(tmp_path, instance=27, seconds=3.0)
    with LogReader(log) as r:
        assert r.recovered
        frames = r.frames(["rx"])
        vehicle = r.metadata.get("vehicle", {})
    assert (vehicle.get("sysid"), vehicle.get("autopilot")) == ("28", "MAV_AUTOPILOT_PX4")  # instance 27
    assert len(frames) > 100
    last = frames[-1].publish_time  # arrival time, the recorder's clock
    assert killed_at - last < 2.0e9  # at most the last 2 s are lost
    times = [f.publish_time for f in frames]
    assert times == sorted(times)
    info = subprocess.run([sys.executable, "-m", "ground.cli", "log", "info", str(log)], capture_output=True,
                          text=True, timeout=60)
    assert info.returncode == 0 and "RECOVERED" in info.stdout


def test_the_recovered_live_log_replays_byte_for_byte(tmp_path):
    import socket

    log, _ = _record_then_kill(tmp_path, instance=28, seconds=1.5)
    with LogReader(log) as r:
        expected = [f.data for f in r.vehicle_frames()]
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.bind(("127.0.0.1", 0))
    sock.settimeout(3.0)
    port = sock.getsockname()[1]
    replay = subprocess.Popen([sys.executable, "-m", "ground.cli", "replay", str(log), "--speed", "10", "--to",
                               f"udpout:127.0.0.1:{port}", "--no-answer"], stdout=subprocess.PIPE,
                              stderr=subprocess.STDOUT)
    got = []
    try:
        while len(got) < len(expected):
            got.append(sock.recvfrom(65535)[0])
    except socket.timeout:
        pass
    replay.wait(30)
    sock.close()
    assert b"".join(got) == b"".join(expected)  # every vehicle frame, byte for byte, in order
