"""CLI shape: every subcommand has its own --help with a description, options go in any position, negative
numbers are numbers, and vehicle and parameter names are listable offline."""

import subprocess
import sys

import pytest

from conftest import MISSIONS
from ground.cli import build_parser as ground_parser
from ground.cli import main as ground
from vehicle_proc import free_udp_port
from vfc.cli import build_parser as vfc_parser
from vfc.cli import main as vfc


def _subparsers(parser, path=()):
    for action in parser._actions:
        if action.__class__.__name__ == "_SubParsersAction":
            for name, sub in action.choices.items():
                yield (*path, name), sub
                yield from _subparsers(sub, (*path, name))


@pytest.mark.parametrize("build,prog", [(vfc_parser, "vfc"), (ground_parser, "ground")])
def test_every_subcommand_has_a_description_and_its_own_help(build, prog, capsys):
    subs = list(_subparsers(build()))
    assert len(subs) >= (7 if prog == "vfc" else 25)
    for path, sub in subs:
        assert sub.description and len(sub.description) > 15, path
        main = vfc if prog == "vfc" else ground
        with pytest.raises(SystemExit) as exc:
            main([*path, "--help"])
        assert exc.value.code == 0
        out = capsys.readouterr().out
        assert out.startswith(f"usage: {prog} {' '.join(path)}"), (path, out[:80])


def test_options_before_positionals_and_negative_numbers_reach_the_link(capsys):
    url = f"udpin:127.0.0.1:{free_udp_port()}"
    for argv in (["mission", "upload", "--url", url, "--timeout", "0.3", str(MISSIONS / "circle.plan")],
                 ["param", "set", "--url", url, "--timeout", "0.3", "MPC_XY_P", "-inf"],
                 ["param", "set", "MPC_XY_P", "-1e-3", "--url", url, "--timeout", "0.3"],
                 ["goto", "--timeout", "0.3", "-33.5", "-70.6", "10", "--url", url]):
        assert ground(argv) == 4, argv  # parsed and sent to the link: no vehicle answers
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and "no answer within 0.3 s" in err[0]


def test_parameter_and_vehicle_names_are_listable_offline(capsys):
    from vfc.params import ParamRegistry

    assert vfc(["params", "--list"]) == 0
    names = capsys.readouterr().out.split()
    assert names == [d.name for d in ParamRegistry().defs()] and len(names) >= 100 and "MPC_XY_P" in names
    assert vfc(["params", "BAT_"]) == 0
    rows = capsys.readouterr().out.strip().splitlines()
    assert rows and all(r.startswith("BAT_") for r in rows) and "BAT_CRIT_THR" in rows[1] + rows[0] + "".join(rows)
    assert vfc(["vehicles"]) == 0
    out = capsys.readouterr().out
    assert [line.split()[0] for line in out.strip().splitlines()] == ["enme408", "f450", "slung"]
    out = subprocess.run([sys.executable, "-m", "vfc.cli", "fly", "--help"], capture_output=True, text=True).stdout
    assert "`vfc vehicles` lists them" in " ".join(out.split())


def test_ground_talks_to_a_signing_vehicle_with_signing_key(tmp_path, capsys):
    from vehicle_proc import VehicleProcess

    key = tmp_path / "key.hex"
    key.write_text("ab" * 32)
    with VehicleProcess(157, speed=1.0, extra=["--signing-key", str(key)]) as vehicle:
        url = ["--url", vehicle.url, "--timeout", "15"]
        assert ground(["param", "get", "MPC_XY_P", *url, "--signing-key", str(key)]) == 0
        assert capsys.readouterr().out.strip() == "MPC_XY_P 0.95"
        # without the key the vehicle ignores the request; the timeout says why
        assert ground(["param", "get", "MPC_XY_P", *url]) == 4
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and "no PARAM_VALUE" in err[0] and "give --signing-key FILE" in err[0]
        assert ground(["param", "set", "MIS_TAKEOFF_ALT", "3", *url, "--signing-key", str(key)]) == 0


def test_mission_check_warns_about_a_first_waypoint_thousands_of_km_away(tmp_path, capsys):
    import json

    doc = json.loads((MISSIONS / "l-flight.plan").read_text())
    doc["mission"]["items"][2]["params"][4:6] = [89.9, 179.9]
    (tmp_path / "far.plan").write_text(json.dumps(doc))
    assert ground(["mission", "check", str(tmp_path / "far.plan")]) == 0
    cap = capsys.readouterr()
    warn = cap.err.strip().splitlines()
    assert len(warn) == 1 and "item 2: warning: first waypoint" in warn[0] and "km from home" in warn[0]
    km = float(warn[0].split("first waypoint ")[1].split(" km")[0])
    # PX4's azimuthal equidistant projection keeps the distance from home: the great circle over the pole,
    # (90 - 47.4 + 0.1) deg of arc on the 6,371 km sphere = 4,748 km
    assert 4_700 < km < 4_800
    assert cap.out.strip().endswith("ok (the vfc vehicle's validation accepts it)")


def test_values_the_vehicle_must_refuse_are_one_line_with_the_documented_code(tmp_path, capsys):
    from vehicle_proc import VehicleProcess

    mixed = tmp_path / "mixed.params"
    mixed.write_text("# mine\n1\t1\tMPC_XY_P\t0.5\t9\n1\t1\tNOPE_PARAM\t1\t9\n1\t1\tMPC_Z_P\t1.1\t9\n"
                     "1\t1\tMPC_XY_VEL_MAX\t999\t9\n")
    before = mixed.read_bytes()
    with VehicleProcess(158, speed=1.0) as vehicle:
        url = ["--url", vehicle.url, "--timeout", "15"]
        cases = [(["param", "set", "BAT1_N_CELLS", "1e10"], 2, "BAT1_N_CELLS"),
                 (["param", "set", "BAT1_N_CELLS", "3.7"], 2, "not an integer"),
                 (["takeoff", "1e9"], 3, "above the 500 m limit"),
                 (["param", "load", str(mixed)], 4, "set 2 of 4 parameters")]  # the highest code of its failures
        for argv, code, words in cases:
            assert ground([*argv, *url]) == code, argv
            err = capsys.readouterr().err.strip().splitlines()
            assert len(err) == 1 and words in err[0], (argv, err)
        # the file was applied as far as it could be, and each failure named
        assert "line 3 NOPE_PARAM" in err[0] and "line 5 MPC_XY_VEL_MAX" in err[0]
        assert ground(["param", "get", "MPC_Z_P", *url]) == 0
        assert capsys.readouterr().out.strip() == "MPC_Z_P 1.1"
    assert mixed.read_bytes() == before
