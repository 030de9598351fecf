"""Issue 13, acceptance 2: MAVLink 2 signing cannot be poisoned.

`vfc run --signing-key` (instances 121, 122) and pymavlink ground stations on real UDP sockets:
* a forged frame with a far-future timestamp (before and after the station's first frame) does not lock out
  the key-holding station: its next signed command is answered;
* unsigned GCS heartbeats from a station without the key do not hold off the data-link-loss failsafe;
* a signed frame captured on the GCS link is refused on the API link (one stream table for the vehicle);
* the vehicle's signing timestamps follow the wall clock, so a key-holding station that starts listening after
  5 minutes of silence accepts its frames (vfc's own Link and Signing on a real socket, with the wall clock
  moved 5 minutes on instead of waiting them out).
"""

from __future__ import annotations

import os
import socket
import struct
import time

import pytest
from test_link_control import RETURN, set_param, takeoff, wait_mode
from test_link_support import Gcs, Vehicle, mav

from vfc.link.connection import SIGNING_EPOCH, Link, Signing


def wall_stamp() -> int:
    return int((time.time() - SIGNING_EPOCH) * 1e5)


def sign(gcs: Gcs, key: bytes) -> None:
    s = gcs.mav.signing
    s.secret_key, s.sign_outgoing, s.link_id, s.timestamp = key, True, 0, wall_stamp()


def forged(sysid: int, target: int, stamp: int) -> bytes:
    """A REQUEST_MESSAGE from the station's own (link 0, 255, 190) stream, signed with a wrong key."""
    m = mav.MAVLink(None, 255, 190)
    s = m.signing
    s.secret_key, s.sign_outgoing, s.link_id, s.timestamp = os.urandom(32), True, 0, stamp
    return mav.MAVLink_command_long_message(target, 1, mav.MAV_CMD_REQUEST_MESSAGE, 0, 148, 0, 0, 0, 0, 0, 0).pack(m)


def answered(gcs: Gcs, sysid: int, timeout: float = 2.0) -> bool:
    try:
        ack, _ = gcs.command(sysid, mav.MAV_CMD_REQUEST_MESSAGE, 148, timeout=timeout)
    except AssertionError:
        return False
    return ack.result == mav.MAV_RESULT_ACCEPTED


@pytest.fixture
def key_file(tmp_path):
    key = os.urandom(32)
    path = tmp_path / "link.key"
    path.write_text(key.hex())
    return key, str(path)


def test_forged_future_frame_no_lockout_and_replay_refused_across_links(key_file):
    key, path = key_file
    gcs = Gcs(heartbeat=False)
    vehicle = Vehicle(121, gcs.port, speed="2", extra=("--signing-key", path))
    s = vehicle.sysid
    attacker = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    try:
        gcs.wait_vehicle(s, timeout=5.0)
        far = 2**48 - 10
        # poisoned before the station has ever spoken, then after
        attacker.sendto(forged(s, s, far), vehicle.addr)
        time.sleep(0.2)
        sign(gcs, key)
        assert answered(gcs, s), "the first signed command after a forged far-future frame was not answered"
        attacker.sendto(forged(s, s, far), vehicle.addr)
        attacker.sendto(forged(s, s, far), vehicle.api_addr)
        time.sleep(0.2)
        assert answered(gcs, s), "a signed command after a forged far-future frame was not answered"

        # a signed frame captured on the GCS link, replayed on the API link
        frame = mav.MAVLink_command_long_message(
            s, 1, mav.MAV_CMD_REQUEST_MESSAGE, 0, mav.MAVLINK_MSG_ID_HOME_POSITION, 0, 0, 0, 0, 0, 0
        ).pack(gcs.mav)
        since = gcs.mark()
        gcs.sock.sendto(frame, vehicle.addr)
        gcs.wait("COMMAND_ACK", lambda m: m.command == mav.MAV_CMD_REQUEST_MESSAGE, 2.0, since, s)
        since = gcs.mark()
        gcs.sock.sendto(frame, vehicle.api_addr)
        gcs.pump(1.0)
        assert not gcs.messages("COMMAND_ACK", since, s), "a replayed frame was answered on the other link"
        # the API link itself answers a fresh signed frame
        fresh = mav.MAVLink_command_long_message(
            s, 1, mav.MAV_CMD_REQUEST_MESSAGE, 0, mav.MAVLINK_MSG_ID_HOME_POSITION, 0, 0, 0, 0, 0, 0
        ).pack(gcs.mav)
        since = gcs.mark()
        gcs.sock.sendto(fresh, vehicle.api_addr)
        gcs.wait("COMMAND_ACK", lambda m: m.command == mav.MAV_CMD_REQUEST_MESSAGE, 2.0, since, s)

        # every frame the vehicle sent carries a timestamp within 1 s of the wall clock
        lags = []
        for t_rx, m in gcs.log:
            buf = m.get_msgbuf()
            assert buf[2] & mav.MAVLINK_IFLAG_SIGNED
            stamp = int.from_bytes(buf[-12:-6], "little")
            lags.append(time.time() - (time.monotonic() - t_rx) - (SIGNING_EPOCH + stamp * 1e-5))
        assert len(lags) > 100 and max(abs(v) for v in lags) < 1.0, (len(lags), min(lags), max(lags))
    finally:
        attacker.close()
        vehicle.stop()
        gcs.close()
    assert vehicle.proc.returncode == 0 and "Traceback" not in vehicle.stderr


