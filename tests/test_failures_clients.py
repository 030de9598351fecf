"""Issue 9, acceptance 2: failure injection from real clients against `vfc run --sensors default`.

- MAVSDK (PyPI `mavsdk-grpc`, its Failure plugin): refused as Disabled-or-Denied while SYS_FAILURE_EN = 0;
  after `drone.param` sets it (and a fresh mavsdk_server, since the plugin reads it once on connecting),
  GNSS off during the L mission; MAVSDK's health shows the global position lost
  within EKF2_NOAID_TOUT of vehicle time (the GPS health bit drops when the estimator stops fusing GNSS), and
  the vehicle's position-loss failsafe lands it.
- MAVProxy: `long INJECT_FAILURE 4 1 0` is ACCEPTED once SYS_FAILURE_EN is set, the vehicle announces it, and
  MAVProxy's own view of the vehicle (`status GPS_RAW_INT`) loses the fix within 3 s of vehicle time (a silent
  receiver for GNSS_TIMEOUT_S, 1 s, then MAVProxy's polling); `long INJECT_FAILURE 4 0 0` brings the 3D fix back.
- `ground failure`: the answer in words, exit 3 on DENIED and UNSUPPORTED, 0 on ACCEPTED with --enable.
Instances 223-225; mavsdk_server on a free gRPC port.
"""

from __future__ import annotations

import asyncio
import time

import pytest
from test_mavproxy import MavProxy
from test_mavsdk_grpc import L_PLAN, connect, mavsdk_items, run, wait_healthy
from vehicle_proc import VehicleProcess

from ground.cli import main as ground
from ground.missionfile import load

from mavsdk_grpc.failure import FailureError, FailureType, FailureUnit
from mavsdk_grpc.mission import MissionPlan

SPEED = 2.0
NOAID = 5.0  # EKF2_NOAID_TOUT, s of vehicle time


def test_mavsdk_failure_plugin_turns_gnss_off_in_a_mission():
    items = mavsdk_items(load(L_PLAN))

    async def flight():
        drone = await connect(223)
        try:
            await wait_healthy(drone, 60)
            with pytest.raises(FailureError) as refused:  # SYS_FAILURE_EN = 0
                await asyncio.wait_for(drone.failure.inject(FailureUnit.SENSOR_GPS, FailureType.OFF, 0), 10)
            assert str(refused.value).startswith(("DISABLED", "DENIED")), refused.value  # MAVSDK reads the param first
            await asyncio.wait_for(drone.param.set_param_int("SYS_FAILURE_EN", 1), 10)
            assert await asyncio.wait_for(drone.param.get_param_int("SYS_FAILURE_EN"), 10) == 1
            # MAVSDK's Failure plugin reads SYS_FAILURE_EN once, when it connects (PX4 needs a reboot for
            # it): connect a fresh mavsdk_server, as a user does after setting it; vfc applies it at once
            drone._stop_mavsdk_server()
            drone = await connect(223)
            await wait_healthy(drone, 30)
            await asyncio.wait_for(drone.mission.upload_mission(MissionPlan(items)), 10)
            await asyncio.wait_for(drone.action.arm(), 10)
            await asyncio.wait_for(drone.mission.start_mission(), 10)

            async def airborne():
                async for p in drone.telemetry.position():
                    if p.relative_altitude_m > 0.8:
                        return

            await asyncio.wait_for(airborne(), 30)
            await asyncio.wait_for(drone.failure.inject(FailureUnit.SENSOR_GPS, FailureType.OFF, 0), 10)
            t0 = time.monotonic()

            async def lost():
                async for h in drone.telemetry.health():
                    if not h.is_global_position_ok:
                        return time.monotonic()

            t_lost = await asyncio.wait_for(lost(), 30)

            async def landed():
                async for a in drone.telemetry.armed():
                    if not a:
                        return

            await asyncio.wait_for(landed(), 60)
            return (t_lost - t0) * SPEED
        finally:
            drone._stop_mavsdk_server()

    with VehicleProcess(223, speed=SPEED, extra=["--sensors", "default"]) as vehicle:
        detect = run(flight(), 180)
        out = vehicle.stop()
    print(f"MAVSDK: global position lost {detect:.2f} s (vehicle time) after the injection")
    assert 0.0 < detect <= NOAID, detect
    assert "Traceback" not in out


