"""MAVLink endpoint benchmarks (issue 4, "Performance"): `vfc run` subprocesses on loopback, driven by a
pymavlink ground station (tests/test_link_support.py's Gcs, plus a tight-loop uploader here).

1. COMMAND_LONG -> COMMAND_ACK latency at --speed 1: N commands (SET_MESSAGE_INTERVAL, answered
   ACCEPTED), one at a time; median and p99 per run (target: < 5 ms).
2. Real-time factor of `vfc run --speed max` with telemetry at the default rates and one GCS
   connected (heartbeats, receiving everything) while it flies the L mission (missions/l-flight.plan,
   133 s simulated): simulated time from the telemetry's time_boot_ms between the arming and the
   auto-disarm after landing, over the wall time between (target: >= 50x). The vehicle's own summary
   (whole run, idle time included) is printed too.
3. Mission upload of 500 NAV_WAYPOINTs over loopback at --speed 1: MISSION_COUNT to the final
   MISSION_ACK, the ground station answering each MISSION_REQUEST_INT at once (target: < 2 s).

Each figure is the median of --runs runs (default 3) in this one process. Prints a table, then the
same figures as one JSON object on the last line. Rerun:

    .venv/bin/python benchmarks/link_bench.py [--runs 3] [--commands 200] [--items 500]
"""

from __future__ import annotations

import argparse
import json
import math
import os
import re
import select
import statistics
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "tests"))
sys.path.insert(0, str(ROOT))
os.environ["MAVLINK20"] = "1"

from test_link_support import HOME, Gcs, Vehicle, mav  # noqa: E402

from ground.missionfile import load, local_to_global  # noqa: E402

INSTANCE = 66  # and 67, 68: own ports, clear of the tests' instances


def percentile(values: list[float], q: float) -> float:
    s = sorted(values)
    return s[min(len(s) - 1, int(q * len(s)))]


def start(instance: int, speed: str) -> tuple[Gcs, Vehicle]:
    gcs = Gcs()
    vehicle = Vehicle(instance, gcs.port, speed=speed)
    gcs.wait_vehicle(vehicle.sysid)
    return gcs, vehicle


# ---- 1. command latency ----------------------------------------------------------------------------
def command_latency(n: int) -> dict:
    gcs, vehicle = start(INSTANCE, "1")
    try:
        lat = []
        for i in range(n):
            ack, dt = gcs.command(
                vehicle.sysid, mav.MAV_CMD_SET_MESSAGE_INTERVAL, mav.MAVLINK_MSG_ID_HOME_POSITION, 0
            )
            assert ack.result == mav.MAV_RESULT_ACCEPTED
            lat.append(dt * 1e3)
    finally:
        vehicle.stop()
        gcs.close()
    return {"median_ms": statistics.median(lat), "p99_ms": percentile(lat, 0.99), "max_ms": max(lat), "n": n}


# ---- 2. real-time factor while flying ------------------------------------------------------------------
def flight_rtf() -> dict:
    gcs, vehicle = start(INSTANCE + 1, "max")
    sysid = vehicle.sysid
    try:
        mission = load(ROOT / "missions" / "l-flight.plan")
        items = [
            mav.MAVLink_mission_item_int_message(
                sysid, 1, it.seq, it.frame, it.command, int(it.seq == 0), it.autocontinue,
                it.param1, it.param2, it.param3, it.param4, *it.to_int_fields(), it.z, 0,
            )
            for it in mission.items
        ]
        assert fast_upload(gcs, sysid, items) == mav.MAV_MISSION_ACCEPTED
        # Mission mode first, then arm (QGC's order for PX4): at max speed the pre-flight auto-disarm
        # (10 s simulated) would come before a second command
        ack, _ = gcs.command(sysid, mav.MAV_CMD_DO_SET_MODE, 1, 4, 4)
        assert ack.result == mav.MAV_RESULT_ACCEPTED, ack.result
        since = gcs.mark()
        ack, _ = gcs.command(sysid, mav.MAV_CMD_COMPONENT_ARM_DISARM, 1)
        assert ack.result == mav.MAV_RESULT_ACCEPTED, ack.result
        wall0 = time.monotonic()
        boot0 = next(m.time_boot_ms for _, m in gcs.log[since:] if hasattr(m, "time_boot_ms"))
        gcs.wait(
            "HEARTBEAT",
            lambda m: m.get_srcComponent() == 1 and not m.base_mode & mav.MAV_MODE_FLAG_SAFETY_ARMED,
            60, since, sysid,
        )
        wall1 = time.monotonic()
        boot1 = max(m.time_boot_ms for _, m in gcs.log[since:] if hasattr(m, "time_boot_ms"))
        texts = [m.text for m in gcs.messages("STATUSTEXT", since, sysid)]
        assert any("after landing" in t for t in texts), texts
        received = len(gcs.log) - since
    finally:
        vehicle.stop()
        gcs.close()
    summary = json.loads(re.search(r"stopped: (\{.*\})", vehicle.stdout).group(1))
    sim = (boot1 - boot0) / 1e3
    return {
        "rtf": sim / (wall1 - wall0),
        "sim_s": sim,
        "wall_s": wall1 - wall0,
        "gcs_msgs_per_wall_s": received / (wall1 - wall0),
        "vehicle_summary_rtf": summary["rtf"],
    }


