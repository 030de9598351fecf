"""Seed 000's slung-load scenarios, each flown with the plain cascade and with swing damping."""

import numpy as np
import pytest

from conftest import failed, verdicts

DAMP = "VFC_SLUNG_DAMP"


@pytest.mark.parametrize("beta0", [-1.571, -3.14])
@pytest.mark.parametrize("damping", [0.0, 3.0])
def test_static_setpoint_with_1kg_load_ends_within_10cm_with_the_load_below(flown, beta0, damping):
    report, flight = flown("payload-setpoint.plan", vehicle="slung", load_mass=1.0, load_angles=(0.0, beta0),
                           param=[(DAMP, damping)])
    v = verdicts(report)
    assert v["set-point: final position error"]["value"] <= 0.10
    assert v["set-point: load hangs below the vehicle at the end"]["pass"]
    assert not failed(report), failed(report)
    swing = report["load_swing_deg"]
    assert swing[0][1] > 45.0  # it really started far from hanging
    if damping:
        assert v["set-point: time until the swing stays under 5 deg"]["value"] <= 20.0


def _late_swing(report, flight=None) -> float:
    if flight is None:
        return float(np.mean([a for t, a in report["load_swing_deg"] if t >= 10.0]))
    # issue 12: on a cable the load lands before the vehicle and lies on the ground, where its
    # "swing angle" means nothing: the swing after 10 s, counted while the load is in the air
    tr = flight.trace.as_dict()
    air = (tr["t"] >= 10.0) & (tr["load_z"] < -0.05)
    r = np.stack([tr["load_x"] - tr["x"], tr["load_y"] - tr["y"], tr["load_z"] - tr["z"]])
    swing = np.degrees(np.arccos(np.clip(r[2] / np.linalg.norm(r, axis=0), -1.0, 1.0)))
    return float(np.mean(swing[air]))


def test_ellipse_with_half_kg_load_tracks_and_damping_halves_the_swing(flown):
    plain, plain_flight = flown("payload-ellipse.plan", vehicle="slung", load_mass=0.5, load_angles=(1.2, 1.2))
    damped, damped_flight = flown("payload-ellipse.plan", vehicle="slung", load_mass=0.5, load_angles=(1.2, 1.2),
                                  param=[(DAMP, 3.0)])
    for report in (plain, damped):
        assert not failed(report), failed(report)
        v = verdicts(report)
        assert v["ellipse: max distance from the set-point"]["value"] < 1.0
        assert v["ellipse: error growth, second half vs first (no divergence)"]["value"] <= 0.0
    assert _late_swing(damped, damped_flight) < 0.6 * _late_swing(plain, plain_flight)
