"""The ground station against a running `vfc run`: protocols, the mission report, one-line errors."""

import json
import math
import time

import pytest

from conftest import MISSIONS
from ground import missionfile as mf
from ground.cli import main as ground
from ground.station import LinkTimeout, Station, VehicleRefused
from vehicle_proc import VehicleProcess, free_udp_port


@pytest.fixture(scope="module")
def vehicle():
    with VehicleProcess(instance=21, speed=8.0) as proc:
        yield proc


@pytest.fixture
def station(vehicle):
    st = Station(vehicle.url)
    st.wait_vehicle(15.0)
    yield st
    st.close()


def test_status_parameters_and_mission_round_trip(station, vehicle):
    v = station.vehicle()
    assert v.sysid == 22 and v.mode == "Hold" and not v.armed
    value, ptype = station.param_get("MPC_XY_CRUISE")
    assert value == pytest.approx(5.0)
    assert station.param_set("MPC_XY_CRUISE", 4.5) == pytest.approx(4.5)
    assert station.param_get("SYS_AUTOSTART") == (4001.0, 6)  # INT32, byte-wise encoded
    with pytest.raises(VehicleRefused, match="MPC_XY_CRUISE: the vehicle kept 4.5"):
        station.param_set("MPC_XY_CRUISE", 500.0)
    plan = mf.load(MISSIONS / "l-flight.plan")
    station.mission_upload(plan.items)
    back = station.mission_download()
    assert len(back) == len(plan.items)
    for a, b in zip(back, plan.items):
        assert a.command == b.command and a.frame == b.frame
        assert a.x == pytest.approx(b.x, abs=1e-7) and a.y == pytest.approx(b.y, abs=1e-7)
        assert a.z == pytest.approx(b.z, abs=1e-4)


def test_refused_mission_names_the_code_and_item(station, tmp_path):
    plan = mf.load(MISSIONS / "hover.plan")
    bad = list(plan.items)
    bad[1] = mf.MissionItem(1, 3, 16, 0, 1, 0, 0, 0, math.nan, bad[1].x, bad[1].y, 1000.0)
    with pytest.raises(VehicleRefused) as err:
        station.mission_upload(bad)
    assert "MAV_MISSION_INVALID_PARAM7" in str(err.value) and "item 1" in str(err.value)


def test_ground_fly_l_mission_report_passes(vehicle, capsys):
    rc = ground(["fly", str(MISSIONS / "l-flight.plan"), "--url", vehicle.url, "--json", "--max-time", "120"])
    report = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    failed = [v for v in report["verdicts"] if not v["pass"]]
    assert rc == 0 and not failed, failed


@pytest.mark.parametrize("content,where", [
    ('{"fileType": "Plan", "mission": {', "line 1"),
    ('{"fileType": "Plan", "version": 1}', "mission"),
    ('QGC WPL 110\n0\t1\t0\t16\t0\t0\t0\t0\t47.3\t8.5\t488\t1\n1\t0\t3\t16\t0\t0\t0\tx\t47.3\t8.5\t1\t1\n', "line 3 (item 0): param4"),
    ('QGC WPL 110\n0\t1\t0\t16\t0\t0\t0\t0\t47.3\t8.5\t488\t1\n', "no items"),
])
def test_broken_plan_files_give_one_line_errors(tmp_path, capsys, content, where):
    path = tmp_path / ("bad.plan" if content.startswith("{") else "bad.txt")
    path.write_text(content)
    rc = ground(["mission", "check", str(path)])
    err = capsys.readouterr().err.strip()
    assert rc == 2 and len(err.splitlines()) == 1 and where in err, err


def _hover_plan_with(change) -> str:
    plan = json.loads((MISSIONS / "hover.plan").read_text())
    change(plan["mission"]["items"][1])
    return json.dumps(plan)


@pytest.mark.parametrize("change,where", [
    (lambda it: it.__setitem__("command", 31999), "item 1: command 31999 is not a MAVLink command"),
    (lambda it: it["params"].__setitem__(4, 95.0), "item 1: latitude (x): 95.0 is outside +-90 deg"),
    (lambda it: it["params"].__setitem__(5, 200.0), "item 1: longitude (y): 200.0 is outside +-180 deg"),
    (lambda it: it["params"].__setitem__(6, None), "item 1: altitude (z): nan is not a number"),
    (lambda it: it["params"].__setitem__(0, "abc"), 'item 1: params[0] (param1): expected a number'),
    (lambda it: it.pop("command"), 'item 1: "command": missing'),
])
def test_plan_items_no_vehicle_can_fly_are_refused_offline(tmp_path, capsys, change, where):
    path = tmp_path / "bad.plan"
    path.write_text(_hover_plan_with(change))
    for command in (["mission", "check", str(path)], ["fly", str(path), "--timeout", "0.5"]):
        rc = ground(command)
        err = capsys.readouterr().err.strip()
        assert rc == 2 and len(err.splitlines()) == 1 and where in err and "bad.plan" in err, err


