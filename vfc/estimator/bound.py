"""What a sensor set allows: how well the best possible estimator can know a vehicle's motion.

Two floors, each computed from a sensor profile's own figures (sim.sensors.config):
- steady_floor: the steady-state Kalman (Riccati) error of one axis' position or velocity. The model
  is a part of the EKF's: position and velocity driven by the accelerometer's white noise (and its
  bias walk), on a horizontal axis the tilt error tipping the thrust (the gyro's noise and bias walk
  drive it), observed by every sensor of that axis at its own rate, GNSS position through the
  receiver's slowly wandering (Gauss-Markov) error as the simulation makes it.
- mean_rate_floor: how well the mean speed over a window (the displacement over it divided by its
  length) can be known from every sample before *and after* it (a smoother's posterior).
Both are generous to the estimator: measurement delays, the barometer's drift and the scale of the
range finder are left out, and the accelerometer bias is known where noted (each only adds
information), so no filter on these sensors, EKF2 or any other, is more accurate.

Why it matters for control: whatever an autopilot commands, it computes it from these measurements,
so the true velocity, given them, is still as uncertain as the floor says (Var v >= E[Var(v | data)]):
no controller holds the vehicle's true speed steadier than the floor. tests/test_estimator_bound.py
checks the floors against analytic solutions and the EKF against the floors, and shows what that
means for issue 8's acceptance 4 and 6 (docs/sensing.md, "Not met").
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.linalg import expm, solveh_banded

from sim.sensors.config import SensorConfig
from sim.vehicle import isa_density

from .ekf import G0

P_POS, P_VEL = 0, 1  # the per-axis states the sensors see (then the accelerometer bias, tilt, gyro bias, wander)
HOME_ALT_M = 488.0  # PX4 SITL's home field, as vfc flies from (the barometer's Pa per metre there)


@dataclass(frozen=True)
class AxisSensor:
    """One measurement of the axis: which state it sees, its white-noise 1-sigma and its rate; a
    position measurement may also carry a Gauss-Markov error (stationary 1-sigma gm_sigma, time
    constant gm_tau), as the GNSS receiver's (GnssConfig.pos_gm_*)."""

    state: int       # P_POS or P_VEL
    sigma: float     # 1-sigma per sample, m or m/s
    rate_hz: float
    gm_sigma: float = 0.0
    gm_tau: float = math.inf


def axis_model(dt: float, accel_nd: float, accel_brw: float = 0.0, gm: list[tuple[float, float]] = (),
               tilt: tuple[float, float, float] | None = None) -> tuple[np.ndarray, np.ndarray]:
    """(F, Q) over dt, exact (Van Loan's matrix exponential), of the continuous model
    p' = v, v' = a_meas - b + w_a, b' = w_b (white densities accel_nd, accel_brw; no b state if
    accel_brw is 0: it would only converge, as 1/t, to known); with tilt = (g, gyro_nd, gyro_brw)
    also v' -= g th, th' = -bg + w_g, bg' = w_bg; then one Gauss-Markov state per (sigma, tau) in gm."""
    names = ["p", "v"] + (["b"] if accel_brw > 0 else []) + (["th", "bg"] if tilt else [])
    n0 = len(names)
    n = n0 + len(gm)
    ix = {k: i for i, k in enumerate(names)}
    A, W = np.zeros((n, n)), np.zeros((n, n))  # dx/dt = A x + w, E[w w^T] = W delta(t)
    A[ix["p"], ix["v"]] = 1.0
    W[ix["v"], ix["v"]] = accel_nd ** 2
    if "b" in ix:
        A[ix["v"], ix["b"]] = -1.0
        W[ix["b"], ix["b"]] = accel_brw ** 2
    if tilt:
        g, gyro_nd, gyro_brw = tilt
        A[ix["v"], ix["th"]] = -g
        A[ix["th"], ix["bg"]] = -1.0
        W[ix["th"], ix["th"]], W[ix["bg"], ix["bg"]] = gyro_nd ** 2, gyro_brw ** 2
    for i, (sd, tau) in enumerate(gm):
        A[n0 + i, n0 + i] = -1.0 / tau
        W[n0 + i, n0 + i] = 2.0 * sd * sd / tau
    E = expm(np.block([[-A, W], [np.zeros((n, n)), A.T]]) * dt)
    F = E[n:, n:].T
    return F, F @ E[:n, n:]


