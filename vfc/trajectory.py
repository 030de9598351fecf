"""Smooth, speed-limited set-point trajectories in local NED: hold, line, circle, yaw.

Each segment is a pure function of time giving position, velocity and
acceleration, so the position loop gets exact feed-forward. Speed ramps are
jerk-continuous: v(t) = v_c (u - sin(2 pi u) / (2 pi)) with u = t / t_a, whose
acceleration and jerk both start and end at zero, peak acceleration 2 v_c / t_a
and peak jerk 2 pi v_c / t_a^2 within the limits. A rest-to-rest leg of length d
at cruise v_c takes d / v_c + (t_a + t_stop) / 2.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

Vec = tuple[float, float, float]
Sample = tuple[Vec, Vec, Vec]  # position, velocity, acceleration
ZERO: Vec = (0.0, 0.0, 0.0)
# A stop's last ramp is planned within this share of the jerk limit (MPC_JERK_AUTO): the vehicle's
# attitude lags its set-point, so the error it carries into the stop grows with the jerk; at half the
# jerk it is still within 2 cm and 1 cm/s 0.5 s after the set-point stops (issue 8 acceptance 6),
# where at the full 4 m/s^3 it overshot by 1 cm and crept back at 1.4 cm/s for 0.8 s.
STOP_JERK_SHARE = 0.5


@dataclass(frozen=True)
class Profile:
    """Distance profile s(t) over `length`: start speed v0 -> cruise -> end speed v1, smooth ramps.

    Rest-to-rest when v0 = v1 = 0 (a stop); a non-zero end speed flies through the end point
    (a corner), a non-zero start speed continues a motion (a re-plan in flight, the leg after
    a corner). t_ramp is the first ramp's duration, t_down the last one's.
    """

    length: float
    cruise: float
    t_ramp: float
    v0: float = 0.0
    v1: float = 0.0
    t_down: float = -1.0  # -1: the same as t_ramp (rest to rest)

    def __post_init__(self) -> None:
        if self.t_down < 0.0:
            object.__setattr__(self, "t_down", self.t_ramp)

    @classmethod
    def plan(cls, length: float, speed: float, accel: float, jerk: float = math.inf,
             v0: float = 0.0, v1: float = 0.0, stop_share: float = STOP_JERK_SHARE) -> "Profile":
        """Fastest ramped profile within the speed, acceleration and jerk limits; a stop's last
        ramp within stop_share of the jerk limit."""
        jerk_end = jerk if v1 > 0.0 else jerk * stop_share
        if length <= 1e-9:  # a sub-nanometre leg is float noise (an armed vehicle's ~1e-27 m drift): no leg
            return cls(0.0, 0.0, 0.0)
        speed = max(speed, 1e-6)
        v1 = min(v1, speed)

        def extent(vc: float) -> tuple[float, float, float]:
            t1 = ramp_time(abs(vc - v0), accel, jerk)
            t2 = ramp_time(abs(vc - v1), accel, jerk_end)
            return t1, t2, 0.5 * (v0 + vc) * t1 + 0.5 * (vc + v1) * t2

        t1, t2, d = extent(speed)
        if d > length:
            # too short to reach cruise: the largest cruise whose ramps fit
            lo = max(min(v0, speed), v1)
            if extent(lo)[2] > length:
                # the limits cannot take v0 to v1 within the length: one ramp over all of it
                t1 = 2.0 * length / (v0 + v1) if v0 + v1 > 0.0 else 0.0
                return cls(length, max(v1, 1e-6), t1, v0, v1, 0.0)
            hi = speed
            for _ in range(60):
                mid = 0.5 * (lo + hi)
                lo, hi = (mid, hi) if extent(mid)[2] <= length else (lo, mid)
            speed = lo
            t1, t2, d = extent(speed)
        return cls(length, speed, t1, v0, v1, t2)

    @property
    def _cruise_length(self) -> float:
        return self.length - 0.5 * (self.v0 + self.cruise) * self.t_ramp - 0.5 * (self.cruise + self.v1) * self.t_down

    @property
    def duration(self) -> float:
        if self.length <= 0.0:
            return 0.0
        return self.t_ramp + max(self._cruise_length, 0.0) / self.cruise + self.t_down

    def moving_time(self, threshold: float) -> float:
        """Time spent at or above `threshold` m/s (rest to rest): the duration less the slow ends of both ramps."""
        if self.length <= 0.0 or threshold >= self.cruise:
            return 0.0
        lo, hi = 0.0, 1.0  # where the ramp's speed fraction reaches threshold / cruise
        for _ in range(60):
            mid = 0.5 * (lo + hi)
            lo, hi = (mid, hi) if smooth_step(mid)[1] < threshold / self.cruise else (lo, mid)
        return self.duration - 2.0 * self.t_ramp * lo

    def sample(self, t: float) -> tuple[float, float, float]:
        """(s, s', s'') at time t since the start."""
        if self.length <= 0.0:
            return 0.0, 0.0, 0.0
        if t <= 0.0:
            return self.v0 * t if self.v0 > 0.0 else 0.0, self.v0, 0.0
        v, t1, t2, total = self.cruise, self.t_ramp, self.t_down, self.duration
        if t >= total:
            return self.length + self.v1 * (t - total), self.v1, 0.0
        if t < t1:
            return ramp_between(t, self.v0, v, t1)
        s1 = 0.5 * (self.v0 + v) * t1
        if t <= total - t2:
            return s1 + v * (t - t1), v, 0.0
        tc = total - t2
        s, ds, dds = ramp_between(t - tc, v, self.v1, t2)
        return s1 + v * (tc - t1) + s, ds, dds


def smooth_step(u: float) -> tuple[float, float, float, float]:
    """The normalised speed ramp 0 -> 1 over 0 <= u <= 1: (integral, value, slope, curvature).

    Jerk-continuous: f(u) = u - sin(2 pi u) / (2 pi), so the acceleration 1 - cos(2 pi u) and the
    jerk 2 pi sin(2 pi u) both start and end at zero: no acceleration step and no jerk step at
    either end of a ramp (a cosine ramp steps its jerk, which leaves the lagging vehicle off its
    set-point at the stop)."""
    w = 2.0 * math.pi
    su, cu = math.sin(w * u), math.cos(w * u)
    return 0.5 * u * u + (cu - 1.0) / (w * w), u - su / w, 1.0 - cu, w * su


RAMP_ACC_PEAK = 2.0  # peak of smooth_step's slope: a ramp of dv over ta peaks at 2 dv / ta
RAMP_JERK_PEAK = 2.0 * math.pi  # peak of its curvature: jerk 2 pi dv / ta^2


def ramp_between(t: float, va: float, vb: float, ta: float) -> tuple[float, float, float]:
    """(s, s', s'') of the jerk-continuous speed ramp va -> vb over ta, at 0 <= t <= ta."""
    if ta <= 0.0:
        return vb * t, vb, 0.0
    F, f, df, _ = smooth_step(min(max(t / ta, 0.0), 1.0))
    dv = vb - va
    return va * t + dv * ta * F, va + dv * f, dv * df / ta


def ramp_up(t: float, v: float, ta: float) -> tuple[float, float, float]:
    """(s, s', s'') of the ramp 0 -> v over ta, at 0 <= t <= ta."""
    return ramp_between(t, 0.0, v, ta)


def ramp_then_cruise(t: float, v: float, ta: float) -> tuple[float, float, float]:
    """A ramp to v, then v for ever (a landing descent, an endless orbit)."""
    if t <= 0.0:
        return 0.0, 0.0, 0.0
    if t < ta:
        return ramp_up(t, v, ta)
    return 0.5 * v * ta + v * (t - ta), v, 0.0


def ramp_time(speed: float, accel: float, jerk: float = math.inf) -> float:
    """Duration of a ramp 0 -> speed: peak acceleration 2 v / t_a <= accel and peak jerk
    2 pi v / t_a^2 <= jerk."""
    t = RAMP_ACC_PEAK * speed / accel
    if math.isfinite(jerk):
        t = max(t, math.sqrt(RAMP_JERK_PEAK * speed / jerk))
    return t


def leg_time(length: float, speed: float, accel: float, jerk: float = math.inf, moving_above: float = 0.0) -> float:
    """How long a rest-to-rest leg takes at this cruise speed, counting only the time at or
    above `moving_above` m/s (for planning missions against a measured average speed)."""
    profile = Profile.plan(length, speed, accel, jerk)
    return profile.moving_time(moving_above) if moving_above > 0 else profile.duration


class Segment:
    """A set-point trajectory; `sample(t)` with t in seconds since the segment started."""

    duration: float = math.inf

    def sample(self, t: float) -> Sample:  # pragma: no cover - interface
        raise NotImplementedError

    def done(self, t: float) -> bool:
        return t >= self.duration


@dataclass
class Hold(Segment):
    point: Vec
    duration: float = math.inf

    def sample(self, t: float) -> Sample:
        return self.point, ZERO, ZERO


@dataclass
class Brake(Segment):
    """From a moving start to rest on the jerk-continuous ramp, then hold where it stopped."""

    start: Vec
    velocity: Vec
    decel: float
    jerk: float = math.inf

    def __post_init__(self) -> None:
        speed = math.sqrt(sum(v * v for v in self.velocity))
        self.duration = ramp_time(speed, self.decel, self.jerk) if speed > 0 else 0.0

    def sample(self, t: float) -> Sample:
        T = self.duration
        if T == 0.0:
            return self.start, ZERO, ZERO
        F, f, df, _ = smooth_step(min(max(t, 0.0), T) / T)
        g, left, dleft = T * (min(max(t, 0.0), T) / T - F), 1.0 - f, -df / T  # start velocity's share left
        v0 = self.velocity
        p = (self.start[0] + v0[0] * g, self.start[1] + v0[1] * g, self.start[2] + v0[2] * g)
        return p, (v0[0] * left, v0[1] * left, v0[2] * left), (v0[0] * dleft, v0[1] * dleft, v0[2] * dleft)


@dataclass
class Line(Segment):
    """Straight rest-to-rest move from a to b."""

    a: Vec
    b: Vec
    speed_xy: float
    speed_up: float
    speed_down: float
    accel: float
    jerk: float = math.inf
    v0: float = 0.0  # speed along the line at the start (a re-plan in flight, the leg after a corner)
    v1: float = 0.0  # speed along the line at the end (0: stop there; > 0: fly through a corner)
    accel_up: float | None = None  # MPC_ACC_UP_MAX for the climbing part (None: accel)
    accel_down: float | None = None  # MPC_ACC_DOWN_MAX for the descending part

    def __post_init__(self) -> None:
        d = [self.b[i] - self.a[i] for i in range(3)]
        length = math.sqrt(sum(x * x for x in d))
        self.length = length
        self.unit = tuple(x / length for x in d) if length > 0 else ZERO
        # the speed and acceleration along the line that keep each axis within its limits
        h = math.hypot(self.unit[0], self.unit[1])
        uz = abs(self.unit[2])
        climbing = self.unit[2] < 0
        vz_lim = self.speed_up if climbing else self.speed_down
        az = self.accel_up if climbing else self.accel_down
        az_lim = self.accel if az is None else az
        speed = min(self.speed_xy / h if h > 1e-9 else math.inf, vz_lim / uz if uz > 1e-9 else math.inf)
        accel = min(self.accel / h if h > 1e-9 else math.inf, az_lim / uz if uz > 1e-9 else math.inf)
        self.profile = Profile.plan(length, speed, accel, self.jerk, self.v0, self.v1)
        self.duration = self.profile.duration

    def sample(self, t: float) -> Sample:
        s, ds, dds = self.profile.sample(t)
        u = self.unit
        return ((self.a[0] + u[0] * s, self.a[1] + u[1] * s, self.a[2] + u[2] * s),
                (u[0] * ds, u[1] * ds, u[2] * ds), (u[0] * dds, u[1] * dds, u[2] * dds))


@dataclass
class Descend(Segment):
    """Vertical descent at a constant speed (after a smooth start) that never ends by itself."""

    start: Vec
    speed: float
    accel: float

    min_ramp: float = 2.0  # s: a gentle start, so a slow landing speed is never overshot
    v_start: float = 0.0  # already descending at the landing speed (after PX4's MPC_LAND_ALT1 ramp)

    def __post_init__(self) -> None:
        self.t_ramp = max(RAMP_ACC_PEAK * self.speed / self.accel, self.min_ramp)

    def sample(self, t: float) -> Sample:
        if self.v_start > 0.0:
            x, y, z = self.start
            return (x, y, z + self.speed * t), (0.0, 0.0, self.speed), ZERO
        s, ds, dds = ramp_then_cruise(t, self.speed, self.t_ramp)
        x, y, z = self.start
        return (x, y, z + s), (0.0, 0.0, ds), (0.0, 0.0, dds)


@dataclass
class Circle(Segment):
    """Circle at exact constant speed after a smooth start: centre (N, E), altitude z (NED).

    direction +1 is clockwise seen from above (north -> east), as MAVLink's
    positive loiter radius. angle0 is the start bearing from the centre, rad.
    turns = inf circles until replaced.
    """

    centre: tuple[float, float]
    z: float
    radius: float
    speed: float
    direction: float
    angle0: float
    turns: float
    accel: float
    jerk: float = math.inf

    def __post_init__(self) -> None:
        arc = 2.0 * math.pi * self.radius * self.turns
        if math.isinf(arc):
            self.profile = None
            self.t_ramp = ramp_time(self.speed, self.accel, self.jerk)
            self.duration = math.inf
        else:
            # the orbit's end leads into the leg to its centre, not a stop to settle at: full jerk
            self.profile = Profile.plan(arc, self.speed, self.accel, self.jerk, stop_share=1.0)
            self.duration = self.profile.duration

    def _arc(self, t: float) -> tuple[float, float, float]:
        if self.profile is not None:
            return self.profile.sample(t)
        return ramp_then_cruise(t, self.speed, self.t_ramp)

    def sample(self, t: float) -> Sample:
        s, ds, dds = self._arc(t)
        r, d = self.radius, self.direction
        th = self.angle0 + d * s / r
        c, sn = math.cos(th), math.sin(th)
        p = (self.centre[0] + r * c, self.centre[1] + r * sn, self.z)
        tx, ty = -sn * d, c * d  # unit tangent in the direction of motion
        v = (tx * ds, ty * ds, 0.0)
        a = (tx * dds - c * ds * ds / r, ty * dds - sn * ds * ds / r, 0.0)
        return p, v, a


def wrap_pi(a: float) -> float:
    return (a + math.pi) % (2.0 * math.pi) - math.pi


@dataclass
class YawMove:
    """Heading change from yaw0 by `delta` (signed, rad) at peak rate `rate`, on the jerk-continuous
    ramp: the yaw acceleration starts and ends at zero, so the heading loop follows it without
    an overshoot at the end."""

    yaw0: float
    delta: float
    rate: float

    def __post_init__(self) -> None:
        self.duration = RAMP_ACC_PEAK * abs(self.delta) / self.rate if self.delta else 0.0

    def sample(self, t: float) -> tuple[float, float]:
        """(yaw, yaw rate)."""
        if self.duration == 0.0 or t >= self.duration:
            return wrap_pi(self.yaw0 + self.delta), 0.0
        if t <= 0.0:
            return wrap_pi(self.yaw0), 0.0
        _, f, df, _ = smooth_step(t / self.duration)
        return wrap_pi(self.yaw0 + self.delta * f), self.delta * df / self.duration

    def done(self, t: float) -> bool:
        return t >= self.duration


@dataclass
class Corner(Segment):
    """A corner flown through (PX4 and ArduPilot blend waypoints within the acceptance radius),
    jerk-limited: from the entry point on the incoming leg (unit direction u1) to the exit point on
    the outgoing one (u2), the velocity turns from v_in * u1 to v_out * u2 on the jerk-continuous ramp
    (smooth_step) over T = 2 half / max(v_in, v_out); the entry lies v_in T / 2 before the waypoint
    and the exit v_out T / 2 after it, both within `half`. The acceleration rises from zero and falls
    back to zero (no step at entry or exit, unlike a circular arc); it peaks at 2 |dv| / T and the jerk
    at 2 pi |dv| / T^2, dv = v_out u2 - v_in u1. After its end it continues along u2."""

    start: Vec
    u1: tuple[float, float]
    u2: tuple[float, float]
    half: float
    v_in: float
    v_out: float

    def __post_init__(self) -> None:
        self.duration = self.time(self.half, self.v_in, self.v_out)

    @staticmethod
    def time(half: float, v_in: float, v_out: float) -> float:
        v = max(v_in, v_out)
        return 2.0 * half / v if v > 0.0 else 0.0

    @staticmethod
    def peaks(half: float, u1, u2, v_in: float, v_out: float) -> tuple[float, float]:
        """(peak acceleration, peak jerk) of this blend."""
        T = Corner.time(half, v_in, v_out)
        if T <= 0.0:
            return 0.0, 0.0
        dv = math.hypot(v_out * u2[0] - v_in * u1[0], v_out * u2[1] - v_in * u1[1])
        return RAMP_ACC_PEAK * dv / T, RAMP_JERK_PEAK * dv / (T * T)

    def sample(self, t: float) -> Sample:
        (a1, b1), (a2, b2), T = self.u1, self.u2, self.duration
        vi, vo = self.v_in, self.v_out
        x0, y0, z0 = self.start
        if T <= 0.0:
            return self.start, (vo * a2, vo * b2, 0.0), ZERO
        if t >= T:  # past the end: straight on along the exit direction
            e = t - T
            hi, ho = 0.5 * vi * T, 0.5 * vo * T
            return ((x0 + hi * a1 + ho * a2 + vo * e * a2, y0 + hi * b1 + ho * b2 + vo * e * b2, z0),
                    (vo * a2, vo * b2, 0.0), ZERO)
        u = max(t, 0.0) / T
        F, f, df, _ = smooth_step(u)
        dx, dy = vo * a2 - vi * a1, vo * b2 - vi * b1
        return ((x0 + T * (vi * a1 * u + dx * F), y0 + T * (vi * b1 * u + dy * F), z0),
                (vi * a1 + dx * f, vi * b1 + dy * f, 0.0), (dx * df / T, dy * df / T, 0.0))

    @property
    def end(self) -> Vec:
        return self.sample(self.duration)[0]
