"""Logs benchmark: recorder rate (parse, decode, write in one thread), bytes per frame, `log info` and
`log plot` times on a synthetic 20-minute flight, replay schedule error at speed 1; and the same flight
recorded live at 1x (issue 11 acceptance 8): chunks closed by the recorder's age rule on the flight's own
clock, the data a SIGKILL would lose at the worst instant, the file's size while live and once finished
(re-chunked at close) against the large-chunk file. Prints a table, then the same figures as one JSON line
(the last line)."""

from __future__ import annotations

import json
import os
import socket
import sys
import tempfile
import threading
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from logs import synthetic
from logs.info import log_info
from logs.plots import write_plots
from logs.replay import Replay
from logs.writer import DEFAULT_CHUNK_AGE_S, FLUSH_CHECK_S, Recorder

MINUTES = 20
REPLAY_WINDOW_S = (300.0, 310.0)


def main() -> None:
    tmp = Path(tempfile.mkdtemp(prefix="logs_bench_"))
    path = tmp / "flight20.mcap"
    datagrams = synthetic.flight(MINUTES * 60.0)
    t0 = datagrams[0].t_ns
    start = time.perf_counter()
    with Recorder(path, link="bench") as rec:
        rec.attach_mission(synthetic.plan_text(), t_ns=t0)
        for d in datagrams:
            rec.record_datagram(d.data, d.direction, d.t_ns)
    write_s = time.perf_counter() - start
    rate = len(datagrams) / write_s
    size = os.path.getsize(path)
    live = live_recording(datagrams, tmp / "live20.mcap")

    start = time.perf_counter()
    log_info(path)
    info_s = time.perf_counter() - start
    start = time.perf_counter()
    files = write_plots(path, tmp / "plots")
    plot_s = time.perf_counter() - start

    sink = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sink.bind(("127.0.0.1", 0))
    sink.settimeout(0.5)
    received = []
    stop = threading.Event()

    def drain() -> None:
        while not stop.is_set():
            try:
                received.append(sink.recv(65535))
            except TimeoutError:
                pass

    th = threading.Thread(target=drain, daemon=True)
    th.start()
    rp = Replay(str(path), to=f"udpout:127.0.0.1:{sink.getsockname()[1]}", speed=1.0,
                start_s=REPLAY_WINDOW_S[0], until_s=REPLAY_WINDOW_S[1])
    stats = rp.run()
    rp.close()
    time.sleep(0.3)
    stop.set()
    th.join()

    figures = {
        "frames": len(datagrams), "recorder_frames_per_s": round(rate), "bytes_per_frame": round(size / len(datagrams), 1),
        "file_mb": round(size / 1e6, 2), "log_info_s": round(info_s, 3), "log_plot_s": round(plot_s, 2),
        "plots": len(files), "replay_frames": stats.sent, "replay_received": len(received),
        "replay_error_median_ms": round(stats.median_ms, 3), "replay_error_p99_ms": round(stats.p99_ms, 3),
        "live_chunks": live["chunks"], "live_at_risk_max_s": live["at_risk_s"],
        "live_size_while_recording_ratio": round(live["open_bytes"] / size, 4),
        "live_size_finished_ratio": round(live["final_bytes"] / size, 4), "live_close_s": live["close_s"],
    }
    rows = [("recorder: parse + decode + write, one thread", f"{rate:,.0f} frames/s", ">= 20,000 frames/s"),
            ("file size", f"{size / len(datagrams):.1f} B/frame ({size / 1e6:.2f} MB, {len(datagrams):,} frames)", ""),
            (f"log info, {MINUTES}-minute log", f"{info_s:.3f} s", "< 2 s"),
            (f"log plot, {MINUTES}-minute log ({len(files)} PNGs)", f"{plot_s:.2f} s", "< 10 s"),
            (f"replay x1, {REPLAY_WINDOW_S[1] - REPLAY_WINDOW_S[0]:.0f} s window ({stats.sent} frames)",
             f"median {stats.median_ms:.3f} ms, p99 {stats.p99_ms:.3f} ms", "< 2 ms, < 10 ms"),
            (f"live at 1x: chunks closed by age ({DEFAULT_CHUNK_AGE_S} s)", f"{live['chunks']} chunks", ""),
            ("live at 1x: most a SIGKILL could lose", f"{live['at_risk_s']:.2f} s of flight", "<= 2 s"),
            ("live at 1x: size while recording / large chunks", f"{live['open_bytes'] / size:.3f}", ""),
            ("live at 1x: finished (re-chunked) / large chunks", f"{live['final_bytes'] / size:.3f}", "<= 1.05"),
            ("live at 1x: close (re-chunk) time", f"{live['close_s']:.2f} s", "")]
    print(f"{'figure':<48} {'measured':<44} target")
    for name, value, target in rows:
        print(f"{name:<48} {value:<44} {target}")
    print(json.dumps(figures))


def live_recording(datagrams, path: Path) -> dict:
    """The flight as a live recorder at 1x writes it: the flush thread's check (every FLUSH_CHECK_S) runs on
    the flight's clock, so chunks close exactly as they would live, without waiting 20 minutes."""
    t0 = datagrams[0].t_ns
    age = int(DEFAULT_CHUNK_AGE_S * 1e9)
    check = int(FLUSH_CHECK_S * 1e9)
    at_risk = 0
    rec = Recorder(path, link="bench live", chunk_age_s=1e9)  # its own thread never fires: we drive the rule
    rec.attach_mission(synthetic.plan_text(), t_ns=t0)
    next_check = t0 + check
    unflushed_since = None
    for d in datagrams:
        while d.t_ns >= next_check:
            if rec.close_old_chunk(age, next_check):
                unflushed_since = None
            next_check += check
        rec.record_datagram(d.data, d.direction, d.t_ns)
        if unflushed_since is None:
            unflushed_since = d.t_ns
        at_risk = max(at_risk, d.t_ns - unflushed_since)  # what a kill right now would lose
    rec.close_old_chunk(0, datagrams[-1].t_ns)
    chunks = rec._w.chunk_count
    open_bytes = os.path.getsize(path)
    start = time.perf_counter()
    rec.close()
    close_s = time.perf_counter() - start
    return {"chunks": chunks, "at_risk_s": round(at_risk * 1e-9, 3), "open_bytes": open_bytes,
            "final_bytes": os.path.getsize(path), "close_s": round(close_s, 2)}


if __name__ == "__main__":
    main()
