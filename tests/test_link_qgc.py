"""Issue 4, acceptance 3: QGroundControl's connect sequence and flight commands, imitated with pymavlink
against `vfc run` (a subprocess on real UDP sockets), each step within QGC's own timeouts, no retries."""

import math
import struct

import pytest

from test_link_support import HOME, Gcs, Vehicle, download, item_int, items_equal, mav, offset, upload

INSTANCE = 26
SYS = INSTANCE + 1
QGC_ACK_TIMEOUT = 3.0  # s, Vehicle.cc
QGC_REQUEST_MESSAGE_WINDOW = 1.0  # s after the ACK
ACK_LATENCY_MAX = 0.1  # s, issue 4


@pytest.fixture(scope="module", params=["ideal", "default"])
def link(request):
    """The vehicle on perfect sensing, then on `default` sensors through the EKF (issue 8, acceptance 7)."""
    gcs = Gcs()
    vehicle = Vehicle(INSTANCE, gcs.port, speed="5", extra=("--sensors", request.param, "--seed", "1"))
    try:
        gcs.wait_vehicle(SYS, timeout=5.0)
        yield gcs, vehicle
    finally:
        rc = vehicle.stop()
        gcs.close()
        assert rc == 0, vehicle.stderr
        assert "Traceback" not in vehicle.stderr, vehicle.stderr
        assert '"handler_errors": 0' in vehicle.stdout


def _request(gcs: Gcs, msg_id: int, mtype: str):
    since = gcs.mark()
    ack, latency = gcs.command(SYS, mav.MAV_CMD_REQUEST_MESSAGE, msg_id, timeout=QGC_ACK_TIMEOUT)
    assert ack.result == mav.MAV_RESULT_ACCEPTED and latency < ACK_LATENCY_MAX
    t_ack = next(t for t, m in gcs.log[since:] if m is ack)
    msg = gcs.wait(mtype, since=since, sysid=SYS, timeout=QGC_REQUEST_MESSAGE_WINDOW)
    t_msg = next(t for t, m in gcs.log[since:] if m is msg)
    assert t_msg - t_ack < QGC_REQUEST_MESSAGE_WINDOW
    return msg


def test_heartbeat_is_a_px4_quadrotor_on_mavlink2_from_compid_1(link):
    gcs, _ = link
    hb = gcs.wait("HEARTBEAT", lambda m: m.get_srcComponent() == 1, 2.0, sysid=SYS)
    assert (hb.type, hb.autopilot) == (mav.MAV_TYPE_QUADROTOR, mav.MAV_AUTOPILOT_PX4)
    assert hb.base_mode & mav.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED and not hb.base_mode & 128
    assert hb.custom_mode == 0x03040000 and hb.system_status == mav.MAV_STATE_STANDBY
    assert all(m.get_msgbuf()[0] == 0xFD for _, m in gcs.log), "a MAVLink 1 frame was sent"


def test_autopilot_version_protocol_version_and_unsupported_requests(link):
    gcs, _ = link
    av = _request(gcs, 148, "AUTOPILOT_VERSION")
    for bit in (
        mav.MAV_PROTOCOL_CAPABILITY_MAVLINK2,
        mav.MAV_PROTOCOL_CAPABILITY_MISSION_INT,
        mav.MAV_PROTOCOL_CAPABILITY_COMMAND_INT,
        mav.MAV_PROTOCOL_CAPABILITY_MISSION_FENCE,
        mav.MAV_PROTOCOL_CAPABILITY_MISSION_RALLY,
        mav.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_BYTEWISE,
    ):
        assert av.capabilities & bit, bit
    assert not av.capabilities & mav.MAV_PROTOCOL_CAPABILITY_FTP
    assert av.flight_sw_version >> 8 >= (1 << 16) | (4 << 8) | 1 and av.uid != 0
    pv = _request(gcs, 300, "PROTOCOL_VERSION")
    assert (pv.version, pv.min_version, pv.max_version) == (200, 100, 200)
    for msg_id in (397, 395):  # COMPONENT_METADATA, COMPONENT_INFORMATION (AVAILABLE_MODES: issue 13)
        ack, latency = gcs.command(SYS, mav.MAV_CMD_REQUEST_MESSAGE, msg_id, 1)
        assert ack.result == mav.MAV_RESULT_UNSUPPORTED and latency < ACK_LATENCY_MAX
    ack, _ = gcs.command(SYS, 31000)  # an unknown command: UNSUPPORTED, never silence
    assert ack.result == mav.MAV_RESULT_UNSUPPORTED