def steady_floor(sensors: list[AxisSensor], accel_nd: float, accel_brw: float = 0.0, state: int = P_VEL,
                 tilt: tuple[float, float, float] | None = None, step_hz: float = 100.0,
                 max_s: float = 4000.0) -> float:
    """The steady-state 1-sigma error of `state` (m or m/s) of the optimal filter on one axis: the
    covariance (prediction at step_hz, each sensor's update at its rate) run period after period until it
    repeats (the measurement pattern's period; at most max_s), then that state's variance averaged over
    the period at every step's prior, between the update instants as well as at them."""
    dt = 1.0 / step_hz
    gm = [(s.gm_sigma, s.gm_tau) for s in sensors if s.gm_sigma > 0]
    F, Q = axis_model(dt, accel_nd, accel_brw, gm, tilt)
    n = F.shape[0]
    rows, k_gm = [], n - len(gm)
    for s in sensors:  # each sensor's measurement row H, noise variance and period in steps
        h = np.zeros(n)
        h[s.state] = 1.0
        if s.gm_sigma > 0:
            h[k_gm] = 1.0
            k_gm += 1
        rows.append((h, s.sigma ** 2, max(1, round(step_hz / s.rate_hz))))
    period = math.lcm(*(e for _, _, e in rows))
    P = np.eye(n)  # (any start: the recursion forgets it)

    def one_period(P):
        var = 0.0
        for k in range(period):
            P = F @ P @ F.T + Q
            var += P[state, state]
            for h, r, e in rows:
                if k % e == 0:
                    ph = P @ h
                    P = P - np.outer(ph, ph) / (h @ ph + r)
            P = 0.5 * (P + P.T)
        return P, var / period

    for _ in range(int(max_s * step_hz / period)):
        P_next, var = one_period(P)
        if np.allclose(P_next, P, rtol=1e-9, atol=0.0):
            return math.sqrt(var)
        P = P_next
    raise ArithmeticError("the covariance did not reach its steady state (is the position observed?)")


def mean_rate_floor(sensors: list[AxisSensor], accel_nd: float, window_s: float = 1.0, step_hz: float = 50.0,
                    span_s: float = 40.0) -> float:
    """The floor (1-sigma, m/s) on knowing an axis' mean speed over window_s, given every sample of
    `sensors` (white errors only) from span_s / 2 before to span_s / 2 after the window: the posterior
    variance of (p(t) - p(t - window)) / window in batch form. The states (position, speed) at step_hz
    over span_s carry a Gaussian information matrix, banded: the accelerometer-driven motion between
    steps (exactly discretised, the accelerometer bias known) and each sample."""
    dt = 1.0 / step_hz
    F, Q = axis_model(dt, accel_nd)
    n = round(span_s * step_hz) + 1
    band = np.zeros((4, 2 * n))  # information J[i, j] (j >= i, j - i <= 3) at band[3 - (j - i), j]: solveh_banded's form

    def add(i: int, j: int, v: float) -> None:
        band[3 - (j - i), j] += v

    B = np.hstack([-F, np.eye(2)])  # x_{k+1} - F x_k = w_k, w_k ~ N(0, Q)
    Jw = B.T @ np.linalg.inv(Q) @ B
    for k in range(n - 1):
        for i in range(4):
            for j in range(i, 4):
                add(2 * k + i, 2 * k + j, Jw[i, j])
    for s in sensors:
        for k in range(0, n, max(1, round(step_hz / s.rate_hz))):
            add(2 * k + s.state, 2 * k + s.state, 1.0 / s.sigma ** 2)
    add(0, 0, 1e-6)  # (a vague prior on the first state: every later one is observed)
    add(1, 1, 1e-6)
    w = round(window_s * step_hz)
    k1 = n // 2 + w // 2
    c = np.zeros(2 * n)
    c[2 * k1], c[2 * (k1 - w)] = 1.0 / window_s, -1.0 / window_s
    return math.sqrt(float(c @ solveh_banded(band, c)))


