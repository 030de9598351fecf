"""Seed 002 section 3: differential-flatness inputs for the circle, flown open loop and perturbed."""

import argparse
import csv
import json
import math

import numpy as np
import pytest

from sim.frames import euler_from_quat, quat_from_euler, quat_mul, rotation_matrix
from vfc import openloop
from vfc.flatness import Circle, flat_inputs

M, G = 1.0, 9.81  # the enme408 vehicle and the plant's default gravity
J = np.diag([0.01, 0.01, 0.02])


@pytest.fixture(scope="module")
def report():
    return openloop.run_study(sigma_pos=0.01, sigma_vel=0.01, seeds=range(5), t_end=10.0, dt=1e-3)


def flat(circle, t, yaw=lambda t: (0.0, 0.0, 0.0), j=J, m=M):
    return flat_inputs(circle.at(t), *yaw(t), m, j, G)


# ---- 3(e): nominal ----------------------------------------------------------

def test_unperturbed_circle_stays_on_the_reference_for_10_s(report):
    assert report.nominal.max_deviation < 0.01
    assert report.nominal.max_deviation < 1e-9  # measured ~2e-13: RK4 with the inputs sampled mid-step


# ---- 3(a)-(d): flatness against hand-derived values ---------------------------

@pytest.mark.parametrize("t", [0.0, 1.3, 2.5, 7.9])
def test_circle_thrust_force_and_angles_match_hand_derivation(t):
    c = Circle()
    f = flat(c, t)
    rw2 = c.radius * c.omega**2
    assert f.thrust == pytest.approx(M * math.hypot(G, rw2), rel=1e-14)
    p = c.at(t).p
    assert np.linalg.norm(f.force) == pytest.approx(M * rw2, rel=1e-12)
    towards_centre = -(p - [*c.centre, 0.0]) / np.linalg.norm(p - [*c.centre, 0.0])
    assert f.force @ towards_centre == pytest.approx(M * rw2, rel=1e-12)
    n = np.array([rw2 * math.cos(c.omega * t), rw2 * math.sin(c.omega * t), G])  # g e3 - a
    assert f.euler[1] == pytest.approx(math.atan2(n[0], n[2]), abs=1e-15)
    assert f.euler[0] == pytest.approx(math.asin(-n[1] / np.linalg.norm(n)), abs=1e-15)
    assert f.euler[2] == 0.0


def test_circle_derivatives_match_finite_differences():
    c, h = Circle(radius=2.0, omega=0.9, centre=(1.0, -3.0), altitude=4.0, phase=0.3), 1e-4
    for t in (0.0, 2.2):
        d, dp, dm = c.at(t), c.at(t + h), c.at(t - h)
        for lo, hi in [("p", "v"), ("v", "a"), ("a", "jerk"), ("jerk", "snap")]:
            fd = (getattr(dp, lo) - getattr(dm, lo)) / (2 * h)
            assert np.abs(fd - getattr(d, hi)).max() < 1e-7
        assert d.p[2] == -4.0


def test_integrating_the_body_rates_reproduces_the_euler_angles():
    """Poisson's equation q' = q (x) [0, w] / 2, RK4 over one 10 s lap, against the returned angles."""
    c, dt = Circle(), 1e-2
    q = quat_from_euler(*flat(c, 0.0).euler)
    worst = 0.0
    for k in range(1000):
        t = k * dt
        w0, wm, w1 = (flat(c, s).rates for s in (t, t + dt / 2, t + dt))
        qdot = lambda q, w: 0.5 * quat_mul(q, np.concatenate([[0.0], w]))
        k1 = qdot(q, w0)
        k2 = qdot(q + dt / 2 * k1, wm)
        k3 = qdot(q + dt / 2 * k2, wm)
        k4 = qdot(q + dt * k3, w1)
        q = q + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        worst = max(worst, np.abs(np.array(euler_from_quat(q)) - flat(c, t + dt).euler).max())
    assert worst < 1e-6
    assert np.abs(flat(c, 3.0).rates).max() > 1e-3  # the test is not vacuous


def test_torque_is_eulers_equation_of_the_rates():
    """tau = J w' + w x J w with w' by central difference of the returned rates."""
    c, h = Circle(), 1e-4
    for t in (0.0, 1.7, 6.1):
        f = flat(c, t)
        dw = (flat(c, t + h).rates - flat(c, t - h).rates) / (2 * h)
        assert np.abs(dw - f.rates_dot).max() < 1e-9
        assert np.abs(J @ dw + np.cross(f.rates, J @ f.rates) - f.torque).max() < 1e-9
        assert np.abs(f.torque).max() > 1e-5


