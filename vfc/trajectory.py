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
    """Rest-to-rest distance profile s(t) over `length` with cruise speed and acceleration limit."""

    length: float
    cruise: float
    t_ramp: float

    @classmethod
    def plan(cls, length: float, speed: float, accel: float, jerk: float = math.inf) -> "Profile":
        """Fastest cosine-ramped profile within the speed, acceleration and jerk limits."""
        if length <= 1e-9:  # a sub-nanometre leg is float noise (an armed vehicle's ~1e-27 m drift): no leg
            return cls(0.0, 0.0, 0.0)
        speed = max(speed, 1e-6)
        t_ramp = ramp_time(speed, accel, jerk)
        if speed * t_ramp > length:
            # too short to reach cruise: the largest speed whose ramps fit (v t_a(v) = length)
            lo, hi = 0.0, speed
            for _ in range(60):
                mid = 0.5 * (lo + hi)
                lo, hi = (mid, hi) if mid * ramp_time(mid, accel, jerk) <= length else (lo, mid)
            speed = lo
            t_ramp = ramp_time(speed, accel, jerk)
        return cls(length, speed, t_ramp)

    @property
    def duration(self) -> float:
        return 0.0 if self.length <= 0.0 else self.length / self.cruise + self.t_ramp

    def moving_time(self, threshold: float) -> float:
        """Time spent at or above `threshold` m/s: the duration less the slow ends of both ramps."""
        if self.length <= 0.0 or threshold >= self.cruise:
            return 0.0
        slow = self.t_ramp / math.pi * math.acos(1.0 - 2.0 * threshold / self.cruise)
        return self.duration - 2.0 * slow

    def sample(self, t: float) -> tuple[float, float, float]:
        """(s, s', s'') at time t since the start."""
        if self.length <= 0.0 or t <= 0.0:
            return 0.0, 0.0, 0.0
        v, ta, total = self.cruise, self.t_ramp, self.duration
        if t >= total:
            return self.length, 0.0, 0.0
        if t < ta:
            return ramp_up(t, v, ta)
        if t <= total - ta:
            return 0.5 * v * ta + v * (t - ta), v, 0.0
        s, ds, dds = self.sample(total - t)
        return self.length - s, ds, -dds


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

    def __post_init__(self) -> None:
        d = [self.b[i] - self.a[i] for i in range(3)]
        length = math.sqrt(sum(x * x for x in d))
        self.unit = tuple(x / length for x in d) if length > 0 else ZERO
        # the speed along the line that keeps each axis within its limit
        h = math.hypot(self.unit[0], self.unit[1])
        vz_lim = self.speed_down if self.unit[2] > 0 else self.speed_up
        speed = min(self.speed_xy / h if h > 1e-9 else math.inf,
                    vz_lim / abs(self.unit[2]) if abs(self.unit[2]) > 1e-9 else math.inf)
        self.profile = Profile.plan(length, speed, self.accel, self.jerk)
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

    def __post_init__(self) -> None:
        self.t_ramp = max(math.pi * self.speed / (2.0 * self.accel), self.min_ramp)

    def sample(self, t: float) -> Sample:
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
