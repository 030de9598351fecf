"""Issue 13, acceptance 1: COMMAND_INT's frame is honoured or refused, never read as another frame.

One `vfc run --instance 120` at home 0 N 0 E (so x = y = 0 is a real place 10 m from where the vehicle
hovers), a pymavlink ground station on a real UDP socket. Positional commands in frames the vehicle does not
fly get COMMAND_UNSUPPORTED_MAV_FRAME (9) and change nothing; in the global frames they go where the frame
says; INT32_MAX means "here".
"""

from __future__ import annotations

import time

from test_link_support import Gcs, Vehicle, mav

from ground.missionfile import global_to_local, local_to_global

HOME = (0.0, 0.0, 50.0)
INT32_MAX = 2**31 - 1
UNSUPPORTED_MAV_FRAME = 9
HOLD = (4 << 16) | (3 << 24)


def e7(deg: float) -> int:
    return int(round(deg * 1e7))


def ned(gcs: Gcs, sysid: int) -> tuple[float, float, float]:
    m = gcs.messages("LOCAL_POSITION_NED", sysid=sysid)[-1]
    return m.x, m.y, m.z


def settle_at(gcs: Gcs, sysid: int, target, tol: float = 0.15, timeout: float = 20.0) -> tuple:
    """Wait until the vehicle is within tol of target (n, e, d) and nearly still; its position."""
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        gcs.pump(0.1)
        m = gcs.messages("LOCAL_POSITION_NED", sysid=sysid)[-1]
        err = max(abs(a - b) for a, b in zip((m.x, m.y, m.z), target))
        if err < tol and abs(m.vx) + abs(m.vy) + abs(m.vz) < 0.1:
            return m.x, m.y, m.z
    raise AssertionError(f"not at {target} within {timeout} s: at {ned(gcs, sysid)}")


def home_ne(gcs: Gcs, sysid: int) -> tuple[float, float]:
    since = gcs.mark()
    ack, _ = gcs.command(sysid, mav.MAV_CMD_REQUEST_MESSAGE, mav.MAVLINK_MSG_ID_HOME_POSITION)
    assert ack.result == mav.MAV_RESULT_ACCEPTED
    h = gcs.wait("HOME_POSITION", since=since, sysid=sysid)
    n, e, _ = global_to_local(HOME, h.latitude * 1e-7, h.longitude * 1e-7, 0.0)
    return n, e


def cmd_int(gcs: Gcs, sysid: int, command: int, frame: int, x: int, y: int, z: float, *p: float) -> int:
    ack, _ = gcs.command(sysid, command, *p, use_int=True, frame=frame, x=x, y=y, z=z)
    return ack.result


