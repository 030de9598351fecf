"""A vehicle's sensor set: the models, their error states, one random stream each, and the fault hook.

`Sensors.imu(x0, x1)` is called by the flight at its IMU rate with the true states at
the ends of the interval; `Sensors.poll(x)` returns the other sensors' samples that are
due (GNSS fixes only once their delay has elapsed). Each sensor draws its deviates from
its own PCG64 stream seeded by (seed, sensor), so adding or re-timing one sensor never
changes another's noise. Every sample passes through the fault table on its way out.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass

import numpy as np
from numba import njit

from logs.geodesy import EARTH_RADIUS_M, local_to_global  # noqa: F401 (EARTH_RADIUS_M for fault offsets)

from ..layout import S_POS, S_QUAT, S_TIME, S_VEL
from .config import SensorConfig
from .faults import FaultTable
from .layout import (
    BARO_VALUES, G_ALT, G_EPH, G_EPV, G_FIX, G_HDOP, G_LAT, G_LON, G_NED, G_SACC, G_SATS, G_T, G_TARR, G_VDOP,
    G_VEL, GNSS_VALUES, IMU_VALUES, MAG_VALUES, N_GNSS, RNG_VALUES,
)
from .models import baro_sample, gauss_markov, imu_tick, mag_sample, random_walk, range_sample

SENSOR_IDS = {"imu": 1, "baro": 2, "gnss": 3, "mag": 4, "rng": 5}

# the slower sensors' schedule and the barometer's drift: one float array (Sensors.sched), which poll()
# and the compiled IMU ticks (vfc.control.inner.run_between_sensing) both update through the functions below
SC_BARO, SC_MAG, SC_GNSS, SC_RNG = 0, 1, 2, 3  # next sample time of each, s
SC_LAST_BARO, SC_LAST_GNSS, SC_DRIFT = 4, 5, 6  # last sample times, s; baro drift, m
N_SCHED = 7
# the barometer's figures (Sensors.baro_prm)
BP_RATE, BP_DRIFT_RW, BP_OFFSET, BP_NOISE, BP_HOME_ALT = 0, 1, 2, 3, 4


@njit(cache=True)
def due(sched, i: int, t: float, rate: float) -> bool:
    """Whether sensor i samples at t (and if so its next time: one period on, at least half a period from t)."""
    if t + 1e-9 < sched[i]:
        return False
    period = 1.0 / rate
    a, b = sched[i] + period, t + 0.5 * period
    sched[i] = b if b > a else a  # Python's max(a, b)
    return True


@njit(cache=True)
def baro_step(t: float, down: float, sched, bp, w_drift: float, w_noise: float):
    """A barometer sample at t (vehicle at NED down), its drift walked since the last one first."""
    dt = t - sched[SC_LAST_BARO]
    sched[SC_LAST_BARO] = t
    w = np.empty(1)
    w[0] = w_drift
    drift = np.empty(1)
    drift[0] = sched[SC_DRIFT]
    sched[SC_DRIFT] = random_walk(drift, bp[BP_DRIFT_RW], dt, w)[0]
    return baro_sample(t, bp[BP_HOME_ALT] - down, sched[SC_DRIFT], bp[BP_OFFSET], bp[BP_NOISE], w_noise)


@njit(cache=True)
def poll_scalar(x, sched, mag_rate: float, rng_rate: float, bp, bnoise, bi, earth, moff, mnoise, mbuf, mi, rp, rbuf,
                ri, baro_out, mag_out, rng_out, got) -> bool:
    """Sensors.poll's barometer, compass and range finder (rng_rate 0: none) at x's time, compiled: the same
    calls in the same order, with the deviates taken from each stream's block (buffer, [index]). The
    samples go into *_out, and got[i] counts the samples of each. Returns False, having done nothing, when a block has
    too few deviates left (poll() then draws a new block, as take() does)."""
    t = x[S_TIME]
    if ((t + 1e-9 >= sched[SC_BARO] and bi[0] + 2 > bnoise.shape[0])
            or (t + 1e-9 >= sched[SC_MAG] and mi[0] + 3 > mbuf.shape[0])
            or (rng_rate > 0.0 and t + 1e-9 >= sched[SC_RNG] and ri[0] + 1 > rbuf.shape[0])):
        return False
    if due(sched, SC_BARO, t, bp[BP_RATE]):
        baro_out[:] = baro_step(t, x[S_POS + 2], sched, bp, bnoise[bi[0]], bnoise[bi[0] + 1])
        bi[0] += 2
        got[0] += 1
    if due(sched, SC_MAG, t, mag_rate):
        mag_out[:] = mag_sample(t, x[S_QUAT:S_QUAT + 4], earth, moff, mnoise, mbuf[mi[0]:mi[0] + 3])
        mi[0] += 3
        got[1] += 1
    if rng_rate > 0.0 and due(sched, SC_RNG, t, rng_rate):
        rng_out[:] = range_sample(t, x[S_QUAT:S_QUAT + 4], x[S_POS + 2], rp[0], rp[1], rp[2], rp[3], rbuf[ri[0]])
        ri[0] += 1
        got[2] += 1
    return True


NOISE_BLOCK = 4096


class NoiseStream:
    """Standard normal deviates from one seeded PCG64 stream, drawn in blocks (cheap per sample)."""

    BLOCK = NOISE_BLOCK

    def __init__(self, seed: int, sensor: int):
        self.rng = np.random.Generator(np.random.PCG64(np.random.SeedSequence([seed & 0xFFFFFFFF, sensor, 0x5E45])))
        self.buf = self.rng.standard_normal(self.BLOCK)
        self.i = 0
        self._next: np.ndarray | None = None  # the next block, drawn ahead (two_blocks)
        self._two: np.ndarray | None = None

    def take(self, n: int) -> np.ndarray:
        if self.i + n > self.BLOCK:
            self.next_block()
        out = self.buf[self.i:self.i + n]
        self.i += n
        return out

    def next_block(self) -> None:
        """On to the next block (the rest of this one is never used)."""
        self.buf = self._next if self._next is not None else self.rng.standard_normal(self.BLOCK)
        self._next = self._two = None
        self.i = 0

    def two_blocks(self) -> np.ndarray:
        """This block and the next one (drawn now: the same deviates, the stream being this sensor's alone), for
        the compiled IMU ticks to run on past this block's end (vfc.control.inner.run_between_sensing)."""
        if self._two is None:
            if self._next is None:
                self._next = self.rng.standard_normal(self.BLOCK)
            self._two = np.concatenate((self.buf, self._next))
        return self._two


def earth_field(lat: float, lon: float, alt_m: float, epoch: float) -> np.ndarray:
    """World Magnetic Model field at a point, NED, gauss (pygeomag gives nT)."""
    from pygeomag import GeoMag

    r = GeoMag().calculate(glat=lat, glon=lon, alt=alt_m / 1000.0, time=epoch, allow_date_outside_lifespan=True)
    return np.array([r.x, r.y, r.z]) * 1e-5


def ned_to_global(home: tuple[float, float, float], ned) -> tuple[float, float, float]:
    """PX4's projection about home (logs.geodesy, pure maths shared by every local<->global conversion)."""
    return local_to_global(home, ned[0], ned[1], -ned[2])


@dataclass
class Samples:
    """What poll() found due: None for a sensor with nothing new."""

    baro: np.ndarray | None = None
    mag: np.ndarray | None = None
    rng: np.ndarray | None = None
    gnss: list[np.ndarray] | None = None


class Sensors:
    def __init__(self, cfg: SensorConfig, home: tuple[float, float, float], seed: int = 0, gravity: float = 9.80665):
        self.cfg = cfg
        self.home = home
        self.g = gravity
        self.faults = FaultTable()
        self.streams = {name: NoiseStream(seed, sid) for name, sid in SENSOR_IDS.items()}
        imu = cfg.imu
        self.imu_prm = np.array([imu.gyro_noise, imu.accel_noise, imu.gyro_range, imu.accel_range,
                                 imu.gyro_lsb, imu.accel_lsb])
        self.imu_walk = np.array([imu.gyro_bias_rw, imu.accel_bias_rw])
        w = self.streams["imu"].take(6)
        self.imu_bias = np.concatenate([imu.gyro_bias_init * w[:3], imu.accel_bias_init * w[3:]])
        self.sched = np.zeros(N_SCHED)
        b = cfg.baro
        self.baro_prm = np.array([b.rate_hz, b.drift_rw, b.offset_pa, b.noise_pa, home[2]], float)
        gn = cfg.gnss
        self.gnss_sigma = np.array([gn.pos_gm_sigma_h, gn.pos_gm_sigma_h, gn.pos_gm_sigma_v])
        self.gnss_err = self.gnss_sigma * self.streams["gnss"].take(3)  # stationary at switch-on
        self.gnss_queue: deque[np.ndarray] = deque()
        self._gnss_white = (gn.pos_white_h, gn.pos_white_h, gn.pos_white_v)
        self._gnss_vel_noise = (gn.vel_noise_h, gn.vel_noise_h, gn.vel_noise_v)
        self._gnss_acc = (math.sqrt(2 * (gn.pos_gm_sigma_h ** 2 + gn.pos_white_h ** 2)),  # (_gnss_fix's G_EPH,
                          math.sqrt(gn.pos_gm_sigma_v ** 2 + gn.pos_white_v ** 2), math.sqrt(2) * gn.vel_noise_h)  # EPV, SACC)
        self.earth_field = earth_field(home[0], home[1], home[2], cfg.mag.epoch)
        self.mag_offset = np.array(cfg.mag.offset, float)
        self.mag_noise = np.array(cfg.mag.noise, float)
        r = cfg.rng
        self.rng_prm = np.array([r.noise, r.min_m, r.max_m, r.ground_offset], float)

    # ---- IMU (every control tick) -------------------------------------------------
    def imu(self, x0: np.ndarray, x1: np.ndarray) -> np.ndarray | None:
        """The IMU sample for the interval between two true states (bias walks first)."""
        t0, t1 = x0[S_TIME], x1[S_TIME]
        dt = t1 - t0
        if dt <= 0.0:
            return None
        w = self.streams["imu"].take(12)  # 6 for the bias walk, then 6 for the white noise
        out = imu_tick(t1, dt, x0[S_QUAT:S_QUAT + 4], x1[S_QUAT:S_QUAT + 4], x0[S_VEL:S_VEL + 3],
                       x1[S_VEL:S_VEL + 3], self.g, self.imu_bias, self.imu_walk, self.imu_prm, w)
        return self.faults.apply("imu", out, IMU_VALUES)

    # ---- the slower sensors -------------------------------------------------------
    @property
    def baro_drift(self) -> float:
        return float(self.sched[SC_DRIFT])

    def poll(self, x: np.ndarray) -> Samples:
        t = float(x[S_TIME])
        out = Samples()
        cfg, sc = self.cfg, self.sched
        nxt = sc.tolist()  # (due's first test in Python: a compiled call costs more than the comparison)
        if t + 1e-9 >= nxt[SC_BARO] and due(sc, SC_BARO, t, cfg.baro.rate_hz):
            w_drift = self.streams["baro"].take(1)[0]
            s = baro_step(t, x[S_POS + 2], sc, self.baro_prm, w_drift, self.streams["baro"].take(1)[0])
            out.baro = self.faults.apply("baro", s, BARO_VALUES)
        if t + 1e-9 >= nxt[SC_MAG] and due(sc, SC_MAG, t, cfg.mag.rate_hz):
            s = mag_sample(t, x[S_QUAT:S_QUAT + 4], self.earth_field, self.mag_offset, self.mag_noise,
                           self.streams["mag"].take(3))
            out.mag = self.faults.apply("mag", s, MAG_VALUES)
        if cfg.rng.enabled and t + 1e-9 >= nxt[SC_RNG] and due(sc, SC_RNG, t, cfg.rng.rate_hz):
            r = self.rng_prm
            s = range_sample(t, x[S_QUAT:S_QUAT + 4], x[S_POS + 2], r[0], r[1], r[2], r[3],
                             self.streams["rng"].take(1)[0])
            out.rng = self.faults.apply("rng", s, RNG_VALUES)
        self.sample_gnss(x, t)
        out.gnss = self.arrivals(t)
        return out

    def arrivals(self, t: float) -> list[np.ndarray] | None:
        """The fixes reaching the autopilot by t (through the fault table), None if none."""
        if not (self.gnss_queue and self.gnss_queue[0][G_TARR] <= t + 1e-9):
            return None
        fixes = []
        while self.gnss_queue and self.gnss_queue[0][G_TARR] <= t + 1e-9:
            fix = self.faults.apply("gnss", self.gnss_queue.popleft(), GNSS_VALUES)
            if fix is not None:
                fixes.append(fix)
        return fixes or None

    def sample_gnss(self, x: np.ndarray, t: float) -> None:
        """The receiver's fix valid at t, if one is due, queued for its delivery (poll() does this after the
        other sensors; nothing else reads the GNSS stream or the queue in between)."""
        if t + 1e-9 >= self.sched[SC_GNSS] and due(self.sched, SC_GNSS, t, self.cfg.gnss.rate_hz):  # (due's test,
            # here first: a compiled call costs more than the comparison)
            self.gnss_queue.append(self._gnss_fix(x, t))

    def _gnss_fix(self, x: np.ndarray, t: float) -> np.ndarray:
        """The fix valid at t (truth at t), delivered delay_s later; before lock: no fix."""
        gn = self.cfg.gnss
        s = self.streams["gnss"]
        dt = t - self.sched[SC_LAST_GNSS]
        self.sched[SC_LAST_GNSS] = t
        self.gnss_err = gauss_markov(self.gnss_err, self.gnss_sigma, gn.pos_gm_tau, dt, s.take(3))
        w, err = s.take(6).tolist(), self.gnss_err.tolist()  # (floats: the same sums, cheaper than numpy scalars)
        pos, vel = x[S_POS:S_POS + 3].tolist(), x[S_VEL:S_VEL + 3].tolist()
        white, vn = self._gnss_white, self._gnss_vel_noise
        ned = [pos[i] + err[i] + white[i] * w[i] for i in range(3)]
        row = [0.0] * N_GNSS
        row[G_T] = t
        row[G_TARR] = t + gn.delay_s
        for i in range(3):
            row[G_NED + i] = ned[i]
            row[G_VEL + i] = vel[i] + vn[i] * w[3 + i]
        row[G_LAT], row[G_LON], row[G_ALT] = ned_to_global(self.home, ned)
        locked = t >= gn.lock_time_s
        row[G_FIX] = gn.fix_type if locked else 1  # 1 = GPS_FIX_TYPE_NO_FIX
        row[G_SATS] = gn.satellites if locked else 0
        row[G_HDOP], row[G_VDOP] = (gn.hdop, gn.vdop) if locked else (99.99, 99.99)
        # reported 1-sigma accuracies: horizontal DRMS and vertical RMS of the modelled error
        row[G_EPH], row[G_EPV], row[G_SACC] = self._gnss_acc if locked else (99.0, 99.0, 99.0)
        return np.array(row, dtype=float)
