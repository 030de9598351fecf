"""Live Foxglove view benchmark: the real-time factor of `vfc run --speed max` without and with `--foxglove`
and one subscribed client (a plain `websockets` client subscribed to every advertised channel, decoding
nothing, as a viewer that keeps up). Runs alternate (off, on, off, on, ...) so both see the same machine;
medians and the ratio from one run. Prints a table, then one JSON object (the last line)."""

from __future__ import annotations

import asyncio
import json
import os
import re
import signal
import statistics
import subprocess
import sys
import threading
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "tests"))

from vehicle_proc import free_udp_port  # noqa: E402

RUN_S = float(os.environ.get("FOXGLOVE_BENCH_S", "12"))
PAIRS = int(os.environ.get("FOXGLOVE_BENCH_PAIRS", "3"))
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


def run_once(foxglove: bool) -> dict:
    cmd = [sys.executable, "-m", "vfc.cli", "run", "--speed", "max", "--instance", str(INSTANCE),
           "--gcs", f"127.0.0.1:{free_udp_port()}"] + (["--foxglove", "127.0.0.1:0"] if foxglove else [])
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, cwd=ROOT,
                            env=dict(os.environ, PYTHONUNBUFFERED="1"))
    first = proc.stdout.readline()
    sub, stop = None, threading.Event()
    if foxglove:
        found = URL.search(first)
        if not found:
            proc.kill()
            raise SystemExit(f"no Foxglove URL in: {first!r}")
        sub = Subscriber(int(found.group(1)), stop)
        sub.start()
    time.sleep(RUN_S)
    proc.send_signal(signal.SIGINT)
    out, _ = proc.communicate(timeout=60)
    stop.set()
    if sub:
        sub.join(5)
    line = next(x for x in out.splitlines() if "stopped:" in x)
    summary = json.loads(line.split("stopped:", 1)[1])
    res = {"rtf": summary["rtf"], "sim_s": summary["sim_s"], "wall_s": summary["wall_s"]}
    if sub:
        res.update(client_messages=sub.messages, client_mb=round(sub.bytes / 1e6, 2), channels=sub.channels)
    return res


def main() -> None:
    off, on = [], []
    for _ in range(PAIRS):
        off.append(run_once(False))
        on.append(run_once(True))
    rtf_off = statistics.median(r["rtf"] for r in off)
    rtf_on = statistics.median(r["rtf"] for r in on)
    loss = 1.0 - rtf_on / rtf_off
    msgs = statistics.median(r["client_messages"] / r["wall_s"] for r in on)
    rows = [("vfc run --speed max, RTF", f"{rtf_off:.1f}", ", ".join(f"{r['rtf']:.1f}" for r in off)),
            ("  with --foxglove + 1 client, RTF", f"{rtf_on:.1f}", ", ".join(f"{r['rtf']:.1f}" for r in on)),
            ("  RTF lost", f"{100 * loss:.1f} %", "limit 5 %"),
            ("  client received", f"{msgs:,.0f} msg/s", f"{on[0]['channels']} channels subscribed")]
    for name, value, note in rows:
        print(f"{name:<36} {value:>12}   {note}")
    print(json.dumps({"rtf_off": rtf_off, "rtf_on": rtf_on, "rtf_loss_pct": round(100 * loss, 2),
                      "client_msgs_per_s": round(msgs), "run_s": RUN_S, "pairs": PAIRS, "runs_off": off,
                      "runs_on": on}))


if __name__ == "__main__":
    main()
