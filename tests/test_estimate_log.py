"""Issue 8, "logs and plots": on sensors the vehicle's MCAP log and `vfc fly --trace` hold the raw sensor
samples, the estimate with its 1-sigma and the innovations beside the ground truth, and `ground log plot`
draws the estimate against the truth with its band and the innovations with theirs.

One hover of seed 001 on `default` sensors (in process, with --log and --trace), one on `rtk` (the range
finder's channel), one on `ideal` (nothing of the kind is written). Judged with numbers: the logged error
against the logged 1-sigma (a band that holds about 68 % of the time), each innovation's test ratio against
its own innovation, variance and PX4's gate, each sensor's reading against the true state it was taken from.
"""

from __future__ import annotations

import csv
import math

import numpy as np
import pytest
from mcap.reader import make_reader

from conftest import fly_args
from logs import topics
from logs.plots import attitude_error, plot_data, write_plots
from logs.reader import LogReader
from vfc.estimator.record import INNOVATION_KINDS, SENSING_COLUMNS
from vfc.fly import fly

GATES = {"gps_vel": "EKF2_GPS_V_GATE", "gps_pos": "EKF2_GPS_P_GATE", "baro": "EKF2_BARO_GATE",
         "heading": "EKF2_HDG_GATE", "range": "EKF2_RNG_GATE"}


@pytest.fixture(scope="module")
def hover(tmp_path_factory):
    d = tmp_path_factory.mktemp("estlog")
    report, flight = fly(fly_args("hover.plan", sensors="default", log=d / "h.mcap", trace=d / "h.csv"))
    assert not flight.crashed and flight.ap.commander.landed
    with LogReader(d / "h.mcap") as r:
        data = plot_data(r)
        got = r.json_topics([topics.ESTIMATE, topics.TRUE_STATE, topics.INNOVATIONS]
                            + [topics.sensor_topic(s) for s in topics.SENSORS if topics.sensor_topic(s) in r.topics])
        t0 = r.start_ns
    return {"dir": d, "flight": flight, "data": data, "got": got, "t0": t0, "report": report}


def _series(msgs, key):
    return np.array([np.nan if m[key] is None else m[key] for _, m in msgs], dtype=float)


def _hovering(t, z):
    """The hover's steady part: 10 s after reaching 0.95 m until 2 s before it leaves 0.95 m."""
    up = np.nonzero(-z > 0.95)[0]
    return (t > t[up[0]] + 10.0) & (t < t[up[-1]] - 2.0)


def test_the_estimate_and_its_sigma_sit_beside_the_truth_and_the_band_is_honest(hover):
    est, truth = hover["got"][topics.ESTIMATE], hover["got"][topics.TRUE_STATE]
    assert [t for t, _ in est] == [t for t, _ in truth]  # the same instants, 50 Hz
    assert len(est) > 50 * 100
    t = (np.array([t for t, _ in est]) - hover["t0"]) * 1e-9
    z = _series(truth, "z")
    sel = _hovering(t, z)
    for k in ("x", "y", "z", "vx", "vy", "vz"):
        err = _series(est, k)[sel] - _series(truth, k)[sel]
        sd = _series(est, "sd_" + k)[sel]
        inside = float(np.mean(np.abs(err) <= sd))
        rms, sd_rms = float(np.sqrt(np.mean(err ** 2))), float(np.sqrt(np.mean(sd ** 2)))
        assert rms > 1e-3, k  # an estimate, not the truth
        # (one seed: the receiver's slow wander makes the horizontal ratio vary from seed to seed)
        low, high = (0.2, 2.5) if k in ("x", "y") else (0.4, 2.0)
        assert low <= rms / sd_rms <= high, (k, rms, sd_rms)
        lo, hi = (0.2, 1.0) if k in ("x", "y") else (0.3, 0.99)
        assert lo <= inside <= hi, (k, inside)
    d = hover["data"]["estimate_error"]
    att = np.stack([d[f"err_att_{a}_deg"] for a in "ned"], axis=1)[sel]
    sd_att = np.stack([d[f"sd_att_{a}_deg"] for a in "ned"], axis=1)[sel]
    assert 0.05 < float(np.sqrt(np.mean(att ** 2))) < 0.5  # deg: issue 8's 0.3 deg RMS is per mission
    assert 0.4 <= float(np.sqrt(np.mean(att ** 2)) / np.sqrt(np.mean(sd_att ** 2))) <= 2.0
    # the flags and accuracies are ESTIMATOR_STATUS's: attitude, velocity and positions valid, GNSS fused
    flags = _series(est, "flags")[sel].astype(int)
    assert np.all(flags & 0x31F == 0x31F)
    assert np.allclose(_series(est, "pos_vert_accuracy"), _series(est, "sd_z"), equal_nan=True)


