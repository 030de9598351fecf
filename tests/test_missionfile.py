"""ground.missionfile: shipped missions, round trips, WPL parsing, error messages, geo conversion."""

from __future__ import annotations

import json
import math
from dataclasses import replace
from pathlib import Path

import pytest

from ground import missionfile as mf
from ground.missionfile import Mission, MissionFileError, MissionItem
from missions import make_missions

MISSIONS_DIR = Path(__file__).resolve().parent.parent / "missions"
HOME = (47.397742, 8.545594, 488.0)
NAN = math.nan
MM = 1e-3


def load_shipped(name: str) -> Mission:
    return mf.load(MISSIONS_DIR / name)


def local(item: MissionItem) -> tuple[float, float]:
    north, east, _ = mf.global_to_local(HOME, item.x, item.y, HOME[2])
    return north, east


def commands(mission: Mission) -> list[int]:
    return [item.command for item in mission.items]


def one_line_error(excinfo: pytest.ExceptionInfo) -> str:
    text = str(excinfo.value)
    assert "\n" not in text and "\r" not in text
    return text


# ---------------------------------------------------------------------------------------------
# Shipped missions


@pytest.mark.parametrize("filename", sorted(make_missions.MISSIONS))
def test_shipped_plan_loads_with_home_and_numbering(filename: str) -> None:
    mission = load_shipped(filename)
    assert mission.home == HOME
    assert mission.source == str(MISSIONS_DIR / filename)
    assert [item.seq for item in mission.items] == list(range(len(mission.items)))
    assert all(item.mission_type == 0 and item.autocontinue == 1 for item in mission.items)
    assert mission.fence == [] and mission.rally == []
    assert mission.items[0].command == mf.CMD_NAV_TAKEOFF
    assert mission.items[-1].command == mf.CMD_NAV_LAND
    assert all(item.frame == mf.FRAME_GLOBAL_RELATIVE_ALT for item in mission.items if item.is_global())


@pytest.mark.parametrize("filename", sorted(make_missions.MISSIONS))
def test_shipped_plan_is_what_the_generator_writes(filename: str) -> None:
    expected = mf.dumps_plan(make_missions.MISSIONS[filename]())
    assert (MISSIONS_DIR / filename).read_text(encoding="utf-8") == expected


@pytest.mark.parametrize("filename", sorted(make_missions.MISSIONS))
def test_shipped_plan_has_qgc_layout(filename: str) -> None:
    doc = json.loads((MISSIONS_DIR / filename).read_text(encoding="utf-8"))
    assert (doc["fileType"], doc["version"], doc["groundStation"]) == ("Plan", 1, "QGroundControl")
    m = doc["mission"]
    assert (m["version"], m["firmwareType"], m["vehicleType"], m["globalPlanAltitudeMode"]) == (2, 12, 2, 1)
    assert m["plannedHomePosition"] == list(HOME)
    assert doc["geoFence"] == {"version": 2, "polygons": [], "circles": []}
    assert doc["rallyPoints"] == {"version": 2, "points": []}
    for jump_id, item in enumerate(m["items"], start=1):
        assert item["type"] == "SimpleItem" and item["doJumpId"] == jump_id and len(item["params"]) == 7
        if item["frame"] == 3:
            assert (item["AltitudeMode"], item["AMSLAltAboveTerrain"]) == (1, None)
            assert item["Altitude"] == item["params"][6]
        else:
            assert "Altitude" not in item


def test_hover_plan() -> None:
    mission = load_shipped("hover.plan")
    assert commands(mission) == [22, 19, 21]
    takeoff, loiter, land = mission.items
    assert takeoff.z == 1.0 and math.isnan(takeoff.param4)
    assert (loiter.param1, loiter.param3, loiter.z) == (120.0, 0.0, 1.0)
    for item in mission.items:
        assert all(abs(d) < MM for d in local(item))


