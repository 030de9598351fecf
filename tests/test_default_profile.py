"""`default` sensors (a consumer Pixhawk: u-blox GNSS, MEMS IMU, baro, compass through the EKF) are what every
command flies unless told otherwise (issue 8, "Sensor profiles"), and the commands say which profile they flew;
`vfc demo` alone flies `ideal` unless told, and says why. The rest of the suite pins `--sensors ideal` where it
asserts perfect-sensing figures (tests/conftest.py fly_args, tests/vehicle_proc.py pin_sensors)."""

import csv
import json
import math
import re
import time

from pymavlink import mavutil

from tests.vehicle_proc import VehicleProcess
from vfc.cli import main
from vfc.params import ParamRegistry
from vfc.sweep.run import Task, run_task
from vfc.sweep.spec import load_study

from conftest import MISSIONS

INSTANCE = 229  # this file's instances: 229-234
SYS = 1 + INSTANCE
HOME_LAT, HOME_LON = 473977420, 85455940  # PX4 SITL's Zurich field (vfc run's default home), 1e-7 deg


def _armed_at(report: dict) -> float:
    return next(float(m.split()[0]) for m in report["messages"] if m.strip().endswith("Armed"))


def test_vfc_fly_without_sensors_flies_default_through_the_estimator(tmp_path, capsys):
    trace = tmp_path / "t.csv"
    rc = main(["fly", str(MISSIONS / "hover.plan"), "--json", "--trace", str(trace)])
    report = json.loads(capsys.readouterr().out)
    assert rc in (0, 1) and report["sensors"] == "default" and not report["crashed"]
    # arming waited on the ground for the tilt and heading alignment and the GNSS checks (PX4's EKF2_REQ_*)
    assert 2.0 < _armed_at(report) < 10.0, report["messages"]
    with open(trace) as fh:
        rows = list(csv.DictReader(fh))
    assert {"est_x", "est_y", "est_z", "est_sd_pos_h"} <= set(rows[0])
    flying = [r for r in rows if r["est_x"] and float(r["t"]) > 20.0]
    # the loops held the estimate, which the receiver's correlated error moves off the truth by decimetres
    assert max(abs(float(r["est_x"]) - float(r["x"])) for r in flying) > 0.05
    drift = next(v for v in report["verdicts"] if v["name"] == "hover: horizontal drift")
    assert drift["value"] > 0.05  # the receiver's wander, not perfect sensing's sub-millimetre
    # the parameter chooses too, and --sensors wins over it; both are named in the report
    for argv, name in ((["--param", "VFC_SENSORS=0"], "ideal"), (["--param", "VFC_SENSORS=0", "--sensors", "rtk",
                                                                  "--timeout", "12"], "rtk")):
        main(["fly", str(MISSIONS / "hover.plan"), "--json", "--timeout", "12", *argv])
        r = json.loads(capsys.readouterr().out)
        assert r["sensors"] == name
        assert (_armed_at(r) < 0.1) == (name == "ideal"), r["messages"]
    # the text report says which profile flew and what that means for seed 001's centimetre limits
    main(["fly", str(MISSIONS / "hover.plan"), "--timeout", "12"])
    assert ("sensors: default (a consumer Pixhawk's u-blox GNSS, MEMS IMU, baro and compass through the EKF; "
            "seed 001's centimetre limits assume --sensors ideal)") in capsys.readouterr().out.splitlines()


def test_the_help_and_the_parameter_say_default_and_demo_says_ideal_and_why(capsys):
    assert ParamRegistry().defaults()["VFC_SENSORS"] == 2  # 0 ideal, 1 rtk, 2 default
    main(["params", "VFC_SENSORS"])
    assert re.search(r"VFC_SENSORS\s+INT32\s+default 2 .*2 default", capsys.readouterr().out)
    for cmd in ("fly", "run"):
        try:
            main([cmd, "--help"])
        except SystemExit:
            pass
        assert "(default: parameter VFC_SENSORS, 2 = default)" in " ".join(capsys.readouterr().out.split())
    try:
        main(["demo", "--help"])
    except SystemExit:
        pass
    text = " ".join(capsys.readouterr().out.split())
    assert "(default: ideal, as seed 001's requirements assume perfect state knowledge" in text
    try:
        main(["sweep", "--help"])
    except SystemExit:
        pass
    assert "the `default` sensor profile unless it sets sensors" in " ".join(capsys.readouterr().out.split())


