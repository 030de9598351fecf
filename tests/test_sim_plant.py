"""Plant behaviour beyond the validation cases: rotors, motors, battery, wind, errors, vehicle files."""

import math

import numpy as np
import pytest

from sim import MODE_MOTOR, MODE_WRENCH, Environment, Plant, PlantInputError, VehicleError, load_vehicle
from sim.frames import euler_from_quat, quat_from_euler, rotation_matrix
from sim.layout import S_ENERGY, S_LANDED, S_POS, S_QUAT, S_ROTOR, S_VEL
from sim.vehicle import speeds_for_wrench, vehicle_from_dict

F450 = load_vehicle("f450")


def test_f450_figures_follow_seed_001():
    r = F450.rotors
    assert r.k_thrust == pytest.approx(0.943 * 9.81 / (4 * 400**2), rel=1e-12)
    assert F450.inertia[0][0] == pytest.approx(2 * 0.062 * 0.225**2, rel=1e-12)
    assert F450.inertia[2][2] == pytest.approx(4 * 0.062 * 0.225**2, rel=1e-12)
    assert F450.battery.energy_j == pytest.approx(59940.0)
    # 0.60 kgf per motor at full throttle
    assert r.k_thrust * r.w_max**2 == pytest.approx(0.60 * 9.81, rel=1e-12)


def test_plus_layout_allocation_is_seed_001_eq_29():
    kt, kd, arm = F450.rotors.k_thrust, F450.rotors.k_drag, F450.rotors.arm_length
    expected = np.array([
        [kt, kt, kt, kt],
        [kt * arm, 0, -kt * arm, 0],
        [0, kt * arm, 0, -kt * arm],
        [kd, -kd, kd, -kd],
    ])
    np.testing.assert_allclose(F450.allocation(), expected, rtol=1e-12, atol=1e-18)


def test_x_layout_pure_torques_stay_pure():
    data = {"body": {"mass": 1.0, "inertia": [0.01, 0.01, 0.02]},
            "rotors": {"layout": "x", "arm_length": 0.2, "hover_speed": 400, "k_drag": 1e-6,
                       "w_max": 700, "prop_radius": 0.1}}
    v = vehicle_from_dict(data)
    a = v.allocation()
    for axis in (1, 2, 3):
        u = np.array([9.81, 0, 0, 0.0])
        u[axis] = 0.01
        np.testing.assert_allclose(a @ (np.linalg.inv(a) @ u), u, atol=1e-14)
    # rotor 1 front-left: more thrust there rolls right (+) and pitches up (+)
    assert a[1, 0] > 0 and a[2, 0] > 0


def test_motor_speed_follows_first_order_lag():
    plant = Plant(F450, Environment(ground=False))
    tau = F450.rotors.time_constant
    x = plant.initial_state(position=(0, 0, -5), rotor_speed=300.0)
    x = plant.run(x, np.full(4, 500.0), 1e-4, int(round(tau / 1e-4)))
    expected = 500.0 - 200.0 * math.exp(-1.0)
    np.testing.assert_allclose(x[S_ROTOR:S_ROTOR + 4], expected, rtol=1e-9)


def test_motor_commands_are_clamped_to_limits():
    plant = Plant(F450, Environment(ground=False))
    x = plant.initial_state(position=(0, 0, -50), rotor_speed=400.0)
    x = plant.run(x, np.array([5000.0, -50.0, 5000.0, -50.0]), 1e-3, 500)
    w = x[S_ROTOR:S_ROTOR + 4]
    assert w.max() <= F450.rotors.w_max + 1e-9 and w.min() >= F450.rotors.w_min


def test_battery_voltage_sags_by_i_times_r():
    plant = Plant(F450, Environment(ground=False))
    x = plant.initial_state(position=(0, 0, -1), rotor_speed=600.0)
    b = plant.battery(x)
    assert b["voltage_v"] < b["ocv_v"]
    assert b["ocv_v"] - b["voltage_v"] == pytest.approx(b["current_a"] * 0.03, rel=1e-12)
    assert b["voltage_v"] * b["current_a"] == pytest.approx(plant.power(x), rel=1e-12)
    idle = plant.battery(plant.initial_state(position=(0, 0, -1), rotor_speed=0.0))
    assert idle["voltage_v"] == pytest.approx(idle["ocv_v"])


def test_an_exhausted_battery_gives_no_thrust_and_the_vehicle_falls():
    # issue 12: the pack's voltage collapses near empty and the motors' top speed (Kv x V) with it,
    # so the rotors fade through the motor lag (the energy then only tends to 0)
    plant = Plant(F450, Environment(ground=False))
    x = plant.initial_state(position=(0, 0, -10), rotor_speed=400.0, energy=5.0)
    x = plant.run(x, np.full(4, 400.0), 1e-3, 2000)
    assert x[S_ENERGY] < 5.0
    assert np.all(x[S_ROTOR:S_ROTOR + 4] < 5.0)  # spun down through the motor lag
    assert x[S_VEL + 2] > 14.0  # falling at nearly g (less the body drag)


