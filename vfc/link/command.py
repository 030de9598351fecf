"""The command protocol: COMMAND_LONG / COMMAND_INT (and the SET_MODE message) onto the commander.

Every command addressed to us gets a COMMAND_ACK from compid 1 in the same service
tick: ACCEPTED, or a refusal with a STATUSTEXT saying why, coded as MAV_RESULT
defines it: TEMPORARILY_REJECTED only where waiting alone can fix it (no vehicle
state yet, not level yet), DENIED for bad parameters (retrying the same command
cannot work), FAILED where the vehicle's state must change first (no mission, not
flying, no offboard stream), COMMAND_UNSUPPORTED_MAV_FRAME for a positional
COMMAND_INT in a frame vfc does not fly, UNSUPPORTED for anything vfc does not
implement (QGC stalls ~9 s on every silent REQUEST_MESSAGE). Commands broadcast to
target_system 0 are refused with FAILED except the capability and protocol-version
requests, as PX4's evaluate_target_ok: a broadcast ARM or SET_HOME from any station
on the network must not act on this vehicle (the MAVLink routing rules would let
it). Commands for another system are ignored, as for any other message. Every command completes within the tick, so IN_PROGRESS is never
needed. A resend (same sender, command and parameters, within RESEND_WINDOW_S wall
seconds, vehicle state unchanged since) of an accepted command is answered with the
first answer and not executed again, so a lossy link cannot, say, restart a mission; a
refused one is judged again, since what refused it (no set-point stream yet, say) may
have changed.
"""

from __future__ import annotations

import math
import struct
import time
from dataclasses import dataclass
from typing import TYPE_CHECKING, Callable

from pymavlink.dialects.v20 import common

from ground.missionfile import global_to_local
from vfc.commander import Reply
from vfc.modes import Mode

from .connection import Link
from .heartbeat import STANDARD_MODE
from .mavlink import (
    ACCEPTED,
    DENIED,
    FAILED,
    INT32_MAX,
    MSG_ID_PROTOCOL_VERSION,
    TEMPORARILY_REJECTED,
    UNSUPPORTED,
    UNSUPPORTED_MAV_FRAME,
    MAVLinkMessage,
    mav,
)

if TYPE_CHECKING:
    from .endpoint import Endpoint

RESEND_WINDOW_S = 3.0
FORCE_MAGIC = (21196, 2989)  # PX4 force arm/disarm; MAVProxy's "arm force"
ORBIT_DEFAULT_SPEED = 1.0  # m/s, PX4 FlightTaskOrbit's default
GLOBAL_AMSL_FRAMES = (mav.MAV_FRAME_GLOBAL, mav.MAV_FRAME_GLOBAL_INT)
# Frames a positional COMMAND_INT may use: lat/lon in degrees * 1e7 and z AMSL, relative to home or above
# terrain. vfc's ground is a plane at home's altitude, so a terrain altitude is honoured exactly as a
# relative one. Every other frame (LOCAL_NED, the body and offset frames, MISSION) is refused with
# COMMAND_UNSUPPORTED_MAV_FRAME, as command.md requires ("it is an error to ignore the specified frame").
# PX4's receiver divides x/y by 1e7 whatever the frame; vfc follows the spec here, since the other reading
# flies the vehicle to the wrong continent.
FLOWN_FRAMES = (
    *GLOBAL_AMSL_FRAMES,
    mav.MAV_FRAME_GLOBAL_RELATIVE_ALT,
    mav.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
    mav.MAV_FRAME_GLOBAL_TERRAIN_ALT,
    mav.MAV_FRAME_GLOBAL_TERRAIN_ALT_INT,
)
# commands whose param5..7 (x, y, z) are a position, so COMMAND_INT's frame matters
POSITIONAL = {
    mav.MAV_CMD_NAV_TAKEOFF,
    mav.MAV_CMD_NAV_LAND,
    mav.MAV_CMD_DO_REPOSITION,
    mav.MAV_CMD_DO_ORBIT,
    mav.MAV_CMD_DO_SET_HOME,
}