# ---- 3. mission upload ---------------------------------------------------------------------------------
def fast_upload(gcs: Gcs, sysid: int, items: list, timeout: float = 30.0) -> int:
    """MISSION_COUNT, then answer every MISSION_REQUEST_INT the moment it arrives; the final ACK type."""
    sock = gcs.sock
    me = gcs.mav.srcSystem
    gcs.send(mav.MAVLink_mission_count_message(sysid, 1, len(items), 0))
    end = time.monotonic() + timeout
    resend = time.monotonic() + 1.0
    while time.monotonic() < end:
        r, _, _ = select.select([sock], [], [], 0.05)
        if not r:
            if time.monotonic() > resend:  # nothing asked yet: our MISSION_COUNT was lost
                gcs.send(mav.MAVLink_mission_count_message(sysid, 1, len(items), 0))
                resend = time.monotonic() + 1.0
            continue
        while True:
            try:
                data, addr = sock.recvfrom(65535)
            except BlockingIOError:
                break
            gcs.peers.add(addr)
            gcs.mav.buf, gcs.mav.buf_index = bytearray(), 0
            gcs.mav.expected_length = mav.HEADER_LEN_V1 + 2
            for m in gcs.mav.parse_buffer(data) or []:
                t = m.get_type()
                if getattr(m, "target_system", None) != me or m.get_srcSystem() != sysid:
                    continue
                if t == "MISSION_REQUEST_INT":
                    resend = math.inf
                    gcs.send(items[m.seq])
                elif t == "MISSION_ACK":
                    return m.type
    raise AssertionError("upload: no final MISSION_ACK")


def mission_upload(n_items: int) -> dict:
    gcs, vehicle = start(INSTANCE + 2, "1")
    sysid = vehicle.sysid
    try:
        items = []
        for i in range(n_items):
            lat, lon, _ = local_to_global(HOME, 2.0 * math.cos(i * 0.1), 2.0 * math.sin(i * 0.1), 0.0)
            items.append(
                mav.MAVLink_mission_item_int_message(
                    sysid, 1, i, mav.MAV_FRAME_GLOBAL_RELATIVE_ALT, mav.MAV_CMD_NAV_WAYPOINT, int(i == 0), 1,
                    0, 0.3, 0, math.nan, int(round(lat * 1e7)), int(round(lon * 1e7)), 2.0, 0,
                )
            )
        t0 = time.monotonic()
        result = fast_upload(gcs, sysid, items)
        dt = time.monotonic() - t0
        assert result == mav.MAV_MISSION_ACCEPTED, result
    finally:
        vehicle.stop()
        gcs.close()
    return {"seconds": dt, "items": n_items, "ms_per_item": dt / n_items * 1e3}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=3)
    ap.add_argument("--commands", type=int, default=200)
    ap.add_argument("--items", type=int, default=500)
    args = ap.parse_args()

    lat = [command_latency(args.commands) for _ in range(args.runs)]
    rtf = [flight_rtf() for _ in range(args.runs)]
    up = [mission_upload(args.items) for _ in range(args.runs)]

    def med(rows, key):
        return statistics.median(r[key] for r in rows)

    figures = {
        "command_ack_median_ms": round(med(lat, "median_ms"), 3),
        "command_ack_p99_ms": round(med(lat, "p99_ms"), 3),
        "command_ack_max_ms": round(med(lat, "max_ms"), 3),
        "commands_per_run": args.commands,
        "flight_rtf": round(med(rtf, "rtf"), 1),
        "flight_sim_s": round(med(rtf, "sim_s"), 1),
        "flight_wall_s": round(med(rtf, "wall_s"), 2),
        "flight_gcs_msgs_per_wall_s": round(med(rtf, "gcs_msgs_per_wall_s")),
        "vehicle_summary_rtf": round(med(rtf, "vehicle_summary_rtf"), 1),
        "upload_s": round(med(up, "seconds"), 3),
        "upload_items": args.items,
        "upload_ms_per_item": round(med(up, "ms_per_item"), 3),
        "runs": args.runs,
    }
    ok = {
        "latency": figures["command_ack_p99_ms"] < 5.0 and figures["command_ack_median_ms"] < 5.0,
        "rtf": figures["flight_rtf"] >= 50.0,
        "upload": figures["upload_s"] < 2.0,
    }
    figures["targets_met"] = ok
    rows = [
        ("COMMAND_LONG -> ACK, --speed 1", f"median {figures['command_ack_median_ms']:.2f} ms, "
         f"p99 {figures['command_ack_p99_ms']:.2f} ms (max {figures['command_ack_max_ms']:.2f})", "< 5 ms",
         ok["latency"]),
        ("RTF --speed max, L mission, 1 GCS", f"{figures['flight_rtf']:.0f}x ({figures['flight_sim_s']:.0f} s sim "
         f"in {figures['flight_wall_s']:.2f} s; {figures['flight_gcs_msgs_per_wall_s']} msg/s to the GCS; "
         f"whole run {figures['vehicle_summary_rtf']:.0f}x)", ">= 50x", ok["rtf"]),
        (f"mission upload, {args.items} items, --speed 1", f"{figures['upload_s']:.3f} s "
         f"({figures['upload_ms_per_item']:.2f} ms/item)", "< 2 s", ok["upload"]),
    ]
    w = max(len(r[0]) for r in rows)
    v = max(len(r[1]) for r in rows)
    print(f"vfc run MAVLink benchmarks, median of {args.runs} runs")
    print(f"{'figure':<{w}}  {'measured':<{v}}  {'target':<7} verdict")
    for name, value, target, good in rows:
        print(f"{name:<{w}}  {value:<{v}}  {target:<7} {'PASS' if good else 'FAIL'}")
    print(json.dumps(figures))
    return 0


if __name__ == "__main__":
    sys.exit(main())
