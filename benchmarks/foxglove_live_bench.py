"""Live Foxglove view benchmark: the real-time factor of `vfc run --speed max` without and with `--foxglove`
and one subscribed client (a plain `websockets` client subscribed to every advertised channel, decoding
nothing, as a viewer that keeps up). Runs alternate (off, on, off, on, ...) so both see the same machine;
medians and the ratio from one run. Measured in the steady state, between two instants after a warm-up
(the vehicle's time_boot_ms read off its telemetry as the GCS): the RTF on the wall clock, and simulated
seconds per CPU second of vfc's main thread (the loop that sets the RTF; foxglove-sdk's server threads run
beside it), which a machine shared with other jobs disturbs much less than the wall clock. Prints a table,
then one JSON object (the last line)."""

from __future__ import annotations

import asyncio
import json
import os
import re
import signal
import socket
import statistics
import struct
import subprocess
import sys
import threading
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

RUN_S = float(os.environ.get("FOXGLOVE_BENCH_S", "10"))
WARM_S = 3.0
PAIRS = int(os.environ.get("FOXGLOVE_BENCH_PAIRS", "5"))
INSTANCE = 178
URL = re.compile(r"ws://127\.0\.0\.1:(\d+)")


class Subscriber(threading.Thread):
    """Subscribes to every channel the server advertises and counts what arrives."""

    def __init__(self, port: int, stop: threading.Event):
        super().__init__(daemon=True)
        self.port, self.stop = port, stop
        self.messages = self.bytes = self.channels = 0

    def run(self) -> None:
        import websockets
        try:
            asyncio.run(self._run())
        except (websockets.ConnectionClosed, OSError):
            pass  # the vehicle stopped first

    async def _run(self) -> None:
        import websockets
        async with websockets.connect(f"ws://127.0.0.1:{self.port}", subprotocols=["foxglove.sdk.v1"],
                                      max_size=None) as ws:
            next_id = 1
            while not self.stop.is_set():
                try:
                    m = await asyncio.wait_for(ws.recv(), 0.2)
                except TimeoutError:
                    continue
                if isinstance(m, str):
                    msg = json.loads(m)
                    if msg["op"] == "advertise":
                        subs = []
                        for c in msg["channels"]:
                            subs.append({"id": next_id, "channelId": c["id"]})
                            next_id += 1
                        self.channels += len(subs)
                        await ws.send(json.dumps({"op": "subscribe", "subscriptions": subs}))
                elif m[0] == 0x01:
                    self.messages += 1
                    self.bytes += len(m)


def _thread_cpu_s(pid: int) -> float:
    """User + system CPU seconds of the process's main thread (Linux /proc)."""
    fields = Path(f"/proc/{pid}/task/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


class BootClock(threading.Thread):
    """Listens as the GCS and keeps the vehicle's latest time_boot_ms (from ATTITUDE), so the steady state
    can be measured between two instants, without the start-up."""

    def __init__(self, sock: socket.socket, stop: threading.Event):
        super().__init__(daemon=True)
        self.sock, self.stop, self.boot_ms = sock, stop, 0

    def run(self) -> None:
        self.sock.settimeout(0.2)
        while not self.stop.is_set():
            try:
                data = self.sock.recv(65535)
            except TimeoutError:
                continue
            if len(data) >= 14 and data[0] == 0xFD and data[7] == 30 and data[8] == 0 and data[9] == 0:
                self.boot_ms = struct.unpack_from("<I", data, 10)[0]


def run_once(foxglove: bool) -> dict:
    gcs = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    gcs.bind(("127.0.0.1", 0))
    cmd = [sys.executable, "-m", "vfc.cli", "run", "--speed", "max", "--instance", str(INSTANCE), "--sensors", "ideal",
           "--gcs", f"127.0.0.1:{gcs.getsockname()[1]}"]  # ideal: as the README's figure was measured + (["--foxglove", "127.0.0.1:0"] if foxglove else [])
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, cwd=ROOT,
                            env=dict(os.environ, PYTHONUNBUFFERED="1"))
    first = proc.stdout.readline()
    stop = threading.Event()
    clock = BootClock(gcs, stop)
    clock.start()
    sub = None
    if foxglove:
        found = URL.search(first)
        if not found:
            proc.kill()
            raise SystemExit(f"no Foxglove URL in: {first!r}")
        sub = Subscriber(int(found.group(1)), stop)
        sub.start()
    time.sleep(WARM_S)  # imports, compiled-code load, the client's subscriptions
    b1, c1, w1 = clock.boot_ms, _thread_cpu_s(proc.pid), time.monotonic()
    m1 = sub.messages if sub else 0
    time.sleep(RUN_S)
    b2, c2, w2 = clock.boot_ms, _thread_cpu_s(proc.pid), time.monotonic()
    m2 = sub.messages if sub else 0
    proc.send_signal(signal.SIGINT)
    proc.communicate(timeout=60)
    stop.set()
    clock.join(5)
    if sub:
        sub.join(5)
    gcs.close()
    sim = (b2 - b1) / 1000.0
    res = {"sim_s": sim, "wall_s": round(w2 - w1, 3), "main_cpu_s": round(c2 - c1, 3),
           "rtf": round(sim / (w2 - w1), 2), "rtf_main_cpu": round(sim / (c2 - c1), 2)}
    if sub:
        res.update(client_msgs_per_s=round((m2 - m1) / (w2 - w1)), channels=sub.channels)
    return res