def test_each_innovation_carries_its_sigma_and_the_test_ratio_against_px4s_gate(hover):
    params = hover["flight"].params
    inn = hover["got"][topics.INNOVATIONS]
    kinds = {m["kind"] for _, m in inn}
    assert kinds == {"gps_vel0", "gps_vel1", "gps_vel2", "gps_pos0", "gps_pos1", "gps_pos2", "baro", "heading"}
    for _, m in inn:
        gate = params.get(GATES[m["kind"].rstrip("012")])
        assert m["test_ratio"] == pytest.approx(m["innovation"] ** 2 / (gate * m["sd"]) ** 2, rel=1e-9, abs=1e-15)
    # one fusion per fix and component, at the horizon time the filter gives the fix: its arrival (at an IMU
    # tick) less EKF2_GPS_DELAY, the fix's true time of validity to within a few milliseconds
    fixes = np.array([t for t, _ in hover["got"][topics.sensor_topic("gnss")]])
    for k in ("gps_pos0", "gps_vel2"):
        times = np.array([t for t, m in inn if m["kind"] == k])
        assert len(times) >= 0.95 * len(fixes), k
        gap = np.abs(times[:, None] - fixes[None, :]).min(axis=1) * 1e-9
        assert gap.max() <= 0.01, k
    # normalised innovations squared average about 1 once the filter has converged (consistent tuning)
    t_end = max(t for t, _ in inn)
    for k in ("gps_pos0", "gps_vel1", "baro", "heading"):
        nis = [(m["innovation"] / m["sd"]) ** 2 for t, m in inn if m["kind"] == k and t > hover["t0"] + 20e9
               and t < t_end - 10e9]
        assert 0.3 < float(np.mean(nis)) < 3.0, (k, np.mean(nis))


def test_raw_samples_are_the_sensors_readings_of_the_true_state(hover):
    got, flight = hover["got"], hover["flight"]
    truth = {t: m for t, m in got[topics.TRUE_STATE]}
    imu = got[topics.sensor_topic("imu")]
    assert len(imu) > 50 * 100
    # on the ground before take-off, level: the accelerometer reads -g along body z (specific force)
    lift = min(t for t, m in got[topics.TRUE_STATE] if m["z"] < -1e-3)
    still = [m for t, m in imu if t < lift - 0.05e9]
    assert len(still) >= 5
    acc = np.array([m["accel"] for m in still])
    assert acc[:, 2].mean() == pytest.approx(-9.80665, abs=0.1)
    assert np.abs(acc[:, :2].mean(axis=0)).max() < 0.2
    # the barometer's ISA altitude follows the true height (home's altitude plus -z), within metres of drift
    home_alt = flight.home[2]
    baro = [(t, m) for t, m in got[topics.sensor_topic("baro")] if t in truth]
    dh = np.array([m["altitude_m"] - home_alt + truth[t]["z"] for t, m in baro])
    assert np.std(dh) < 0.3 and abs(np.mean(dh)) < 5.0
    # GNSS: each fix at its time of validity against the true position then, inside its own eph x 3
    tt = np.array(sorted(truth))
    tn = np.array([truth[t]["x"] for t in tt])
    gnss = got[topics.sensor_topic("gnss")]
    err = np.array([m["north"] - np.interp(t, tt, tn) for t, m in gnss if tt[0] <= t <= tt[-1]])
    eph = np.median([m["eph"] for _, m in gnss])
    assert 0.02 < float(np.sqrt(np.mean(err ** 2))) < 3 * eph
    assert {m["fix_type"] for _, m in gnss} >= {3}
    # the compass: the Earth field at home (|B| from the World Magnetic Model) whatever the attitude
    b = np.array([m["field_gauss"] for _, m in got[topics.sensor_topic("mag")]])
    field = np.linalg.norm(flight.sensing.sensors.earth_field)
    assert np.median(np.linalg.norm(b, axis=1)) == pytest.approx(field, rel=0.15)  # (plus hard iron)
    assert topics.sensor_topic("range") not in got  # `default` has no range finder


def test_ground_log_plot_draws_estimate_vs_truth_with_the_band_and_the_innovations(hover, tmp_path):
    data = hover["data"]
    d, e = data["estimate"], data["estimate_error"]
    assert np.array_equal(e["err_z"], d["est_z"] - d["true_z"], equal_nan=True)
    est = hover["got"][topics.ESTIMATE]
    assert np.array_equal(d["sd_x"], _series(est, "sd_x"), equal_nan=True)
    kinds = data["innovations"]["kinds"]
    inn = [m for _, m in hover["got"][topics.INNOVATIONS] if m["kind"] == "baro"]
    assert np.array_equal(kinds["baro"]["innovation"], [m["innovation"] for m in inn])
    files = {p.name for p in write_plots(hover["dir"] / "h.mcap", tmp_path)}
    assert {"estimate_vs_truth.png", "estimate_error.png", "innovations.png", "altitude.png"} <= files
    assert all((tmp_path / f).stat().st_size > 20_000 for f in files)


