"""Smooth, speed-limited set-point trajectories in local NED: hold, line, circle, yaw.

Each segment is a pure function of time giving position, velocity and
acceleration, so the position loop gets exact feed-forward. Speed profiles are
rest-to-rest with cosine ramps: v(t) = v_c (1 - cos(pi t / t_a)) / 2, whose peak
acceleration pi v_c / (2 t_a) is the acceleration limit and whose jerk is
finite. A leg of length d at cruise v_c takes d / v_c + t_a.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

Vec = tuple[float, float, float]
Sample = tuple[Vec, Vec, Vec]  # position, velocity, acceleration
ZERO: Vec = (0.0, 0.0, 0.0)


@dataclass(frozen=True)
class Profile:
    """Distance profile s(t) over `length`: start speed v0 -> cruise -> end speed v1, cosine ramps.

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
             v0: float = 0.0, v1: float = 0.0) -> "Profile":
        """Fastest cosine-ramped profile within the speed, acceleration and jerk limits."""
        if length <= 1e-9:  # a sub-nanometre leg is float noise (an armed vehicle's ~1e-27 m drift): no leg
            return cls(0.0, 0.0, 0.0)
        speed = max(speed, 1e-6)
        v1 = min(v1, speed)

        def extent(vc: float) -> tuple[float, float, float]:
            t1 = ramp_time(abs(vc - v0), accel, jerk)
            t2 = ramp_time(abs(vc - v1), accel, jerk)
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
        slow = self.t_ramp / math.pi * math.acos(1.0 - 2.0 * threshold / self.cruise)
        return self.duration - 2.0 * slow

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


def ramp_between(t: float, va: float, vb: float, ta: float) -> tuple[float, float, float]:
    """(s, s', s'') of the cosine speed ramp va -> vb over ta, at 0 <= t <= ta."""
    if ta <= 0.0:
        return vb * t, vb, 0.0
    w = math.pi / ta
    dv = vb - va
    return (va * t + 0.5 * dv * (t - math.sin(w * t) / w), va + 0.5 * dv * (1 - math.cos(w * t)),
            0.5 * dv * w * math.sin(w * t))


def ramp_up(t: float, v: float, ta: float) -> tuple[float, float, float]:
    """(s, s', s'') of the cosine ramp 0 -> v over ta, at 0 <= t <= ta."""
    w = math.pi / ta
    return 0.5 * v * (t - math.sin(w * t) / w), 0.5 * v * (1 - math.cos(w * t)), 0.5 * v * w * math.sin(w * t)


def ramp_then_cruise(t: float, v: float, ta: float) -> tuple[float, float, float]:
    """A cosine ramp to v, then v for ever (a landing descent, an endless orbit)."""
    if t <= 0.0:
        return 0.0, 0.0, 0.0
    if t < ta:
        return ramp_up(t, v, ta)
    return 0.5 * v * ta + v * (t - ta), v, 0.0


def ramp_time(speed: float, accel: float, jerk: float = math.inf) -> float:
    """Duration of a cosine ramp 0 -> speed: peak acceleration pi v / (2 t_a) <= accel and
    peak jerk v (pi / t_a)^2 / 2 <= jerk."""
    t = math.pi * speed / (2.0 * accel)
    if math.isfinite(jerk):
        t = max(t, math.pi * math.sqrt(speed / (2.0 * jerk)))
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
    """From a moving start to rest with a cosine deceleration, then hold where it stopped."""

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
        t = min(max(t, 0.0), T)
        w = math.pi / T
        f = 0.5 * (1.0 + math.cos(w * t))  # fraction of the start velocity left
        g = 0.5 * (t + math.sin(w * t) / w)  # its integral
        df = -0.5 * w * math.sin(w * t)
        v0 = self.velocity
        p = (self.start[0] + v0[0] * g, self.start[1] + v0[1] * g, self.start[2] + v0[2] * g)
        return p, (v0[0] * f, v0[1] * f, v0[2] * f), (v0[0] * df, v0[1] * df, v0[2] * df)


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
        self.t_ramp = max(math.pi * self.speed / (2.0 * self.accel), self.min_ramp)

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
            self.profile = Profile.plan(arc, self.speed, self.accel, self.jerk)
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
    """Heading change from yaw0 by `delta` (signed, rad) at peak rate `rate`, cosine profile."""

    yaw0: float
    delta: float
    rate: float

    def __post_init__(self) -> None:
        self.duration = math.pi * abs(self.delta) / (2.0 * self.rate) if self.delta else 0.0

    def sample(self, t: float) -> tuple[float, float]:
        """(yaw, yaw rate)."""
        if self.duration == 0.0 or t >= self.duration:
            return wrap_pi(self.yaw0 + self.delta), 0.0
        if t <= 0.0:
            return wrap_pi(self.yaw0), 0.0
        w = math.pi / self.duration
        return (wrap_pi(self.yaw0 + 0.5 * self.delta * (1 - math.cos(w * t))),
                0.5 * self.delta * w * math.sin(w * t))

    def done(self, t: float) -> bool:
        return t >= self.duration


@dataclass
class Arc(Segment):
    """A horizontal circular arc at constant speed: a corner flown through (PX4 and ArduPilot blend
    waypoints within the acceptance radius). From `start`, turning by `sweep` rad (positive: clockwise
    seen from above) about a centre at `radius`; after its end it continues along the exit tangent."""

    start: Vec
    heading: float  # direction of travel at the start, rad from north
    radius: float
    sweep: float
    speed: float

    def __post_init__(self) -> None:
        self.duration = abs(self.sweep) * self.radius / self.speed if self.speed > 0 else 0.0
        self.turn = 1.0 if self.sweep >= 0 else -1.0
        # the centre sits to the right of the heading for a clockwise turn
        side = self.heading + self.turn * math.pi / 2
        self.centre = (self.start[0] + self.radius * math.cos(side), self.start[1] + self.radius * math.sin(side))

    def sample(self, t: float) -> Sample:
        r, v, d = self.radius, self.speed, self.turn
        te = min(max(t, 0.0), self.duration)
        psi = self.heading + d * v * te / r  # heading now
        bearing = psi - d * math.pi / 2  # from the centre to the vehicle
        p = (self.centre[0] + r * math.cos(bearing), self.centre[1] + r * math.sin(bearing), self.start[2])
        vel = (v * math.cos(psi), v * math.sin(psi), 0.0)
        if t > self.duration:  # past the end: straight on along the exit tangent
            extra = (t - self.duration) * v
            return (p[0] + extra * vel[0] / v, p[1] + extra * vel[1] / v, p[2]), vel, ZERO
        a = v * v / r
        acc = (-a * math.cos(bearing), -a * math.sin(bearing), 0.0)
        return p, vel, acc

    @property
    def end(self) -> Vec:
        return self.sample(self.duration)[0]