def main() -> None:
    off, on = [], []
    for _ in range(PAIRS):
        off.append(run_once(False))
        on.append(run_once(True))
    med = statistics.median
    rtf_off, rtf_on = med(r["rtf"] for r in off), med(r["rtf"] for r in on)
    cpu_off, cpu_on = med(r["rtf_main_cpu"] for r in off), med(r["rtf_main_cpu"] for r in on)
    loss, cpu_loss = 1.0 - rtf_on / rtf_off, 1.0 - cpu_on / cpu_off
    pair_loss = med(1.0 - b["rtf_main_cpu"] / a["rtf_main_cpu"] for a, b in zip(off, on))
    msgs = med(r["client_msgs_per_s"] for r in on)
    rows = [("vfc run --speed max: RTF (wall)", f"{rtf_off:.1f}", ", ".join(f"{r['rtf']:.1f}" for r in off)),
            ("  with --foxglove + 1 client", f"{rtf_on:.1f}", ", ".join(f"{r['rtf']:.1f}" for r in on)),
            ("  RTF lost (wall)", f"{100 * loss:.1f} %", "limit 5 %; noisy on a shared machine"),
            ("vfc run --speed max: sim s per main-thread CPU s", f"{cpu_off:.1f}",
             ", ".join(f"{r['rtf_main_cpu']:.1f}" for r in off)),
            ("  with --foxglove + 1 client", f"{cpu_on:.1f}", ", ".join(f"{r['rtf_main_cpu']:.1f}" for r in on)),
            ("  RTF lost (main thread: what sets the RTF)", f"{100 * cpu_loss:.1f} %", "limit 5 %"),
            ("  median of the pairs' losses (main thread)", f"{100 * pair_loss:.1f} %", ""),
            ("  client received", f"{msgs:,.0f} msg/s", f"{on[0]['channels']} channels subscribed")]
    for name, value, note in rows:
        print(f"{name:<48} {value:>10}   {note}")
    print(json.dumps({"rtf_off": rtf_off, "rtf_on": rtf_on, "rtf_loss_pct": round(100 * loss, 2),
                      "rtf_main_cpu_off": cpu_off, "rtf_main_cpu_on": cpu_on,
                      "rtf_main_cpu_loss_pct": round(100 * cpu_loss, 2),
                      "pair_loss_main_cpu_pct": round(100 * pair_loss, 2), "client_msgs_per_s": msgs,
                      "warm_s": WARM_S, "run_s": RUN_S, "pairs": PAIRS, "runs_off": off, "runs_on": on}))


if __name__ == "__main__":
    main()
