"""Issue 12: every parameter in the table has a reader; the ones this issue brought to life do what PX4 says."""

import re
from pathlib import Path

import numpy as np
import pytest

from conftest import failed, fly_args
from fidelity_flights import LAND, TKO, WP, climb30, mission, nav, write
from ground.missionfile import CMD_CONDITION_YAW, FRAME_MISSION, MissionItem
from vfc.fly import fly, prepare
from vfc.param_table import PARAMS

ROOT = Path(__file__).resolve().parent.parent
SOURCES = {p.relative_to(ROOT).as_posix(): p.read_text() for d in ("vfc", "ground", "logs", "sim")
           for p in (ROOT / d).rglob("*.py") if p.name != "param_table.py"}

# Read by QGroundControl's setup pages (radio, flight modes, sensors, safety, hobbs meter) and by no vehicle
# behaviour yet: the CLI/link/sensing issues own them. The test fails if any other parameter goes unread.
QGC_SETUP_ONLY = {
    "SYS_AUTOCONFIG", "SYS_HITL", "SYS_HAS_MAG", "PD_GRIPPER_EN", "COM_RC_LOSS_T", "NAV_RCL_ACT", "COM_ARM_WO_GPS",
    "COM_POS_FS_DELAY", "COM_FLTMODE1", "COM_FLTMODE2", "COM_FLTMODE3", "COM_FLTMODE4", "COM_FLTMODE5",
    "COM_FLTMODE6", "GF_SOURCE", "RC_MAP_ROLL", "RC_MAP_PITCH", "RC_MAP_YAW", "RC_MAP_THROTTLE", "RC_MAP_FLAPS",
    "RC_MAP_AUX1", "RC_MAP_AUX2", "RC_MAP_FLTMODE", "CAL_MAG1_ID", "CAL_MAG2_ID", "LND_FLIGHT_T_HI",
    "LND_FLIGHT_T_LO",
}


# modules that mirror registry parameters as dataclass fields of the same name, read with params.get(f.name)
FIELD_READERS = {path for path, text in SOURCES.items() if "params.get(f.name)" in text}


def readers(name: str) -> list[str]:
    pat = re.compile(r'["\']' + re.escape(name) + r'["\']')
    field = re.compile(r"^\s*" + re.escape(name) + r"\s*:", re.M)
    return sorted(path for path, text in SOURCES.items()
                  if pat.search(text) or (path in FIELD_READERS and field.search(text)))


def test_every_parameter_is_read_by_the_code_that_acts_on_it():
    table = {d.name: readers(d.name) for d in PARAMS}
    for name, where in sorted(table.items()):
        print(f"{name:18s} {', '.join(where) or '(QGC setup only)'}")
    unread = {n for n, where in table.items() if not where}
    assert unread == QGC_SETUP_ONLY
    # the control and trajectory parameters (this issue's) are read by the control or navigation code
    for d in PARAMS:
        if d.name.startswith(("MPC_", "MC_", "VFC_")):
            assert any(w.startswith(("vfc/autopilot.py", "vfc/navigator.py", "vfc/commander.py", "vfc/control/",
                                     "vfc/failures.py", "vfc/estimator/"))
                       for w in table[d.name]), d.name
    assert "BAT1_R_INTERNAL" not in table  # removed: nothing estimated a per-cell resistance


def _yaw_plan():
    yaw = MissionItem(0, FRAME_MISSION, CMD_CONDITION_YAW, 0, 1, 90.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0)
    return mission(nav(TKO, 0, 0, 5), yaw, nav(WP, 5, 0, 5), nav(LAND, 5, 0, 0))


def test_mis_yaw_tmt_moves_on_when_the_heading_is_not_reached_in_time(tmp_path):
    path = write(_yaw_plan(), tmp_path, "yaw")
    # MIS_YAW_ERR 0: the heading is never "reached" to the last bit, so without a timeout the mission waits
    report, _ = fly(fly_args(path, param=[("MIS_YAW_ERR", 0.0), ("MIS_YAW_TMT", 2.0)], timeout=120))
    assert not failed(report), failed(report)
    stuck, _ = fly(fly_args(path, param=[("MIS_YAW_ERR", 0.0)], timeout=60))
    assert "mission completed: 0" in " ".join(f"{v['name']}: {v['value']:.0f}" for v in stuck["verdicts"])


def test_sys_vehicle_resp_sets_the_acceleration_limits():
    plan_args = dict(timeout=200)
    slow, _ = prepare(fly_args("l-flight.plan", **plan_args))
    fast, _ = prepare(fly_args("l-flight.plan", param=[("SYS_VEHICLE_RESP", 1.0)], **plan_args))
    assert slow.ap.nav.speeds.accel == pytest.approx(3.0)  # MPC_ACC_HOR (SYS_VEHICLE_RESP -0.4: ignored)
    assert fast.ap.nav.speeds.accel == pytest.approx(min(15.0, 0.8 * 9.81))  # 15 m/s^2, within the tilt
    assert fast.ap.nav.speeds.jerk == pytest.approx(25.0)


def test_mpc_land_alt1_ramps_the_descent_down_to_the_landing_speed(tmp_path):
    report, flight = fly(fly_args(write(climb30(), tmp_path, "climb30")))
    assert not failed(report), failed(report)
    tr = flight.trace.as_dict()
    down = (tr["vz"] > 0.05) & (tr["t"] > 20)

    def speed_at(height):
        i = np.argmin(np.abs(-tr["z"][down] - height))
        return tr["vz"][down][i]
    assert speed_at(15.0) == pytest.approx(1.5, abs=0.05)  # MPC_Z_V_AUTO_DN above MPC_LAND_ALT1 (10 m)
    assert 0.75 < speed_at(7.5) < 1.45  # slowing between ALT1 and ALT2
    assert speed_at(3.0) == pytest.approx(0.7, abs=0.03)  # MPC_LAND_SPEED below MPC_LAND_ALT2 (5 m)
