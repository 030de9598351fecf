"""Issue 4, acceptance 5: 100,000 random and mutated packets while hovering: the vehicle neither crashes nor
moves (altitude within 5 cm), keeps answering, and bad mission items get the right MAV_MISSION_* code."""

import math
import random
import socket
import struct
import time

from test_link_support import Gcs, Vehicle, item_int, mav, offset, upload

INSTANCE = 23
SYS = INSTANCE + 1
PACKETS = 100_000
HOVER_ALT = 4.0


def _valid_frames(rng: random.Random, sysid: int) -> list[bytes]:
    """Well-formed frames with extreme or NaN fields, for us and for other systems."""
    m = mav.MAVLink(None, 200, 190)
    bad = [math.nan, math.inf, -math.inf, 3e38, -3e38]
    real_params = [
        b"MPC_Z_P",
        b"MC_ROLLRATE_P",
        b"MPC_XY_VEL_MAX",
        b"MIS_TAKEOFF_ALT",
        b"BAT_LOW_THR",
        b"NAV_ACC_RAD",
    ]
    int_params = [b"NAV_DLL_ACT", b"COM_RC_IN_MODE", b"GF_ACTION", b"MAV_SYS_ID"]
    commands = [
        mav.MAV_CMD_COMPONENT_ARM_DISARM,
        mav.MAV_CMD_DO_SET_MODE,
        mav.MAV_CMD_DO_CHANGE_SPEED,
        mav.MAV_CMD_REQUEST_MESSAGE,
        mav.MAV_CMD_SET_MESSAGE_INTERVAL,
        mav.MAV_CMD_DO_SET_HOME,
        mav.MAV_CMD_MISSION_START,
        mav.MAV_CMD_DO_SET_MISSION_CURRENT,
    ]
    any_command = [
        mav.MAV_CMD_NAV_TAKEOFF,
        mav.MAV_CMD_NAV_LAND,
        mav.MAV_CMD_DO_REPOSITION,
        mav.MAV_CMD_DO_ORBIT,
        mav.MAV_CMD_COMPONENT_ARM_DISARM,
        mav.MAV_CMD_NAV_RETURN_TO_LAUNCH,
    ]
    frames = []
    for _ in range(3000):
        target = rng.choice([sysid, sysid, 0, 77])
        kind = rng.randrange(8)
        if kind == 0:
            msg = mav.MAVLink_param_set_message(target, 1, rng.choice(real_params), rng.choice(bad), 9)
        elif kind == 1:
            v = struct.unpack("<f", struct.pack("<i", rng.choice([-(2**31), 2**31 - 1, -7, 99999])))[0]
            msg = mav.MAVLink_param_set_message(target, 1, rng.choice(int_params), v, 6)
        elif kind == 2:  # NaN/extreme parameters for commands that must refuse them
            msg = mav.MAVLink_command_long_message(
                target, 1, rng.choice(commands), rng.randrange(3), *[rng.choice(bad) for _ in range(7)]
            )
        elif kind == 3:  # flying commands always with an infinite parameter: refused whatever else they hold
            p = [rng.choice(bad) for _ in range(7)]
            p[rng.randrange(7)] = math.inf
            msg = mav.MAVLink_command_long_message(
                77 if target == sysid and rng.random() < 0.5 else target, 1, rng.choice(any_command), 0, *p
            )
        elif kind == 4:
            msg = mav.MAVLink_set_position_target_local_ned_message(
                0, target, 1, 1, rng.randrange(65536), *[rng.choice(bad) for _ in range(11)]
            )
        elif kind == 5:
            msg = mav.MAVLink_manual_control_message(
                target, *[rng.choice([-32768, 32767, 0]) for _ in range(4)], rng.randrange(65536)
            )
        elif kind == 6:  # mission items nobody asked for
            msg = mav.MAVLink_mission_item_int_message(
                target,
                1,
                rng.randrange(65536),
                rng.randrange(256),
                rng.randrange(65536),
                0,
                1,
                *[rng.choice(bad) for _ in range(4)],
                rng.randrange(-(2**31), 2**31),
                rng.randrange(-(2**31), 2**31),
                rng.choice(bad),
                rng.randrange(256),
            )
        else:
            msg = mav.MAVLink_set_mode_message(
                target, rng.choice([0, 1, 255]), rng.choice([0, 0xFFFFFFFF, 0x00FF0000])
            )
        frames.append(bytes(msg.pack(m)))
        m.seq = (m.seq + 1) % 256
    return frames


def _mutate(rng: random.Random, frames: list[bytes]) -> bytes:
    f = rng.choice(frames)
    kind = rng.randrange(5)
    if kind == 0:
        return rng.randbytes(rng.randrange(1, 300))
    if kind == 1:  # bit flip: bad CRC (or a bad length)
        b = bytearray(f)
        b[rng.randrange(len(b))] ^= 1 << rng.randrange(8)
        return bytes(b)
    if kind == 2:  # truncated
        return f[: rng.randrange(1, len(f))]
    if kind == 3:  # unknown message id
        b = bytearray(f)
        b[7:10] = bytes([0x37, 0x9A, 0x3C])
        return bytes(b)
    return f + f[: rng.randrange(len(f))]  # a good frame followed by a truncated one


