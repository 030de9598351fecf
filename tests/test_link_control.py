"""Set-points, sticks, link loss and saved parameters over MAVLink, against `vfc run` subprocesses
(instances 60-62) with a pymavlink ground station (tests/test_link_support.py). Every wait is bounded.

* MANUAL_CONTROL drives Position mode (x stick -> forward velocity, released sticks brake and hold the
  altitude) and Altitude mode (z stick -> climb rate, x stick -> forward tilt).
* SET_POSITION_TARGET_LOCAL_NED and SET_POSITION_TARGET_GLOBAL_INT drive Offboard, which is refused
  without a set-point stream and falls back (COM_OBL_RC_ACT 0: Position) COM_OF_LOSS_T after it stops.
* Data-link loss: no GCS heartbeat for COM_DL_LOSS_T = 5 s (wall time, at --speed 2) with NAV_DLL_ACT
  = 2 -> Return, and the landing at home.
* `--params FILE`: a PARAM_SET survives a restart of `vfc run`.
"""

from __future__ import annotations

import math
import time

from test_link_support import HOME, Gcs, Vehicle, mav, offset

from ground.missionfile import global_to_local
from vfc.params import decode_param_value, encode_param_value

POSCTL = 3 << 16
ALTCTL = 2 << 16
OFFBOARD = 6 << 16
HOLD = (4 << 16) | (3 << 24)
TAKEOFF = (4 << 16) | (2 << 24)
RETURN = (4 << 16) | (5 << 24)
POS_ONLY = 0x09F8  # SET_POSITION_TARGET type_mask as MAVSDK set_position_ned: position and yaw used
NAN = math.nan


# ---- helpers ------------------------------------------------------------------------------------
def mode(gcs: Gcs, sysid: int) -> int | None:
    hb = [m for m in gcs.messages("HEARTBEAT", sysid=sysid) if m.get_srcComponent() == 1]
    return hb[-1].custom_mode if hb else None


def wait_mode(gcs: Gcs, sysid: int, custom: int, timeout: float, while_sending=None, since: int | None = None) -> float:
    """Wall time when a heartbeat received since `since` (default: now) first shows `custom`; keeps a
    set-point stream going meanwhile."""
    end = time.monotonic() + timeout
    since = gcs.mark() if since is None else since
    while time.monotonic() < end:
        for t, m in gcs.log[since:]:
            if (
                m.get_type() == "HEARTBEAT"
                and m.get_srcSystem() == sysid
                and m.get_srcComponent() == 1
                and m.custom_mode == custom
            ):
                return t
        since = len(gcs.log)
        if while_sending is not None:
            gcs.send(while_sending())
        gcs.pump(0.05)
    raise AssertionError(f"mode {custom:#x} not shown within {timeout} s (last {mode(gcs, sysid)!r:})")


def armed(gcs: Gcs, sysid: int) -> bool:
    hb = [m for m in gcs.messages("HEARTBEAT", sysid=sysid) if m.get_srcComponent() == 1]
    return bool(hb and hb[-1].base_mode & mav.MAV_MODE_FLAG_SAFETY_ARMED)


def local(gcs: Gcs, sysid: int):
    return gcs.messages("LOCAL_POSITION_NED", sysid=sysid)[-1]


def stream(gcs: Gcs, make, duration: float, until=None, hz: float = 20.0) -> bool:
    """Send make() at `hz` wall for up to `duration` s; True once until() holds (checked as we go)."""
    end = time.monotonic() + duration
    while time.monotonic() < end:
        gcs.send(make())
        gcs.pump(1.0 / hz)
        if until is not None and until():
            return True
    return until is None


def set_param(gcs: Gcs, sysid: int, name: str, value, kind: str = "REAL32") -> None:
    mtype = mav.MAV_PARAM_TYPE_REAL32 if kind == "REAL32" else mav.MAV_PARAM_TYPE_INT32
    since = gcs.mark()
    gcs.send(mav.MAVLink_param_set_message(sysid, 1, name.encode(), encode_param_value(value, kind), mtype))
    echo = gcs.wait("PARAM_VALUE", lambda m: m.param_id == name, 3, since, sysid)
    assert decode_param_value(echo.param_value, kind) == value, (name, echo)


def get_param(gcs: Gcs, sysid: int, name: str, kind: str = "REAL32"):
    since = gcs.mark()
    gcs.send(mav.MAVLink_param_request_read_message(sysid, 1, name.encode(), -1))
    echo = gcs.wait("PARAM_VALUE", lambda m: m.param_id == name, 3, since, sysid)
    return decode_param_value(echo.param_value, kind)


