"""Issue 4 acceptance 1: MAVSDK (PyPI `mavsdk-grpc`, the classic asyncio API with its bundled
mavsdk_server) connects to `vfc run` on the API port 14540+N, waits for health, uploads and flies the
L mission (as MissionItems and, exactly, through mission_raw), and uses action (takeoff, goto_location,
hold, return_to_launch, land) and param get/set. Every wait is bounded with asyncio.wait_for.

Each test starts its own `vfc run --instance N` (N = 50-52) and its own mavsdk_server on a free gRPC
port; the vehicle runs at --speed 8 so the flights are short.
"""

from __future__ import annotations

import asyncio
import gc
import math
import socket
import time
from dataclasses import dataclass, field
from pathlib import Path

import pytest
from vehicle_proc import VehicleProcess

try:
    from mavsdk_grpc import System
    from mavsdk_grpc.mission import MissionItem, MissionPlan
    from mavsdk_grpc import mission_raw
    from mavsdk_grpc.param import ParamError
    from mavsdk_grpc.telemetry import FlightMode
except ImportError as exc:  # fail, never skip: the test extra installs mavsdk-grpc
    raise ImportError(f"tests/test_mavsdk_grpc.py needs PyPI 'mavsdk-grpc' (pip install mavsdk-grpc): {exc}")

from ground.missionfile import global_to_local, load

ROOT = Path(__file__).resolve().parent.parent
L_PLAN = ROOT / "missions" / "l-flight.plan"
HOME = (47.397742, 8.545594, 488.0)
NAN = float("nan")
SPEED = 8

CMD_TAKEOFF, CMD_WAYPOINT, CMD_LAND, CMD_CHANGE_SPEED = 22, 16, 21, 178


def free_tcp_port() -> int:
    s = socket.socket()
    s.bind(("127.0.0.1", 0))
    port = s.getsockname()[1]
    s.close()
    return port


# ---- the L mission as MAVSDK MissionItems --------------------------------------------------------
def mavsdk_items(mission) -> list[MissionItem]:
    """The plan's items in MAVSDK's vocabulary, flying the same path at the same cruise speed.

    MAVSDK puts "speed after this item" on a position item (it emits DO_CHANGE_SPEED after the NAV
    item), so a DO_CHANGE_SPEED of ground speed goes onto the item before it; the relative
    CONDITION_YAW is folded into the next waypoint's absolute yaw (the plan has it: 270 deg); a
    landing is vehicle_action LAND, which MAVSDK sends as a waypoint at the given altitude followed by
    NAV_LAND, so the altitude is the previous one (the descent starts at the landing point). What
    MissionItem cannot say: hold times are MAVSDK's 0.5 s (loiter_time_s would be NAV_DELAY), and the
    descent speed (DO_CHANGE_SPEED type 3) is the vehicle's MPC_LAND_SPEED. The exact items are flown
    in test_l_mission_raw_exact_items.
    """
    out: list[MissionItem] = []
    last_alt = 0.0

    def item(lat, lon, alt, yaw, action):
        return MissionItem(
            lat, lon, alt, NAN, False, NAN, NAN, MissionItem.CameraAction.NONE,
            NAN, NAN, NAN, yaw, NAN, action,
        )

    for it in mission.items:
        if it.command == CMD_TAKEOFF:
            out.append(item(it.x, it.y, it.z, NAN, MissionItem.VehicleAction.TAKEOFF))
            last_alt = it.z
        elif it.command == CMD_WAYPOINT:
            out.append(item(it.x, it.y, it.z, it.param4, MissionItem.VehicleAction.NONE))
            last_alt = it.z
        elif it.command == CMD_LAND:
            out.append(item(it.x, it.y, last_alt, NAN, MissionItem.VehicleAction.LAND))
        elif it.command == CMD_CHANGE_SPEED and int(it.param1) in (0, 1):
            out[-1].speed_m_s = it.param2
    return out


def raw_items(mission) -> list:
    """The plan's items unchanged, as MAVLink MISSION_ITEM_INT fields (current = 1 on seq 0)."""
    out = []
    for it in mission.items:
        x, y = it.to_int_fields()
        out.append(
            mission_raw.MissionItem(
                it.seq, it.frame, it.command, int(it.seq == 0), it.autocontinue,
                it.param1, it.param2, it.param3, it.param4, x, y, it.z, it.mission_type,
            )
        )
    return out


