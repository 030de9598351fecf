"""Cost of sensing and estimation: `vfc fly` real-time factors per sensor profile, and the EKF's cost per update.

Prints a table, then one JSON line with the same figures.

    python benchmarks/estimator_bench.py [--repeats N]

- real-time factor of the L mission (missions/l-flight.plan) with `--sensors ideal` and
  `--sensors default`, 1 kHz physics, median of N runs (issue 8 targets: >= 300x and >= 200x);
- the sensors + EKF alone over a recorded L flight (no control loops): microseconds of wall
  time per IMU sample (sensor sampling, prediction, the fusions due, the output predictor),
  and per IMU sample of the filter alone.
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from tests.conftest import fly_args  # noqa: E402
from tests.test_estimator_ekf import HOME, fly_truth  # noqa: E402

from sim.sensors import Sensors, profile  # noqa: E402
from vfc.estimator import EkfParams  # noqa: E402
from vfc.estimator.ekf import Ekf  # noqa: E402
from vfc.estimator.replay import feed  # noqa: E402
from vfc.fly import fly  # noqa: E402


def rtf(name: str, repeats: int) -> tuple[float, float]:
    out = []
    for _ in range(repeats):
        report, _ = fly(fly_args("l-flight.plan", sensors=name))
        out.append((report["realtime_factor"], report["sim_time_s"]))
    return statistics.median(r for r, _ in out), statistics.median(s for _, s in out)


def estimator_cost(truth, repeats: int) -> tuple[float, float, int]:
    """(us per IMU sample for sensors + EKF, us per IMU sample for the EKF alone, samples)."""
    both, alone = [], []
    for seed in range(repeats):
        sensors = Sensors(profile("default"), HOME, seed=seed)
        ekf = Ekf(EkfParams(), HOME)
        t0 = time.perf_counter()
        for k in range(1, len(truth)):
            feed(ekf, sensors, truth[k - 1], truth[k])
        both.append((time.perf_counter() - t0) / (len(truth) - 1))
        # the filter alone: replay the same samples into a fresh filter
        sensors = Sensors(profile("default"), HOME, seed=seed)
        samples = []
        for k in range(1, len(truth)):
            samples.append((sensors.imu(truth[k - 1], truth[k]), sensors.poll(truth[k]), float(truth[k, 24])))
        ekf = Ekf(EkfParams(), HOME)
        t0 = time.perf_counter()
        for imu, got, now in samples:
            if got.baro is not None:
                ekf.baro(got.baro)
            if got.mag is not None:
                ekf.mag(got.mag)
            for fix in got.gnss or ():
                ekf.gnss(fix, now)
            ekf.imu(imu)
        alone.append((time.perf_counter() - t0) / len(samples))
    return statistics.median(both) * 1e6, statistics.median(alone) * 1e6, len(truth) - 1


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--repeats", type=int, default=3)
    args = ap.parse_args()
    fly(fly_args("l-flight.plan", sensors="default", timeout=15.0))  # warm-up: numba cache, imports
    ideal, sim_ideal = rtf("ideal", args.repeats)
    default, sim_default = rtf("default", args.repeats)
    truth = fly_truth("l-flight.plan")
    us_both, us_ekf, n = estimator_cost(truth, args.repeats)
    print(f"vfc fly, L mission, 1 kHz physics, median of {args.repeats} runs; estimator over {n} IMU samples")
    print(f"{'figure':46s} {'value':>10s} {'target':>10s}")
    print(f"{'real-time factor, --sensors ideal':46s} {ideal:9.0f}x {'>= 300x':>10s}")
    print(f"{'real-time factor, --sensors default':46s} {default:9.0f}x {'>= 200x':>10s}")
    print(f"{'sensors + EKF per IMU sample (400 Hz)':46s} {us_both:8.1f}us {'':>10s}")
    print(f"{'EKF alone per IMU sample':46s} {us_ekf:8.1f}us {'':>10s}")
    print(f"{'EKF share of one sim second':46s} {us_ekf * 400 / 1e3:8.2f}ms {'':>10s}")
    print(json.dumps({"benchmark": "estimator", "mission": "l-flight.plan", "repeats": args.repeats,
                      "realtime_factor_ideal": ideal, "realtime_factor_default": default,
                      "sim_time_s_ideal": sim_ideal, "sim_time_s_default": sim_default,
                      "sensors_and_ekf_us_per_imu_sample": us_both, "ekf_us_per_imu_sample": us_ekf,
                      "imu_samples": n, "targets": {"realtime_factor_ideal": 300, "realtime_factor_default": 200}}))


if __name__ == "__main__":
    main()
