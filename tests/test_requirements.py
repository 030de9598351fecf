"""Requirements travel with the plan (its "vfc" block) or come from --requirements, never from the file name;
a requirement this flight cannot be judged on is reported "not applicable: why", and the report is kept."""

import json
import shutil

import pytest

from conftest import MISSIONS, fly_args, verdicts
from ground import missionfile as mf
from ground.cli import main as ground_main
from ground.verdicts import REQUIREMENTS
from vfc.cli import main
from vfc.fly import fly

SHIPPED = ["hover", "circle", "l-flight", "payload-setpoint", "payload-ellipse"]
VEHICLES = ["f450", "enme408", "slung"]
# measured shortfalls of the control loops, not of the requirements (reported to the control work):
# Each is flown: it must still fail exactly those verdicts (a fixed one fails the test, to be removed here).
KNOWN: dict[tuple[str, str], str] = {}


def _names(report):
    return {v["name"] for v in report["verdicts"]} | {v["name"] for v in report["not_applicable"]}


@pytest.mark.parametrize("vehicle", VEHICLES)
@pytest.mark.parametrize("mission", SHIPPED)
def test_every_shipped_mission_flies_under_every_shipped_vehicle(mission, vehicle):
    report, _ = fly(fly_args(f"{mission}.plan", vehicle=vehicle))
    assert report["requirements"]["name"] == mission
    assert report["requirements"]["from"] == "the plan's vfc block"
    failed = [(v["name"], v["value"]) for v in report["verdicts"] if not v["pass"]]
    if (vehicle, mission) in KNOWN:
        assert failed, f"{vehicle} on {mission} now passes: remove it from KNOWN"
        pytest.xfail(f"{KNOWN[(vehicle, mission)]}: {failed}")
    assert failed == []
    # the mission's own requirements were judged, not just the generic four
    assert len(report["verdicts"]) > 4 + (0 if mission.startswith("payload") else 0)
    has_load = vehicle == "slung"
    assert bool(report["not_applicable"]) == (mission.startswith("payload") and not has_load)


def test_a_payload_plan_without_a_load_reports_its_load_verdicts_not_applicable_and_exits_0(capsys):
    rc = main(["fly", str(MISSIONS / "payload-setpoint.plan"), "--sensors", "ideal"])
    out = capsys.readouterr().out
    assert rc == 0
    assert "n/a   set-point: load hangs below the vehicle at the end: not applicable: no slung load" in out
    assert "n/a   set-point: time until the swing stays under 5 deg: not applicable: no slung load" in out
    assert "PASS  set-point: final position error" in out
    assert out.strip().splitlines()[-1].endswith("0 failed, 2 not applicable")


@pytest.mark.parametrize("content,saved_as", [("hover", "circle"), ("circle", "hover"), ("hover", "payload-setpoint"),
                                              ("circle", "payload-ellipse"), ("l-flight", "hover")])
def test_a_plan_renamed_to_another_shipped_mission_keeps_its_own_requirements(tmp_path, content, saved_as):
    plan = tmp_path / f"{saved_as}.plan"
    shutil.copy(MISSIONS / f"{content}.plan", plan)
    report, _ = fly(fly_args(str(plan)))
    assert report["requirements"]["name"] == content
    own = {v["name"] for v in fly(fly_args(f"{content}.plan"))[0]["verdicts"]}
    assert {v["name"] for v in report["verdicts"]} == own
    assert all(v["pass"] for v in report["verdicts"])


def test_any_file_name_gets_the_declared_requirements(tmp_path):
    plan = tmp_path / "my circle ✈.plan"
    shutil.copy(MISSIONS / "circle.plan", plan)
    report, _ = fly(fly_args(str(plan)))
    assert len(report["verdicts"]) == 9 and report["requirements"]["name"] == "circle"


def test_no_declaration_gives_the_generic_verdicts_and_says_so(tmp_path, capsys):
    plan = mf.load(MISSIONS / "circle.plan")
    plan.requirements = None
    mf.save_plan(plan, tmp_path / "circle.plan")
    rc = main(["fly", str(tmp_path / "circle.plan"), "--sensors", "ideal"])
    out = capsys.readouterr().out
    assert rc == 0 and "requirements: - (none declared (generic verdicts only))" in out
    assert out.strip().splitlines()[-1] == "4 passed, 0 failed"
    # ... and --requirements names a set for a plan without one
    rc = main(["fly", str(tmp_path / "circle.plan"), "--sensors", "ideal", "--requirements", "circle", "--json"])
    report = json.loads(capsys.readouterr().out)
    assert rc == 0 and report["requirements"] == {"name": "circle", "from": "--requirements",
                                                  "limits": REQUIREMENTS["circle"].limits}
    assert len(report["verdicts"]) == 9


def test_requirements_that_do_not_fit_the_plan_are_not_applicable_not_a_crash(capsys):
    rc = main(["fly", str(MISSIONS / "hover.plan"), "--sensors", "ideal", "--requirements", "circle"])
    out = capsys.readouterr().out
    assert rc == 0
    assert ("n/a   circle requirements: not applicable: the plan has no NAV_LOITER_TURNS or DO_ORBIT item"
            in out)


def test_declared_limits_change_the_verdict(tmp_path):
    plan = mf.load(MISSIONS / "circle.plan")
    plan.requirements = {"requirements": "circle", "limits": {"duration_s": 70.0}}
    mf.save_plan(plan, tmp_path / "c.plan")
    assert json.loads((tmp_path / "c.plan").read_text())["vfc"] == {"requirements": "circle",
                                                                     "limits": {"duration_s": 70.0}}
    v = verdicts(fly(fly_args(str(tmp_path / "c.plan")))[0])
    assert v["circle: duration"]["limit"] == 70.0
    assert 63.0 < v["circle: duration"]["value"] < 70.0 and not v["circle: duration"]["pass"]


@pytest.mark.parametrize("block,message", [
    ({"requirements": "circel"}, "requirements 'circel' (from the plan's vfc block) is not a requirement set"),
    ({"requirements": "circle", "limits": {"radius": 1}}, "vfc.limits: 'radius' is not a limit of 'circle'"),
    ({"requirements": "circle", "limits": {"duration_s": "60"}}, 'vfc.limits: "duration_s": expected a number'),
    ({"requirements": 3}, 'vfc: "requirements": expected a string'),
    ({"requirement": "circle"}, 'vfc: "requirement": unknown key'),
])
def test_a_bad_declaration_is_one_line_before_flying(tmp_path, capsys, block, message):
    doc = json.loads((MISSIONS / "circle.plan").read_text())
    doc["vfc"] = block
    (tmp_path / "c.plan").write_text(json.dumps(doc))
    for run in (lambda: main(["fly", str(tmp_path / "c.plan")]),
                lambda: ground_main(["mission", "check", str(tmp_path / "c.plan")])):
        rc = run()
        err = capsys.readouterr().err.strip().splitlines()
        assert rc == 2 and len(err) == 1 and message in err[0] and str(tmp_path / "c.plan") in err[0]


def test_mission_check_shows_the_requirements(capsys):
    rc = ground_main(["mission", "check", str(MISSIONS / "l-flight.plan")])
    out = capsys.readouterr().out
    assert rc == 0
    assert "requirements: l-flight (the plan's vfc block)" in out
    assert "leg_m 5" in out and "descent_m_s 0.01" in out