def test_linear_drag_carries_the_vehicle_with_the_wind():
    data = {"body": {"mass": 1.0, "inertia": [0.01, 0.01, 0.02], "linear_drag": 0.5},
            "rotors": {"arm_length": 0.2, "hover_speed": 400, "k_drag": 1e-6, "w_max": 700,
                       "prop_radius": 0.1}}
    plant = Plant(vehicle_from_dict(data), Environment(ground=False, wind=(3.0, -2.0, 0.0)))
    x = plant.initial_state(position=(0, 0, -10))
    x = plant.run(x, np.array([9.81, 0, 0, 0]), 1e-3, 20000, MODE_WRENCH)  # 10 time constants
    np.testing.assert_allclose(x[S_VEL:S_VEL + 2], [3.0, -2.0], atol=1e-3)


def test_gusts_are_seeded_and_deterministic():
    data = {"body": {"mass": 1.0, "inertia": [0.01, 0.01, 0.02], "linear_drag": 0.5},
            "rotors": {"arm_length": 0.2, "hover_speed": 400, "k_drag": 1e-6, "w_max": 700,
                       "prop_radius": 0.1}}
    v = vehicle_from_dict(data)

    def fly(seed):
        plant = Plant(v, Environment(ground=False, gust_std=1.0, seed=seed))
        x = plant.initial_state(position=(0, 0, -10))
        return plant.run(x, np.array([9.81, 0, 0, 0]), 1e-3, 3000, MODE_WRENCH)

    a, b, c = fly(1), fly(1), fly(2)
    assert np.array_equal(a, b, equal_nan=True)
    assert np.linalg.norm(a[S_POS:S_POS + 3] - c[S_POS:S_POS + 3]) > 1e-3


def test_gust_wind_is_its_sum_of_sinusoids_with_the_rms_asked():
    """The compiled gust sine (sim.core.gust_sin) against numpy's: the seeded sum of sinusoids to 1e-13 m/s
    over three hours, and each axis's RMS over that time the one asked (vertical: half)."""
    from sim.core import wind_at
    from sim.layout import N_GUST, P_GUST

    plant = Plant(F450, Environment(wind=(1.0, -0.5, 0.2), gust_std=0.3, seed=42))
    prm = plant.params
    t = np.arange(0.0, 3 * 3600.0, 0.0137)
    for axis, std in enumerate((0.3, 0.3, 0.15)):
        g = prm[P_GUST + axis * N_GUST * 3:P_GUST + (axis + 1) * N_GUST * 3].reshape(N_GUST, 3)
        expected = (1.0, -0.5, 0.2)[axis] + (g[:, 0] * np.sin(np.outer(t, g[:, 1]) + g[:, 2])).sum(axis=1)
        got = np.array([wind_at(prm, ti, axis) for ti in t])
        assert np.max(np.abs(got - expected)) < 1e-13
        assert np.sqrt(np.mean((got - got.mean()) ** 2)) == pytest.approx(std, rel=0.02)


def test_gusty_flight_is_the_same_whatever_the_batches():
    """The wind is a pure function of t (core.wind_now's memo changes no value): 600 RK4 steps in one batch,
    in batches of 1, 2 and 3, and one at a time through rk4_step give the same state to the bit."""
    from sim.core import rk4_run, rk4_step

    from dataclasses import replace

    for p in (Plant(F450, Environment(gust_std=0.5, seed=3)),
              Plant(replace(F450, linear_drag=0.3), Environment(gust_std=0.5, seed=3))):
        x0 = p.initial_state(position=(0.0, 0.0, -5.0), rotor_speed=None)
        u = np.full(4, 405.0)
        one = np.empty_like(x0)
        assert rk4_run(x0, u, MODE_MOTOR, p.params, 1e-3, 600, one) == 0
        for sizes in ((1,), (2, 1), (3,)):
            x, buf, done, i = x0.copy(), np.empty_like(x0), 0, 0
            while done < 600:
                n = min(sizes[i % len(sizes)], 600 - done)
                assert rk4_run(x, u, MODE_MOTOR, p.params, 1e-3, n, buf) == 0
                x, buf, done, i = buf, x, done + n, i + 1
            np.testing.assert_array_equal(x, one)
        x = x0.copy()
        for _ in range(600):
            xn = np.empty_like(x)
            assert rk4_step(x, u, u, u, MODE_MOTOR, p.params, 1e-3, xn) == 0
            x = xn
        np.testing.assert_array_equal(x, one)
        assert np.linalg.norm(one[S_VEL:S_VEL + 2]) > 1e-4  # the gusts pushed it