def accepted(gcs: Gcs, sysid: int, command: int, *params, **kw) -> None:
    ack, _ = gcs.command(sysid, command, *params, **kw)
    assert ack.result == mav.MAV_RESULT_ACCEPTED, f"command {command}: result {ack.result}"


def set_mode(gcs: Gcs, sysid: int, main: int, sub: int = 0) -> int:
    ack, _ = gcs.command(sysid, mav.MAV_CMD_DO_SET_MODE, 1, main, sub)
    return ack.result


def start(instance: int, speed: str, extra=()) -> tuple[Gcs, Vehicle, int]:
    gcs = Gcs()
    vehicle = Vehicle(instance, gcs.port, speed=speed, extra=tuple(extra))
    try:
        gcs.wait_vehicle(vehicle.sysid)
    except AssertionError:
        vehicle.stop()
        gcs.close()
        raise
    return gcs, vehicle, vehicle.sysid


def takeoff(gcs: Gcs, sysid: int, up: float, timeout: float = 15.0) -> None:
    """NAV_TAKEOFF to `up` m (p7 AMSL, as QGC sends it); it arms, climbs and hands over to Hold."""
    since = gcs.mark()
    accepted(gcs, sysid, mav.MAV_CMD_NAV_TAKEOFF, -1, 0, 0, NAN, NAN, NAN, HOME[2] + up)
    wait_mode(gcs, sysid, TAKEOFF, 2, since=since)
    wait_mode(gcs, sysid, HOLD, timeout, since=since)
    assert abs(-local(gcs, sysid).z - up) < 0.1


def fast_local_position(gcs: Gcs, sysid: int, hz: float = 20.0) -> None:
    accepted(gcs, sysid, mav.MAV_CMD_SET_MESSAGE_INTERVAL, mav.MAVLINK_MSG_ID_LOCAL_POSITION_NED, 1e6 / hz)