# ---- telemetry recorder -------------------------------------------------------------------------
@dataclass
class Record:
    positions: list = field(default_factory=list)  # (wall, lat, lon, abs_alt, rel_alt)
    attitudes: list = field(default_factory=list)  # (wall, roll, pitch, yaw) degrees
    batteries: list = field(default_factory=list)  # (wall, remaining_percent, voltage)
    modes: list = field(default_factory=list)  # distinct in order
    in_air: list = field(default_factory=list)  # distinct in order
    armed: list = field(default_factory=list)  # distinct in order
    velocities: list = field(default_factory=list)  # (wall, north, east, down) m/s, LOCAL_POSITION_NED
    progress: list = field(default_factory=list)  # (current, total) distinct

    def last_mode(self):
        return self.modes[-1] if self.modes else None


async def _record(drone: System, rec: Record) -> list[asyncio.Task]:
    async def positions():
        async for p in drone.telemetry.position():
            rec.positions.append(
                (time.monotonic(), p.latitude_deg, p.longitude_deg, p.absolute_altitude_m, p.relative_altitude_m)
            )

    async def attitudes():
        async for a in drone.telemetry.attitude_euler():
            rec.attitudes.append((time.monotonic(), a.roll_deg, a.pitch_deg, a.yaw_deg))

    async def batteries():
        async for b in drone.telemetry.battery():
            rec.batteries.append((time.monotonic(), b.remaining_percent, b.voltage_v))

    async def velocities():
        async for pv in drone.telemetry.position_velocity_ned():
            v = pv.velocity
            rec.velocities.append((time.monotonic(), v.north_m_s, v.east_m_s, v.down_m_s))

    def distinct(lst, value):
        if not lst or lst[-1] != value:
            lst.append(value)

    async def modes():
        async for m in drone.telemetry.flight_mode():
            distinct(rec.modes, m)

    async def in_air():
        async for v in drone.telemetry.in_air():
            distinct(rec.in_air, v)

    async def armed():
        async for v in drone.telemetry.armed():
            distinct(rec.armed, v)

    tasks = [asyncio.create_task(c()) for c in (positions, attitudes, batteries, velocities, modes, in_air, armed)]
    await asyncio.sleep(0)
    return tasks


async def until(predicate, timeout: float, what: str, step: float = 0.05) -> None:
    async def loop():
        while not predicate():
            await asyncio.sleep(step)

    try:
        await asyncio.wait_for(loop(), timeout)
    except asyncio.TimeoutError:
        raise AssertionError(f"timed out after {timeout} s waiting for {what}") from None


async def connect(instance: int) -> System:
    drone = System(port=free_tcp_port())
    try:
        await asyncio.wait_for(drone.connect(f"udpin://0.0.0.0:{14540 + instance}"), 30)
    except asyncio.TimeoutError:
        drone._stop_mavsdk_server()
        raise AssertionError("MAVSDK: connect() did not return within 30 s (no autopilot heartbeat?)") from None
    return drone


async def wait_healthy(drone: System, timeout: float = 20.0) -> None:
    async def loop():
        async for h in drone.telemetry.health():
            if h.is_global_position_ok and h.is_home_position_ok and h.is_armable:
                return h

    try:
        await asyncio.wait_for(loop(), timeout)
    except asyncio.TimeoutError:
        raise AssertionError("MAVSDK health: global position, home position and armable not all ok") from None


def run(coro, timeout: float):
    async def bounded():
        return await asyncio.wait_for(coro, timeout)

    try:
        return asyncio.run(bounded())
    finally:
        gc.collect()  # System.__del__ stops mavsdk_server; let it run now, not at interpreter exit


def distance_m(lat, lon, target) -> float:
    n, e, _ = global_to_local(HOME, lat, lon, 0.0)
    tn, te, _ = global_to_local(HOME, target[0], target[1], 0.0)
    return math.hypot(n - tn, e - te)


