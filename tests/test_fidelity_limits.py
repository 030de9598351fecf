"""Issue 12, the trajectory keeps PX4's limits: cruise, in-flight limit changes, take-off, orbits."""

import math

import numpy as np
import pytest

from conftest import failed, fly_args
from fidelity_flights import climb30, leg100, orbit2, square100, write
from vfc.fly import fly, prepare


def _speed_and_lead(tr, after: float = -1.0):
    m = tr["t"] > after
    speed = np.hypot(tr["vx"], tr["vy"])[m]
    lead = np.sqrt((tr["sp_x"] - tr["x"]) ** 2 + (tr["sp_y"] - tr["y"]) ** 2 + (tr["sp_z"] - tr["z"]) ** 2)[m]
    return speed.max(), lead.max()


@pytest.mark.parametrize("cruise,vmax", [(5.0, 3.0), (12.0, 6.0)])
def test_cruise_above_the_velocity_limit_flies_at_the_limit_with_the_setpoint_close(tmp_path, cruise, vmax):
    report, flight = fly(fly_args(write(leg100(), tmp_path, "leg"), param=[("MPC_XY_CRUISE", cruise),
                                                                          ("MPC_XY_VEL_MAX", vmax)]))
    assert not failed(report), failed(report)
    speed, lead = _speed_and_lead(flight.trace.as_dict())
    assert vmax * 0.97 <= speed <= 1.1 * vmax
    assert lead <= 3.0


def test_lowering_the_velocity_limit_in_flight_slows_the_leg_being_flown(tmp_path):
    flight, _ = prepare(fly_args(write(square100(), tmp_path, "sq")))
    flight.run(until=lambda f: math.hypot(f.x[3], f.x[4]) > 11.5, t_max=100)
    t_change = flight.t
    flight.params.set("MPC_XY_VEL_MAX", 3.0)
    flight.run(until=lambda f: not f.ap.armed, t_max=600)
    tr = flight.trace.as_dict()
    # 11.5 -> 3 m/s at MPC_ACC_HOR = 3 m/s^2 is a 4.5 s ramp; from then on the limit holds
    speed, lead = _speed_and_lead(tr, after=t_change + 5.0)
    assert speed <= 1.1 * 3.0
    assert lead <= 3.0
    assert _speed_and_lead(tr)[1] <= 3.0  # the set-point never ran away, not even during the ramp
    assert not flight.crashed and flight.ap.nav.mission_finished


def test_take_off_asked_above_the_climb_limit_keeps_the_vertical_setpoint_close(tmp_path):
    report, flight = fly(fly_args(write(climb30(), tmp_path, "climb"), param=[("MPC_TKO_SPEED", 5.0)]))
    assert not failed(report), failed(report)
    tr = flight.trace.as_dict()
    assert np.abs(tr["sp_z"] - tr["z"]).max() <= 1.5
    assert -tr["vz"].min() <= 1.1 * 3.0  # MPC_Z_VEL_MAX_UP


def test_two_metre_orbit_asked_at_5_m_s_stays_on_its_circle(tmp_path):
    report, flight = fly(fly_args(write(orbit2(5.0), tmp_path, "orbit")))
    assert not failed(report), failed(report)
    tr = flight.trace.as_dict()
    on = tr["mission_seq"] == 2
    t_on = tr["t"][on]
    steady = on & (tr["t"] > t_on[0] + 4.0)  # after the entry leg
    radius = np.hypot(tr["x"], tr["y"])
    assert np.abs(radius[steady] - 2.0).max() <= 0.5
    # flown at sqrt(a_max r) = sqrt(3 * 2) m/s, PX4's cap
    assert np.hypot(tr["vx"], tr["vy"])[steady].max() == pytest.approx(math.sqrt(6.0), rel=0.05)
