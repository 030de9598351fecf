"""The autopilot's parameter definitions, in their fixed MAVLink index order.

Names, types, units, ranges and defaults are PX4's (looked up in PX4-Autopilot's
module.yaml / *_params.c files) wherever the concept matches, so QGroundControl,
MAVSDK and PX4 habits carry over. Deviations are marked with a "vfc:" comment:
either the vehicle needs another value, or PX4 gives no bound and vfc needs a
finite one to range-check against. Names starting with VFC_ have no PX4
equivalent. Never reorder or remove entries at run time: a ground station keeps
the index it learned at connect time; appending is safe.
"""

from __future__ import annotations

import math
import re
from collections.abc import Mapping
from dataclasses import dataclass, field
from types import MappingProxyType
from typing import Literal

ParamType = Literal["INT32", "REAL32"]

INT32_MIN = -(2**31)
INT32_MAX = 2**31 - 1
NAME_MAX_LEN = 16  # MAVLink param_id is char[16], not NUL-terminated when full

_NAME_RE = re.compile(r"[A-Z][A-Z0-9_]*")


@dataclass(frozen=True)
class ParamDef:
    """One parameter's metadata; validated on creation so a bad table fails at import."""

    name: str
    type: ParamType
    default: float
    min: float
    max: float
    unit: str
    description: str
    values: Mapping[int, str] = field(default_factory=dict, hash=False)

    def __post_init__(self) -> None:
        if len(self.name) > NAME_MAX_LEN or not _NAME_RE.fullmatch(self.name):
            raise ValueError(f"{self.name!r}: name must be PX4 style and at most {NAME_MAX_LEN} chars")
        if self.type not in ("INT32", "REAL32"):
            raise ValueError(f"{self.name}: type must be INT32 or REAL32, not {self.type!r}")
        if not self.description or "\n" in self.description:
            raise ValueError(f"{self.name}: description must be one non-empty line")
        numbers = (self.default, self.min, self.max)
        if not all(math.isfinite(n) for n in numbers):
            raise ValueError(f"{self.name}: default, min and max must be finite")
        if self.type == "INT32":
            if not all(float(n).is_integer() and INT32_MIN <= n <= INT32_MAX for n in numbers):
                raise ValueError(f"{self.name}: INT32 default, min and max must be int32 integers")
            cast = int
        else:
            if self.values:
                raise ValueError(f"{self.name}: only INT32 parameters can be enums")
            cast = float
        for attr in ("default", "min", "max"):
            object.__setattr__(self, attr, cast(getattr(self, attr)))
        if not self.min <= self.default <= self.max:
            raise ValueError(f"{self.name}: default {self.default} outside [{self.min}, {self.max}]")
        if self.values:
            if any(not self.min <= k <= self.max for k in self.values):
                raise ValueError(f"{self.name}: enum values outside [{self.min}, {self.max}]")
            if self.default not in self.values:
                raise ValueError(f"{self.name}: default {self.default} is not an enum value")
        object.__setattr__(self, "values", MappingProxyType(dict(self.values)))


def _real(name: str, default: float, lo: float, hi: float, unit: str, text: str) -> ParamDef:
    return ParamDef(name, "REAL32", default, lo, hi, unit, text)


def _int(
    name: str,
    default: int,
    lo: int,
    hi: int,
    unit: str,
    text: str,
    values: Mapping[int, str] | None = None,
) -> ParamDef:
    return ParamDef(name, "INT32", default, lo, hi, unit, text, values or {})


_BOOL = {0: "Disabled", 1: "Enabled"}
_RC_CHANNEL = {0: "Unassigned", **{i: f"Channel {i}" for i in range(1, 19)}}
_FLIGHT_MODE = {
    -1: "Unassigned",
    0: "Manual",
    1: "Altitude",
    2: "Position",
    3: "Mission",
    4: "Hold",
    5: "Return",
    6: "Acro",
    7: "Offboard",
    8: "Stabilized",
    10: "Takeoff",
    11: "Land",
    12: "Follow Me",
    13: "Precision Land",
}
_MAV_TYPE = {
    0: "Generic micro air vehicle",
    1: "Fixed wing aircraft",
    2: "Quadrotor",
    3: "Coaxial helicopter",
    4: "Normal helicopter with tail rotor",
    7: "Airship, controlled",
    8: "Free balloon, uncontrolled",
    10: "Ground rover",
    11: "Surface vessel, boat, ship",
    12: "Submarine",
    13: "Hexarotor",
    14: "Octorotor",
    15: "Tricopter",
    19: "VTOL Two-rotor Tailsitter",
    20: "VTOL Quad-rotor Tailsitter",
    21: "VTOL Tiltrotor",
    22: "VTOL Standard",
    23: "VTOL Tailsitter",
}