def check_flight_telemetry(rec: Record, mission, start_tol_m: float = 0.05, ground_tol_m: float = 0.05) -> None:
    """Telemetry is sane and changes as the vehicle flies the L. On sensors the estimate starts where the
    receiver's error puts it (start_tol_m from home), and its height on the ground is off by the estimator's
    height error (ground_tol_m: 2 x issue 8's 0.15 m RMS bound)."""
    assert rec.positions, "no position telemetry"
    rel = [p[4] for p in rec.positions]
    assert 0.9 <= max(rel) <= 1.15, f"relative altitude peak {max(rel):.3f} m, the L flies at 1 m"
    assert abs(rel[0]) < ground_tol_m and abs(rel[-1]) < ground_tol_m, f"starts/ends on the ground: {rel[0]:.3f}, {rel[-1]:.3f}"
    for _, lat, lon, amsl, r in rec.positions:
        assert abs(lat - HOME[0]) < 1e-3 and abs(lon - HOME[1]) < 1e-3, (lat, lon)
        assert abs(amsl - (HOME[2] + r)) < 0.01, f"absolute {amsl} vs home + relative {HOME[2] + r}"
    last = mission.items[-1]  # the landing point: 5 m north, 5 m west
    assert distance_m(rec.positions[-1][1], rec.positions[-1][2], (last.x, last.y)) < 0.3
    assert distance_m(rec.positions[0][1], rec.positions[0][2], HOME) < start_tol_m
    # attitude: level on the ground, small tilt in flight, heading north then west (yaw -90 / 270)
    assert rec.attitudes
    assert all(abs(a[1]) < 25 and abs(a[2]) < 25 for a in rec.attitudes), "tilt beyond 25 deg"
    yaw0, yaw1 = rec.attitudes[0][3], rec.attitudes[-1][3]
    assert abs(yaw0) < 2, f"starts facing north, yaw {yaw0:.1f}"
    assert abs((yaw1 % 360) - 270) < 3, f"ends facing west, yaw {yaw1:.1f}"
    # battery: a sane 3S pack that drains while flying
    assert rec.batteries
    pct = [b[1] for b in rec.batteries]
    volts = [b[2] for b in rec.batteries]
    assert all(0 < p <= 100 for p in pct) and all(9.0 < v < 12.7 for v in volts), (pct[:3], volts[:3])
    assert pct[-1] < pct[0], f"battery did not drop: {pct[0]} -> {pct[-1]} %"
    # modes and in_air
    assert FlightMode.MISSION in rec.modes, rec.modes
    assert True in rec.in_air and rec.in_air[-1] is False, rec.in_air
    assert rec.in_air.index(True) < len(rec.in_air) - 1
    assert rec.armed[-1] is False and True in rec.armed, rec.armed


# ---- the tests ----------------------------------------------------------------------------------
async def follow_to_disarm(plugin, rec) -> None:
    """Record mission_progress until it reaches the last item, wait for the plugin to say the mission is
    finished, then for the landing (in_air False) and the auto-disarm.

    MAVSDK's progress comes from MISSION_ITEM_REACHED and "finished" from the MISSION_CURRENT after it
    (mission_state COMPLETE; PX4 sends them in that order too), so the last progress event may come
    before MAVSDK has read the COMPLETE: poll for it rather than wait for an event that never comes."""

    async def follow():
        async for p in plugin.mission_progress():
            if not rec.progress or rec.progress[-1] != (p.current, p.total):
                rec.progress.append((p.current, p.total))
            if p.current == p.total:
                return

    try:
        await asyncio.wait_for(follow(), 60)
    except asyncio.TimeoutError:
        raise AssertionError(f"mission_progress did not reach the last item in 60 s: {rec.progress}") from None

    async def finished():
        while not await plugin.is_mission_finished():
            await asyncio.sleep(0.05)

    try:
        await asyncio.wait_for(finished(), 5)
    except asyncio.TimeoutError:
        raise AssertionError(f"progress {rec.progress[-1]} but is_mission_finished False for 5 s") from None
    await until(lambda: rec.in_air and rec.in_air[-1] is False, 20, "in_air False (landed)")
    await until(lambda: rec.armed and rec.armed[-1] is False, 10, "the auto-disarm")


@pytest.mark.parametrize("sensors", ["ideal", "default"])
def test_l_mission_as_mission_items(sensors):
    """Upload the L as MissionItems, arm, start, follow mission_progress to the end, land, auto-disarm; on
    perfect sensing and on `default` sensors (issue 8, acceptance 7: wait_healthy waits for the estimator)."""
    mission = load(L_PLAN)
    items = mavsdk_items(mission)

    async def flight():
        drone = await connect(50)
        try:
            await wait_healthy(drone)
            rec = Record()
            tasks = await _record(drone, rec)
            await until(lambda: rec.positions and rec.batteries and rec.attitudes, 5, "telemetry")
            assert rec.in_air == [] or rec.in_air[-1] is False
            await asyncio.wait_for(drone.mission.upload_mission(MissionPlan(items)), 10)
            # MAVSDK maps the download back to the same MissionItems
            back = await asyncio.wait_for(drone.mission.download_mission(), 10)
            assert len(back.mission_items) == len(items)
            for a, b in zip(items, back.mission_items):
                assert abs(a.latitude_deg - b.latitude_deg) < 1e-7 and abs(a.longitude_deg - b.longitude_deg) < 1e-7
                assert a.relative_altitude_m == pytest.approx(b.relative_altitude_m)
                assert a.vehicle_action == b.vehicle_action
            assert back.mission_items[0].speed_m_s == pytest.approx(1.358, abs=1e-4)
            await asyncio.wait_for(drone.action.arm(), 5)
            await asyncio.wait_for(drone.mission.start_mission(), 5)
            await follow_to_disarm(drone.mission, rec)
            await asyncio.sleep(0.5)  # a last position/battery sample on the ground
            for t in tasks:
                t.cancel()
            return rec
        finally:
            drone._stop_mavsdk_server()

    with VehicleProcess(50, speed=SPEED, extra=["--sensors", sensors, "--seed", "1"]):
        rec = run(flight(), 120)
    currents = [c for c, _ in rec.progress]
    assert all(t == len(items) for _, t in rec.progress), rec.progress
    assert currents == sorted(currents) and currents[-1] == len(items) and len(set(currents)) >= 3, rec.progress
    check_flight_telemetry(rec, mission, *((0.05, 0.05) if sensors == "ideal" else (3.0, 0.3)))


