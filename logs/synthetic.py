"""A deterministic fake flight as real MAVLink 2 traffic, for the tests and the benchmark.

A PX4-like quadcopter (sysid 1, compid 1) takes off to 10 m, flies a 20 m square at 3 m/s for as long as
asked, and lands (the last 0.2 m at 0.8 cm/s), streaming at realistic rates: HEARTBEAT 1 Hz, ATTITUDE
50 Hz, LOCAL_POSITION_NED 30 Hz, GLOBAL_POSITION_INT 10 Hz, SYS_STATUS, BATTERY_STATUS, EXTENDED_SYS_STATE
2 Hz, STATUSTEXT, NAMED_VALUE_FLOAT with NaN; a parameter and a mission download answered at the start;
a signed companion computer (1/191) and a MAVLink 1 SiK radio (51/68). The ground station (255/190)
sends its heartbeat and the download requests (direction tx).
"""

from __future__ import annotations

import json
import math
import os
from dataclasses import dataclass

os.environ["MAVLINK20"] = "1"

from pymavlink.dialects.v20 import common as mav

from . import params as param_codec
from .geodesy import reproject

HOME = (47.397742, 8.545594, 488.0)
SIDE_M, SPEED, ALT = 20.0, 3.0, 10.0
PARAMS: dict[str, tuple[float | int, int]] = {
    "BAT1_CAPACITY": (1500.0, 9), "BAT1_N_CELLS": (3, 6), "BAT1_V_CHARGED": (4.05, 9), "BAT1_V_EMPTY": (3.5, 9),
    "BAT1_SOURCE": (0, 6), "SYS_AUTOSTART": (4001, 6), "CAL_GYRO0_ID": (1310988, 6), "CAL_ACC0_ID": (1310988, 6),
    "CAL_MAG0_ID": (197388, 6), "COM_RC_IN_MODE": (1, 6), "MPC_XY_VEL_MAX": (12.0, 9), "MPC_LAND_SPEED": (0.7, 9),
    "MPC_XY_P": (0.95, 9), "MC_ROLL_P": (6.5, 9), "NAV_DLL_ACT": (0, 6), "RTL_RETURN_ALT": (30.0, 9),
}
BATTERY_J = 1.5 * 3600 * 11.1


@dataclass(frozen=True)
class Datagram:
    t_ns: int
    direction: str  # "rx": from the vehicle side, "tx": from the ground station
    data: bytes


def _square_corners() -> list[tuple[float, float]]:
    return [(0.0, 0.0), (SIDE_M, 0.0), (SIDE_M, SIDE_M), (0.0, SIDE_M), (0.0, 0.0)]


def _global(north: float, east: float) -> tuple[float, float]:
    return reproject(HOME[0], HOME[1], north, east)


def plan_text() -> str:
    """The square mission as a QGC .plan."""
    def item(seq: int, cmd: int, n: float, e: float, alt: float) -> dict:
        lat, lon = _global(n, e)
        return {"type": "SimpleItem", "command": cmd, "frame": mav.MAV_FRAME_GLOBAL_RELATIVE_ALT,
                "autoContinue": True, "doJumpId": seq + 1, "params": [0, 0, 0, None, lat, lon, alt]}
    corners = _square_corners()
    items = [item(0, mav.MAV_CMD_NAV_TAKEOFF, 0, 0, ALT)] + [
        item(i + 1, mav.MAV_CMD_NAV_WAYPOINT, n, e, ALT) for i, (n, e) in enumerate(corners[1:])]
    items.append(item(len(items), mav.MAV_CMD_NAV_LAND, 0, 0, 0))
    return json.dumps({"fileType": "Plan", "version": 1, "groundStation": "QGroundControl",
                       "mission": {"version": 2, "firmwareType": 12, "vehicleType": 2, "cruiseSpeed": 15,
                                   "hoverSpeed": SPEED, "plannedHomePosition": list(HOME), "items": items},
                       "geoFence": {"version": 2, "circles": [], "polygons": []},
                       "rallyPoints": {"version": 2, "points": []}}, indent=2)