def test_yawing_trajectory_with_full_inertia_is_consistent():
    """Exercises the psi terms: Newton's law, Euler-angle rates, Poisson's R' = R [w]x, Euler's law."""
    c = Circle(radius=3.0, omega=1.3, centre=(1.0, 2.0), altitude=5.0, phase=0.4)
    yaw = lambda t: (0.7 * math.sin(0.9 * t), 0.63 * math.cos(0.9 * t), -0.567 * math.sin(0.9 * t))
    j = np.array([[0.01, 0.001, 0.0], [0.001, 0.012, 0.0005], [0.0, 0.0005, 0.02]])
    m, h = 1.3, 1e-4
    for t in (0.0, 1.1, 2.7):
        f, fp, fm = (flat(c, s, yaw, j, m) for s in (t, t + h, t - h))
        r = rotation_matrix(quat_from_euler(*f.euler))
        assert np.abs(r @ [0.0, 0.0, -f.thrust] + [0.0, 0.0, m * G] - m * c.at(t).a).max() < 1e-12
        assert f.euler[2] == yaw(t)[0]
        assert np.abs((fp.euler - fm.euler) / (2 * h) - f.euler_rates).max() < 1e-7
        rdot = (rotation_matrix(quat_from_euler(*fp.euler)) - rotation_matrix(quat_from_euler(*fm.euler))) / (2 * h)
        skew = r.T @ rdot
        assert np.abs([skew[2, 1], skew[0, 2], skew[1, 0]] - f.rates).max() < 1e-7
        assert np.abs((fp.rates - fm.rates) / (2 * h) - f.rates_dot).max() < 1e-7
        assert np.abs(j @ f.rates_dot + np.cross(f.rates, j @ f.rates) - f.torque).max() < 1e-12


# ---- 3(f): perturbations ------------------------------------------------------

def test_position_offset_stays_and_velocity_error_grows_for_every_seed(report):
    assert report.checkpoints == (1.0, 2.0, 5.0, 10.0)
    assert len(report.position) == len(report.velocity) == 5
    for r in report.position:
        assert r.offset_norm > 0
        assert 0.99 < r.max_deviation / r.offset_norm < 1.01, r  # measured 1.0000000000
        assert 0.99 < r.deviation_at[-1] / r.offset_norm < 1.01, r
    for r in report.velocity:
        assert r.deviation_at[-1] > 5 * r.deviation_at[0], r  # measured 10.0: |e| = |w| t
        assert r.deviation_at[-1] == pytest.approx(r.offset_norm * 10.0, rel=1e-6)
    assert report.passed, [v for v in report.verdicts if not v.passed]


def test_same_seed_gives_a_bitwise_identical_report_and_another_seed_does_not():
    a = openloop.run_study(seeds=[7], t_end=2.0)
    b = openloop.run_study(seeds=[7], t_end=2.0)
    c = openloop.run_study(seeds=[8], t_end=2.0)
    assert a == b
    assert json.dumps(openloop.report_dict(a)) == json.dumps(openloop.report_dict(b))
    assert a.position[0].offset != c.position[0].offset
    assert a.velocity[0].deviation_at != c.velocity[0].deviation_at
    assert a.nominal == c.nominal


def test_run_study_refuses_runs_shorter_than_the_first_checkpoint():
    with pytest.raises(ValueError, match="t_end"):
        openloop.run_study(seeds=[0], t_end=1.0)


# ---- the subcommand ------------------------------------------------------------

def parse(argv):
    parser = argparse.ArgumentParser(prog="vfc")
    openloop.register(parser.add_subparsers(dest="command"))
    return parser.parse_args(argv)


def test_openloop_subcommand_prints_one_json_object_and_writes_the_csv(capsys, tmp_path):
    path = tmp_path / "nominal.csv"
    args = parse(["openloop", "--json", "--t-end", "2", "--seeds", "2", "--seed", "3", "--csv", str(path)])
    assert args.func(args) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["pass"] is True
    assert out["t_end_s"] == 2.0 and out["checkpoints_s"] == [1.0, 2.0]
    assert [r["seed"] for r in out["position"]] == [3, 4]
    assert {"offset", "offset_norm", "deviation_at", "max_deviation", "growth"} <= set(out["velocity"][0])
    assert out["nominal"]["max_deviation"] < 0.01
    assert all(v["pass"] for v in out["verdicts"])
    rows = list(csv.reader(path.open()))
    assert tuple(rows[0]) == openloop.CSV_COLUMNS
    assert len(rows) == 1 + 2001
    first = [float(v) for v in rows[1]]
    assert first[:7] == [0.0, 1.0, 0.0, 0.0, 1.0, 0.0, 0.0]
    assert first[7] == pytest.approx(M * math.hypot(G, Circle().omega**2))


def test_openloop_subcommand_table_and_failing_exit_code(capsys, monkeypatch):
    args = parse(["openloop", "--t-end", "2", "--seeds", "1"])
    monkeypatch.setattr(openloop, "NOMINAL_LIMIT", 0.0)  # no run is that exact: the exit code must say so
    assert args.func(args) == 1
    out = capsys.readouterr().out
    assert "FAIL  3(e) nominal" in out and "position" in out and "velocity" in out