def _wait_ready(gcs: Gcs) -> None:
    """On sensors the vehicle has a 3D fix and is armable once the estimator is ready (SYS_STATUS
    PREARM_CHECK healthy, within 10 s of sim time), as QGC shows "Ready To Fly"; at once on perfect sensing."""
    gcs.wait("SYS_STATUS", lambda m: m.onboard_control_sensors_health & mav.MAV_SYS_STATUS_PREARM_CHECK, 5.0,
             sysid=SYS)


def test_every_streamable_message_can_be_requested(link):
    gcs, _ = link
    _wait_ready(gcs)
    for msg_id, name in (
        (24, "GPS_RAW_INT"),
        (242, "HOME_POSITION"),
        (245, "EXTENDED_SYS_STATE"),
        (147, "BATTERY_STATUS"),
        (2, "SYSTEM_TIME"),
        (62, "NAV_CONTROLLER_OUTPUT"),
        (42, "MISSION_CURRENT"),
        (141, "ALTITUDE"),
        (1, "SYS_STATUS"),
    ):
        _request(gcs, msg_id, name)
    home = _request(gcs, 242, "HOME_POSITION")
    assert (home.latitude, home.longitude, home.altitude) == (
        round(HOME[0] * 1e7),
        round(HOME[1] * 1e7),
        488000,
    )
    gps = _request(gcs, 24, "GPS_RAW_INT")
    assert gps.fix_type >= 3
    status = _request(gcs, 1, "SYS_STATUS")
    for bit in (1, 2, 4, 32, mav.MAV_SYS_STATUS_PREARM_CHECK):  # MAVSDK's health checks
        assert status.onboard_control_sensors_present & bit and status.onboard_control_sensors_health & bit


def test_default_rates_hold_within_10_percent_of_px4s_in_sim_time(link):
    gcs, _ = link
    since = gcs.mark()
    gcs.pump(2.5)  # 12.5 s of sim time at speed 5
    for name, hz in (
        ("ATTITUDE", 15),
        ("ATTITUDE_QUATERNION", 10),
        ("GLOBAL_POSITION_INT", 5),
        ("VFR_HUD", 4),
    ):
        msgs = gcs.messages(name, since, SYS)
        span = (
            (msgs[-1].time_boot_ms - msgs[0].time_boot_ms) / 1000
            if hasattr(msgs[0], "time_boot_ms")
            else None
        )
        rate = (len(msgs) - 1) / span if span else len(msgs) / 12.5
        assert abs(rate - hz) <= 0.1 * hz, (name, rate)
    ack, _ = gcs.command(SYS, mav.MAV_CMD_SET_MESSAGE_INTERVAL, 30, 20000)  # ATTITUDE at 50 Hz
    assert ack.result == mav.MAV_RESULT_ACCEPTED
    gcs.pump(0.2)
    since = gcs.mark()
    gcs.pump(1.0)
    msgs = gcs.messages("ATTITUDE", since, SYS)
    rate = (len(msgs) - 1) / ((msgs[-1].time_boot_ms - msgs[0].time_boot_ms) / 1000)
    assert abs(rate - 50) <= 5, rate
    gcs.command(SYS, mav.MAV_CMD_SET_MESSAGE_INTERVAL, 30, 0)  # back to the default
    ack, _ = gcs.command(SYS, mav.MAV_CMD_SET_MESSAGE_INTERVAL, 435, 1000)
    assert ack.result == mav.MAV_RESULT_UNSUPPORTED


