"""Microseconds per RK4 physics step of the plant, and the real-time factor at 1 kHz.

Prints a table, then one JSON line with the same figures. Medians of repeated
runs measured in this one process; the interpreted (NUMBA_DISABLE_JIT=1) row
runs the very same kernel without compilation, in a subprocess, to show why the
plant is compiled.

    python benchmarks/plant_step.py [--repeats N]
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import time

import numpy as np

from sim import Environment, Plant, load_vehicle

DT = 1e-3


def _plants():
    f450 = Plant(load_vehicle("f450"), Environment(ground=True))
    slung = Plant(load_vehicle("slung").with_load(0.5), Environment(ground=True))
    return {"rotors+battery": f450, "rotors+battery+load": slung}


def _start(plant):
    return plant.initial_state(position=(0, 0, -10), rotor_speed=None, load_angles_rad=(0.2, 0.3))


def per_step_loop(plant, steps: int, repeats: int) -> float:
    """Steps run inside one compiled call (how the autopilot advances physics between control ticks)."""
    x = _start(plant)
    u = np.full(4, plant.vehicle.hover_speed)
    plant.run(x, u, DT, 10)
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        plant.run(x, u, DT, steps)
        times.append((time.perf_counter() - t0) / steps * 1e6)
    return statistics.median(times)


def per_step_call(plant, steps: int, repeats: int) -> float:
    """One Python call per step (the plain API)."""
    x0 = _start(plant)
    u = np.full(4, plant.vehicle.hover_speed)
    plant.step(x0, u, DT)
    times = []
    for _ in range(repeats):
        x = x0
        t0 = time.perf_counter()
        for _ in range(steps):
            x = plant.step(x, u, DT)
        times.append((time.perf_counter() - t0) / steps * 1e6)
    return statistics.median(times)


def interpreted(steps: int = 300) -> float:
    """The same kernel with numba disabled, in a subprocess."""
    code = ("import time, numpy as np; from sim import Plant, Environment, load_vehicle; "
            "p = Plant(load_vehicle('f450'), Environment()); "
            "x = p.initial_state(position=(0,0,-10), rotor_speed=400.0); u = np.full(4, 400.0); "
            f"t = time.perf_counter(); p.run(x, u, 1e-3, {steps}); "
            f"print((time.perf_counter() - t) / {steps} * 1e6)")
    env = dict(os.environ, NUMBA_DISABLE_JIT="1")
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, check=True)
    return float(out.stdout.strip().splitlines()[-1])


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--repeats", type=int, default=7)
    ap.add_argument("--steps", type=int, default=20000)
    args = ap.parse_args()
    rows = {}
    for name, plant in _plants().items():
        loop = per_step_loop(plant, args.steps, args.repeats)
        call = per_step_call(plant, args.steps // 4, args.repeats)
        rows[name] = {"us_per_step_compiled_loop": loop, "us_per_step_python_call": call,
                      "realtime_factor_1khz_loop": 1e3 / loop, "realtime_factor_1khz_call": 1e3 / call}
    interp = interpreted()
    print(f"plant RK4 step, dt = 1 ms, median of {args.repeats} runs")
    print(f"{'configuration':24s} {'us/step (loop)':>15s} {'RTF@1kHz':>10s} {'us/step (call)':>15s} {'RTF@1kHz':>10s}")
    for name, r in rows.items():
        print(f"{name:24s} {r['us_per_step_compiled_loop']:15.2f} {r['realtime_factor_1khz_loop']:10.0f} "
              f"{r['us_per_step_python_call']:15.2f} {r['realtime_factor_1khz_call']:10.0f}")
    print(f"{'interpreted (no numba)':24s} {interp:15.1f} {1e3 / interp:10.1f}")
    print("target: <= 5 us per step (>= 200x real time for the plant alone)")
    print(json.dumps({"benchmark": "plant_step", "dt_s": DT, "configurations": rows,
                      "us_per_step_interpreted": interp, "target_us_per_step": 5.0}))


if __name__ == "__main__":
    main()