@dataclass(frozen=True)
class Command:
    command: int
    params: tuple[float, ...]  # p1..p7; for COMMAND_INT p5/p6 are lat/lon in degrees (NaN when unset)
    frame: int  # MAV_FRAME_GLOBAL (AMSL) for COMMAND_LONG
    sender: tuple[int, int]

    def p(self, n: int) -> float:
        return self.params[n - 1]


Result = tuple[int, str]  # MAV_RESULT, reason for a STATUSTEXT when refused


REFUSED = {"retry": TEMPORARILY_REJECTED, "denied": DENIED, "failed": FAILED}
BROADCAST_OK = {mav.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES, mav.MAV_CMD_REQUEST_PROTOCOL_VERSION}
MAV_CMD_DO_SET_STANDARD_MODE = common.MAV_CMD_DO_SET_STANDARD_MODE  # in common.xml, not in ardupilotmega's copy
MAV_CMD_INJECT_FAILURE = mav.MAV_CMD_INJECT_FAILURE
FAILURE_RESULT = {"accepted": ACCEPTED, "denied": DENIED, "unsupported": UNSUPPORTED}
NAN_AS_INT = 0x7FF80000  # a float NaN's upper bits sent as an int: PX4 refuses x = y = this with DENIED


def _result(reply: Reply) -> Result:
    return (ACCEPTED, "") if reply.ok else (REFUSED.get(reply.kind, FAILED), reply.reason)


