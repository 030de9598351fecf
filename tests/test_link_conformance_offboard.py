"""Issue 13, acceptance 4: Offboard set-points in the body and offset frames.

* MAVSDK (mavsdk-grpc, its own mavsdk_server on a free gRPC port) against `vfc run --instance 124`: with the
  vehicle facing east, `offboard.set_velocity_body(1 m/s forward)` starts Offboard and flies 1 m/s east.
* pymavlink against `vfc run --instance 125` facing east: one LOCAL_OFFSET_NED, BODY_OFFSET_NED and BODY_FRD
  position set-point each lands the vehicle at its position when the set-point arrived plus the offset
  (rotated by the heading in the body frames); BODY_NED positions are local NED (common.xml) while its
  velocity is rotated. COM_OF_LOSS_T is raised to 30 s so one set-point can be flown out without a stream.
"""

from __future__ import annotations

import asyncio
import math
import time

from test_link_control import OFFBOARD, accepted, local, set_mode, set_param, stream, takeoff, wait_mode
from test_link_support import HOME, Gcs, Vehicle, mav, offset
from test_mavsdk_grpc import Record, _record, connect, run, until, wait_healthy
from vehicle_proc import VehicleProcess

from ground.missionfile import local_to_global

NAN = math.nan
POS_ONLY = 0x0DF8  # position used; velocity, acceleration and yaw rate ignored; yaw used
VEL_ONLY = 0x0DC7  # velocity used; position, acceleration and yaw rate ignored; yaw used


def test_mavsdk_set_velocity_body_starts_offboard_and_flies_the_body_velocity():
    from mavsdk_grpc.offboard import VelocityBodyYawspeed
    from mavsdk_grpc.telemetry import FlightMode

    async def flight():
        drone = await connect(124)
        try:
            await wait_healthy(drone)
            rec = Record()
            tasks = await _record(drone, rec)
            await drone.telemetry.set_rate_position_velocity_ned(10.0)
            await drone.action.set_takeoff_altitude(3.0)
            await asyncio.wait_for(drone.action.arm(), 5)
            await asyncio.wait_for(drone.action.takeoff(), 5)
            await until(lambda: rec.positions and abs(rec.positions[-1][4] - 3.0) < 0.1, 20, "3 m up")
            lat, lon, _ = local_to_global(HOME, 0.0, 0.0, 0.0)
            await asyncio.wait_for(drone.action.goto_location(lat, lon, HOME[2] + 3.0, 90.0), 5)
            await until(lambda: rec.attitudes and abs(rec.attitudes[-1][3] - 90.0) < 1.0, 20, "facing east")
            await drone.offboard.set_velocity_body(VelocityBodyYawspeed(0.0, 0.0, 0.0, 0.0))
            await asyncio.wait_for(drone.offboard.start(), 5)
            await until(lambda: rec.last_mode() == FlightMode.OFFBOARD, 5, "flight mode OFFBOARD")
            await drone.offboard.set_velocity_body(VelocityBodyYawspeed(1.0, 0.0, 0.0, 0.0))
            await asyncio.sleep(3.0)  # 24 s of flight at --speed 8
            window = [v for v in rec.velocities if v[0] > time.monotonic() - 1.0]
            await drone.offboard.set_velocity_body(VelocityBodyYawspeed(0.0, 0.0, 0.0, 0.0))
            await drone.offboard.stop()
            for t in tasks:
                t.cancel()
            return rec, window
        finally:
            drone._stop_mavsdk_server()

    with VehicleProcess(124, speed=8):
        rec, window = run(flight(), 120)
    assert FlightMode.OFFBOARD in rec.modes, rec.modes
    assert len(window) >= 5, window
    for _, vn, ve, vd in window:
        assert abs(ve - 1.0) < 0.05 and abs(vn) < 0.05 and abs(vd) < 0.05, (vn, ve, vd)
    assert abs(rec.attitudes[-1][3] - 90.0) < 2.0, rec.attitudes[-1]


