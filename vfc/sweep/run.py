"""One run of a study, in whatever process the engine puts it: its inputs in, its table row out.

A run that raises is a result (status "error" with the exception in one line), not a fault
of the study: only a dying process escapes this module. Nothing here prints; the fly
progress bar is kept off even when a worker's stderr is a terminal.
"""

from __future__ import annotations

import argparse
import contextlib
import functools
import gc
import io
import math
import re
import time
from dataclasses import dataclass

import numpy as np


LOAD_AIRBORNE_M = 0.05  # the load counts as in the air this far above the ground (z is down)


@dataclass(frozen=True)
class Task:
    index: int
    key: str
    kind: str  # "fly" or "openloop"
    args: argparse.Namespace


def slug(name: str) -> str:
    """A verdict as a column name ('set-point: final position error' -> set_point_final_position_error)."""
    return re.sub(r"[^0-9a-z]+", "_", name.lower()).strip("_")


class _NotATerminal(io.StringIO):
    def isatty(self) -> bool:
        return False


def fly_row(args: argparse.Namespace) -> dict:
    """Fly one mission with `vfc fly`'s in-process function; the report as flat columns."""
    from ground.verdicts import all_passed
    from vfc.fly import fly

    with contextlib.redirect_stderr(_NotATerminal()):
        report, flight = fly(args)
    if "interrupted_at_s" in report:  # fly() stops at a SIGINT and reports the part flown: not this run's result
        raise KeyboardInterrupt
    verdicts = report["verdicts"]  # the judged ones: not-applicable verdicts are listed apart
    failed = [v["name"] for v in verdicts if not v["pass"]]
    row = {"all_pass": all_passed(report), "n_verdicts": len(verdicts), "n_failed": len(failed),
           "failed": "; ".join(failed), "sim_time_s": report["sim_time_s"],
           "energy_used_j": report["energy_used_j"], "energy_left_j": report["energy_left_j"],
           "crashed": report["crashed"], "fly_wall_s": report["wall_time_s"],
           "sensors": report["sensors"]}  # the profile flown (the input column names the one chosen: the same)
    for v in verdicts:
        s = slug(v["name"])
        row[s] = v["value"]
        row[f"{s}_pass"] = v["pass"]
    swing = report.get("load_swing_deg")
    if swing:
        amps = [a for _, a in swing]
        row["swing_max_deg"] = max(amps)
        row["swing_mean_after_10s_deg"] = late_swing_in_air(flight.trace.as_dict())
    return row


def late_swing_in_air(tr: dict, after_s: float = 10.0) -> float:
    """The mean cable angle from the vertical (deg) after `after_s`, over the trace samples with the load in the
    air: on a cable the load lands before the vehicle and lies on the ground, where its angle means nothing."""
    from ground.verdicts import swing_deg

    air = (tr["t"] >= after_s) & (tr["load_z"] < -LOAD_AIRBORNE_M)
    return float(np.mean(swing_deg(tr)[air])) if air.any() else math.nan


@functools.lru_cache(maxsize=4)
def _openloop_setup(trajectory: str | None, t_end: float, dt: float):
    """The seed 002 plant and the circle's flatness inputs, computed once per process (about 2 s at 1 ms)."""
    from vfc import openloop

    plant = openloop.seed002_plant()
    circle = openloop.load_circle(trajectory)
    return plant, openloop.reference(plant, circle, t_end, dt), openloop.checkpoints_for(t_end)


def openloop_row(args: argparse.Namespace) -> dict:
    """Seed 002 3(f): one draw of the initial position and velocity error, flown open loop.

    The draw is `vfc openloop`'s for the same seed (w_pos then w_vel from default_rng(seed)); the row
    holds |e(t)| = |p - p_ref| at the checkpoints, the analytic |w_pos + w_vel t| there, and the
    largest gap between the two over the whole run.
    """
    from vfc import openloop

    if not args.t_end > 1.0:
        raise ValueError(f"t_end must exceed 1 s, got {args.t_end}")
    plant, ref, cps = _openloop_setup(args.trajectory, float(args.t_end), float(args.dt))
    rng = np.random.default_rng(args.seed)
    w_pos = args.sigma_pos * rng.standard_normal(3)
    w_vel = args.sigma_vel * rng.standard_normal(3)
    flight = openloop.fly(plant, ref, w_pos=w_pos, w_vel=w_vel)
    dev = flight.deviation()
    analytic = np.linalg.norm(w_pos[None, :] + w_vel[None, :] * flight.t[:, None], axis=1)
    row: dict = {"sigma_pos": float(args.sigma_pos), "sigma_vel": float(args.sigma_vel),
                 "sim_time_s": float(flight.t[-1])}
    for i in range(3):
        row[f"w_pos_{'ned'[i]}"] = float(w_pos[i])
    for i in range(3):
        row[f"w_vel_{'ned'[i]}"] = float(w_vel[i])
    for tc in cps:
        k = round(tc / args.dt)
        row[f"e_{tc:g}s"] = float(dev[k])
        row[f"analytic_{tc:g}s"] = float(analytic[k])
    row["max_deviation"] = float(dev.max())
    row["residual_max"] = float(np.max(np.abs(dev - analytic)))
    return row


RUNNERS = {"fly": fly_row, "openloop": openloop_row}


def one_line(exc: BaseException) -> str:
    text = " ".join(str(exc).split())
    return f"{type(exc).__name__}: {text}" if text else type(exc).__name__


def run_task(task: Task) -> dict:
    """The table row of one run: index, key, status, error, its outputs, wall time and CPU time (this
    thread's: on a shared machine the wall time counts the other processes' turns on the core too)."""
    t0, c0 = time.perf_counter(), time.thread_time()
    try:
        out = RUNNERS[task.kind](task.args)
        status, error = "ok", ""
    except Exception as exc:  # a run that raises is recorded, the study goes on
        out, status, error = {}, "error", one_line(exc)
    return {"index": task.index, "key": task.key, "status": status, "error": error, **out,
            "wall_time_s": time.perf_counter() - t0, "cpu_time_s": time.thread_time() - c0}


def run_batch(tasks: list[Task]) -> list[dict]:
    """Several runs as one engine task (short runs amortise the engine's per-task cost)."""
    return [run_task(t) for t in tasks]


def warm_up() -> None:
    """Import the flight code and load its compiled code once per worker process, not in its first run; then
    leave what is loaded out of the garbage collector's full passes (gc.freeze): a worker holds some 180 000
    objects from its imports, and each full pass walked them all (0.1-0.2 s, once every few flights)."""
    import vfc.fly  # noqa: F401
    from sim.sensors import profile
    from vfc.flight import warm_up as warm_flight

    warm_flight(sensors=profile("default"))
    gc.collect()
    gc.freeze()
