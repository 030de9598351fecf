"""Real-time factor of `vfc fly` (plant + every control loop, no network), the cost of each compiled
loop, the compile time from a clean cache, and loop jitter when paced.

Prints a table, then one JSON line with the same figures.

    python benchmarks/fly_rtf.py [--repeats N] [--paced-seconds S] [--no-compile]

- lockstep: the L mission (missions/l-flight.plan, ~133 s simulated, 1 kHz physics) flown as fast
  as the machine allows, median of N runs, for each `--sensors` mode `vfc fly` offers ("ideal"
  where it has no such option); targets >= 300x with ideal sensing, >= 200x with the default sensors.
- estimator cost per update: the sensors and the EKF per IMU sample (400 Hz), as flown in the L
  mission: (wall time per simulated second with --sensors default - the same with ideal) / IMU rate,
  from the medians above (sensor sampling, prediction, fusions, the Python ticks they need).
- compiled loops: the cost of one call from Python of each compiled law and task (median of 7
  timings), and inside the compiled stretch that flies the attitude and rate loops with the plant
  between Python ticks: milliseconds per simulated second, plant and loops, and the plant alone.
- compile: a hover flown in a fresh process with an empty numba cache (NUMBA_CACHE_DIR), then again
  with that cache: the difference is the first-run compile time of a clean clone.
- paced at 1x: the first S seconds of the hover mission paced to the wall clock; the lateness of
  every Python tick against its wall-clock deadline (mean, p99, max) and the overruns (ticks later
  than 2.5 ms); target p99 < 1 ms.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import statistics
import subprocess
import sys
import tempfile
import time
import timeit
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "tests"))

from conftest import fly_args  # noqa: E402  (the same argument set the tests use)

from sim import load_vehicle  # noqa: E402
from sim.core import rk4_run  # noqa: E402
from sim.layout import MODE_MOTOR  # noqa: E402
from vfc.autopilot import LoopRates  # noqa: E402
from vfc.cli import build_parser  # noqa: E402
from vfc.control.attitude import rate_setpoint  # noqa: E402
from vfc.control.inner import attitude_step, rate_step, run_between  # noqa: E402
from vfc.control.mixer import mix_saturation  # noqa: E402
from vfc.control.rate import NO_RATE, torque_command  # noqa: E402
from vfc.flight import Flight  # noqa: E402
from vfc.fly import fly  # noqa: E402
from vfc.params import ParamRegistry  # noqa: E402

TARGETS = {"ideal": 300.0, "default": 200.0}
IMU_HZ = LoopRates().rate  # the IMU samples at the rate loop's rate
FIRST_FLIGHT = ("import sys, time; sys.path.insert(0, 'tests'); from conftest import fly_args; "
                "from vfc.fly import fly; t = time.perf_counter(); fly(fly_args('hover.plan', timeout=2.0)); "
                "print(time.perf_counter() - t)")


def sensing_modes() -> list[str]:
    """The --sensors choices of `vfc fly`, ideal first; just ["ideal"] where there is no such option."""
    sub = next(a for a in build_parser()._actions if isinstance(a, argparse._SubParsersAction))
    opt = next((a for a in sub.choices["fly"]._actions if "--sensors" in a.option_strings), None)
    if opt is None:
        return ["ideal"]
    choices = list(opt.choices or ["ideal", "default"])
    return sorted(choices, key=lambda m: (m != "ideal", m != "default", m))


def lockstep(mode: str, repeats: int, has_option: bool) -> dict:
    kw = {"sensors": mode} if has_option else {}
    fly(fly_args("l-flight.plan", timeout=5.0, **kw))  # warm-up: numba cache load, imports
    rtfs, sims, walls, fails = [], [], [], []
    for _ in range(repeats):
        report, _ = fly(fly_args("l-flight.plan", **kw))
        failed = [v["name"] for v in report["verdicts"] if not v["pass"]]
        # perfect sensing must fly the mission as the README says; on sensors a failed verdict is the
        # estimator's tuning, not this benchmark's business: it is counted beside the speed
        assert mode != "ideal" or not failed, failed
        fails.append(len(failed))
        rtfs.append(report["realtime_factor"])
        sims.append(report["sim_time_s"])
        walls.append(report["wall_time_s"])
    return {"realtime_factor_median": statistics.median(rtfs), "realtime_factors": rtfs,
            "sim_time_s": statistics.median(sims), "wall_time_s_median": statistics.median(walls),
            "failed_verdicts": max(fails)}


def per_call_us(fn, number: int = 20000) -> float:
    return 1e6 * statistics.median(timeit.repeat(fn, number=number, repeat=7)) / number


def loop_costs() -> dict:
    """Per-call cost of each compiled loop, on the state of a hover 5 m up."""
    f = Flight(load_vehicle("f450"), ParamRegistry())
    f.start_airborne(5.0)
    f.run(t_max=1.0)
    ap, e, g = f.ap, f.est(), f.ap.loop_gains
    s = ap.loop.copy()
    w_top = ap.kv * e.voltage * 0.98 if ap.kv > 0 else math.inf
    costs = {
        "rate_setpoint (attitude law)": per_call_us(lambda: rate_setpoint(e.q, ap.q_sp, 0.0, ap.att_gains, (0.0, 0.0))),
        "torque_command (rate law)": per_call_us(
            lambda: torque_command(ap.rate_sp, e.rates, NO_RATE, (0.0, 0.0, 0.0), ap.rate_gains, 0.0025, True, (0, 0, 0))),
        "mix_saturation (mixer)": per_call_us(lambda: mix_saturation(ap.thrust, ap.torque, ap.mixer, w_top)),
        "attitude_step (250 Hz task)": per_call_us(lambda: attitude_step(s, e.q, False, g)),
        "rate_step (400 Hz task: rate + mixer)": per_call_us(
            lambda: rate_step(s, e.rates, e.t, e.voltage, 0.0025, True, False, False, g)),
    }
    # one simulated second in the compiled stretch (plant + 250 attitude + 400 rate ticks), and the
    # plant alone over the same second in one RK4 batch; the difference per inner tick is the loops' cost
    # there (with the batch boundaries they bring)
    x0, buf, prm, n = f.x.copy(), np.empty_like(f.x), f.plant.params, int(round(f.scheduler.physics_hz))
    sch = f.scheduler
    u = np.array(ap.motor)

    def stretch():
        x = x0.copy()
        counts = np.zeros((2, 2), dtype=np.int64)
        run_between(x, buf, prm, f.dt, 0, n, sch.physics_hz, counts[0], 250.0, counts[1], 400.0, s, True, False,
                    False, g)

    costs["compiled stretch: plant + loops, per simulated s"] = per_call_us(stretch, number=20)
    costs["plant alone (one RK4 batch), per simulated s"] = per_call_us(
        lambda: rk4_run(x0, u, MODE_MOTOR, prm, f.dt, n, buf), number=20)
    costs["attitude/rate tick inside the stretch"] = (
        (costs["compiled stretch: plant + loops, per simulated s"] - costs["plant alone (one RK4 batch), per simulated s"])
        / (250 + 400))
    return costs


def compile_seconds() -> dict:
    """A hover in a fresh process with an empty numba cache, then with that cache filled."""
    with tempfile.TemporaryDirectory() as cache:
        env = {**os.environ, "NUMBA_CACHE_DIR": cache}
        runs = []
        for _ in range(2):
            t = time.perf_counter()
            out = subprocess.run([sys.executable, "-c", FIRST_FLIGHT], cwd=ROOT, env=env, capture_output=True,
                                 text=True, check=True)
            runs.append((time.perf_counter() - t, float(out.stdout.split()[-1])))
    return {"process_clean_s": runs[0][0], "process_cached_s": runs[1][0], "compile_s": runs[0][0] - runs[1][0]}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--paced-seconds", type=float, default=10.0)
    ap.add_argument("--no-compile", action="store_true", help="skip the clean-cache compile timing")
    args = ap.parse_args()
    modes = sensing_modes()
    has_option = len(modes) > 1
    flights = {m: lockstep(m, args.repeats, has_option) for m in modes}
    costs = loop_costs()
    comp = None if args.no_compile else compile_seconds()
    paced, _ = fly(fly_args("hover.plan", speed=1.0, timeout=args.paced_seconds))
    timing = paced["loop_timing"]
    sim = flights["ideal"]["sim_time_s"]
    est_us = None
    if "default" in flights:  # the marginal cost of sensing and estimation per IMU sample
        per_s = {m: flights[m]["wall_time_s_median"] / flights[m]["sim_time_s"] for m in ("ideal", "default")}
        est_us = 1e6 * (per_s["default"] - per_s["ideal"]) / IMU_HZ
    print(f"vfc fly, L mission ({sim:.1f} s simulated, 1 kHz physics), median of {args.repeats} runs")
    print(f"{'figure':60s} {'value':>10s} {'target':>10s}")
    for m, r in flights.items():
        target = f">= {TARGETS[m]:.0f}x" if m in TARGETS else ""
        print(f"{'real-time factor, lockstep, --sensors ' + m:60s} {r['realtime_factor_median']:9.0f}x {target:>10s}")
        print(f"{'wall time per mission, --sensors ' + m:60s} {r['wall_time_s_median']:9.3f}s {'':>10s}")
    if est_us is not None:
        print(f"{'estimator (sensors + EKF) per IMU update, in flight':60s} {est_us:8.2f}us {'':>10s}")
    for name, us in costs.items():
        if "per simulated s" in name:
            print(f"{name:60s} {us / 1e3:8.2f}ms {'':>10s}")
        else:
            label = name if "stretch" in name else "from Python, one call: " + name
            print(f"{label:60s} {us:8.2f}us {'':>10s}")
    if comp:
        print(f"{'clean clone, first run: numba compile (all of it)':60s} {comp['compile_s']:9.1f}s {'':>10s}")
    print(f"{'paced 1x: tick lateness mean':60s} {timing['mean_ms']:8.3f}ms {'':>10s}")
    print(f"{'paced 1x: tick lateness p99':60s} {timing['p99_ms']:8.3f}ms {'< 1 ms':>10s}")
    print(f"{'paced 1x: tick lateness max':60s} {timing['max_ms']:8.3f}ms {'':>10s}")
    print(f"{'paced 1x: overruns (> 2.5 ms late)':60s} {timing['overruns']:10d} {'':>10s}")
    print(f"{'paced 1x: ticks measured':60s} {timing['ticks']:10d} {'':>10s}")
    print(json.dumps({"benchmark": "fly_rtf", "mission": "l-flight.plan", "repeats": args.repeats,
                      "realtime_factor_median": flights["ideal"]["realtime_factor_median"],
                      "sensors": flights, "estimator_us_per_update": est_us, "loop_cost_us": costs, "compile": comp,
                      "sim_time_s": sim, "wall_time_s_median": flights["ideal"]["wall_time_s_median"],
                      "paced_seconds": args.paced_seconds, "paced_lateness_mean_ms": timing["mean_ms"],
                      "paced_lateness_p99_ms": timing["p99_ms"], "paced_lateness_max_ms": timing["max_ms"],
                      "paced_overruns": timing["overruns"], "paced_ticks": timing["ticks"],
                      "targets": {"realtime_factor": {m: TARGETS.get(m) for m in modes}, "p99_ms": 1.0}}))


if __name__ == "__main__":
    main()
