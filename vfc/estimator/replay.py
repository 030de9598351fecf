"""Run the sensors and the estimator over a recorded true trajectory (tests, benchmarks, studies).

The same calls the flight makes, in the same order: an IMU sample per interval between
consecutive true states, then whatever the slower sensors have due, then the estimator.
"""

from __future__ import annotations

import numpy as np

from sim.layout import S_LANDED, S_TIME
from sim.sensors import Sensors

from .core import N_E, X_BG, X_Q
from .ekf import Ekf


def feed(ekf: Ekf, sensors: Sensors, x_prev: np.ndarray, x: np.ndarray, fixes: list | None = None):
    """One IMU tick: sample every sensor due at x's time and hand the samples to the estimator
    (GNSS fixes are also appended to `fixes` when given). Returns (IMU sample, the other samples).
    ekf.landed is the caller's: the flight's land detector, or replay()'s recorded ground contact."""
    imu = sensors.imu(x_prev, x)
    got = sensors.poll(x)
    if got.baro is not None:
        ekf.baro(got.baro)
    if got.mag is not None:
        ekf.mag(got.mag)
    if got.rng is not None:
        ekf.rng(got.rng)
    for fix in got.gnss or ():
        ekf.gnss(fix, float(x[S_TIME]))
        if fixes is not None:
            fixes.append(fix)
    if imu is not None:
        ekf.imu(imu)
    return imu, got


def replay(truth: np.ndarray, sensors: Sensors, ekf: Ekf, every: int = 1) -> dict[str, np.ndarray]:
    """Feed the estimator from truth[k] (rows of plant states at the IMU rate); every `every`-th tick
    record the output estimate and the filter's state and covariance at its fusion horizon."""
    rec: dict[str, list] = {"t": [], "out": [], "t_delayed": [], "X": [], "P": [], "aligned": [], "fusing": [],
                            "ratios": []}
    fixes: list[np.ndarray] = []
    for k in range(1, len(truth)):
        ekf.landed = bool(truth[k, S_LANDED])  # no land detector here: the recorded contact stands in for it
        feed(ekf, sensors, truth[k - 1], truth[k], fixes)
        if k % every == 0:
            st = ekf.status
            rec["t"].append(truth[k, S_TIME])
            rec["out"].append(ekf.out.copy())
            rec["t_delayed"].append(ekf.t_delayed)
            rec["X"].append(ekf.X.copy())
            rec["P"].append(ekf.P.copy() if st.tilt_aligned else np.full((N_E, N_E), np.nan))
            rec["aligned"].append(st.tilt_aligned)
            rec["fusing"].append(st.gnss_fusing)
            rec["ratios"].append((st.vel_test_ratio, st.pos_test_ratio, st.hgt_test_ratio, st.hdg_test_ratio))
    out = {k: np.array(v) for k, v in rec.items()}
    out["gnss"] = np.array(fixes)
    return out


__all__ = ["feed", "replay", "X_BG", "X_Q"]
