"""Issue 13, acceptance 5: mission-protocol edges as the spec and PX4's mavlink_mission.cpp handle them.

`vfc run --instance 126` and two pymavlink ground stations (sysid 255 and 254) on real UDP sockets:
* MISSION_ACK(OPERATION_CANCELLED) from the uploading station ends the upload at once: no more requests,
  and the other station's upload is accepted straight away;
* a second MISSION_COUNT after an item has arrived gets MAV_MISSION_ERROR and the upload goes on; another
  station's MISSION_COUNT mid-upload gets MAV_MISSION_ERROR; an item outside any upload, or of another
  mission type, gets MAV_MISSION_ERROR;
* the opaque ids in MISSION_ACK, MISSION_COUNT and MISSION_CURRENT are PX4's CRC32 of the plan: equal for
  the same plan uploaded again, different for another plan, per mission type, 0 once cleared.
"""

from __future__ import annotations

import struct
import time
import zlib

from test_link_support import Gcs, Vehicle, download, item_int, mav, offset, upload

ERROR = mav.MAV_MISSION_ERROR
ACCEPTED = mav.MAV_MISSION_ACCEPTED


def plan(sysid: int, north: float, n: int = 3) -> list:
    items = [item_int(0, 3, mav.MAV_CMD_NAV_TAKEOFF, alt=2.0, sysid=sysid)]
    for k in range(1, n):
        lat, lon = offset(north, 2.0 * k)
        items.append(item_int(k, 3, mav.MAV_CMD_NAV_WAYPOINT, lat=lat, lon=lon, alt=2.0, sysid=sysid))
    return items


def fence(sysid: int, radius: float) -> list:
    lat, lon = offset(0.0, 0.0)
    return [item_int(0, 3, mav.MAV_CMD_NAV_FENCE_CIRCLE_INCLUSION, p=(radius, 0, 0, 0), lat=lat, lon=lon,
                     mission_type=1, sysid=sysid)]


def px4_crc(items) -> int:
    """PX4's crc32_for_mission_item chained over MISSION_ITEM_INTs (crc32part: no inversions)."""
    crc = 0
    for m in items:
        raw = struct.pack("<BHB4fiif", m.frame, m.command, m.autocontinue, m.param1, m.param2, m.param3,
                          m.param4, m.x, m.y, m.z)
        crc = zlib.crc32(raw, crc ^ 0xFFFFFFFF) ^ 0xFFFFFFFF
    return crc


def mine(gcs: Gcs):
    return lambda m: m.target_system == gcs.mav.srcSystem


def final_ack(gcs: Gcs, sysid: int, items, mission_type: int = 0):
    since = gcs.mark()
    assert upload(gcs, sysid, items, mission_type) == ACCEPTED
    return gcs.wait("MISSION_ACK", lambda m: m.mission_type == mission_type and mine(gcs)(m), 1.0, since, sysid)


def current_ids(gcs: Gcs, sysid: int) -> tuple[int, int, int]:
    since = gcs.mark()
    ack, _ = gcs.command(sysid, mav.MAV_CMD_REQUEST_MESSAGE, mav.MAVLINK_MSG_ID_MISSION_CURRENT)
    assert ack.result == mav.MAV_RESULT_ACCEPTED
    m = gcs.wait("MISSION_CURRENT", since=since, sysid=sysid)
    return m.mission_id, m.fence_id, m.rally_points_id


def count_id(gcs: Gcs, sysid: int, mission_type: int = 0) -> int:
    since = gcs.mark()
    gcs.send(mav.MAVLink_mission_request_list_message(sysid, 1, mission_type))
    m = gcs.wait("MISSION_COUNT", lambda m: m.mission_type == mission_type, 1.0, since, sysid)
    gcs.send(mav.MAVLink_mission_ack_message(sysid, 1, ACCEPTED, mission_type))
    return m.opaque_id


