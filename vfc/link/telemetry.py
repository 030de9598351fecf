"""Telemetry: every message vfc can produce, streamed per link at PX4's default GCS rates.

Rates are in simulated time, as PX4 SITL's are under a speed factor. Each link has
its own intervals (PX4 keeps stream rates per MAVLink instance), changed by
MAV_CMD_SET_MESSAGE_INTERVAL; MAV_CMD_REQUEST_MESSAGE sends any of them once. A
message is built at most once per service tick and shared by the links it is due on.
"""

from __future__ import annotations

import math
import time
from typing import TYPE_CHECKING, Callable

from ground.missionfile import local_to_global
from sim.layout import S_POS, S_QUAT, S_RATE, S_ROTOR, S_VEL
from vfc.modes import Mode

from .command import failure_health_mask
from .connection import Link
from .mavlink import (
    INT16_MAX,
    MSG_ID_AVAILABLE_MODES,
    MSG_ID_CURRENT_MODE,
    MSG_ID_PROTOCOL_VERSION,
    UINT16_MAX,
    MAVLinkMessage,
    mav,
)

if TYPE_CHECKING:
    from .endpoint import Endpoint

# PX4 mavlink_main.cpp configure_streams_to_default, "Normal" (GCS) mode, Hz (HEARTBEAT: heartbeat.py)
DEFAULT_RATES_HZ: dict[int, float] = {
    mav.MAVLINK_MSG_ID_ATTITUDE: 15.0,
    mav.MAVLINK_MSG_ID_ATTITUDE_QUATERNION: 10.0,
    mav.MAVLINK_MSG_ID_GLOBAL_POSITION_INT: 5.0,
    mav.MAVLINK_MSG_ID_GPS_RAW_INT: 5.0,
    mav.MAVLINK_MSG_ID_VFR_HUD: 4.0,
    mav.MAVLINK_MSG_ID_SYS_STATUS: 1.0,
    mav.MAVLINK_MSG_ID_EXTENDED_SYS_STATE: 1.0,
    mav.MAVLINK_MSG_ID_ALTITUDE: 1.0,
    mav.MAVLINK_MSG_ID_LOCAL_POSITION_NED: 1.0,
    mav.MAVLINK_MSG_ID_NAV_CONTROLLER_OUTPUT: 1.0,
    mav.MAVLINK_MSG_ID_MISSION_CURRENT: 1.0,
    mav.MAVLINK_MSG_ID_BATTERY_STATUS: 0.5,
    mav.MAVLINK_MSG_ID_HOME_POSITION: 0.5,
    mav.MAVLINK_MSG_ID_SYSTEM_TIME: 1.0,
}
# and on the API link (PX4's "Onboard" mode), the estimate for an offboard computer
API_RATES_HZ: dict[int, float] = {mav.MAVLINK_MSG_ID_ODOMETRY: 30.0}

# MAV_SYS_STATUS_SENSOR bits vfc reports present, enabled and (when they are) healthy
SENSORS = (
    mav.MAV_SYS_STATUS_SENSOR_3D_GYRO
    | mav.MAV_SYS_STATUS_SENSOR_3D_ACCEL
    | mav.MAV_SYS_STATUS_SENSOR_3D_MAG
    | mav.MAV_SYS_STATUS_SENSOR_ABSOLUTE_PRESSURE
    | mav.MAV_SYS_STATUS_SENSOR_GPS
    | mav.MAV_SYS_STATUS_SENSOR_ANGULAR_RATE_CONTROL
    | mav.MAV_SYS_STATUS_SENSOR_ATTITUDE_STABILIZATION
    | mav.MAV_SYS_STATUS_SENSOR_YAW_POSITION
    | mav.MAV_SYS_STATUS_SENSOR_Z_ALTITUDE_CONTROL
    | mav.MAV_SYS_STATUS_SENSOR_XY_POSITION_CONTROL
    | mav.MAV_SYS_STATUS_SENSOR_MOTOR_OUTPUTS
    | mav.MAV_SYS_STATUS_AHRS
    | mav.MAV_SYS_STATUS_SENSOR_BATTERY
    | mav.MAV_SYS_STATUS_PREARM_CHECK
)