def test_command_int_frames_honoured_or_refused_and_int32_max_is_here():
    gcs = Gcs()
    vehicle = Vehicle(120, gcs.port, speed="5", extra=("--home", ",".join(str(v) for v in HOME)))
    s = vehicle.sysid
    try:
        gcs.wait_vehicle(s)
        ack, _ = gcs.command(s, mav.MAV_CMD_SET_MESSAGE_INTERVAL, mav.MAVLINK_MSG_ID_LOCAL_POSITION_NED, 5e4)
        assert ack.result == mav.MAV_RESULT_ACCEPTED

        # take-off in GLOBAL_RELATIVE_ALT_INT: z = 5 is 5 m above home, not 5 m AMSL (45 m below home)
        r = cmd_int(gcs, s, mav.MAV_CMD_NAV_TAKEOFF, mav.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
                    INT32_MAX, INT32_MAX, 5.0, -1)
        assert r == mav.MAV_RESULT_ACCEPTED
        settle_at(gcs, s, (0.0, 0.0, -5.0), timeout=25.0)

        # frames the vehicle does not fly: refused, nothing moves, home stays
        home0 = home_ne(gcs, s)
        before = ned(gcs, s)
        for frame in (mav.MAV_FRAME_LOCAL_NED, mav.MAV_FRAME_LOCAL_OFFSET_NED, mav.MAV_FRAME_BODY_NED,
                      mav.MAV_FRAME_BODY_FRD, mav.MAV_FRAME_MISSION):
            assert cmd_int(gcs, s, mav.MAV_CMD_DO_REPOSITION, frame, 100000, 0, -6.0, -1, 0, 0, 0) == \
                UNSUPPORTED_MAV_FRAME, frame
            assert cmd_int(gcs, s, mav.MAV_CMD_DO_SET_HOME, frame, 100000, 0, 0.0, 0) == UNSUPPORTED_MAV_FRAME
            assert cmd_int(gcs, s, mav.MAV_CMD_DO_ORBIT, frame, 100000, 0, -6.0, 5, 1) == UNSUPPORTED_MAV_FRAME
        gcs.pump(1.0)
        after = ned(gcs, s)
        assert max(abs(a - b) for a, b in zip(before, after)) < 0.1, (before, after)
        assert home_ne(gcs, s) == home0

        # GLOBAL_RELATIVE_ALT_INT: 12 m north, 8 m above home
        lat, lon, _ = local_to_global(HOME, 12.0, 0.0, 0.0)
        r = cmd_int(gcs, s, mav.MAV_CMD_DO_REPOSITION, mav.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, e7(lat), e7(lon),
                    8.0, -1, 0, 0, float("nan"))
        assert r == mav.MAV_RESULT_ACCEPTED
        settle_at(gcs, s, (12.0, 0.0, -8.0))

        # GLOBAL_INT: z is AMSL, so 56 m is 6 m above home; 5 m east
        lat, lon, _ = local_to_global(HOME, 12.0, 5.0, 0.0)
        r = cmd_int(gcs, s, mav.MAV_CMD_DO_REPOSITION, mav.MAV_FRAME_GLOBAL_INT, e7(lat), e7(lon),
                    HOME[2] + 6.0, -1, 0, 0, float("nan"))
        assert r == mav.MAV_RESULT_ACCEPTED
        settle_at(gcs, s, (12.0, 5.0, -6.0))

        # INT32_MAX x/y: stay here, change only the altitude (GLOBAL_RELATIVE_ALT: 4 m)
        r = cmd_int(gcs, s, mav.MAV_CMD_DO_REPOSITION, mav.MAV_FRAME_GLOBAL_RELATIVE_ALT, INT32_MAX, INT32_MAX,
                    4.0, -1, 0, 0, float("nan"))
        assert r == mav.MAV_RESULT_ACCEPTED
        settle_at(gcs, s, (12.0, 5.0, -4.0))

        # home moved in GLOBAL_INT to the vehicle's spot, then back with x = y = 0 (a position, not "unset")
        lat, lon, _ = local_to_global(HOME, 12.0, 5.0, 0.0)
        assert cmd_int(gcs, s, mav.MAV_CMD_DO_SET_HOME, mav.MAV_FRAME_GLOBAL_INT, e7(lat), e7(lon), HOME[2], 0) \
            == mav.MAV_RESULT_ACCEPTED
        n, e = home_ne(gcs, s)
        assert abs(n - 12.0) < 0.02 and abs(e - 5.0) < 0.02
        assert cmd_int(gcs, s, mav.MAV_CMD_DO_SET_HOME, mav.MAV_FRAME_GLOBAL_INT, 0, 0, HOME[2], 0) \
            == mav.MAV_RESULT_ACCEPTED
        n, e = home_ne(gcs, s)
        assert abs(n) < 0.02 and abs(e) < 0.02

        # x = y = 0 in a reposition: fly to 0 N 0 E (the take-off spot), at 5 m above home
        r = cmd_int(gcs, s, mav.MAV_CMD_DO_REPOSITION, mav.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, 0, 0, 5.0,
                    -1, 0, 0, float("nan"))
        assert r == mav.MAV_RESULT_ACCEPTED
        settle_at(gcs, s, (0.0, 0.0, -5.0))
    finally:
        vehicle.stop()
        gcs.close()
    assert vehicle.proc.returncode == 0 and "Traceback" not in vehicle.stderr