def test_circle_plan_lasts_at_least_a_minute() -> None:
    mission = load_shipped("circle.plan")
    assert commands(mission) == [22, 178, 18, 21]
    takeoff, speed, turns, land = mission.items
    assert takeoff.z == 1.0
    assert (speed.frame, speed.param1, speed.param2) == (mf.FRAME_MISSION, 1.0, 0.5)
    assert (turns.param1, turns.param3, turns.z) == (2.5, 2.0, 1.0)
    assert turns.param3 > 0  # clockwise seen from above (MAVLink sign convention)
    duration_s = turns.param1 * 2 * math.pi * turns.param3 / speed.param2
    assert duration_s == pytest.approx(62.83, abs=0.01) and duration_s >= 60.0
    assert all(abs(d) < MM for d in local(turns))
    assert all(abs(d) < MM for d in local(land))


def test_l_flight_plan_geometry() -> None:
    mission = load_shipped("l-flight.plan")
    assert commands(mission) == [22, 178, 16, 115, 16, 178, 21]
    takeoff, speed, wp1, yaw, wp2, descent, land = mission.items
    assert (takeoff.z, takeoff.param4) == (1.0, 0.0)
    # cruise such that a 5 m rest-to-rest leg (jerk 4 m/s^3, acceleration 3 m/s^2) averages
    # 1.0 m/s over the time its set-point moves at >= 3 cm/s (the vehicle trails the slow start)
    from vfc.trajectory import leg_time
    assert speed.param1 == 1.0
    assert 5.0 / leg_time(5.0, speed.param2, 3.0, 4.0, 0.03) == pytest.approx(1.0, abs=1e-3)
    assert (descent.param1, descent.param2) == (3.0, 0.009)
    north, east = local(wp1)
    assert north == pytest.approx(5.0, abs=MM) and east == pytest.approx(0.0, abs=MM)
    assert (wp1.param1, wp1.param4, wp1.z) == (1.0, 0.0, 1.0)
    assert (yaw.frame, yaw.param1, yaw.param2, yaw.param3, yaw.param4) == (2, 90.0, 0.0, -1.0, 1.0)
    north2, east2 = local(wp2)
    assert north2 - north == pytest.approx(0.0, abs=MM) and east2 - east == pytest.approx(-5.0, abs=MM)
    assert (wp2.param1, wp2.param4, wp2.z) == (1.0, 270.0, 1.0)
    assert (land.x, land.y) == (wp2.x, wp2.y)


def test_payload_setpoint_plan() -> None:
    mission = load_shipped("payload-setpoint.plan")
    assert commands(mission) == [22, 16, 19, 21]
    _, wp, loiter, land = mission.items
    north, east = local(wp)
    assert north == pytest.approx(1.0, abs=MM) and east == pytest.approx(1.0, abs=MM) and wp.z == 2.0
    assert loiter.param1 == 30.0 and (loiter.x, loiter.y, loiter.z) == (wp.x, wp.y, wp.z)
    assert (land.x, land.y) == (wp.x, wp.y)


def test_payload_ellipse_plan() -> None:
    mission = load_shipped("payload-ellipse.plan")
    assert commands(mission) == [22, 178] + [16] * 37 + [21]
    takeoff, speed, *laps, land = mission.items
    assert takeoff.z == 1.5 and (speed.param1, speed.param2) == (1.0, 0.5)
    points = [local(wp) for wp in laps]
    assert points[0] == pytest.approx((2.0, 0.0), abs=MM)
    assert (laps[0].x, laps[0].y) == (laps[-1].x, laps[-1].y)  # closes exactly at the start vertex
    for k, (north, east) in enumerate(points):
        assert (north / 2.0) ** 2 + (east / 1.0) ** 2 == pytest.approx(1.0, abs=1e-6)
        theta = 2 * math.pi * (k % 36) / 36
        assert (north, east) == pytest.approx((2.0 * math.cos(theta), -math.sin(theta)), abs=MM)
    # Shoelace area with (east, north) as (x, y): positive = counter-clockwise seen from above.
    area = 0.5 * sum(e1 * n2 - e2 * n1 for (n1, e1), (n2, e2) in zip(points, points[1:]))
    assert area == pytest.approx(math.pi * 2.0 * 1.0, rel=0.01) and area > 0
    for wp in laps:
        assert (wp.z, wp.param1, wp.param2) == (1.5, 0.0, 0.3) and math.isnan(wp.param4)
    assert all(abs(d) < MM for d in local(land))


