"""The navigator: turns modes and mission items into set-point trajectories.

It runs at the navigator rate (20 Hz by default); the position loop samples the
current segment at its own rate, so set-points are smooth between navigator
ticks. A mission item becomes a short list of steps (fly a segment, yaw, wait,
land); an item is done when its steps are, and "item reached" is reported when
its position is reached, as MAVLink's MISSION_ITEM_REACHED means.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

from ground.missionfile import MissionItem

from . import mission as mi
from .trajectory import RAMP_ACC_PEAK, STOP_JERK_SHARE, Brake, Circle, Corner, Descend, Hold, Line, Segment, YawMove, ramp_time, wrap_pi


@dataclass(slots=True)
class Est:
    """What the autopilot knows of the vehicle (perfect sensing: the plant's true state)."""

    t: float
    pos: tuple[float, float, float]
    vel: tuple[float, float, float]
    q: tuple[float, float, float, float]
    rates: tuple[float, float, float]
    yaw: float
    soc: float
    on_ground: bool  # the ground-contact switch (a rangefinder reading 0)
    load_rel_vel: tuple[float, float, float] | None = None
    voltage: float = math.nan  # battery terminal voltage, V (the power module's reading)


G = 9.81
CORNER_MAX_DEG = 120.0  # turns sharper than this stop at the waypoint (a reversal is no corner)
# The yaw-rate loop (P on the rate, no feed-forward of the yaw acceleration) follows its set-point about
# 80 ms late on the F450 (its yaw torque is the rotors' reaction torque, a fifth of the roll/pitch
# authority): fed the rate the heading trajectory has 80 ms later, a 90 deg turn at 60 deg/s ends
# 0.6 deg past its heading instead of 1.5 deg (issue 8 acceptance 6: <= 1 deg).
YAW_RATE_LEAD_S = 0.08
CHAIN_SLACK_S = 0.1
LOAD_NEAR_M = 0.05  # a slung load can rest on the ground within this of its cable's length above it
LOAD_HELD_M = 0.003  # the landing set-point this far below a vehicle that stopped descending: it is held up  # a through-segment that ended longer ago than this starts its successor now


def horizontal_accel_limit(params, margin: float = 0.8) -> float:
    """The horizontal acceleration a trajectory may ask for: a share of g tan(MPC_TILTMAX_AIR), so the
    set-point stays inside the tilt limit with room for the feedback (PX4 warns when MPC_ACC_HOR
    asks for more than the tilt allows)."""
    return margin * G * math.tan(math.radians(params.get("MPC_TILTMAX_AIR")))


@dataclass
class Step:
    kind: str  # "seg", "yaw", "wait", "land", "reached", "forever"
    segment: Segment | None = None
    value: float = 0.0
    heading: float | None = None  # absolute yaw to turn to during a "seg"/"yaw" step
    rate: float = 0.0
    accept: float = 0.0  # horizontal acceptance radius of a "seg" step, m (0: NAV_ACC_RAD)
    through: bool = False  # a "seg" that ends moving (a corner flown through): the next starts at its end


@dataclass
class Event:
    t: float
    kind: str  # "item_reached", "mission_current", "mission_done", "status"
    seq: int = -1
    text: str = ""
    severity: int = 6  # MAV_SEVERITY: 6 info, 4 warning, 2 critical


@dataclass
class Speeds:
    """The speeds DO_CHANGE_SPEED and parameters set for autonomous flight."""

    cruise: float
    climb: float
    descent: float
    land: float
    accel: float
    jerk: float
    yaw_rate: float  # rad/s


class Navigator:
    """Set-point source for every mode. `setpoint(t)` is what the position loop follows."""

    def __init__(self, params, home: tuple[float, float, float], events: list[Event]):
        self.params = params
        self.home = home
        self.events = events
        self.segment: Segment = Hold((0.0, 0.0, 0.0))
        self.seg_t0 = 0.0
        self.yaw_move = YawMove(0.0, 0.0, 1.0)
        self.yaw_t0 = 0.0
        self.steps: list[Step] = []
        self.step_t0 = 0.0
        self.mission: list[MissionItem] = []
        self.current = 0
        self.running_mission = False
        self.jump_done: dict[int, int] = {}
        self.mission_finished = False
        self.landing = False
        self.speeds = self.default_speeds()
        self._now = 0.0
        self.drag_xy = 0.0  # the airframe's drag per mass, 1/s (the autopilot's model), for the accel budget
        # a slung load (the autopilot's airframe knowledge): its share of the hover thrust and its cable
        self.load_share = 0.0
        self.cable_length = 0.0
        self.load_resting = False  # landing: the load lies on the ground, the vehicle no longer carries it
        self._pending_corner: tuple[Corner | None, float] | None = None  # the corner the next item starts with
        self.last_reached = -1
        self._pos: tuple[float, float, float] | None = None  # the vehicle's position at the last update
        self.home_local = (0.0, 0.0)  # where Return goes, north/east of the local origin (DO_SET_HOME moves it)
        params.subscribe(self._param_changed)

    # ---- speeds --------------------------------------------------------------
    def default_speeds(self) -> Speeds:
        p = self.params
        return Speeds(cruise=p.get("MPC_XY_CRUISE"), climb=p.get("MPC_Z_V_AUTO_UP"),
                      descent=p.get("MPC_Z_V_AUTO_DN"), land=p.get("MPC_LAND_SPEED"),
                      accel=min(self._dyn("MPC_ACC_HOR"), horizontal_accel_limit(p)), jerk=self._dyn("MPC_JERK_AUTO"),
                      yaw_rate=math.radians(p.get("MPC_YAWRAUTO_MAX")))

    # SYS_VEHICLE_RESP >= 0 sets these from one figure, as PX4's mc_pos_control does (lerp over r^2)
    _RESPONSIVE = {"MPC_ACC_HOR": (2.0, 15.0), "MPC_ACC_UP_MAX": (1.0, 15.0), "MPC_ACC_DOWN_MAX": (0.8, 15.0),
                   "MPC_JERK_AUTO": (1.0, 25.0)}

    def _dyn(self, name: str) -> float:
        """An acceleration or jerk limit: the parameter, or SYS_VEHICLE_RESP's value when that is >= 0."""
        resp = self.params.get("SYS_VEHICLE_RESP")
        if resp >= 0.0 and name in self._RESPONSIVE:
            lo, hi = self._RESPONSIVE[name]
            return lo + (hi - lo) * resp * resp
        return self.params.get(name)

    def limited(self) -> tuple[float, float, float]:
        """(cruise, climb, descent) as flown: the asked speeds clamped to MPC_XY_VEL_MAX and
        MPC_Z_VEL_MAX_UP/DN (PX4 takes min(cruise, MPC_XY_VEL_MAX) so the trajectory is not capped
        behind its own back by the velocity loop)."""
        p, s = self.params, self.speeds
        xy_max = p.get("MPC_XY_VEL_MAX")
        cruise = min(s.cruise, xy_max) if xy_max > 0 else s.cruise
        return cruise, min(s.climb, p.get("MPC_Z_VEL_MAX_UP")), min(s.descent, p.get("MPC_Z_VEL_MAX_DN"))

    def takeoff_speed(self) -> float:
        """MPC_TKO_SPEED clamped to MPC_Z_VEL_MAX_UP, as PX4's parameters_update does."""
        return min(self.params.get("MPC_TKO_SPEED"), self.params.get("MPC_Z_VEL_MAX_UP"))

    def land_speed(self) -> float:
        return min(self.speeds.land, self.params.get("MPC_Z_VEL_MAX_DN"))

    _REPLAN = frozenset({"MPC_XY_VEL_MAX", "MPC_Z_VEL_MAX_UP", "MPC_Z_VEL_MAX_DN", "MPC_ACC_HOR",
                         "MPC_ACC_UP_MAX", "MPC_ACC_DOWN_MAX", "MPC_JERK_AUTO", "MPC_TILTMAX_AIR",
                         "MPC_YAWRAUTO_MAX", "SYS_VEHICLE_RESP"})

    def _param_changed(self, name: str, value) -> None:
        """A limit changed in flight: new limits for the next segments, and the leg being flown is
        re-planned from where its set-point is now (position and speed) to the same end."""
        if name not in self._REPLAN:
            return
        d = self.default_speeds()
        self.speeds.accel, self.speeds.jerk, self.speeds.yaw_rate = d.accel, d.jerk, d.yaw_rate
        cruise = self.limited()[0]
        if self._pending_corner is not None:  # the corner ahead is flown within the new limit too
            blend, vc = self._pending_corner
            vc = min(vc, cruise)
            self._pending_corner = (replace(blend, v_in=min(blend.v_in, cruise), v_out=vc)
                                    if blend is not None else None, vc)
        seg = self.segment
        if not isinstance(seg, Line) or not self.steps or self.steps[0].segment is not seg:
            return
        t = self._now
        te = t - self.seg_t0
        if te >= seg.duration:
            return
        pos, vel, _ = seg.sample(te)
        v_along = sum(vel[i] * seg.unit[i] for i in range(3))
        # the leg's own speeds (a take-off's, an RTL's cruise) within the new limits
        new = self._line(pos, seg.b, v0=max(v_along, 0.0), v1=min(seg.v1, cruise),
                         climb=min(seg.speed_up, self.params.get("MPC_Z_VEL_MAX_UP")), cruise=seg.speed_xy)
        self.steps[0].segment = new
        self.step_t0 = t
        self._set_segment(new, t)

    # ---- set-point -----------------------------------------------------------
    def setpoint(self, t: float):
        """((p, v, a), yaw, yaw_rate) at time t."""
        self._now = t
        self._chain_through(t)
        sp = self.segment.sample(t - self.seg_t0)
        yaw, yaw_rate = self.yaw_move.sample(t - self.yaw_t0)
        if isinstance(self.yaw_move, YawMove):
            # the yaw-rate feed-forward leads the heading by the yaw-rate loop's lag, so the vehicle's
            # rate follows the heading trajectory instead of trailing it and overshooting at its end
            yaw_rate = self.yaw_move.sample(t - self.yaw_t0 + YAW_RATE_LEAD_S)[1]
        return sp, yaw, yaw_rate

    def _chain_through(self, t: float) -> None:
        """A segment flown through (a corner's approach, the corner itself) hands over to the next one at the
        instant it ends, not at the next 20 Hz navigator tick: in between, the set-point would coast on
        past the end and then jump into the next segment mid-way (an acceleration step). The vehicle must
        still be within the acceptance radius (as of the last navigator tick), as update() asks."""
        for _ in range(16):
            s = self.steps[0] if self.steps else None
            if s is None or s.kind != "seg" or not s.through or s.segment is not self.segment:
                return
            t_end = self.seg_t0 + s.segment.duration
            if t < t_end or self._pos is None or not self._arrived_at(self._pos, s.segment, s.accept):
                return
            self.steps.pop(0)
            self._enter_step(t_end)

    def _sp_position(self, t: float) -> tuple[float, float, float]:
        return self.segment.sample(t - self.seg_t0)[0]

    def _set_segment(self, seg: Segment, t: float) -> None:
        self.segment = seg
        self.seg_t0 = t

    def _turn_to(self, heading: float, t: float, rate: float | None = None) -> None:
        yaw_now, _ = self.yaw_move.sample(t - self.yaw_t0)
        self.yaw_move = YawMove(yaw_now, wrap_pi(heading - yaw_now), rate or self.speeds.yaw_rate)
        self.yaw_t0 = t

    def _turn_by(self, delta: float, t: float, rate: float | None = None) -> None:
        yaw_now, _ = self.yaw_move.sample(t - self.yaw_t0)
        self.yaw_move = YawMove(yaw_now, delta, rate or self.speeds.yaw_rate)
        self.yaw_t0 = t

    def yaw_setpoint(self, t: float) -> float:
        return self.yaw_move.sample(t - self.yaw_t0)[0]

    def _line(self, a, b, v0: float = 0.0, v1: float = 0.0, climb: float | None = None,
              cruise: float | None = None) -> Line:
        """A leg within the limits: speeds clamped, vertical parts on MPC_ACC_UP_MAX / MPC_ACC_DOWN_MAX."""
        s, p = self.speeds, self.params
        vxy, vup, vdn = self.limited()
        if cruise is not None:
            vxy = min(cruise, vxy)
        # at speed the airframe's drag takes part of the tilt: what is left may accelerate the leg
        accel = max(min(s.accel, horizontal_accel_limit(p) - self.drag_xy * max(vxy, v0)), 0.5)
        return Line(a, b, vxy, vup if climb is None else climb, vdn, accel, s.jerk, v0=v0, v1=v1,
                    accel_up=self._dyn("MPC_ACC_UP_MAX"), accel_down=self._dyn("MPC_ACC_DOWN_MAX"))

    # ---- mode behaviours -------------------------------------------------------
    def reset_yaw(self, est: Est) -> None:
        self.yaw_move = YawMove(est.yaw, 0.0, 1.0)
        self.yaw_t0 = est.t

    def hold(self, est: Est) -> None:
        """Brake to a stop from the current motion and hold there (Hold mode)."""
        self._stop_mission()
        self._set_segment(Brake(est.pos, est.vel, self.speeds.accel, self.speeds.jerk), est.t)
        self._turn_to(self.yaw_setpoint(est.t), est.t)
        self.steps = [Step("forever")]

    def hold_here(self, est: Est) -> None:
        """Hold the current position exactly (on the ground, after arming)."""
        self._stop_mission()
        self._set_segment(Hold(est.pos), est.t)
        self.reset_yaw(est)
        self.steps = [Step("forever")]

    def takeoff(self, est: Est, altitude: float) -> None:
        self._stop_mission()
        self._set_segment(self._vertical(est.pos, -altitude, est), est.t)
        self.steps = [Step("seg", self.segment), Step("forever")]
        self.step_t0 = est.t

    def _vertical(self, start, z_target: float, est: Est) -> Line:
        climb = self.takeoff_speed() if est.on_ground else self.limited()[1]
        return self._line(start, (start[0], start[1], z_target), climb=climb)

    def land(self, est: Est) -> None:
        self._stop_mission()
        self.steps = self._land_steps(est.pos, est.pos)
        self._begin_steps(est)

    def goto(self, est: Est, target: tuple[float, float, float], heading: float | None = None) -> None:
        """Fly to a point and hold there (DO_REPOSITION, at the cruise speed its param1 set just before)."""
        cruise = self.speeds.cruise
        self._stop_mission()
        self.speeds.cruise = cruise
        start = est.pos
        self._set_segment(Brake(start, est.vel, self.speeds.accel, self.speeds.jerk), est.t)
        stop = self.segment.sample(self.segment.duration)[0]
        self.steps = [Step("seg", Brake(start, est.vel, self.speeds.accel, self.speeds.jerk)),
                      Step("seg", self._line(stop, target), heading=heading), Step("forever")]
        self._begin_steps(est)

    def orbit(self, est: Est, centre: tuple[float, float], radius: float, speed: float,
              altitude_down: float | None = None, turns: float = math.inf) -> None:
        self._stop_mission()
        self.steps = self._orbit_steps(est.pos, centre, radius, speed, est.pos[2] if altitude_down is None
                                       else altitude_down, turns)
        self.steps.append(Step("forever"))
        self._begin_steps(est)

    def rtl(self, est: Est) -> None:
        self._stop_mission()
        self.steps = self._rtl_steps(est.pos)
        self._begin_steps(est)

    def velocity(self, est: Est, v: tuple[float, float, float], yaw_rate: float = 0.0,
                 hold_altitude: bool = False) -> None:
        """Velocity set-point (Position mode sticks, Offboard velocity), reached with a smooth ramp.

        hold_altitude keeps the current altitude as a position set-point (Position mode, z stick centred).
        """
        self._stop_mission()
        nan = math.nan
        z = est.pos[2] if hold_altitude else nan
        if hold_altitude and isinstance(self.segment, _VelocitySegment) and math.isfinite(self.segment.p[2]) \
                and self.segment.v1[2] == 0.0:
            z = self.segment.p[2]  # keep the altitude latched when the sticks move but the climb stick stays centred
        v0 = self.segment.sample(est.t - self.seg_t0)[1]
        v0 = tuple(est.vel[i] if math.isnan(v0[i]) else v0[i] for i in range(3))
        self._set_segment(_VelocitySegment((nan, nan, z), v0, v, self.speeds.accel), est.t)
        yaw = est.yaw
        self.yaw_move = _YawRate(yaw, yaw_rate)
        self.yaw_t0 = est.t
        self.steps = [Step("forever")]

    def position(self, est: Est, p: tuple[float, float, float], v=(0.0, 0.0, 0.0), yaw: float | None = None,
                 yaw_rate: float = 0.0) -> None:
        """A direct position (+ velocity feed-forward) set-point (Offboard position)."""
        self._stop_mission()
        self._set_segment(_VelocitySegment(p, v, v, self.speeds.accel), est.t)
        if yaw is not None and math.isfinite(yaw):
            self.yaw_move = YawMove(yaw, 0.0, 1.0)
            self.yaw_t0 = est.t
        elif yaw_rate:
            self.yaw_move = _YawRate(self.yaw_setpoint(est.t), yaw_rate)
            self.yaw_t0 = est.t
        self.steps = [Step("forever")]

    def tilt(self, est: Est, acc_xy: tuple[float, float], vz: float, yaw_rate: float) -> None:
        """Altitude mode: horizontal acceleration from the sticks, climb rate, yaw rate."""
        self._stop_mission()
        nan = math.nan
        z = est.pos[2] if vz == 0.0 else nan
        self._set_segment(_TiltSegment((nan, nan, z), (nan, nan, vz), (acc_xy[0], acc_xy[1], 0.0)), est.t)
        self.yaw_move = _YawRate(self.yaw_setpoint(est.t), yaw_rate)
        self.yaw_t0 = est.t
        self.steps = [Step("forever")]

    # ---- steps ------------------------------------------------------------------
    def _land_steps(self, start, at) -> list[Step]:
        """Fly level to above `at`, descend fast to MPC_LAND_ALT2, then at the landing speed."""
        steps: list[Step] = []
        here = start
        if math.hypot(at[0] - start[0], at[1] - start[1]) > 0.05:
            here = (at[0], at[1], start[2])
            steps.append(Step("seg", self._line(start, here)))
        alt1, alt2 = self.params.get("MPC_LAND_ALT1"), self.params.get("MPC_LAND_ALT2")
        alt1 = max(alt1, alt2)
        v_land = self.land_speed()
        v_down = self.limited()[2]
        v_start = 0.0
        if -here[2] > alt2 + 0.1:
            ramped = alt1 > alt2 + 0.1 and v_down > v_land
            if ramped and -here[2] > alt1 + 0.1:
                mid = (here[0], here[1], -alt1)
                steps.append(Step("seg", self._line(here, mid, v1=v_down), through=True))
                here = mid
            low = (here[0], here[1], -alt2)
            if ramped:
                # PX4: from MPC_LAND_ALT1 down to MPC_LAND_ALT2 the descent slows to MPC_LAND_SPEED:
                # one speed ramp over that height, then the landing speed without a stop
                v0 = v_down if steps else 0.0
                d = here[2] - low[2]
                d = -d
                a = RAMP_ACC_PEAK * abs(v0 - v_land) * (v0 + v_land) / (2.0 * d) if d > 0 else 1.0
                a = max(a, 1e-3)
                steps.append(Step("seg", Line(here, low, self.limited()[0], self.limited()[1], max(v0, v_land),
                                              self.speeds.accel, math.inf, v0=v0, v1=v_land, accel_down=a),
                                  through=True))
                v_start = v_land
            else:
                steps.append(Step("seg", self._line(here, low)))
            here = low
        steps.append(Step("land", Descend(here, v_land, self._dyn("MPC_ACC_DOWN_MAX"), v_start=v_start)))
        return steps

    def _rtl_steps(self, start) -> list[Step]:
        p = self.params
        steps: list[Step] = []
        ret_alt = max(p.get("RTL_RETURN_ALT"), -start[2])
        here = start
        if -start[2] < ret_alt - 0.05:
            here = (start[0], start[1], -ret_alt)
            steps.append(Step("seg", self._line(start, here)))
        hn, he = self.home_local
        if math.hypot(here[0] - hn, here[1] - he) > 0.05:
            above = (hn, he, here[2])
            steps.append(Step("seg", self._line(here, above, cruise=p.get("MPC_XY_CRUISE"))))
            here = above
        desc = p.get("RTL_DESCEND_ALT")
        if -here[2] > desc + 0.05:
            low = (hn, he, -desc)
            steps.append(Step("seg", self._line(here, low)))
            here = low
        delay = p.get("RTL_LAND_DELAY")
        if delay < 0:
            steps.append(Step("forever"))
            return steps
        if delay > 0:
            steps.append(Step("wait", value=delay))
        steps.extend(self._land_steps(here, (hn, he, here[2])))
        return steps

    def _orbit_steps(self, start, centre, radius: float, speed: float, z: float, turns: float) -> list[Step]:
        r = abs(radius)
        dn, de = start[0] - centre[0], start[1] - centre[1]
        angle = math.atan2(de, dn) if math.hypot(dn, de) > 1e-3 else 0.0
        entry = (centre[0] + r * math.cos(angle), centre[1] + r * math.sin(angle), z)
        direction = 1.0 if radius > 0 else -1.0
        # PX4's FlightTaskOrbit: no faster than the centripetal acceleration limit allows, v^2 / r <= a_max
        speed = min(speed, self.limited()[0], math.sqrt(self.speeds.accel * r))
        circle = Circle(centre, z, r, speed, direction, angle, turns, self.speeds.accel, self.speeds.jerk)
        return [Step("seg", self._line(start, entry)), Step("seg", circle)]

    def _begin_steps(self, est: Est) -> None:
        self.step_t0 = est.t
        self._enter_step(est.t)

    def _enter_step(self, t: float) -> None:
        while self.steps:
            s = self.steps[0]
            self.step_t0 = t
            if s.kind in ("seg", "land"):
                self._set_segment(s.segment, t)
                if s.heading is not None:
                    self._turn_to(s.heading, t)
                return
            if s.kind == "yaw":
                if s.heading is not None:
                    self._turn_to(s.heading, t, s.rate or None)
                else:
                    self._turn_by(s.value, t, s.rate or None)
                return
            if s.kind == "reached":
                self.events.append(Event(t, "item_reached", int(s.value)))
                self.last_reached = int(s.value)
                self.steps.pop(0)
                continue
            if s.kind in ("wait", "forever"):
                self._set_segment(Hold(self._sp_position(t)), t)
                return
            raise AssertionError(s.kind)
        if self.running_mission:
            self._next_item(t)

    # ---- missions ----------------------------------------------------------------
    def load_mission(self, items: list[MissionItem]) -> None:
        self.mission = list(items)
        self.current = min(self.current, max(0, len(items) - 1))
        self.jump_done = {}

    def start_mission(self, est: Est, seq: int | None = None) -> None:
        self.speeds = self.default_speeds()
        self.mission_finished = False
        self.jump_done = {}
        if seq is not None:
            self.current = seq
        if self.mission_finished or self.current >= len(self.mission):
            self.current = 0
        self.running_mission = True
        self._pending_corner = None
        self._set_segment(Brake(est.pos, est.vel, self.speeds.accel, self.speeds.jerk), est.t)
        self._start_item(est.t)

    def set_current(self, seq: int, est: Est | None) -> None:
        self.current = seq
        self._pending_corner = None
        self.events.append(Event(est.t if est else 0.0, "mission_current", seq))
        if self.running_mission and est is not None:
            self._start_item(est.t)

    def _stop_mission(self) -> None:
        """Leave the mission; outside one the speeds are the parameters' (re-read: they may have changed)."""
        self.running_mission = False
        self._pending_corner = None
        self.steps = []
        self.speeds = self.default_speeds()
        self.load_resting = False

    def _next_item(self, t: float) -> None:
        self.current += 1
        if self.current >= len(self.mission):
            self.running_mission = False
            self.mission_finished = True
            self.current = len(self.mission) - 1
            self.events.append(Event(t, "mission_done", self.current, "Mission finished"))
            self._set_segment(Hold(self._sp_position(t)), t)
            self.steps = [Step("forever")]
            return
        self._start_item(t)

    def _start_item(self, t: float) -> None:
        """Expand the current item into steps; DO items act at once and move on."""
        for _ in range(len(self.mission) + 1):
            item = self.mission[self.current]
            self.events.append(Event(t, "mission_current", self.current))
            steps = self._item_steps(item, t)
            if steps is None:  # a DO item: done, next
                self.current += 1
                if self.current >= len(self.mission):
                    self.current -= 1
                    self._next_item(t)
                    return
                continue
            self.steps = steps
            self._enter_step(t)
            return

    def _item_steps(self, it: MissionItem, t: float) -> list[Step] | None:
        cmd = it.command
        start = self._sp_position(t)
        seq = it.seq
        if cmd == mi.DO_CHANGE_SPEED:
            kind, speed = int(it.param1), it.param2
            if speed > 0:
                if kind in (0, 1):
                    self.speeds.cruise = speed
                elif kind == 2:
                    self.speeds.climb = speed
                elif kind == 3:
                    self.speeds.descent = speed
                    self.speeds.land = speed
            return None
        if cmd == mi.DO_JUMP:
            target, repeat = int(it.param1), int(it.param2)
            done = self.jump_done.get(seq, 0)
            if repeat == -1 or done < repeat:
                self.jump_done[seq] = done + 1
                self.current = target - 1  # the caller advances by one
            return None
        if cmd == mi.CONDITION_YAW:
            angle = math.radians(it.param1)
            rate = math.radians(it.param2) if it.param2 > 0 else 0.0
            if it.param4 == 1:  # relative: direction -1 = counter-clockwise (left)
                delta = angle * (-1.0 if it.param3 < 0 else 1.0)
                return [Step("yaw", value=delta, rate=rate), Step("reached", value=seq)]
            yaw_now = self.yaw_setpoint(t)
            delta = wrap_pi(angle - yaw_now)
            if it.param3 == 1 and delta < 0:
                delta += 2 * math.pi
            elif it.param3 == -1 and delta > 0:
                delta -= 2 * math.pi
            return [Step("yaw", value=delta, rate=rate), Step("reached", value=seq)]
        if cmd == mi.NAV_RETURN_TO_LAUNCH:
            return self._rtl_steps(start) + [Step("reached", value=seq)]
        tgt = mi.target_of(it, self.home)
        north = start[0] if math.isnan(tgt.north) else tgt.north
        east = start[1] if math.isnan(tgt.east) else tgt.east
        point = (north, east, tgt.down)
        if cmd == mi.NAV_TAKEOFF:
            steps = [Step("seg", self._line(start, (start[0], start[1], tgt.down), climb=self.takeoff_speed()),
                          heading=_yaw_or_none(it.param4))]
            if math.hypot(north - start[0], east - start[1]) > 0.05:
                steps.append(Step("seg", self._line((start[0], start[1], tgt.down), point)))
            return steps + [Step("reached", value=seq)]
        if cmd == mi.NAV_LAND:
            return self._land_steps(start, point) + [Step("reached", value=seq)]
        if cmd in (mi.NAV_LOITER_TURNS, mi.DO_ORBIT):
            if cmd == mi.NAV_LOITER_TURNS:
                radius, turns, speed = it.param3, it.param1, self.speeds.cruise
            else:
                radius, speed = it.param1, (abs(it.param2) if math.isfinite(it.param2) and it.param2 else
                                             self.speeds.cruise)
                turns = it.param4 if math.isfinite(it.param4) and it.param4 > 0 else math.inf
                if math.isfinite(it.param2) and it.param2 < 0:
                    radius = -radius
            steps = self._orbit_steps(start, (point[0], point[1]), radius, speed, point[2], turns)
            steps.insert(1, Step("reached", value=seq))
            return steps
        # waypoint and loiters: fly there, report reached, then wait
        heading = _yaw_or_none(it.param4) if cmd in (mi.NAV_WAYPOINT, mi.NAV_LOITER_TIME) else None
        accept = it.param2 if cmd == mi.NAV_WAYPOINT and it.param2 > 0 else 0.0
        steps = []
        v0 = 0.0
        pending, self._pending_corner = self._pending_corner, None
        prev_wp = start
        if pending is not None and cmd == mi.NAV_WAYPOINT:
            # the corner at the previous waypoint, flown through on its blend
            blend, v0 = pending
            if blend is not None:
                steps.append(Step("seg", blend, through=True))
                h = 0.5 * blend.v_in * blend.duration
                prev_wp = tuple(blend.start[i] + h * blend.u1[i] for i in range(2)) + (blend.start[2],)
                start = blend.end
        corner = self._corner(self.current, prev_wp, point, start, v0) if cmd == mi.NAV_WAYPOINT else None
        if corner is not None:
            entry, blend, v_in, v_out = corner
            steps += [Step("seg", self._line(start, entry, v0=v0, v1=v_in), heading=heading, accept=accept,
                           through=True), Step("reached", value=seq)]
            self._pending_corner = (blend, v_out)
            return steps
        steps += [Step("seg", self._line(start, point, v0=v0), heading=heading, accept=accept),
                  Step("reached", value=seq)]
        if cmd == mi.NAV_WAYPOINT and it.param1 > 0:
            steps.append(Step("wait", value=it.param1))
        elif cmd == mi.NAV_LOITER_TIME:
            steps.append(Step("wait", value=it.param1))
        elif cmd == mi.NAV_LOITER_UNLIM:
            steps.append(Step("forever"))
        return steps

    def _blend(self, k: int, a, b):
        """The corner at waypoint k (at b, reached from a): (half-length, turn, next point, next leg) or None
        when it is a stop: a hold time, a heading, no next waypoint, a climb, or sharper than
        CORNER_MAX_DEG. PX4 flies through a waypoint with no hold and no heading followed by another."""
        it = self.mission[k]
        if it.command != mi.NAV_WAYPOINT or it.param1 > 0 or math.isfinite(it.param4) or k + 1 >= len(self.mission):
            return None
        nxt = self.mission[k + 1]
        if nxt.command != mi.NAV_WAYPOINT:
            return None
        tgt = mi.target_of(nxt, self.home)
        c = (b[0] if math.isnan(tgt.north) else tgt.north, b[1] if math.isnan(tgt.east) else tgt.east, tgt.down)
        if abs(b[2] - a[2]) > 0.01 or abs(c[2] - b[2]) > 0.01:
            return None  # only level corners are blended
        d1n, d1e, d2n, d2e = b[0] - a[0], b[1] - a[1], c[0] - b[0], c[1] - b[1]
        l1, l2 = math.hypot(d1n, d1e), math.hypot(d2n, d2e)
        if l1 < 1e-3 or l2 < 1e-3:
            return None
        theta = math.atan2((d1n * d2e - d1e * d2n) / (l1 * l2), (d1n * d2n + d1e * d2e) / (l1 * l2))
        if abs(theta) > math.radians(CORNER_MAX_DEG):
            return None
        accept = it.param2 if it.param2 > 0 else self.params.get("NAV_ACC_RAD")
        d = min(accept, 0.5 * l1, 0.5 * l2) if abs(theta) >= 1e-6 else 0.0
        return d, theta, c, l2

    def _fits(self, half: float, u1, u2, v_in: float, v_out: float) -> bool:
        """A blend within MPC_ACC_HOR and MPC_JERK_AUTO."""
        acc, jerk = Corner.peaks(half, u1, u2, v_in, v_out)
        return acc <= self.speeds.accel * (1 + 1e-9) and jerk <= self.speeds.jerk * (1 + 1e-9)

    def _best(self, lo: float, hi: float, ok) -> float:
        """The largest v in [lo, hi] with ok(v), ok(lo) assumed (bisection)."""
        if ok(hi):
            return hi
        for _ in range(40):
            mid = 0.5 * (lo + hi)
            lo, hi = (mid, hi) if ok(mid) else (lo, mid)
        return lo

    def _chain(self, k: int, a, b, depth: int = 64):
        """The corners from waypoint k on until the next stop: [(half, u1, u2, leg out)], and the length of
        the leg that ends in the stop (the last corner's outgoing leg; the incoming one when none)."""
        out = []
        while len(out) < depth:
            g = self._blend(k, a, b)
            if g is None:
                break
            d, theta, c, l2 = g
            h1 = math.atan2(b[1] - a[1], b[0] - a[0])
            out.append((d, (math.cos(h1), math.sin(h1)), (math.cos(h1 + theta), math.sin(h1 + theta)), l2))
            k, a, b = k + 1, b, c
        return out

    def _chain_speeds(self, chain) -> list[float]:
        """Backward pass: the fastest in-speed of each corner (and, last, the out-speed of the last one)
        from which everything ahead stays within the limits, down to the stop at the chain's end."""
        accel, jerk = self.speeds.accel, self.speeds.jerk
        cruise = self.limited()[0]
        d, _, _, l_last = chain[-1]
        # the last corner's exit speed must still stop on its outgoing leg, on the stop's jerk
        w = self._best(0.0, cruise, lambda v: 0.5 * v * ramp_time(v, accel, jerk * STOP_JERK_SHARE) <= l_last - d)
        speeds = [w]
        for d, u1, u2, _ in reversed(chain):
            w = speeds[-1]
            while not self._fits(d, u1, u2, w, w) and w > 1e-4:
                w *= 0.97  # the corner cannot be flown at the speed asked after it: slower on both sides
            speeds[-1] = w
            speeds.append(self._best(w, cruise, lambda v: self._fits(d, u1, u2, v, w)))
        return speeds[::-1]

    def _corner(self, k: int, a, b, start, v0: float):
        """(entry point, corner, exit speed) to fly through waypoint k at b towards the next waypoint, or None
        to stop. a is the previous waypoint; the leg is flown from `start` at v0. The blend's speeds come
        from the look-ahead over the whole chain of corners (PX4 slows for what is ahead), and the
        in-speed is no faster than the straight before the corner can accelerate to."""
        chain = self._chain(k, a, b)
        if not chain:
            return None
        speeds = self._chain_speeds(chain)
        d, u1, u2, _ = chain[0]
        room = max(math.dist(start, b) - d, 0.0)
        accel, jerk = self.speeds.accel, self.speeds.jerk
        # the in-speed: reachable from v0 over the straight before the corner
        lo = min(v0, speeds[0])
        v_in = self._best(lo, speeds[0], lambda v: v <= lo or 0.5 * (v + v0) * ramp_time(v - v0, accel, jerk) <= room)
        if v_in <= 1e-3:
            return None
        v_out = self._best(0.0, speeds[1], lambda v: self._fits(d, u1, u2, v_in, v)) \
            if self._fits(d, u1, u2, v_in, 0.0) else min(v_in, speeds[1])
        T = Corner.time(d, v_in, v_out)
        entry = (b[0] - 0.5 * v_in * T * u1[0], b[1] - 0.5 * v_in * T * u1[1], b[2])
        return entry, (Corner(entry, u1, u2, d, v_in, v_out) if d > 0.0 else None), v_in, v_out

    # ---- the 20 Hz update -------------------------------------------------------
    def update(self, est: Est, landed: bool) -> None:
        """Advance the step list: a step ends when its segment (or yaw, or wait) is done."""
        t = est.t
        self._pos = est.pos
        while self.steps:
            s = self.steps[0]
            dt = t - self.step_t0
            if s.kind == "forever":
                return
            if s.kind == "seg":
                if not s.segment.done(dt) or not self._arrived(est, s.segment, s.accept):
                    return
            elif s.kind == "yaw":
                if not self.yaw_move.done(t - self.yaw_t0):
                    return
                err = abs(wrap_pi(est.yaw - self.yaw_setpoint(t)))
                timeout = self.params.get("MIS_YAW_TMT")
                timed_out = timeout >= 0 and t - self.yaw_t0 >= self.yaw_move.duration + timeout
                if err > math.radians(self.params.get("MIS_YAW_ERR")) and not timed_out:
                    return  # PX4: wait for the heading, for at most MIS_YAW_TMT s (-1: for ever)
            elif s.kind == "wait":
                if dt < s.value:
                    return
            elif s.kind == "land":
                if not landed:
                    self._load_touchdown(est, s)
                    return
                self.landing = False
            t_next = t
            if s.kind == "seg" and s.through:
                # a corner flown through: the next segment starts exactly where and when this one ended
                t_end = self.seg_t0 + s.segment.duration
                if t - t_end <= CHAIN_SLACK_S:
                    t_next = t_end
            self.steps.pop(0)
            self._enter_step(t_next)

    def _load_touchdown(self, est: Est, s: Step) -> None:
        """A landing with a slung load: once the load rests on the ground its weight no longer hangs on the
        vehicle, whose hover thrust still carries it; the excess holds the vehicle up on the taut cable at
        its length above the ground while the descent's set-point runs on below (and the vertical integrator
        unwinds against the growing error until the vehicle drops onto it, at 4.9 cm/s with 0.5 kg). Seen:
        near the cable's length above the ground, the vehicle stops following its descent (held, the
        set-point LOAD_HELD_M below it): the load rests; from then on the autopilot flies on the airframe's
        own hover thrust (load_resting) and the descent starts again, smoothly, from where the vehicle is."""
        seg = s.segment
        if self.load_resting or self.load_share <= 0.0 or not isinstance(seg, Descend) or seg is not self.segment:
            return
        height = -est.pos[2]
        if abs(height - self.cable_length) > LOAD_NEAR_M or est.vel[2] > 0.5 * seg.speed:
            return
        if self._sp_position(est.t)[2] - est.pos[2] < LOAD_HELD_M:
            return
        self.load_resting = True
        new = Descend((seg.start[0], seg.start[1], est.pos[2]), seg.speed, seg.accel)  # a smooth start again
        s.segment = new
        self._set_segment(new, est.t)

    def _arrived(self, est: Est, seg: Segment, accept: float = 0.0) -> bool:
        """Within the acceptance radius (the item's, else NAV_ACC_RAD) and NAV_MC_ALT_RAD of the end."""
        return self._arrived_at(est.pos, seg, accept)

    def _arrived_at(self, pos, seg: Segment, accept: float = 0.0) -> bool:
        end = seg.sample(seg.duration)[0] if math.isfinite(seg.duration) else None
        if end is None:
            return True
        dxy = math.hypot(pos[0] - end[0], pos[1] - end[1])
        dz = abs(pos[2] - end[2])
        return dxy <= (accept or self.params.get("NAV_ACC_RAD")) and dz <= self.params.get("NAV_MC_ALT_RAD")

    @property
    def is_landing(self) -> bool:
        return bool(self.steps) and self.steps[0].kind == "land"


def _yaw_or_none(deg: float) -> float | None:
    return math.radians(deg) if math.isfinite(deg) else None


@dataclass
class _VelocitySegment(Segment):
    """Velocity ramped from v0 to v1 (cosine, peak acceleration `accel`); finite p axes integrate it."""

    p: tuple[float, float, float]
    v0: tuple[float, float, float]
    v1: tuple[float, float, float]
    accel: float
    duration: float = math.inf

    def __post_init__(self) -> None:
        dv = math.sqrt(sum((self.v1[i] - self.v0[i]) ** 2 for i in range(3)))
        self.t_ramp = math.pi * dv / (2.0 * self.accel) if dv > 0 else 0.0

    def sample(self, t: float):
        tr = self.t_ramp
        if tr > 0.0 and t < tr:
            w = math.pi / tr
            f = 0.5 * (1.0 - math.cos(w * t))  # ramp fraction
            g = 0.5 * (t - math.sin(w * t) / w)  # its integral
            df = 0.5 * w * math.sin(w * t)
        else:
            f, g, df = 1.0, (0.5 * tr + (t - tr)) if tr > 0.0 else t, 0.0
        v = tuple(self.v0[i] + (self.v1[i] - self.v0[i]) * f for i in range(3))
        a = tuple((self.v1[i] - self.v0[i]) * df for i in range(3))
        p = tuple(self.p[i] + self.v0[i] * t + (self.v1[i] - self.v0[i]) * g if math.isfinite(self.p[i])
                  else math.nan for i in range(3))
        return p, v, a


@dataclass
class _TiltSegment(Segment):
    p: tuple[float, float, float]
    v: tuple[float, float, float]
    a: tuple[float, float, float]
    duration: float = math.inf

    def sample(self, t: float):
        return self.p, self.v, self.a


@dataclass
class _YawRate:
    """A heading that turns at a constant rate (sticks, offboard yaw rate)."""

    yaw0: float
    rate: float
    duration: float = field(default=math.inf)

    def sample(self, t: float) -> tuple[float, float]:
        return wrap_pi(self.yaw0 + self.rate * t), self.rate

    def done(self, t: float) -> bool:
        return False