def test_attitude_error_is_the_rotation_vector_of_the_estimate_from_the_truth():
    # a small rotation about north of a vehicle yawed 90 deg: roll changes by nothing, pitch by -0.01
    err = attitude_error((np.array([0.0]), np.array([-0.01]), np.array([math.pi / 2])),
                         (np.array([0.0]), np.array([0.0]), np.array([math.pi / 2])))
    assert err[0] == pytest.approx([0.01, 0.0, 0.0], abs=1e-6)
    err = attitude_error((np.array([0.2]), np.array([0.1]), np.array([0.3 + 0.02])),
                         (np.array([0.2]), np.array([0.1]), np.array([0.3])))
    assert err[0] == pytest.approx([0.0, 0.0, 0.02], abs=1e-9)


def test_the_trace_gains_the_samples_and_the_innovations(hover):
    with open(hover["dir"] / "h.csv") as fh:
        rows = list(csv.DictReader(fh))
    assert set(SENSING_COLUMNS) <= set(rows[0])
    col = {k: np.array([float(r[k]) for r in rows]) for k in SENSING_COLUMNS + ("t", "z", "est_z")}
    air = -col["z"] > 0.95
    # every row holds the newest samples; innovations only in the rows after a fusion of their kind
    assert not np.isnan(col["imu_az"][air]).any()
    assert abs(np.nanmean(col["imu_az"][air]) + 9.80665) < 0.3  # hover: thrust carries the weight
    gps = ~np.isnan(col["innov_gps_pos0"])
    hz = gps.sum() / (col["t"][-1] - col["t"][0])
    assert 4.0 < hz < 11.0  # the receiver's 5-10 Hz
    assert np.nanmean(~np.isnan(col["innov_baro"][air])) > 0.9
    for kind in INNOVATION_KINDS:
        i, sd, ratio = (col[f"{p}_{kind}"] for p in ("innov", "innov_sd", "ratio"))
        assert np.array_equal(np.isnan(i), np.isnan(sd)) and np.array_equal(np.isnan(i), np.isnan(ratio))
    ok = ~np.isnan(col["gnss_n"])
    assert np.sqrt(np.nanmean((col["gnss_d"][ok & air] - col["z"][ok & air]) ** 2)) < 10.0
    assert np.all(np.isnan(col["rng_dist"]))


def test_rtk_logs_the_range_finder_against_the_true_height(tmp_path):
    report, flight = fly(fly_args("hover.plan", sensors="rtk", log=tmp_path / "r.mcap", trace=tmp_path / "r.csv"))
    with LogReader(tmp_path / "r.mcap") as r:
        got = r.json_topics([topics.TRUE_STATE, topics.sensor_topic("range"), topics.INNOVATIONS])
    truth = got[topics.TRUE_STATE]
    tt = np.array([t for t, _ in truth])
    z = np.array([m["z"] for _, m in truth])
    rng = [(t, m["distance_m"]) for t, m in got[topics.sensor_topic("range")] if tt[0] <= t <= tt[-1]]
    h = np.array([-np.interp(t, tt, z) for t, _ in rng])
    d = np.array([v for _, v in rng])
    air = h > 0.5
    # the range finder reads the height along the body axis (level: the height) plus its mounting offset
    res = d[air] - h[air]
    assert np.std(res) < 0.03 and abs(np.median(res) - flight.params.get("EKF2_MIN_RNG")) < 0.03
    assert any(m["kind"] == "range" for _, m in got[topics.INNOVATIONS])


def test_ideal_sensing_writes_no_estimate_and_the_trace_keeps_its_columns(tmp_path):
    report, flight = fly(fly_args("hover.plan", log=tmp_path / "i.mcap", trace=tmp_path / "i.csv"))
    with LogReader(tmp_path / "i.mcap") as r:
        assert not any(t.startswith(("/vfc/estimate", "/vfc/innovations", "/vfc/sensors/")) for t in r.topics)
        assert "estimate" not in plot_data(r)
    with open(tmp_path / "i.csv") as fh:
        header = fh.readline().strip().split(",")
    assert header == list(flight.trace.columns) and not set(SENSING_COLUMNS) & set(header)


def test_same_seed_same_log_bytes_other_seed_other_noise(tmp_path):
    """Acceptance 9 for the log: `vfc fly --log` is on the simulated clock (log and publish times from
    2026-01-01, the magnetic model's epoch), so the same flight and seed write the same bytes."""
    paths = [tmp_path / f"{i}.mcap" for i in range(3)]
    for p, seed in zip(paths, (7, 7, 8)):
        fly(fly_args("hover.plan", sensors="default", seed=seed, log=p))
    assert paths[0].read_bytes() == paths[1].read_bytes()
    assert paths[0].read_bytes() != paths[2].read_bytes()
    with LogReader(paths[0]) as a, LogReader(paths[2]) as b:
        ia, ib = (r.json_messages(topics.sensor_topic("imu")) for r in (a, b))
        start = a.start_ns
    with open(paths[0], "rb") as fh:
        pubs = {m.publish_time - m.log_time for _, _, m in make_reader(fh).iter_messages(topics=[topics.TRUE_STATE])}
    assert [t for t, _ in ia[:1000]] == [t for t, _ in ib[:1000]]  # the same instants...
    assert ia[100][1]["accel"] != ib[100][1]["accel"]  # ...other noise
    assert start >= 1767225600 * 10 ** 9 and pubs == {0}
