"""Issue 11 acceptance 4 and 7: a `vfc fly --log` and a `ground fly --log` file of the same mission both hold
LocationFix, FrameTransform, PoseInFrame, SceneUpdate and Log channels; every foxglove.* schema is byte for
byte the one foxglove-sdk ships; every message decodes with the official protobuf classes
(foxglove-schemas-protobuf) and carries the values of the flight; mode changes appear by name; the data-section
and summary CRCs are the official writer's; @mcap/core reads and decodes all of it."""

from __future__ import annotations

import json
import math
import shutil
import subprocess
import sys
import zlib
from pathlib import Path

import foxglove.messages as fm
import pytest
from foxglove_schemas_protobuf import (
    FrameTransform_pb2, GeoJSON_pb2, LocationFix_pb2, Log_pb2, PoseInFrame_pb2, SceneUpdate_pb2,
)
from mcap.reader import make_reader
from mcap.records import Footer
from mcap.stream_reader import StreamReader

from ground import px4
from ground.cli import main as ground
from logs.reader import LogReader
from vehicle_proc import VehicleProcess

MISSION = Path(__file__).resolve().parents[1] / "missions" / "circle.plan"
JS = Path(__file__).parent / "js"
REQUIRED = {"foxglove.LocationFix", "foxglove.FrameTransform", "foxglove.PoseInFrame", "foxglove.SceneUpdate",
            "foxglove.Log"}
OFFICIAL_PB2 = {"foxglove.LocationFix": LocationFix_pb2.LocationFix,
                "foxglove.FrameTransform": FrameTransform_pb2.FrameTransform,
                "foxglove.PoseInFrame": PoseInFrame_pb2.PoseInFrame, "foxglove.Log": Log_pb2.Log,
                "foxglove.SceneUpdate": SceneUpdate_pb2.SceneUpdate, "foxglove.GeoJSON": GeoJSON_pb2.GeoJSON}


def _sdk_schemas() -> dict[str, bytes]:
    out = {}
    for name in dir(fm):
        cls = getattr(fm, name)
        if isinstance(cls, type) and hasattr(cls, "get_schema"):
            s = cls.get_schema()
            out[s.name] = bytes(s.data)
    return out