def test_offset_and_body_frames_land_where_the_offset_says():
    gcs = Gcs()
    vehicle = Vehicle(125, gcs.port, speed="5")
    s = vehicle.sysid
    try:
        gcs.wait_vehicle(s)
        set_param(gcs, s, "COM_OF_LOSS_T", 30.0)
        accepted(gcs, s, mav.MAV_CMD_SET_MESSAGE_INTERVAL, mav.MAVLINK_MSG_ID_LOCAL_POSITION_NED, 5e4)
        takeoff(gcs, s, 3.0)
        lat, lon = offset(0.0, 0.0)
        accepted(gcs, s, mav.MAV_CMD_DO_REPOSITION, -1, 0, 0, math.pi / 2, lat, lon, HOME[2] + 3.0)
        gcs.pump(3.0)

        def sp(frame, x, y, z, vx=0.0, vy=0.0, vz=0.0, mask=POS_ONLY):
            return mav.MAVLink_set_position_target_local_ned_message(
                0, s, 1, frame, mask, x, y, z, vx, vy, vz, 0, 0, 0, math.pi / 2, 0)

        def settle(target, tol=0.05, timeout=20.0):
            end = time.monotonic() + timeout
            while time.monotonic() < end:
                gcs.pump(0.1)
                m = local(gcs, s)
                if max(abs(m.x - target[0]), abs(m.y - target[1]), abs(m.z - target[2])) < tol and \
                        math.hypot(m.vx, m.vy) + abs(m.vz) < 0.05:
                    return
            m = local(gcs, s)
            raise AssertionError(f"not at {target}: at {(m.x, m.y, m.z)}")

        here = local(gcs, s)
        start = (here.x, here.y, here.z)
        stream(gcs, lambda: sp(mav.MAV_FRAME_LOCAL_NED, *start), 0.5)
        assert set_mode(gcs, s, 6) == mav.MAV_RESULT_ACCEPTED
        wait_mode(gcs, s, OFFBOARD, 3, since=0)
        settle(start)

        # facing east (yaw 90 deg): body forward is east, body right is south
        cases = [
            (mav.MAV_FRAME_LOCAL_OFFSET_NED, (4.0, 2.0, -1.0), (4.0, 2.0, -1.0)),
            (mav.MAV_FRAME_BODY_OFFSET_NED, (3.0, 1.0, 0.5), (-1.0, 3.0, 0.5)),
            (mav.MAV_FRAME_BODY_FRD, (-2.0, -2.0, 0.0), (2.0, -2.0, 0.0)),
        ]
        for frame, off, ned in cases:
            m = local(gcs, s)
            before = (m.x, m.y, m.z)
            gcs.send(sp(frame, *off))
            target = tuple(b + d for b, d in zip(before, ned))
            settle(target)

        # BODY_NED: the position is local NED, the velocity forward/right/down
        m = local(gcs, s)
        gcs.send(sp(mav.MAV_FRAME_BODY_NED, 1.0, 2.0, -4.0))
        settle((1.0, 2.0, -4.0))
        since = gcs.mark()
        stream(gcs, lambda: sp(mav.MAV_FRAME_BODY_NED, NAN, NAN, NAN, 0.5, 0.0, 0.0, mask=VEL_ONLY), 2.0)
        v = [(m.vx, m.vy) for m in gcs.messages("LOCAL_POSITION_NED", since, s)][-5:]
        assert all(abs(vx) < 0.05 and abs(vy - 0.5) < 0.05 for vx, vy in v), v
        m = local(gcs, s)
        assert abs(m.x - 1.0) < 0.3 and m.y > 5.0, (m.x, m.y)  # velocity control: x drifts a little
    finally:
        vehicle.stop()
        gcs.close()
    assert vehicle.proc.returncode == 0 and "Traceback" not in vehicle.stderr
