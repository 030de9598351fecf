"""Differential flatness of the quadrotor (seed 002 section 3(a)-(d)): trajectory -> open-loop inputs.

Given the flat outputs (position p(t) and yaw psi(t)) and their derivatives, the translational
EOM of seed 002 1(c), m p'' = -T R e3 + m g e3 (NED, thrust along -z body), fix everything else:

    f     = m p''                                    (3(a): the force the vehicle must feel)
    n     = g e3 - p'',   T = m |n|,   b3 = R e3 = n / |n|          (3(b))
    u     = Rz(psi)^T n = [s_theta c_phi, -s_phi, c_theta c_phi] |n|
            => theta = atan2(u1, u3),  phi = atan2(-u2, sqrt(u1^2 + u3^2))
    omega = [phi' - psi' s_theta,                                   (3(c): 3-2-1 kinematics,
             theta' c_phi + psi' s_phi c_theta,                      the inverse of the seed's
            -theta' s_phi + psi' c_phi c_theta]                      S(phi, theta)^-1 matrix)
    tau   = J omega' + omega x J omega                              (3(d): Euler's equation)

with R = Rz(psi) Ry(theta) Rx(phi) (world <- body). All derivatives are exact chain-rule
expressions in p'' .. p'''' and psi .. psi'' (no finite differences), so the inputs are as
smooth and accurate as the trajectory; phi/theta need |n| > 0 and u3 != 0 (no free fall, no
pitch of +-90 deg), which any trajectory flown upright satisfies.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

E3 = np.array([0.0, 0.0, 1.0])


@dataclass(frozen=True)
class Derivatives:
    """A trajectory at one instant: p and its first four time derivatives (NED, SI)."""

    p: np.ndarray
    v: np.ndarray
    a: np.ndarray
    jerk: np.ndarray
    snap: np.ndarray


@dataclass(frozen=True)
class FlatOutput:
    """The open-loop inputs and the attitude motion that a flat output requires at one instant."""

    thrust: float  # N, along -z body
    torque: np.ndarray  # N m, body FRD
    force: np.ndarray  # N, f = m p'' (world NED), seed 3(a)
    euler: np.ndarray  # (phi, theta, psi), rad
    euler_rates: np.ndarray  # (phi', theta', psi'), rad/s
    rates: np.ndarray  # body rates (p, q, r), rad/s
    rates_dot: np.ndarray  # body angular acceleration, rad/s^2

    def wrench(self) -> np.ndarray:
        """[T, tau1, tau2, tau3]: the plant's MODE_WRENCH input."""
        return np.concatenate([[self.thrust], self.torque])


@dataclass(frozen=True)
class Circle:
    """Horizontal circle p = c + R [cos(W t + phase), sin(W t + phase), 0] at height `altitude`.

    `altitude` is height above the origin (positive up), so p3 = -altitude in NED. The seed's
    circle (3(a)) is the default: R = 1 m, W = 0.1 * 2 pi rad/s, centred on the origin, p3 = 0,
    and counter-clockwise seen from below (north -> east) for W > 0.
    """

    radius: float = 1.0
    omega: float = 0.1 * 2.0 * math.pi
    centre: tuple[float, float] = (0.0, 0.0)
    altitude: float = 0.0
    phase: float = 0.0

    def at(self, t: float) -> Derivatives:
        """p .. p'''' in closed form: the k-th derivative turns the phasor by k * 90 deg."""
        ang = self.omega * t + self.phase
        c, s = math.cos(ang), math.sin(ang)
        r, w = self.radius, self.omega

        def ring(k: int) -> np.ndarray:
            rot = [(c, s), (-s, c), (-c, -s), (s, -c)][k % 4]
            return r * w**k * np.array([rot[0], rot[1], 0.0])

        p = ring(0) + np.array([self.centre[0], self.centre[1], -self.altitude])
        return Derivatives(p, ring(1), ring(2), ring(3), ring(4))