class _State:
    """Where the fake vehicle is at time t of a flight of `duration` seconds."""

    def __init__(self, duration: float):
        self.duration = duration
        self.land_start = duration - 35.0

    def altitude(self, t: float) -> tuple[float, float]:
        """(altitude up m, climb rate m/s)."""
        if t < 5.0:
            return 2.0 * t, 2.0
        if t < self.land_start:
            return ALT, 0.0
        if t < self.land_start + 10.0:
            return ALT - 0.98 * (t - self.land_start), -0.98
        if t < self.duration - 0.0:
            return max(0.0, 0.2 - 0.008 * (t - self.land_start - 10.0)), -0.008
        return 0.0, 0.0

    def horizontal(self, t: float) -> tuple[float, float, float, float, float]:
        """(north, east, v_north, v_east, yaw)."""
        if t < 5.0 or t >= self.land_start:
            return 0.0, 0.0, 0.0, 0.0, 0.0
        s = (t - 5.0) * SPEED % (4 * SIDE_M)
        leg, d = int(s // SIDE_M), s % SIDE_M
        c = _square_corners()
        (n0, e0), (n1, e1) = c[leg], c[leg + 1]
        un, ue = (n1 - n0) / SIDE_M, (e1 - e0) / SIDE_M
        return n0 + un * d, e0 + ue * d, un * SPEED, ue * SPEED, math.atan2(ue, un)


def _packer(sysid: int, compid: int) -> mav.MAVLink:
    return mav.MAVLink(None, srcSystem=sysid, srcComponent=compid)


def flight(duration_s: float = 60.0, t0_ns: int = 1_700_000_000_000_000_000) -> list[Datagram]:
    """The fake flight's datagrams (one frame each), in time order."""
    ap, gcs, cc, radio = _packer(1, 1), _packer(255, 190), _packer(1, 191), _packer(51, 68)
    cc.signing.secret_key = bytes(range(32))
    cc.signing.sign_outgoing = True
    cc.signing.link_id = 1
    cc.signing.timestamp = 1
    st = _State(duration_s)
    out: list[tuple[float, int, str, mav.MAVLink, mav.MAVLink_message]] = []

    def put(t: float, direction: str, packer: mav.MAVLink, msg: mav.MAVLink_message) -> None:
        jitter = (len(out) * 7919 % 1000) * 1e-6  # deterministic sub-ms jitter
        out.append((t + jitter, len(out), direction, packer, msg))

    def every(hz: float) -> list[float]:
        return [i / hz for i in range(int(duration_s * hz))]

    energy = 0.0
    for t in every(2.0):
        alt, climb = st.altitude(t)
        n, e, vn, ve, yaw = st.horizontal(t)
        power = 50.0 + 15.0 * abs(climb) + 3.0 * math.hypot(vn, ve) if alt > 0 else 2.0
        energy += power * 0.5
        volts = 12.4 - 1.2 * energy / BATTERY_J
        amps = power / volts
        remaining = int(round(100 * (1 - energy / BATTERY_J)))
        put(t, "rx", ap, mav.MAVLink_sys_status_message(0x3FFFFF, 0x3FFFFF, 0x3FFFFF, 300, int(volts * 1000),
                                                        int(amps * 100), remaining, 0, 0, 0, 0, 0, 0))
        put(t + 0.001, "rx", ap, mav.MAVLink_battery_status_message(
            0, 1, 1, 2500, [int(volts * 1000 / 3)] * 3 + [65535] * 7, int(amps * 100), int(energy / 11.1 / 3.6),
            int(energy / 100), remaining))
        landed = 1 if alt <= 0 else 2 if t < st.land_start else 4
        put(t + 0.002, "rx", ap, mav.MAVLink_extended_sys_state_message(0, landed))
    for t in every(1.0):
        put(t, "rx", ap, mav.MAVLink_heartbeat_message(2, 12, 129 if t < duration_s - 1 else 1,
                                                       (4 << 16) | (4 << 24), 4, 3))
        put(t + 0.0005, "tx", gcs, mav.MAVLink_heartbeat_message(6, 8, 0, 0, 4, 3))
        put(t + 0.003, "rx", cc, mav.MAVLink_heartbeat_message(18, 8, 0, 0, 4, 3))
        put(t + 0.004, "rx", radio, mav.MAVLink_radio_status_message(180, 170, 90, 60, 50, 0, 0))
        put(t + 0.005, "rx", ap, mav.MAVLink_named_value_float_message(int(t * 1000), b"wind_dir", math.nan))
    for t in every(50.0):
        n, e, vn, ve, yaw = st.horizontal(t)
        put(t, "rx", ap, mav.MAVLink_attitude_message(int(t * 1000), 0.02 * math.sin(t), 0.03 * math.cos(t),
                                                      yaw, 0.0, 0.0, 0.0))
    for t in every(30.0):
        alt, climb = st.altitude(t)
        n, e, vn, ve, yaw = st.horizontal(t)
        put(t + 0.0002, "rx", ap, mav.MAVLink_local_position_ned_message(int(t * 1000), n, e, -alt, vn, ve, -climb))
    for t in every(10.0):
        alt, climb = st.altitude(t)
        n, e, vn, ve, yaw = st.horizontal(t)
        lat, lon = _global(n, e)
        put(t + 0.0004, "rx", ap, mav.MAVLink_global_position_int_message(
            int(t * 1000), int(round(lat * 1e7)), int(round(lon * 1e7)), int((HOME[2] + alt) * 1000),
            int(alt * 1000), int(vn * 100), int(ve * 100), int(-climb * 100), int(math.degrees(yaw) % 360 * 100)))
    texts = [(0.5, 6, "Ready for takeoff!"), (5.0, 6, "Takeoff complete"), (st.land_start, 6, "Landing"),
             (duration_s / 2, 4, "Low battery NaN test: Infinity")]
    for t, sev, text in texts:
        put(t, "rx", ap, mav.MAVLink_statustext_message(sev, text.encode(), 0, 0))
    # parameter and mission download right after connecting
    put(0.2, "tx", gcs, mav.MAVLink_param_request_list_message(1, 0))
    for i, (name, (value, ptype)) in enumerate(sorted(PARAMS.items())):
        put(0.21 + i * 0.002, "rx", ap, mav.MAVLink_param_value_message(
            name.encode(), param_codec.encode(value, ptype), ptype, len(PARAMS), i))
    put(0.4, "tx", gcs, mav.MAVLink_mission_request_list_message(1, 1, 0))
    corners = _square_corners()
    waypoints = ([(mav.MAV_CMD_NAV_TAKEOFF, 0.0, 0.0, ALT)]
                 + [(mav.MAV_CMD_NAV_WAYPOINT, n, e, ALT) for n, e in corners[1:]]
                 + [(mav.MAV_CMD_NAV_LAND, 0.0, 0.0, 0.0)])
    put(0.41, "rx", ap, mav.MAVLink_mission_count_message(255, 190, len(waypoints), 0))
    for seq, (cmd, n, e, alt) in enumerate(waypoints):
        lat, lon = _global(n, e)
        put(0.42 + seq * 0.01, "tx", gcs, mav.MAVLink_mission_request_int_message(1, 1, seq, 0))
        put(0.425 + seq * 0.01, "rx", ap, mav.MAVLink_mission_item_int_message(
            255, 190, seq, mav.MAV_FRAME_GLOBAL_RELATIVE_ALT, cmd, int(seq == 0), 1, 0, 0, 0, math.nan, int(round(lat * 1e7)),
            int(round(lon * 1e7)), alt, 0))
    put(0.5, "tx", gcs, mav.MAVLink_mission_ack_message(1, 1, 0, 0))
    out.sort(key=lambda x: (x[0], x[1]))  # packed in time order, so each sender's seq counts up
    return [Datagram(t0_ns + int(round(t * 1e9)), d, bytes(msg.pack(packer, force_mavlink1=packer is radio)))
            for t, _, d, packer, msg in out]


def record(path: str, duration_s: float = 60.0, t0_ns: int = 1_700_000_000_000_000_000,
           chunk_size: int | None = None) -> list[Datagram]:
    """Record the fake flight into an MCAP log (with the plan attached) and return its datagrams. `chunk_size`
    (bytes, default the Recorder's) sets the finished file's chunks: tests of damage need many of them."""
    from .writer import DEFAULT_CHUNK_SIZE, Recorder
    datagrams = flight(duration_s, t0_ns)
    with Recorder(path, link="synthetic", chunk_size=chunk_size or DEFAULT_CHUNK_SIZE) as rec:
        rec.attach_mission(plan_text(), t_ns=t0_ns)
        for d in datagrams:
            rec.record_datagram(d.data, d.direction, d.t_ns)
    return datagrams