def _poll_status(mp: MavProxy, pattern: str, timeout: float) -> float:
    """Ask MAVProxy `status GPS_RAW_INT` every 0.25 s until its last GPS_RAW_INT matches; the wall time taken."""
    t0 = time.monotonic()
    while True:
        mark = mp.send("status GPS_RAW_INT")
        try:
            mp.wait(pattern, 0.25, mark)
            return time.monotonic() - t0
        except AssertionError:
            if time.monotonic() - t0 > timeout:
                raise


def test_mavproxy_long_inject_failure(tmp_path):
    with VehicleProcess(224, speed=SPEED, extra=["--sensors", "default"]) as vehicle:
        mp = MavProxy(vehicle.url, tmp_path)
        try:
            mp.wait(r"online system 225\b", 30)
            mark = mp.send("long INJECT_FAILURE 4 1 0")
            mp.wait(r"Got COMMAND_ACK: INJECT_FAILURE: DENIED", 10, mark)
            mark = mp.send("param fetch SYS_FAILURE_EN")  # MAVProxy sets only parameters it has seen
            mp.wait(r"SYS_FAILURE_EN = 0", 10, mark)
            mp.send("param set SYS_FAILURE_EN 1")
            time.sleep(1.0)  # MAVProxy prints nothing for a set; ask for the value the vehicle echoed
            mark = mp.send("param show SYS_FAILURE_EN")
            mp.wait(r"SYS_FAILURE_EN\s+1\b", 10, mark)
            mark = mp.send("long INJECT_FAILURE 4 1 0")
            mp.wait(r"Got COMMAND_ACK: INJECT_FAILURE: ACCEPTED", 10, mark)
            mp.wait(r"Failure injected: gps off", 10, mark)
            lost = _poll_status(mp, r"GPS_RAW_INT \{.*fix_type : 0,.*satellites_visible : 0\b", 10)
            mark = mp.send("long INJECT_FAILURE 4 0 0")
            mp.wait(r"Got COMMAND_ACK: INJECT_FAILURE: ACCEPTED", 10, mark)
            back = _poll_status(mp, r"GPS_RAW_INT \{.*fix_type : [3-6],", 10)
            print(f"MAVProxy: fix lost {lost * SPEED:.2f} s, back {back * SPEED:.2f} s (vehicle time)")
            assert lost * SPEED < 3.0  # 1 s of silence, 0.2 s between GPS_RAW_INT, and the polling (<= 0.5 s wall)
            mark = mp.send("long INJECT_FAILURE 105 1 0")
            mp.wait(r"Got COMMAND_ACK: INJECT_FAILURE: UNSUPPORTED", 10, mark)
        finally:
            mp.stop()


def test_ground_failure_answers_in_words_with_exit_codes(capsys):
    with VehicleProcess(225, speed=SPEED, extra=["--sensors", "default"]) as vehicle:
        url = ["--url", vehicle.url, "--timeout", "20"]
        assert ground(["failure", "gps", "off", *url]) == 3
        err = capsys.readouterr().err
        assert "gps off: refused" in err and "DENIED" in err and "SYS_FAILURE_EN" in err, err
        assert ground(["failure", "gps", "off", "--enable", *url]) == 0
        assert "gps off: accepted" in capsys.readouterr().out
        assert ground(["failure", "gps", "ok", *url]) == 0
        assert ground(["failure", "rc_signal", "off", *url]) == 3
        assert "UNSUPPORTED" in capsys.readouterr().err
        assert ground(["failure", "motor", "off", "--instance", "9", *url]) == 3
        assert ground(["failure", "nosuch", "off", *url]) == 2
