"""A flight: the plant and the autopilot on one fixed-rate scheduler, with a 50 Hz trace.

Physics advances in compiled batches between control ticks, with the motor
commands held (zero-order hold, as an ESC holds its last command). This module
knows nothing of sockets: the MAVLink layer drives a Flight from outside.
"""

from __future__ import annotations

import gc
import math
import time
from typing import Callable

import numpy as np

from sim import MODE_MOTOR, Environment, Plant, PlantInputError
from sim.core import rk4_run
from sim.layout import (
    S_CRASHED, S_EMPTY, S_ENERGY, S_LANDED, S_LOAD_R, S_LOAD_V, S_POS, S_QUAT, S_RATE, S_ROTOR, S_TIME,
    S_TOUCHDOWN_V, S_VEL,
)
from sim.layout import P_ECAP, P_HAS_BATT, S_POWER, S_VOLT

from .autopilot import Autopilot, LoopRates
from .control.fastcall import FastCall
from .control.inner import run_between, run_between_sensing
from .clock import Pacer, Scheduler, Task, due_tick
from .modes import Mode
from .failures import Failures
from .navigator import Est, Event

# the compiled stretches as Flight._run calls them (control.fastcall: no per-call type dispatch)
_run_between, _run_between_sensing = FastCall(run_between), FastCall(run_between_sensing)

TRACE_COLUMNS = ("t", "x", "y", "z", "vx", "vy", "vz", "roll", "pitch", "yaw", "p", "q", "r",
                 "w1", "w2", "w3", "w4", "power_w", "energy_j", "voltage_v", "mode", "mission_seq", "landed",
                 "armed", "sp_x", "sp_y", "sp_z", "sp_yaw")
LOAD_COLUMNS = ("load_alpha", "load_beta", "load_x", "load_y", "load_z")
# on simulated sensors: the estimate the autopilot flew on and its 1-sigma, beside the true columns above
EST_COLUMNS = ("est_x", "est_y", "est_z", "est_vx", "est_vy", "est_vz", "est_roll", "est_pitch", "est_yaw",
               "est_sd_pos_h", "est_sd_pos_v", "est_sd_vel_h", "est_sd_att")


class Trace:
    """The true state at the trace rate: raw state vectors while flying, named columns after.

    Recording copies the state and a few autopilot fields (cheap: it runs at 50 Hz
    inside the loop); the derived columns (Euler angles, battery power, voltage)
    are computed vectorised when asked for. On sensors the estimate's output state and
    covariance diagonal are kept the same way, and its EST_COLUMNS derived when asked for.
    """

    def __init__(self, plant: Plant):
        self.plant = plant
        self.columns = TRACE_COLUMNS + (LOAD_COLUMNS if plant.vehicle.load else ())
        self.states: list[np.ndarray] = []
        self.extra: list[tuple] = []  # (mode, mission seq, armed, sp_x, sp_y, sp_z, sp_yaw); labels when asked
        self.est: list[tuple] | None = None  # Sensing.trace_row's raw rows, when flying on sensors
        self.sensing = None  # a vfc.estimator.record.SensingRecord when the raw samples are kept too
        self.sensing_rows: list[tuple] = []
        self.sensing_columns: tuple[str, ...] = ()
        self._cache: dict[str, np.ndarray] | None = None

    def keep_sensing(self, sensing) -> None:
        """Also keep each row's newest raw sensor samples and the innovations fused since the row before
        (vfc.estimator.record.SENSING_COLUMNS): `vfc fly --trace` on sensors."""
        from .estimator.record import SENSING_COLUMNS, SensingRecord

        self.sensing = SensingRecord(sensing)
        self.sensing_columns = SENSING_COLUMNS
        self.columns += SENSING_COLUMNS
        self.sensing_rows = [(math.nan,) * len(SENSING_COLUMNS)] * len(self.states)  # (rows before now)

    def record(self, x: np.ndarray, extra: tuple) -> None:
        self.states.append(x.copy())
        self.extra.append(extra)
        self._cache = None

    def __len__(self) -> int:
        return len(self.states)

    def as_dict(self) -> dict[str, np.ndarray]:
        if self._cache is None:
            self._cache = _columns(self.plant, np.array(self.states).reshape(-1, len(self.plant.initial_state())),
                                   self.extra)
            if self.est is not None:
                from .estimator.onboard import est_columns

                est = np.array([est_columns(r) for r in self.est], dtype=float).reshape(-1, len(EST_COLUMNS))
                self._cache.update({name: est[:, i] for i, name in enumerate(EST_COLUMNS)})
            if self.sensing is not None:
                names = self.sensing_columns
                raw = np.array(self.sensing_rows, dtype=float).reshape(-1, len(names))
                self._cache.update({name: raw[:, i] for i, name in enumerate(names)})
        return self._cache

    def array(self, name: str) -> np.ndarray:
        return self.as_dict()[name]

    def write_csv(self, path) -> None:
        cols = self.as_dict()
        with open(path, "w") as fh:
            fh.write(",".join(self.columns) + "\n")
            for i in range(len(self)):
                fh.write(",".join(_fmt(cols[c][i]) for c in self.columns) + "\n")


