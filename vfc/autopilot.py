"""The autopilot: commander + navigator + the cascaded loops, as tasks the scheduler calls.

Data flows one way: estimate -> commander/navigator (set-point trajectory) ->
position loop (thrust vector, attitude set-point) -> attitude loop (rate
set-point) -> rate loop (normalized torque) -> mixer (rotor speed commands).
Gains are re-read from the parameter registry whenever a parameter changes.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from .commander import Commander
from .control.attitude import AttitudeGains, rate_setpoint
from .control.mixer import MixerConfig, mix
from .control.position import (
    PositionGains, PositionState, acceleration_setpoint, attitude_from_thrust, collective_thrust, rate_feedforward,
    thrust_vector,
)
from .control.rate import RateGains, RateState, torque_command
from .modes import Mode
from .navigator import Est, Event, Navigator

IDLE_FRACTION = 0.25  # armed on the ground: rotors idle at this fraction of hover speed
JERK_STEP = 0.005  # s, central-difference step for the trajectory's jerk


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
        self.mixer = MixerConfig.from_allocation(vehicle.allocation(), r.w_min, r.w_max)
        self.mass = vehicle.mass + (vehicle.load.mass if vehicle.load else 0.0)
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
            tilt_max=math.radians(p("MPC_TILTMAX_AIR")), slung_damp=p("VFC_SLUNG_DAMP"))
        self.att_gains = AttitudeGains(
            roll_p=p("MC_ROLL_P"), pitch_p=p("MC_PITCH_P"), yaw_p=p("MC_YAW_P"),
            rate_max=(math.radians(p("MC_ROLLRATE_MAX")), math.radians(p("MC_PITCHRATE_MAX")),
                      math.radians(p("MC_YAWRATE_MAX"))), yaw_weight=p("MC_YAW_WEIGHT"))
        self.rate_gains = RateGains(
            p=(p("MC_ROLLRATE_P"), p("MC_PITCHRATE_P"), p("MC_YAWRATE_P")),
            i=(p("MC_ROLLRATE_I"), p("MC_PITCHRATE_I"), p("MC_YAWRATE_I")),
            d=(p("MC_ROLLRATE_D"), p("MC_PITCHRATE_D"), p("MC_YAWRATE_D")),
            int_lim=(p("MC_RR_INT_LIM"), p("MC_PR_INT_LIM"), p("MC_YR_INT_LIM")))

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
            self.thrust = 0.0
            self.q_sp = est.q
            self.yaw_rate_ff = 0.0
            self.rate_ff = (0.0, 0.0)
            return
        self.idling = False
        acc = acceleration_setpoint(sp, est.pos, est.vel, self.pos_gains, self.pos_state, dt,
                                    integrate=not on_ground, load_rel_vel=est.load_rel_vel)
        f = thrust_vector(acc, self.mass, self.pos_gains)
        self.q_sp = attitude_from_thrust(f, yaw)
        self.yaw_rate_ff = yaw_rate
        # jerk of the trajectory (central difference of its exact acceleration) -> tilt-rate feed-forward
        h = JERK_STEP
        a1 = self.nav.segment.sample(est.t + h - self.nav.seg_t0)[2]
        a0 = self.nav.segment.sample(est.t - h - self.nav.seg_t0)[2]
        f_dot = tuple(self.mass * (a1[i] - a0[i]) / (2 * h) for i in range(3))
        self.rate_ff = rate_feedforward(f, f_dot, self.q_sp)
        self.thrust = collective_thrust(f, est.q)

    def attitude_task(self, est: Est) -> None:
        if self.idling:
            self.rate_sp = (0.0, 0.0, 0.0)
            return
        self.rate_sp = rate_setpoint(est.q, self.q_sp, self.yaw_rate_ff, self.att_gains, self.rate_ff)

    def rate_task(self, est: Est, dt: float) -> tuple[float, float, float, float]:
        c = self.commander
        if not c.armed:
            self.motor = (0.0, 0.0, 0.0, 0.0)
            return self.motor
        if self.idling:
            self.motor = (self.idle,) * 4
            return self.motor
        self.torque = torque_command(self.rate_sp, est.rates, self.rate_gains, self.rate_state, dt,
                                     integrate=not c.landed)
        self.motor = mix(self.thrust, self.torque, self.mixer)
        return self.motor