def test_cancel_busy_stray_items_and_opaque_ids():
    a = Gcs(sysid=255)
    b = Gcs(sysid=254)
    vehicle = Vehicle(126, a.port, speed="2")
    s = vehicle.sysid
    try:
        a.wait_vehicle(s)
        b.send_to = vehicle.addr
        p1 = plan(s, 3.0)

        # cancel: A starts, sends item 0, cancels; nothing more is asked and B's upload is accepted at once
        since = a.mark()
        a.send(mav.MAVLink_mission_count_message(s, 1, 3, 0))
        a.wait("MISSION_REQUEST_INT", lambda m: m.seq == 0, 1.0, since, s)
        a.send(p1[0])
        a.wait("MISSION_REQUEST_INT", lambda m: m.seq == 1, 1.0, since, s)
        a.send(mav.MAVLink_mission_ack_message(s, 1, mav.MAV_MISSION_OPERATION_CANCELLED, 0))
        a.pump(0.05)
        t_cancel = a.mark()
        t0 = time.monotonic()
        assert upload(b, s, plan(s, 5.0, 2), timeout=3.0) == ACCEPTED
        assert time.monotonic() - t0 < 0.5
        a.pump(0.8)  # longer than 3 retry periods
        # (the vehicle's link sends to every peer: only what is addressed to A counts)
        to_a = [m for m in a.log[t_cancel:] if getattr(m[1], "target_system", 0) == 255]
        assert not [m for _, m in to_a if m.get_type() in ("MISSION_REQUEST_INT", "MISSION_ACK")], to_a

        # a second MISSION_COUNT once items have arrived: ERROR, and the upload goes on to ACCEPTED
        since = a.mark()
        a.send(mav.MAVLink_mission_count_message(s, 1, 3, 0))
        a.wait("MISSION_REQUEST_INT", lambda m: m.seq == 0, 1.0, since, s)
        a.send(p1[0])
        a.wait("MISSION_REQUEST_INT", lambda m: m.seq == 1, 1.0, since, s)
        a.send(mav.MAVLink_mission_count_message(s, 1, 3, 0))
        assert a.wait("MISSION_ACK", mine(a), since=since, sysid=s).type == ERROR
        # meanwhile B's MISSION_COUNT and a fence item from A are refused with ERROR too
        since_b = b.mark()
        b.send(mav.MAVLink_mission_count_message(s, 1, 2, 0))
        assert b.wait("MISSION_ACK", mine(b), since=since_b, sysid=s).type == ERROR
        since_f = a.mark()
        a.send(fence(s, 50.0)[0])
        m = a.wait("MISSION_ACK", mine(a), since=since_f, sysid=s)
        assert (m.type, m.mission_type) == (ERROR, 1)
        since = a.mark()
        a.send(p1[1])
        a.wait("MISSION_REQUEST_INT", lambda m: m.seq == 2, 1.0, since, s)
        a.send(p1[2])
        ack = a.wait("MISSION_ACK", mine(a), since=since, sysid=s)
        assert ack.type == ACCEPTED and ack.opaque_id == px4_crc(p1) != 0

        # a stray item with no upload: ERROR (after the 5 s in which a re-sent last item re-gets its ACK)
        a.pump(5.2)
        since = a.mark()
        a.send(p1[1])
        assert a.wait("MISSION_ACK", mine(a), since=since, sysid=s).type == ERROR

        # opaque ids: the same everywhere, stable for the same plan, new for a new plan, per type
        x = ack.opaque_id
        assert count_id(a, s) == x and current_ids(a, s) == (x, 0, 0)
        assert final_ack(a, s, p1).opaque_id == x
        assert current_ids(a, s) == (x, 0, 0)
        p2 = plan(s, 4.0)
        y = final_ack(a, s, p2).opaque_id
        assert y == px4_crc(p2) and y not in (0, x)
        f1 = final_ack(a, s, fence(s, 60.0), 1).opaque_id
        assert f1 == px4_crc(fence(s, 60.0)) and current_ids(a, s) == (y, f1, 0)
        assert count_id(a, s, 1) == f1 and count_id(a, s) == y
        assert [m.seq for m in download(a, s)] == [0, 1, 2]
        since = a.mark()
        a.send(mav.MAVLink_mission_clear_all_message(s, 1, mav.MAV_MISSION_TYPE_ALL))
        a.wait("MISSION_ACK", mine(a), since=since, sysid=s)
        assert current_ids(a, s) == (0, 0, 0) and count_id(a, s) == 0
    finally:
        vehicle.stop()
        a.close()
        b.close()
    assert vehicle.proc.returncode == 0 and "Traceback" not in vehicle.stderr
