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
from logs.writer import Recorder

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


def test_live_chunks_are_rechunked_at_close_without_changing_a_message(tmp_path):
    """Chunks closed every 1.5 s keep a crash's loss small; the finished file is re-chunked into large chunks
    (issue 11 acceptance 8: the size of a large-chunk file) with every message, time and sequence unchanged."""
    from mcap.reader import make_reader

    datagrams = synthetic.flight(120.0)
    paths = {}
    for name, live in (("live", True), ("batch", False)):
        path = paths[name] = tmp_path / f"{name}.mcap"
        rec = Recorder(path, link="udp", chunk_age_s=1e9)
        next_check = datagrams[0].t_ns
        for d in datagrams:
            if live and d.t_ns >= next_check:  # the flush thread's rule, on the flight's clock
                rec.close_old_chunk(1_500_000_000, d.t_ns)
                next_check = d.t_ns + 250_000_000
            rec.record_datagram(d.data, d.direction, d.t_ns)
        if live:
            assert rec._w.chunk_count >= 70  # about one per 1.5 s while recording
            live_size = path.stat().st_size
        rec.close()

    def content(path):
        with open(path, "rb") as f:
            reader = make_reader(f)
            summary = reader.get_summary()
            msgs = [(c.topic, m.log_time, m.publish_time, m.sequence, m.data)
                    for _, c, m in reader.iter_messages(log_time_order=False)]
            return len(summary.chunk_indexes), msgs

    n_live, live_msgs = content(paths["live"])
    n_batch, batch_msgs = content(paths["batch"])
    assert n_live == n_batch <= 6 and live_msgs == batch_msgs  # 1 MiB chunks
    final = paths["live"].stat().st_size
    assert abs(final - paths["batch"].stat().st_size) < 200  # the session id and start time differ, no more
    assert final < live_size  # smaller than the live-chunked data section alone, summary included
