"""The autopilot: commander + navigator + the cascaded loops, as tasks the scheduler calls.

Data flows one way: estimate -> commander/navigator (set-point trajectory) ->
position loop (thrust vector, attitude set-point) -> attitude loop (rate
set-point) -> rate loop (normalized torque) -> mixer (rotor speed commands).
Gains are re-read from the parameter registry whenever a parameter changes.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from sim.vehicle import RHO_DEFAULT, isa_density

from .commander import Commander
from .control.attitude import AttitudeGains
from .control.inner import (
    L_MOTOR, L_QSP, L_RATE_FF, L_RATE_SP, L_SAT, L_THRUST, L_TORQUE, L_YAW_FF, attitude_step, new_state, pack_gains,
    position_step, rate_step, reset_rate,
)
from .control.fastcall import FastCall
from .control.mixer import MixerConfig
from .control.position import PositionGains, PositionState
from .control.position import pack_gains as pack_position_gains
from .control.rate import RateGains
from .modes import Mode
from .navigator import Est, Event, Navigator

# the loops' compiled steps as the Python ticks call them (control.fastcall: no per-call type dispatch)
_position_step, _attitude_step, _rate_step = (FastCall(f) for f in (position_step, attitude_step, rate_step))

_NO_LOAD = (0.0, 0.0, 0.0)
IDLE_FRACTION = 0.25  # armed on the ground: rotors idle at this fraction of hover speed


@dataclass(frozen=True)
class LoopRates:
    """Task rates in Hz (PX4-like defaults)."""

    physics: float = 1000.0
    rate: float = 400.0
    attitude: float = 250.0
    position: float = 50.0
    navigator: float = 20.0


class Autopilot:
    def __init__(self, vehicle, params, home: tuple[float, float, float], rates: LoopRates = LoopRates()):
        self.vehicle = vehicle
        self.params = params
        self.home = home
        self.rates = rates
        self.events: list[Event] = []
        self.nav = Navigator(params, home, self.events)
        self.commander = Commander(params, self.nav, self.events)
        r = vehicle.rotors
        self.mass = vehicle.mass + (vehicle.load.mass if vehicle.load else 0.0)
        # the airframe at its home: the rotors' thrust scales with the ISA air density there
        # (the vehicle file's k_T is at sea level), so the mixer and the thrust scale use it
        self.density_ratio = isa_density(home[2]) / RHO_DEFAULT
        alloc = vehicle.allocation()
        alloc[0] *= self.density_ratio
        alloc[1] *= self.density_ratio
        alloc[2] *= self.density_ratio
        alloc[3] *= self.density_ratio  # CP and with it k_Q = CP / FM scale with the density too
        self.mixer = MixerConfig.from_allocation(alloc, r.w_min, r.w_max)
        # the collective thrust at full throttle, and the fraction of it that hovers
        self.thrust_max = 4.0 * r.k_thrust * self.density_ratio * r.w_max**2
        m_total = self.mass
        w_h = math.sqrt(m_total * 9.81 / (4.0 * r.k_thrust * self.density_ratio))
        self.drag_xy = (vehicle.linear_drag + 4.0 * w_h * r.rotor_drag) / m_total
        self.drag_z = vehicle.linear_drag / m_total
        self.nav.drag_xy = self.drag_xy
        if vehicle.load is not None:  # a slung load: its share of the hover thrust, for its landing
            self.nav.load_share, self.nav.cable_length = vehicle.load.mass / m_total, vehicle.load.cable_length
        self.kv = float(vehicle.kv)  # motor top speed per battery volt: the mixer's ceiling follows the pack
        self._airframe_hover_thrust(params)
        self.idle = float(max(r.w_min, IDLE_FRACTION * vehicle.hover_speed))
        self.pos_state = PositionState()
        # the attitude and rate loops' state (set-points in, rotor commands out): one float array,
        # which their compiled steps update in place (vfc.control.inner)
        self.loop = new_state()
        self.sp = ((0.0, 0.0, 0.0), (0.0, 0.0, 0.0), (0.0, 0.0, 0.0))
        self.yaw_sp = 0.0
        self.idling = True
        # how far above the estimate a position set-point must be to take off from the ground: 2 cm with perfect
        # sensing; PX4's 0.2 m (FlightTask::_checkTakeoff) on sensors, whose height estimate drifts on the ground
        self.takeoff_margin = 0.02
        self._read_gains()
        params.subscribe(lambda name, value: self._read_gains())

    def _read_gains(self) -> None:
        def p(name: str) -> float:
            return float(self.params.get(name))
        self.pos_gains = PositionGains(
            xy_p=p("MPC_XY_P"), z_p=p("MPC_Z_P"), sigma=p("VFC_POS_TANH_S"),
            xy_vel_p=p("MPC_XY_VEL_P_ACC"), xy_vel_i=p("MPC_XY_VEL_I_ACC"), xy_vel_d=p("MPC_XY_VEL_D_ACC"),
            z_vel_p=p("MPC_Z_VEL_P_ACC"), z_vel_i=p("MPC_Z_VEL_I_ACC"), z_vel_d=p("MPC_Z_VEL_D_ACC"),
            xy_vel_max=p("MPC_XY_VEL_MAX"), z_vel_max_up=p("MPC_Z_VEL_MAX_UP"), z_vel_max_dn=p("MPC_Z_VEL_MAX_DN"),
            tilt_max=math.radians(p("MPC_TILTMAX_AIR")), slung_damp=p("VFC_SLUNG_DAMP"),
            hover_thrust=p("MPC_THR_HOVER"), thr_min=p("MPC_THR_MIN"), thr_max=p("MPC_THR_MAX"),
            thr_xy_marg=p("MPC_THR_XY_MARG"), thrust_max=self.thrust_max, drag_xy=self.drag_xy,
            drag_z=self.drag_z)
        self.pos_gain_vec = pack_position_gains(self.pos_gains)
        # the load lies on the ground (its landing): the airframe's own hover thrust
        self.pos_gain_vec_unloaded = pack_position_gains(self.pos_gains._replace(
            hover_thrust=self.pos_gains.hover_thrust * (1.0 - self.nav.load_share)))
        self.att_gains = AttitudeGains(
            roll_p=p("MC_ROLL_P"), pitch_p=p("MC_PITCH_P"), yaw_p=p("MC_YAW_P"),
            rate_max=(math.radians(p("MC_ROLLRATE_MAX")), math.radians(p("MC_PITCHRATE_MAX")),
                      math.radians(p("MC_YAWRATE_MAX"))), yaw_weight=p("MC_YAW_WEIGHT"))
        self.rate_gains = RateGains(  # floats throughout: the compiled loop is typed once
            p=(p("MC_ROLLRATE_P"), p("MC_PITCHRATE_P"), p("MC_YAWRATE_P")),
            i=(p("MC_ROLLRATE_I"), p("MC_PITCHRATE_I"), p("MC_YAWRATE_I")),
            d=(p("MC_ROLLRATE_D"), p("MC_PITCHRATE_D"), p("MC_YAWRATE_D")),
            int_lim=(p("MC_RR_INT_LIM"), p("MC_PR_INT_LIM"), p("MC_YR_INT_LIM")))
        self.loop_gains = pack_gains(self.att_gains, self.rate_gains, self.mixer, self.idle, self.kv)

    def _airframe_hover_thrust(self, params) -> None:
        """Set MPC_THR_HOVER to this airframe's figure (mass incl. load over full thrust), as a PX4
        airframe file does, unless the user has set it; clamped to the parameter's range."""
        if "MPC_THR_HOVER" in params.changed_since_default():
            return
        d = params.definition("MPC_THR_HOVER")
        params.set("MPC_THR_HOVER", min(max(self.mass * 9.81 / self.thrust_max, d.min), d.max))

    # ---- state snapshot for the outside (MAVLink layer, reports) ----------------------
    @property
    def mode(self) -> Mode:
        return self.commander.mode

    @property
    def armed(self) -> bool:
        return self.commander.armed

    # the inner loops' set-points and outputs, as tuples (telemetry, logs, tests)
    @property
    def q_sp(self) -> tuple[float, float, float, float]:
        return tuple(self.loop[L_QSP:L_QSP + 4].tolist())

    @q_sp.setter
    def q_sp(self, q) -> None:
        self.loop[L_QSP:L_QSP + 4] = q

    @property
    def rate_ff(self) -> tuple[float, float]:
        return tuple(self.loop[L_RATE_FF:L_RATE_FF + 2].tolist())

    @rate_ff.setter
    def rate_ff(self, v) -> None:
        self.loop[L_RATE_FF:L_RATE_FF + 2] = v

    @property
    def yaw_rate_ff(self) -> float:
        return float(self.loop[L_YAW_FF])

    @yaw_rate_ff.setter
    def yaw_rate_ff(self, v: float) -> None:
        self.loop[L_YAW_FF] = v

    @property
    def thrust(self) -> float:
        return float(self.loop[L_THRUST])

    @thrust.setter
    def thrust(self, v: float) -> None:
        self.loop[L_THRUST] = v

    @property
    def rate_sp(self) -> tuple[float, float, float]:
        return tuple(self.loop[L_RATE_SP:L_RATE_SP + 3].tolist())

    @property
    def torque(self) -> tuple[float, float, float]:
        return tuple(self.loop[L_TORQUE:L_TORQUE + 3].tolist())

    @property
    def motor(self) -> tuple[float, float, float, float]:
        return tuple(self.loop[L_MOTOR:L_MOTOR + 4].tolist())

    @property
    def saturation(self) -> tuple[int, int, int]:
        return tuple(int(v) for v in self.loop[L_SAT:L_SAT + 3])

    # ---- tasks ------------------------------------------------------------------------
    def navigator_task(self, est: Est, link_now: float | None = None) -> None:
        self.commander.update(est, est.t if link_now is None else link_now)

    def position_task(self, est: Est, dt: float) -> None:
        c = self.commander
        if not c.armed:
            self.pos_state.reset()
            reset_rate(self.loop)
            self.thrust = 0.0
            self.idling = True
            return
        sp, yaw, yaw_rate = self.nav.setpoint(est.t)
        self.sp, self.yaw_sp = sp, yaw
        on_ground = c.landed
        climbing = (not math.isnan(sp[0][2]) and sp[0][2] < est.pos[2] - self.takeoff_margin) or sp[1][2] < -0.01
        if on_ground and not climbing:
            # armed and on the ground with nothing asking to climb: idle, reset the loops
            self.idling = True
            self.pos_state.reset()
            reset_rate(self.loop)
            self.thrust = 0.0
            self.q_sp = est.q
            self.yaw_rate_ff = 0.0
            self.rate_ff = (0.0, 0.0)
            return
        self.idling = False
        load = est.load_rel_vel
        _position_step(self.loop, self.pos_state.v, sp, est.pos, est.vel, est.q, load is not None,
                      _NO_LOAD if load is None else load, yaw, yaw_rate, dt, not on_ground,
                      self.pos_gain_vec_unloaded if self.nav.load_resting else self.pos_gain_vec)

    def attitude_task(self, est: Est) -> None:
        _attitude_step(self.loop, est.q, self.idling, self.loop_gains)

    def rate_task(self, est: Est, dt: float) -> tuple[float, float, float, float]:
        c = self.commander
        _rate_step(self.loop, est.rates, est.t, est.voltage, dt, c.armed, self.idling, c.landed, self.loop_gains)
        return self.motor
