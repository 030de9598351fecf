"""The estimator on seed 001's missions: accurate, honest about its uncertainty, deterministic.

Each mission is flown once by the autopilot on the true state (vfc.fly's flight, waiting
10 s on the ground first, as a vehicle waits for its estimator), recorded at the IMU rate;
then for each of 20 sensor seeds the `default` sensors are sampled from that truth and
the EKF is run over them (vfc.estimator.replay). Figures are on the true state.
"""

import math
import multiprocessing
import os
from concurrent.futures import ProcessPoolExecutor

import numpy as np
import pytest
from scipy.stats import chi2

from sim.layout import S_LANDED, S_POS, S_QUAT, S_TIME, S_VEL
from sim.sensors import Sensors, profile
from sim.sensors.layout import G_NED, G_T
from tests.conftest import fly_args
from vfc.estimator import EkfParams
from vfc.estimator.ekf import Ekf
from vfc.estimator.core import E_P, E_TH, E_V, rot
from vfc.estimator.replay import replay
from vfc.fly import prepare
from vfc.modes import Mode

HOME = (47.397742, 8.545594, 488.0)
SEEDS = 20
MISSIONS = ("hover.plan", "circle.plan", "l-flight.plan")
EVERY = 20  # record every 20th IMU tick (20 Hz)


def fly_truth(mission: str, wait_s: float = 10.0, hz: float = 400.0) -> np.ndarray:
    """The true states at the IMU rate of a flight that waits wait_s on the ground, then flies the mission."""
    flight, _ = prepare(fly_args(mission))
    c = flight.ap.commander
    c.disarm()
    rows = []
    flight.add_task("truth", hz, lambda t: rows.append(flight.x.copy()))
    flight.run(t_max=wait_s)
    c.set_mode(Mode.MISSION)
    assert c.arm().ok
    flight.run(until=lambda f: not f.ap.armed, t_max=600.0)
    return np.array(rows)


def att_error(q_est, q_true) -> np.ndarray:
    """World-frame attitude error vector: R_true R_est^T = I + [e x]."""
    m = rot(np.asarray(q_true)) @ rot(np.asarray(q_est)).T
    return 0.5 * np.array([m[2, 1] - m[1, 2], m[0, 2] - m[2, 0], m[1, 0] - m[0, 1]])


def run_seed(truth: np.ndarray, seed: int, prm: EkfParams = EkfParams()) -> dict:
    ekf = Ekf(prm, HOME)
    ekf.innovation_log = []
    rec = replay(truth, Sensors(profile("default"), HOME, seed=seed), ekf, every=EVERY)
    ts = truth[:, S_TIME]
    ko = np.searchsorted(ts, rec["t"] - 1e-9)
    kd = np.searchsorted(ts, rec["t_delayed"] - 1e-9)
    flying = (truth[ko, S_LANDED] == 0) & (truth[kd, S_LANDED] == 0) & rec["fusing"]
    i = np.nonzero(flying)[0]
    xo, xd = truth[ko[i]], truth[kd[i]]
    out, X, P = rec["out"][i], rec["X"][i], rec["P"][i]
    e_att = np.array([att_error(out[j, 0:4], xo[j, S_QUAT:S_QUAT + 4]) for j in range(len(i))])
    e_vel = out[:, 4:7] - xo[:, S_VEL:S_VEL + 3]
    e_pos = out[:, 7:10] - xo[:, S_POS:S_POS + 3]
    # NEES of the filter's own state (at its fusion horizon) against the truth at that instant
    d_att = np.array([att_error(X[j, 0:4], xd[j, S_QUAT:S_QUAT + 4]) for j in range(len(i))])
    d_vel = xd[:, S_VEL:S_VEL + 3] - X[:, 4:7]
    d_pos = xd[:, S_POS:S_POS + 3] - X[:, 7:10]

    def nees(e, blk):
        return np.einsum("ni,ni->n", e, np.linalg.solve(P[:, blk:blk + 3, blk:blk + 3], e[:, :, None])[:, :, 0])

    fixes = rec["gnss"]
    t0, t1 = rec["t"][i[0]], rec["t"][i[-1]]
    fx = fixes[(fixes[:, G_T] >= t0) & (fixes[:, G_T] <= t1)]
    kf = np.searchsorted(ts, fx[:, G_T] - 1e-9)
    rx_err = fx[:, G_NED:G_NED + 2] - truth[kf, S_POS:S_POS + 2]
    sd_h = np.sqrt(P[:, E_P, E_P] + P[:, E_P + 1, E_P + 1])
    sd_v = np.sqrt(P[:, E_V, E_V] + P[:, E_V + 1, E_V + 1] + P[:, E_V + 2, E_V + 2])
    sym = max(np.abs(p - p.T).max() for p in rec["P"][rec["aligned"]])
    min_eig = min(np.linalg.eigvalsh(p).min() for p in rec["P"][rec["aligned"]][::10])
    return {
        "att_rms": math.degrees(math.sqrt(np.mean(np.sum(e_att ** 2, axis=1)))),
        "att_max": math.degrees(np.sqrt(np.sum(e_att ** 2, axis=1)).max()),
        "vel_rms": math.sqrt(np.mean(np.sum(e_vel ** 2, axis=1))),
        "hgt_rms": math.sqrt(np.mean(e_pos[:, 2] ** 2)),
        "hpos_rms": math.sqrt(np.mean(np.sum(e_pos[:, :2] ** 2, axis=1))),
        "rx_rms": math.sqrt(np.mean(np.sum(rx_err ** 2, axis=1))),
        "nees": {"pos": nees(d_pos, E_P), "vel": nees(d_vel, E_V), "att": nees(d_att, E_TH)},
        "t": rec["t"][i],
        "err_pos_h": math.sqrt(np.mean(np.sum(d_pos[:, :2] ** 2, axis=1))), "sd_pos_h": math.sqrt(np.mean(sd_h ** 2)),
        "err_vel": math.sqrt(np.mean(np.sum(d_vel ** 2, axis=1))), "sd_vel": math.sqrt(np.mean(sd_v ** 2)),
        "innovations": ekf.innovation_log,
        "sym": sym, "min_eig": min_eig,
        "t_aligned": rec["t"][np.argmax(rec["aligned"])], "t_fusing": rec["t"][np.argmax(rec["fusing"])],
        "out_bytes": rec["out"].tobytes(),
    }


