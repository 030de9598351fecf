"""Failsafes, pre-arm checks and mission validation: the autopilot refuses or recovers, and says why."""

import math
from dataclasses import replace

import numpy as np
import pytest

from conftest import MISSIONS, fly_args
from ground.missionfile import Mission, MissionItem, load, save_plan
from sim import load_vehicle
from vfc.cli import main
from vfc.flight import Flight
from vfc.fly import FlyError, prepare
from vfc.modes import Mode
from vfc.params import ParamRegistry

HOME = (47.397742, 8.545594, 488.0)


def _fly_until_disarmed(flight, t_max=300.0, hook=None):
    def until(f):
        if hook:
            hook(f)
        return f.t > 1.0 and not f.ap.armed

    flight.run(until=until, t_max=t_max)
    return flight


def _modes(flight) -> list[str]:
    seen = []
    for m in flight.trace.as_dict()["mode"]:
        if not seen or seen[-1] != m:
            seen.append(m)
    return seen


def _texts(flight) -> list[str]:
    return [e.text for e in flight.ap.events if e.kind == "status"]


def test_critical_battery_mid_mission_returns_home_and_lands():
    flight, _ = prepare(fly_args("l-flight.plan", battery_soc=0.085))
    _fly_until_disarmed(flight)
    tr = flight.trace.as_dict()
    assert "Return" in _modes(flight)
    assert any("Critical battery" in t for t in _texts(flight))
    assert math.hypot(tr["x"][-1], tr["y"][-1]) < 0.2  # landed at home, not at the mission's end
    assert max(np.hypot(tr["x"], tr["y"])) > 3.0  # it was away when the battery went critical
    assert tr["landed"][-1] == 1 and not flight.crashed


def test_emergency_battery_lands_at_once_where_it_is():
    params = [("BAT_CRIT_THR", 0.07), ("BAT_EMERGEN_THR", 0.07)]
    flight, _ = prepare(fly_args("l-flight.plan", battery_soc=0.08, param=params))
    _fly_until_disarmed(flight)
    tr = flight.trace.as_dict()
    modes = _modes(flight)
    assert "Land" in modes and "Return" not in modes
    assert any("Emergency battery" in t for t in _texts(flight))
    assert math.hypot(tr["x"][-1], tr["y"][-1]) > 3.0  # landed away from home
    assert tr["landed"][-1] == 1 and not flight.crashed


@pytest.mark.parametrize("action,mode,at_home", [(2, "Return", True), (3, "Land", False), (1, "Hold", False)])
def test_link_loss_triggers_nav_dll_act(action, mode, at_home):
    flight, _ = prepare(fly_args("l-flight.plan", param=[("NAV_DLL_ACT", action)]))
    lost = []

    def hook(f):
        if f.t >= 8.0 and not lost:  # hovering 5 m north
            f.ap.commander.on_link_lost()
            lost.append(f.t)

    if mode == "Hold":
        flight.run(until=lambda f: hook(f) or f.t > 20.0, t_max=30.0)
        tr = flight.trace.as_dict()
        assert flight.ap.mode is Mode.HOLD and flight.ap.armed
        late = tr["t"] > 15.0
        assert np.ptp(tr["x"][late]) < 0.01 and np.ptp(tr["y"][late]) < 0.01  # holding still
        return
    _fly_until_disarmed(flight, hook=hook)
    tr = flight.trace.as_dict()
    assert mode in _modes(flight)
    assert "Data link lost" in _texts(flight)
    home_dist = math.hypot(tr["x"][-1], tr["y"][-1])
    assert (home_dist < 0.2) if at_home else (home_dist > 3.0)


def test_nav_dll_act_disabled_keeps_flying_the_mission():
    flight, _ = prepare(fly_args("l-flight.plan", param=[("NAV_DLL_ACT", 0)]))
    _fly_until_disarmed(flight, hook=lambda f: f.t >= 8.0 and f.ap.commander.on_link_lost())
    assert any(e.kind == "mission_done" for e in flight.ap.events)


