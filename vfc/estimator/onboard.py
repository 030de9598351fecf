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
        feed(self.ekf, self.sensors, self.x_prev, x)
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
