"""Logs acceptance 2, 5, 7 and the layout: byte-exact frames, decoded and Foxglove channels, metadata,
the official TypeScript reader, .tlog through mavlogdump and back, plot data equal to the log."""

from __future__ import annotations

import hashlib
import json
import math
import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

os.environ["MAVLINK20"] = "1"
from mcap.reader import make_reader
from pymavlink.dialects.v20 import common as mav

from logs import synthetic, topics
from logs.enu import euler_to_quat, ned_frd_to_enu_flu
from logs.plots import nan_equal, plot_data, write_plots
from logs.reader import LogReader
from logs.tlog import export_tlog, import_tlog, read_tlog

from fgproto import proto_messages, stamp_ns

JS = Path(__file__).parent / "js"


def _reject(token: str) -> None:
    raise ValueError(f"{token} is not JSON")


@pytest.fixture(scope="module")
def flight_log(tmp_path_factory):
    path = tmp_path_factory.mktemp("logs") / "flight.mcap"
    datagrams = synthetic.record(str(path), 60.0)
    return path, datagrams


def test_frames_read_back_byte_exact_in_order(flight_log):
    path, datagrams = flight_log
    with LogReader(path) as r:
        assert not r.recovered
        frames = r.frames()
    assert [(f.publish_time, f.direction, f.data) for f in frames] == [(d.t_ns, d.direction, d.data)
                                                                       for d in datagrams]
    kinds = {d.data[0] for d in datagrams}
    assert kinds == {0xFD, 0xFE}  # MAVLink 2 and a MAVLink 1 radio
    assert any(d.data[0] == 0xFD and d.data[2] & 1 for d in datagrams)  # signed frames kept