# Hand-aligned for reading; keep the formatter away.
# fmt: off
PARAMS: tuple[ParamDef, ...] = (
    # --- System and identity (QGC Airframe page; MAVLink identity) ---
    _int("SYS_AUTOSTART", 4001, 0, 9999999, "",  # vfc: PX4 0; 4001 = x500 quad, QGC Airframe page complete
         "Airframe autostart script id; non-zero tells QGC the airframe is set up"),
    _int("SYS_AUTOCONFIG", 0, 0, 1, "",
         "Reset parameters to airframe defaults on next start",
         {0: "Keep parameters", 1: "Reset parameters to airframe defaults"}),
    _int("SYS_HITL", 0, -1, 2, "",
         "Boot in hardware-in-the-loop or simulation-in-hardware mode",
         {-1: "external HITL", 0: "HITL and SIH disabled", 1: "HITL enabled", 2: "SIH enabled"}),
    _int("SYS_HAS_MAG", 1, 0, 4, "",  # vfc: PX4 gives no max; 4 = number of CAL_MAGn slots
         "Number of magnetometers required for the preflight check (0 = none)"),
    _real("SYS_VEHICLE_RESP", -0.4, -1.0, 1.0, "",
          "Overall responsiveness; above 0 it overrides acceleration and jerk limits, below 0 is ignored"),
    _int("MAV_SYS_ID", 1, 1, 250, "", "MAVLink system id of this vehicle"),
    _int("MAV_TYPE", 2, 0, 23, "",  # vfc: PX4 0, set to 2 by the quadrotor airframe
         "MAVLink airframe type sent in HEARTBEAT", _MAV_TYPE),
    _int("PD_GRIPPER_EN", 0, 0, 1, "",  # PX4 1.14-1.16; 1.17 replaced it with PD_GRIPPER_TYPE
         "Enable the payload gripper", _BOOL),
    # --- Mission and navigator ---
    _real("MIS_TAKEOFF_ALT", 2.5, 0.0, 80.0, "m",  # vfc: max is PX4's older bound; PX4 main has none
          "Default take-off altitude above home when a mission does not give one"),
    _real("MIS_DIST_1WP", 10000.0, -1.0, 100000.0, "m",
          "Warn if the first waypoint is farther than this from home; 0 or less disables"),
    _real("MIS_YAW_TMT", -1.0, -1.0, 20.0, "s",
          "How long to wait for a forced waypoint heading before moving on; -1 disables"),
    _real("MIS_YAW_ERR", 12.0, 0.0, 90.0, "deg",
          "Heading error below which a waypoint's heading counts as reached"),
    _real("NAV_ACC_RAD", 10.0, 0.05, 200.0, "m",
          "Horizontal acceptance radius of a waypoint unless the item sets its own"),
    _real("NAV_MC_ALT_RAD", 0.8, 0.05, 200.0, "m",
          "Altitude acceptance radius of a multicopter waypoint"),
    _real("NAV_LOITER_RAD", 80.0, -10000.0, 10000.0, "m",
          "Default loiter radius (fixed-wing); negative loiters counter-clockwise"),
    # --- Multicopter position control: limits and autonomous speeds ---
    _real("MPC_XY_CRUISE", 5.0, 0.1, 20.0, "m/s",  # vfc: PX4 min 3; the seed missions fly at 0.5-1 m/s
         
          "Default horizontal speed in missions, RTL and goto unless an item sets one"),
    _real("MPC_XY_VEL_MAX", 12.0, 0.0, 20.0, "m/s",
          "Absolute maximum horizontal speed in every velocity-controlled mode"),
    _real("MPC_Z_VEL_MAX_UP", 3.0, 0.5, 8.0, "m/s",
          "Absolute maximum climb rate in climb-rate controlled modes"),
    _real("MPC_Z_VEL_MAX_DN", 1.5, 0.5, 4.0, "m/s",
          "Absolute maximum descent rate in climb-rate controlled modes"),
    _real("MPC_Z_V_AUTO_UP", 3.0, 0.5, 8.0, "m/s", "Climb rate in autonomous modes"),
    _real("MPC_Z_V_AUTO_DN", 1.5, 0.5, 4.0, "m/s", "Descent rate in autonomous modes"),
    _real("MPC_LAND_SPEED", 0.7, 0.01, 4.0, "m/s",  # vfc: PX4 min 0.6, no max; max = MPC_Z_VEL_MAX_DN's
          "Final landing descent rate; vfc allows down to 0.01 m/s as the seed mission lands at <= 1 cm/s"),
    _real("MPC_LAND_ALT1", 10.0, 0.0, 122.0, "m",
          "Below this height the descent rate ramps down towards MPC_LAND_SPEED"),
    _real("MPC_LAND_ALT2", 5.0, 0.0, 122.0, "m",
          "Below this height the descent rate is MPC_LAND_SPEED"),
    _real("MPC_TKO_SPEED", 1.5, 1.0, 5.0, "m/s", "Take-off climb rate"),
    _real("MPC_ACC_HOR", 3.0, 2.0, 15.0, "m/s^2", "Horizontal acceleration limit in autonomous modes"),
    _real("MPC_ACC_UP_MAX", 4.0, 2.0, 15.0, "m/s^2", "Upward acceleration limit in climb-rate controlled modes"),
    _real("MPC_ACC_DOWN_MAX", 3.0, 2.0, 15.0, "m/s^2",
          "Downward acceleration limit in climb-rate controlled modes"),
    _real("MPC_JERK_AUTO", 4.0, 1.0, 80.0, "m/s^3",
          "Jerk limit in autonomous modes; lower is smoother but less agile"),
    _real("MPC_TILTMAX_AIR", 45.0, 20.0, 89.0, "deg", "Maximum tilt in velocity or acceleration controlled modes"),
    _real("MPC_THR_HOVER", 0.5, 0.1, 0.8, "norm",
          "Collective thrust needed to hover (acc -> thrust scale); vfc sets the airframe's at start"),
    _real("MPC_THR_MIN", 0.12, 0.05, 0.5, "norm",
          "Minimum collective thrust in climb-rate controlled modes, keeps torque authority"),
    _real("MPC_THR_MAX", 1.0, 0.0, 1.0, "norm", "Maximum collective thrust in climb-rate controlled modes"),
    _real("MPC_MAN_Y_MAX", 150.0, 0.0, 400.0, "deg/s", "Maximum yaw rate commanded by the sticks"),
    _real("MPC_YAWRAUTO_MAX", 60.0, 5.0, 360.0, "deg/s", "Maximum yaw rate in autonomous modes"),
    # --- Multicopter position control: gains ---
    _real("MPC_XY_P", 0.95, 0.0, 2.0, "", "Horizontal position gain: corrective velocity (m/s) per metre of error"),
    _real("MPC_Z_P", 1.0, 0.1, 1.5, "", "Vertical position gain: corrective velocity (m/s) per metre of error"),
    _real("MPC_XY_VEL_P_ACC", 1.8, 1.2, 5.0, "",
          "Horizontal velocity P gain: acceleration (m/s^2) per m/s of error"),
    _real("MPC_XY_VEL_I_ACC", 0.4, 0.0, 60.0, "",
          "Horizontal velocity I gain: acceleration (m/s^2) per metre of integrated error"),
    _real("MPC_XY_VEL_D_ACC", 0.2, 0.1, 2.0, "",
          "Horizontal velocity D gain: acceleration (m/s^2) per m/s^2 of error rate"),
    _real("MPC_Z_VEL_P_ACC", 4.0, 2.0, 15.0, "", "Vertical velocity P gain: acceleration (m/s^2) per m/s of error"),
    _real("MPC_Z_VEL_I_ACC", 2.0, 0.2, 3.0, "",
          "Vertical velocity I gain: acceleration (m/s^2) per metre of integrated error"),
    _real("MPC_Z_VEL_D_ACC", 0.0, 0.0, 2.0, "",
          "Vertical velocity D gain: acceleration (m/s^2) per m/s^2 of error rate"),
    # --- Multicopter attitude control ---
    _real("MC_ROLL_P", 4.0, 0.0, 12.0, "", "Roll attitude gain: desired roll rate (rad/s) per radian of error"),
    _real("MC_PITCH_P", 4.0, 0.0, 12.0, "", "Pitch attitude gain: desired pitch rate (rad/s) per radian of error"),
    _real("MC_YAW_P", 2.8, 0.0, 5.0, "", "Yaw attitude gain: desired yaw rate (rad/s) per radian of error"),
    _real("MC_ROLLRATE_MAX", 220.0, 0.0, 1800.0, "deg/s", "Roll rate limit outside acro mode"),
    _real("MC_PITCHRATE_MAX", 220.0, 0.0, 1800.0, "deg/s", "Pitch rate limit outside acro mode"),
    _real("MC_YAWRATE_MAX", 200.0, 0.0, 1800.0, "deg/s", "Yaw rate limit outside acro mode"),
    # --- Multicopter rate control (outputs are normalized torque, so the I and D maxima
    # PX4 leaves open are bounded here: vfc's bounds) ---
    _real("MC_ROLLRATE_P", 0.15, 0.01, 0.5, "", "Roll rate P gain: normalized torque per rad/s of error"),
    _real("MC_ROLLRATE_I", 0.2, 0.0, 1.5, "",  # vfc: PX4 gives no max
          "Roll rate I gain; trims out thrust imbalance and centre-of-gravity offset"),
    _real("MC_ROLLRATE_D", 0.003, 0.0, 0.01, "", "Roll rate D gain; damps fast oscillations"),
    _real("MC_PITCHRATE_P", 0.15, 0.01, 0.6, "", "Pitch rate P gain: normalized torque per rad/s of error"),
    _real("MC_PITCHRATE_I", 0.2, 0.0, 1.5, "",  # vfc: PX4 gives no max
          "Pitch rate I gain; trims out thrust imbalance and centre-of-gravity offset"),
    _real("MC_PITCHRATE_D", 0.003, 0.0, 0.01, "",  # vfc: PX4 gives no max; roll's 0.01
          "Pitch rate D gain; damps fast oscillations"),
    _real("MC_YAWRATE_P", 0.6, 0.0, 0.6, "",  # vfc: PX4 0.2; the F450's real yaw torque (k_Q = CP/FM, a third of seed 001's k_drag) needs 3x
          "Yaw rate P gain: normalized torque per rad/s of error"),
    _real("MC_YAWRATE_I", 0.1, 0.0, 1.5, "",  # vfc: PX4 gives no max
          "Yaw rate I gain; trims out a steady yaw torque imbalance"),
    _real("MC_YAWRATE_D", 0.0, 0.0, 0.01, "",  # vfc: PX4 gives no max; roll's 0.01
          "Yaw rate D gain; damps fast oscillations"),
    _real("MC_RR_INT_LIM", 0.3, 0.0, 1.0, "",  # vfc: PX4 gives no max; torque saturates at 1
          "Roll rate integrator limit (normalized torque)"),
    _real("MC_PR_INT_LIM", 0.3, 0.0, 1.0, "",  # vfc: PX4 gives no max; torque saturates at 1
          "Pitch rate integrator limit (normalized torque)"),
    _real("MC_YR_INT_LIM", 0.3, 0.0, 1.0, "",  # vfc: PX4 gives no max; torque saturates at 1
          "Yaw rate integrator limit (normalized torque)"),
    # --- vfc only: no PX4 equivalent ---
    _real("VFC_SLUNG_DAMP", 0.0, 0.0, 12.0, "1/s",  # vfc: narrowed from 20: above ~14 it couples with the position loop into a growing swing
          "vfc only: acceleration (m/s^2) per m/s of the load's swing velocity; 0 = off; max 12: stable range"),
    _real("VFC_POS_TANH_S", 0.0, 0.0, 10.0, "1/m",
          "vfc only: seed 000's tanh sigma, P = MPC_XY_P*tanh(sigma*e)/sigma; 0 = linear P as PX4"),
    # --- Commander: arming, disarming, failsafes ---
    _real("COM_DISARM_LAND", 2.0, -1.0, 20.0, "s",  # vfc: bounds are PX4's older ones; PX4 main has none
          "Disarm this long after landing is detected; 0 or less disables"),
    _real("COM_DISARM_PRFLT", 10.0, -1.0, 60.0, "s",  # vfc: PX4 gives no bounds
          "Disarm if not taken off this long after arming; negative disables"),
    _int("COM_DL_LOSS_T", 10, 5, 300, "s", "Seconds without a GCS heartbeat before the data link counts as lost"),
    _int("NAV_DLL_ACT", 0, 0, 6, "", "Failsafe action when the GCS data link is lost",
         {0: "Disabled", 1: "Hold mode", 2: "Return mode", 3: "Land mode", 5: "Terminate", 6: "Disarm"}),
    _real("COM_RC_LOSS_T", 0.5, 0.0, 35.0, "s", "Seconds without stick input before manual control counts as lost"),
    _int("NAV_RCL_ACT", 2, 1, 6, "", "Failsafe action when manual control (RC or joystick) is lost",
         {1: "Hold mode", 2: "Return mode", 3: "Land mode", 5: "Terminate", 6: "Disarm"}),
    _int("COM_RC_IN_MODE", 1, 0, 8, "",  # vfc: PX4 3; 1 needs no RC, so QGC's Radio page is complete
         "Manual control source: RC receiver, MAVLink joystick, both or none",
         {0: "RC only", 1: "MAVLink only", 2: "RC or MAVLink with fallback", 3: "RC or MAVLink keep first",
          4: "Disable manual control", 5: "Prio: RC > MAVL 1 > MAVL 2", 6: "Prio: MAVL 1 > MAVL 2 > RC",
          7: "Prio: RC > MAVL 2 > MAVL 1", 8: "Prio: MAVL 2 > MAVL 1 > RC"}),
    _int("COM_LOW_BAT_ACT", 3, 0, 3, "",  # vfc: PX4 0; return at critical, land at emergency
         "Action at critical and emergency battery levels",
         {0: "Warning", 2: "Land mode", 3: "Return at critical level, land at emergency level"}),
    _int("COM_ARM_WO_GPS", 1, 0, 2, "", "Whether arming is allowed without GNSS for modes that need a position",
         {0: "Deny arming", 1: "Allow arming (with warning)", 2: "Allow arming (no warning)"}),
    _real("COM_ARM_BAT_MIN", -1.0, -1.0, 0.9, "norm",
          "Battery level below which arming is refused; negative means BAT_CRIT_THR"),
    _int("COM_POS_FS_DELAY", 1, 1, 100, "s",  # PX4 up to 1.13 (gone from PX4 main)
         "Seconds position checks must fail before the position-loss failsafe starts"),
    _real("COM_OF_LOSS_T", 1.0, 0.0, 60.0, "s", "Seconds without offboard set-points before offboard counts as lost"),
    _int("COM_OBL_RC_ACT", 0, 0, 7, "", "Failsafe action when offboard control is lost",
         {0: "Position mode", 1: "Altitude mode", 2: "Stabilized", 3: "Return mode", 4: "Land mode",
          5: "Hold mode", 6: "Terminate", 7: "Disarm"}),
    *(_int(f"COM_FLTMODE{i}", -1, -1, 13, "", f"Flight mode for slot {i} of the mode switch", _FLIGHT_MODE)
      for i in range(1, 7)),
    # --- Battery ---
    _real("BAT_LOW_THR", 0.15, 0.12, 0.4, "norm", "Remaining charge reported as low; must be above BAT_CRIT_THR"),
    _real("BAT_CRIT_THR", 0.07, 0.05, 0.1, "norm",
          "Remaining charge reported as critical (commonly triggers return)"),
    _real("BAT_EMERGEN_THR", 0.05, 0.03, 0.07, "norm",
          "Remaining charge reported as emergency (commonly triggers landing)"),
    _int("BAT1_N_CELLS", 3, 1, 16, "",  # vfc: PX4 0 (unset); the seed F450 flies a 3S 11.1 V pack
         "Number of cells in series in battery 1", {i: f"{i}S Battery" for i in range(1, 17)}),
    _real("BAT1_V_CHARGED", 4.05, 3.0, 4.5, "V",  # vfc: PX4 gives no bounds
          "Cell voltage of a full battery 1 under a mild load"),
    _real("BAT1_V_EMPTY", 3.6, 2.5, 4.2, "V",  # vfc: PX4 gives no bounds
          "Cell voltage at which battery 1 counts as empty under load"),
    _real("BAT1_CAPACITY", 1500.0, -1.0, 100000.0, "mAh",  # vfc: PX4 -1 (unknown); the seed's 1.5 Ah pack
          "Capacity of battery 1; -1 if unknown"),
    _int("BAT1_SOURCE", 0, -1, 2, "", "Where battery 1 readings come from",
         {-1: "Disabled", 0: "Power Module", 1: "External", 2: "ESCs"}),
    # --- Return mode ---
    _real("RTL_RETURN_ALT", 5.0, 0.0, 150.0, "m",  # vfc: PX4 60; a small-field default; max is PX4's older bound
          "Minimum altitude above home for the flight back in Return mode"),
    _real("RTL_DESCEND_ALT", 2.0, 0.0, 100.0, "m",  # vfc: PX4 30; a small-field default
          "Altitude above home to descend to and wait at before landing"),
    _real("RTL_LAND_DELAY", 0.0, -1.0, 300.0, "s",  # vfc: max is PX4's older bound
          "Wait at RTL_DESCEND_ALT before landing; -1 loiters there and never lands"),
    # --- Geofence ---
    _int("GF_ACTION", 2, 0, 5, "", "Action when the geofence is breached",
         {0: "None", 1: "Warning", 2: "Hold mode", 3: "Return mode", 4: "Terminate", 5: "Land mode"}),
    _real("GF_MAX_HOR_DIST", 0.0, 0.0, 10000.0, "m", "Maximum horizontal distance from home; 0 disables"),
    _real("GF_MAX_VER_DIST", 0.0, 0.0, 10000.0, "m", "Maximum vertical distance from home; 0 disables"),
    _int("GF_SOURCE", 0, 0, 1, "", "Position source checked against the geofence", {0: "GPOS", 1: "GPS"}),
    # --- Radio mapping (QGC Radio page) ---
    *(_int(f"RC_MAP_{axis}", 0, 0, 18, "", f"RC channel for {text}; 0 = unassigned", _RC_CHANNEL)
      for axis, text in (("ROLL", "roll"), ("PITCH", "pitch"), ("YAW", "yaw"), ("THROTTLE", "throttle"),
                         ("FLAPS", "flaps"), ("AUX1", "AUX1 passthrough"), ("AUX2", "AUX2 passthrough"),
                         ("FLTMODE", "single-channel flight mode selection"))),
    # --- Sensor calibration ids (QGC Sensors page: non-zero means calibrated). PX4
    # defaults 0 and gives no bounds; device ids are 32 raw bits, so the whole int32
    # range is allowed (vfc). The values are the simulated sensors' ids. ---
    _int("CAL_GYRO0_ID", 1310988, INT32_MIN, INT32_MAX, "", "Device id of the gyro that calibration 0 belongs to"),
    _int("CAL_ACC0_ID", 1310988, INT32_MIN, INT32_MAX, "",
         "Device id of the accelerometer that calibration 0 belongs to"),
    _int("CAL_MAG0_ID", 197388, INT32_MIN, INT32_MAX, "",
         "Device id of the magnetometer that calibration 0 belongs to"),
    _int("CAL_MAG1_ID", 197644, INT32_MIN, INT32_MAX, "",
         "Device id of the magnetometer that calibration 1 belongs to"),
    _int("CAL_MAG2_ID", 197900, INT32_MIN, INT32_MAX, "",
         "Device id of the magnetometer that calibration 2 belongs to"),
    # --- Land detector: total flight time, shown by QGC's hobbs meter ---
    _int("LND_FLIGHT_T_HI", 0, 0, INT32_MAX, "", "Total flight time in microseconds, upper 32 bits"),
    _int("LND_FLIGHT_T_LO", 0, INT32_MIN, INT32_MAX, "",  # vfc: raw low 32 bits, may read negative
         "Total flight time in microseconds, lower 32 bits"),
    # --- Manual (stick) modes ---
    _real("MPC_VEL_MANUAL", 10.0, 3.0, 20.0, "m/s", "Horizontal speed at full stick in Position mode"),
    _real("MPC_MAN_TILT_MAX", 35.0, 1.0, 90.0, "deg", "Tilt at full stick in Altitude mode"),
    _real("MC_YAW_WEIGHT", 0.4, 0.0, 1.0, "",
          "Yaw against roll/pitch priority in the attitude error; MC_YAW_P is divided by it (no gain effect)"),
    # --- Multicopter position control: thrust saturation ---
    _real("MPC_THR_XY_MARG", 0.3, 0.0, 0.5, "norm",
          "Horizontal thrust kept in reserve when the vertical thrust saturates (vertical priority)"),
)
# fmt: on

