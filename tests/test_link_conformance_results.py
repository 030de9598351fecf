"""Issue 13, acceptance 7: every command gets the MAV_RESULT the spec (or PX4, where the spec is silent) gives.

`vfc run --instance 128 --speed 8`, pymavlink on a real UDP socket:
* SET_MESSAGE_INTERVAL for HEARTBEAT: FAILED (PX4's set_message_interval), and HEARTBEAT stays at 1 Hz;
* broadcasts (target_system 0): FAILED and no effect (PX4's evaluate_target_ok), except
  REQUEST_AUTOPILOT_CAPABILITIES and REQUEST_PROTOCOL_VERSION, which are answered;
* DO_SET_MISSION_CURRENT: no mission or an item out of range FAILED (common.xml), -1 keeps the item, reset
  flag 1 turns a completed mission back to paused, a reset flag other than 0/1 DENIED;
* DO_CHANGE_SPEED: -1 (no change) and -2 (back to default) ACCEPTED, a bad speed type DENIED; in a mission
  the next leg flies 1 m/s after (1, 1.0) and MPC_XY_CRUISE's pace again after (1, -2) (instance 131);
* refusals waiting cannot fix are not TEMPORARILY_REJECTED: Mission mode without a mission and a reposition
  on the ground FAILED, a take-off altitude below home DENIED; PX4's INT32_MAX-in-COMMAND_LONG and
  NaN-as-int COMMAND_INT DENIED.
"""

from __future__ import annotations

import math
import time

from test_link_support import HOME, Gcs, Vehicle, item_int, mav, offset, upload

NAN = math.nan
R = mav


def broadcast(gcs: Gcs, sysid: int, command: int, *params: float):
    p = list(params) + [0.0] * (7 - len(params))
    since = gcs.mark()
    gcs.send(mav.MAVLink_command_long_message(0, 0, command, 0, *p))
    return gcs.wait("COMMAND_ACK", lambda m: m.command == command, 2.0, since, sysid).result


def result(gcs: Gcs, sysid: int, command: int, *params: float, **kw) -> int:
    ack, _ = gcs.command(sysid, command, *params, **kw)
    return ack.result


def mission_current(gcs: Gcs, sysid: int):
    since = gcs.mark()
    assert result(gcs, sysid, R.MAV_CMD_REQUEST_MESSAGE, R.MAVLINK_MSG_ID_MISSION_CURRENT) == R.MAV_RESULT_ACCEPTED
    return gcs.wait("MISSION_CURRENT", since=since, sysid=sysid)