def test_python_mcap_reader_reads_every_channel_in_log_time_order(flight_log):
    path, datagrams = flight_log
    with open(path, "rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        last, n = -1, 0
        for schema, channel, message in reader.iter_messages(log_time_order=True):
            assert message.log_time >= last
            last = message.log_time
            if channel.message_encoding == "json":
                json.loads(message.data, parse_constant=_reject)  # JSON.parse refuses NaN and Infinity
            n += 1
        assert n == summary.statistics.message_count
        names = {s.name for s in summary.schemas.values()}
        assert {"mavlink.RawFrame", "foxglove.LocationFix", "foxglove.FrameTransform", "foxglove.PoseInFrame",
                "foxglove.Log", "foxglove.GeoJSON", "mavlink.common.ATTITUDE"} <= names
        assert {m.name for m in reader.iter_metadata()} >= {"recording", "vehicle", "parameters", "mission"}
        assert {a.name for a in reader.iter_attachments()} == {"mission.plan", "parameters.params"}


def test_decoded_channels_equal_pymavlink(flight_log):
    path, datagrams = flight_log
    parser = mav.MAVLink(None)
    expected: dict[str, list] = {}
    for d in datagrams:
        for m in parser.parse_buffer(d.data) or []:
            expected.setdefault(topics.decoded_topic(m.get_srcSystem(), m.get_srcComponent(), m.get_type()), []) \
                .append(m)
    with LogReader(path) as r:
        got = r.json_topics(expected)
    for topic, msgs in expected.items():
        assert len(got[topic]) == len(msgs), topic
        for (_, obj), m in zip(got[topic], msgs):
            for name in m.fieldnames:
                want = getattr(m, name)
                if isinstance(want, float) and not math.isfinite(want):
                    assert obj[name] is None
                else:
                    assert obj[name] == pytest.approx(want), (topic, name)


def test_foxglove_channels_convert_ned_to_enu(flight_log):
    path, _ = flight_log
    with LogReader(path) as r:
        lpn = r.vehicle_messages("LOCAL_POSITION_NED")
        gpi = r.vehicle_messages("GLOBAL_POSITION_INT")
    tf, gps, log = (proto_messages(path, t) for t in (topics.TF, topics.GPS, topics.LOG))
    assert tf and gps and log
    times = [t for t, _ in lpn]
    import bisect
    for t, m in tf:
        assert m.parent_frame_id == "map" and m.child_frame_id == "base_link"
        assert stamp_ns(m.timestamp) == t
        i = bisect.bisect_right(times, t)  # the latest LOCAL_POSITION_NED at or before t (or one at t)
        got = (m.translation.x, m.translation.y, m.translation.z)
        assert any(got == pytest.approx((p["y"], p["x"], -p["z"])) for _, p in lpn[max(0, i - 2):i])
    assert len(tf) > 1500
    # heading north, level: yaw +90 degrees about ENU up
    w, x, y, z = ned_frd_to_enu_flu(euler_to_quat(0, 0, 0))
    assert (w, x, y, z) == pytest.approx((math.sqrt(0.5), 0, 0, math.sqrt(0.5)))
    # heading east in NED is yaw 0 in ENU (facing +x = east)
    assert ned_frd_to_enu_flu(euler_to_quat(0, 0, math.pi / 2)) == pytest.approx((1, 0, 0, 0), abs=1e-12)
    assert [g.latitude for _, g in gps] == pytest.approx([m["lat"] * 1e-7 for _, m in gpi])
    texts = [e for _, e in log if e.name.startswith("mavlink/")]
    assert {e.message for e in texts} >= {"Takeoff complete", "Landing"}
    assert all(e.level in (2, 3) for e in texts)


@pytest.mark.skipif(shutil.which("node") is None or shutil.which("npm") is None,
                    reason="node/npm not installed: the @mcap/core check needs them")
def test_official_typescript_reader(flight_log):
    path, datagrams = flight_log
    if not (JS / "node_modules" / "@mcap" / "core").exists():
        subprocess.run(["npm", "ci", "--prefix", str(JS), "--no-audit", "--no-fund"], check=True,
                       capture_output=True, timeout=120)
    out = subprocess.run(["node", str(JS / "read_log.mjs"), str(path)], capture_output=True, text=True,
                         timeout=60, check=True)
    res = json.loads(out.stdout.strip().splitlines()[-1])
    with LogReader(path) as r:
        assert res["counts"] == {t: n for t, n in r.topics.items() if n}
        assert res["total"] == sum(r.topics.values())
    assert res["outOfOrder"] == 0
    for d in ("rx", "tx"):
        want = hashlib.sha256(b"".join(x.data for x in datagrams if x.direction == d)).hexdigest()
        assert res["sha256"][d] == want
    assert {"vehicle", "parameters", "recording", "mission"} <= set(res["metadata"])
    # protobufjs decoded every foxglove.* message with the schema stored in the file
    assert {"foxglove.LocationFix", "foxglove.FrameTransform", "foxglove.PoseInFrame", "foxglove.Log",
            "foxglove.SceneUpdate", "foxglove.GeoJSON"} <= set(res["decodedTypes"])


def test_tlog_export_reads_in_mavlogdump_and_imports_back(flight_log, tmp_path):
    path, datagrams = flight_log
    tlog = tmp_path / "flight.tlog"
    assert export_tlog(path, tlog) == len(datagrams)
    records = list(read_tlog(tlog))
    assert [f for _, f in records] == [d.data for d in datagrams]
    assert all(abs(t * 1000 - d.t_ns) < 4000 for (t, _), d in zip(records, datagrams))
    import importlib.util
    mavlogdump = importlib.util.find_spec("pymavlink.tools.mavlogdump").origin  # it parses argv on import
    out = subprocess.run([sys.executable, mavlogdump, "--types", "ATTITUDE,HEARTBEAT", str(tlog)],
                         capture_output=True, text=True, timeout=60)
    assert out.returncode == 0, out.stderr
    lines = out.stdout.splitlines()
    assert sum("ATTITUDE {" in ln for ln in lines) == 3000
    assert sum("HEARTBEAT {" in ln for ln in lines) == 180
    back = tmp_path / "back.mcap"
    assert import_tlog(tlog, back) == len(datagrams)
    with LogReader(back) as r:
        frames = r.frames()
    assert [(f.direction, f.data) for f in frames] == [(d.direction, d.data) for d in datagrams]


def test_plot_data_equal_the_log(flight_log, tmp_path):
    path, _ = flight_log
    with LogReader(path) as r:
        data = plot_data(r)
        t0 = r.start_ns
        gpi = r.vehicle_messages("GLOBAL_POSITION_INT")
        lpn = r.vehicle_messages("LOCAL_POSITION_NED")
        att = r.vehicle_messages("ATTITUDE")
        ss = r.vehicle_messages("SYS_STATUS")
        bs = r.vehicle_messages("BATTERY_STATUS")
    assert nan_equal(data["altitude"]["alt_m"], [m["relative_alt"] * 1e-3 for _, m in gpi])
    assert nan_equal(data["altitude"]["t"], [(t - t0) * 1e-9 for t, _ in gpi])
    assert nan_equal(data["track"]["north_m"], [m["x"] for _, m in lpn])
    assert nan_equal(data["track"]["east_m"], [m["y"] for _, m in lpn])
    assert nan_equal(data["trajectory3d"]["up_m"], [-m["z"] for _, m in lpn])
    assert nan_equal(data["euler"]["yaw_deg"], np.degrees([m["yaw"] for _, m in att]))
    assert nan_equal(data["velocity"]["ground_speed"], [math.hypot(m["vx"], m["vy"]) for _, m in lpn])
    assert nan_equal(data["power"]["power_w"],
                     [(m["voltage_battery"] * 1e-3) * (m["current_battery"] * 1e-2) for _, m in ss])
    assert nan_equal(data["energy"]["used_j"], [m["energy_consumed"] * 100.0 for _, m in bs])
    assert data["energy"]["capacity_j"] == pytest.approx(1500 * 3.6 * 3 * 3.7)
    # the planned square, in metres from home
    assert data["track"]["plan_north_m"] == pytest.approx([0, 20, 20, 0, 0, 0], abs=1e-3)
    assert data["track"]["plan_east_m"] == pytest.approx([0, 0, 20, 20, 0, 0], abs=1e-3)
    # landing: the EXTENDED_SYS_STATE LANDING run, its slow end under the 1 cm/s limit
    land = data["landing"]
    assert 24.0 < land["window_s"][0] < 26.0 and len(land["t"]) > 100
    assert land["descent_cm_s"][-30:] == pytest.approx([0.8] * 30, abs=1e-4)
    files = write_plots(path, tmp_path / "plots")
    assert {f.name for f in files} == {"altitude.png", "track_xy.png", "trajectory_3d.png", "euler.png",
                                       "velocity.png", "power.png", "energy.png", "landing_descent.png"}
    assert all(f.stat().st_size > 20_000 for f in files)


def test_internal_channels_and_report(tmp_path):
    from logs.info import log_info
    from logs.writer import Recorder
    path = tmp_path / "vehicle.mcap"
    t0 = 1_700_000_000_000_000_000
    with Recorder(path, side="vehicle") as rec:
        for i in range(100):
            t = t0 + i * 20_000_000
            rec.write_internal(topics.TRUE_STATE, t, {"x": 0.01 * i, "y": 0.0, "z": -1.0, "vx": 0.5, "vy": 0.0,
                                                      "vz": 0.0, "roll": 0.0, "pitch": 0.0, "yaw": math.nan})
            rec.write_internal(topics.LOAD, t, {"alpha": 0.1, "beta": -0.1, "swing_deg": 8.1 - 0.01 * i})
            rec.write_internal(topics.POWER, t, {"power_w": 51.2, "energy_used_j": 1.0 * i, "capacity_j": 59940.0})
        rec.write_report({"verdicts": [{"name": "touchdown speed", "value": 0.009, "limit": 0.01, "pass": True,
                                        "detail": "m/s"}]})
    with LogReader(path) as r:
        truth = r.json_messages(topics.TRUE_STATE)
        assert truth[5][1]["yaw"] is None and truth[5][1]["x"] == 0.05
        data = plot_data(r)
    assert nan_equal(data["load"]["swing_deg"], [8.1 - 0.01 * i for i in range(100)])
    assert data["energy"]["capacity_j"] == 59940.0
    info = log_info(path)
    assert info["verdicts"][0]["pass"] and info["side"] == "vehicle"


def test_cli_errors_are_one_line_exit_2(tmp_path):
    bad = tmp_path / "bad.mcap"
    bad.write_bytes(b"not an mcap at all")
    for argv in (["log", "info", str(tmp_path / "missing.mcap")], ["log", "plot", str(bad), "-o", str(tmp_path)],
                 ["log", "export", "--tlog", str(bad)], ["log", "import", str(bad)], ["replay", str(bad)]):
        out = subprocess.run([sys.executable, "-m", "logs.cli", *argv], capture_output=True, text=True, timeout=60)
        assert out.returncode == 2, (argv, out.stderr)
        assert len(out.stderr.strip().splitlines()) == 1 and ("bad.mcap" in out.stderr or "missing" in out.stderr)
    out = subprocess.run([sys.executable, "-m", "logs.cli", "log", "--help"], capture_output=True, text=True)
    assert out.returncode == 0 and "info" in out.stdout
