"""Issue 13, acceptance 8: PX4's default SYSTEM_TIME stream, the requestable messages, base_mode per mode and
EXTENDED_SYS_STATE's TAKEOFF in a mission take-off.

`vfc run --instance 129 --speed 5`, pymavlink on a real UDP socket.
"""

from __future__ import annotations

import time

from test_link_support import HOME, Gcs, Vehicle, item_int, mav, offset, upload

from vfc.link.mavlink import MSG_ID_AVAILABLE_MODES, MSG_ID_CURRENT_MODE

R = mav
CUSTOM, MANUAL, STAB, GUIDED, AUTO = 1, 64, 16, 8, 4
POSCTL, ALTCTL, HOLD, OFFBOARD = 3 << 16, 2 << 16, (4 << 16) | (3 << 24), 6 << 16


def request(gcs: Gcs, s: int, msg_id: int, name: str, param2: float = 0, count: int = 1) -> list:
    since = gcs.mark()
    ack, _ = gcs.command(s, R.MAV_CMD_REQUEST_MESSAGE, msg_id, param2)
    assert ack.result == R.MAV_RESULT_ACCEPTED, (name, ack.result)
    gcs.wait(name, since=since, sysid=s)
    gcs.pump(0.1)
    msgs = gcs.messages(name, since, s)
    assert len(msgs) >= count, (name, len(msgs))
    return msgs


def hb_after_mode(gcs: Gcs, s: int, main: int, sub: int = 0):
    ack, _ = gcs.command(s, R.MAV_CMD_DO_SET_MODE, 1, main, sub)
    assert ack.result == R.MAV_RESULT_ACCEPTED, (main, sub, ack.result)
    custom = (main << 16) | (sub << 24)
    return gcs.wait("HEARTBEAT", lambda m: m.get_srcComponent() == 1 and m.custom_mode == custom, 2.0, sysid=s)


