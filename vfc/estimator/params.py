"""The estimator's parameters: PX4 EKF2 names, units and defaults where they fit.

EKF2's defaults are tuned for real airframes (vibration, unmodelled errors); vfc's are the
simulated `default` sensors' own figures, so the filter's reported uncertainty is honest
(tests/test_estimator_ekf.py checks its consistency). Each deviation says "vfc:" and gives
PX4's default. Process noises keep EKF2's convention: a standard deviation in the unit per
sample at the filter rate EKF2_PREDICT_US (variance per step = (sigma * dt)^2), so a white
noise density n per sqrt(Hz) corresponds to sigma = n / sqrt(dt).
"""

from __future__ import annotations

from dataclasses import dataclass, fields


@dataclass(frozen=True)
class EkfParams:
    EKF2_PREDICT_US: float = 10000.0   # us, PX4 default (100 Hz covariance prediction)
    EKF2_GYR_NOISE: float = 3.5e-3     # rad/s; vfc: PX4 0.015. Sim gyro 3.39e-4 rad/s/sqrt(Hz) / sqrt(0.01 s)
    EKF2_ACC_NOISE: float = 0.042      # m/s^2; vfc: PX4 0.35. Sim accel 4e-3 m/s^2/sqrt(Hz) / sqrt(0.01 s)
    EKF2_GYR_B_NOISE: float = 4.0e-4   # rad/s^2; vfc: PX4 0.001. Sim walk 3.88e-5 rad/s^2/sqrt(Hz) / 0.1
    EKF2_ACC_B_NOISE: float = 3.0e-3   # m/s^3, PX4 default (= sim walk 3e-4 m/s^3/sqrt(Hz) / 0.1)
    EKF2_GBIAS_INIT: float = 0.01      # rad/s; vfc: PX4 0.1. Sim turn-on gyro bias 0.0087 rad/s
    EKF2_ABIAS_INIT: float = 0.012     # m/s^2; vfc: PX4 0.2. Sim turn-on accel bias 0.01 + 20 % (NEES-tested margin)
    EKF2_ANGERR_INIT: float = 0.1      # rad, PX4 default (yaw; tilt starts from EKF2_ABIAS_INIT / g)
    EKF2_GYR_B_LIM: float = 0.15       # rad/s, PX4 default
    EKF2_ABL_LIM: float = 0.4          # m/s^2, PX4 default
    EKF2_GPS_DELAY: float = 110.0      # ms, PX4 default (stable name; main calls it SENS_GPS0_DELAY)
    EKF2_GPS_P_NOISE: float = 0.03     # m, white part per fix; vfc: PX4 0.5 (PX4 has no bias state)
    EKF2_GPS_V_NOISE: float = 0.05     # m/s; vfc: PX4 0.3. NEO-M8N datasheet velocity accuracy
    EKF2_GPS_P_GATE: float = 5.0       # SD, PX4 default
    EKF2_GPS_V_GATE: float = 5.0       # SD, PX4 default
    VFC_EKF_GPSB_SD: float = 0.5       # m, 1-sigma of the receiver's slowly wandering error (vertical 2x)
    VFC_EKF_GPSB_TAU: float = 60.0     # s, its correlation time
    EKF2_BARO_NOISE: float = 0.11      # m; vfc: PX4 3.5. MS5611 1.2 Pa RMS at ~11.5 Pa/m
    EKF2_BARO_GATE: float = 5.0        # SD, PX4 default
    VFC_EKF_BARO_BRW: float = 1.0e-3   # m/sqrt(s), the baro offset's random walk (sim SIM_BARO_DRIFT)
    EKF2_MAG_NOISE: float = 0.0055     # gauss; vfc: PX4 0.05. The sim compass's 0.005 G per axis + 10 %
    EKF2_HDG_GATE: float = 2.6         # SD, PX4 default
    EKF2_RNG_NOISE: float = 0.01       # m; vfc: PX4 0.1. LIDAR-Lite v3HP
    EKF2_RNG_GATE: float = 5.0         # SD, PX4 default
    EKF2_MIN_RNG: float = 0.1          # m, range reading on the ground, PX4 default
    EKF2_RNG_A_HMAX: float = 5.0       # m, use the range finder below this height, PX4 default
    EKF2_REQ_GPS_H: float = 5.0        # s; vfc: PX4 10 (SITL rcS 0.5): GNSS checks pass within 10 s of start
    EKF2_GPS_CHECK: int = 511          # bits 0-8 (sats, PDOP, EPH, EPV, sacc, h/v drift, h/v speed); PX4 1023
    EKF2_REQ_NSATS: int = 6            # PX4 default
    EKF2_REQ_PDOP: float = 2.5         # PX4 default
    EKF2_REQ_EPH: float = 3.0          # m, PX4 default
    EKF2_REQ_EPV: float = 5.0          # m, PX4 default
    EKF2_REQ_SACC: float = 0.5         # m/s, PX4 default
    EKF2_REQ_HDRIFT: float = 0.1       # m/s, PX4 default
    EKF2_REQ_VDRIFT: float = 0.2       # m/s, PX4 default
    EKF2_NOAID_TOUT: float = 5.0       # s without GNSS before horizontal navigation is invalid, PX4 default

    @classmethod
    def from_registry(cls, params) -> "EkfParams":
        """Current values from the parameter registry (names absent from it keep the defaults)."""
        kw = {}
        for f in fields(cls):
            try:
                kw[f.name] = type(f.default)(params.get(f.name))
            except (KeyError, LookupError):
                pass
        return cls(**kw)


# Filter tuning that goes with a sensor profile (a user does the same when fitting RTK)
PROFILE_TUNING: dict[str, dict[str, float]] = {
    "default": {},
    "rtk": {"EKF2_GPS_P_NOISE": 0.004, "VFC_EKF_GPSB_SD": 0.008, "EKF2_GPS_V_NOISE": 0.05},
}