def test_mav_results_are_the_specs_and_px4s():
    gcs = Gcs()
    vehicle = Vehicle(128, gcs.port, speed="8")
    s = vehicle.sysid
    try:
        gcs.wait_vehicle(s)
        # HEARTBEAT's interval cannot be changed: FAILED, and it stays at 1 Hz (wall, at --speed 8: >= 1 Hz)
        assert result(gcs, s, R.MAV_CMD_SET_MESSAGE_INTERVAL, 0, -1) == R.MAV_RESULT_FAILED
        assert result(gcs, s, R.MAV_CMD_SET_MESSAGE_INTERVAL, 0, 1e5) == R.MAV_RESULT_FAILED
        since = gcs.mark()
        gcs.pump(2.0)
        beats = [m for m in gcs.messages("HEARTBEAT", since, s) if m.get_srcComponent() == 1]
        assert 14 <= len(beats) <= 18, len(beats)  # 1 Hz of simulated time at 8x: 16 in 2 s

        # broadcasts: refused and without effect, but for the capability and protocol requests
        since = gcs.mark()
        assert broadcast(gcs, s, R.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES, 1) == R.MAV_RESULT_ACCEPTED
        gcs.wait("AUTOPILOT_VERSION", since=since, sysid=s)
        assert broadcast(gcs, s, R.MAV_CMD_REQUEST_PROTOCOL_VERSION, 1) == R.MAV_RESULT_ACCEPTED
        lat, lon = offset(5.0, 0.0)
        before = gcs.mark()
        for cmd, params in ((R.MAV_CMD_COMPONENT_ARM_DISARM, (1,)), (R.MAV_CMD_DO_SET_HOME, (0, 0, 0, 0, lat, lon)),
                            (R.MAV_CMD_RUN_PREARM_CHECKS, ()), (R.MAV_CMD_REQUEST_MESSAGE, (148,))):
            assert broadcast(gcs, s, cmd, *params) == R.MAV_RESULT_FAILED, cmd
        gcs.pump(0.6)
        hb = [m for m in gcs.messages("HEARTBEAT", before, s) if m.get_srcComponent() == 1][-1]
        assert not hb.base_mode & R.MAV_MODE_FLAG_SAFETY_ARMED
        homes = gcs.messages("HOME_POSITION", before, s)
        assert homes and all(abs(h.latitude * 1e-7 - HOME[0]) < 1e-7 for h in homes)
        assert not gcs.messages("AUTOPILOT_VERSION", before, s) and not gcs.messages("STATUSTEXT", before, s)

        # refusals that waiting cannot fix
        assert result(gcs, s, R.MAV_CMD_DO_SET_MODE, 1, 4, 4) == R.MAV_RESULT_FAILED  # Mission, no mission
        lat, lon = offset(5.0, 0.0)
        assert result(gcs, s, R.MAV_CMD_DO_REPOSITION, -1, 0, 0, NAN, lat, lon, HOME[2] + 3) == R.MAV_RESULT_FAILED
        assert result(gcs, s, R.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, NAN, NAN, NAN, HOME[2] - 5) == R.MAV_RESULT_DENIED
        big = float(2**31 - 1)
        assert result(gcs, s, R.MAV_CMD_DO_REPOSITION, -1, 0, 0, NAN, big, big, HOME[2] + 3) == R.MAV_RESULT_DENIED
        assert result(gcs, s, R.MAV_CMD_DO_REPOSITION, -1, 0, 0, NAN, use_int=True, frame=6, x=0x7FF80000,
                      y=0x7FF80000, z=3.0) == R.MAV_RESULT_DENIED

        # DO_CHANGE_SPEED: -1 no change, -2 the default; a bad speed type is DENIED
        assert result(gcs, s, R.MAV_CMD_DO_CHANGE_SPEED, 1, 2.0) == R.MAV_RESULT_ACCEPTED
        assert result(gcs, s, R.MAV_CMD_DO_CHANGE_SPEED, 1, -1) == R.MAV_RESULT_ACCEPTED
        assert result(gcs, s, R.MAV_CMD_DO_CHANGE_SPEED, 1, -2) == R.MAV_RESULT_ACCEPTED
        assert result(gcs, s, R.MAV_CMD_DO_CHANGE_SPEED, 2, -2) == R.MAV_RESULT_ACCEPTED
        assert result(gcs, s, R.MAV_CMD_DO_CHANGE_SPEED, 9, 2.0) == R.MAV_RESULT_DENIED

        # DO_SET_MISSION_CURRENT
        assert result(gcs, s, R.MAV_CMD_DO_SET_MISSION_CURRENT, 0) == R.MAV_RESULT_FAILED  # no mission
        assert result(gcs, s, R.MAV_CMD_DO_SET_MISSION_CURRENT, -1) == R.MAV_RESULT_FAILED
        lat, lon = offset(1.0, 0.0)
        items = [item_int(0, 3, R.MAV_CMD_NAV_TAKEOFF, alt=1.0, sysid=s),
                 item_int(1, 3, R.MAV_CMD_NAV_WAYPOINT, lat=lat, lon=lon, alt=1.0, sysid=s),
                 item_int(2, 3, R.MAV_CMD_NAV_LAND, lat=lat, lon=lon, sysid=s)]
        assert upload(gcs, s, items) == R.MAV_MISSION_ACCEPTED
        assert result(gcs, s, R.MAV_CMD_DO_SET_MISSION_CURRENT, 7) == R.MAV_RESULT_FAILED
        assert result(gcs, s, R.MAV_CMD_DO_SET_MISSION_CURRENT, 1, 2) == R.MAV_RESULT_DENIED
        assert result(gcs, s, R.MAV_CMD_DO_SET_MISSION_CURRENT, 1) == R.MAV_RESULT_ACCEPTED
        assert mission_current(gcs, s).seq == 1
        assert result(gcs, s, R.MAV_CMD_DO_SET_MISSION_CURRENT, -1) == R.MAV_RESULT_ACCEPTED
        assert mission_current(gcs, s).seq == 1
        assert result(gcs, s, R.MAV_CMD_DO_SET_MISSION_CURRENT, 0) == R.MAV_RESULT_ACCEPTED
        # fly it to the end: COMPLETE; then (-1, reset) makes it PAUSED without moving the current item
        assert result(gcs, s, R.MAV_CMD_COMPONENT_ARM_DISARM, 1) == R.MAV_RESULT_ACCEPTED
        assert result(gcs, s, R.MAV_CMD_MISSION_START, 0, 0) == R.MAV_RESULT_ACCEPTED
        end = time.monotonic() + 30
        while mission_current(gcs, s).mission_state != R.MISSION_STATE_COMPLETE:
            assert time.monotonic() < end, "mission not complete"
            gcs.pump(0.3)
        seq = mission_current(gcs, s).seq
        assert result(gcs, s, R.MAV_CMD_DO_SET_MISSION_CURRENT, -1, 0) == R.MAV_RESULT_ACCEPTED
        assert mission_current(gcs, s).mission_state == R.MISSION_STATE_COMPLETE
        assert result(gcs, s, R.MAV_CMD_DO_SET_MISSION_CURRENT, -1, 1) == R.MAV_RESULT_ACCEPTED
        m = mission_current(gcs, s)
        assert (m.seq, m.mission_state) == (seq, R.MISSION_STATE_PAUSED), (m.seq, m.mission_state)
    finally:
        vehicle.stop()
        gcs.close()
    assert vehicle.proc.returncode == 0 and "Traceback" not in vehicle.stderr


