"""Study specs: bad specs refused before any run with one line naming the key; grids, lists, random and
Latin-hypercube axes expanded reproducibly, each run with its own derived seed."""

import math
from pathlib import Path

import numpy as np
import pytest

from vfc.cli import main
from vfc.sweep.spec import SpecError, load_study

ROOT = Path(__file__).resolve().parent.parent
SETPOINT = ROOT / "missions" / "payload-setpoint.plan"

GOOD = f"""
[study]
name = "t"
mission = "{SETPOINT}"
vehicle = "slung"
[fixed]
load_alpha = 0.0
sensors = "ideal"
[axes]
load_mass = [0.3, 1.0]
load_beta = [-0.5, -1.571, -3.14]
"""


def write(tmp_path, text: str) -> Path:
    p = tmp_path / "study.toml"
    p.write_text(text)
    return p


@pytest.mark.parametrize("text, key", [
    (GOOD + "MPC_NOPE_P = [1.0, 2.0]\n", "axes.MPC_NOPE_P"),
    (GOOD + "gust = []\n", "axes.gust"),
    (GOOD + "gust = { random = \"uniform\", low = 0.0 }\n", "axes.gust"),
    (GOOD + "gust = { lhs = \"normal\", mean = 1.0 }\n", "axes.gust"),
    (GOOD + "rotor_count = [3, 4]\n", "axes.rotor_count"),
    (GOOD.replace("[fixed]", "[fixed]\nturbo = true"), "fixed.turbo"),
    (GOOD.replace("[fixed]", "[fixed]\nspeed = 5"), "fixed.speed"),
    (GOOD.replace("[fixed]", "[fixed]\nwind = [1.0, 2.0]"), "fixed.wind"),
    (GOOD.replace("[fixed]", "[fixed]\nMPC_XY_P = 1e9"), "fixed.MPC_XY_P"),
    (GOOD.replace('vehicle = "slung"', 'vehicle = "zeppelin"'), "study.vehicle"),
    (GOOD.replace("payload-setpoint.plan", "no-such.plan"), "study.mission"),
    (GOOD.replace('name = "t"', 'name = "t"\nsamples = 10'), "study.samples"),
    (GOOD + "gust = { random = \"uniform\", low = 0.0, high = 2.0 }\n", "study.samples"),
    (GOOD + "[[cases]]\nname = \"x\"\nload_mas = 0.5\n", "cases[0].load_mas"),
])
def test_bad_spec_is_refused_before_any_run_with_one_line_naming_the_key(tmp_path, capsys, text, key):
    spec = write(tmp_path, text)
    out = tmp_path / "out"
    assert main(["sweep", str(spec), "-o", str(out), "--workers", "1"]) == 2
    err = capsys.readouterr().err.strip()
    assert "\n" not in err and "Traceback" not in err
    assert err.startswith("vfc sweep: ") and key in err, err
    assert not out.exists()  # nothing flown, nothing written


def test_grid_expands_to_the_product_in_axis_order_with_distinct_stable_seeds(tmp_path):
    study = load_study(write(tmp_path, GOOD))
    assert [(r.inputs["load_mass"], r.inputs["load_beta"]) for r in study.runs] == [
        (m, b) for m in (0.3, 1.0) for b in (-0.5, -1.571, -3.14)]
    assert [tuple(r.args.load_angles) for r in study.runs[:3]] == [(0.0, -0.5), (0.0, -1.571), (0.0, -3.14)]
    seeds = [r.seed for r in study.runs]
    assert len(set(seeds)) == 6 and len({r.key for r in study.runs}) == 6
    # a value added to an axis leaves every other run's seed and key as they were
    grown = load_study(write(tmp_path, GOOD.replace("[0.3, 1.0]", "[0.3, 0.6, 1.0]")))
    old = {(r.inputs["load_mass"], r.inputs["load_beta"]): (r.seed, r.key) for r in study.runs}
    new = {(r.inputs["load_mass"], r.inputs["load_beta"]): (r.seed, r.key) for r in grown.runs}
    assert len(new) == 9 and all(new[k] == v for k, v in old.items())


def test_named_case_equal_to_a_grid_cell_is_that_cell(tmp_path):
    text = GOOD + '[[cases]]\nname = "heavy, inverted"\nload_mass = 1.0\nload_beta = -3.14\n' \
                  '[[cases]]\nname = "extra"\nload_mass = 0.5\nload_beta = -1.5\n'
    study = load_study(write(tmp_path, text))
    assert len(study.runs) == 7
    cell = next(r for r in study.runs if r.inputs["load_mass"] == 1.0 and r.inputs["load_beta"] == -3.14)
    assert cell.case == "heavy, inverted" and cell.index == 5
    assert study.runs[6].case == "extra" and study.runs[6].args.load_mass == 0.5


def test_params_and_vector_components_reach_the_fly_arguments(tmp_path):
    text = GOOD.replace("[fixed]", "[fixed]\nwind_n = 2.0\ngust = 0.5\nMPC_XY_P = 1.2") + "VFC_SLUNG_DAMP = [0, 3]\n"
    study = load_study(write(tmp_path, text))
    r = study.runs[1]
    assert r.args.wind == (2.0, 0.0, 0.0) and r.args.gust == 0.5 and r.args.speed == math.inf
    assert dict(r.args.param) == {"MPC_XY_P": 1.2, "VFC_SLUNG_DAMP": 3.0}
    # a parameter at its default flies the same flight as leaving it out: same key
    plain = load_study(write(tmp_path, GOOD.replace("[fixed]", "[fixed]\nwind_n = 2.0\ngust = 0.5\nMPC_XY_P = 1.2")))
    assert study.runs[0].key == plain.runs[0].key


def test_random_and_latin_hypercube_draws_follow_the_study_seed(tmp_path):
    text = GOOD.replace('name = "t"', 'name = "t"\nseed = 7\nsamples = 50') + \
        'gust = { lhs = "uniform", low = 0.0, high = 5.0 }\n' \
        'MPC_XY_P = { random = "normal", mean = 0.95, std = 0.05 }\n'
    a, b = load_study(write(tmp_path, text)), load_study(write(tmp_path, text))
    assert len(a.runs) == 6 * 50
    assert [r.inputs for r in a.runs] == [r.inputs for r in b.runs]
    other = load_study(write(tmp_path, text.replace("seed = 7", "seed = 8")))
    assert [r.inputs["gust"] for r in other.runs[:50]] != [r.inputs["gust"] for r in a.runs[:50]]
    gust = np.array([r.inputs["gust"] for r in a.runs[:50]])
    # Latin hypercube: exactly one draw in each of the 50 equal-probability strata
    assert sorted(np.floor(gust / 5.0 * 50).astype(int)) == list(range(50))
    xy = np.array([r.inputs["MPC_XY_P"] for r in a.runs[:50]])
    assert abs(xy.mean() - 0.95) < 4 * 0.05 / math.sqrt(50) and 0.03 < xy.std() < 0.07
    # the same draws for every grid cell: a cell's sample s is comparable with another cell's
    assert [r.inputs["gust"] for r in a.runs[50:100]] == list(gust)


def test_spec_error_is_one_line_with_the_file_name(tmp_path):
    with pytest.raises(SpecError) as exc:
        load_study(write(tmp_path, GOOD + 'gust = { linspace = [0.0, 1.0] }\n'))
    assert str(exc.value).startswith(str(tmp_path / "study.toml")) and "axes.gust.linspace" in str(exc.value)
