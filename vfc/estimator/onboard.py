"""The vehicle side of sensing: the simulated sensors, the EKF, and what the autopilot reads from them.

`Flight.est()` asks `Sensing.update(x, tick)` once per control tick: at the IMU rate (the
rate loop's) it samples every sensor from the true state and runs the filter. The autopilot
then builds its estimate from the filter's output; the true state stays with the flight for
the trace, the logs and the reports. Parameters are re-read whenever one changes.
"""

from __future__ import annotations

import math

import numpy as np

from sim.layout import S_TIME
from sim.sensors import SensorConfig, Sensors
from sim.sensors.layout import G_ALT, G_EPH, G_EPV, G_FIX, G_HDOP, G_LAT, G_LON, G_SACC, G_SATS, G_VDOP, G_VEL

from .core import X_BG
from .ekf import GPS_FAIL_TEXT, Ekf
from .params import EkfParams
from .replay import feed


class Sensing:
    def __init__(self, cfg: SensorConfig, home, params, seed: int, gravity: float, imu_hz: float, physics_hz: float):
        self.cfg = cfg
        self.sensors = Sensors(cfg, home, seed=seed, gravity=gravity)
        self.ekf = Ekf(EkfParams.from_registry(params), home, gravity)
        self.params = params
        params.subscribe(lambda name, value: self._reread(name))
        self.imu_hz = imu_hz
        self.physics_hz = physics_hz
        self.count = 0
        self.next_tick = 0
        self.x_prev: np.ndarray | None = None
        self.fixes: list[np.ndarray] = []  # GNSS fixes delivered since the last update
        self.last_fix: np.ndarray | None = None

    def _reread(self, name: str) -> None:
        if name.startswith(("EKF2_", "VFC_EKF_")):
            self.ekf.set_params(EkfParams.from_registry(self.params))

    def update(self, x: np.ndarray, tick: int, landed: bool) -> None:
        """Sample the sensors and step the filter if an IMU sample is due at this tick."""
        if tick < self.next_tick:
            return
        self.count += 1
        self.next_tick = math.ceil(self.count * self.physics_hz / self.imu_hz - 1e-9)
        if self.x_prev is None or x[S_TIME] <= self.x_prev[S_TIME]:
            self.x_prev = x.copy()
            return
        self.ekf.landed = landed
        self.fixes.clear()
        feed(self.ekf, self.sensors, self.x_prev, x, self.fixes)
        if self.fixes:
            self.last_fix = self.fixes[-1]
        self.x_prev = x.copy()

    # ---- what the autopilot reads ------------------------------------------------------
    def state(self) -> tuple[tuple, tuple, tuple, tuple]:
        """(position NED, velocity NED, quaternion, bias-corrected body rates) of the output predictor."""
        e = self.ekf
        p, v, q = e.pos, e.vel, e.q
        return ((p[0], p[1], p[2]), (v[0], v[1], v[2]), (q[0], q[1], q[2], q[3]),
                (e.gyro[0], e.gyro[1], e.gyro[2]))

    def preflight_failure(self) -> str:
        """PX4's pre-flight message for the first estimator or GNSS check that fails, or ''."""
        st = self.ekf.status
        if not st.tilt_aligned:
            return "Preflight Fail: ekf2 missing data"
        if not st.yaw_aligned:
            return "Preflight Fail: no heading reference"
        flags = st.gps_fail_flags
        if flags:
            bit = (flags & -flags).bit_length() - 1
            return f"Preflight Fail: {GPS_FAIL_TEXT[bit]}"
        if not self.ekf.local_position_valid:
            return "Preflight Fail: Estimator not using GPS"
        return ""

    def gps_raw_int(self) -> tuple:
        """GPS_RAW_INT fields from the receiver's last fix, as PX4 fills them: eph/epv are HDOP/VDOP x 100,
        the metric accuracies go in h_acc/v_acc (mm) and vel_acc (mm/s); no fix yet: fix type 0."""
        f = self.last_fix
        t_us = int(round(self.x_prev[S_TIME] * 1e6)) if self.x_prev is not None else 0
        if f is None:
            return (t_us, 0, 0, 0, 0, 0xFFFF, 0xFFFF, 0xFFFF, 0xFFFF, 0, 0, 0, 0, 0, 0, 0)
        gs = math.hypot(f[G_VEL], f[G_VEL + 1])
        cog = int(round(math.degrees(math.atan2(f[G_VEL + 1], f[G_VEL])) % 360 * 100)) % 36000 if gs > 0.1 else 0xFFFF
        alt_mm = int(round(f[G_ALT] * 1000))
        return (t_us, int(f[G_FIX]), int(round(f[G_LAT] * 1e7)), int(round(f[G_LON] * 1e7)), alt_mm,
                min(int(round(f[G_HDOP] * 100)), 0xFFFE), min(int(round(f[G_VDOP] * 100)), 0xFFFE),
                min(int(gs * 100), 0xFFFE), cog, int(f[G_SATS]), alt_mm, int(round(f[G_EPH] * 1000)),
                int(round(f[G_EPV] * 1000)), int(round(f[G_SACC] * 1000)), 0, 0)

    @property
    def gyro_bias(self) -> np.ndarray:
        return self.ekf.X[X_BG:X_BG + 3]


SENSOR_NAMES = ("ideal", "rtk", "default")  # VFC_SENSORS values 0, 1, 2


def choose_profile(name: str | None, params, user_set=()) -> SensorConfig:
    """The run's sensor profile: `--sensors NAME` if given (written to VFC_SENSORS), else VFC_SENSORS.

    The profile's filter tuning (PROFILE_TUNING) is applied to every EKF parameter the user did
    not set. Raises sim.sensors.SensorProfileError (one line) for an unknown name.
    """
    from sim.sensors import SensorProfileError, profile

    from .params import PROFILE_TUNING

    if name is None:
        name = SENSOR_NAMES[int(params.get("VFC_SENSORS"))]
    elif name not in SENSOR_NAMES:
        raise SensorProfileError(f"unknown sensor profile {name!r} (choose from {', '.join(SENSOR_NAMES)})")
    params.set("VFC_SENSORS", SENSOR_NAMES.index(name))
    for pname, value in PROFILE_TUNING.get(name, {}).items():
        if pname not in user_set:
            params.set(pname, value)
    return profile(name)


def add_sensor_option(p) -> None:
    """The --sensors option of `vfc fly`, `vfc run` and `vfc demo`."""
    p.add_argument("--sensors", choices=SENSOR_NAMES, default=None, metavar="NAME",
                   help="sensor profile: ideal (perfect sensing, no estimator), rtk (RTK GNSS + range finder) "
                        "or default (u-blox GNSS, MEMS IMU, baro, compass) through the EKF "
                        "(default: parameter VFC_SENSORS, 0 = ideal)")