def test_no_vehicle_times_out_with_a_hint(capsys):
    port = free_udp_port()
    t0 = time.monotonic()
    rc = ground(["status", "--url", f"udpin:127.0.0.1:{port}", "--timeout", "1.5"])
    err = capsys.readouterr().err.strip()
    assert rc == 4 and time.monotonic() - t0 < 4.0
    assert "no answer within 1.5 s" in err and "is the vehicle running" in err and len(err.splitlines()) == 1


def test_station_timeout_is_an_exception_not_a_hang():
    st = Station(f"udpin:127.0.0.1:{free_udp_port()}")
    with pytest.raises(LinkTimeout):
        st.wait_vehicle(0.5)
    st.close()


def test_ground_cli_commands_against_the_vehicle(vehicle, tmp_path, capsys):
    url = ["--url", vehicle.url]
    assert ground(["status", "--json", *url]) == 0
    status = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert status["sysid"] == 22 and status["armed"] is False and abs(status["lat"] - 47.397742) < 1e-4
    assert ground(["watch", "--duration", "2", *url]) == 0
    table = capsys.readouterr().out.strip().splitlines()
    assert len(table) >= 2 and all("vehicle 22" in line and "msg/s" in line for line in table)
    assert ground(["param", "set", "MIS_TAKEOFF_ALT", "3", *url]) == 0
    assert ground(["param", "get", "MIS_TAKEOFF_ALT", *url]) == 0
    assert capsys.readouterr().out.strip().splitlines()[-1] == "MIS_TAKEOFF_ALT 3"
    saved = tmp_path / "p.params"
    assert ground(["param", "save", str(saved), *url]) == 0
    assert "\tMIS_TAKEOFF_ALT\t3\t9" in saved.read_text()
    assert ground(["mission", "clear", *url]) == 0
    # Mission mode without a mission: the vehicle refuses, exit 3 with its MAV_RESULT
    assert ground(["mode", "Mission", *url]) == 3
    err = capsys.readouterr().err.strip()
    assert "MAV_CMD_DO_SET_MODE: MAV_RESULT_" in err and "no valid mission" in err and len(err.splitlines()) == 1
    out = tmp_path / "down.txt"
    assert ground(["mission", "upload", str(MISSIONS / "hover.plan"), *url]) == 0
    assert ground(["mission", "download", str(out), *url]) == 0
    assert mf.load(out).items[1].param1 == 120.0  # the loiter time came back
    assert ground(["takeoff", "2", *url]) == 0
    st = Station(vehicle.url)
    v = st.wait_vehicle(10.0)
    st.wait_for(lambda: v.last("GLOBAL_POSITION_INT") is not None and
                v.last("GLOBAL_POSITION_INT").relative_alt > 1900, 20.0, "climb to 2 m")
    st.close()
    assert ground(["land", *url]) == 0
    st = Station(vehicle.url)
    v = st.wait_vehicle(10.0)
    st.wait_for(lambda: not v.armed and v.landed_state == 1, 40.0, "landing and disarm")
    st.close()


def test_do_set_home_moves_home_position_and_return(vehicle):
    from ground.station import mav
    st = Station(vehicle.url)
    v = st.wait_vehicle(20.0)
    lat, lon, _ = mf.local_to_global((47.397742, 8.545594, 488.0), 3.0, 2.0, 0.0)
    # COMMAND_INT carries lat/lon as 1e7 integers (COMMAND_LONG's float32 would lose ~0.4 m)
    st.command(mav.MAV_CMD_DO_SET_HOME, (0, 0, 0, 0, round(lat * 1e7), round(lon * 1e7), 488.0), use_int=True)
    v.home = None
    home = st.home()
    assert home[0] == pytest.approx(lat, abs=2e-7) and home[1] == pytest.approx(lon, abs=2e-7)
    with pytest.raises(VehicleRefused, match="MAV_RESULT_DENIED"):
        st.command(mav.MAV_CMD_DO_SET_HOME, (0, 0, 0, 0, math.nan, lon, 488.0))
    st.close()