# ---------------------------------------------------------------------------------------------
# Round trips


def rich_mission() -> Mission:
    """Every feature at once: NaNs, DO_JUMP, MISSION/local/absolute frames, fence, rally."""
    lat, lon, alt = HOME
    items = [
        MissionItem(0, 3, 22, param4=NAN, x=lat, y=lon, z=10.0),
        MissionItem(1, 3, 16, param1=1.5, param4=NAN, x=lat + 1e-4, y=lon, z=12.5),
        MissionItem(2, 0, 16, autocontinue=0, x=lat + 2e-4, y=lon - 1e-4, z=500.25),
        MissionItem(3, 2, 178, param1=1.0, param2=3.0, param3=-1.0),
        MissionItem(4, 1, 16, x=3.0, y=-4.0, z=-2.0),
        MissionItem(5, 2, 177, param1=1.0, param2=3.0),  # jump back to seq 1, three times
        MissionItem(6, 10, 16, x=lat, y=lon + 1e-4, z=NAN),
        MissionItem(7, 2, 20),
    ]
    fence = mf._fence_items(
        [(True, [(lat + 1e-3, lon - 1e-3), (lat + 1e-3, lon + 1e-3), (lat - 1e-3, lon + 1e-3)]),
         (False, [(lat, lon), (lat + 1e-5, lon), (lat, lon + 1e-5), (lat - 1e-5, lon)])],
        [(True, (lat, lon), 150.0), (False, (lat + 5e-4, lon), 5.5)],
        (lat - 5e-4, lon, 20.0))
    rally = mf._rally_items([(lat + 3e-4, lon + 3e-4, 30.0), (lat - 3e-4, lon, 25.0)])
    return Mission(items=items, home=HOME, fence=fence, rally=rally, cruise_speed=15.0, hover_speed=2.5)


def test_rich_mission_round_trips_through_plan() -> None:
    mission = rich_mission()
    text = mf.dumps_plan(mission)
    again = mf.loads_plan(text, "rich.plan")
    assert again.equivalent(mission)
    assert mf.dumps_plan(again) == text
    doc = json.loads(text)
    jump = doc["mission"]["items"][5]
    assert jump["params"][0] == 2 and doc["mission"]["items"][1]["doJumpId"] == 2  # doJumpId, from 1
    assert [len(p["polygon"]) for p in doc["geoFence"]["polygons"]] == [3, 4]
    assert doc["geoFence"]["breachReturn"] == [HOME[0] - 5e-4, HOME[1], 20.0]
    assert [c["circle"]["radius"] for c in doc["geoFence"]["circles"]] == [150.0, 5.5]
    assert len(doc["rallyPoints"]["points"]) == 2


def test_fence_and_rally_items_are_what_qgc_uploads() -> None:
    mission = rich_mission()
    assert [i.command for i in mission.fence] == [5001] * 3 + [5002] * 4 + [5003, 5004, 5000]
    assert [i.param1 for i in mission.fence[:7]] == [3.0] * 3 + [4.0] * 4
    assert [i.param1 for i in mission.fence[7:9]] == [150.0, 5.5]
    assert all(i.frame == 0 and i.autocontinue == 0 and i.mission_type == 1 for i in mission.fence[:9])
    assert mission.fence[9].frame == 3
    assert all(i.command == 5100 and i.frame == 3 and i.mission_type == 2 for i in mission.rally)


@pytest.mark.parametrize("filename", sorted(make_missions.MISSIONS))
def test_shipped_plan_round_trips_through_plan_and_wpl(filename: str, tmp_path: Path) -> None:
    mission = load_shipped(filename)
    mf.save_plan(mission, tmp_path / "again.plan")
    assert mf.load(tmp_path / "again.plan").equivalent(mission)
    mf.save_wpl(mission, tmp_path / "again.waypoints")
    via_wpl = mf.load(tmp_path / "again.waypoints")
    assert via_wpl.home == mission.home
    assert len(via_wpl.items) == len(mission.items)
    assert all(a.equivalent(b) for a, b in zip(via_wpl.items, mission.items))


