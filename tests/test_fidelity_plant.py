"""Issue 12, the plant: energy from momentum theory, the battery's voltage limit, wind through drag, the cable."""

import math

import numpy as np
import pytest

from conftest import fly_args
from fidelity_flights import tilt_deg, write
from sim import Environment, Plant, load_vehicle
from sim import core
from sim.layout import P_KT, S_ROTOR
from vfc.flight import Flight
from vfc.fly import fly
from vfc.params import ParamRegistry

F450 = load_vehicle("f450")


def _energy_used(target_down: float, start_down: float, t_end: float = 80.0) -> tuple[float, float]:
    f = Flight(F450, ParamRegistry())
    f.start_airborne(-start_down)
    e0 = f.energy_left
    if target_down != start_down:
        f.ap.nav.goto(f.est(), (0.0, 0.0, target_down))
    f.run(t_max=t_end)
    return e0 - f.energy_left, f.x[2]


def test_climbing_costs_at_least_half_m_g_h_more_than_hovering_and_descending_costs_less():
    hover, _ = _energy_used(-1.0, -1.0)
    climb, z = _energy_used(-101.0, -1.0)
    descent, z2 = _energy_used(-1.0, -101.0)
    assert z == pytest.approx(-101.0, abs=0.05) and z2 == pytest.approx(-1.0, abs=0.05)
    mgh = F450.mass * 9.81 * 100.0
    assert climb - hover >= 0.5 * mgh  # momentum theory: the rotor pays T v_c on top of the induced power
    assert descent < hover


def test_reaction_torque_is_the_shaft_power_over_the_speed_at_a_real_figure_of_merit():
    plant = Plant(F450, Environment(ground=False))
    x = plant.initial_state(position=(0, 0, -10))
    x[S_ROTOR:S_ROTOR + 4] = (400.0, 0.0, 0.0, 0.0)  # one rotor alone
    thrust, _, _, torque, shaft = core.rotor_aero(plant.params, x, 0.0)
    assert abs(torque) * 400.0 == pytest.approx(shaft, rel=1e-12)  # Q w is the power drawn
    b = plant.battery(x)
    assert b["voltage_v"] * b["current_a"] == pytest.approx(shaft, rel=1e-9)  # the battery pays that power
    ideal = thrust**1.5 / math.sqrt(2 * plant.env.density * F450.rotors.disk_area())
    fm = ideal / (abs(torque) * 400.0)
    assert fm <= 1.0 and 0.5 <= fm <= 0.75  # small propellers measure 0.5-0.7


def _top_speed(soc: float) -> float:
    plant = Plant(F450, Environment(ground=False, hold_vehicle=True))
    x = plant.initial_state(position=(0, 0, -10), rotor_speed=None, energy=soc * F450.battery.energy_j)
    x = plant.run(x, np.full(4, 1000.0), 1e-3, 500)  # full throttle for 0.5 s (25 motor time constants)
    return float(x[S_ROTOR])


def test_a_sagging_pack_lowers_the_motors_top_speed():
    full, low = _top_speed(1.0), _top_speed(0.08)
    assert full == pytest.approx(F450.rotors.w_max, rel=1e-6)  # the catalogue's 0.60 kgf at >= 11.1 V
    assert low <= 0.93 * full


def test_a_pack_run_down_in_flight_loses_its_climb_margin_then_sinks_under_control(tmp_path, capsys):
    params = [("COM_LOW_BAT_ACT", 0)]  # failsafes off: warnings only
    from fidelity_flights import LOITER, TKO, LAND, mission, nav
    plan = mission(nav(TKO, 0, 0, 10), nav(LOITER, 0, 0, 10, p1=300), nav(LAND, 0, 0, 0))
    report, flight = fly(fly_args(write(plan, tmp_path, "hover10"), param=params, battery_soc=0.08, timeout=400))
    tr = flight.trace.as_dict()
    kt = flight.plant.params[P_KT]
    top = flight.vehicle.kv * tr["voltage_v"]
    margin = 4 * kt * np.minimum(top, F450.rotors.w_max) ** 2 / (F450.mass * 9.81)  # thrust available / weight
    airborne = (tr["landed"] == 0) & (tr["t"] > 10.0)
    t_margin = tr["t"][airborne & (margin < 1.2)][0]  # can no longer climb briskly
    sinking = airborne & (tr["z"] > tr["sp_z"] + 0.5)
    t_sink = tr["t"][sinking][0]
    t_down = tr["t"][(tr["t"] > t_sink) & (tr["landed"] > 0)][0]
    with capsys.disabled():
        print(f"\nrun-down: climb margin (thrust/weight < 1.2) lost at {t_margin:.1f} s, sinking from"
              f" {t_sink:.1f} s, on the ground at {t_down:.1f} s, touchdown {flight.touchdown_speed:.2f} m/s")
    assert t_margin < t_sink < t_down
    fading = (tr["t"] >= t_sink) & (tr["t"] <= t_down)
    assert tilt_deg(tr)[fading].max() <= 45.0 + 3.0  # under control to the ground
    w = tr["w1"][fading]
    assert np.abs(np.diff(w)).max() < 60.0  # rotor speeds fall with the voltage: no cut in one 20 ms step
    assert w[-1] < w[0]


def test_shipped_f450_feels_a_5_m_s_wind_with_no_extra_options(tmp_path):
    f = Flight(F450, ParamRegistry(), env=Environment(wind=(5.0, 0.0, 0.0)))
    f.start_airborne(10)
    f.run(t_max=30)
    tr = f.trace.as_dict()
    assert np.median(tilt_deg(tr)[tr["t"] > 20]) >= 3.0
    assert not any("no effect" in e.text for e in f.ap.events)


def test_wind_on_a_vehicle_without_drag_gives_a_one_line_warning():
    f = Flight(load_vehicle("enme408"), ParamRegistry(), env=Environment(wind=(5.0, 0.0, 0.0)))
    texts = [e.text for e in f.ap.events if "wind" in e.text]
    assert len(texts) == 1 and "\n" not in texts[0] and "enme408" in texts[0]


def test_air_density_follows_the_home_altitude():
    low = Flight(F450, ParamRegistry(), home=(47.0, 8.0, 0.0))
    high = Flight(F450, ParamRegistry(), home=(47.0, 8.0, 1500.0))
    assert low.plant.env.density == pytest.approx(1.225)
    assert high.plant.env.density == pytest.approx(1.058, abs=0.002)  # ISA
    assert high.plant.params[P_KT] / low.plant.params[P_KT] == pytest.approx(1.058 / 1.225, abs=0.002)
    for f in (low, high):
        f.start_airborne(5)
        f.run(t_max=20)
        assert abs(f.x[2] + 5.0) < 0.01  # both hover where they should (the controller knows its home)
