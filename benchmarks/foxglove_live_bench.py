"""Live Foxglove view benchmark: the real-time factor of `vfc run --speed max` without and with `--foxglove`
and one subscribed client (a plain `websockets` client subscribed to every advertised channel, decoding
nothing, as a viewer that keeps up). Runs alternate (off, on, off, on, ...) so both see the same machine;
medians and the ratio from one run. Three figures: the wall-clock RTF `vfc run` reports; simulated seconds
per CPU second of the whole vfc process (the foxglove server's threads included); and per CPU second of its
main thread alone (the loop that sets the RTF; the server's threads run beside it), which a machine shared
with other jobs disturbs much less than the wall clock. Prints a table, then one JSON object (last line)."""

from __future__ import annotations

import asyncio
import json
import os
import re
import resource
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


def run_once(foxglove: bool) -> dict:
    cmd = [sys.executable, "-m", "vfc.cli", "run", "--speed", "max", "--instance", str(INSTANCE),
           "--gcs", f"127.0.0.1:{free_udp_port()}"] + (["--foxglove", "127.0.0.1:0"] if foxglove else [])
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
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
    main_cpu = _thread_cpu_s(proc.pid)
    proc.send_signal(signal.SIGINT)
    out, _ = proc.communicate(timeout=60)
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu_s = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    stop.set()
    if sub:
        sub.join(5)
    line = next(x for x in out.splitlines() if "stopped:" in x)
    summary = json.loads(line.split("stopped:", 1)[1])
    res = {"rtf": summary["rtf"], "sim_s": summary["sim_s"], "wall_s": summary["wall_s"],
           "cpu_s": round(cpu_s, 3), "rtf_cpu": round(summary["sim_s"] / cpu_s, 2),
           "main_cpu_s": round(main_cpu, 3), "rtf_main_cpu": round(summary["sim_s"] / main_cpu, 2)}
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
    cpu_off = statistics.median(r["rtf_cpu"] for r in off)
    cpu_on = statistics.median(r["rtf_cpu"] for r in on)
    cpu_loss = 1.0 - cpu_on / cpu_off
    pair_loss = statistics.median(1.0 - b["rtf_cpu"] / a["rtf_cpu"] for a, b in zip(off, on))
    main_off = statistics.median(r["rtf_main_cpu"] for r in off)
    main_on = statistics.median(r["rtf_main_cpu"] for r in on)
    main_loss = 1.0 - main_on / main_off
    pair_wall = statistics.median(1.0 - b["rtf"] / a["rtf"] for a, b in zip(off, on))
    msgs = statistics.median(r["client_messages"] / r["wall_s"] for r in on)
    rows = [("vfc run --speed max, RTF (wall)", f"{rtf_off:.1f}", ", ".join(f"{r['rtf']:.1f}" for r in off)),
            ("  with --foxglove + 1 client", f"{rtf_on:.1f}", ", ".join(f"{r['rtf']:.1f}" for r in on)),
            ("  RTF lost (wall)", f"{100 * loss:.1f} %", "limit 5 %; noisy on a shared machine"),
            ("vfc run --speed max, sim s per CPU s", f"{cpu_off:.1f}", ", ".join(f"{r['rtf_cpu']:.1f}" for r in off)),
            ("  with --foxglove + 1 client", f"{cpu_on:.1f}", ", ".join(f"{r['rtf_cpu']:.1f}" for r in on)),
            ("  RTF lost (per CPU second)", f"{100 * cpu_loss:.1f} %", "limit 5 %"),
            ("vfc run --speed max, sim s per main-thread CPU s", f"{main_off:.1f}",
             ", ".join(f"{r['rtf_main_cpu']:.1f}" for r in off)),
            ("  with --foxglove + 1 client", f"{main_on:.1f}", ", ".join(f"{r['rtf_main_cpu']:.1f}" for r in on)),
            ("  RTF lost (main thread, what sets the RTF)", f"{100 * main_loss:.1f} %", "limit 5 %"),
            ("  median of the pairs' losses: wall", f"{100 * pair_wall:.1f} %", ""),
            ("  median of the pairs' losses: per CPU s", f"{100 * pair_loss:.1f} %", ""),
            ("  client received", f"{msgs:,.0f} msg/s", f"{on[0]['channels']} channels subscribed")]
    for name, value, note in rows:
        print(f"{name:<48} {value:>10}   {note}")
    print(json.dumps({"rtf_off": rtf_off, "rtf_on": rtf_on, "rtf_loss_pct": round(100 * loss, 2),
                      "rtf_cpu_off": cpu_off, "rtf_cpu_on": cpu_on, "rtf_cpu_loss_pct": round(100 * cpu_loss, 2),
                      "pair_loss_wall_pct": round(100 * pair_wall, 2), "pair_loss_cpu_pct": round(100 * pair_loss, 2),
                      "rtf_main_cpu_off": main_off, "rtf_main_cpu_on": main_on,
                      "rtf_main_cpu_loss_pct": round(100 * main_loss, 2),
                      "client_msgs_per_s": round(msgs), "run_s": RUN_S, "pairs": PAIRS, "runs_off": off,
                      "runs_on": on}))


if __name__ == "__main__":
    main()
