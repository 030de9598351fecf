"""Issue 4, acceptance 4: through a relay that drops 20 %, duplicates 5 % and reorders datagrams, a 50-item
mission uploads and downloads intact, and resent commands are executed once."""

import math

from test_link_support import Gcs, LossyRelay, Vehicle, download, item_int, items_equal, mav, offset, upload

INSTANCE = 22
SYS = INSTANCE + 1


def _mission(n: int) -> list:
    items = [item_int(0, 3, 22, (0, 0, 0, math.nan), *offset(0, 0), 5.0, sysid=SYS)]
    for i in range(1, n):
        items.append(
            item_int(
                i,
                3,
                16,
                (0.5 * (i % 3), 0, 0, math.nan),
                *offset(2.0 * (i % 7), 1.5 * (i % 5)),
                5.0 + i % 4,
                sysid=SYS,
            )
        )
    return items


def _command_until_acked(gcs: Gcs, command: int, *params: float, copies: int = 8) -> list:
    """Send the same command `copies` times (as a client retrying over a bad link would) and collect ACKs
    (20 % loss each way: all 8 round trips lost about once in 3500 runs, 4 once in 60)."""
    acks = []
    for _ in range(copies):
        try:
            acks.append(gcs.command(SYS, command, *params, timeout=0.5)[0].result)
        except AssertionError:
            pass
    return acks


def test_lossy_link_50_item_mission_round_trip_and_idempotent_commands():
    observer = Gcs(port=14540 + INSTANCE)  # the API link, lossless: sees exactly what the vehicle did
    relay_gcs = Gcs()
    relay = LossyRelay(("127.0.0.1", 18570 + INSTANCE))
    relay.start()
    vehicle = Vehicle(INSTANCE, relay.port, speed="2")
    try:
        relay_gcs.send_to = ("127.0.0.1", relay.port)
        observer.wait_vehicle(SYS, timeout=5.0)
        relay_gcs.pump(
            1.2
        )  # our heartbeat reaches the vehicle through the relay; it learns the relay's address
        plan = _mission(50)
        results = []
        for _ in range(5):  # a ground station starts over after a cancelled transfer
            results.append(upload(relay_gcs, SYS, plan, timeout=30.0, count_timeout=1.5))
            if results[-1] == mav.MAV_MISSION_ACCEPTED:
                break
        assert results[-1] == mav.MAV_MISSION_ACCEPTED, results
        assert items_equal(download(relay_gcs, SYS, 0, timeout=60.0), plan)
        assert items_equal(download(observer, SYS, 0), plan)  # what the vehicle stores, over the clean link

        since = observer.mark()
        acks = _command_until_acked(relay_gcs, mav.MAV_CMD_COMPONENT_ARM_DISARM, 1)
        assert acks and set(acks) == {mav.MAV_RESULT_ACCEPTED}
        acks = _command_until_acked(relay_gcs, mav.MAV_CMD_DO_SET_MODE, 1, 4, 4)  # Mission
        assert acks and set(acks) == {mav.MAV_RESULT_ACCEPTED}
        observer.pump(0.5)
        texts = [m.text for m in observer.messages("STATUSTEXT", since, SYS)]
        assert texts.count("Armed") == 1, texts
        starts = [
            m
            for m in observer.messages("MISSION_CURRENT", since, SYS)
            if m.seq == 0 and m.mission_state == mav.MISSION_STATE_ACTIVE
        ]
        assert starts, "the mission did not start"
        # once running, a resent DO_SET_MODE must not restart the mission at item 0
        observer.wait("MISSION_ITEM_REACHED", lambda m: m.seq >= 1, 20.0, sysid=SYS)
        since = observer.mark()
        acks = _command_until_acked(relay_gcs, mav.MAV_CMD_DO_SET_MODE, 1, 4, 4)
        observer.pump(0.5)
        assert mav.MAV_RESULT_ACCEPTED in acks
        assert all(m.seq >= 1 for m in observer.messages("MISSION_CURRENT", since, SYS))
        assert relay.counts["dropped"] > 0 and relay.counts["duplicated"] > 0 and relay.counts["delayed"] > 0
    finally:
        rc = vehicle.stop()
        relay.stop()
        observer.close()
        relay_gcs.close()
    assert rc == 0 and "Traceback" not in vehicle.stderr, vehicle.stderr