def test_100k_bad_packets_while_hovering_no_crash_altitude_within_5cm_and_right_mission_codes():
    observer = Gcs(port=14540 + INSTANCE)  # the clean API link
    vehicle = Vehicle(INSTANCE, 9, speed="4")
    flood = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    try:
        observer.wait_vehicle(SYS, timeout=5.0)
        ack, _ = observer.command(
            SYS, mav.MAV_CMD_SET_MESSAGE_INTERVAL, 32, 20000
        )  # LOCAL_POSITION_NED, 50 Hz
        assert ack.result == mav.MAV_RESULT_ACCEPTED
        ack, _ = observer.command(
            SYS, mav.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, math.nan, math.nan, math.nan, 488.0 + HOVER_ALT
        )
        assert ack.result == mav.MAV_RESULT_ACCEPTED
        observer.wait(
            "LOCAL_POSITION_NED", lambda m: abs(-m.z - HOVER_ALT) < 0.01 and abs(m.vz) < 0.01, 15.0, sysid=SYS
        )
        observer.pump(1.0)
        baseline = -observer.messages("LOCAL_POSITION_NED", observer.mark() - 20, SYS)[-1].z
        rng = random.Random(5)
        frames = _valid_frames(rng, SYS)
        since = observer.mark()
        t0 = time.monotonic()
        for i in range(PACKETS):
            flood.sendto(_mutate(rng, frames), vehicle.addr)
            if i % 400 == 399:
                observer.pump(0.004)
        flood_s = time.monotonic() - t0
        observer.pump(1.0)
        alts = [-m.z for m in observer.messages("LOCAL_POSITION_NED", since, SYS)]
        assert len(alts) > 20
        assert max(abs(a - baseline) for a in alts) < 0.05, (min(alts), max(alts), baseline)
        hb = observer.wait("HEARTBEAT", sysid=SYS, timeout=2.0)
        assert hb.base_mode & 128 and hb.custom_mode in (0x02040000, 0x03040000)  # still armed, Takeoff/Hold
        ack, latency = observer.command(SYS, mav.MAV_CMD_REQUEST_MESSAGE, 148)
        assert ack.result == mav.MAV_RESULT_ACCEPTED and latency < 0.1

        nan = math.nan
        lat, lon = offset(5.0, 0.0)
        good = item_int(2, 3, 16, (0, 0, 0, nan), lat, lon, 5.0, sysid=SYS)
        cases = {
            mav.MAV_MISSION_INVALID_PARAM7: item_int(1, 3, 16, (0, 0, 0, nan), lat, lon, nan, sysid=SYS),
            mav.MAV_MISSION_INVALID_PARAM5_X: item_int(1, 3, 16, (0, 0, 0, nan), 95.0, lon, 5.0, sysid=SYS),
            mav.MAV_MISSION_INVALID_PARAM1: item_int(1, 3, 16, (-1.0, 0, 0, nan), lat, lon, 5.0, sysid=SYS),
            mav.MAV_MISSION_UNSUPPORTED: item_int(1, 3, 31999, (0, 0, 0, 0), lat, lon, 5.0, sysid=SYS),
            mav.MAV_MISSION_UNSUPPORTED_FRAME: item_int(1, 9, 16, (0, 0, 0, nan), lat, lon, 5.0, sysid=SYS),
            mav.MAV_MISSION_INVALID_SEQUENCE: item_int(1, 2, 177, (9.0, 1, 0, 0), sysid=SYS, scale=False),
        }
        first = item_int(0, 3, 16, (0, 0, 0, nan), *offset(1.0, 0.0), 5.0, sysid=SYS)
        for code, bad_item in cases.items():
            assert upload(observer, SYS, [first, bad_item, good]) == code, code
        observer.send(mav.MAVLink_mission_count_message(SYS, 1, 1000, 0))
        assert observer.wait("MISSION_ACK", sysid=SYS).type == mav.MAV_MISSION_NO_SPACE
        two_vertices = [
            item_int(i, 0, 5001, (2.0, 0, 0, 0), lat, lon + i * 1e-4, 0, 1, SYS) for i in range(2)
        ]
        assert upload(observer, SYS, two_vertices, 1) == mav.MAV_MISSION_INVALID_PARAM1
        since = observer.mark()
        observer.send(mav.MAVLink_mission_request_list_message(SYS, 1, 0))
        assert observer.wait("MISSION_COUNT", since=since, sysid=SYS).count == 0  # nothing bad was stored
    finally:
        rc = vehicle.stop()
        observer.close()
        flood.close()
    assert rc == 0 and "Traceback" not in vehicle.stderr, vehicle.stderr
    assert '"handler_errors": 0' in vehicle.stdout, vehicle.stdout
    print(f"flood of {PACKETS} packets took {flood_s:.1f} s; vehicle: {vehicle.stdout.strip()}")
