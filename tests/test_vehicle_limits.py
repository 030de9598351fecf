"""The vehicle refuses take-off and go-to altitudes outside its limits (GF_MAX_VER_DIST, else the mission
validator's 500 m), as PX4 refuses a command outside its geofence, and names the limit."""

import math

from sim import load_vehicle
from vfc.flight import Flight
from vfc.params import ParamRegistry

HOME = (47.397742, 8.545594, 488.0)


def _flight(**params):
    reg = ParamRegistry()
    for name, value in params.items():
        reg.set(name, value)
    f = Flight(load_vehicle("f450"), reg, HOME)
    f.run(t_max=0.1)
    return f


def test_take_off_altitudes_outside_the_limits_are_refused():
    c = _flight().ap.commander
    for alt in (1e9, 500.5, math.inf):
        reply = c.takeoff(alt)
        assert not reply.ok and "above the 500 m limit" in reply.reason and not c.armed
    c = _flight(GF_MAX_VER_DIST=30.0).ap.commander
    reply = c.takeoff(31.0)
    assert not reply.ok and reply.reason == "Takeoff denied: altitude 31 m is above the 30 m limit"
    assert c.takeoff(2.0).ok and c.armed


def test_go_to_outside_the_limits_is_refused_and_inside_is_flown():
    f = _flight(GF_MAX_VER_DIST=30.0, GF_MAX_HOR_DIST=100.0)
    c = f.ap.commander
    assert c.takeoff(2.0).ok
    f.run(t_max=8.0)
    assert not c.landed
    for target, words in (((0.0, 0.0, -1e9), "outside 0-30 m"), ((0.0, 0.0, -31.0), "outside 0-30 m"),
                          ((0.0, 0.0, 5.0), "outside 0-30 m"), ((0.0, 0.0, math.nan), "outside 0-30 m"),
                          ((200.0, 0.0, -5.0), "beyond GF_MAX_HOR_DIST 100 m")):
        reply = c.goto(target)
        assert not reply.ok and words in reply.reason, (target, reply.reason)
    assert c.goto((3.0, 0.0, -4.0)).ok
    f.run(t_max=25.0)
    assert abs(f.x[0] - 3.0) < 0.05 and abs(-f.x[2] - 4.0) < 0.05