def test_full_parameter_download_then_every_index_by_index_and_by_name(link):
    gcs, _ = link
    since = gcs.mark()
    gcs.send(mav.MAVLink_param_request_list_message(SYS, 0))
    first = gcs.wait("PARAM_VALUE", since=since, sysid=SYS, timeout=5.0)  # QGC: first reply within 5 s
    count = first.param_count
    deadline_gaps = 3.0
    got = {}
    while len(got) < count:
        m = gcs.wait("PARAM_VALUE", since=since, sysid=SYS, timeout=deadline_gaps)
        since = next(i for i in range(len(gcs.log) - 1, -1, -1) if gcs.log[i][1] is m) + 1
        assert m.param_count == count and 0 <= m.param_index < count
        got[m.param_index] = m
    names = {m.param_id: i for i, m in got.items()}
    for required in (
        "SYS_AUTOSTART",
        "CAL_GYRO0_ID",
        "CAL_ACC0_ID",
        "CAL_MAG0_ID",
        "COM_RC_IN_MODE",
        "BAT1_N_CELLS",
        "NAV_DLL_ACT",
        "COM_DL_LOSS_T",
        "RTL_RETURN_ALT",
        "MPC_XY_VEL_MAX",
    ):
        assert required in names
    as_int = {
        n: struct.unpack("<i", struct.pack("<f", got[i].param_value))[0]
        for n, i in names.items()
        if got[i].param_type == mav.MAV_PARAM_TYPE_INT32
    }
    assert as_int["SYS_AUTOSTART"] != 0 and as_int["CAL_GYRO0_ID"] != 0 and as_int["COM_RC_IN_MODE"] == 1
    for i in range(count):
        since = gcs.mark()
        gcs.send(mav.MAVLink_param_request_read_message(SYS, 1, b"", i))
        m = gcs.wait("PARAM_VALUE", lambda m: m.param_index == i, 1.0, since, SYS)
        assert m.param_id == got[i].param_id
        since = gcs.mark()
        gcs.send(mav.MAVLink_param_request_read_message(SYS, 1, got[i].param_id.encode(), -1))
        m = gcs.wait("PARAM_VALUE", lambda m: m.param_id == got[i].param_id, 1.0, since, SYS)
        assert m.param_index == i


def test_param_set_is_echoed_and_a_refused_one_echoes_the_old_value(link):
    gcs, _ = link
    since = gcs.mark()
    gcs.send(mav.MAVLink_param_set_message(SYS, 1, b"MIS_TAKEOFF_ALT", 5.0, mav.MAV_PARAM_TYPE_REAL32))
    m = gcs.wait("PARAM_VALUE", lambda m: m.param_id == "MIS_TAKEOFF_ALT", 1.0, since, SYS)
    assert m.param_value == 5.0 and m.param_type == mav.MAV_PARAM_TYPE_REAL32
    since = gcs.mark()
    gcs.send(mav.MAVLink_param_set_message(SYS, 1, b"MIS_TAKEOFF_ALT", -50.0, mav.MAV_PARAM_TYPE_REAL32))
    m = gcs.wait("PARAM_VALUE", lambda m: m.param_id == "MIS_TAKEOFF_ALT", 1.0, since, SYS)
    assert m.param_value == 5.0
    assert gcs.wait("STATUSTEXT", lambda m: "MIS_TAKEOFF_ALT" in m.text, 1.0, since, SYS)
    since = gcs.mark()
    value = struct.unpack("<f", struct.pack("<i", 3))[0]  # INT32 byte-wise
    gcs.send(mav.MAVLink_param_set_message(SYS, 1, b"COM_DISARM_PRFLT", 10.0, mav.MAV_PARAM_TYPE_REAL32))
    gcs.send(mav.MAVLink_param_set_message(SYS, 1, b"NAV_RCL_ACT", value, mav.MAV_PARAM_TYPE_INT32))
    m = gcs.wait("PARAM_VALUE", lambda m: m.param_id == "NAV_RCL_ACT", 1.0, since, SYS)
    assert (
        m.param_type == mav.MAV_PARAM_TYPE_INT32
        and struct.unpack("<i", struct.pack("<f", m.param_value))[0] == 3
    )