def test_plan_to_wpl_keeps_every_item_field_and_jump_target() -> None:
    mission = replace(rich_mission(), fence=[], rally=[])
    text = mf.dumps_wpl(mission)
    jump_line = text.splitlines()[1 + 1 + 5]  # header, home, then line index 6 = seq 5
    assert jump_line.split("\t")[:5] == ["6", "0", "2", "177", "2.0"]  # line index of seq 1
    again = mf.loads_wpl(text, "rich.waypoints")
    assert again.home == HOME
    assert all(a.equivalent(b) for a, b in zip(again.items, mission.items))
    assert len(again.items) == len(mission.items) and again.items[5].param1 == 1.0
    assert mf.loads_wpl(mf.dumps_wpl(again)).equivalent(again)


def test_current_flag_survives_wpl() -> None:
    mission = Mission(items=[MissionItem(0, 3, 16, current=1, x=1.0, y=2.0, z=3.0)], home=HOME)
    assert mf.loads_wpl(mf.dumps_wpl(mission)).items[0].current == 1


def test_home_none_round_trips_through_plan_as_nulls() -> None:
    mission = Mission(items=[MissionItem(0, 2, 20)])
    text = mf.dumps_plan(mission)
    assert json.loads(text)["mission"]["plannedHomePosition"] == [None, None, None]
    assert mf.loads_plan(text).equivalent(mission)


# ---------------------------------------------------------------------------------------------
# Hand-written inputs


HAND_WPL = (
    "QGC WPL 110\n"
    "0\t1\t0\t16\t0\t0\t0\t0\t47.3977420\t8.5455940\t488.000000\t1\n"
    "\n"
    "1\t0\t3\t22\t0.000000\t0.000000\t0.000000\tnan\t47.3977420\t8.5455940\t5.000000\t1\n"
    "2\t0\t3\t16\t2.000000\t0.000000\t0.000000\t0.000000\t47.3978320\t8.5455940\t5.000000\t1\n"
    "3\t0\t3\t16\t0.000000\t0.000000\t0.000000\t0.000000\t47.3978320\t8.5457270\t5.000000\t1\n"
    "4\t0\t2\t177\t2.000000\t4.000000\t0.000000\t0.000000\t0.000000\t0.000000\t0.000000\t1\n"
    "5\t0\t3\t21\t0.000000\t0.000000\t0.000000\t0.000000\t47.3977420\t8.5455940\t0.000000\t1\n"
)


def test_hand_written_wpl_parses() -> None:
    mission = mf.loads_wpl(HAND_WPL, "hand.waypoints")
    assert mission.home == (47.397742, 8.545594, 488.0)
    assert commands(mission) == [22, 16, 16, 177, 21]
    assert [item.seq for item in mission.items] == [0, 1, 2, 3, 4]
    takeoff, wp1, wp2, jump, land = mission.items
    assert takeoff.frame == 3 and takeoff.z == 5.0 and math.isnan(takeoff.param4)
    assert (wp1.param1, wp1.x, wp1.y) == (2.0, 47.397832, 8.545594)
    assert jump.param1 == 1.0 and jump.param2 == 4.0  # line 2 is wp1, seq 1
    assert mission.items[int(jump.param1)] is wp1
    assert local(wp1) == pytest.approx((10.0075, 0.0), abs=MM)  # 9e-5 deg of latitude on PX4's 6371 km sphere
    assert mission.source == "hand.waypoints"


def test_load_wpl_and_load_plan_read_files(tmp_path: Path) -> None:
    path = tmp_path / "hand.waypoints"
    path.write_text(HAND_WPL, encoding="utf-8")
    assert mf.load_wpl(path).equivalent(mf.loads_wpl(HAND_WPL))
    assert mf.load_plan(MISSIONS_DIR / "hover.plan").equivalent(make_missions.hover())


def test_load_detects_format_by_content(tmp_path: Path) -> None:
    wpl = tmp_path / "mission.plan"  # a WPL file with the wrong extension
    wpl.write_text(HAND_WPL, encoding="utf-8")
    assert commands(mf.load(wpl)) == [22, 16, 16, 177, 21]
    plan = tmp_path / "mission.txt"
    plan.write_text(mf.dumps_plan(rich_mission()), encoding="utf-8")
    assert mf.load(plan).equivalent(rich_mission())


