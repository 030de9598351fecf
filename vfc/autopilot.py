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
from .control.attitude import AttitudeGains, rate_setpoint
from .control.mixer import MixerConfig, mix_saturation
from .control.position import (
    PositionGains, PositionState, attitude_from_thrust, collective_thrust, position_control, rate_feedforward,
    thrust_setpoint,
)
from .control.rate import RateGains, RateState, torque_command
from .modes import Mode
from .navigator import Est, Event, Navigator

IDLE_FRACTION = 0.25  # armed on the ground: rotors idle at this fraction of hover speed
VOLTAGE_MARGIN = 0.98  # the mixer plans below Kv x V: the voltage sags further as the command rises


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
        self.kv = vehicle.kv  # motor top speed per battery volt: the mixer's ceiling follows the pack
        self._airframe_hover_thrust(params)
        self._last_rate_t: float | None = None
        self._last_f: tuple[float, float, float] | None = None
        self.idle = max(r.w_min, IDLE_FRACTION * vehicle.hover_speed)
        self.pos_state = PositionState()
        self.rate_state = RateState.zero()
        self.thrust = 0.0
        self.q_sp = (1.0, 0.0, 0.0, 0.0)
        self.yaw_rate_ff = 0.0
        self.rate_ff = (0.0, 0.0)
        self.rate_sp = (0.0, 0.0, 0.0)
        self.torque = (0.0, 0.0, 0.0)
        self.motor = (0.0, 0.0, 0.0, 0.0)
        self.saturation = (0, 0, 0)
        self.sp = ((0.0, 0.0, 0.0), (0.0, 0.0, 0.0), (0.0, 0.0, 0.0))
        self.yaw_sp = 0.0
        self.idling = True
        self._read_gains()
        params.subscribe(lambda name, value: self._read_gains())

    def _read_gains(self) -> None:
        p = self.params.get
        self.pos_gains = PositionGains(
            xy_p=p("MPC_XY_P"), z_p=p("MPC_Z_P"), sigma=p("VFC_POS_TANH_S"),
            xy_vel_p=p("MPC_XY_VEL_P_ACC"), xy_vel_i=p("MPC_XY_VEL_I_ACC"), xy_vel_d=p("MPC_XY_VEL_D_ACC"),
            z_vel_p=p("MPC_Z_VEL_P_ACC"), z_vel_i=p("MPC_Z_VEL_I_ACC"), z_vel_d=p("MPC_Z_VEL_D_ACC"),
            xy_vel_max=p("MPC_XY_VEL_MAX"), z_vel_max_up=p("MPC_Z_VEL_MAX_UP"), z_vel_max_dn=p("MPC_Z_VEL_MAX_DN"),
            tilt_max=math.radians(p("MPC_TILTMAX_AIR")), slung_damp=p("VFC_SLUNG_DAMP"),
            hover_thrust=p("MPC_THR_HOVER"), thr_min=p("MPC_THR_MIN"), thr_max=p("MPC_THR_MAX"),
            thr_xy_marg=p("MPC_THR_XY_MARG"), thrust_max=self.thrust_max, drag_xy=self.drag_xy,
            drag_z=self.drag_z)
        self.att_gains = AttitudeGains(
            roll_p=p("MC_ROLL_P"), pitch_p=p("MC_PITCH_P"), yaw_p=p("MC_YAW_P"),
            rate_max=(math.radians(p("MC_ROLLRATE_MAX")), math.radians(p("MC_PITCHRATE_MAX")),
                      math.radians(p("MC_YAWRATE_MAX"))), yaw_weight=p("MC_YAW_WEIGHT"))
        self.rate_gains = RateGains(
            p=(p("MC_ROLLRATE_P"), p("MC_PITCHRATE_P"), p("MC_YAWRATE_P")),
            i=(p("MC_ROLLRATE_I"), p("MC_PITCHRATE_I"), p("MC_YAWRATE_I")),
            d=(p("MC_ROLLRATE_D"), p("MC_PITCHRATE_D"), p("MC_YAWRATE_D")),
            int_lim=(p("MC_RR_INT_LIM"), p("MC_PR_INT_LIM"), p("MC_YR_INT_LIM")))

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

    # ---- tasks ------------------------------------------------------------------------
    def navigator_task(self, est: Est, link_now: float | None = None) -> None:
        self.commander.update(est, est.t if link_now is None else link_now)

    def position_task(self, est: Est, dt: float) -> None:
        c = self.commander
        if not c.armed:
            self.pos_state.reset()
            self.rate_state.reset()
            self._last_f = None
            self.thrust = 0.0
            self.idling = True
            return
        sp, yaw, yaw_rate = self.nav.setpoint(est.t)
        self.sp, self.yaw_sp = sp, yaw
        on_ground = c.landed
        climbing = (not math.isnan(sp[0][2]) and sp[0][2] < est.pos[2] - 0.02) or sp[1][2] < -0.01
        if on_ground and not climbing:
            # armed and on the ground with nothing asking to climb: idle, reset the loops
            self.idling = True
            self.pos_state.reset()
            self.rate_state.reset()
            self._last_f = None
            self.thrust = 0.0
            self.q_sp = est.q
            self.yaw_rate_ff = 0.0
            self.rate_ff = (0.0, 0.0)
            return
        self.idling = False
        f = position_control(sp, est.pos, est.vel, self.pos_gains, self.pos_state, dt,
                             integrate=not on_ground, load_rel_vel=est.load_rel_vel)
        self.q_sp = attitude_from_thrust(f, yaw)
        self.yaw_rate_ff = yaw_rate
        # tilt-rate feed-forward from the commanded thrust vector itself (its change since the last
        # position tick): it turns the attitude as fast as the tilt- and thrust-limited set-point turns,
        # never faster, so it cannot push past MPC_TILTMAX_AIR (a feed-forward of the trajectory's jerk
        # would, whenever the feedback or a limit makes the command differ from the trajectory)
        if self._last_f is not None and dt > 0.0 and not self.pos_state.saturated:
            f_dot = tuple((f[i] - self._last_f[i]) / dt for i in range(3))
            self.rate_ff = rate_feedforward(f, f_dot, self.q_sp)
        else:
            self.rate_ff = (0.0, 0.0)
        self._last_f = f
        self.thrust = collective_thrust(f, est.q)

    def attitude_task(self, est: Est) -> None:
        if self.idling:
            self.rate_sp = (0.0, 0.0, 0.0)
            return
        self.rate_sp = rate_setpoint(est.q, self.q_sp, self.yaw_rate_ff, self.att_gains, self.rate_ff)

    def rate_task(self, est: Est, dt: float) -> tuple[float, float, float, float]:
        c = self.commander
        # the PID runs on the measured interval (2 or 3 ms for 400 Hz on a 1 kHz tick), not the nominal dt
        if self._last_rate_t is not None and est.t > self._last_rate_t:
            dt = est.t - self._last_rate_t
        self._last_rate_t = est.t
        if not c.armed:
            self.motor = (0.0, 0.0, 0.0, 0.0)
            return self.motor
        if self.idling:
            self.motor = (self.idle,) * 4
            return self.motor
        self.torque = torque_command(self.rate_sp, est.rates, self.rate_gains, self.rate_state, dt,
                                     integrate=not c.landed, saturation=self.saturation)
        w_top = self.kv * est.voltage * VOLTAGE_MARGIN if self.kv > 0.0 and est.voltage == est.voltage else None
        self.motor, self.saturation = mix_saturation(self.thrust, self.torque, self.mixer, w_top)
        return self.motor