def _columns(plant: Plant, xs: np.ndarray, extra: list[tuple]) -> dict[str, np.ndarray]:
    """Named trace columns from stacked state vectors (vectorised maths of sim.plant's outputs)."""
    prm = plant.params
    w, qx, qy, qz = (xs[:, S_QUAT + i] for i in range(4))
    roll = np.arctan2(2 * (qy * qz + w * qx), 1 - 2 * (qx * qx + qy * qy))
    pitch = -np.arcsin(np.clip(2 * (qx * qz - w * qy), -1.0, 1.0))
    yaw = np.arctan2(2 * (qx * qy + w * qz), 1 - 2 * (qy * qy + qz * qz))
    rotors = xs[:, S_ROTOR:S_ROTOR + 4]
    energy = xs[:, S_ENERGY]
    if prm[P_HAS_BATT] > 0:
        # the plant keeps the battery power and terminal voltage of every state it returns
        p_batt = xs[:, S_POWER]
        volt = xs[:, S_VOLT]
    else:
        p_batt = np.zeros(len(xs))
        volt = np.full(len(xs), np.nan)
    ex = list(zip(*extra)) if extra else [[] for _ in range(7)]
    cols = {"t": xs[:, S_TIME], "x": xs[:, S_POS], "y": xs[:, S_POS + 1], "z": xs[:, S_POS + 2],
            "vx": xs[:, S_VEL], "vy": xs[:, S_VEL + 1], "vz": xs[:, S_VEL + 2], "roll": roll, "pitch": pitch,
            "yaw": yaw, "p": xs[:, S_RATE], "q": xs[:, S_RATE + 1], "r": xs[:, S_RATE + 2],
            "w1": rotors[:, 0], "w2": rotors[:, 1], "w3": rotors[:, 2], "w4": rotors[:, 3],
            "power_w": p_batt, "energy_j": energy, "voltage_v": volt,
            "mode": np.array([m.label for m in ex[0]], dtype=object), "mission_seq": np.array(ex[1], dtype=float),
            "landed": xs[:, S_LANDED], "armed": np.array(ex[2], dtype=float),
            "sp_x": np.array(ex[3], dtype=float), "sp_y": np.array(ex[4], dtype=float),
            "sp_z": np.array(ex[5], dtype=float), "sp_yaw": np.array(ex[6], dtype=float)}
    if plant.vehicle.load:
        r = xs[:, S_LOAD_R:S_LOAD_R + 3]
        length = np.linalg.norm(r, axis=1)
        cols["load_alpha"] = np.arcsin(np.clip(-r[:, 1] / length, -1.0, 1.0))
        cols["load_beta"] = np.arctan2(r[:, 0], r[:, 2])
        cols["load_x"] = xs[:, S_POS] + r[:, 0]
        cols["load_y"] = xs[:, S_POS + 1] + r[:, 1]
        cols["load_z"] = xs[:, S_POS + 2] + r[:, 2]
    return cols


