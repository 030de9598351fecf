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


class NoiseStream:
    """Standard normal deviates from one seeded PCG64 stream, drawn in blocks (cheap per sample)."""

    BLOCK = 4096

    def __init__(self, seed: int, sensor: int):
        self.rng = np.random.Generator(np.random.PCG64(np.random.SeedSequence([seed & 0xFFFFFFFF, sensor, 0x5E45])))
        self.buf = self.rng.standard_normal(self.BLOCK)
        self.i = 0

    def take(self, n: int) -> np.ndarray:
        if self.i + n > self.BLOCK:
            self.buf = self.rng.standard_normal(self.BLOCK)
            self.i = 0
        out = self.buf[self.i:self.i + n]
        self.i += n
        return out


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
        self.baro_drift = 0.0
        gn = cfg.gnss
        self.gnss_sigma = np.array([gn.pos_gm_sigma_h, gn.pos_gm_sigma_h, gn.pos_gm_sigma_v])
        self.gnss_err = self.gnss_sigma * self.streams["gnss"].take(3)  # stationary at switch-on
        self.gnss_queue: deque[np.ndarray] = deque()
        self.earth_field = earth_field(home[0], home[1], home[2], cfg.mag.epoch)
        self.mag_offset = np.array(cfg.mag.offset, float)
        self.mag_noise = np.array(cfg.mag.noise, float)
        self.next_t = {"baro": 0.0, "mag": 0.0, "gnss": 0.0, "rng": 0.0}
        self.last_t = {"baro": 0.0, "gnss": 0.0}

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
    def _due(self, name: str, t: float, rate: float) -> bool:
        if t + 1e-9 < self.next_t[name]:
            return False
        period = 1.0 / rate
        self.next_t[name] = max(self.next_t[name] + period, t + 0.5 * period)
        return True

    def poll(self, x: np.ndarray) -> Samples:
        t = float(x[S_TIME])
        out = Samples()
        cfg = self.cfg
        if self._due("baro", t, cfg.baro.rate_hz):
            dt = t - self.last_t["baro"]
            self.last_t["baro"] = t
            self.baro_drift = random_walk(np.array([self.baro_drift]), cfg.baro.drift_rw, dt,
                                          self.streams["baro"].take(1))[0]
            s = baro_sample(t, self.home[2] - x[S_POS + 2], self.baro_drift, cfg.baro.offset_pa,
                            cfg.baro.noise_pa, self.streams["baro"].take(1)[0])
            out.baro = self.faults.apply("baro", s, BARO_VALUES)
        if self._due("mag", t, cfg.mag.rate_hz):
            s = mag_sample(t, x[S_QUAT:S_QUAT + 4], self.earth_field, self.mag_offset, self.mag_noise,
                           self.streams["mag"].take(3))
            out.mag = self.faults.apply("mag", s, MAG_VALUES)
        if cfg.rng.enabled and self._due("rng", t, cfg.rng.rate_hz):
            r = cfg.rng
            s = range_sample(t, x[S_QUAT:S_QUAT + 4], x[S_POS + 2], r.noise, r.min_m, r.max_m, r.ground_offset,
                             self.streams["rng"].take(1)[0])
            out.rng = self.faults.apply("rng", s, RNG_VALUES)
        if self._due("gnss", t, cfg.gnss.rate_hz):
            self.gnss_queue.append(self._gnss_fix(x, t))
        if self.gnss_queue and self.gnss_queue[0][G_TARR] <= t + 1e-9:
            fixes = []
            while self.gnss_queue and self.gnss_queue[0][G_TARR] <= t + 1e-9:
                fix = self.faults.apply("gnss", self.gnss_queue.popleft(), GNSS_VALUES)
                if fix is not None:
                    fixes.append(fix)
            out.gnss = fixes or None
        return out

    def _gnss_fix(self, x: np.ndarray, t: float) -> np.ndarray:
        """The fix valid at t (truth at t), delivered delay_s later; before lock: no fix."""
        gn = self.cfg.gnss
        s = self.streams["gnss"]
        dt = t - self.last_t["gnss"]
        self.last_t["gnss"] = t
        self.gnss_err = gauss_markov(self.gnss_err, self.gnss_sigma, gn.pos_gm_tau, dt, s.take(3))
        w = s.take(6)
        out = np.zeros(N_GNSS)
        out[G_T] = t
        out[G_TARR] = t + gn.delay_s
        white = (gn.pos_white_h, gn.pos_white_h, gn.pos_white_v)
        vn = (gn.vel_noise_h, gn.vel_noise_h, gn.vel_noise_v)
        ned = [x[S_POS + i] + self.gnss_err[i] + white[i] * w[i] for i in range(3)]
        for i in range(3):
            out[G_NED + i] = ned[i]
            out[G_VEL + i] = x[S_VEL + i] + vn[i] * w[3 + i]
        out[G_LAT], out[G_LON], out[G_ALT] = ned_to_global(self.home, ned)
        locked = t >= gn.lock_time_s
        out[G_FIX] = gn.fix_type if locked else 1  # 1 = GPS_FIX_TYPE_NO_FIX
        out[G_SATS] = gn.satellites if locked else 0
        out[G_HDOP], out[G_VDOP] = (gn.hdop, gn.vdop) if locked else (99.99, 99.99)
        # reported 1-sigma accuracies: horizontal DRMS and vertical RMS of the modelled error
        out[G_EPH] = math.sqrt(2 * (gn.pos_gm_sigma_h ** 2 + gn.pos_white_h ** 2)) if locked else 99.0
        out[G_EPV] = math.sqrt(gn.pos_gm_sigma_v ** 2 + gn.pos_white_v ** 2) if locked else 99.0
        out[G_SACC] = math.sqrt(2) * gn.vel_noise_h if locked else 99.0
        return out