_TRUTHS: dict[str, np.ndarray] = {}


def _keep_truths(truths: dict[str, np.ndarray]) -> None:
    _TRUTHS.update(truths)


def _run_kept(mission: str, seed: int) -> dict:
    return run_seed(_TRUTHS[mission], seed)


@pytest.fixture(scope="module")
def results():
    """The 60 replays (about 4 s each) on every core: each is independent and deterministic, so the
    figures are those of one process (test_same_seed_same_estimate... replays one again in this one)."""
    truths = {m: fly_truth(m) for m in MISSIONS}
    workers = max(1, min(2, os.cpu_count() or 1))
    with ProcessPoolExecutor(workers, mp_context=multiprocessing.get_context("spawn"),
                             initializer=_keep_truths, initargs=(truths,)) as pool:
        jobs = {m: [pool.submit(_run_kept, m, seed) for seed in range(SEEDS)] for m in MISSIONS}
        return {m: [job.result(timeout=900) for job in jobs[m]] for m in MISSIONS}


def pooled(runs: list[dict], key: str) -> float:
    """RMS over the 20-seed ensemble (each seed's mean square weighted equally)."""
    return math.sqrt(np.mean([r[key] ** 2 for r in runs]))


@pytest.mark.parametrize("mission", MISSIONS)
def test_estimate_accuracy_with_default_sensors_over_20_seeds(results, mission):
    runs = results[mission]
    assert pooled(runs, "att_rms") <= 0.3
    assert max(r["att_max"] for r in runs) <= 1.5
    assert pooled(runs, "vel_rms") <= 0.05
    assert pooled(runs, "hgt_rms") <= 0.15
    # the filter must not make GNSS worse: its horizontal error is no larger than the receiver's own
    assert pooled(runs, "hpos_rms") <= pooled(runs, "rx_rms")


@pytest.mark.parametrize("mission", MISSIONS)
def test_ensemble_nees_lies_in_its_95_percent_interval_90_percent_of_the_time(results, mission):
    runs = results[mission]
    n = min(len(r["t"]) for r in runs)
    lo, hi = chi2.ppf(0.025, 3 * SEEDS) / SEEDS, chi2.ppf(0.975, 3 * SEEDS) / SEEDS
    for block in ("pos", "vel", "att"):
        avg = np.mean([r["nees"][block][:n] for r in runs], axis=0)
        inside = np.mean((avg > lo) & (avg < hi))
        assert inside >= 0.9, (mission, block, inside, float(np.mean(avg)), (lo, hi))