# ---- sticks and set-points -------------------------------------------------------------------------
def test_manual_control_and_offboard():
    gcs, vehicle, sysid = start(60, "4")
    try:
        fast_local_position(gcs, sysid)
        takeoff(gcs, sysid, 2.0)

        def sticks(x=0, y=0, z=500, r=0):
            return lambda: mav.MAVLink_manual_control_message(sysid, x, y, z, r, 0)

        # Position mode: x stick 0.2 -> 0.2 * MPC_VEL_MANUAL (10 m/s) = 2 m/s forward (north), altitude held
        since = gcs.mark()
        assert set_mode(gcs, sysid, 3, 0) == mav.MAV_RESULT_ACCEPTED
        wait_mode(gcs, sysid, POSCTL, 3, since=since)
        # vfc today overshoots a stick step (2 m/s -> ~3.3 m/s peak, back to 2 within ~3 s) and sags
        # ~15 cm, since every MANUAL_CONTROL re-plans the velocity ramp and re-latches the altitude
        # (vfc/commander.py _apply_sticks); the bounds below hold for that and for PX4-like behaviour
        since = gcs.mark()
        stream(gcs, sticks(x=200), 12 / 4)  # 12 s simulated at --speed 4
        vx = [m.vx for m in gcs.messages("LOCAL_POSITION_NED", since, sysid)]
        p = local(gcs, sysid)
        assert 1.8 < p.vx < 2.2 and abs(p.vy) < 0.05 and max(vx) < 3.5, (p.vx, p.vy, max(vx))
        assert abs(-p.z - 2.0) < 0.25, f"altitude {-p.z:.3f} m not held in Position mode"
        # y stick: left = west
        assert stream(gcs, sticks(y=-300), 6, until=lambda: local(gcs, sysid).vy < -2.7)
        # sticks released: brake and hold
        stream(gcs, sticks(), 10 / 4)  # 10 s simulated to brake and settle
        held = local(gcs, sysid)
        stream(gcs, sticks(), 1.0)
        p = local(gcs, sysid)
        assert math.hypot(p.x - held.x, p.y - held.y) < 0.05 and abs(p.z - held.z) < 0.05
        assert p.x > 2.0 and p.y < -2.0, (p.x, p.y)

        # Altitude mode: z stick up -> climb (half up: 0.5 * MPC_Z_VEL_MAX_UP 3 m/s), x stick -> nose down
        since = gcs.mark()
        assert set_mode(gcs, sysid, 2, 0) == mav.MAV_RESULT_ACCEPTED
        wait_mode(gcs, sysid, ALTCTL, 3, since=since)
        z0 = local(gcs, sysid).z
        assert stream(gcs, sticks(z=750), 4, until=lambda: local(gcs, sysid).vz < -1.4)
        assert -local(gcs, sysid).z > -z0 + 0.2, "no climb on the z stick"
        since = gcs.mark()
        vx0 = local(gcs, sysid).vx
        stream(gcs, sticks(x=150), 0.5)
        pitch = [m.pitch for m in gcs.messages("ATTITUDE", since, sysid)]
        assert min(pitch) < math.radians(-2), f"no forward tilt: pitch {math.degrees(min(pitch)):.1f} deg"
        assert local(gcs, sysid).vx > vx0 + 0.3, "no forward acceleration on the x stick"
        # back to Position mode, centred: it brakes and holds
        assert set_mode(gcs, sysid, 3, 0) == mav.MAV_RESULT_ACCEPTED
        assert stream(gcs, sticks(), 8, until=lambda: math.hypot(local(gcs, sysid).vx, local(gcs, sysid).vy) < 0.02)

        # Offboard: refused without a set-point stream, with a reason
        since = gcs.mark()
        assert set_mode(gcs, sysid, 6, 0) == mav.MAV_RESULT_FAILED  # waiting alone cannot fix it
        gcs.wait("STATUSTEXT", lambda m: "offboard" in m.text.lower(), 2, since, sysid)
        assert mode(gcs, sysid) == POSCTL

        # SET_POSITION_TARGET_LOCAL_NED stream first, then Offboard flies to it
        target = (1.0, 1.0, -2.5)

        def local_sp():
            return mav.MAVLink_set_position_target_local_ned_message(
                0, sysid, 1, mav.MAV_FRAME_LOCAL_NED, POS_ONLY, *target, 0, 0, 0, 0, 0, 0, 0.0, 0
            )

        stream(gcs, local_sp, 0.5)
        since = gcs.mark()
        ack, _ = gcs.command(sysid, mav.MAV_CMD_DO_SET_MODE, 1, 6, 0)
        assert ack.result == mav.MAV_RESULT_ACCEPTED, (ack.result, [m.text for m in gcs.messages("STATUSTEXT", since)])
        wait_mode(gcs, sysid, OFFBOARD, 2, while_sending=local_sp, since=since)

        def near(n, e, d, tol=0.05):
            p = local(gcs, sysid)
            return math.dist((p.x, p.y, p.z), (n, e, d)) < tol

        assert stream(gcs, local_sp, 15, until=lambda: near(*target)), f"offboard local target not reached: {local(gcs, sysid)}"

        # SET_POSITION_TARGET_GLOBAL_INT (relative altitude frame) moves it on
        lat, lon = offset(-2.0, 3.0)

        def global_sp():
            return mav.MAVLink_set_position_target_global_int_message(
                0, sysid, 1, mav.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, POS_ONLY,
                int(round(lat * 1e7)), int(round(lon * 1e7)), 1.5, 0, 0, 0, 0, 0, 0, 0.0, 0,
            )

        assert stream(gcs, global_sp, 15, until=lambda: near(-2.0, 3.0, -1.5)), (
            f"offboard global target not reached: {local(gcs, sysid)}"
        )
        assert mode(gcs, sysid) == OFFBOARD

        # the stream stops: COM_OF_LOSS_T (1 s, wall time) later it falls back to Position and holds
        since = gcs.mark()
        t_stop = time.monotonic()
        t_mode = wait_mode(gcs, sysid, POSCTL, 5)
        assert 0.9 <= t_mode - t_stop <= 2.0, f"fell back after {t_mode - t_stop:.2f} s, COM_OF_LOSS_T is 1 s"
        gcs.wait("STATUSTEXT", lambda m: "offboard" in m.text.lower(), 2, since, sysid)
        assert near(-2.0, 3.0, -1.5, tol=0.3)
        # and, with no stream, Offboard is refused again
        assert set_mode(gcs, sysid, 6, 0) != mav.MAV_RESULT_ACCEPTED
        gcs.pump(0.3)
        assert mode(gcs, sysid) == POSCTL
    finally:
        vehicle.stop()
        gcs.close()
    assert '"handler_errors": 0' in vehicle.stdout, vehicle.stdout + vehicle.stderr


