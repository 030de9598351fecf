"""The payload missions on sensors (issue 8, acceptance 5): the slung vehicle starts on the ground with its load
lying beside it, and the take-off snatches the load when the cable goes taut. The snatch stops the climb within
one IMU sample, far beyond the accelerometer's +-16 g: the sample clips and the inertial velocity keeps most of
the climb. The EKF must treat the clip as EKF2 does and re-converge to GNSS and the range finder at once, and the
flight must lift the load, fly the mission, land and disarm. 20 seeds: `python studies/sensing_payload.py`."""

import sys
from pathlib import Path

import numpy as np
import pytest

from conftest import fly_args, verdicts
from vfc.fly import fly

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))
from studies.sensing_payload import REQUIRED, snatch_figures  # noqa: E402  (the study's figures, one definition)


def _ground_start(mission: str, sensors: str, seed: int):
    return fly(fly_args(mission, vehicle="slung", sensors=sensors, seed=seed, timeout=300.0))


def test_the_snatch_clips_the_accelerometer_and_the_estimate_reconverges_within_half_a_second():
    report, flight = _ground_start("payload-setpoint.plan", "rtk", 0)
    st = flight.sensing.ekf.status
    d = flight.trace.as_dict()
    t, fig = d["t"], snatch_figures(flight)
    t0 = fig["taut_t"]
    assert st.clipped >= 1 and 7.5 < t0 < 9.0  # the cable went taut in the climb, and the accelerometer clipped
    err_vz = np.abs(d["est_vz"] - d["vz"])
    err_z = np.abs(d["est_z"] - d["z"])
    before = (t > t0 - 1.0) & (t < t0 - 0.05)
    right_after = (t > t0) & (t < t0 + 0.15)
    settled = (t >= t0 + 0.5) & (t <= t0 + 5.0)
    print(f"snatch at {t0:.2f} s: |vz error| {err_vz[before].max():.3f} m/s before, {err_vz[right_after].max():.3f} "
          f"m/s just after, {err_vz[settled].max():.3f} m/s and |z error| {err_z[settled].max():.3f} m from 0.5 s "
          f"to 5 s after; resets {st.resets}")
    assert err_vz[before].max() < 0.05
    assert err_vz[right_after].max() > 0.4  # the clipped sample really lost most of the 1.2 m/s step
    assert err_vz[settled].max() < 0.25 and err_z[settled].max() < 0.06  # rtk: back on GNSS and the range finder
    # the take-off lifts the load off the ground (issue 12) and the mission is flown to the end
    assert d["load_z"][t > t0 + 3.0].min() < -0.5
    v = verdicts(report)
    assert all(v[name]["pass"] for name in REQUIRED)
    assert v["set-point: final position error"]["value"] <= 0.10


@pytest.mark.parametrize("seed", [2, 3])
@pytest.mark.parametrize("mission", ["payload-setpoint.plan", "payload-ellipse.plan"])
def test_payload_missions_on_default_sensors_complete_land_and_disarm_with_no_crash(mission, seed):
    report, flight = _ground_start(mission, "default", seed)
    v = verdicts(report)
    fig = snatch_figures(flight)
    print(f"{mission} default seed {seed}: {fig}")
    assert all(v[name]["pass"] for name in REQUIRED), [(n, v[n]["value"]) for n in REQUIRED]
    assert flight.sensing.ekf.status.clipped >= 1  # the same snatch, on consumer sensors
    assert fig["dz_max"] < 0.2 and fig["dvz_max"] < 0.35  # 1-5 s after it: the estimate is back