def test_system_time_requests_base_mode_and_mission_takeoff_state():
    gcs = Gcs()
    vehicle = Vehicle(129, gcs.port, speed="5")
    s = vehicle.sysid
    try:
        gcs.wait_vehicle(s)
        # SYSTEM_TIME at 1 Hz of vehicle time, with the host's Unix time
        since = gcs.mark()
        gcs.pump(1.5)
        st = gcs.messages("SYSTEM_TIME", since, s)
        gaps = [b.time_boot_ms - a.time_boot_ms for a, b in zip(st, st[1:])]
        assert len(st) >= 6 and all(abs(g - 1000) <= 10 for g in gaps), gaps
        assert abs(st[-1].time_unix_usec * 1e-6 - time.time()) < 1.0

        # requestable messages
        fi = request(gcs, s, R.MAVLINK_MSG_ID_FLIGHT_INFORMATION, "FLIGHT_INFORMATION")[-1]
        assert fi.arming_time_utc == 0 and fi.flight_uuid != 0
        origin = request(gcs, s, R.MAVLINK_MSG_ID_GPS_GLOBAL_ORIGIN, "GPS_GLOBAL_ORIGIN")[-1]
        assert (origin.latitude, origin.longitude, origin.altitude) == (
            round(HOME[0] * 1e7), round(HOME[1] * 1e7), round(HOME[2] * 1000))
        mi = request(gcs, s, R.MAVLINK_MSG_ID_MESSAGE_INTERVAL, "MESSAGE_INTERVAL", R.MAVLINK_MSG_ID_ATTITUDE)[-1]
        assert (mi.message_id, mi.interval_us) == (R.MAVLINK_MSG_ID_ATTITUDE, 66667)
        modes = request(gcs, s, MSG_ID_AVAILABLE_MODES, "AVAILABLE_MODES", 0, count=9)
        by_name = {m.mode_name.decode() if isinstance(m.mode_name, bytes) else m.mode_name: m for m in modes}
        assert sorted(m.mode_index for m in modes) == list(range(1, 10)) and all(m.number_modes == 9 for m in modes)
        assert (by_name["Position"].custom_mode, by_name["Position"].standard_mode) == (POSCTL, 1)
        assert (by_name["Mission"].standard_mode, by_name["Return"].standard_mode, by_name["Hold"].standard_mode) \
            == (6, 5, 0)
        one = request(gcs, s, MSG_ID_AVAILABLE_MODES, "AVAILABLE_MODES", 3)
        assert [m.mode_index for m in one] == [3]
        ack, _ = gcs.command(s, R.MAV_CMD_REQUEST_MESSAGE, MSG_ID_AVAILABLE_MODES, 10)
        assert ack.result == R.MAV_RESULT_DENIED
        cm = request(gcs, s, MSG_ID_CURRENT_MODE, "CURRENT_MODE")[-1]
        assert (cm.custom_mode, cm.intended_custom_mode, cm.standard_mode) == (HOLD, HOLD, 0)

        # GET_MESSAGE_INTERVAL: the link's interval, -1 when off, 0 when vfc cannot send it
        def get_interval(msg_id: int) -> int:
            since = gcs.mark()
            ack, _ = gcs.command(s, R.MAV_CMD_GET_MESSAGE_INTERVAL, msg_id)
            assert ack.result == R.MAV_RESULT_ACCEPTED
            return gcs.wait("MESSAGE_INTERVAL", lambda m: m.message_id == msg_id, 1.0, since, s).interval_us

        assert get_interval(R.MAVLINK_MSG_ID_SYSTEM_TIME) == 1_000_000
        ack, _ = gcs.command(s, R.MAV_CMD_SET_MESSAGE_INTERVAL, R.MAVLINK_MSG_ID_ALTITUDE, -1)
        assert ack.result == R.MAV_RESULT_ACCEPTED
        assert get_interval(R.MAVLINK_MSG_ID_ALTITUDE) == -1
        assert get_interval(R.MAVLINK_MSG_ID_HEARTBEAT) == 1_000_000
        assert get_interval(12000) == 0

        # base_mode as PX4 sets it, and CURRENT_MODE sent on the change
        since = gcs.mark()
        assert hb_after_mode(gcs, s, 3).base_mode == CUSTOM | MANUAL | STAB | GUIDED
        cm = gcs.wait("CURRENT_MODE", lambda m: m.custom_mode == POSCTL, 1.0, since, s)
        assert cm.standard_mode == 1
        assert hb_after_mode(gcs, s, 2).base_mode == CUSTOM | MANUAL | STAB
        assert hb_after_mode(gcs, s, 4, 3).base_mode == CUSTOM | AUTO | GUIDED | STAB
        # DO_SET_STANDARD_MODE (262) with a standard mode from the list; one vfc lacks is DENIED
        since = gcs.mark()
        ack, _ = gcs.command(s, 262, 1)  # POSITION_HOLD
        assert ack.result == R.MAV_RESULT_ACCEPTED
        gcs.wait("HEARTBEAT", lambda m: m.get_srcComponent() == 1 and m.custom_mode == POSCTL, 2.0, since, s)
        ack, _ = gcs.command(s, 262, 3)  # CRUISE: fixed-wing only
        assert ack.result == R.MAV_RESULT_DENIED
        assert hb_after_mode(gcs, s, 4, 3).custom_mode == HOLD

        # a mission take-off: ON_GROUND -> TAKEOFF -> IN_AIR -> LANDING -> ON_GROUND
        lat, lon = offset(2.0, 0.0)
        items = [item_int(0, 3, R.MAV_CMD_NAV_TAKEOFF, alt=2.0, sysid=s),
                 item_int(1, 3, R.MAV_CMD_NAV_WAYPOINT, lat=lat, lon=lon, alt=2.0, sysid=s),
                 item_int(2, 3, R.MAV_CMD_NAV_LAND, lat=lat, lon=lon, sysid=s)]
        assert upload(gcs, s, items) == R.MAV_MISSION_ACCEPTED
        since = gcs.mark()
        assert hb_after_mode(gcs, s, 4, 4).base_mode == CUSTOM | AUTO | GUIDED | STAB
        ack, _ = gcs.command(s, R.MAV_CMD_COMPONENT_ARM_DISARM, 1)
        assert ack.result == R.MAV_RESULT_ACCEPTED
        end = time.monotonic() + 30
        seq: list[int] = []
        while not (len(seq) > 2 and seq[-1] == R.MAV_LANDED_STATE_ON_GROUND):
            assert time.monotonic() < end, seq
            gcs.pump(0.1)
            seq = []
            for m in gcs.messages("EXTENDED_SYS_STATE", since, s):
                if not seq or seq[-1] != m.landed_state:
                    seq.append(m.landed_state)
        assert seq == [R.MAV_LANDED_STATE_ON_GROUND, R.MAV_LANDED_STATE_TAKEOFF, R.MAV_LANDED_STATE_IN_AIR,
                       R.MAV_LANDED_STATE_LANDING, R.MAV_LANDED_STATE_ON_GROUND], seq
        fi = request(gcs, s, R.MAVLINK_MSG_ID_FLIGHT_INFORMATION, "FLIGHT_INFORMATION")[-1]
        assert fi.landing_time > 0
    finally:
        vehicle.stop()
        gcs.close()
    assert vehicle.proc.returncode == 0 and "Traceback" not in vehicle.stderr
