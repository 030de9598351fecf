"""The floors of vfc.estimator.bound: what the sensor profiles allow any estimator (and so any controller) to
know of the vehicle's motion, checked against analytic Kalman solutions; the EKF against them; and what they
mean for issue 8's acceptance 4 and 6, which ask for true speeds steadier than that (docs/sensing.md, "Not met").
"""

from __future__ import annotations

import math

import pytest

from sim.sensors.config import PROFILES
from studies import estimator_floor
from vfc.estimator.bound import (
    P_POS,
    AxisSensor,
    horizontal_floor,
    mean_climb_rate_floor,
    mean_rate_floor,
    p_exceeds,
    p_speed_at_least,
    steady_floor,
    vertical_floor,
)

RTK, DEFAULT = PROFILES["rtk"], PROFILES["default"]
Q_ACC = 4e-3  # m/s^2/sqrt(Hz), white
SIGMA, RATE = 0.01, 50.0  # a position sensor, m and Hz: continuous intensity r = SIGMA^2 / RATE


def _continuous_kalman_vel_sd(q: float, r: float) -> float:
    """Steady-state velocity 1-sigma of the Kalman filter for p' = v, v' = w (intensity q), p measured with
    intensity r: sqrt(sqrt(2) q^(3/4) r^(1/4)) (the algebraic Riccati equation solved by hand)."""
    return math.sqrt(math.sqrt(2.0) * q ** 0.75 * r ** 0.25)


def test_steady_floor_is_the_analytic_kalman_solution():
    r = SIGMA ** 2 / RATE
    assert steady_floor([AxisSensor(P_POS, SIGMA, RATE)], Q_ACC) == pytest.approx(
        _continuous_kalman_vel_sd(Q_ACC ** 2, r), rel=0.01)
    # ten times the rate, the same intensity: closer still to the continuous solution
    fast = steady_floor([AxisSensor(P_POS, SIGMA * math.sqrt(10), 10 * RATE)], Q_ACC, step_hz=500.0)
    assert fast == pytest.approx(_continuous_kalman_vel_sd(Q_ACC ** 2, r), rel=0.002)


def test_mean_rate_floor_is_the_analytic_smoother_over_a_short_window():
    """Over a window much shorter than the error's correlation time the mean speed is the speed; the smoother
    (two-filter form: the forward and backward covariances differ only in the sign of the position-velocity
    term) knows it to exactly half the filter's 1-sigma."""
    r = SIGMA ** 2 / RATE
    f = 200.0
    smooth = mean_rate_floor([AxisSensor(P_POS, SIGMA * math.sqrt(f / RATE), f)], Q_ACC, window_s=1 / f,
                             step_hz=f, span_s=30.0)
    assert smooth == pytest.approx(0.5 * _continuous_kalman_vel_sd(Q_ACC ** 2, r), rel=0.03)
    # and a longer window is known better: the mean over it integrates the speed's error away
    assert mean_rate_floor([AxisSensor(P_POS, SIGMA, RATE)], Q_ACC, window_s=5.0) < 0.5 * smooth


@pytest.fixture(scope="module")
def ekf_errors():
    """The EKF's velocity errors in flight and its 1 s mean climb-rate error in the final descent, over two sensor
    seeds of the L mission on each profile (studies/estimator_floor.py prints them)."""
    return {name: estimator_floor.ekf_errors(name, range(1, 3)) for name in ("rtk", "default")}


@pytest.mark.parametrize("name", ["rtk", "default"])
def test_the_ekf_is_within_a_fifth_of_the_floor_on_every_axis(ekf_errors, name):
    """No tuning can do much better: the filter's errors lie within 20 % above what the sensors allow (and,
    two seeds being a sample, at most 10 % below it)."""
    cfg, e = PROFILES[name], ekf_errors[name]
    for measured, floor in ((e["v"], vertical_floor(cfg)), (e["h"], horizontal_floor(cfg))):
        assert 0.9 * floor <= measured <= 1.2 * floor, (measured, floor)
    assert e["mean_1s"] >= mean_climb_rate_floor(cfg)  # the smoother knows more than any causal filter


def test_acceptance_6_settling_asks_for_steadier_than_the_sensors_allow():
    """Speed < 1 cm/s at every sample from 0.5 s after the stop until the next move (1-4 s), within 2 cm of the
    stop. Given everything it measured, the vehicle's true velocity is still as uncertain as the floor, so its
    chance of being at or above 1 cm/s at any one instant is at least this, whatever the autopilot does."""
    h, v = horizontal_floor(RTK), vertical_floor(RTK)
    p = p_speed_at_least(0.01, (h, h, v))
    assert h > 0.005 and p > 0.2  # rtk: 5.2 mm/s per horizontal axis, 3.7 vertical: >= 1 cm/s a fifth of the time
    # default: the receiver's 0.5 m wander leaves the position 0.31 m uncertain: 2 cm of a point it cannot find
    assert horizontal_floor(DEFAULT, P_POS) > 10 * 0.02
    assert p_speed_at_least(0.01, (horizontal_floor(DEFAULT),) * 2 + (vertical_floor(DEFAULT),)) > 0.8


def test_acceptance_4_descent_asks_for_steadier_than_the_sensors_allow():
    """The plan descends at 9 mm/s; every 1 s mean must stay at or below 10 mm/s, for the ~110 s of the
    descent. Even knowing the samples after each second too, the rtk sensors leave a second's mean speed
    1.1 mm/s uncertain: whatever the autopilot does, each second exceeds the 1 mm/s margin with a chance of
    at least 1 - Phi(1 mm/s / floor), so on average at least that share of the descent's seconds do."""
    floor = mean_climb_rate_floor(RTK)
    p_second = p_exceeds(0.001, floor)
    assert floor > 0.001 and p_second > 0.15  # (so over the ~110 s descent, > 15 s on average: linearity of expectation)
    # only averages over several seconds are known to 1 mm/s: the 5 s mean to 0.28 mm/s
    assert mean_climb_rate_floor(RTK, 5.0) < 0.3e-3
