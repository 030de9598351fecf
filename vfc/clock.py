"""Time: a fixed-rate scheduler on simulated time, and a pacer that ties it to the wall clock.

The scheduler counts integer physics ticks; a task of rate f runs on the first
tick at or after each multiple of 1/f, so rates that do not divide the physics
rate (400 Hz on 1 kHz) are exact on average. The pacer is a separate concern:
it sleeps so that simulated time runs at `speed` times the wall clock (or not at
all in lockstep), and measures how late each tick ran.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from typing import Callable

from numba import njit


@njit(cache=True)
def due_tick(count: int, physics_hz: float, rate_hz: float) -> int:
    """The physics tick on which a task of rate_hz runs for the count-th time (counting from 0): the
    first at or after count / rate_hz. Compiled: the inner loops' compiled stretch keeps this schedule too."""
    return math.ceil(count * physics_hz / rate_hz - 1e-9)


_due_py = due_tick.py_func


@dataclass
class Task:
    name: str
    rate_hz: float
    fn: Callable[[float], None]
    count: int = 0
    next_tick: int = 0


class Scheduler:
    def __init__(self, physics_hz: float, tasks: list[Task]):
        self.physics_hz = physics_hz
        self.dt = 1.0 / physics_hz
        self.tasks = tasks  # run in list order within a tick: the data-flow order
        self.tick = 0
        for t in tasks:
            t.next_tick = 0

    def _due(self, task: Task) -> int:
        # the same law, interpreted: a call into compiled code costs more than the arithmetic here
        return _due_py(task.count, float(self.physics_hz), float(task.rate_hz))

    def next_tick(self) -> int:
        return min(t.next_tick for t in self.tasks)

    def run_due(self, tick: int, tasks: list[Task] | None = None) -> None:
        """Run every task due at `tick` (the caller has advanced physics to it), in list order; only those of
        `tasks` if given (the others stay due at `tick`)."""
        self.tick = tick
        t = tick * self.dt
        hz = float(self.physics_hz)
        for task in self.tasks if tasks is None else tasks:
            if task.next_tick == tick:
                task.fn(t)
                task.count += 1
                task.next_tick = _due_py(task.count, hz, float(task.rate_hz))

    def achieved_rates(self) -> dict[str, float]:
        t = self.tick * self.dt
        return {task.name: task.count / t for task in self.tasks} if t > 0 else {}


@dataclass
class Pacer:
    """Paces simulated time to speed x wall time; speed = inf runs as fast as it can (lockstep)."""

    speed: float = 1.0
    overrun_s: float = 0.0025  # a tick later than this counts as an overrun
    lateness: list[float] = field(default_factory=list)
    overruns: int = 0
    _t0: float | None = None
    _sim0: float = 0.0

    @property
    def lockstep(self) -> bool:
        return math.isinf(self.speed)

    def start(self, sim_t: float = 0.0) -> None:
        self._t0 = time.perf_counter()
        self._sim0 = sim_t

    def wait(self, sim_t: float) -> None:
        if self.lockstep:
            return
        if self._t0 is None:
            self.start(sim_t)
        target = self._t0 + (sim_t - self._sim0) / self.speed
        now = time.perf_counter()
        if target - now > 2e-4:
            time.sleep(target - now - 1e-4)
        while time.perf_counter() < target:  # spin the last 100 us for sub-ms accuracy
            pass
        late = time.perf_counter() - target
        if len(self.lateness) < 2_000_000:
            self.lateness.append(late)
        if late > self.overrun_s:
            self.overruns += 1

    def stats(self) -> dict[str, float]:
        """Mean and p99 lateness of ticks (ms), and overruns."""
        if not self.lateness:
            return {"ticks": 0, "mean_ms": 0.0, "p99_ms": 0.0, "max_ms": 0.0, "overruns": self.overruns}
        s = sorted(self.lateness)
        p99 = s[min(len(s) - 1, int(0.99 * len(s)))]
        return {"ticks": len(s), "mean_ms": 1e3 * sum(s) / len(s), "p99_ms": 1e3 * p99, "max_ms": 1e3 * s[-1],
                "overruns": self.overruns}
