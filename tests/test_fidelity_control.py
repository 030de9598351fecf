"""Issue 12, the control law: wind up to the tilt limit, the tilt limit, thrust limits, yaw gain."""

import math
from dataclasses import replace

import numpy as np
import pytest

from conftest import failed, fly_args
from fidelity_flights import collective_fraction, square100, climb30, tilt_deg, write
from sim import load_vehicle
from sim.layout import P_WIND
from vfc.flight import Flight
from vfc.fly import fly
from vfc.params import ParamRegistry


def _hold_in_wind(wind: float, drag: float, t_wind: float = 40.0):
    f450 = load_vehicle("f450")
    v = replace(f450, linear_drag=drag, rotors=replace(f450.rotors, rotor_drag=0.0))  # body drag only
    f = Flight(v, ParamRegistry())
    f.start_airborne(10)
    f.run(t_max=2)
    f.plant.params[P_WIND] = wind  # a wind step from calm to `wind` m/s from the south
    f.run(t_max=2 + t_wind)
    return f.trace.as_dict()


def test_12_m_s_wind_with_0_4_drag_is_held_within_half_a_metre_after_30_s():
    tr = _hold_in_wind(12.0, 0.4)
    after = tr["t"] > 32.0
    off = np.hypot(tr["x"], tr["y"])
    assert off[after].max() <= 0.5
    # and it holds it by leaning into the wind: about atan(drag W / m g) = 27 deg
    expected = math.degrees(math.atan(0.4 * 12.0 / (0.943 * 9.81)))
    assert np.median(tilt_deg(tr)[after]) == pytest.approx(expected, abs=2.0)


def test_tilt_stays_within_the_limit_on_a_12_m_s_square_with_aggressive_acceleration_and_jerk(tmp_path):
    report, flight = fly(fly_args(write(square100(), tmp_path, "square100"),
                                  param=[("MPC_ACC_HOR", 15.0), ("MPC_JERK_AUTO", 40.0)]))
    assert not failed(report), failed(report)
    tr = flight.trace.as_dict()
    assert tilt_deg(tr).max() <= 45.0 + 3.0
    # the legs are still flown at the 12 m/s asked
    assert np.hypot(tr["vx"], tr["vy"]).max() == pytest.approx(12.0, abs=0.6)


def test_thrust_max_caps_the_collective_in_a_saturated_climb(tmp_path):
    params = [("MPC_THR_MAX", 0.6), ("MPC_TKO_SPEED", 5.0), ("MPC_Z_VEL_MAX_UP", 5.0),
              ("MPC_ACC_UP_MAX", 10.0), ("MPC_JERK_AUTO", 80.0)]
    report, flight = fly(fly_args(write(climb30(), tmp_path, "climb30"), param=params))
    assert not failed(report), failed(report)
    tr = flight.trace.as_dict()
    frac = collective_fraction(tr, flight.vehicle)
    climbing = tr["vz"] < -0.5
    assert frac[climbing].max() <= 0.62
    assert frac[climbing].max() >= 0.58  # it did saturate: the cap, not the demand, set the thrust
    # the same climb without the cap asks for more
    report2, flight2 = fly(fly_args(write(climb30(), tmp_path, "climb30b"), param=params[1:]))
    tr2 = flight2.trace.as_dict()
    assert collective_fraction(tr2, flight2.vehicle).max() > 0.7


def test_hover_thrust_parameter_scales_acceleration_to_thrust():
    """MPC_THR_HOVER is the airframe's at start; a wrong value makes the vehicle climb at first."""
    p = ParamRegistry()
    f = Flight(load_vehicle("f450"), p)
    # the airframe's hover thrust at the home's ISA density (488 m: 1.169 kg/m^3, 4.5 % less thrust)
    assert p.get("MPC_THR_HOVER") == pytest.approx(0.943 / (4 * 0.6) * 1.225 / 1.1686, abs=1e-3)
    p2 = ParamRegistry()
    p2.set("MPC_THR_HOVER", 0.6)  # the user's value stands
    f2 = Flight(load_vehicle("f450"), p2)
    assert p2.get("MPC_THR_HOVER") == pytest.approx(0.6)
    for flight in (f, f2):
        flight.start_airborne(10)
        flight.run(t_max=1.0)
    assert abs(f.x[2] + 10) < 1e-3
    assert f2.x[2] + 10 < -0.05  # 0.6 / 0.41 of the needed thrust: it rises before the integrator catches up