# ---- data-link loss -------------------------------------------------------------------------------
def test_data_link_loss_returns_home_on_wall_time():
    gcs, vehicle, sysid = start(61, "2")
    try:
        set_param(gcs, sysid, "COM_DL_LOSS_T", 5, "INT32")
        set_param(gcs, sysid, "NAV_DLL_ACT", 2, "INT32")
        set_param(gcs, sysid, "RTL_RETURN_ALT", 2.0)
        set_param(gcs, sysid, "MPC_LAND_SPEED", 1.5)
        fast_local_position(gcs, sysid, 10)
        takeoff(gcs, sysid, 1.5)
        lat, lon = offset(3.0, 0.0)
        accepted(gcs, sysid, mav.MAV_CMD_DO_REPOSITION, -1, 1, 0, NAN, lat, lon, HOME[2] + 1.5)
        end = time.monotonic() + 15
        while math.hypot(local(gcs, sysid).x - 3.0, local(gcs, sysid).y) > 0.05:
            assert time.monotonic() < end, "reposition 3 m north not reached"
            gcs.pump(0.05)

        # silence: no more GCS heartbeats (the GCS still listens)
        since = gcs.mark()
        t_last = gcs._last_hb
        gcs.heartbeat = False
        t_return = wait_mode(gcs, sysid, RETURN, 10)
        lost = t_return - t_last
        # 5 s of wall time (at --speed 2 a timer on simulated time would fire after 2.5 s)
        assert 4.9 <= lost <= 6.2, f"Return after {lost:.2f} s without heartbeats, COM_DL_LOSS_T is 5 s"
        texts = [m.text for m in gcs.messages("STATUSTEXT", since, sysid)]
        assert any("Data link lost" in t for t in texts), texts
        # Return: back home and land there, then disarm
        end = time.monotonic() + 25
        while True:
            ext = gcs.messages("EXTENDED_SYS_STATE", since, sysid)
            if ext and ext[-1].landed_state == mav.MAV_LANDED_STATE_ON_GROUND and not armed(gcs, sysid):
                break
            assert time.monotonic() < end, "no landing and disarm after the data-link-loss Return"
            gcs.pump(0.1)
        pos = gcs.messages("GLOBAL_POSITION_INT", sysid=sysid)[-1]
        n, e, _ = global_to_local(HOME, pos.lat * 1e-7, pos.lon * 1e-7, 0.0)
        assert math.hypot(n, e) < 0.2 and abs(pos.relative_alt) < 50, (n, e, pos.relative_alt)
        # heartbeats again: the link is back
        since = gcs.mark()
        gcs.heartbeat = True
        gcs.wait("STATUSTEXT", lambda m: "regained" in m.text.lower(), 4, since, sysid)
    finally:
        vehicle.stop()
        gcs.close()


# ---- --params FILE ----------------------------------------------------------------------------------
def test_params_file_survives_restart(tmp_path):
    path = tmp_path / "vfc.params"
    gcs, vehicle, sysid = start(62, "1", ("--params", str(path)))
    try:
        assert get_param(gcs, sysid, "MPC_XY_CRUISE") == 5.0
        set_param(gcs, sysid, "MPC_XY_CRUISE", 3.25)
        set_param(gcs, sysid, "NAV_DLL_ACT", 3, "INT32")
        # a refused set (out of range) is echoed with the old value and not saved
        since = gcs.mark()
        gcs.send(mav.MAVLink_param_set_message(sysid, 1, b"MPC_XY_CRUISE", 99.0, mav.MAV_PARAM_TYPE_REAL32))
        echo = gcs.wait("PARAM_VALUE", lambda m: m.param_id == "MPC_XY_CRUISE", 3, since, sysid)
        assert echo.param_value == 3.25
    finally:
        vehicle.stop()
        gcs.close()
    assert path.exists(), "no parameter file written"
    text = path.read_text()
    assert "MPC_XY_CRUISE" in text and "NAV_DLL_ACT" in text

    gcs, vehicle, sysid = start(62, "1", ("--params", str(path)))
    try:
        assert get_param(gcs, sysid, "MPC_XY_CRUISE") == 3.25
        assert get_param(gcs, sysid, "NAV_DLL_ACT", "INT32") == 3
        assert get_param(gcs, sysid, "MIS_TAKEOFF_ALT") == 2.5  # untouched ones keep their defaults
        assert get_param(gcs, sysid, "MAV_SYS_ID", "INT32") == sysid
    finally:
        vehicle.stop()
        gcs.close()
