"""MAVSDK's health flags follow the estimator: position not ok (and not armable) until the EKF fuses GNSS."""

import asyncio
import time

from test_mavsdk_grpc import connect, run
from vehicle_proc import VehicleProcess

INSTANCE = 200
SPEED = 2.0


def test_mavsdk_health_position_flags_false_before_the_estimator_is_ready_and_true_after():
    async def session():
        drone = await connect(INSTANCE)
        seen = []
        try:
            t0 = time.monotonic()

            async def watch():
                async for h in drone.telemetry.health():
                    seen.append((time.monotonic() - t0, h))
                    if h.is_global_position_ok and h.is_local_position_ok and h.is_armable:
                        return

            await asyncio.wait_for(watch(), 40)
            await asyncio.wait_for(drone.action.arm(), 10)
        finally:
            drone._stop_mavsdk_server()
        return seen

    with VehicleProcess(INSTANCE, speed=SPEED, extra=["--sensors", "default"]):
        seen = run(session(), 60)
    # once SYS_STATUS has arrived (the sensors report calibrated), position is not ok until the EKF fuses GNSS
    early = [h for _, h in seen if h.is_gyrometer_calibration_ok and h.is_accelerometer_calibration_ok
             and not h.is_global_position_ok]
    assert early and all(not h.is_local_position_ok and not h.is_armable for h in early)
    last = seen[-1][1]
    assert last.is_global_position_ok and last.is_local_position_ok and last.is_home_position_ok and last.is_armable