def test_l_mission_raw_exact_items():
    """mission_raw uploads the plan's exact items (frame 3, CONDITION_YAW, the 0.9 cm/s descent), the
    download is equal, the vehicle flies it to the end and lands slowly, then disarms."""
    mission = load(L_PLAN)
    items = raw_items(mission)

    async def flight():
        drone = await connect(51)
        try:
            await wait_healthy(drone)
            rec = Record()
            tasks = await _record(drone, rec)
            await until(lambda: rec.positions and rec.batteries and rec.attitudes, 5, "telemetry")
            await asyncio.wait_for(drone.mission_raw.upload_mission(items), 10)
            back = await asyncio.wait_for(drone.mission_raw.download_mission(), 10)
            assert len(back) == len(items)
            for a, b in zip(items, back):
                for f in ("seq", "frame", "command", "autocontinue", "x", "y", "mission_type"):
                    assert getattr(a, f) == getattr(b, f), (f, a, b)
                for f in ("param1", "param2", "param3", "param4", "z"):
                    va, vb = getattr(a, f), getattr(b, f)
                    assert (math.isnan(va) and math.isnan(vb)) or va == pytest.approx(vb, rel=1e-6), (f, a, b)
            await asyncio.wait_for(drone.action.arm(), 5)
            await asyncio.wait_for(drone.mission_raw.start_mission(), 5)
            await follow_to_disarm(drone.mission_raw, rec)
            await asyncio.sleep(0.5)
            for t in tasks:
                t.cancel()
            return rec
        finally:
            drone._stop_mavsdk_server()

    with VehicleProcess(51, speed=SPEED):
        rec = run(flight(), 120)
    assert rec.progress[-1] == (len(items), len(items)), rec.progress
    check_flight_telemetry(rec, mission)
    # the plan's own descent speed (DO_CHANGE_SPEED type 3, 0.009 m/s) was flown below 0.5 m
    low = [v[3] for v, p in _paired(rec) if 0.05 < p < 0.5]
    assert low, "no velocity samples during the final descent"
    assert max(low) < 0.02, f"descent at {max(low):.3f} m/s, the L lands at 0.009 m/s"


def _paired(rec: Record):
    """Each velocity sample with the relative altitude closest before it."""
    i = 0
    for v in rec.velocities:
        while i + 1 < len(rec.positions) and rec.positions[i + 1][0] <= v[0]:
            i += 1
        if rec.positions:
            yield v, rec.positions[i][4]


