"""Topic names and channel conventions of a vfc MCAP log, shared by the writer, the readers and the plots.

The raw channels are the source of truth; everything else is derived from them (and can be rebuilt).
A log is written from one side of the link: the ground station's (`side = "gcs"`, the vehicle's frames
arrive on /mavlink/rx) or the vehicle's (`side = "vehicle"`, its own frames leave on /mavlink/tx).
"""

from __future__ import annotations

RAW_RX = "/mavlink/rx"
RAW_TX = "/mavlink/tx"
RAW_TOPICS = {"rx": RAW_RX, "tx": RAW_TX}

GPS = "/vehicle/gps"  # foxglove.LocationFix
TF = "/vehicle/tf"  # foxglove.FrameTransform map -> base_link (ENU world, FLU body)
POSE = "/vehicle/pose"  # foxglove.PoseInFrame in map, 10 Hz
LOG = "/vehicle/log"  # foxglove.Log from STATUSTEXT
MISSION = "/vehicle/mission"  # foxglove.GeoJSON: the planned route

# Internal channels written by the vehicle side (Recorder.write_internal); the plots use these keys.
TRUE_STATE = "/vfc/true_state"  # x, y, z (NED m), vx, vy, vz (m/s), roll, pitch, yaw (rad), p, q, r (rad/s)
SETPOINT = "/vfc/setpoint"  # x, y, z, vx, vy, vz, yaw
MOTORS = "/vfc/motors"  # omega: list of rotor speeds (rad/s)
POWER = "/vfc/power"  # power_w, energy_used_j, energy_left_j, capacity_j, voltage_v, current_a
LOAD = "/vfc/load"  # alpha, beta (rad), swing_deg
FAILURES = "/vfc/failures"  # one message per injected fault: unit, type, instance, source (plots mark them)
# on simulated sensors (vfc.estimator.record): the estimate beside TRUE_STATE, at the same times, with its
# 1-sigma (sd_x .. sd_vz, sd_att_n/e/d: the attitude error about north, east, down), biases and status;
# each innovation at its fusion horizon's time (kind, innovation, sd, test_ratio); each raw sample at its own
ESTIMATE = "/vfc/estimate"
INNOVATIONS = "/vfc/innovations"
SENSORS = ("imu", "baro", "mag", "gnss", "range")


def sensor_topic(sensor: str) -> str:
    """The channel of one sensor's raw samples (SENSORS): /vfc/sensors/imu, ..."""
    return f"/vfc/sensors/{sensor}"


PREFIX = "/mavlink/"


def decoded_topic(sysid: int, compid: int, name: str) -> str:
    """One decoded channel per sender and type, so heartbeats of different components never interleave."""
    return f"{PREFIX}{sysid}/{compid}/{name}"


def vehicle_direction(side: str) -> str:
    """Which raw channel holds the vehicle's own frames in a log written from `side`."""
    return "tx" if side == "vehicle" else "rx"