def test_yaw_step_of_90_deg_reaches_90_percent_within_1_2_s_without_overshoot():
    f = Flight(load_vehicle("f450"), ParamRegistry())
    f.start_airborne(10)
    f.run(t_max=2)
    t0 = f.t
    f.ap.nav.position(f.est(), (0.0, 0.0, -10.0), yaw=math.pi / 2)
    f.run(t_max=t0 + 8)
    tr = f.trace.as_dict()
    after = tr["t"] >= t0
    t = tr["t"][after] - t0
    yaw = np.degrees(np.unwrap(tr["yaw"][after]))
    t90 = t[np.argmax(yaw >= 81.0)]
    assert t90 <= 1.2
    assert yaw.max() - 90.0 <= 1.0
    assert abs(yaw[-1] - 90.0) < 0.5


def test_shipped_f450_holds_position_up_to_the_wind_at_its_tilt_limit():
    """Acceptance 1: the largest wind held within 1 m is the tilt-limit wind within 10 % (benchmarks/wind_hold.py)."""
    import sys
    from pathlib import Path
    sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "benchmarks"))
    from wind_hold import holds, tilt_limit_wind
    from sim.layout import P_KT

    probe = Flight(load_vehicle("f450"), ParamRegistry())
    w_tilt = tilt_limit_wind(probe.vehicle, probe.plant.params[P_KT], 45.0)
    assert 15.0 < w_tilt < 40.0
    ok, off, tilt = holds(0.92 * w_tilt)
    assert ok and off < 0.1 and tilt == pytest.approx(45.0, abs=4.0)
    ok, off, tilt = holds(1.05 * w_tilt)
    assert not ok  # past the tilt limit it cannot hold: the limit, not the controller, sets the figure


def test_rate_integrators_stop_in_a_direction_the_mixer_saturates_and_use_the_measured_interval():
    from vfc.control.mixer import MixerConfig, mix_saturation
    from vfc.control.rate import NO_RATE, ZERO3, RateGains, torque_command

    v = load_vehicle("f450")
    cfg = MixerConfig.from_allocation(v.allocation(), v.rotors.w_min, v.rotors.w_max)
    hover = v.mass * 9.81
    _, sat = mix_saturation(hover, (0.0, 0.0, 0.01), cfg)
    assert sat == (0, 0, 0)
    _, sat = mix_saturation(hover, (0.0, 0.0, 3.0), cfg)  # more yaw than the rotors' headroom
    assert sat == (0, 0, 1)
    _, sat = mix_saturation(hover, (-5.0, 0.0, 0.0), cfg)
    assert sat[0] == -1
    g = RateGains(p=(0.1,) * 3, i=(0.2,) * 3, d=(0.0,) * 3, int_lim=(1.0,) * 3)
    free = held = ZERO3  # the integrators
    for _ in range(10):
        _, free = torque_command((0.0, 0.0, 1.0), ZERO3, NO_RATE, free, g, 0.0025)
        _, held = torque_command((0.0, 0.0, 1.0), ZERO3, NO_RATE, held, g, 0.0025, saturation=(0, 0, 1))
    assert free[2] > 0.0 and held[2] == 0.0
    # the integral follows the interval the loop really ran at (2 and 3 ms for 400 Hz on a 1 kHz tick)
    _, a = torque_command((0.0, 0.0, 1.0), ZERO3, NO_RATE, ZERO3, g, 0.002)
    _, b = torque_command((0.0, 0.0, 1.0), ZERO3, NO_RATE, ZERO3, g, 0.003)
    assert b[2] == pytest.approx(1.5 * a[2])
    f = Flight(v, ParamRegistry())
    f.start_airborne(5)
    seen = []
    task = f.ap.rate_task

    def spy(est, dt):
        seen.append(est.t)
        return task(est, dt)
    f.ap.rate_task = spy
    f.scheduler.tasks[3].fn = lambda t: f.ap.rate_task(f.est(), 1.0 / 400)
    f.run(t_max=0.1)
    steps = np.round(np.diff(seen) * 1000).astype(int)
    assert set(steps) == {2, 3}  # what the PID now integrates over, instead of a fixed 2.5 ms