def survey_plan(complex_type: str = "survey") -> str:
    """A plan with a survey whose generated items are stored, then a DO_JUMP into the survey."""
    def simple(jump_id: int, command: int, frame: int, params: list) -> dict:
        return {"type": "SimpleItem", "autoContinue": True, "command": command, "doJumpId": jump_id,
                "frame": frame, "params": params}

    lat, lon, _ = HOME
    items = [
        simple(1, 22, 3, [0, 0, 0, None, lat, lon, 10]),
        {"type": "ComplexItem", "complexItemType": complex_type, "version": 5,
         "TransectStyleComplexItem": {"version": 1, "Items": [
             simple(2, 16, 3, [0, 0, 0, None, lat + 1e-4, lon, 20]),
             simple(3, 206, 2, [5, 0, 1, 0, 0, 0, 0]),
             simple(4, 16, 3, [0, 0, 0, None, lat + 1e-4, lon + 1e-4, 20]),
         ]}},
        simple(5, 177, 2, [4, 2, 0, 0, 0, 0, 0]),
        simple(6, 21, 3, [0, 0, 0, None, lat, lon, 0]),
    ]
    return json.dumps({"fileType": "Plan", "version": 1, "groundStation": "QGroundControl",
                       "mission": {"version": 2, "firmwareType": 12, "vehicleType": 2,
                                   "plannedHomePosition": list(HOME), "items": items},
                       "geoFence": {"version": 2, "polygons": [], "circles": []},
                       "rallyPoints": {"version": 2, "points": []}}, indent=2)


@pytest.mark.parametrize("complex_type", ["survey", "CorridorScan"])
def test_transect_complex_item_is_flattened(complex_type: str) -> None:
    mission = mf.loads_plan(survey_plan(complex_type), "survey.plan")
    assert commands(mission) == [22, 16, 206, 16, 177, 21]
    assert mission.items[4].param1 == 3.0  # doJumpId 4 is the third survey item, seq 3
    assert mission.cruise_speed is None and mission.hover_speed is None


# ---------------------------------------------------------------------------------------------
# Broken inputs: one line naming file, place and field


def minimal_plan(items: list, **mission_keys) -> str:
    mission = {"version": 2, "firmwareType": 12, "vehicleType": 2, "plannedHomePosition": list(HOME),
               "items": items, **mission_keys}
    return json.dumps({"fileType": "Plan", "version": 1, "groundStation": "QGroundControl",
                       "mission": mission})


def waypoint(params: list, frame: int = 3, command: int = 16) -> dict:
    return {"type": "SimpleItem", "autoContinue": True, "command": command, "doJumpId": 1,
            "frame": frame, "params": params}


GOOD_WP = waypoint([0, 0, 0, None, HOME[0], HOME[1], 5])


def test_malformed_json_names_line_and_column() -> None:
    text = '{\n  "fileType": "Plan",\n  "version": 1,\n  "mission": {"items": [}\n}\n'
    with pytest.raises(MissionFileError) as excinfo:
        mf.loads_plan(text, "missions/broken.plan")
    msg = one_line_error(excinfo)
    assert msg.startswith("missions/broken.plan: line 4 column 25: invalid JSON")


def test_nan_token_is_not_json() -> None:
    with pytest.raises(MissionFileError) as excinfo:
        mf.loads_plan('{"fileType": "Plan", "version": NaN}', "x.plan")
    assert "NaN is not JSON" in one_line_error(excinfo)


def test_missing_mission_key() -> None:
    with pytest.raises(MissionFileError) as excinfo:
        mf.loads_plan('{"fileType": "Plan", "version": 1, "groundStation": "QGroundControl"}', "x.plan")
    assert one_line_error(excinfo) == 'x.plan: "mission": missing'


def test_null_latitude_on_waypoint() -> None:
    items = [GOOD_WP, waypoint([0, 0, 0, None, None, HOME[1], 5])]
    with pytest.raises(MissionFileError) as excinfo:
        mf.loads_plan(minimal_plan(items), "x.plan")
    assert one_line_error(excinfo) == (
        "x.plan: item 1: params[4] (latitude): a NAV item in a global frame needs a finite value, got nan")


