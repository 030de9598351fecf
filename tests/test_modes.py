"""Flight modes driven through the commander as the MAVLink layer will: takeoff, sticks, offboard, orbit, RTL."""

import math

import numpy as np
import pytest

from sim import load_vehicle
from vfc.flight import Flight
from vfc.modes import Mode
from vfc.params import ParamRegistry

HOME = (47.397742, 8.545594, 488.0)


@pytest.fixture
def airborne():
    """An F450 armed on the ground, taken off to MIS_TAKEOFF_ALT (2.5 m) in Takeoff mode."""
    params = ParamRegistry()
    flight = Flight(load_vehicle("f450"), params, HOME)
    c = flight.ap.commander
    assert c.takeoff().ok
    flight.run(t_max=6.0)
    assert flight.est().pos[2] == pytest.approx(-2.5, abs=0.02)
    return flight


def run_for(flight, seconds, hook=None):
    end = flight.t + seconds
    flight.run(until=(lambda f: hook(f) or False) if hook else None, t_max=end)


def test_takeoff_mode_climbs_to_mis_takeoff_alt_and_holds(airborne):
    run_for(airborne, 5.0)
    e = airborne.est()
    assert e.pos[2] == pytest.approx(-2.5, abs=0.005) and math.hypot(e.vel[0], e.vel[1]) < 0.01
    assert airborne.ap.commander.took_off and not airborne.ap.commander.landed
    assert airborne.ap.mode is Mode.HOLD  # Takeoff hands over to Hold, as PX4


def test_position_mode_flies_stick_velocity_and_brakes_to_a_hold(airborne):
    c = airborne.ap.commander
    assert c.set_mode(Mode.POSITION).ok
    c.manual_control(0.1, 0.0, 0.0, 0.0)  # 10 % forward stick: 1 m/s at MPC_VEL_MANUAL 10 m/s
    run_for(airborne, 4.0)
    assert airborne.est().vel[0] == pytest.approx(1.0, abs=0.02)
    c.manual_control(0.0, 0.0, 0.0, 0.0)
    run_for(airborne, 4.0)
    e = airborne.est()
    assert math.hypot(e.vel[0], e.vel[1]) < 0.01 and e.pos[2] == pytest.approx(-2.5, abs=0.02)


def test_altitude_mode_holds_altitude_while_the_stick_tilts(airborne):
    c = airborne.ap.commander
    assert c.set_mode(Mode.ALTITUDE).ok
    c.manual_control(0.0, 0.2, 0.0, 0.0)  # roll right
    run_for(airborne, 2.0)
    e = airborne.est()
    assert e.vel[1] > 1.0 and e.pos[2] == pytest.approx(-2.5, abs=0.05)


def test_offboard_needs_a_stream_and_falls_back_when_it_stops(airborne):
    c = airborne.ap.commander
    assert not c.set_mode(Mode.OFFBOARD).ok  # no set-points yet
    target = (3.0, -2.0, -4.0)

    def stream(f):
        if f.t < stop_at:
            c.offboard_setpoint(f.t, position=target)

    stop_at = airborne.t + 12.0
    c.offboard_setpoint(airborne.t, position=target)
    assert c.set_mode(Mode.OFFBOARD).ok
    run_for(airborne, 11.0, stream)
    assert np.allclose(airborne.est().pos, target, atol=0.05)
    run_for(airborne, 3.0, stream)  # the stream stopped at 12 s; COM_OF_LOSS_T = 1 s later it falls back
    assert c.mode is Mode.POSITION and "offboard" in (c.failsafe or "")


def test_orbit_circles_at_the_commanded_radius_and_speed(airborne):
    c = airborne.ap.commander
    assert c.orbit((0.0, 0.0), 3.0, 1.0).ok
    run_for(airborne, 15.0)
    samples = []
    run_for(airborne, 10.0, lambda f: samples.append(f.est()))
    r = [math.hypot(e.pos[0], e.pos[1]) for e in samples]
    v = [math.hypot(e.vel[0], e.vel[1]) for e in samples]
    assert max(abs(x - 3.0) for x in r) < 0.02 and max(abs(x - 1.0) for x in v) < 0.02


def test_goto_then_return_lands_at_home_and_disarms(airborne):
    c = airborne.ap.commander
    assert c.goto((6.0, 4.0, -3.0)).ok
    run_for(airborne, 10.0)
    assert np.allclose(airborne.est().pos, (6.0, 4.0, -3.0), atol=0.03)
    assert c.set_mode(Mode.RETURN).ok
    airborne.run(until=lambda f: not f.ap.armed, t_max=airborne.t + 60.0)
    e = airborne.est()
    assert not airborne.ap.armed and math.hypot(e.pos[0], e.pos[1]) < 0.05 and e.pos[2] == 0.0
    modes = list(dict.fromkeys(airborne.trace.as_dict()["mode"]))
    assert "Return" in modes


def test_land_mode_lands_where_it_is(airborne):
    c = airborne.ap.commander
    assert c.goto((2.0, 0.0, -2.5)).ok
    run_for(airborne, 6.0)
    assert c.set_mode(Mode.LAND).ok
    airborne.run(until=lambda f: not f.ap.armed, t_max=airborne.t + 30.0)
    e = airborne.est()
    assert e.pos[0] == pytest.approx(2.0, abs=0.05) and e.pos[2] == 0.0 and not airborne.ap.armed


def test_disarm_in_flight_is_refused_unless_forced(airborne):
    c = airborne.ap.commander
    reply = c.disarm()
    assert not reply.ok and "not landed" in reply.reason and c.armed


def test_set_home_moves_where_return_lands(airborne):
    c = airborne.ap.commander
    assert c.set_home(4.0, -3.0).ok
    assert not c.set_home(math.nan, 0.0).ok
    assert c.set_mode(Mode.RETURN).ok
    airborne.run(until=lambda f: not f.ap.armed, t_max=airborne.t + 60.0)
    e = airborne.est()
    assert math.hypot(e.pos[0] - 4.0, e.pos[1] + 3.0) < 0.05 and e.pos[2] == 0.0


def test_waypoint_acceptance_radius_holds_the_item_until_the_vehicle_is_inside_it():
    from ground.missionfile import MissionItem, local_to_global

    params = ParamRegistry()
    flight = Flight(load_vehicle("f450"), params, HOME)
    c = flight.ap.commander
    lat, lon, _ = local_to_global(HOME, 8.0, 0.0, 0.0)
    items = [MissionItem(0, 3, 22, 0, 1, 0, 0, 0, math.nan, HOME[0], HOME[1], 2.0),
             MissionItem(1, 3, 16, 0, 1, 0, 0.01, 0, math.nan, lat, lon, 2.0),  # 1 cm acceptance
             MissionItem(2, 3, 17, 0, 1, 0, 0, 0, math.nan, lat, lon, 2.0)]
    assert c.set_mission(items, HOME).ok and c.set_mode(Mode.MISSION).ok and c.arm().ok
    reached = []
    flight.run(until=lambda f: any(e.kind == "item_reached" and e.seq == 1 for e in f.ap.events), t_max=60.0)
    e = flight.est()
    reached.append(math.hypot(e.pos[0] - 8.0, e.pos[1]))
    assert reached[0] <= 0.01