def test_unsigned_heartbeats_do_not_hold_off_the_data_link_loss_failsafe(key_file):
    key, path = key_file
    gcs = Gcs()
    vehicle = Vehicle(122, gcs.port, speed="2", extra=("--signing-key", path))
    s = vehicle.sysid
    intruder = None
    try:
        gcs.wait("HEARTBEAT", timeout=5.0, since=0, sysid=s)
        sign(gcs, key)
        set_param(gcs, s, "COM_DL_LOSS_T", 5, "INT32")
        set_param(gcs, s, "NAV_DLL_ACT", 2, "INT32")
        ack, _ = gcs.command(s, mav.MAV_CMD_SET_MESSAGE_INTERVAL, mav.MAVLINK_MSG_ID_LOCAL_POSITION_NED, 1e5)
        assert ack.result == mav.MAV_RESULT_ACCEPTED
        takeoff(gcs, s, 2.0)
        # the real station goes quiet; a station without the key sends unsigned GCS heartbeats at 2 Hz
        # from the same system and component id
        intruder = Gcs(sysid=255, compid=190, send_to=vehicle.addr)
        since = gcs.mark()
        gcs.heartbeat = False
        t_quiet = gcs._last_hb  # the real station's last heartbeat (it sends them at 1 Hz)
        end = time.monotonic() + 9.0
        while time.monotonic() < end and not any(
            m.custom_mode == RETURN for m in gcs.messages("HEARTBEAT", since, s) if m.get_srcComponent() == 1
        ):
            intruder.send(mav.MAVLink_heartbeat_message(mav.MAV_TYPE_GCS, mav.MAV_AUTOPILOT_INVALID, 192, 0, 4, 3))
            gcs.pump(0.5)
        t_return = wait_mode(gcs, s, RETURN, 0.5, since=since)
        assert 4.5 <= t_return - t_quiet <= 7.0, t_return - t_quiet
        texts = [m.text for m in gcs.messages("STATUSTEXT", since, s)]
        assert any("Data link lost" in t for t in texts), texts
    finally:
        if intruder is not None:
            intruder.close()
        vehicle.stop()
        gcs.close()
    assert vehicle.proc.returncode == 0
    assert '"gcs_unsigned_refused": 0,' not in vehicle.stdout


def test_station_listening_after_5_minutes_of_silence_accepts_the_vehicles_frames():
    """vfc's Link with its Signing on a real UDP socket; the wall clock is moved on 5 minutes."""
    key = os.urandom(32)
    clock = [time.time()]
    station = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    station.bind(("127.0.0.1", 0))
    station.settimeout(2.0)
    link = Link("gcs", ("127.0.0.1", 0), [station.getsockname()], 1, signing=Signing(key, wall=lambda: clock[0]))
    hb = mav.MAVLink_heartbeat_message(mav.MAV_TYPE_QUADROTOR, mav.MAV_AUTOPILOT_PX4, 0, 0, 3, 3)
    try:
        for _ in range(1000):  # a busy vehicle: one timestamp step per frame would fall behind the clock
            link.send(hb)
            old = station.recvfrom(4096)[0]
        clock[0] += 300.0  # 5 minutes of silence
        link.send(hb)
        new = station.recvfrom(4096)[0]

        def fresh_station() -> mav.MAVLink:
            m = mav.MAVLink(None, 255, 190)
            m.signing.secret_key = key
            m.signing.timestamp = int((clock[0] - SIGNING_EPOCH) * 1e5)  # the station's own clock
            return m

        got = fresh_station().parse_buffer(new)
        assert got and got[0].get_type() == "HEARTBEAT" and got[0]._signed
        # the frame from before the silence is older than a minute for this station: refused
        with pytest.raises(mav.MAVError, match="Invalid signature"):
            fresh_station().parse_buffer(old)
        stamp = struct.unpack("<Q", new[-13:-6] + b"\0")[0] >> 8
        assert abs(stamp - (clock[0] - SIGNING_EPOCH) * 1e5) < 1e5  # within 1 s of the (moved) clock
    finally:
        link.close()
        station.close()