def _yaw_derotation(psi: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Rz(psi)^T and its first two derivatives with respect to psi."""
    c, s = math.cos(psi), math.sin(psi)
    e0 = np.array([[c, s, 0.0], [-s, c, 0.0], [0.0, 0.0, 1.0]])
    e1 = np.array([[-s, c, 0.0], [-c, -s, 0.0], [0.0, 0.0, 0.0]])
    e2 = np.array([[-c, -s, 0.0], [s, -c, 0.0], [0.0, 0.0, 0.0]])
    return e0, e1, e2


def roll_pitch(u: np.ndarray, du: np.ndarray, ddu: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(phi, theta), their rates and accelerations from u = Rz(psi)^T n and its derivatives.

    theta = atan2(u1, u3) and phi = atan2(-u2, h), h = sqrt(u1^2 + u3^2); each derivative is the
    quotient rule on atan2(y, x)' = (x y' - y x') / (x^2 + y^2), whose numerator's derivative is
    x y'' - y x'' (the cross terms cancel).
    """
    u1, u2, u3 = u
    d1, d2, d3 = du
    dd1, dd2, dd3 = ddu

    den_t = u1 * u1 + u3 * u3
    num_t = u3 * d1 - u1 * d3
    dnum_t = u3 * dd1 - u1 * dd3
    dden_t = 2.0 * (u1 * d1 + u3 * d3)
    theta = math.atan2(u1, u3)
    dtheta = num_t / den_t
    ddtheta = (dnum_t * den_t - num_t * dden_t) / den_t**2

    h = math.sqrt(den_t)
    dh = (u1 * d1 + u3 * d3) / h
    ddh = (d1 * d1 + u1 * dd1 + d3 * d3 + u3 * dd3) / h - (u1 * d1 + u3 * d3) ** 2 / h**3
    den_p = den_t + u2 * u2
    num_p = -h * d2 + u2 * dh
    dnum_p = -h * dd2 + u2 * ddh
    dden_p = 2.0 * (u1 * d1 + u2 * d2 + u3 * d3)
    phi = math.atan2(-u2, h)
    dphi = num_p / den_p
    ddphi = (dnum_p * den_p - num_p * dden_p) / den_p**2

    return np.array([phi, theta]), np.array([dphi, dtheta]), np.array([ddphi, ddtheta])


def body_rates(euler: np.ndarray, deuler: np.ndarray, ddeuler: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """3-2-1 kinematics omega = S(phi, theta) [phi', theta', psi']' and its time derivative."""
    phi, theta, _ = euler
    dphi, dtheta, dpsi = deuler
    ddphi, ddtheta, ddpsi = ddeuler
    sf, cf = math.sin(phi), math.cos(phi)
    st, ct = math.sin(theta), math.cos(theta)
    w = np.array([
        dphi - dpsi * st,
        dtheta * cf + dpsi * sf * ct,
        -dtheta * sf + dpsi * cf * ct,
    ])
    dw = np.array([
        ddphi - ddpsi * st - dpsi * ct * dtheta,
        ddtheta * cf - dtheta * sf * dphi + ddpsi * sf * ct + dpsi * (cf * ct * dphi - sf * st * dtheta),
        -ddtheta * sf - dtheta * cf * dphi + ddpsi * cf * ct - dpsi * (sf * ct * dphi + cf * st * dtheta),
    ])
    return w, dw


def flat_inputs(d: Derivatives, psi: float, dpsi: float, ddpsi: float, mass: float,
                inertia: np.ndarray, gravity: float) -> FlatOutput:
    """Thrust, torque and attitude motion that make the vehicle fly p(t) with yaw psi(t) exactly."""
    n, dn, ddn = gravity * E3 - d.a, -d.jerk, -d.snap
    e0, e1, e2 = _yaw_derotation(psi)
    u = e0 @ n
    du = dpsi * (e1 @ n) + e0 @ dn
    ddu = ddpsi * (e1 @ n) + dpsi**2 * (e2 @ n) + 2.0 * dpsi * (e1 @ dn) + e0 @ ddn
    ang, dang, ddang = roll_pitch(u, du, ddu)
    euler = np.array([ang[0], ang[1], psi])
    deuler = np.array([dang[0], dang[1], dpsi])
    ddeuler = np.array([ddang[0], ddang[1], ddpsi])
    w, dw = body_rates(euler, deuler, ddeuler)
    j = np.asarray(inertia, float)
    torque = j @ dw + np.cross(w, j @ w)
    return FlatOutput(thrust=mass * float(np.linalg.norm(n)), torque=torque, force=mass * d.a,
                      euler=euler, euler_rates=deuler, rates=w, rates_dot=dw)