@pytest.fixture(scope="module")
def logs(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("fglogs")
    vehicle = tmp / "vehicle.mcap"
    res = subprocess.run([sys.executable, "-m", "vfc.cli", "fly", str(MISSION), "--sensors", "ideal", "--log", str(vehicle)],
                         capture_output=True, text=True, timeout=180)
    assert res.returncode == 0, res.stdout + res.stderr
    station = tmp / "ground.mcap"
    with VehicleProcess(instance=171, speed=10.0) as vp:
        rc = ground(["fly", str(MISSION), "--url", vp.url, "--log", str(station), "--json", "--max-time", "120"])
    assert rc == 0
    return {"vehicle": vehicle, "ground": station}


def _messages(path: Path):
    with open(path, "rb") as f:
        reader = make_reader(f)
        for schema, channel, message in reader.iter_messages(log_time_order=True):
            yield schema, channel, message


@pytest.mark.parametrize("side", ["vehicle", "ground"])
def test_foxglove_schemas_are_the_sdks_byte_for_byte(logs, side):
    official = _sdk_schemas()
    with open(logs[side], "rb") as f:
        summary = make_reader(f).get_summary()
    fox = {s.name: s for s in summary.schemas.values() if s.name.startswith("foxglove.")}
    assert REQUIRED <= set(fox)
    for name, s in fox.items():
        assert s.encoding == "protobuf" and s.data == official[name], name
    for ch in summary.channels.values():
        if summary.schemas[ch.schema_id].name.startswith("foxglove."):
            assert ch.message_encoding == "protobuf", ch.topic


@pytest.mark.parametrize("side", ["vehicle", "ground"])
def test_every_foxglove_message_decodes_with_the_official_classes(logs, side):
    counts: dict[str, int] = {}
    fixes, logs_text, tfs = [], [], []
    for schema, channel, message in _messages(logs[side]):
        cls = OFFICIAL_PB2.get(schema.name)
        if cls is None:
            continue
        msg = cls()
        msg.ParseFromString(message.data)
        assert msg.SerializeToString() == message.data  # nothing unknown, nothing lost
        counts[schema.name] = counts.get(schema.name, 0) + 1
        if schema.name == "foxglove.LocationFix":
            fixes.append(msg)
        elif schema.name == "foxglove.Log":
            logs_text.append(msg.message)
        elif schema.name == "foxglove.FrameTransform":
            tfs.append((message.log_time, msg))
        if schema.name not in ("foxglove.SceneUpdate", "foxglove.GeoJSON"):
            stamp = msg.timestamp.seconds * 10**9 + msg.timestamp.nanos
            assert stamp == message.log_time  # the message's own stamp is its vehicle time
    assert all(counts.get(n, 0) > 0 for n in REQUIRED), counts
    # the circle (missions/circle.plan): 1 m up, 2.5 turns of radius 2 m about home at Zurich
    home = (47.397742, 8.545594, 488.0)
    assert max(f.altitude for f in fixes) == pytest.approx(home[2] + 1.0, abs=0.1)
    assert max(abs(f.latitude - home[0]) for f in fixes) * 111_195 == pytest.approx(2.0, abs=0.15)
    top = max(t.translation.z for _, t in tfs)
    assert top == pytest.approx(1.0, abs=0.1)
    assert max(math.hypot(t.translation.x, t.translation.y) for _, t in tfs) == pytest.approx(2.0, abs=0.15)
    assert all(abs(math.hypot(t.rotation.w, t.rotation.x, t.rotation.y, t.rotation.z) - 1.0) < 1e-6 for _, t in tfs)
    # mode changes by name, arming, mission items
    assert any(text.startswith("Mode: Mission") for text in logs_text), logs_text[:20]
    assert "Armed" in logs_text and any(t.startswith("Mission item ") and t.endswith("reached") for t in logs_text)


@pytest.mark.parametrize("side", ["vehicle", "ground"])
def test_scene_has_the_vehicle_model_and_the_route(logs, side):
    with open(logs[side], "rb") as f:
        plan = json.loads(MISSION.read_text())
        reader = make_reader(f)
        scenes = [m for _, ch, m in reader.iter_messages(topics=["/vehicle/scene"])]
    assert scenes
    scene = SceneUpdate_pb2.SceneUpdate()
    scene.ParseFromString(scenes[-1].data)
    by_id = {e.id: e for e in scene.entities}
    model = by_id["base_link/model"]
    assert model.frame_id == "base_link" and model.frame_locked and len(model.cylinders) == 4
    route = by_id["/vehicle/route"]
    positioned = [it for it in plan["mission"]["items"] if it["params"][4] or it["params"][5]]
    assert route.frame_id == "map" and len(route.lines[0].points) == len(positioned)
    assert max(p.z for p in route.lines[0].points) == pytest.approx(1.0, abs=0.01)


@pytest.mark.parametrize("side", ["vehicle", "ground"])
def test_vehicle_state_names_the_mode(logs, side):
    with LogReader(logs[side]) as r:
        states = r.json_messages("/vehicle/state")
        att = r.json_messages("/vehicle/attitude")
    modes = {m["mode"] for _, m in states}
    assert "Mission" in modes and modes <= set(px4.MODES)
    assert {m["armed"] for _, m in states} >= {True}
    assert max(m["mission_seq"] for _, m in states) >= 3
    assert {"in air", "on ground"} <= {m["landed_state"] for _, m in states}
    assert max(m["alt_up_m"] for _, m in att) == pytest.approx(1.0, abs=0.1)
    assert all(-180.0 <= m["yaw_deg"] <= 180.0 and abs(m["roll_deg"]) < 45.0 for _, m in att)


@pytest.mark.parametrize("side", ["vehicle", "ground"])
def test_data_section_and_summary_crcs_are_the_official_writers(logs, side):
    data = logs[side].read_bytes()
    with open(logs[side], "rb") as f:  # the official reader checks the data-section CRC (and every chunk's)
        records = list(StreamReader(f, validate_crcs=True).records)
    footer = next(r for r in records if isinstance(r, Footer))
    data_end = next(r for r in records if type(r).__name__ == "DataEnd")
    assert data_end.data_section_crc != 0 and footer.summary_crc != 0
    # the summary CRC as mcap's Writer computes it: summary and offsets, then the footer up to its CRC field
    assert zlib.crc32(data[footer.summary_start:len(data) - 8 - 4]) == footer.summary_crc
    start = data.index(b"\x0f", footer.summary_start - 13)  # DataEnd record: opcode 0x0F, length 4, crc
    assert zlib.crc32(data[:start]) == data_end.data_section_crc


@pytest.mark.skipif(shutil.which("node") is None, reason="node not installed: the @mcap/core check needs it")
@pytest.mark.parametrize("side", ["vehicle", "ground"])
def test_official_typescript_reader_decodes_every_message(logs, side):
    if not (JS / "node_modules" / "@mcap" / "core").exists():
        subprocess.run(["npm", "ci", "--prefix", str(JS), "--no-audit", "--no-fund"], check=True,
                       capture_output=True, timeout=120)
    out = subprocess.run(["node", str(JS / "read_log.mjs"), str(logs[side])], capture_output=True, text=True,
                         timeout=120, check=True)
    res = json.loads(out.stdout.strip().splitlines()[-1])
    with LogReader(logs[side]) as r:
        assert res["total"] == sum(r.topics.values())
    assert res["outOfOrder"] == 0
    assert REQUIRED <= set(res["decodedTypes"])
    assert "vehicle" in res["metadata"]