def vertical_sensors(cfg: SensorConfig, wander: bool = True, alt_m: float = HOME_ALT_M) -> list[AxisSensor]:
    """cfg's height and climb-rate sensors: barometer (its white noise only, as height: ISA's rho g Pa per
    metre at alt_m), GNSS height (with the receiver's wander unless wander is False) and climb rate, and the
    range finder if fitted."""
    g = cfg.gnss
    out = [AxisSensor(P_POS, cfg.baro.noise_pa / (isa_density(alt_m) * G0), cfg.baro.rate_hz),
           AxisSensor(P_POS, g.pos_white_v, g.rate_hz, g.pos_gm_sigma_v if wander else 0.0, g.pos_gm_tau),
           AxisSensor(P_VEL, g.vel_noise_v, g.rate_hz)]
    if cfg.rng.enabled:
        out.append(AxisSensor(P_POS, cfg.rng.noise, cfg.rng.rate_hz))
    return out


def vertical_floor(cfg: SensorConfig, state: int = P_VEL) -> float:
    """The floor on the vertical velocity (or height) error with cfg's sensors."""
    return steady_floor(vertical_sensors(cfg), cfg.imu.accel_noise, cfg.imu.accel_bias_rw, state)


def horizontal_floor(cfg: SensorConfig, state: int = P_VEL, gravity: float = G0) -> float:
    """The floor on one horizontal axis' velocity (or position) error with cfg's GNSS position (white and
    wander) and velocity, the tilt error about the other axis tipping the thrust by g per radian. The
    accelerometer's bias is taken as known: level and unturning, it cannot be told from a tilt (both tip
    the measured force), so only their sum is observed."""
    g, imu = cfg.gnss, cfg.imu
    sensors = [AxisSensor(P_POS, g.pos_white_h, g.rate_hz, g.pos_gm_sigma_h, g.pos_gm_tau),
               AxisSensor(P_VEL, g.vel_noise_h, g.rate_hz)]
    return steady_floor(sensors, imu.accel_noise, 0.0, state, tilt=(gravity, imu.gyro_noise, imu.gyro_bias_rw))


def mean_climb_rate_floor(cfg: SensorConfig, window_s: float = 1.0) -> float:
    """The floor on knowing the vertical speed averaged over window_s with cfg's sensors, from the samples
    before and after the window (the receiver's wander left out)."""
    return mean_rate_floor(vertical_sensors(cfg, wander=False), cfg.imu.accel_noise, window_s)


def p_speed_at_least(limit: float, sd: tuple[float, float, float], n: int = 400_000, seed: int = 8) -> float:
    """P(|v| >= limit) for v ~ N(0, diag(sd^2)) (seeded Monte Carlo): a velocity known to these 1-sigmas at
    best, at the most favourable conditional mean, 0 (a centred Gaussian has the least mass outside a ball)."""
    v = np.random.default_rng(seed).standard_normal((n, 3)) * np.asarray(sd)
    return float(np.mean(np.linalg.norm(v, axis=1) >= limit))


def p_exceeds(margin: float, sd: float) -> float:
    """P(x > margin) for x ~ N(0, sd^2): the chance a quantity known to sd at best strays past a one-sided margin."""
    return 0.5 * math.erfc(margin / sd / math.sqrt(2.0))