def test_empty_mission_fence_and_rally_download_within_qgc_timeouts(link):
    gcs, _ = link
    for mission_type in (0, 1, 2):
        since = gcs.mark()
        gcs.send(mav.MAVLink_mission_request_list_message(SYS, 1, mission_type))
        count = gcs.wait("MISSION_COUNT", lambda m: m.mission_type == mission_type, 1.5, since, SYS)
        assert count.count == 0 and count.target_system == 255 and count.target_component == 190


def _qgc_plan(sysid: int) -> list:
    nan = math.nan
    lat1, lon1 = offset(0.0, 0.0)
    lat2, lon2 = offset(8.0, 0.0)
    lat3, lon3 = offset(8.0, 6.0)
    return [
        item_int(0, 3, 22, (0, 0, 0, nan), lat1, lon1, 5.0, sysid=sysid),
        item_int(1, 3, 16, (0, 0, 0, nan), lat2, lon2, 5.0, sysid=sysid),
        item_int(2, 2, 178, (1, 3.0, -1, 0), sysid=sysid, scale=False),
        item_int(3, 3, 16, (0, 0, 0, nan), lat3, lon3, 6.0, sysid=sysid),
    ]


def test_qgc_style_mission_fence_and_rally_upload_downloads_back_equal(link):
    gcs, _ = link
    plan = _qgc_plan(SYS)
    assert upload(gcs, SYS, plan, count_timeout=1.5) == mav.MAV_MISSION_ACCEPTED
    assert items_equal(download(gcs, SYS, 0), plan)
    lat, lon = offset(0.0, 0.0)
    fence = [item_int(0, 0, 5003, (200.0, 0, 0, 0), lat, lon, 0, 1, SYS)]
    fence += [
        item_int(1 + i, 0, 5001, (4.0, 0, 0, 0), *offset(n, e), 0, 1, SYS)
        for i, (n, e) in enumerate(((-150, -150), (150, -150), (150, 150), (-150, 150)))
    ]
    for f in fence:
        f.autocontinue = 0
    assert upload(gcs, SYS, fence, 1) == mav.MAV_MISSION_ACCEPTED
    assert items_equal(download(gcs, SYS, 1), fence)
    rally = [item_int(0, 3, 5100, (0, 0, 0, 0), *offset(-5.0, 5.0), 10.0, 2, SYS)]
    assert upload(gcs, SYS, rally, 2) == mav.MAV_MISSION_ACCEPTED
    assert items_equal(download(gcs, SYS, 2), rally)


def _landed_states(gcs: Gcs, since: int) -> list[int]:
    seq = []
    for m in gcs.messages("EXTENDED_SYS_STATE", since, SYS):
        s = {mav.MAV_LANDED_STATE_TAKEOFF: 2, mav.MAV_LANDED_STATE_LANDING: 2}.get(
            m.landed_state, m.landed_state
        )
        if not seq or seq[-1] != s:
            seq.append(s)
    return seq


def _set_mode(gcs: Gcs, custom_mode: int) -> None:
    """QGC's mode change for PX4: the SET_MODE message, validated by HEARTBEAT within 1.3 s."""
    since = gcs.mark()
    gcs.send(mav.MAVLink_set_mode_message(SYS, 1, custom_mode))
    gcs.wait("HEARTBEAT", lambda m: m.custom_mode == custom_mode, 1.3, since, SYS)


def _rel_alt(gcs: Gcs) -> float:
    return gcs.wait("GLOBAL_POSITION_INT", sysid=SYS).relative_alt / 1000


def _wait_position(gcs, cond, timeout):
    gcs.wait("GLOBAL_POSITION_INT", cond, timeout, sysid=SYS)