class CommandService:
    def __init__(self, ep: "Endpoint"):
        self.ep = ep
        self.flight = ep.flight
        self.commander = ep.flight.ap.commander
        self._last: dict[tuple[int, int, int], tuple[bytes, float, Result, tuple]] = {}
        self.handlers: dict[int, Callable[[Command, Link], Result]] = {
            mav.MAV_CMD_COMPONENT_ARM_DISARM: self.arm_disarm,
            mav.MAV_CMD_NAV_TAKEOFF: self.takeoff,
            mav.MAV_CMD_NAV_LAND: lambda c, lk: self._mode(Mode.LAND),
            mav.MAV_CMD_NAV_RETURN_TO_LAUNCH: lambda c, lk: self._mode(Mode.RETURN),
            mav.MAV_CMD_DO_SET_MODE: self.do_set_mode,
            MAV_CMD_DO_SET_STANDARD_MODE: self.do_set_standard_mode,
            mav.MAV_CMD_MISSION_START: self.mission_start,
            mav.MAV_CMD_DO_SET_MISSION_CURRENT: self.set_mission_current,
            mav.MAV_CMD_DO_REPOSITION: self.reposition,
            mav.MAV_CMD_DO_CHANGE_SPEED: self.change_speed,
            mav.MAV_CMD_DO_ORBIT: self.orbit,
            mav.MAV_CMD_DO_SET_HOME: self.set_home,
            mav.MAV_CMD_RUN_PREARM_CHECKS: self.prearm_checks,
            mav.MAV_CMD_SET_MESSAGE_INTERVAL: self.set_message_interval,
            mav.MAV_CMD_REQUEST_MESSAGE: self.request_message,
            mav.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES: lambda c, lk: self._request(
                mav.MAVLINK_MSG_ID_AUTOPILOT_VERSION, lk
            ),
            mav.MAV_CMD_REQUEST_PROTOCOL_VERSION: lambda c, lk: self._request(MSG_ID_PROTOCOL_VERSION, lk),
            mav.MAV_CMD_REQUEST_FLIGHT_INFORMATION: lambda c, lk: self._request(
                mav.MAVLINK_MSG_ID_FLIGHT_INFORMATION, lk
            ),
            mav.MAV_CMD_GET_HOME_POSITION: lambda c, lk: self._request(mav.MAVLINK_MSG_ID_HOME_POSITION, lk),
            mav.MAV_CMD_GET_MESSAGE_INTERVAL: self.get_message_interval,
            MAV_CMD_INJECT_FAILURE: self.inject_failure,
        }
        self.idempotent = {
            mav.MAV_CMD_REQUEST_MESSAGE,
            mav.MAV_CMD_SET_MESSAGE_INTERVAL,
            mav.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES,
            mav.MAV_CMD_REQUEST_PROTOCOL_VERSION,
            mav.MAV_CMD_RUN_PREARM_CHECKS,
            mav.MAV_CMD_REQUEST_FLIGHT_INFORMATION,
            mav.MAV_CMD_GET_HOME_POSITION,
            mav.MAV_CMD_GET_MESSAGE_INTERVAL,
        }

    # ---- messages -----------------------------------------------------------------------
    def on_command_long(self, msg: MAVLinkMessage, link: Link) -> None:
        params = (msg.param1, msg.param2, msg.param3, msg.param4, msg.param5, msg.param6, msg.param7)
        cmd = Command(msg.command, params, mav.MAV_FRAME_GLOBAL, _sender(msg))
        if _near_int32_max(msg.param5) and _near_int32_max(msg.param6):  # COMMAND_INT's "unset" in a float
            return self._refuse(cmd, link, DENIED, f"Command {msg.command}: param5/param6 are INT32_MAX")
        self._handle(cmd, link, msg.target_system)

    def on_command_int(self, msg: MAVLinkMessage, link: Link) -> None:
        # INT32_MAX alone means "unset" (command.md, PX4): x = y = 0 is the point at 0 N 0 E
        lat = math.nan if msg.x == INT32_MAX else msg.x * 1e-7
        lon = math.nan if msg.y == INT32_MAX else msg.y * 1e-7
        params = (msg.param1, msg.param2, msg.param3, msg.param4, lat, lon, msg.z)
        cmd = Command(msg.command, params, msg.frame, _sender(msg))
        if msg.x == NAN_AS_INT and msg.y == NAN_AS_INT:
            return self._refuse(cmd, link, DENIED, f"Command {msg.command}: x/y are a NaN sent as an integer")
        self._handle(cmd, link, msg.target_system)

    def _refuse(self, cmd: Command, link: Link, result: int, reason: str = "") -> None:
        if reason:
            self.ep.say(reason, mav.MAV_SEVERITY_WARNING)
        link.send(mav.MAVLink_command_ack_message(cmd.command, result, 0, 0, cmd.sender[0], cmd.sender[1]))

    def on_set_mode(self, msg: MAVLinkMessage, link: Link) -> None:
        """SET_MODE (QGC's way for PX4): no ACK is expected; the next HEARTBEAT shows the mode."""
        if not msg.base_mode & mav.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED:
            return
        result, reason = self._px4_mode((msg.custom_mode >> 16) & 0xFF, (msg.custom_mode >> 24) & 0xFF)
        if result != ACCEPTED:
            self.ep.say(reason, mav.MAV_SEVERITY_WARNING)

    def _handle(self, cmd: Command, link: Link, target_system: int) -> None:
        if target_system == 0 and cmd.command not in BROADCAST_OK:
            return self._refuse(cmd, link, FAILED)  # PX4: FAILED, no text (a broadcast is not for us alone)
        key = (*cmd.sender, cmd.command)
        digest = struct.pack("<7d", *cmd.params) + bytes([cmd.frame & 0xFF])
        now = time.monotonic()
        prev = self._last.get(key)
        if (
            prev is not None
            and prev[0] == digest
            and now - prev[1] <= RESEND_WINDOW_S
            and prev[3] == self._state()
            and prev[2][0] == ACCEPTED  # a refusal changed nothing: re-judge it (its cause may be gone)
            and cmd.command not in self.idempotent
        ):
            result = prev[2]
        else:
            handler = self.handlers.get(cmd.command)
            if handler is None:
                result = (UNSUPPORTED, "")
            elif cmd.command in POSITIONAL and cmd.frame not in FLOWN_FRAMES:
                result = (UNSUPPORTED_MAV_FRAME, f"Command {cmd.command}: frame {cmd.frame} is not supported")
            elif any(math.isinf(p) for p in cmd.params):
                result = (DENIED, f"command {cmd.command}: infinite parameter")
            else:
                n_events = len(self.flight.ap.events)
                try:
                    result = handler(cmd, link)
                except Exception:  # never silence: the sender gets FAILED, the error is counted
                    self.ep.handler_failed()
                    result = (FAILED, f"Command {cmd.command} failed: internal error")
                if result[1] and not any(e.text == result[1] for e in self.flight.ap.events[n_events:]):
                    self.ep.say(result[1], mav.MAV_SEVERITY_WARNING)
            self._last[key] = (digest, now, result, self._state())
        link.send(mav.MAVLink_command_ack_message(cmd.command, result[0], 0, 0, cmd.sender[0], cmd.sender[1]))

    def _state(self) -> tuple:
        c = self.commander
        return (c.armed, c.mode, self.flight.ap.nav.current)

    # ---- modes ----------------------------------------------------------------------------
    def _mode(self, mode: Mode) -> Result:
        if self.commander.mode is mode:
            return ACCEPTED, ""
        # set-points are stamped with the link's wall clock (offboard.py), which the commander's own
        # check in set_mode compares with simulated time; judge the stream on the wall clock here
        if mode is Mode.OFFBOARD and not self.commander._offboard_alive(time.monotonic()):
            return FAILED, "Mode change denied: no offboard set-points (stream them first)"
        return _result(self.commander.set_mode(mode))

    def _px4_mode(self, main: int, sub: int) -> Result:
        mode = Mode.from_px4(main, sub)
        if mode is None:
            return DENIED, f"Mode change denied: PX4 mode {main}/{sub} is not supported"
        return self._mode(mode)

    def do_set_mode(self, c: Command, link: Link) -> Result:
        if not (math.isfinite(c.p(1)) and int(c.p(1)) & mav.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED):
            return DENIED, "Mode change denied: only PX4 custom modes (param1 bit 0) are supported"
        if not (math.isfinite(c.p(2)) and (math.isfinite(c.p(3)) or math.isnan(c.p(3)))):
            return DENIED, "Mode change denied: bad main mode"
        return self._px4_mode(int(c.p(2)), 0 if math.isnan(c.p(3)) else int(c.p(3)))

    def do_set_standard_mode(self, c: Command, link: Link) -> Result:
        """MAV_CMD_DO_SET_STANDARD_MODE (PX4 >= 1.15): param1 a MAV_STANDARD_MODE from AVAILABLE_MODES."""
        wanted = c.p(1)
        for mode, standard in STANDARD_MODE.items():
            if standard and standard == wanted:
                return self._mode(mode)
        return DENIED, f"Mode change denied: standard mode {wanted:g} is not available"

    def mission_start(self, c: Command, link: Link) -> Result:
        nav = self.flight.ap.nav
        first = c.p(1)
        if math.isfinite(first) and first > 0:
            if int(first) >= len(nav.mission):
                return DENIED, f"Mission start denied: item {int(first)} does not exist"
            nav.set_current(int(first), self.commander.est)
        return _result(self.commander.set_mode(Mode.MISSION))

    def set_mission_current(self, c: Command, link: Link) -> Result:
        """param1 the item (-1: keep the current one), param2 1 = reset (jump counters, a completed
        mission back to paused/active); an item out of range, or no mission, is FAILED (common.xml)."""
        seq, reset = c.p(1), c.p(2)
        nav = self.flight.ap.nav
        if reset not in (0, 1):
            return DENIED, f"Set current denied: reset flag {reset} is neither 0 nor 1"
        if not (math.isfinite(seq) and (seq == -1 or 0 <= seq < len(nav.mission))) or not nav.mission:
            return FAILED, f"Set current failed: no mission item {seq:g}"
        if reset == 1:
            nav.jump_done = {}
            nav.mission_finished = False
        if seq == -1:
            self.ep.telemetry.send_now(mav.MAVLINK_MSG_ID_MISSION_CURRENT)
        else:
            nav.set_current(int(seq), self.commander.est)
        return ACCEPTED, ""

    # ---- arming and flying ----------------------------------------------------------------
    def arm_disarm(self, c: Command, link: Link) -> Result:
        force = c.p(2) in FORCE_MAGIC
        if c.p(1) == 1:
            return _result(self.commander.arm(force))
        if c.p(1) == 0:
            return _result(self.commander.disarm(force))
        return DENIED, f"Arming: param1 {c.p(1)} is neither 0 nor 1"

    def takeoff(self, c: Command, link: Link) -> Result:
        """param7 is AMSL in COMMAND_LONG (PX4) and in the AMSL frames; above home in the relative ones."""
        return _result(self.commander.takeoff(self._height(c)))

    def _height(self, c: Command) -> float:
        """param7 / z as height above home (NaN when unset), by the command's frame."""
        alt = c.p(7)
        return alt - self.flight.home[2] if c.frame in GLOBAL_AMSL_FRAMES else alt

    def _local(self, c: Command) -> tuple[float, float, float]:
        """The command's position as local NED; NaN where the command leaves it to the vehicle."""
        est = self.commander.est
        lat, lon, alt = c.p(5), c.p(6), c.p(7)
        if math.isnan(lat) or math.isnan(lon):
            n, e = est.pos[0], est.pos[1]
        else:
            n, e, _ = global_to_local(self.flight.home, lat, lon, 0.0)
        d = est.pos[2] if math.isnan(alt) else -self._height(c)
        return n, e, d

    def reposition(self, c: Command, link: Link) -> Result:
        if self.commander.est is None:
            return TEMPORARILY_REJECTED, "Reposition denied: no vehicle state yet"  # it comes within a tick
        if (
            not all(math.isfinite(v) or math.isnan(v) for v in c.params)
            or abs(c.p(5)) > 90
            or abs(c.p(6)) > 180
        ):
            return DENIED, "Reposition denied: bad position"
        if all(math.isnan(c.p(n)) for n in (5, 6, 7)):
            return (
                _result(self.commander.set_mode(Mode.HOLD))
                if not self.commander.landed
                else (FAILED, "Reposition denied: not flying")
            )
        # param1: the reposition's ground speed; unset (<= 0, NaN): the default cruise, as PX4's navigator
        speeds = self.flight.ap.nav.speeds
        before = speeds.cruise
        self.commander.change_speed(1, c.p(1) if c.p(1) > 0 else -2)
        heading = c.p(4) if math.isfinite(c.p(4)) else None  # radians, as PX4 reads it
        reply = self.commander.goto(self._local(c), heading)
        if not reply.ok:
            speeds.cruise = before  # a refused reposition changes nothing
        return _result(reply)

    def change_speed(self, c: Command, link: Link) -> Result:
        if c.p(2) == -1:
            return ACCEPTED, ""
        if not math.isfinite(c.p(1)):
            return DENIED, "Speed change denied: bad speed type"
        return _result(self.commander.change_speed(int(c.p(1)), c.p(2)))  # -2: back to the default

    def orbit(self, c: Command, link: Link) -> Result:
        if self.commander.est is None:
            return TEMPORARILY_REJECTED, "Orbit denied: no vehicle state yet"
        radius = c.p(1) if math.isfinite(c.p(1)) else self.flight.params.get("NAV_LOITER_RAD")
        speed = abs(c.p(2)) if math.isfinite(c.p(2)) and c.p(2) != 0 else ORBIT_DEFAULT_SPEED
        n, e, d = self._local(c)
        return _result(self.commander.orbit((n, e), radius, speed, d))

    def set_home(self, c: Command, link: Link) -> Result:
        """p1 = 1: here; else p5/p6 lat/lon (p7 AMSL is kept for reporting only: the ground is flat)."""
        est = self.commander.est
        if c.p(1) == 1:
            n, e = (est.pos[0], est.pos[1]) if est else (0.0, 0.0)
        elif not all(math.isfinite(c.p(k)) for k in (5, 6)):
            return DENIED, "Set home denied: bad position"
        else:
            n, e, _ = global_to_local(self.flight.home, c.p(5), c.p(6), 0.0)
        result = _result(self.commander.set_home(n, e))
        if result[0] == ACCEPTED:
            self.ep.telemetry.send_now(mav.MAVLINK_MSG_ID_HOME_POSITION)
        return result

    def prearm_checks(self, c: Command, link: Link) -> Result:
        failure = self.commander.prearm_failure()
        self.ep.say(
            failure or "Preflight checks passed",
            mav.MAV_SEVERITY_WARNING if failure else mav.MAV_SEVERITY_INFO,
        )
        return ACCEPTED, ""

    # ---- failure injection -------------------------------------------------------------------
    def inject_failure(self, c: Command, link: Link) -> Result:
        """MAV_CMD_INJECT_FAILURE: param1 FAILURE_UNIT, param2 FAILURE_TYPE, param3 instance (0 = all);
        param3 NaN: param4 is an instance bitmask (one bit, or 0 = all). vfc.failures answers."""
        inst = c.p(3)
        if math.isnan(inst):
            mask = 0 if math.isnan(c.p(4)) else c.p(4)
            if not (math.isfinite(mask) and mask >= 0 and float(mask).is_integer() and int(mask) & (int(mask) - 1) == 0):
                return DENIED, "Failure injection: the instance bitmask must have at most one bit set"
            inst = float(int(mask).bit_length())
        answer = self.flight.failures.inject(c.p(1), c.p(2), inst)
        return FAILURE_RESULT[answer.result], answer.text

    # ---- messages on request ----------------------------------------------------------------
    def set_message_interval(self, c: Command, link: Link) -> Result:
        msg_id, interval = c.p(1), c.p(2)
        if not (math.isfinite(msg_id) and math.isfinite(interval)) or interval < -1:
            return DENIED, ""
        if int(msg_id) == mav.MAVLINK_MSG_ID_HEARTBEAT:  # PX4's set_message_interval refuses it: FAILED
            return FAILED, "HEARTBEAT's rate is fixed (1 Hz), it cannot be changed"
        return (
            (ACCEPTED, "")
            if self.ep.telemetry.set_interval(link, int(msg_id), interval)
            else (UNSUPPORTED, "")
        )

    def get_message_interval(self, c: Command, link: Link) -> Result:
        """MAV_CMD_GET_MESSAGE_INTERVAL: MESSAGE_INTERVAL for param1 on this link (PX4 always ACKs it)."""
        if not math.isfinite(c.p(1)):
            return DENIED, ""
        link.send(self.ep.telemetry.message_interval(int(c.p(1)), link))
        return ACCEPTED, ""

    def request_message(self, c: Command, link: Link) -> Result:
        if not math.isfinite(c.p(1)):
            return DENIED, ""
        msg_id = int(c.p(1))
        answer = self.ep.telemetry.requested.get(msg_id)
        if answer is not None:  # param2 picks what: a mode index, a message id
            if not math.isfinite(c.p(2)):
                return DENIED, ""
            msgs = answer(int(c.p(2)), link)
            for m in msgs:
                link.send(m)
            return (ACCEPTED, "") if msgs else (DENIED, "")
        return self._request(msg_id, link)

    def _request(self, msg_id: int, link: Link) -> Result:
        if msg_id not in self.ep.telemetry.producers:
            return UNSUPPORTED, ""
        self.ep.telemetry.send_now(msg_id, link)  # before the ACK is fine: QGC and MAVSDK accept either order
        return ACCEPTED, ""