# --- Sensing and estimation (issue 8): the sensor profile and EKF2's parameters, appended in
# their own block. Defaults come from vfc.estimator.params.EkfParams (deviations from PX4 are
# documented there with PX4's value); ranges are PX4's module.yaml bounds where it gives them. ---
from vfc.estimator.params import EkfParams as _Ekf  # noqa: E402

_E = _Ekf()
_GATE = "Innovation gate in standard deviations for"
# fmt: off
SENSING_PARAMS: tuple[ParamDef, ...] = (
    # vfc: 2 (`default`, a consumer Pixhawk's sensors through the EKF) is what every command flies unless told
    # otherwise; `vfc demo` alone passes --sensors ideal (seed 001's centimetre verdicts assume perfect sensing)
    _int("VFC_SENSORS", 2, 0, 2, "", "Sensor profile: 0 ideal (perfect sensing), 1 rtk, 2 default (u-blox GNSS, "
         "MEMS IMU, baro, compass through the EKF)", {0: "ideal", 1: "rtk", 2: "default"}),
    _real("EKF2_PREDICT_US", _E.EKF2_PREDICT_US, 1000.0, 20000.0, "us", "EKF covariance prediction period"),
    _real("EKF2_GYR_NOISE", _E.EKF2_GYR_NOISE, 0.0001, 0.1, "rad/s", "Rate gyro noise for covariance prediction"),
    _real("EKF2_ACC_NOISE", _E.EKF2_ACC_NOISE, 0.01, 1.0, "m/s^2", "Accelerometer noise for covariance prediction"),
    _real("EKF2_GYR_B_NOISE", _E.EKF2_GYR_B_NOISE, 0.0, 0.01, "rad/s^2", "Process noise for the gyro bias"),
    _real("EKF2_ACC_B_NOISE", _E.EKF2_ACC_B_NOISE, 0.0, 0.01, "m/s^3", "Process noise for the accelerometer bias"),
    _real("EKF2_GBIAS_INIT", _E.EKF2_GBIAS_INIT, 0.0, 0.2, "rad/s", "1-sigma initial gyro bias uncertainty"),
    _real("EKF2_ABIAS_INIT", _E.EKF2_ABIAS_INIT, 0.0, 0.5, "m/s^2", "1-sigma initial accelerometer bias uncertainty"),
    _real("EKF2_ANGERR_INIT", _E.EKF2_ANGERR_INIT, 0.0, 0.5, "rad", "1-sigma initial yaw uncertainty (upper bound)"),
    _real("EKF2_GYR_B_LIM", _E.EKF2_GYR_B_LIM, 0.0, 0.4, "rad/s", "Gyro bias estimate limit"),
    _real("EKF2_ABL_LIM", _E.EKF2_ABL_LIM, 0.0, 0.8, "m/s^2", "Accelerometer bias estimate limit"),
    _real("EKF2_GPS_DELAY", _E.EKF2_GPS_DELAY, 0.0, 300.0, "ms", "GNSS measurement delay relative to the IMU"),
    _real("EKF2_GPS_P_NOISE", _E.EKF2_GPS_P_NOISE, 0.001, 10.0, "m",
          "GNSS horizontal position noise per fix (vertical: twice)"),
    _real("EKF2_GPS_V_NOISE", _E.EKF2_GPS_V_NOISE, 0.01, 5.0, "m/s", "GNSS horizontal velocity noise (vertical: 1.6x)"),
    _real("EKF2_GPS_P_GATE", _E.EKF2_GPS_P_GATE, 1.0, 10.0, "SD", f"{_GATE} GNSS position"),
    _real("EKF2_GPS_V_GATE", _E.EKF2_GPS_V_GATE, 1.0, 10.0, "SD", f"{_GATE} GNSS velocity"),
    _real("VFC_EKF_GPSB_SD", _E.VFC_EKF_GPSB_SD, 0.001, 10.0, "m",
          "1-sigma of the GNSS receiver's correlated horizontal error (vertical: twice)"),
    _real("VFC_EKF_GPSB_TAU", _E.VFC_EKF_GPSB_TAU, 1.0, 3600.0, "s", "Correlation time of the GNSS receiver's error"),
    _real("EKF2_BARO_NOISE", _E.EKF2_BARO_NOISE, 0.01, 15.0, "m", "Barometric height measurement noise"),
    _real("EKF2_BARO_GATE", _E.EKF2_BARO_GATE, 1.0, 10.0, "SD", f"{_GATE} barometric height"),
    _real("VFC_EKF_BARO_BRW", _E.VFC_EKF_BARO_BRW, 0.0, 0.1, "m/s^0.5", "Random walk of the barometer's offset"),
    _real("EKF2_MAG_NOISE", _E.EKF2_MAG_NOISE, 0.001, 1.0, "gauss", "Magnetometer measurement noise"),
    _real("EKF2_HDG_GATE", _E.EKF2_HDG_GATE, 1.0, 10.0, "SD", f"{_GATE} compass heading"),
    _real("EKF2_RNG_NOISE", _E.EKF2_RNG_NOISE, 0.001, 1.0, "m", "Range finder measurement noise"),
    _real("EKF2_RNG_GATE", _E.EKF2_RNG_GATE, 1.0, 10.0, "SD", f"{_GATE} range finder height"),
    _real("EKF2_MIN_RNG", _E.EKF2_MIN_RNG, 0.01, 10.0, "m", "Range finder reading when on the ground"),
    _real("EKF2_RNG_A_HMAX", _E.EKF2_RNG_A_HMAX, 1.0, 10.0, "m", "Use the range finder for height below this"),
    _real("EKF2_REQ_GPS_H", _E.EKF2_REQ_GPS_H, 0.0, 30.0, "s", "GNSS checks must pass this long before it is used"),
    _int("EKF2_GPS_CHECK", _E.EKF2_GPS_CHECK, 0, 1023, "", "GNSS checks required before use (bitmask)"),
    _int("EKF2_REQ_NSATS", _E.EKF2_REQ_NSATS, 4, 12, "", "Required GNSS satellite count"),
    _real("EKF2_REQ_PDOP", _E.EKF2_REQ_PDOP, 1.5, 5.0, "", "Required GNSS PDOP"),
    _real("EKF2_REQ_EPH", _E.EKF2_REQ_EPH, 2.0, 100.0, "m", "Required GNSS horizontal position accuracy"),
    _real("EKF2_REQ_EPV", _E.EKF2_REQ_EPV, 2.0, 100.0, "m", "Required GNSS vertical position accuracy"),
    _real("EKF2_REQ_SACC", _E.EKF2_REQ_SACC, 0.5, 5.0, "m/s", "Required GNSS speed accuracy"),
    _real("EKF2_REQ_HDRIFT", _E.EKF2_REQ_HDRIFT, 0.1, 1.0, "m/s", "Maximum GNSS horizontal drift speed at rest"),
    _real("EKF2_REQ_VDRIFT", _E.EKF2_REQ_VDRIFT, 0.1, 1.5, "m/s", "Maximum GNSS vertical drift speed at rest"),
    _real("EKF2_NOAID_TOUT", _E.EKF2_NOAID_TOUT, 0.5, 10.0, "s", "Dead reckoning time before position is invalid"),
)
# fmt: on
PARAMS = PARAMS + SENSING_PARAMS