def _fmt(v) -> str:
    if isinstance(v, str):
        return v
    return repr(float(v))


MODE_CODES = {m: i for i, m in enumerate(Mode)}


class Flight:
    compiled = True  # False: every tick through the Python tasks (the same flight, slower: tests compare them)

    def __init__(self, vehicle, params, home=(47.397742, 8.545594, 488.0), env: Environment = Environment(),
                 rates: LoopRates = LoopRates(), trace_hz: float = 50.0, link_clock: Callable[[], float] | None = None,
                 sensors=None, sensor_seed: int = 0):
        env = env.at_altitude(home[2])  # ISA air density at the home altitude unless one was given
        self.plant = Plant(vehicle, env)
        self.sensing = None  # None: perfect sensing (the `ideal` profile); else vfc.estimator.onboard.Sensing
        self.vehicle = vehicle
        self.ap = Autopilot(vehicle, params, home, rates)
        self.params = params
        self.home = home
        self.link_clock = link_clock
        self.x = self.plant.initial_state()
        self.e_cap = float(self.plant.params[P_ECAP]) if vehicle.battery else 0.0
        self.trace = Trace(self.plant)
        self.wall_s = 0.0  # wall time spent flying (in run), s: the real-time factor's denominator for self.t
        self.failures = Failures(self)  # injected faults, scripted faults and the failure detectors
        self._est: Est | None = None
        self._est_tick = -1
        dt_nav, dt_pos = 1.0 / rates.navigator, 1.0 / rates.position
        dt_rate = 1.0 / rates.rate
        # the attitude and rate tasks: run by these functions on Python ticks, and compiled in between
        self._inner_fns = (lambda t: self.ap.attitude_task(self.est()),
                           lambda t: self.ap.rate_task(self.est(), dt_rate))
        # the position and trace tasks: the only ones the attitude and rate steps may be deferred past (run)
        self._pos_fn = lambda t: self.ap.position_task(self.est(), dt_pos)
        self._trace_fn = lambda t: self._record()
        tasks = [
            Task("navigator", rates.navigator, lambda t: self.ap.navigator_task(self.est(), self._link_now())),
            Task("position", rates.position, self._pos_fn),
            Task("attitude", rates.attitude, self._inner_fns[0]),
            Task("rate", rates.rate, self._inner_fns[1]),
            Task("failures", rates.navigator, lambda t: self.failures.tick()),  # scripts and detectors
        ]
        if trace_hz > 0:
            tasks.append(Task("trace", trace_hz, self._trace_fn))
        self.scheduler = Scheduler(rates.physics, tasks)
        self.dt = self.scheduler.dt
        self._nav_dt = dt_nav
        self.pacer = Pacer(math.inf)
        if sensors is not None and not sensors.ideal:
            from .estimator.onboard import Sensing

            self.sensing = Sensing(sensors, home, params, sensor_seed, env.gravity, rates.rate, rates.physics)
            self.ap.commander.preflight_check = self.sensing.preflight_failure
            self.ap.commander.contact_from_estimate = True  # the land detector reads the estimate only
            self.ap.commander.dist_bottom = lambda: self.sensing.ekf.dist_bottom(self.t)
            self.ap.takeoff_margin = 0.2
            self.trace.est = []
            self.trace.columns += EST_COLUMNS
        elif params.get("VFC_SENSORS") != 0:
            params.set("VFC_SENSORS", 0)  # perfect sensing (`ideal`): the parameter says what is flown
        self.ap.commander.update(self.est(), 0.0)
        if (any(env.wind) or env.gust_std > 0) and not vehicle.has_drag:
            self.ap.events.append(Event(0.0, "status", severity=4, text=(
                f"Warning: wind has no effect: vehicle {vehicle.name} has neither body nor rotor drag")))
        # load the compiled plant now, not on the first paced tick (it takes ~0.2 s from the cache)
        rk4_run(self.x, np.zeros(4), MODE_MOTOR, self.plant.params, self.dt, 0, np.empty_like(self.x))

    # ---- estimate ---------------------------------------------------------------
    def _link_now(self) -> float:
        return self.link_clock() if self.link_clock else self.x[S_TIME]

    def est(self) -> Est:
        """The autopilot's view of the vehicle, built once per tick: the true state with perfect
        sensing, else the EKF's output (attitude, rates, velocity, position). The battery gauge,
        the ground-contact switch and the load's swing still read the plant."""
        if self._est_tick == self.scheduler.tick and self._est is not None:
            return self._est
        x = self.x.tolist()
        if self.sensing is not None:
            self.sensing.update(self.x, self.scheduler.tick, self.ap.commander.landed)
            pos, vel, q, rates = self.sensing.state()
        else:
            pos, vel = (x[S_POS], x[S_POS + 1], x[S_POS + 2]), (x[S_VEL], x[S_VEL + 1], x[S_VEL + 2])
            q, rates = (x[S_QUAT], x[S_QUAT + 1], x[S_QUAT + 2], x[S_QUAT + 3]), (x[S_RATE], x[S_RATE + 1], x[S_RATE + 2])
        w, qx, qy, qz = q
        yaw = math.atan2(2 * (qx * qy + w * qz), 1 - 2 * (qy * qy + qz * qz))
        soc = x[S_ENERGY] / self.e_cap if self.e_cap > 0 else 1.0
        soc, volt = self.failures.battery_reading(soc, x[S_VOLT])
        load_v = (x[S_LOAD_V], x[S_LOAD_V + 1], x[S_LOAD_V + 2]) if self.vehicle.load else None
        self._est = Est(t=x[S_TIME], pos=pos, vel=vel, q=q, rates=rates, yaw=yaw, soc=soc,
                        on_ground=bool(x[S_LANDED]), load_rel_vel=load_v, voltage=volt)
        self._est_tick = self.scheduler.tick
        return self._est

    # ---- set-up -------------------------------------------------------------------
    def add_task(self, name: str, rate_hz: float, fn: Callable[[float], None]) -> None:
        """Run fn(sim_time) at rate_hz on the scheduler, after the control loops of the same tick
        (the MAVLink layer services its sockets and streams telemetry this way)."""
        task = Task(name, rate_hz, fn)
        task.count = math.ceil(self.scheduler.tick * rate_hz / self.scheduler.physics_hz)
        task.next_tick = self.scheduler._due(task)
        self.scheduler.tasks.append(task)

    def set_state(self, x: np.ndarray) -> None:
        """Replace the plant state (e.g. a part-charged battery) and let the autopilot see it."""
        self.x = x
        self._est = None
        self.ap.commander.est = self.est()

    def start_airborne(self, altitude: float, load_angles_rad=(0.0, 0.0)) -> None:
        """Start hovering at `altitude` above home, armed, in Hold (the seeds' in-air scenarios)."""
        self.x = self.plant.initial_state(position=(0.0, 0.0, -altitude), rotor_speed=None,
                                          load_angles_rad=load_angles_rad)
        self._est = None
        c = self.ap.commander
        est = self.est()
        c.est = est
        c.landed = False
        c.landed_since = None
        c.took_off = True
        c.armed = True
        c.mode = Mode.HOLD
        self.ap.nav.hold_here(est)
        self.ap.thrust = self.ap.mass * self.plant.env.gravity

    # ---- running -----------------------------------------------------------------
    @property
    def t(self) -> float:
        return float(self.x[S_TIME])

    def _compiled_inner(self) -> bool:
        """True when the attitude and rate tasks may run compiled between Python ticks: they are this
        flight's own (nobody replaced them). With perfect sensing nothing but the plant changes the
        estimate between ticks; on sensors the IMU ticks run compiled too (Sensing.compiled_ok says when)."""
        tasks = self.scheduler.tasks
        return self.compiled and tasks[2].fn is self._inner_fns[0] and tasks[3].fn is self._inner_fns[1]

    def run(self, until: Callable[["Flight"], bool] | None = None, t_max: float = math.inf,
            progress: Callable[[float], None] | None = None, pacer: Pacer | None = None) -> None:
        """Fly until `until(flight)` is true (checked at the navigator rate) or sim time t_max.

        Every tick where a Python task is due (navigator, position, trace, the MAVLink layer's)
        runs through the scheduler; the ticks in between, where only the attitude and rate loops
        are due, run compiled with the physics in `run_between` (the same steps, the same order).
        At a Python tick where only the position task (before them) and the trace (after them, reading
        none of their outputs) are due beside the attitude and rate tasks, their steps of that tick are left
        to the start of the next compiled stretch (or run first thing if the flight goes on in Python): the
        same steps on the same inputs, without a Python call each. Any other task due (the navigator, which
        also asks `until`, the failure detectors, the MAVLink layer's) keeps them in the scheduler's order.

        The objects alive before the flight (the modules', numba's: ~170k) are out of the cyclic garbage
        collector's sight while it flies (gc.freeze, undone on return): a full collection of them stalls
        the loop ~60 ms, and none of them becomes garbage in flight; the flight's own objects are collected
        as usual."""
        thaw = gc.isenabled() and gc.get_freeze_count() == 0
        if thaw:
            gc.freeze()
        t0 = time.perf_counter()
        try:
            self._run(until, t_max, progress, pacer)
        finally:
            self.wall_s += time.perf_counter() - t0
            if thaw:
                gc.unfreeze()

    def _run(self, until, t_max, progress, pacer) -> None:
        sch = self.scheduler
        if pacer is not None:
            self.pacer = pacer
            pacer.start(self.t)
        nav_task = sch.tasks[0]
        last_nav = nav_task.count
        prm, dt, ap = self.plant.params, self.dt, self.ap
        att, rate = sch.tasks[2], sch.tasks[3]
        hz, att_hz, rate_hz = float(sch.physics_hz), float(att.rate_hz), float(rate.rate_hz)  # one compiled type
        motor_mask = self.failures.motor_mask
        inner_ok = self._compiled_inner()
        sensing, failures = self.sensing, self.failures
        compiled = None
        n_tasks, outer, blockers, k_block = -1, sch.tasks, [], 0
        inner = [att, rate]
        pending = False  # the attitude and rate steps of tick sch.tick left to the next compiled stretch
        counts = np.zeros((2, 2), dtype=np.int64)  # [count, next_tick] of the attitude and rate tasks
        c_att, c_rate = counts[0], counts[1]  # (views made once: cheaper than per call)
        u = np.zeros(4)
        buf = np.empty_like(self.x)
        while True:
            # a stopped motor (failure injection) is applied to the plant's input, tick by tick in Python
            want = inner_ok and 0.0 not in motor_mask.tolist()  # (cheaper than .all() per tick)
            if want and sensing is not None:  # a battery reading fault changes the estimate's voltage
                rate_next = rate.next_tick
                if pending and rate_next == sch.tick:  # (its step of this tick still to come)
                    rate_next = due_tick.py_func(rate.count + 1, hz, rate_hz)
                want = failures.battery is None and sensing.compiled_ok(rate_next)
            if want != compiled:
                compiled, n_tasks = want, -1
            if pending and not compiled:  # on in Python: the steps left to the compiled stretch run here
                sch.run_due(sch.tick, inner)
            if len(sch.tasks) != n_tasks:  # (a task may add one)
                n_tasks = len(sch.tasks)
                outer = [t for t in sch.tasks if not (compiled and (t is att or t is rate))]
                # the tasks whose tick keeps the attitude and rate steps in the scheduler (see run)
                blockers = [t for t in sch.tasks if not (t is att or t is rate or t.fn is self._pos_fn
                                                         or t.fn is self._trace_fn)]
                k_block = min([t.next_tick for t in blockers], default=math.inf)  # (the first one due)
            k = min([t.next_tick for t in outer])
            if compiled:
                c = ap.commander
                c_att[0], c_att[1], c_rate[0], c_rate[1] = att.count, att.next_tick, rate.count, rate.next_tick
                if sensing is None:
                    status = _run_between(self.x, buf, prm, dt, sch.tick, k, hz, c_att, att_hz, c_rate,
                                         rate_hz, ap.loop, c.armed, ap.idling, c.landed, ap.loop_gains)
                else:  # it may stop before k, at an IMU tick that needs the Python path
                    end, tick = k, sch.tick
                    while True:
                        status, k = _run_between_sensing(self.x, buf, prm, dt, tick, end, hz, c_att, att_hz,
                                                        c_rate, rate_hz, ap.loop, c.armed, ap.idling, c.landed,
                                                        ap.loop_gains, *sensing.compiled_args())
                        sensing.compiled_done()
                        if status != 0 or not sensing.python_part(self.x):
                            break
                        tick = k  # a GNSS fix at tick k: delivered or fused, on from there
                (att.count, att.next_tick), (rate.count, rate.next_tick) = counts.tolist()
            else:
                status = 0
                steps = k - sch.tick
                if steps > 0:
                    u[:] = ap.motor
                    u *= motor_mask  # a stopped motor gets no command
                    status = rk4_run(self.x, u, MODE_MOTOR, prm, dt, steps, buf)
                    if status == 0:
                        self.x, buf = buf, self.x
            if status != 0:
                raise PlantInputError(f"plant step failed (status {status}) at t = {self.t:.3f} s")
            sch.tick = k
            if pacer is not None:
                pacer.wait(k * dt)
            pending = compiled and k < k_block and (att.next_tick == k or rate.next_tick == k)
            if pending:
                self.est()  # (what the position task, else the attitude task, would do first: the IMU tick)
            sch.run_due(k, outer if pending else None)
            if not pending:  # (a blocker may have run)
                k_block = min([t.next_tick for t in blockers], default=math.inf)
            if nav_task.count != last_nav:
                last_nav = nav_task.count
                if progress is not None:
                    progress(self.t)
                if (until is not None and until(self)) or self.t >= t_max:
                    return

    def _record(self) -> None:
        ap = self.ap
        sp = ap.sp[0]
        c = ap.commander
        self.trace.record(self.x, (c.mode, ap.nav.current, c.armed, sp[0], sp[1], sp[2], ap.yaw_sp))
        if self.sensing is not None:
            self.trace.est.append(self.sensing.trace_row())
            if self.trace.sensing is not None:
                self.trace.sensing_rows.append(self.trace.sensing.row())

    # ---- facts for reports --------------------------------------------------------
    @property
    def touchdown_speed(self) -> float:
        return float(self.x[S_TOUCHDOWN_V])

    @property
    def crashed(self) -> bool:
        return bool(self.x[S_CRASHED]) or self.ap.commander.crashed

    @property
    def energy_left(self) -> float:
        return float(self.x[S_ENERGY])

    @property
    def battery_empty(self) -> bool:
        return bool(self.x[S_EMPTY])


def warm_up(vehicle=None, sensors=None) -> None:
    """Load the compiled code a flight calls (plant, control loops, sensors, estimator) from the numba
    cache now, on scratch flights, not on the first paced ticks: loading takes a few tenths of a second,
    and a `vfc run` vehicle would answer its first commands that late (a sweep worker, run its first
    flight that slowly). A short hover in Hold, then a stretch on the ground on `sensors` if given (the
    filter aligns after 1 s, then its compiled IMU ticks run)."""
    from sim import load_vehicle

    from .params import ParamRegistry

    vehicle = vehicle if vehicle is not None else load_vehicle("f450")
    f = Flight(vehicle, ParamRegistry(), trace_hz=0.0)
    f.start_airborne(1.0)
    f.run(t_max=0.5)
    if sensors is not None:
        Flight(vehicle, ParamRegistry(), trace_hz=0.0, sensors=sensors).run(t_max=1.5)
