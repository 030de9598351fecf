"""Sensor parameters and the three profiles (`ideal`, `rtk`, `default`).

Every figure is a field with the PX4 / ArduPilot-style parameter name it stands for in
its comment (SIM_* for the simulated hardware, as ArduPilot SITL and PX4 SIH name them),
SI units (gauss for the magnetic field, as PX4), and the source of its default.
Noise *densities* are per sqrt(Hz): a sample averaged over dt has sigma = density / sqrt(dt).
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace


@dataclass(frozen=True)
class ImuConfig:
    """MEMS IMU. Defaults: PX4 SITL Gazebo's ADIS16448 figures (gazebo_imu_plugin.h), range and
    resolution of the TDK ICM-42688-P that Pixhawk 6C/6X carry (datasheet: +-16 g, +-2000 dps, 16 bit)."""

    gyro_noise: float = 3.39e-4      # SIM_GYR_ND, rad/s/sqrt(Hz): Gazebo ADIS16448 2*35/3600/180*pi
    gyro_bias_rw: float = 3.88e-5    # SIM_GYR_BRW, rad/s^2/sqrt(Hz): Gazebo ADIS16448
    gyro_bias_init: float = 0.0087   # SIM_GYR_BIAS, rad/s, 1-sigma turn-on bias: Gazebo ADIS16448
    accel_noise: float = 4.0e-3      # SIM_ACC_ND, m/s^2/sqrt(Hz): Gazebo ADIS16448
    # vfc: Gazebo's 6e-3 m/s^3/sqrt(Hz) walk and 0.196 m/s^2 turn-on bias are an *uncalibrated* ADIS16448
    # (PX4-gazebo-models #81: "way too high"); these are the residuals after PX4's accel calibration.
    accel_bias_rw: float = 3.0e-4    # SIM_ACC_BRW, m/s^3/sqrt(Hz)
    accel_bias_init: float = 0.01    # SIM_ACC_BIAS, m/s^2, 1-sigma turn-on bias (1 mg)
    accel_range: float = 16 * 9.80665  # SIM_ACC_RANGE, m/s^2: ICM-42688-P +-16 g; clipped beyond
    gyro_range: float = 2000 * 0.017453292519943295  # SIM_GYR_RANGE, rad/s: ICM-42688-P +-2000 dps
    accel_lsb: float = 2 * 16 * 9.80665 / 65536  # m/s^2 per count (16 bit over +-16 g)
    gyro_lsb: float = 2 * 2000 * 0.017453292519943295 / 65536  # rad/s per count


@dataclass(frozen=True)
class BaroConfig:
    """Barometer: ISA troposphere (PX4 SensorBaroSim: T0 288.15 K, lapse 0.0065 K/m, p0 101325 Pa)."""

    rate_hz: float = 50.0            # SIM_BARO_RATE: MS5611 as PX4's driver runs it (D1/D2 at ~100 Hz)
    noise_pa: float = 1.2            # SIM_BARO_RND, Pa: MS5611 RMS resolution at OSR 4096 (0.012 mbar)
    offset_pa: float = 0.0           # SIM_BARO_OFF_P, Pa: PX4 SIH default
    drift_rw: float = 1.0e-3         # SIM_BARO_DRIFT, m/sqrt(s): vfc, slow thermal drift as a random walk


@dataclass(frozen=True)
class GnssConfig:
    """GNSS receiver. Defaults: u-blox NEO-M8N (datasheet: CEP 2.5 m, velocity 0.05 m/s; PX4 docs'
    typical M8 values eph 0.8 m, epv 1.5 m, 14 satellites, PDOP 1.0), at PX4's M8 rate of 5 Hz."""

    rate_hz: float = 5.0             # SIM_GPS1_HZ: ArduPilot SITL default 5
    delay_s: float = 0.11            # SIM_GPS1_LAG_MS / 1000: PX4 EKF2_GPS_DELAY default 110 ms (AP SITL 100)
    pos_gm_sigma_h: float = 0.5      # SIM_GPS1_PNSE_H, m per axis, correlated (Gauss-Markov) error
    pos_gm_sigma_v: float = 1.0      # SIM_GPS1_PNSE_V, m
    pos_gm_tau: float = 60.0         # SIM_GPS1_PTAU, s: Gazebo gps plugin kGpsCorrelationTime
    pos_white_h: float = 0.03        # SIM_GPS1_WNSE_H, m per axis, per fix (vfc: u-blox fixes jitter by cm)
    pos_white_v: float = 0.06        # SIM_GPS1_WNSE_V, m
    vel_noise_h: float = 0.05        # SIM_GPS1_VERR_H, m/s per axis: NEO-M8N datasheet
    vel_noise_v: float = 0.08        # SIM_GPS1_VERR_V, m/s: vfc, 1.5 x horizontal as PX4 SIH's vertical
    lock_time_s: float = 2.0         # SIM_GPS1_LCKTIME, s until the first 3D fix (hot start: NEO-M8N 1 s)
    fix_type: int = 3                # GPS_FIX_TYPE once locked: 3 = 3D
    satellites: int = 14             # SIM_GPS1_NUMSATS: PX4 docs' typical M8 figure (AP SITL 10)
    hdop: float = 0.7                # PX4 SIH
    vdop: float = 1.1                # PX4 SIH