def test_a_pack_run_down_in_flight_fades_and_sets_the_vehicle_down_before_it_is_empty():
    # issue 12: the motors' top speed follows the pack voltage (Kv x V) and the voltage collapses
    # below 5 % charge, so thrust fades instead of stopping at once: the vehicle sinks and lands
    # (it used to fall from 1 m when the energy reached 0, recorded as "battery empty in flight")
    flight, _ = prepare(fly_args("hover.plan", battery_soc=0.09, param=[("COM_LOW_BAT_ACT", 0)]))
    flight.run(until=lambda f: f.ap.commander.landed and f.t > 5.0 and not f.ap.armed, t_max=400.0)
    assert not flight.crashed and not flight.battery_empty
    assert flight.touchdown_speed < 3.0
    assert flight.energy_left < 0.05 * flight.e_cap  # it flew into the collapse, not a failsafe
    assert any("Emergency battery" in t for t in _texts(flight))


def _mission_with(item: MissionItem) -> Mission:
    base = load(MISSIONS / "hover.plan")
    items = list(base.items)
    items.insert(1, replace(item, seq=1))
    return Mission(items=[replace(it, seq=i) for i, it in enumerate(items)], home=base.home)


def _nav(command, alt=1.0, lat=47.3978, lon=8.5456, **params) -> MissionItem:
    p = {"param1": 0.0, "param2": 0.0, "param3": 0.0, "param4": math.nan, **params}
    return MissionItem(0, 3, command, 0, 1, p["param1"], p["param2"], p["param3"], p["param4"], lat, lon, alt)


@pytest.mark.parametrize("item,reason", [
    (_nav(31000), "item 1: command 31000 is not supported"),
    (_nav(16, alt=1000.0), "item 1: NAV_WAYPOINT: altitude 1000 m is above the 500 m limit"),
    (_nav(16, alt=-5.0), "item 1: NAV_WAYPOINT: altitude -5 m is below home"),
    (_nav(16, alt=math.nan), "item 1: NAV_WAYPOINT: altitude is nan"),
    (_nav(18, param1=2.0, param3=0.0), "item 1: NAV_LOITER_TURNS: radius 0 m is outside 0.1-1000 m"),
    (_nav(178, param1=1.0, param2=99.0), "item 1: DO_CHANGE_SPEED: speed 99 m/s is outside"),
])
def test_unflyable_items_are_refused_with_index_and_reason(tmp_path, capsys, item, reason):
    path = tmp_path / "bad.plan"
    save_plan(_mission_with(item), path)
    assert main(["fly", str(path), "--sensors", "ideal"]) == 2
    err = capsys.readouterr().err.strip()
    assert reason in err and "\n" not in err


def test_nan_coordinate_is_refused_by_the_autopilot_with_its_mavlink_code():
    flight = Flight(load_vehicle("f450"), ParamRegistry(), HOME)
    items = list(_mission_with(_nav(16)).items)
    items[1] = replace(items[1], x=math.nan)
    reply = flight.ap.commander.set_mission(items, HOME)
    assert not reply.ok and reply.reason == "item 1: NAV_WAYPOINT: latitude is nan"
    from vfc import mission as mi
    with pytest.raises(mi.MissionError) as err:
        mi.validate(items, HOME, ParamRegistry())
    assert err.value.result == "MAV_MISSION_INVALID_PARAM5" and err.value.seq == 1


def test_arming_in_mission_mode_without_a_valid_mission_is_refused():
    flight = Flight(load_vehicle("f450"), ParamRegistry(), HOME)
    c = flight.ap.commander
    assert not c.set_mode(Mode.MISSION).ok  # no mission: the mode is refused
    c.mode = Mode.MISSION  # forced into it (as a ground station could try)
    reply = c.arm()
    assert not reply.ok and "no valid mission" in reply.reason
    assert not c.armed


def test_prearm_refuses_low_battery_and_names_the_check():
    with pytest.raises(FlyError, match="Arming denied: battery 5% at or below 7%"):
        prepare(fly_args("hover.plan", battery_soc=0.05))
