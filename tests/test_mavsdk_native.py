"""Issue 4 acceptance 1, second binding: PyPI `mavsdk` 4.x (the native ctypes binding around
libcmavsdk, no mavsdk_server): connect on the API port 14540+N, health, param get/set, arm, takeoff,
goto_location, land and the auto-disarm against `vfc run --instance 53`. Every wait is bounded."""

from __future__ import annotations

import math
import time

import pytest
from vehicle_proc import VehicleProcess

try:
    from mavsdk import ComponentType, Configuration, ConnectionResult, Mavsdk
    from mavsdk.plugins.action import Action
    from mavsdk.plugins.param import Param, ParamError
    from mavsdk.plugins.telemetry import FlightMode, Telemetry
except ImportError as exc:  # fail, never skip: the test extra installs mavsdk
    raise ImportError(f"tests/test_mavsdk_native.py needs PyPI 'mavsdk' >= 4 (pip install 'mavsdk>=4'): {exc}")

from ground.missionfile import global_to_local, local_to_global

HOME = (47.397742, 8.545594, 488.0)
INSTANCE = 53
SPEED = 8


def until(predicate, timeout: float, what: str, step: float = 0.05):
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        value = predicate()
        if value:
            return value
        time.sleep(step)
    raise AssertionError(f"timed out after {timeout} s waiting for {what}")


def test_native_binding_core_flow():
    with VehicleProcess(INSTANCE, speed=SPEED):
        mavsdk = Mavsdk(Configuration.create_with_component_type(ComponentType.GROUND_STATION))
        try:
            result = mavsdk.add_any_connection(f"udpin://0.0.0.0:{14540 + INSTANCE}")
            assert result == ConnectionResult.SUCCESS, result
            system = mavsdk.first_autopilot(15.0)
            assert system is not None, "MAVSDK native: no autopilot within 15 s"
            telemetry, action, param = Telemetry(system), Action(system), Param(system)

            def healthy():
                h = telemetry.health()
                return h.is_global_position_ok and h.is_home_position_ok and h.is_armable

            until(healthy, 15, "health: global position, home position, armable")

            # parameters: float and int, the echo confirms each set
            assert param.get_param_float("MIS_TAKEOFF_ALT") == pytest.approx(2.5)
            param.set_param_float("MIS_TAKEOFF_ALT", 1.5)
            assert param.get_param_float("MIS_TAKEOFF_ALT") == pytest.approx(1.5)
            assert param.get_param_int("NAV_DLL_ACT") == 0
            param.set_param_int("NAV_DLL_ACT", 1)
            assert param.get_param_int("NAV_DLL_ACT") == 1
            with pytest.raises(ParamError):
                param.get_param_int("NO_SUCH_PARAM")

            def rel() -> float:
                return telemetry.position().relative_altitude_m

            assert abs(rel()) < 0.05 and not telemetry.in_air() and not telemetry.armed()
            action.arm()
            until(telemetry.armed, 3, "armed")
            action.takeoff()
            until(lambda: telemetry.flight_mode() == FlightMode.HOLD and abs(rel() - 1.5) < 0.1, 20,
                  "Hold at MIS_TAKEOFF_ALT 1.5 m")
            assert telemetry.in_air()

            lat, lon, _ = local_to_global(HOME, 3.0, 4.0, 0.0)
            action.goto_location(lat, lon, HOME[2] + 2.0, 90.0)

            def arrived():
                p = telemetry.position()
                n, e, _ = global_to_local(HOME, p.latitude_deg, p.longitude_deg, 0.0)
                return math.hypot(n - 3.0, e - 4.0) < 0.1 and abs(p.relative_altitude_m - 2.0) < 0.1

            until(arrived, 20, "the goto target 3 m N, 4 m E, 2 m up")
            until(lambda: abs(telemetry.attitude_euler().yaw_deg - 90.0) < 2.0, 10, "heading 90 deg")

            action.land()
            until(lambda: telemetry.flight_mode() == FlightMode.LAND, 5, "flight mode LAND")
            until(lambda: not telemetry.in_air() and abs(rel()) < 0.05, 30, "landed")
            until(lambda: not telemetry.armed(), 10, "the auto-disarm")
            b = telemetry.battery()
            assert 0 < b.remaining_percent < 100 and 9.0 < b.voltage_v < 12.7, (b.remaining_percent, b.voltage_v)
        finally:
            mavsdk.destroy()
