"""The commander: arming, flight modes, land detection and failsafes, as an explicit state machine.

Every request answers (ok, reason), so the MAVLink layer can send ACCEPTED or
DENIED with a STATUSTEXT saying why. PX4 semantics: pre-arm checks name the
failing check; Mission mode needs a valid mission; auto-disarm after landing
(COM_DISARM_LAND) and when armed but never taking off (COM_DISARM_PRFLT);
battery failsafes by BAT_LOW/CRIT/EMERGEN_THR and COM_LOW_BAT_ACT; data-link
loss by NAV_DLL_ACT; offboard loss by COM_OF_LOSS_T and COM_OBL_RC_ACT.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from ground.missionfile import MissionItem

from . import mission as mi
from .geofence import FenceShape, fence_from_items
from .modes import Mode
from .navigator import Est, Event, Navigator

SEV_EMERGENCY, SEV_CRITICAL, SEV_WARNING, SEV_NOTICE, SEV_INFO = 0, 2, 4, 5, 6
LEVEL_TILT_MAX = math.radians(20.0)  # pre-arm "attitude level" check
# the land detector on the estimate (PX4 MulticopterLandDetector's "hit ground": commanded down, not moving)
LAND_LAG_M = 0.02       # vfc: the estimate this far above a descending set-point has stopped following it...
LAND_LAG_S = 1.0        # ...for this long (PX4's LNDMC_TRIG_TIME default) and the gap still grows
LAND_HAGL_M = 0.05      # vfc: with a range finder, contact needs it to read within this of its on-ground value
TAKEOFF_VZ_M_S = 0.1    # vfc: estimated climb rate that ends "landed" (about 5 sigma of `default`'s vz on the ground)


@dataclass
class Reply:
    ok: bool
    reason: str = ""
    # why a refusal happened, for the MAV_RESULT: "retry" waiting can fix it (TEMPORARILY_REJECTED),
    # "denied" the request's parameters are bad (DENIED), "failed" the state must change first (FAILED)
    kind: str = "failed"


NO_STATE = Reply(False, "no vehicle state yet", "retry")
# pre-arm failures that waiting alone can clear (the vehicle settles, lands, levels); the rest need action
WAIT_FIXABLE = ("no vehicle state yet", "Arming denied: vehicle not landed", "Arming denied: vehicle not level")


class Commander:
    def __init__(self, params, navigator: Navigator, events: list[Event]):
        self.params = params
        self.nav = navigator
        self.events = events
        self.mode = Mode.HOLD
        self.armed = False
        self.landed = True
        self.maybe_landed_since: float | None = None
        self.landed_since: float | None = 0.0
        self.armed_since = 0.0
        self.took_off = False
        self.battery_level = 0  # 0 ok, 1 low, 2 critical, 3 emergency
        self.failsafe: str | None = None
        self.crashed = False
        self.crash_reason = ""
        self.mission_valid = False
        self.mission_error = "no mission uploaded"
        self.link_lost = False
        self.offboard_last: float | None = None
        self.manual = (0.0, 0.0, 0.0, 0.0)
        self.est: Est | None = None
        self.link_now = 0.0  # the link clock (wall time in `vfc run`) at the last update
        self.preflight_check = None  # () -> PX4 "Preflight Fail: ..." text or "" (the estimator's checks)
        self.position_valid = True  # the estimator's horizontal position/velocity (vfc.failures judges it)
        # False: perfect sensing, a ground-contact switch (Est.on_ground); True: on sensors, ground contact is
        # judged from the estimate and the set-point alone, as PX4's land detector does
        self.contact_from_estimate = False
        self.dist_bottom = None  # () -> the range finder's height above ground, m, or NaN (PX4's dist_bottom)
        self._lag_since: tuple[float, float] | None = None  # (t, gap) when the estimate fell behind the descent

    # ---- helpers --------------------------------------------------------------------
    def say(self, t: float, text: str, severity: int = SEV_INFO) -> None:
        self.events.append(Event(t, "status", -1, text, severity))

    def _now(self) -> float:
        return self.est.t if self.est else 0.0

    # ---- missions -----------------------------------------------------------------
    def set_mission(self, items: list[MissionItem], home) -> Reply:
        """Validate a whole mission; on success it replaces the stored one."""
        try:
            mi.validate(items, home, self.params)
        except mi.MissionError as exc:
            return Reply(False, str(exc))
        if self.armed and self.mode is Mode.MISSION and self.nav.running_mission:
            # replace the flying mission only as a whole; restart at the same index if it still exists
            cur = self.nav.current if self.nav.current < len(items) else 0
            self.nav.load_mission(items)
            self.nav.current = cur
            if self.est is not None:
                self.nav.start_mission(self.est, cur)
        else:
            self.nav.load_mission(items)
        self.mission_valid = bool(items)
        self.mission_error = "" if items else "the mission is empty"
        return Reply(True)

    # ---- arming -------------------------------------------------------------------
    def prearm_failure(self) -> str:
        est = self.est
        if est is None:
            return "no vehicle state yet"
        if not self.landed:
            return "Arming denied: vehicle not landed"
        if self.preflight_check is not None:
            failure = self.preflight_check()
            if failure:
                return failure
        w, x, y, z = est.q
        tilt = math.acos(max(-1.0, min(1.0, 1 - 2 * (x * x + y * y))))
        if tilt > LEVEL_TILT_MAX:
            return f"Arming denied: vehicle not level ({math.degrees(tilt):.0f} deg tilt)"
        bat_min = self.params.get("COM_ARM_BAT_MIN")
        if bat_min < 0:  # PX4: a negative COM_ARM_BAT_MIN means BAT_CRIT_THR
            bat_min = self.params.get("BAT_CRIT_THR")
        if est.soc <= bat_min:
            return f"Arming denied: battery {est.soc * 100:.0f}% at or below {bat_min * 100:.0f}%"
        if self.mode is Mode.MISSION and not self.mission_valid:
            return f"Arming denied: no valid mission ({self.mission_error})"
        if self.crashed:
            return f"Arming denied: vehicle crashed ({self.crash_reason})"
        return ""

    def arm(self, force: bool = False) -> Reply:
        if self.armed:
            return Reply(True)
        failure = "" if force else self.prearm_failure()
        if failure:
            self.say(self._now(), failure, SEV_CRITICAL)
            return Reply(False, failure, "retry" if failure.startswith(WAIT_FIXABLE) else "failed")
        self.armed = True
        self.armed_since = self._now()
        self.took_off = False
        self.failsafe = None
        self.say(self._now(), "Armed", SEV_INFO)
        if self.est is not None:
            self.nav.hold_here(self.est)
            if self.mode is Mode.MISSION:
                self.nav.start_mission(self.est, 0 if self.nav.mission_finished else None)
            elif self.mode is Mode.TAKEOFF:
                self.nav.takeoff(self.est, self.params.get("MIS_TAKEOFF_ALT"))
        return Reply(True)

    def disarm(self, force: bool = False, reason: str = "Disarmed") -> Reply:
        if not self.armed:
            return Reply(True)
        if not force and not self.landed:
            return Reply(False, "Disarming denied: not landed")
        self.armed = False
        self.say(self._now(), reason, SEV_INFO)
        if self.mode in (Mode.LAND, Mode.RETURN, Mode.TAKEOFF, Mode.MISSION) and not self.nav.running_mission:
            self.mode = Mode.HOLD
        return Reply(True)

    # ---- modes --------------------------------------------------------------------
    def set_mode(self, mode: Mode, reason: str = "") -> Reply:
        est = self.est
        if est is None:
            return NO_STATE
        if self.failsafe and self.battery_level >= 3 and mode is not Mode.LAND and not self.landed:
            return Reply(False, "Mode change denied: emergency battery failsafe, landing")
        if mode is Mode.MISSION and not self.mission_valid:
            return Reply(False, f"Mode change denied: no valid mission ({self.mission_error})")
        if mode is Mode.OFFBOARD and not self._offboard_alive(self.link_now):
            return Reply(False, "Mode change denied: no offboard set-points (stream them first)")
        previous = self.mode
        self.mode = mode
        if previous is not mode and reason:
            self.say(est.t, reason, SEV_WARNING)
        self._enter(mode, est)
        return Reply(True)

    def _enter(self, mode: Mode, est: Est) -> None:
        nav = self.nav
        if not self.armed:
            nav.hold_here(est)
            return
        if mode is Mode.HOLD:
            if self.landed:
                nav.hold_here(est)
            else:
                nav.hold(est)
        elif mode is Mode.MISSION:
            nav.start_mission(est)
        elif mode is Mode.TAKEOFF:
            nav.takeoff(est, max(self.params.get("MIS_TAKEOFF_ALT"), 0.5))
        elif mode is Mode.LAND:
            nav.land(est)
        elif mode is Mode.RETURN:
            nav.rtl(est)
        elif mode is Mode.ORBIT:
            # PX4's Orbit entered without parameters: circle the current position, 5 m at 1 m/s
            nav.orbit(est, (est.pos[0], est.pos[1]), 5.0, 1.0)
        elif mode in (Mode.POSITION, Mode.ALTITUDE):
            self._apply_sticks(est, entering=True)
        elif mode is Mode.OFFBOARD:
            pass  # the next set-point drives the navigator

    def _ceiling_m(self) -> float:
        """The highest altitude above home a command may ask for: the geofence's, else the mission limit."""
        return self.params.get("GF_MAX_VER_DIST") or mi.MAX_ALTITUDE_M

    # ---- direct commands (MAVLink commands map onto these) ---------------------------
    def takeoff(self, altitude: float | None = None) -> Reply:
        est = self.est
        if est is None:
            return NO_STATE
        alt = self.params.get("MIS_TAKEOFF_ALT") if altitude is None or math.isnan(altitude) else altitude
        if alt <= 0:
            return Reply(False, f"Takeoff denied: altitude {alt:g} m must be positive", "denied")
        ceiling = self._ceiling_m()
        if not alt <= ceiling:
            return Reply(False, f"Takeoff denied: altitude {alt:g} m is above the {ceiling:g} m limit", "denied")
        if not self.armed:
            reply = self.arm()
            if not reply.ok:
                return reply
        self.mode = Mode.TAKEOFF
        self.nav.takeoff(est, alt)
        return Reply(True)

    def goto(self, target: tuple[float, float, float], heading: float | None = None) -> Reply:
        est = self.est
        if est is None or not self.armed or self.landed:
            return Reply(False, "Reposition denied: not flying")
        alt = -target[2]
        ceiling = self._ceiling_m()
        if not (math.isfinite(alt) and 0.0 <= alt <= ceiling):
            return Reply(False, f"Reposition denied: altitude {alt:g} m is outside 0-{ceiling:g} m", "denied")
        reach = self.params.get("GF_MAX_HOR_DIST") or math.inf
        dist = math.hypot(target[0], target[1])
        if not dist <= reach:
            return Reply(False, f"Reposition denied: {dist:.0f} m from home, beyond GF_MAX_HOR_DIST {reach:g} m", "denied")
        self.mode = Mode.HOLD
        self.nav.goto(est, target, heading)
        return Reply(True)

    def orbit(self, centre: tuple[float, float], radius: float, speed: float, down: float | None = None) -> Reply:
        est = self.est
        if est is None or not self.armed or self.landed:
            return Reply(False, "Orbit denied: not flying")
        if not 0.1 <= abs(radius) <= 1000.0:
            return Reply(False, f"Orbit denied: radius {radius:g} m is outside 0.1-1000 m", "denied")
        self.mode = Mode.ORBIT
        self.nav.orbit(est, centre, radius, speed, down)
        return Reply(True)

    def set_home(self, north: float, east: float) -> Reply:
        """Move home (where Return lands) to a point north/east of the local origin (DO_SET_HOME)."""
        if not (math.isfinite(north) and math.isfinite(east)):
            return Reply(False, "Set home denied: position is not finite", "denied")
        limit = self.params.get("GF_MAX_HOR_DIST")
        if limit > 0 and math.hypot(north, east) > limit:
            return Reply(False, f"Set home denied: {math.hypot(north, east):.0f} m out, beyond GF_MAX_HOR_DIST",
                         "denied")
        self.nav.home_local = (north, east)
        self.say(self._now(), "Home position set", SEV_INFO)
        return Reply(True)

    def change_speed(self, kind: int, speed: float) -> Reply:
        """DO_CHANGE_SPEED: a positive speed, or -2 for the default (common.xml), per speed type."""
        if not (math.isfinite(speed) and (speed > 0 or speed == -2)):
            return Reply(False, f"Speed change denied: {speed} m/s", "denied")
        s = self.nav.speeds
        if speed == -2:
            default = self.nav.default_speeds()
            speed = {0: default.cruise, 1: default.cruise, 2: default.climb, 3: default.descent}.get(kind, 0.0)
        if kind in (0, 1):
            s.cruise = min(speed, self.params.get("MPC_XY_VEL_MAX"))
        elif kind == 2:
            s.climb = min(speed, self.params.get("MPC_Z_VEL_MAX_UP"))
        elif kind == 3:
            s.descent = min(speed, self.params.get("MPC_Z_VEL_MAX_DN"))
        else:
            return Reply(False, f"Speed change denied: speed type {kind}", "denied")
        return Reply(True)

    def manual_control(self, x: float, y: float, z: float, r: float) -> None:
        """Sticks in [-1, 1]: x forward, y right, z up (0 = hold altitude), r yaw right."""
        sticks = tuple(min(max(v, -1.0), 1.0) if math.isfinite(v) else 0.0 for v in (x, y, z, r))
        changed = max(abs(a - b) for a, b in zip(sticks, self.manual)) > 1e-3
        self.manual = sticks
        # a stream of the same sticks (MANUAL_CONTROL comes at 10-50 Hz) must not re-plan the set-point
        if changed and self.est is not None and self.armed and self.mode in (Mode.POSITION, Mode.ALTITUDE):
            self._apply_sticks(self.est)

    def _apply_sticks(self, est: Est, entering: bool = False) -> None:
        x, y, z, r = self.manual
        p = self.params
        c, s = math.cos(est.yaw), math.sin(est.yaw)
        yaw_rate = r * math.radians(p.get("MPC_MAN_Y_MAX"))
        vz = -z * (p.get("MPC_Z_VEL_MAX_UP") if z > 0 else p.get("MPC_Z_VEL_MAX_DN"))
        if self.mode is Mode.POSITION:
            if x == y == z == r == 0.0:
                if self._sticks_were_moving or entering:
                    self.nav.hold(est)  # sticks released: brake and hold position
                self._sticks_were_moving = False
                return
            vmax = p.get("MPC_VEL_MANUAL")
            self.nav.velocity(est, ((c * x - s * y) * vmax, (s * x + c * y) * vmax, vz), yaw_rate,
                              hold_altitude=(z == 0.0))
        else:
            tilt = math.tan(math.radians(p.get("MPC_MAN_TILT_MAX"))) * 9.81
            self.nav.tilt(est, ((c * x - s * y) * tilt, (s * x + c * y) * tilt), vz, yaw_rate)
        self._sticks_were_moving = True

    _sticks_were_moving = False

    def offboard_setpoint(self, now: float, position=None, velocity=None, yaw=None, yaw_rate=0.0) -> None:
        """A SET_POSITION_TARGET_* set-point; `now` on the link's clock."""
        self.offboard_last = now
        est = self.est
        if est is None or self.mode is not Mode.OFFBOARD or not self.armed:
            self._offboard_pending = (position, velocity, yaw, yaw_rate)
            return
        self._apply_offboard(est, position, velocity, yaw, yaw_rate)

    _offboard_pending = None

    def _apply_offboard(self, est, position, velocity, yaw, yaw_rate) -> None:
        if position is not None and all(math.isfinite(v) for v in position):
            self.nav.position(est, position, velocity or (0.0, 0.0, 0.0), yaw, yaw_rate or 0.0)
        elif velocity is not None:
            self.nav.velocity(est, velocity, yaw_rate or 0.0)

    def _offboard_alive(self, now: float) -> bool:
        return self.offboard_last is not None and now - self.offboard_last <= self.params.get("COM_OF_LOSS_T")

    # ---- link loss (called by the MAVLink layer, on wall time) --------------------------
    def on_link_lost(self) -> None:
        if self.link_lost:
            return
        self.link_lost = True
        t = self._now()
        action = self.params.get("NAV_DLL_ACT")
        self.say(t, "Data link lost", SEV_CRITICAL)
        if not self.armed or self.landed or action == 0:
            return
        self._failsafe_action(action, "data link lost")

    def on_link_regained(self) -> None:
        if self.link_lost:
            self.link_lost = False
            self.say(self._now(), "Data link regained", SEV_INFO)

    def _failsafe_action(self, action: int, why: str) -> None:
        """PX4 NAV_DLL_ACT / NAV_RCL_ACT values: 1 hold, 2 return, 3 land, 5 terminate, 6 disarm."""
        self.failsafe = why
        if action == 1:
            self.set_mode(Mode.HOLD, f"Failsafe: {why}, holding")
        elif action == 2:
            self.set_mode(Mode.RETURN, f"Failsafe: {why}, returning")
        elif action == 3:
            self.set_mode(Mode.LAND, f"Failsafe: {why}, landing")
        elif action in (5, 6):
            self.say(self._now(), f"Failsafe: {why}, {'terminating' if action == 5 else 'disarming'}",
                     SEV_EMERGENCY)
            self.disarm(force=True, reason="Disarmed by failsafe")

    # ---- failures (vfc.failures detects them; the reactions are PX4's) ------------------
    def on_motor_failure(self, motor: int) -> None:
        """FD_ACT_EN's detector found a stopped motor: announce it, then COM_ACT_FAIL_ACT
        (0 warning, 1 hold, 2 land, 3 return, 4 terminate). CA_FAILURE_MODE 1 would drop the motor
        from the allocation; a quadrotor has no allocation left that controls roll, pitch and yaw."""
        t = self._now()
        self.say(t, f"Motor failure detected: motor {motor}", SEV_EMERGENCY)
        if self.params.get("CA_FAILURE_MODE") == 1:
            self.say(t, "Motor failure: a quadrotor cannot fly without it, control will be lost", SEV_CRITICAL)
        if not self.armed or self.landed:
            return
        action = self.params.get("COM_ACT_FAIL_ACT")
        self.failsafe = "motor failure" if action else self.failsafe
        if action == 1:
            self.set_mode(Mode.HOLD, "Failsafe: motor failure, holding")
        elif action == 2:
            self.set_mode(Mode.LAND, "Failsafe: motor failure, landing")
        elif action == 3:
            self.set_mode(Mode.RETURN, "Failsafe: motor failure, returning")
        elif action == 4:
            self.say(t, "Failsafe: motor failure, terminating", SEV_EMERGENCY)
            self.disarm(force=True, reason="Disarmed by failsafe")

    def on_position_lost(self) -> str:
        """The estimator's local position became invalid (dead reckoning past EKF2_NOAID_TOUT or
        eph beyond COM_POS_FS_EPH): PX4's mode fallback. Position mode falls back to Altitude; an
        auto mode (Hold, Mission, Return, Land all need a position) descends blind."""
        t = self._now()
        self.say(t, "Local position estimate invalid", SEV_CRITICAL)
        if not self.armed or self.landed:
            return "warning only (not flying)"
        self.failsafe = "position lost"
        if self.mode is Mode.POSITION:
            self.set_mode(Mode.ALTITUDE, "Failsafe activated: no position, Altitude")
            return "Altitude mode"
        if self.mode is Mode.ALTITUDE:
            return "stays in Altitude"
        self.say(t, "Failsafe activated", SEV_CRITICAL)
        self.set_mode(Mode.LAND, "Failsafe: blind land")
        return "blind land"

    # ---- the periodic update (navigator rate) -----------------------------------------
    def update(self, est: Est, link_now: float) -> None:
        self.est = est
        self.link_now = link_now
        self._land_detector(est)
        self._battery(est)
        if self.mode is Mode.OFFBOARD and self.armed:
            if self._offboard_pending is not None:
                self._apply_offboard(est, *self._offboard_pending)
                self._offboard_pending = None
            if not self._offboard_alive(link_now):
                fallback = {0: Mode.POSITION, 1: Mode.ALTITUDE, 2: Mode.POSITION, 3: Mode.RETURN, 4: Mode.LAND,
                            5: Mode.HOLD}.get(self.params.get("COM_OBL_RC_ACT"), Mode.HOLD)
                if fallback in (Mode.POSITION, Mode.ALTITUDE):
                    self.manual = (0.0, 0.0, 0.0, 0.0)
                self.failsafe = "offboard lost"
                self.set_mode(fallback, f"Failsafe: offboard set-points lost, {fallback.label}")
        self._geofence(est)
        if self.armed:
            self.nav.update(est, self.landed)
            if self.mode is Mode.TAKEOFF and self.nav.steps and self.nav.steps[0].kind == "forever":
                self.mode = Mode.HOLD  # PX4: Takeoff hands over to Hold at the take-off altitude
        # auto-disarm
        if self.armed and self.landed and self.landed_since is not None:
            after_flight = self.params.get("COM_DISARM_LAND")
            preflight = self.params.get("COM_DISARM_PRFLT")
            waited = est.t - max(self.landed_since, self.armed_since)
            if self.took_off and after_flight > 0 and waited >= after_flight:
                self.disarm(reason="Disarmed after landing")
            elif not self.took_off and preflight > 0 and waited >= preflight and not self._climb_commanded():
                self.disarm(reason="Disarmed: no takeoff after arming")

    def _climb_commanded(self) -> bool:
        sp = self.nav.setpoint(self.est.t)[0]
        return (not math.isnan(sp[0][2]) and sp[0][2] < -0.05) or sp[1][2] < -0.01

    def _land_detector(self, est: Est) -> None:
        """Landed when the vehicle is on the ground and still for 0.3 s. On the ground: the contact switch with
        perfect sensing; on sensors, PX4's test on the estimate (see _estimated_contact)."""
        # PX4's land detector judges horizontal movement only while the horizontal velocity is valid
        # (dead reckoning past EKF2_NOAID_TOUT: a blind landing must still be detected)
        moving_xy = self.position_valid and math.hypot(est.vel[0], est.vel[1]) >= 0.2
        on_ground = self._estimated_contact(est) if self.contact_from_estimate else est.on_ground
        still = on_ground and abs(est.vel[2]) < 0.05 and not moving_xy
        if self.landed:
            if self._took_off(est):
                self.landed = False
                self.landed_since = None
                self.took_off = True
                self.events.append(Event(est.t, "takeoff"))
            return
        if still:
            if self.maybe_landed_since is None:
                self.maybe_landed_since = est.t
            elif est.t - self.maybe_landed_since >= 0.3:
                self.landed = True
                self.landed_since = est.t
                self.maybe_landed_since = None
                self.events.append(Event(est.t, "landed"))
                self.say(est.t, "Landing detected", SEV_INFO)
        else:
            self.maybe_landed_since = None

    def _took_off(self, est: Est) -> bool:
        if not self.contact_from_estimate:
            return not est.on_ground and -est.pos[2] > 0.05
        # on the estimate: armed, asked to climb, and climbing (the estimated height drifts on the ground,
        # so a height alone would not do)
        return self.armed and est.vel[2] < -TAKEOFF_VZ_M_S and self._climb_commanded()

    def _estimated_contact(self, est: Est) -> bool:
        """Ground contact from the estimate: the set-point descends (PX4's "in descend") but the estimated
        position no longer follows it (PX4's "hit ground": commanded down, not moving): it has stayed more than
        LAND_LAG_M above the set-point for LAND_LAG_S and the gap still grows. In the air the loops close such a
        gap within about a second (the estimate steps by centimetres when a GNSS or baro correction lands); on
        the ground it grows at the descent speed. The estimated height above home is not used: baro and GNSS
        leave it decimetres off; a range finder, when there is one, must also see the ground."""
        (p, v, _), _, _ = self.nav.setpoint(est.t)
        hagl = self.dist_bottom() if self.dist_bottom is not None else math.nan
        if v[2] <= 0.0 or hagl > LAND_HAGL_M:  # not descending, or the range finder sees the ground below
            self._lag_since = None
            return False
        if math.isnan(p[2]):
            return est.vel[2] < 0.3 * v[2]  # a velocity-only descent: not sinking at the commanded speed
        lag = est.pos[2] - p[2]
        if lag > -LAND_LAG_M:
            self._lag_since = None
            return False
        if self._lag_since is None:
            self._lag_since = (est.t, lag)
        t0, lag0 = self._lag_since
        return est.t - t0 >= LAND_LAG_S and lag < lag0

    def _battery(self, est: Est) -> None:
        p = self.params
        level = 0
        if est.soc <= p.get("BAT_EMERGEN_THR"):
            level = 3
        elif est.soc <= p.get("BAT_CRIT_THR"):
            level = 2
        elif est.soc <= p.get("BAT_LOW_THR"):
            level = 1
        if est.soc <= 0.0 and not self.landed and not self.crashed:
            self.crashed = True
            self.crash_reason = "battery empty in flight"
            self.say(est.t, "Crash: battery empty in flight", SEV_EMERGENCY)
        if level <= self.battery_level:
            return
        self.battery_level = level
        t = est.t
        pct = est.soc * 100
        if level == 1:
            self.say(t, f"Low battery: {pct:.0f}% remaining", SEV_WARNING)
            return
        action = p.get("COM_LOW_BAT_ACT")
        flying = self.armed and not self.landed
        if level == 2:
            self.say(t, f"Critical battery: {pct:.0f}% remaining", SEV_CRITICAL)
            if flying and action == 3:
                self.failsafe = "critical battery"
                self.set_mode(Mode.RETURN, "Failsafe: critical battery, returning")
            elif flying and action == 2:
                self.failsafe = "critical battery"
                self.set_mode(Mode.LAND, "Failsafe: critical battery, landing")
        elif level == 3:
            self.say(t, f"Emergency battery: {pct:.0f}% remaining", SEV_EMERGENCY)
            if flying and action in (2, 3):
                self.failsafe = "emergency battery"
                self.set_mode(Mode.LAND, "Failsafe: emergency battery, landing")

    fence: list[FenceShape] = []

    def set_fence(self, items: list[MissionItem]) -> Reply:
        """Replace the uploaded geofence (FENCE mission items) as a whole; [] removes it."""
        try:
            self.fence = fence_from_items(items, self.nav.home)
        except mi.MissionError as exc:
            return Reply(False, str(exc))
        return Reply(True)

    def _geofence(self, est: Est) -> None:
        p = self.params
        hor, ver = p.get("GF_MAX_HOR_DIST"), p.get("GF_MAX_VER_DIST")
        if not self.armed or self.landed or self.failsafe == "geofence":
            return
        breach = (hor > 0 and math.hypot(est.pos[0], est.pos[1]) > hor) or (ver > 0 and -est.pos[2] > ver)
        if self.fence and not breach:
            inside = [(s, s.contains(est.pos[0], est.pos[1])) for s in self.fence]
            inclusions = [ok for s, ok in inside if s.inclusion]
            breach = (bool(inclusions) and not any(inclusions)) or any(ok for s, ok in inside if not s.inclusion)
        if not breach:
            return
        action = p.get("GF_ACTION")
        self.say(est.t, "Geofence breached", SEV_CRITICAL)
        self.failsafe = "geofence"
        if action == 2:
            self.set_mode(Mode.HOLD, "Failsafe: geofence, holding")
        elif action == 3:
            self.set_mode(Mode.RETURN, "Failsafe: geofence, returning")
        elif action == 5:
            self.set_mode(Mode.LAND, "Failsafe: geofence, landing")
        elif action == 4:
            self.disarm(force=True, reason="Failsafe: geofence, terminated")