def test_do_change_speed_is_flown_and_minus_2_restores_the_default():
    """DO_CHANGE_SPEED during a mission: 1 m/s on the next leg, then -2: the leg after is back at
    MPC_XY_CRUISE's pace (`vfc run --instance 131 --speed 8`)."""
    gcs = Gcs()
    vehicle = Vehicle(131, gcs.port, speed="8")
    s = vehicle.sysid
    try:
        gcs.wait_vehicle(s)
        assert result(gcs, s, R.MAV_CMD_SET_MESSAGE_INTERVAL, R.MAVLINK_MSG_ID_LOCAL_POSITION_NED, 1e5) == 0
        items = [item_int(0, 3, R.MAV_CMD_NAV_TAKEOFF, alt=2.0, sysid=s)]
        for k in range(1, 4):
            lat, lon = offset(8.0 * k, 0.0)
            items.append(item_int(k, 3, R.MAV_CMD_NAV_WAYPOINT, lat=lat, lon=lon, alt=2.0, sysid=s))
        items.append(item_int(4, 3, R.MAV_CMD_NAV_LAND, lat=lat, lon=lon, sysid=s))
        assert upload(gcs, s, items) == R.MAV_MISSION_ACCEPTED
        assert result(gcs, s, R.MAV_CMD_COMPONENT_ARM_DISARM, 1) == R.MAV_RESULT_ACCEPTED
        assert result(gcs, s, R.MAV_CMD_MISSION_START, 0, 0) == R.MAV_RESULT_ACCEPTED
        peak: dict[int, float] = {}
        sent: set[int] = set()
        current = 0
        end = time.monotonic() + 40
        while current < 4:
            assert time.monotonic() < end, (current, peak)
            gcs.pump(0.05)
            mc = gcs.messages("MISSION_CURRENT", sysid=s)
            current = mc[-1].seq if mc else 0
            if current == 1 and 1 not in sent:
                sent.add(1)
                assert result(gcs, s, R.MAV_CMD_DO_CHANGE_SPEED, 1, 1.0, -1) == R.MAV_RESULT_ACCEPTED
            if current == 2 and 2 not in sent:
                sent.add(2)
                assert result(gcs, s, R.MAV_CMD_DO_CHANGE_SPEED, 1, -2, -1) == R.MAV_RESULT_ACCEPTED
            lp = gcs.messages("LOCAL_POSITION_NED", sysid=s)
            if lp:
                peak[current] = max(peak.get(current, 0.0), math.hypot(lp[-1].vx, lp[-1].vy))
        assert peak[2] <= 1.05, peak  # the leg to item 2: 1 m/s
        assert peak[3] >= 2.5, peak  # the leg to item 3: MPC_XY_CRUISE (5 m/s) again, ramps included
    finally:
        vehicle.stop()
        gcs.close()
    assert vehicle.proc.returncode == 0 and "Traceback" not in vehicle.stderr