def test_string_in_params() -> None:
    items = [GOOD_WP, GOOD_WP, GOOD_WP, waypoint([0, 0, 0, None, HOME[0], HOME[1], "abc"])]
    with pytest.raises(MissionFileError) as excinfo:
        mf.loads_plan(minimal_plan(items), "missions/x.plan")
    assert one_line_error(excinfo) == (
        'missions/x.plan: item 3: params[6] (altitude): expected a number or null, got "abc"')


def test_unknown_complex_item_names_index_and_type() -> None:
    items = [GOOD_WP, GOOD_WP, {"type": "ComplexItem", "complexItemType": "StructureScan", "version": 3}]
    with pytest.raises(MissionFileError) as excinfo:
        mf.loads_plan(minimal_plan(items), "x.plan")
    msg = one_line_error(excinfo)
    assert msg.startswith('x.plan: item 2: "complexItemType": "StructureScan" is not supported')


def test_complex_item_after_a_survey_names_both_numberings() -> None:
    doc = json.loads(survey_plan())
    doc["mission"]["items"].append({"type": "ComplexItem", "complexItemType": "fwLandingPattern"})
    with pytest.raises(MissionFileError) as excinfo:
        mf.loads_plan(json.dumps(doc), "x.plan")
    expected = 'x.plan: item 6 (mission.items[4]): "complexItemType": "fwLandingPattern"'
    assert expected in one_line_error(excinfo)


@pytest.mark.parametrize("item, expected", [
    (waypoint([0, 0, 0, None, HOME[0], HOME[1], 5], frame=15), "item 0: frame: 15 is not a MAV_FRAME value"),
    (waypoint([0, 0, 0, None, HOME[0], HOME[1], 5], command=16.5), 'item 0: "command": expected an integer'),
    (waypoint([0, 0, 0, HOME[0], HOME[1], 5]), 'item 0: "params": expected 7 values, got 6'),
    (dict(GOOD_WP, autoContinue=1), 'item 0: "autoContinue": expected true or false, got 1'),
    (waypoint([9, 0, 0, 0, 0, 0, 0], frame=2, command=177),
     "item 0: params[0] (DO_JUMP target): no item has doJumpId 9"),
    (dict(GOOD_WP, type="Waypoint"),
     'item 0: "type": expected "SimpleItem" or "ComplexItem", got "Waypoint"'),
])
def test_bad_simple_items(item: dict, expected: str) -> None:
    with pytest.raises(MissionFileError) as excinfo:
        mf.loads_plan(minimal_plan([item]), "x.plan")
    assert one_line_error(excinfo).startswith(f"x.plan: {expected}")


def test_bad_fence_vertex() -> None:
    doc = json.loads(minimal_plan([GOOD_WP]))
    doc["geoFence"] = {"version": 2, "circles": [], "polygons": [
        {"version": 1, "inclusion": True, "polygon": [[47.0, 8.0], [47.1, "x"], [47.2, 8.1]]}]}
    with pytest.raises(MissionFileError) as excinfo:
        mf.loads_plan(json.dumps(doc), "x.plan")
    assert one_line_error(excinfo) == (
        'x.plan: geoFence.polygons[0].polygon[1]: [1] (longitude): expected a number, got "x"')


def test_wrong_wpl_column_count_names_line() -> None:
    lines = HAND_WPL.splitlines()
    lines[4] = "\t".join(lines[4].split("\t")[:-1])  # drop autocontinue from item seq 1
    with pytest.raises(MissionFileError) as excinfo:
        mf.loads_wpl("\n".join(lines), "x.waypoints")
    msg = one_line_error(excinfo)
    assert msg.startswith("x.waypoints: line 5 (item 1): expected 12 tab-separated columns")
    assert msg.endswith("got 11")