@pytest.mark.parametrize("mission", MISSIONS)
def test_reported_accuracies_match_the_true_error_within_a_factor_1_5(results, mission):
    """pos_horiz_accuracy (sqrt(P_nn + P_ee)) and the velocity sigma against the ensemble's true error RMS
    (one 2-minute flight holds only a couple of independent samples of a 60 s receiver error)."""
    runs = results[mission]
    for err, sd in (("err_pos_h", "sd_pos_h"), ("err_vel", "sd_vel")):
        ratio = pooled(runs, err) / pooled(runs, sd)
        assert 1 / 1.5 <= ratio <= 1.5, (mission, err, ratio)


@pytest.mark.parametrize("mission", MISSIONS)
def test_innovation_test_ratios_average_below_half_and_stay_below_one_99_percent(results, mission):
    by_kind: dict[str, list] = {}
    for r in results[mission]:
        for kind, _, _, _, ratio in r["innovations"]:
            by_kind.setdefault(kind.rstrip("012"), []).append(ratio)
    assert set(by_kind) >= {"baro", "heading", "gps_vel", "gps_pos"}
    for kind, ratios in by_kind.items():
        ratios = np.array(ratios)
        assert ratios.mean() < 0.5, (kind, ratios.mean())
        assert np.mean(ratios < 1.0) >= 0.99, (kind, np.mean(ratios < 1.0))


def test_covariance_stays_symmetric_and_positive_definite(results):
    for m in MISSIONS:
        for r in results[m]:
            assert r["sym"] == 0.0
            assert r["min_eig"] > 0.0


def test_aligned_at_once_and_gnss_fused_within_10_s_of_start(results):
    for m in MISSIONS:
        for r in results[m]:
            assert r["t_aligned"] <= 1.1  # one second of still IMU data
            assert r["t_fusing"] <= 10.0  # GNSS lock (2 s) + EKF2_REQ_GPS_H (5 s) + the 110 ms delay


def test_same_seed_same_estimate_other_seed_other_estimate(results):
    truth = fly_truth("circle.plan")
    again = run_seed(truth, 0)
    assert again["out_bytes"] == results["circle.plan"][0]["out_bytes"]
    assert results["circle.plan"][1]["out_bytes"] != results["circle.plan"][0]["out_bytes"]


def straight_line_truth(speed: float = 5.0, rest_s: float = 12.0, total_s: float = 30.0, hz: float = 400.0):
    """Synthetic truth: at rest on the ground, then 2 s of constant acceleration north, then cruise."""
    from sim import Plant, load_vehicle

    x0 = Plant(load_vehicle("f450")).initial_state()
    rows = []
    a = speed / 2.0
    for k in range(int(total_s * hz) + 1):
        t = k / hz
        tm = max(t - rest_s, 0.0)
        v = a * min(tm, 2.0)
        p = 0.5 * a * min(tm, 2.0) ** 2 + speed * max(tm - 2.0, 0.0)
        x = x0.copy()
        x[S_TIME], x[S_POS], x[S_VEL] = t, p, v
        x[S_LANDED] = 0.0 if t > rest_s else 1.0
        rows.append(x)
    return np.array(rows)


def test_gnss_is_fused_at_its_own_time_not_on_arrival():
    """At 5 m/s a fix is 0.55 m old when it arrives: fused at its time of validity the estimate has
    no lag; told the fix is current (EKF2_GPS_DELAY 0), the filter lags by a good part of that."""
    from dataclasses import replace

    from sim.sensors import GnssConfig

    truth = straight_line_truth()
    quiet = GnssConfig(pos_gm_sigma_h=1e-3, pos_gm_sigma_v=1e-3, pos_white_h=1e-3, pos_white_v=1e-3)
    cfg = replace(profile("default"), gnss=quiet)
    errs = {}
    for delay in (110.0, 0.0):
        ekf = Ekf(EkfParams(EKF2_GPS_DELAY=delay), HOME)
        rec = replay(truth, Sensors(cfg, HOME, seed=1), ekf, every=40)
        k = np.searchsorted(truth[:, S_TIME], rec["t"] - 1e-9)
        cruise = rec["t"] > 20.0
        errs[delay] = np.abs(rec["out"][cruise, 7] - truth[k[cruise], S_POS]).mean()
    assert errs[110.0] < 0.05, errs
    assert errs[0.0] > 0.2, errs
