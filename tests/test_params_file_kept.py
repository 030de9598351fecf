"""`vfc run --params FILE` saves every PARAM_SET into the user's own file: values change on their own lines,
comments, unknown names and unreadable lines stay, and only parameters that differ from their default are
added."""

from vfc.params import ParamRegistry

MINE = ("# my notes: do not lose\n"
        "1\t1\tMPC_XY_P\t0.9\t9\n"
        "FOO_BAR 3\n"
        "garbage line here\n"
        "MPC_Z_P = 1.1   # tuned on the field\n"
        "2\t7\tMPC_XY_P\t0.3\t9\n")


def test_saving_keeps_the_users_lines(tmp_path):
    path = tmp_path / "mine.params"
    path.write_text(MINE)
    reg = ParamRegistry()
    warnings = reg.load(path)
    assert len(warnings) == 3  # FOO_BAR, the garbage line, the other component's line
    assert reg.get("MPC_XY_P") == 0.9 and reg.get("MPC_Z_P") == 1.1
    reg.set("MPC_XY_P", 0.95)
    reg.set("MPC_XY_VEL_MAX", 5.0)
    reg.save(path, sysid=1, compid=1)
    lines = path.read_text().splitlines()
    assert lines[0] == "# my notes: do not lose"
    assert lines[1] == "1\t1\tMPC_XY_P\t0.95\t9"
    assert lines[2:4] == ["FOO_BAR 3", "garbage line here"]
    assert lines[4] == "MPC_Z_P = 1.1 # tuned on the field"
    assert lines[5] == "2\t7\tMPC_XY_P\t0.3\t9"  # another component's line is not ours to change
    assert lines[6:] == ["1\t1\tMPC_XY_VEL_MAX\t5.0\t9"]  # only what differs from its default is added
    again = ParamRegistry()
    again.load(path)
    assert again.get("MPC_XY_P") == 0.95 and again.get("MPC_XY_VEL_MAX") == 5.0 and again.get("MPC_Z_P") == 1.1


def test_a_new_file_gets_every_parameter_in_qgc_format(tmp_path):
    path = tmp_path / "new.params"
    reg = ParamRegistry()
    reg.save(path, sysid=3, compid=1)
    rows = [line for line in path.read_text().splitlines() if not line.startswith("#")]
    assert len(rows) == len(reg.defs()) and all(r.startswith("3\t1\t") for r in rows)