def test_actions_and_params():
    """param get/set (float, int, wrong type), takeoff -> Hold, goto_location, return_to_launch with a
    hold at once, return_to_launch to the landing at home and the auto-disarm, then takeoff and land."""
    north10 = global_lat_lon(10.0, 0.0)

    async def session():
        drone = await connect(52)
        try:
            await wait_healthy(drone)
            p = drone.param
            assert await asyncio.wait_for(p.get_param_float("MIS_TAKEOFF_ALT"), 5) == pytest.approx(2.5)
            await asyncio.wait_for(p.set_param_float("MIS_TAKEOFF_ALT", 2.0), 5)
            assert await asyncio.wait_for(p.get_param_float("MIS_TAKEOFF_ALT"), 5) == pytest.approx(2.0)
            assert await asyncio.wait_for(p.get_param_int("COM_DL_LOSS_T"), 5) == 10
            await asyncio.wait_for(p.set_param_int("COM_DL_LOSS_T", 12), 5)
            assert await asyncio.wait_for(p.get_param_int("COM_DL_LOSS_T"), 5) == 12
            assert await asyncio.wait_for(p.get_param_int("MAV_SYS_ID"), 5) == 53
            with pytest.raises(ParamError, match="WRONG_TYPE"):
                await asyncio.wait_for(p.get_param_float("COM_DL_LOSS_T"), 5)
            await asyncio.wait_for(drone.action.set_return_to_launch_altitude(3.0), 5)
            assert await asyncio.wait_for(drone.action.get_return_to_launch_altitude(), 5) == pytest.approx(3.0)
            assert await asyncio.wait_for(drone.action.get_takeoff_altitude(), 5) == pytest.approx(2.0)

            rec = Record()
            tasks = await _record(drone, rec)
            await until(lambda: rec.positions and rec.modes, 5, "telemetry")

            def rel():
                return rec.positions[-1][4]

            def at(target, tol):
                _, lat, lon, _, _ = rec.positions[-1]
                return distance_m(lat, lon, target) < tol

            # takeoff: Takeoff mode climbs to MIS_TAKEOFF_ALT, then Hold (as PX4)
            await asyncio.wait_for(drone.action.arm(), 5)
            await asyncio.wait_for(drone.action.takeoff(), 5)
            await until(lambda: rec.last_mode() == FlightMode.HOLD and abs(rel() - 2.0) < 0.1, 20, "Hold at 2 m")
            assert FlightMode.TAKEOFF in rec.modes and True in rec.in_air, (rec.modes, rec.in_air)
            # goto 10 m north (PX4 flies a reposition in Hold mode)
            await asyncio.wait_for(drone.action.goto_location(north10[0], north10[1], HOME[2] + 2.0, 0.0), 5)
            await until(lambda: at(north10, 0.1) and abs(rel() - 2.0) < 0.1, 20, "at the goto target")
            assert rec.last_mode() == FlightMode.HOLD
            # return to launch, and hold as soon as it shows: Hold brakes and stays where it is
            await asyncio.wait_for(drone.action.return_to_launch(), 5)
            await until(lambda: rec.last_mode() == FlightMode.RETURN_TO_LAUNCH, 5, "flight mode RETURN_TO_LAUNCH")
            await asyncio.wait_for(drone.action.hold(), 5)
            await until(lambda: rec.last_mode() == FlightMode.HOLD, 5, "flight mode HOLD")
            await asyncio.sleep(6 / SPEED)  # 6 s simulated: braked and holding
            _, lat, lon, _, _ = rec.positions[-1]
            away = distance_m(lat, lon, HOME)
            await asyncio.sleep(2 / SPEED)
            assert away > 8.0, f"hold stopped {away:.2f} m from home, RTL started 10 m away"
            assert abs(distance_m(rec.positions[-1][1], rec.positions[-1][2], HOME) - away) < 0.05, "not holding"
            assert rel() > 1.9 and rec.in_air[-1] is True
            # return to launch again: climbs to RTL_RETURN_ALT, flies home, lands, auto-disarms
            await asyncio.wait_for(drone.action.return_to_launch(), 5)
            await until(lambda: rel() > 2.8, 20, "the climb to RTL_RETURN_ALT 3 m")
            await until(lambda: rec.in_air[-1] is False, 60, "landed after RTL")
            assert at(HOME, 0.2), "RTL landed away from home"
            await until(lambda: rec.armed[-1] is False, 10, "the auto-disarm after RTL")
            # takeoff and land
            await asyncio.wait_for(drone.action.arm(), 5)
            await asyncio.wait_for(drone.action.takeoff(), 5)
            await until(lambda: abs(rel() - 2.0) < 0.1, 20, "takeoff to 2 m")
            await asyncio.wait_for(drone.action.land(), 5)
            await until(lambda: rec.last_mode() == FlightMode.LAND, 5, "flight mode LAND")
            await until(lambda: rec.in_air[-1] is False and abs(rel()) < 0.05, 30, "landed")
            await until(lambda: rec.armed[-1] is False, 10, "the auto-disarm after landing")
            for t in tasks:
                t.cancel()
            return rec
        finally:
            drone._stop_mavsdk_server()

    with VehicleProcess(52, speed=SPEED):
        rec = run(session(), 150)
    assert rec.in_air.count(True) == 2, rec.in_air
    assert rec.armed.count(True) == 2, rec.armed


def global_lat_lon(north: float, east: float) -> tuple[float, float]:
    from ground.missionfile import local_to_global

    lat, lon, _ = local_to_global(HOME, north, east, 0.0)
    return lat, lon