def test_vfc_run_without_sensors_has_a_receiver_and_refuses_to_arm_until_the_ekf_is_ready():
    with VehicleProcess(INSTANCE, speed=4.0, sensors=None) as v:  # no --sensors: the command's own default
        gcs = mavutil.mavlink_connection(v.url, source_system=255, source_component=190)
        gps, texts, acks, armed_at, next_try = [], [], [], None, 0.0
        try:
            end = time.monotonic() + 40.0  # start-up (imports, compiled-code cache) included
            while time.monotonic() < end and armed_at is None:
                m = gcs.recv_match(blocking=True, timeout=0.2)
                if m is None:
                    continue
                kind = m.get_type()
                if kind == "GPS_RAW_INT":
                    gps.append(m)
                elif kind == "STATUSTEXT":
                    texts.append(m.text)
                elif kind == "COMMAND_ACK" and m.command == 400:
                    acks.append(m.result)
                    if m.result == 0:
                        armed_at = gps[-1].time_usec * 1e-6
                t_sim = gps[-1].time_usec * 1e-6 if gps else 0.0
                if kind == "HEARTBEAT" and m.get_srcSystem() == SYS:
                    gcs.mav.heartbeat_send(6, 8, 0, 0, 0)
                    if t_sim >= next_try:  # arm, retried each simulated second as a GCS does
                        gcs.mav.command_long_send(SYS, 1, 400, 0, 1, 0, 0, 0, 0, 0, 0)
                        next_try = t_sim + 1.0
        finally:
            gcs.close()
        out = v.stop()
    assert "sensors default" in out, out
    assert acks and acks[0] != 0 and any(t.startswith("Preflight Fail: ") for t in texts), (acks, texts)
    assert armed_at is not None and 2.0 < armed_at < 10.0  # acceptance 7: ready within 10 s of start
    # GPS_RAW_INT is the receiver's: no fix and no satellites before its 2 s lock (perfect sensing sends a 3D
    # fix with 14 satellites and 0.5 m from the first message), then its own accuracy and its position error
    before = [m for m in gps if 0.3e6 < m.time_usec < 2.0e6]
    after = [m for m in gps if m.time_usec > 2.5e6]
    assert before and all(m.fix_type == 1 and m.satellites_visible == 0 for m in before)
    assert after and all(m.fix_type == 3 and m.satellites_visible == 14 for m in after)
    assert all(m.h_acc == round(1000 * math.sqrt(2 * (0.5 ** 2 + 0.03 ** 2))) for m in after)  # not 500
    assert len({(m.lat, m.lon) for m in after}) > 3  # on the ground, still: the fix wanders
    assert max(abs(m.lat - HOME_LAT) + abs(m.lon - HOME_LON) for m in after) > 2  # a few cm off home at least


def test_a_study_that_names_no_sensors_flies_default(tmp_path):
    spec = tmp_path / "s.toml"
    base = f'[study]\nname = "s"\nmission = "{MISSIONS / "hover.plan"}"\n[fixed]\ntimeout = 12.0\n'
    spec.write_text(base)
    (run,) = load_study(spec).runs
    row = run_task(Task(0, run.key, "fly", run.args))
    assert row["status"] == "ok" and run.inputs["sensors"] == row["sensors"] == "default", row
    # the same flight as naming `default`; `ideal` is another flight with its own key and seed
    keys = {}
    for profile in ("default", "ideal"):
        spec.write_text(base + f'sensors = "{profile}"\n')
        (keys[profile],) = load_study(spec).runs
    assert (keys["default"].key, keys["default"].seed) == (run.key, run.seed)
    assert keys["ideal"].key != run.key and keys["ideal"].seed != run.seed
    assert run_task(Task(0, keys["ideal"].key, "fly", keys["ideal"].args))["sensors"] == "ideal"


def test_a_flight_built_without_sensors_flies_ideal_and_its_parameter_says_so():
    from sim import load_vehicle
    from vfc.flight import Flight
    from vfc.fly import sensor_name

    params = ParamRegistry()
    assert params.get("VFC_SENSORS") == 2
    flight = Flight(load_vehicle("f450"), params)  # library use: no sensors given is perfect sensing
    assert flight.sensing is None and sensor_name(params) == "ideal"