def _near_int32_max(v: float) -> bool:
    return math.isfinite(v) and abs(v - INT32_MAX) <= 256  # float32 spacing there is 256


def _sender(msg: MAVLinkMessage) -> tuple[int, int]:
    h = msg.get_header()
    return h.srcSystem, h.srcComponent


# SYS_STATUS sensor bits of the units a failure makes unhealthy (vfc.failures.Failures.unhealthy names them)
UNHEALTHY_BITS = {
    "gyro": mav.MAV_SYS_STATUS_SENSOR_3D_GYRO, "accel": mav.MAV_SYS_STATUS_SENSOR_3D_ACCEL,
    "mag": mav.MAV_SYS_STATUS_SENSOR_3D_MAG, "baro": mav.MAV_SYS_STATUS_SENSOR_ABSOLUTE_PRESSURE,
    "gps": mav.MAV_SYS_STATUS_SENSOR_GPS, "distance_sensor": mav.MAV_SYS_STATUS_SENSOR_LASER_POSITION,
    "motor": mav.MAV_SYS_STATUS_SENSOR_MOTOR_OUTPUTS, "battery": mav.MAV_SYS_STATUS_SENSOR_BATTERY,
}


def failure_health_mask(failures) -> int:
    """The SYS_STATUS health bits to clear for the vehicle's failed units (PX4's health report)."""
    mask = 0
    for unit in failures.unhealthy():
        mask |= UNHEALTHY_BITS.get(unit, 0)
    return mask