@dataclass(frozen=True)
class MagConfig:
    """Magnetometer: World Magnetic Model field at home (pygeomag), rotated into the body frame."""

    rate_hz: float = 50.0            # SIM_MAG_RATE: PX4 SensorMagSim 20 ms
    # SIM_MAG_RND, G per axis. vfc: a calibrated external compass (the IST8310 of Holybro's M8N/M9N GPS
    # modules, ~0.5 uT RMS after PX4's 10-sample driver averaging); PX4 SensorMagSim uses (0.02, 0.02, 0.03)
    noise: tuple[float, float, float] = (0.005, 0.005, 0.0075)
    offset: tuple[float, float, float] = (0.0, 0.0, 0.0)  # SIM_MAG_OFFSET_X/Y/Z, G hard iron: PX4 SIH 0
    epoch: float = 2026.0            # decimal year for the WMM (the sim has no calendar)


@dataclass(frozen=True)
class RangeConfig:
    """Downward range finder: Garmin LIDAR-Lite v3HP (datasheet: 0.05-40 m, +-2.5 cm above 2 m)."""

    enabled: bool = False
    rate_hz: float = 50.0            # SIM_RNG_RATE: PX4 SIH's 50 Hz
    noise: float = 0.01              # SIM_RNG_RND, m 1-sigma
    min_m: float = 0.05              # SIM_RNG_MIN, m
    max_m: float = 40.0              # SIM_RNG_MAX, m
    ground_offset: float = 0.1       # reading on the ground, m (PX4 EKF2_MIN_RNG default 0.1)


@dataclass(frozen=True)
class SensorConfig:
    """A whole sensor set. `ideal` means perfect sensing: no sensor is sampled at all."""

    name: str = "default"
    ideal: bool = False
    imu: ImuConfig = field(default_factory=ImuConfig)
    baro: BaroConfig = field(default_factory=BaroConfig)
    gnss: GnssConfig = field(default_factory=GnssConfig)
    mag: MagConfig = field(default_factory=MagConfig)
    rng: RangeConfig = field(default_factory=RangeConfig)


# RTK: u-blox ZED-F9P (datasheet: RTK 0.01 m + 1 ppm CEP, velocity 0.05 m/s, up to 20 Hz; 10 Hz as
# PX4's driver sets it), plus the downward range finder.
_RTK_GNSS = GnssConfig(rate_hz=10.0, pos_gm_sigma_h=0.008, pos_gm_sigma_v=0.015, pos_white_h=0.004,
                       pos_white_v=0.008, fix_type=6, satellites=24,
                       hdop=0.6, vdop=0.9)

PROFILES: dict[str, SensorConfig] = {
    "ideal": SensorConfig(name="ideal", ideal=True),
    "rtk": SensorConfig(name="rtk", gnss=_RTK_GNSS, rng=RangeConfig(enabled=True)),
    "default": SensorConfig(name="default"),
}


class SensorProfileError(ValueError):
    """An unknown profile name; str() is one line."""


def profile(name: str, **changes) -> SensorConfig:
    """The named profile, optionally with whole sub-configs replaced (e.g. gnss=GnssConfig(...))."""
    try:
        cfg = PROFILES[name]
    except KeyError:
        raise SensorProfileError(f"unknown sensor profile {name!r} (choose from {', '.join(PROFILES)})") from None
    return replace(cfg, **changes) if changes else cfg