def test_qgc_flight_takeoff_pause_goto_mission_rtl_land_with_landed_state_sequence(link):
    gcs, _ = link
    gcs.send(mav.MAVLink_param_set_message(SYS, 1, b"RTL_RETURN_ALT", 8.0, mav.MAV_PARAM_TYPE_REAL32))
    gcs.wait("PARAM_VALUE", lambda m: m.param_id == "RTL_RETURN_ALT" and m.param_value == 8.0, 1.0, sysid=SYS)
    _wait_ready(gcs)
    since = gcs.mark()
    assert gcs.wait("EXTENDED_SYS_STATE", sysid=SYS).landed_state == mav.MAV_LANDED_STATE_ON_GROUND
    amsl = gcs.wait("GLOBAL_POSITION_INT", sysid=SYS).alt / 1000
    ack, latency = gcs.command(
        SYS, mav.MAV_CMD_NAV_TAKEOFF, -1, 0, 0, math.nan, math.nan, math.nan, amsl + 4.0
    )
    assert ack.result == mav.MAV_RESULT_ACCEPTED and latency < ACK_LATENCY_MAX
    ack, _ = gcs.command(SYS, mav.MAV_CMD_COMPONENT_ARM_DISARM, 1)  # QGC arms after the takeoff ACK
    assert ack.result == mav.MAV_RESULT_ACCEPTED
    gcs.wait("HEARTBEAT", lambda m: m.base_mode & 128, 1.5, sysid=SYS)
    _wait_position(gcs, lambda m: m.relative_alt > 3800, 10.0)
    nan = math.nan
    ack, _ = gcs.command(SYS, mav.MAV_CMD_DO_REPOSITION, -1, 1, 0, nan, nan, nan, nan)  # pause
    assert ack.result == mav.MAV_RESULT_ACCEPTED
    ack, _ = gcs.command(SYS, mav.MAV_CMD_DO_REPOSITION, -1, 1, 0, nan, nan, nan, HOME[2] + 5.0)  # change alt
    assert ack.result == mav.MAV_RESULT_ACCEPTED
    gcs.wait("HEARTBEAT", lambda m: m.custom_mode == 0x03040000, 1.5, sysid=SYS)
    lat, lon = offset(5.0, 0.0)
    ack, _ = gcs.command(
        SYS,
        mav.MAV_CMD_DO_REPOSITION,
        -1,
        1,
        0,
        nan,
        use_int=True,
        frame=0,
        x=round(lat * 1e7),
        y=round(lon * 1e7),
        z=HOME[2] + 5.0,
    )  # go to (click on the map)
    assert ack.result == mav.MAV_RESULT_ACCEPTED
    _wait_position(
        gcs, lambda m: abs(m.lat - round(lat * 1e7)) < 30 and abs(m.relative_alt - 5000) < 300, 10.0
    )
    _set_mode(gcs, 0x04040000)  # Mission
    reached = gcs.wait("MISSION_ITEM_REACHED", lambda m: m.seq == 3, 30.0, sysid=SYS)
    assert reached
    gcs.wait("MISSION_CURRENT", lambda m: m.mission_state == mav.MISSION_STATE_COMPLETE, 3.0, sysid=SYS)
    _set_mode(gcs, 0x05040000)  # Return
    _wait_position(
        gcs, lambda m: abs(m.lat - round(HOME[0] * 1e7)) < 20 and abs(m.lon - round(HOME[1] * 1e7)) < 30, 20.0
    )
    _set_mode(gcs, 0x06040000)  # Land
    gcs.wait(
        "EXTENDED_SYS_STATE", lambda m: m.landed_state == mav.MAV_LANDED_STATE_ON_GROUND, 20.0, sysid=SYS
    )
    gcs.wait(
        "HEARTBEAT", lambda m: not m.base_mode & 128, 3.0, sysid=SYS
    )  # auto-disarm (COM_DISARM_LAND 2 s)
    assert _landed_states(gcs, since) == [1, 2, 1]
    texts = [m.text for m in gcs.messages("STATUSTEXT", since, SYS)]
    assert "Armed" in texts and any("Disarmed" in t for t in texts)