class LinkStreams:
    """One link's message intervals (sim seconds; 0 = off) and when each is next due."""

    def __init__(self, link: Link, now: float):
        self.link = link
        rates = DEFAULT_RATES_HZ | (API_RATES_HZ if link.name == "api" else {})
        self.interval: dict[int, float] = {mid: 1.0 / hz for mid, hz in rates.items()}
        self.due: dict[int, float] = {mid: now for mid in self.interval}

    def set_interval(self, msg_id: int, interval_s: float, now: float) -> None:
        if interval_s <= 0:
            self.interval.pop(msg_id, None)
            self.due.pop(msg_id, None)
        else:
            self.interval[msg_id] = interval_s
            self.due[msg_id] = now


class Telemetry:
    def __init__(self, ep: "Endpoint"):
        self.ep = ep
        self.flight = ep.flight
        self.streams = {id(link): LinkStreams(link, self.flight.t) for link in ep.links}
        self.producers: dict[int, Callable[[], MAVLinkMessage]] = {
            mav.MAVLINK_MSG_ID_HEARTBEAT: ep.heartbeat.message,
            mav.MAVLINK_MSG_ID_SYS_STATUS: self.sys_status,
            mav.MAVLINK_MSG_ID_SYSTEM_TIME: self.system_time,
            mav.MAVLINK_MSG_ID_GPS_RAW_INT: self.gps_raw_int,
            mav.MAVLINK_MSG_ID_ATTITUDE: self.attitude,
            mav.MAVLINK_MSG_ID_ATTITUDE_QUATERNION: self.attitude_quaternion,
            mav.MAVLINK_MSG_ID_LOCAL_POSITION_NED: self.local_position_ned,
            mav.MAVLINK_MSG_ID_GLOBAL_POSITION_INT: self.global_position_int,
            mav.MAVLINK_MSG_ID_MISSION_CURRENT: ep.mission.mission_current,
            mav.MAVLINK_MSG_ID_NAV_CONTROLLER_OUTPUT: self.nav_controller_output,
            mav.MAVLINK_MSG_ID_VFR_HUD: self.vfr_hud,
            mav.MAVLINK_MSG_ID_ALTITUDE: self.altitude,
            mav.MAVLINK_MSG_ID_BATTERY_STATUS: self.battery_status,
            mav.MAVLINK_MSG_ID_AUTOPILOT_VERSION: ep.heartbeat.autopilot_version,
            MSG_ID_PROTOCOL_VERSION: ep.heartbeat.protocol_version,
            mav.MAVLINK_MSG_ID_HOME_POSITION: self.home_position,
            mav.MAVLINK_MSG_ID_EXTENDED_SYS_STATE: self.extended_sys_state,
            mav.MAVLINK_MSG_ID_FLIGHT_INFORMATION: self.flight_information,
            mav.MAVLINK_MSG_ID_GPS_GLOBAL_ORIGIN: self.gps_global_origin,
            MSG_ID_CURRENT_MODE: ep.heartbeat.current_mode,
            mav.MAVLINK_MSG_ID_ODOMETRY: self.odometry,
        }
        # answered on request only, with REQUEST_MESSAGE's param2 (an index or a message id)
        self.requested: dict[int, Callable[[int, Link], list[MAVLinkMessage]]] = {
            MSG_ID_AVAILABLE_MODES: lambda index, link: ep.heartbeat.available_modes(index),
            mav.MAVLINK_MSG_ID_MESSAGE_INTERVAL: lambda msg_id, link: [self.message_interval(msg_id, link)],
        }
        if self.flight.sensing is not None:  # on simulated sensors: the estimator's own status
            sensing = self.flight.sensing
            self.producers[mav.MAVLINK_MSG_ID_ESTIMATOR_STATUS] = lambda: mav.MAVLink_estimator_status_message(
                *sensing.estimator_status())
            self.producers[mav.MAVLINK_MSG_ID_HIGHRES_IMU] = lambda: (
                None if (f := sensing.highres_imu()) is None else mav.MAVLink_highres_imu_message(*f))
            self.producers[mav.MAVLINK_MSG_ID_SCALED_PRESSURE] = lambda: (
                None if (f := sensing.scaled_pressure()) is None else mav.MAVLink_scaled_pressure_message(*f))
            self.producers[mav.MAVLINK_MSG_ID_SCALED_IMU] = lambda: (
                None if (f := sensing.scaled_imu(self.boot_ms)) is None else mav.MAVLink_scaled_imu_message(*f))
        self._cache: dict[int, MAVLinkMessage] = {}
        self._landed_state: int | None = None
        self._times = FlightTimes()
        self._cpu = (time.process_time(), time.monotonic(), 0)

    # ---- scheduling -----------------------------------------------------------------
    def tick(self, now: float) -> None:
        self._cache.clear()
        self._times.update(self.flight.ap.commander, now)
        state = self.landed_state()
        if state != self._landed_state:  # PX4 sends EXTENDED_SYS_STATE on every change of it
            if self._landed_state is not None:
                self.send_now(mav.MAVLINK_MSG_ID_EXTENDED_SYS_STATE)
            self._landed_state = state
        for s in self.streams.values():
            for mid, due in list(s.due.items()):
                if now + 1e-9 >= due:
                    iv = s.interval[mid]
                    s.due[mid] = due + iv if now - due < iv else now + iv  # keep the average rate exact
                    msg = self.build(mid)
                    if msg is not None:  # None: withheld now (LOCAL_POSITION_NED while the estimate is invalid)
                        s.link.send(msg)

    def build(self, msg_id: int) -> MAVLinkMessage:
        msg = self._cache.get(msg_id)
        if msg is None:
            msg = self._cache[msg_id] = self.producers[msg_id]()
        return msg

    def send_now(self, msg_id: int, link: Link | None = None) -> None:
        """Send one message at once (REQUEST_MESSAGE, state changes), on one link or all."""
        msg = self.producers[msg_id]()
        for lk in ([link] if link is not None else self.ep.links) if msg is not None else ():
            lk.send(msg)

    def message_interval(self, msg_id: int, link: Link) -> MAVLinkMessage:
        """MESSAGE_INTERVAL for this link: the interval in us, -1 if off, 0 if vfc cannot send it."""
        if msg_id == mav.MAVLINK_MSG_ID_HEARTBEAT:
            us = 1_000_000
        elif msg_id in self.producers:
            iv = self.streams[id(link)].interval.get(msg_id)
            us = int(round(iv * 1e6)) if iv else -1
        else:
            us = 0
        return mav.MAVLink_message_interval_message(msg_id, us)

    def set_interval(self, link: Link, msg_id: int, interval_us: float) -> bool:
        """MAV_CMD_SET_MESSAGE_INTERVAL: -1 off, 0 default, else microseconds. False for unknown messages."""
        if msg_id not in self.producers:
            return False
        s = self.streams[id(link)]
        if interval_us == 0:
            hz = DEFAULT_RATES_HZ.get(msg_id, 0.0)
            s.set_interval(msg_id, 1.0 / hz if hz else 0.0, self.flight.t)
        else:
            s.set_interval(msg_id, interval_us * 1e-6 if interval_us > 0 else 0.0, self.flight.t)
        return True

    # ---- helpers ----------------------------------------------------------------------
    @property
    def boot_us(self) -> int:
        """The vehicle clock in whole microseconds (rounded once: a sum of float ticks reads 1.9999999 s)."""
        return int(round(self.flight.t * 1e6))

    @property
    def boot_ms(self) -> int:
        """time_boot_ms from the same integer clock as every time_usec, so the two never disagree."""
        return (self.boot_us // 1000) & 0xFFFFFFFF

    def _x(self):
        """The state telemetry reports: on simulated sensors the estimate (vfc.estimator.onboard), else the plant's."""
        s = self.flight.sensing
        return self.flight.x if s is None else s.estimated_state(self.flight.x)

    def _global(self) -> tuple[float, float, float]:
        x = self._x()
        return local_to_global(self.flight.home, x[S_POS], x[S_POS + 1], -x[S_POS + 2])

    def _heading_cdeg(self) -> int:
        yaw = self.flight.est().yaw
        return int(round(math.degrees(yaw) % 360.0 * 100)) % 36000

    # ---- producers --------------------------------------------------------------------
    def sys_status(self) -> MAVLinkMessage:
        f, c = self.flight, self.flight.ap.commander
        health = SENSORS
        if not c.armed and c.prearm_failure():
            health &= ~mav.MAV_SYS_STATUS_PREARM_CHECK
        if c.battery_level >= 2:
            health &= ~mav.MAV_SYS_STATUS_SENSOR_BATTERY
        health &= ~failure_health_mask(f.failures)  # issue 9: failed units (vfc.link.command)
        present = SENSORS | (mav.MAV_SYS_STATUS_GEOFENCE if self.ep.mission.fence else 0)
        b = f.failures.battery_view(f.plant.battery(f.x))  # issue 9: a faulted monitor's reading
        volt = min(int(b["voltage_v"] * 1000), UINT16_MAX - 1) if math.isfinite(b["voltage_v"]) else UINT16_MAX
        remaining = int(round(b["soc"] * 100)) if math.isfinite(b["soc"]) else -1
        enabled = present
        if f.sensing is not None:  # bits that follow the estimator (vfc.estimator.onboard)
            present, enabled, health = f.sensing.sys_status_bits(present, health)
        stats = [lk.stats for lk in self.ep.links]
        bad = sum(s.bad for s in stats)
        total = bad + sum(s.messages for s in stats)
        drop = int(10000 * bad / total) if total else 0
        return mav.MAVLink_sys_status_message(
            present,
            enabled,
            health | (present & ~SENSORS),
            self._load(),
            volt,  # UINT16_MAX: unknown (no battery, or its monitor is off)
            min(int(b["current_a"] * 100), INT16_MAX) if math.isfinite(b["current_a"]) else -1,
            max(-1, min(remaining, 100)),
            min(drop, 10000),
            min(bad, UINT16_MAX),
            0,
            0,
            0,
            0,
        )

    def _load(self) -> int:
        """Main-loop load in 0.1 % steps: CPU time over wall time since the last SYS_STATUS."""
        cpu0, wall0, last = self._cpu
        cpu, wall = time.process_time(), time.monotonic()
        if wall - wall0 < 0.5:
            return last
        load = min(1000, int(1000 * (cpu - cpu0) / (wall - wall0)))
        self._cpu = (cpu, wall, load)
        return load

    def system_time(self) -> MAVLinkMessage:
        return mav.MAVLink_system_time_message(int(time.time() * 1e6), self.boot_ms)

    def gps_raw_int(self) -> MAVLinkMessage:
        if self.flight.sensing is not None:  # the simulated receiver (vfc.estimator.onboard)
            return mav.MAVLink_gps_raw_int_message(*self.flight.sensing.gps_raw_int())
        x = self.flight.x
        lat, lon, alt = self._global()
        vn, ve = x[S_VEL], x[S_VEL + 1]
        gs = math.hypot(vn, ve)
        cog = int(round(math.degrees(math.atan2(ve, vn)) % 360 * 100)) % 36000 if gs > 0.1 else UINT16_MAX
        return mav.MAVLink_gps_raw_int_message(
            self.boot_us,
            mav.GPS_FIX_TYPE_3D_FIX,
            int(round(lat * 1e7)),
            int(round(lon * 1e7)),
            int(round(alt * 1000)),
            70,
            110,
            min(int(gs * 100), UINT16_MAX - 1),
            cog,
            14,
            int(round(alt * 1000)),
            500,
            800,
            150,
            50000,
            0,
        )

    def odometry(self) -> MAVLinkMessage:
        """ODOMETRY (PX4's ODOMETRY stream): on sensors the EKF's (vfc.estimator.onboard), else the plant's state
        with unknown covariances (NaN first elements, as common.xml asks)."""
        if self.flight.sensing is not None:
            return mav.MAVLink_odometry_message(*self.flight.sensing.odometry())
        x = self.flight.x
        q = [float(c) for c in x[S_QUAT:S_QUAT + 4]]
        v_body = self.flight.plant.rotation(x).T @ x[S_VEL:S_VEL + 3]
        nan = [math.nan] * 21
        return mav.MAVLink_odometry_message(
            self.boot_us, mav.MAV_FRAME_LOCAL_NED, mav.MAV_FRAME_BODY_FRD, x[S_POS], x[S_POS + 1], x[S_POS + 2], q,
            float(v_body[0]), float(v_body[1]), float(v_body[2]), x[S_RATE], x[S_RATE + 1], x[S_RATE + 2], nan, nan,
            0, mav.MAV_ESTIMATOR_TYPE_AUTOPILOT, 100)

    def attitude(self) -> MAVLinkMessage:
        x = self._x()
        roll, pitch, yaw = self.flight.plant.euler(x)
        return mav.MAVLink_attitude_message(
            self.boot_ms, roll, pitch, yaw, x[S_RATE], x[S_RATE + 1], x[S_RATE + 2]
        )

    def attitude_quaternion(self) -> MAVLinkMessage:
        x = self._x()
        return mav.MAVLink_attitude_quaternion_message(
            self.boot_ms,
            x[S_QUAT],
            x[S_QUAT + 1],
            x[S_QUAT + 2],
            x[S_QUAT + 3],
            x[S_RATE],
            x[S_RATE + 1],
            x[S_RATE + 2],
            [0.0, 0.0, 0.0, 0.0],
        )

    def local_position_ned(self) -> MAVLinkMessage | None:
        s = self.flight.sensing
        if s is not None and not s.ekf.local_position_valid:
            return None  # PX4 sends it only while xy_valid and v_xy_valid
        x = self._x()
        return mav.MAVLink_local_position_ned_message(
            self.boot_ms, x[S_POS], x[S_POS + 1], x[S_POS + 2], x[S_VEL], x[S_VEL + 1], x[S_VEL + 2]
        )

    def global_position_int(self) -> MAVLinkMessage:
        x = self._x()
        lat, lon, alt = self._global()

        def cms(v: float) -> int:
            return max(-INT16_MAX, min(INT16_MAX, int(round(v * 100))))

        return mav.MAVLink_global_position_int_message(
            self.boot_ms,
            int(round(lat * 1e7)),
            int(round(lon * 1e7)),
            int(round(alt * 1000)),
            int(round(-x[S_POS + 2] * 1000)),
            cms(x[S_VEL]),
            cms(x[S_VEL + 1]),
            cms(x[S_VEL + 2]),
            self._heading_cdeg(),
        )

    def nav_controller_output(self) -> MAVLinkMessage:
        f = self.flight
        ap, x = f.ap, self._x()
        seg = ap.nav.segment
        end = seg.sample(seg.duration)[0] if math.isfinite(seg.duration) else ap.sp[0]
        dn, de = end[0] - x[S_POS], end[1] - x[S_POS + 1]
        dist = math.hypot(dn, de) if math.isfinite(dn) and math.isfinite(de) else 0.0
        bearing = int(round(math.degrees(math.atan2(de, dn)))) if dist > 0.1 else 0
        alt_err = (x[S_POS + 2] - end[2]) if math.isfinite(end[2]) else 0.0
        w, qx, qy, qz = ap.q_sp
        roll_sp = math.degrees(math.atan2(2 * (w * qx + qy * qz), 1 - 2 * (qx * qx + qy * qy)))
        pitch_sp = math.degrees(math.asin(max(-1.0, min(1.0, 2 * (w * qy - qz * qx)))))
        yaw_sp = int(round(math.degrees(ap.yaw_sp))) if math.isfinite(ap.yaw_sp) else 0
        return mav.MAVLink_nav_controller_output_message(
            roll_sp, pitch_sp, yaw_sp, bearing, min(int(dist), UINT16_MAX), alt_err, 0.0, 0.0
        )

    def vfr_hud(self) -> MAVLinkMessage:
        f = self.flight
        x = self._x()
        gs = math.hypot(x[S_VEL], x[S_VEL + 1])
        w_max = f.vehicle.rotors.w_max
        throttle = sum(x[S_ROTOR + i] ** 2 for i in range(4)) / (4 * w_max * w_max) if f.ap.armed else 0.0
        _, _, alt = self._global()
        return mav.MAVLink_vfr_hud_message(
            gs, gs, self._heading_cdeg() // 100, int(round(100 * min(throttle, 1.0))), alt, -x[S_VEL + 2]
        )

    def altitude(self) -> MAVLinkMessage:
        up = -self._x()[S_POS + 2]
        _, _, alt = self._global()
        return mav.MAVLink_altitude_message(self.boot_us, alt, alt, up, up, up, up)

    def battery_status(self) -> MAVLinkMessage:
        f, c = self.flight, self.flight.ap.commander
        b = f.failures.battery_view(f.plant.battery(f.x))  # issue 9: a faulted monitor's reading
        bat = f.vehicle.battery
        cells = [UINT16_MAX] * 10
        if bat is None or not math.isfinite(b["voltage_v"]):
            return mav.MAVLink_battery_status_message(
                0,
                mav.MAV_BATTERY_FUNCTION_ALL,
                mav.MAV_BATTERY_TYPE_LIPO,
                INT16_MAX,
                cells,
                -1,
                -1,
                -1,
                -1,
                0,
                0,
                [0] * 4,
                0,
                0,
            )
        cells[0] = min(int(b["voltage_v"] * 1000), UINT16_MAX - 1)
        soc = max(0.0, min(1.0, b["soc"]))
        used_mah = int((1.0 - soc) * bat.capacity_ah * 1000)
        used_hj = int((1.0 - soc) * f.e_cap / 100)  # from the reading (the truth unless a fault falsifies it)
        power = b["power_w"]
        remaining_s = int(soc * f.e_cap / power) if power > 1.0 else 0
        state = {
            0: mav.MAV_BATTERY_CHARGE_STATE_OK,
            1: mav.MAV_BATTERY_CHARGE_STATE_LOW,
            2: mav.MAV_BATTERY_CHARGE_STATE_CRITICAL,
        }.get(c.battery_level, mav.MAV_BATTERY_CHARGE_STATE_EMERGENCY)
        if f.battery_empty:
            state = mav.MAV_BATTERY_CHARGE_STATE_FAILED
        return mav.MAVLink_battery_status_message(
            0,
            mav.MAV_BATTERY_FUNCTION_ALL,
            mav.MAV_BATTERY_TYPE_LIPO,
            INT16_MAX,
            cells,
            min(int(b["current_a"] * 100), INT16_MAX),
            used_mah,
            used_hj,
            int(round(soc * 100)),
            remaining_s,
            state,
            [0] * 4,
            mav.MAV_BATTERY_MODE_UNKNOWN,
            0,
        )

    def home_position(self) -> MAVLinkMessage:
        hn, he = self.flight.ap.nav.home_local
        lat, lon, alt = local_to_global(self.flight.home, hn, he, 0.0)
        return mav.MAVLink_home_position_message(
            int(round(lat * 1e7)),
            int(round(lon * 1e7)),
            int(round(alt * 1000)),
            hn,
            he,
            0.0,
            [1.0, 0.0, 0.0, 0.0],
            0.0,
            0.0,
            0.0,
            self.boot_us,
        )

    def flight_information(self) -> MAVLinkMessage:
        f = self._times
        return mav.MAVLink_flight_information_message(
            self.boot_ms, f.armed_utc_us, f.takeoff_utc_us, (self.ep.heartbeat.uid & 0xFFFFFFFF) << 32 | f.flights,
            f.landed_boot_ms,
        )

    def gps_global_origin(self) -> MAVLinkMessage:
        """The local frame's origin, which is the field's home point (vfc's estimator never moves it)."""
        lat, lon, alt = self.flight.home
        return mav.MAVLink_gps_global_origin_message(
            int(round(lat * 1e7)), int(round(lon * 1e7)), int(round(alt * 1000)), self.boot_us
        )

    def landed_state(self) -> int:
        ap = self.flight.ap
        c = ap.commander
        nav = ap.nav
        if c.landed:
            return mav.MAV_LANDED_STATE_ON_GROUND
        if c.mode is Mode.TAKEOFF and nav.steps and nav.steps[0].kind == "seg":
            return mav.MAV_LANDED_STATE_TAKEOFF
        if (  # PX4: TAKEOFF while the mission's current set-point is a take-off, as in Takeoff mode
            c.mode is Mode.MISSION
            and nav.running_mission
            and 0 <= nav.current < len(nav.mission)
            and nav.mission[nav.current].command == mav.MAV_CMD_NAV_TAKEOFF
        ):
            return mav.MAV_LANDED_STATE_TAKEOFF
        if c.mode is Mode.LAND or ap.nav.is_landing:
            return mav.MAV_LANDED_STATE_LANDING
        return mav.MAV_LANDED_STATE_IN_AIR

    def extended_sys_state(self) -> MAVLinkMessage:
        return mav.MAVLink_extended_sys_state_message(mav.MAV_VTOL_STATE_UNDEFINED, self.landed_state())


class FlightTimes:
    """Arming, take-off and landing times for FLIGHT_INFORMATION (UTC from the wall clock when seen)."""

    def __init__(self) -> None:
        self.armed_utc_us = 0
        self.takeoff_utc_us = 0
        self.landed_boot_ms = 0
        self.flights = 0
        self._armed = False
        self._landed = True

    def update(self, commander, sim_t: float) -> None:
        if commander.armed and not self._armed:
            self.armed_utc_us, self.takeoff_utc_us = int(time.time() * 1e6), 0
            self.flights += 1
        elif not commander.armed:
            self.armed_utc_us = self.takeoff_utc_us = 0
        if commander.armed and self._landed and not commander.landed:
            self.takeoff_utc_us = int(time.time() * 1e6)
        if commander.landed and not self._landed:
            self.landed_boot_ms = int(sim_t * 1000) & 0xFFFFFFFF
        self._armed, self._landed = commander.armed, commander.landed