# --- Failure injection (issue 9): PX4's gate, failure detector and failsafe parameters, and the
# sizes of the faults vfc injects (VFC_FAIL_*: PX4's SYS_FAIL_GPS_WRG/SYS_FAIL_BAT_LVL profiles differ). ---
# fmt: off
FAILURE_PARAMS: tuple[ParamDef, ...] = (
    _int("SYS_FAILURE_EN", 0, 0, 1, "",  # vfc: takes effect at once (PX4: reboot required)
         "Enable failure injection (MAV_CMD_INJECT_FAILURE); while 0 every request is DENIED",
         {0: "Disabled", 1: "Enabled"}),
    _int("FD_ACT_EN", 0, 0, 1, "", "Enable the actuator (motor) failure detector", {0: "Disabled", 1: "Enabled"}),
    _int("CA_FAILURE_MODE", 0, 0, 1, "", "What the control allocation does with a failed motor",
         {0: "Ignore", 1: "Remove first failed motor from effectiveness"}),
    _int("COM_ACT_FAIL_ACT", 0, 0, 4, "", "Failsafe action when a motor failure is detected",
         {0: "Warning only", 1: "Hold", 2: "Land", 3: "Return", 4: "Terminate"}),
    _real("COM_POS_FS_EPH", 5.0, -1.0, 400.0, "m",
          "Horizontal position error above which the position is invalid (x2.5 to invalidate)"),
    _real("VFC_FAIL_GPS_JMP", 20.0, 0.0, 1000.0, "m", "GNSS 'wrong' failure: northward jump of the reported fix"),
    _real("VFC_FAIL_GPS_DRF", 0.2, 0.0, 10.0, "m/s", "GNSS 'wrong' failure: northward drift after the jump"),
    _real("VFC_FAIL_GPS_HZ", 1.0, 0.1, 10.0, "Hz", "GNSS 'slow' failure: the rate fixes still arrive at"),
    _real("VFC_FAIL_GPS_GAP", 2.0, 0.1, 60.0, "s", "GNSS 'intermittent' failure: fixes for this long, then none as long"),
    _real("VFC_FAIL_GPS_DLY", 0.5, 0.0, 10.0, "s", "GNSS 'delayed' failure: how much later than normal each fix arrives"),
    _real("VFC_FAIL_GYR_DRF", 0.001, 0.0, 0.1, "rad/s^2", "IMU 'drift' failure: growth rate of the gyro bias"),
    _real("VFC_FAIL_ACC_DRF", 0.01, 0.0, 1.0, "m/s^3", "IMU 'drift' failure: growth rate of the accelerometer bias"),
    _real("VFC_FAIL_BAT_REM", 0.06, 0.0, 1.0, "norm",
          "Battery 'wrong' failure: the remaining charge the monitor reports (below BAT_CRIT_THR)"),
)
# fmt: on
PARAMS = PARAMS + FAILURE_PARAMS