@pytest.mark.parametrize("line, expected", [
    ("1\t0\t3\t16\t0\t0\t0\t0\t47.39\tabc\t5\t1",
     'line 3 (item 0): y (longitude): expected a number, got "abc"'),
    ("1\t0\t3.0\t16\t0\t0\t0\t0\t47.39\t8.54\t5\t1",
     'line 3 (item 0): frame: expected an integer, got "3.0"'),
    ("2\t0\t3\t16\t0\t0\t0\t0\t47.39\t8.54\t5\t1", "line 3 (item 0): index: expected 1"),
    ("1\t0\t2\t177\t0\t1\t0\t0\t0\t0\t0\t1",
     "line 3 (item 0): param1 (DO_JUMP target): expected the line index"),
    ("1\t0\t3\t16\t0\t0\t0\t0\t47.39\t8.54\t5\t2", "line 3 (item 0): autocontinue: expected 0 or 1, got 2"),
])
def test_bad_wpl_values(line: str, expected: str) -> None:
    text = "QGC WPL 110\n0\t1\t0\t16\t0\t0\t0\t0\t47.39\t8.54\t488\t1\n" + line + "\n"
    with pytest.raises(MissionFileError) as excinfo:
        mf.loads_wpl(text, "x.waypoints")
    assert one_line_error(excinfo).startswith(f"x.waypoints: {expected}")


def test_wrong_wpl_header() -> None:
    with pytest.raises(MissionFileError) as excinfo:
        mf.loads_wpl("QGC WPL 120\n", "x.waypoints")
    assert one_line_error(excinfo) == 'x.waypoints: line 1: expected "QGC WPL 110", got "QGC WPL 120"'


def test_missing_file(tmp_path: Path) -> None:
    path = tmp_path / "nope.plan"
    with pytest.raises(MissionFileError) as excinfo:
        mf.load(path)
    assert one_line_error(excinfo) == f"{path}: cannot read file: No such file or directory"


def test_unrecognised_content(tmp_path: Path) -> None:
    path = tmp_path / "notes.txt"
    path.write_text("hello\n", encoding="utf-8")
    with pytest.raises(MissionFileError) as excinfo:
        mf.load(path)
    assert "neither a QGC .plan (JSON) nor a QGC WPL 110 file" in one_line_error(excinfo)


# ---------------------------------------------------------------------------------------------
# Writers refuse what they cannot round-trip


def test_wpl_refuses_fence_and_missing_home() -> None:
    with pytest.raises(MissionFileError, match="no fence or rally points"):
        mf.dumps_wpl(rich_mission())
    with pytest.raises(MissionFileError, match="Mission.home is None"):
        mf.dumps_wpl(Mission(items=[]))


def test_writers_refuse_bad_jump_target_and_numbering() -> None:
    jump = Mission(items=[MissionItem(0, 2, 177, param1=3.0)], home=HOME)
    with pytest.raises(MissionFileError) as excinfo:
        mf.dumps_plan(jump, "x.plan")
    assert one_line_error(excinfo) == (
        "x.plan: item 0: params[0] (DO_JUMP target): expected a mission seq (0..0), got 3")
    with pytest.raises(MissionFileError, match="expected seq 1"):
        mf.dumps_wpl(Mission(items=[MissionItem(0, 2, 20), MissionItem(5, 2, 20)], home=HOME))


def test_plan_refuses_fence_items_it_cannot_store() -> None:
    mission = rich_mission()
    tilted = list(mission.fence)
    tilted[7] = replace(tilted[7], frame=3)  # circles are always frame 0 in a .plan
    with pytest.raises(MissionFileError, match="fence item 7: does not fit the .plan layout"):
        mf.dumps_plan(replace(mission, fence=tilted))
    short = mission.fence[:2]  # a 3-vertex polygon cut after two vertices
    with pytest.raises(MissionFileError, match="fence item 0: expected a run of 3 vertices"):
        mf.dumps_plan(replace(mission, fence=short))


def test_plan_refuses_infinity_and_unset_fence_coordinates() -> None:
    mission = Mission(items=[MissionItem(0, 2, 178, param2=math.inf)], home=HOME)
    with pytest.raises(MissionFileError, match="item 0: params\\[1\\] \\(param2\\): infinity"):
        mf.dumps_plan(mission)
    rich = rich_mission()
    rally = [replace(rich.rally[0], y=NAN)]
    with pytest.raises(MissionFileError, match="rally item 0: y \\(longitude\\): expected a finite value"):
        mf.dumps_plan(replace(rich, rally=rally))
    with pytest.raises(MissionFileError, match='"hoverSpeed": expected a finite speed'):
        mf.dumps_plan(replace(rich, hover_speed=NAN))


