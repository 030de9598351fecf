"""Issue 4, acceptance 6: three instances fly at once with sysids 1-3 of their instances, each visible and
commandable on its own from one ground link (one GCS socket, as QGC's port 14550); plus MAVLink 2 signing."""

import math
import os
import tempfile
import time

from test_link_support import HOME, Gcs, Vehicle, mav

INSTANCES = (31, 32, 33)


def test_three_instances_on_one_ground_link_each_commanded_on_its_own():
    gcs = Gcs()
    vehicles = [Vehicle(n, gcs.port, speed="5") for n in INSTANCES]
    try:
        sysids = [v.sysid for v in vehicles]
        uids = set()
        for s in sysids:
            gcs.wait_vehicle(s, timeout=5.0)
            since = gcs.mark()
            ack, _ = gcs.command(s, mav.MAV_CMD_REQUEST_MESSAGE, 148)
            assert ack.result == mav.MAV_RESULT_ACCEPTED
            uids.add(gcs.wait("AUTOPILOT_VERSION", since=since, sysid=s).uid)
        assert len(uids) == 3
        # only the middle one takes off; then the others, each to its own altitude
        ack, _ = gcs.command(
            sysids[1], mav.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, math.nan, math.nan, math.nan, HOME[2] + 3
        )
        assert ack.result == mav.MAV_RESULT_ACCEPTED and ack.get_srcSystem() == sysids[1]
        gcs.wait("GLOBAL_POSITION_INT", lambda m: m.relative_alt > 2900, 10.0, sysid=sysids[1])
        for s in (sysids[0], sysids[2]):
            assert not gcs.wait("HEARTBEAT", sysid=s).base_mode & 128
            assert abs(gcs.wait("GLOBAL_POSITION_INT", sysid=s).relative_alt) < 50
        for s, alt in ((sysids[0], 2.0), (sysids[2], 4.0)):
            ack, _ = gcs.command(
                s, mav.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, math.nan, math.nan, math.nan, HOME[2] + alt
            )
            assert ack.result == mav.MAV_RESULT_ACCEPTED
        for s, alt in zip(sysids, (2.0, 3.0, 4.0)):
            gcs.wait(
                "GLOBAL_POSITION_INT", lambda m, a=alt: abs(m.relative_alt / 1000 - a) < 0.05, 10.0, sysid=s
            )
        for s in sysids:
            ack, _ = gcs.command(s, mav.MAV_CMD_NAV_LAND)
            assert ack.result == mav.MAV_RESULT_ACCEPTED
        for s in sysids:
            gcs.wait("HEARTBEAT", lambda m: not m.base_mode & 128, 20.0, sysid=s)
    finally:
        codes = [v.stop() for v in vehicles]
        gcs.close()
    assert codes == [0, 0, 0] and not any("Traceback" in v.stderr for v in vehicles)


def test_signing_refuses_unsigned_commands_and_answers_signed_ones():
    key = os.urandom(32)
    with tempfile.NamedTemporaryFile(suffix=".key", delete=False) as f:
        f.write(key.hex().encode())
    gcs = Gcs()
    vehicle = Vehicle(34, gcs.port, speed="2", extra=("--signing-key", f.name))
    try:
        hb = gcs.wait_vehicle(vehicle.sysid, timeout=5.0)
        assert hb.get_msgbuf()[2] & mav.MAVLINK_IFLAG_SIGNED
        try:
            gcs.command(vehicle.sysid, mav.MAV_CMD_REQUEST_MESSAGE, 148, timeout=1.0)
            raise AssertionError("an unsigned command was answered")
        except AssertionError as exc:
            assert "no COMMAND_ACK" in str(exc)
        s = gcs.mav.signing
        s.secret_key, s.sign_outgoing, s.link_id = key, True, 0
        s.timestamp = int((time.time() - 1420070400) * 1e5)  # 10 us units since 2015, as the spec says
        ack, _ = gcs.command(vehicle.sysid, mav.MAV_CMD_REQUEST_MESSAGE, 148)
        assert ack.result == mav.MAV_RESULT_ACCEPTED
    finally:
        vehicle.stop()
        gcs.close()
        os.unlink(f.name)
    assert '"gcs_unsigned_refused": 0' not in vehicle.stdout