def test_quaternion_passes_pitch_90_deg_without_singularity():
    plant = Plant(load_vehicle("enme408"), Environment(ground=False, gravity=0.0))
    x = plant.initial_state(rates=(0.0, 1.0, 0.0))
    t_end = 3.0  # pitches through +90 deg at t = pi/2
    x = plant.run(x, np.zeros(4), 1e-3, 3000, MODE_WRENCH)
    angle = t_end
    expected = np.array([[math.cos(angle), 0, math.sin(angle)], [0, 1, 0],
                         [-math.sin(angle), 0, math.cos(angle)]])
    np.testing.assert_allclose(rotation_matrix(x[S_QUAT:S_QUAT + 4]), expected, atol=1e-9)


def test_euler_round_trip():
    for angles in [(0.1, -0.2, 0.3), (-1.0, 1.2, -3.0), (0.0, 0.0, math.pi / 2)]:
        np.testing.assert_allclose(euler_from_quat(quat_from_euler(*angles)), angles, atol=1e-12)


@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf])
def test_non_finite_input_is_refused_and_the_state_kept(bad):
    plant = Plant(F450)
    x = plant.initial_state(position=(0, 0, -1), rotor_speed=400.0)
    before = x.copy()
    with pytest.raises(PlantInputError, match="not finite"):
        plant.step(x, [400.0, bad, 400.0, 400.0], 1e-3)
    with pytest.raises(PlantInputError):
        plant.run(x, [bad, 0, 0, 0], 1e-3, 10, MODE_WRENCH)
    np.testing.assert_array_equal(np.nan_to_num(x), np.nan_to_num(before))


def test_wrench_speeds_saturate_inside_limits():
    a_inv = np.linalg.inv(F450.allocation())
    w = speeds_for_wrench(a_inv, [9.0, 5.0, -5.0, 1.0], F450.rotors.w_min, F450.rotors.w_max)
    assert np.all(np.isfinite(w)) and w.min() >= 0 and w.max() <= F450.rotors.w_max


def test_starting_on_the_ground_is_landed():
    plant = Plant(F450)
    x = plant.initial_state()
    assert x[S_LANDED] == 1.0 and x[S_POS + 2] == 0.0
    # full throttle lifts off
    x = plant.run(x, np.full(4, F450.rotors.w_max), 1e-3, 500, MODE_MOTOR)
    assert x[S_LANDED] == 0.0 and x[S_POS + 2] < -0.05


def _f450_dict():
    return {"body": {"mass": 0.943, "rotor_point_mass": 0.062},
            "rotors": {"arm_length": 0.225, "hover_speed": 400.0, "k_drag": 1e-6, "max_thrust_kg": 0.6,
                       "prop_radius": 0.1, "time_constant": 0.02},
            "battery": {"cells": 3, "capacity_ah": 1.5}}


@pytest.mark.parametrize("section,key,value,field", [
    ("body", "mass", 20.0, "body.mass"),
    ("body", "mass", 0.05, "body.mass"),
    ("body", "mass", "heavy", "body.mass"),
    ("body", "inertia", [0.01, -0.01, 0.02], "body.inertia"),
    ("rotors", "max_thrust_kg", 0.2, "rotors.w_max"),
    ("rotors", "arm_length", 0.0, "rotors.arm_length"),
    ("rotors", "layout", "h", "rotors.layout"),
    ("rotors", "time_constant", -1.0, "rotors.time_constant"),
    ("battery", "capacity_ah", 0.0, "battery.capacity_ah"),
    ("battery", "cells", 2.5, "battery.cells"),
])
def test_bad_vehicle_is_refused_naming_the_field(section, key, value, field):
    data = _f450_dict()
    data[section][key] = value
    with pytest.raises(VehicleError) as err:
        vehicle_from_dict(data)
    message = str(err.value)
    assert field in message and "\n" not in message


def test_bad_vehicle_files_give_one_line_errors(tmp_path):
    broken = tmp_path / "broken.toml"
    broken.write_text("[body\nmass = 1\n")
    with pytest.raises(VehicleError, match="broken.toml"):
        load_vehicle(broken)
    missing = tmp_path / "nosection.toml"
    missing.write_text("[body]\nmass = 1.0\ninertia = [0.01, 0.01, 0.02]\n")
    with pytest.raises(VehicleError, match="rotors: missing section"):
        load_vehicle(missing)
    with pytest.raises(VehicleError, match="no such vehicle.*f450"):
        load_vehicle("no-such-vehicle")


def test_every_shipped_vehicle_hovers_with_margin():
    from sim import shipped_vehicles
    names = shipped_vehicles()
    assert {"f450", "enme408", "slung"} <= set(names)
    for name in names:
        v = load_vehicle(name)
        assert v.rotors.w_max / v.hover_speed > 1.3, name