# ---------------------------------------------------------------------------------------------
# MISSION_ITEM_INT fields


def test_int_fields_scale_per_frame() -> None:
    item = MissionItem(0, 3, 16, x=47.3977419, y=8.545594, z=5.0)
    assert item.to_int_fields() == (473977419, 85455940)
    assert MissionItem(0, 1, 16, x=3.25, y=-4.0).to_int_fields() == (32500, -40000)
    assert MissionItem(0, 2, 178, x=0.0, y=NAN).to_int_fields() == (0, mf.INT32_MAX)
    with pytest.raises(ValueError):
        MissionItem(0, 2, 178, x=0.5).to_int_fields()
    back = MissionItem.from_int_fields(0, 3, 22, 0, 1, 0.0, 0.0, 0.0, NAN, mf.INT32_MAX, 85455940, 5.0)
    assert math.isnan(back.x) and back.y == 8.545594 and math.isnan(back.param4)


@pytest.mark.parametrize("item", rich_mission().items + rich_mission().fence + rich_mission().rally)
def test_int_fields_round_trip_to_1e7(item: MissionItem) -> None:
    x, y = item.to_int_fields()
    back = MissionItem.from_int_fields(item.seq, item.frame, item.command, item.current, item.autocontinue,
                                       item.param1, item.param2, item.param3, item.param4, x, y, item.z,
                                       item.mission_type)
    for attr in ("x", "y"):
        original, restored = getattr(item, attr), getattr(back, attr)
        assert (math.isnan(original) and math.isnan(restored)) or abs(original - restored) <= 0.5e-7
    assert back.equivalent(replace(item, x=back.x, y=back.y))


# ---------------------------------------------------------------------------------------------
# Local <-> global (PX4's projection, logs.geodesy)


def haversine_m(lat1: float, lon1: float, lat2: float, lon2: float) -> float:
    p1, p2 = math.radians(lat1), math.radians(lat2)
    dp, dl = p2 - p1, math.radians(lon2 - lon1)
    h = math.sin(dp / 2) ** 2 + math.cos(p1) * math.cos(p2) * math.sin(dl / 2) ** 2
    return 2 * mf.EARTH_RADIUS_M * math.asin(math.sqrt(h))


OFFSETS = [(100.0, 0.0, 0.0), (0.0, 100.0, 5.0), (-70.7, 70.7, -3.0), (-100.0, -100.0, 100.0),
           (0.001, -0.002, 0.0), (37.5, -99.9, 1.5)]


@pytest.mark.parametrize("north, east, up", OFFSETS)
def test_local_global_round_trip_to_1e8_m(north: float, east: float, up: float) -> None:
    # PX4's projection is trigonometric: a double's last digit of latitude is already 1e-9 m
    lat, lon, alt = mf.local_to_global(HOME, north, east, up)
    n2, e2, u2 = mf.global_to_local(HOME, lat, lon, alt)
    assert abs(n2 - north) < 1e-8 and abs(e2 - east) < 1e-8 and abs(u2 - up) < 1e-9
    assert alt == HOME[2] + up


@pytest.mark.parametrize("north, east, up", OFFSETS)
def test_flat_earth_distance_within_1_mm_of_great_circle(north: float, east: float, up: float) -> None:
    lat, lon, _ = mf.local_to_global(HOME, north, east, up)
    assert abs(haversine_m(HOME[0], HOME[1], lat, lon) - math.hypot(north, east)) < MM


def test_100_m_north_is_100_m() -> None:
    lat, lon, _ = mf.local_to_global(HOME, 100.0, 0.0, 0.0)
    assert lon == HOME[1]
    assert math.radians(lat - HOME[0]) * 6371000.0 == pytest.approx(100.0, abs=1e-9)  # PX4 CONSTANTS_RADIUS_OF_EARTH
    assert haversine_m(HOME[0], HOME[1], lat, lon) == pytest.approx(100.0, abs=1e-6)
