"""sim.sensors: simulated IMU, barometer, GNSS, magnetometer and range finder (pure, seeded, fault hook)."""

from .config import (
    PROFILES, BaroConfig, GnssConfig, ImuConfig, MagConfig, RangeConfig, SensorConfig, SensorProfileError, profile,
)
from .faults import Fault, FaultTable
from .suite import Samples, Sensors, earth_field, ned_to_global

__all__ = ["PROFILES", "BaroConfig", "GnssConfig", "ImuConfig", "MagConfig", "RangeConfig", "SensorConfig",
           "SensorProfileError", "profile", "Fault", "FaultTable", "Samples", "Sensors", "earth_field",
           "ned_to_global"]
