"""Issue 12, the slung load on a cable: never underground, picked up and set down, damping stable over its range."""

import numpy as np
import pytest

from conftest import failed, fly_args, verdicts
from fidelity_flights import climb30, write
from vfc.fly import fly

FLIGHTS = [
    ("payload-setpoint.plan", dict(vehicle="slung", load_mass=1.0, load_angles=(0.0, -3.14))),
    ("payload-setpoint.plan", dict(vehicle="f450", load_mass=0.3, load_angles=(0.0, -3.14))),
    ("payload-ellipse.plan", dict(vehicle="slung", load_mass=0.5, load_angles=(1.2, 1.2))),
    ("payload-ellipse.plan", dict(vehicle="slung", load_mass=0.5)),  # from the ground
]


@pytest.mark.parametrize("mission,opts", FLIGHTS)
def test_shipped_payload_flights_keep_the_load_above_the_ground(mission, opts):
    report, flight = fly(fly_args(mission, **opts))
    tr = flight.trace.as_dict()
    assert tr["load_z"].max() <= 1e-9  # NED: z > 0 is underground
    assert not flight.crashed


def test_take_off_lifts_the_load_after_the_cable_goes_taut_and_landing_sets_it_down_first(tmp_path):
    report, flight = fly(fly_args(write(climb30(), tmp_path, "climb30"), load_mass=0.5))
    assert not failed(report), failed(report)
    tr = flight.trace.as_dict()
    cable = np.sqrt((tr["load_x"] - tr["x"]) ** 2 + (tr["load_y"] - tr["y"]) ** 2 + (tr["load_z"] - tr["z"]) ** 2)
    on_ground = tr["load_z"] >= -1e-9
    lift = np.argmax(~on_ground)  # first sample with the load in the air
    assert lift > 0 and -tr["z"][lift] > 0.4  # the vehicle climbed first, the load stayed on the ground
    assert cable[lift - 1] == pytest.approx(0.5, abs=0.01)  # and left it only once the cable was taut
    assert cable[:lift - 5].min() < 0.45  # slack before
    # landing: the load touches down (and rests) before the vehicle does
    t_load_down = tr["t"][(tr["t"] > tr["t"][lift] + 5) & on_ground][0]
    t_vehicle_down = tr["t"][(tr["t"] > tr["t"][lift] + 5) & (tr["landed"] > 0)][0]
    assert t_load_down < t_vehicle_down
    assert np.all(on_ground[tr["t"] >= t_vehicle_down])


@pytest.mark.parametrize("damp", [0.0, 3.0, 6.0, 9.0, 12.0])
def test_every_allowed_slung_damping_settles_the_swing_within_20_s(damp):
    report, flight = fly(fly_args("payload-setpoint.plan", vehicle="slung", load_mass=1.0, load_angles=(0.0, -3.14),
                                  param=[("VFC_SLUNG_DAMP", damp)]))
    v = verdicts(report)
    assert not failed(report), failed(report)
    name = next(n for n in v if n.startswith("set-point: time until the swing"))
    assert v[name]["value"] <= 20.0
