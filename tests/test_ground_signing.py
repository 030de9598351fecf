"""The ground station's own MAVLink 2 signing cannot be poisoned (the vehicle side: test_link_conformance_signing).

A signing `vfc run` (instance 240) talks to ground.Station with the same key on real UDP sockets. An attacker
without the key sends the station frames claiming the vehicle's stream: one signed with a wrong key and a
far-future timestamp (pymavlink's own check stores that timestamp before verifying the signature, which would
refuse every real frame after it), and an unsigned one. Neither is believed, and the vehicle's real frames keep
arriving afterwards.
"""

from __future__ import annotations

import os
import socket
import time

from test_link_support import Vehicle, mav
from vehicle_proc import free_udp_port

from ground.station import Station


def forged_heartbeat(sysid: int, link_id: int, key: bytes | None, stamp: int) -> bytes:
    """An 'armed' HEARTBEAT from the vehicle's (link, sysid, compid 1) stream, signed with `key` or unsigned."""
    m = mav.MAVLink(None, sysid, 1)
    if key is not None:
        s = m.signing
        s.secret_key, s.sign_outgoing, s.link_id, s.timestamp = key, True, link_id, stamp
    return m.heartbeat_encode(mav.MAV_TYPE_QUADROTOR, mav.MAV_AUTOPILOT_PX4,
                              mav.MAV_MODE_FLAG_SAFETY_ARMED | mav.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED,
                              0, mav.MAV_STATE_ACTIVE).pack(m)


def test_forged_and_unsigned_frames_neither_fool_nor_lock_out_the_signing_station(tmp_path):
    key = os.urandom(32)
    path = tmp_path / "link.key"
    path.write_text(key.hex())
    port = free_udp_port()
    link_ids: list[int] = []

    def tap(direction: str, buf: bytes, _t: float) -> None:
        if direction == "rx" and buf[2] & mav.MAVLINK_IFLAG_SIGNED:
            link_ids.append(buf[-13])

    st = Station(f"udpin:127.0.0.1:{port}", signing_key=key, on_frame=tap)
    vehicle = Vehicle(240, port, speed="2", extra=("--signing-key", str(path)))
    attacker = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    try:
        v = st.wait_vehicle(timeout=10.0, sysid=vehicle.sysid)
        assert link_ids, "the station heard no signed frame from the signing vehicle"
        link = link_ids[-1]
        for frame in (forged_heartbeat(vehicle.sysid, link, os.urandom(32), 2**48 - 10),
                      forged_heartbeat(vehicle.sysid, link, None, 0)):
            attacker.sendto(frame, ("127.0.0.1", port))
        t_forged = time.monotonic()
        st.wait_for(lambda: v.last_heartbeat > t_forged + 1.0, 5.0,
                    "the vehicle's heartbeats after the forged frames")
        assert not v.armed, "a forged or unsigned 'armed' heartbeat was believed"
        heard_after = sum(1 for _ in link_ids)
        st.pump(1.0)
        assert len(link_ids) > heard_after, "the vehicle's signed frames stopped arriving after the forged frame"
    finally:
        attacker.close()
        vehicle.stop()
        st.close()
    assert "Traceback" not in vehicle.stderr
