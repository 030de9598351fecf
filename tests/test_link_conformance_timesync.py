"""Issue 13, acceptance 3: TIMESYNC and PING are answered (`vfc run --instance 123`, pymavlink on UDP).

TIMESYNC(tc1 = 0, ts1) comes back with ts1 echoed and tc1 = the vehicle's boot clock in ns (the clock of
its time_boot_ms), within 10 ms (the median of 20 exchanges; the worst is bounded loosely, the machine is
shared). PING to 0/0 (ping.md's request) and PING addressed to the vehicle come back addressed to the sender
with the same time_usec and seq; a PING for another system gets nothing.
"""

from __future__ import annotations

import statistics
import time

from test_link_support import Gcs, Vehicle, mav


def test_timesync_and_ping_are_answered():
    gcs = Gcs()
    vehicle = Vehicle(123, gcs.port, speed="1")
    s = vehicle.sysid
    try:
        gcs.wait_vehicle(s)
        latencies = []
        for i in range(20):
            ts1 = time.monotonic_ns() + i
            since = gcs.mark()
            t0 = time.monotonic()
            gcs.send(mav.MAVLink_timesync_message(0, ts1))
            reply = gcs.wait("TIMESYNC", lambda m: m.ts1 == ts1, 1.0, since, s)
            t_rx = next(t for t, m in gcs.log[since:] if m is reply)
            latencies.append(t_rx - t0)
            # tc1 is the boot clock: it agrees with the time_boot_ms of the telemetry around it
            boot = gcs.messages("ATTITUDE", sysid=s)[-1].time_boot_ms * 1e-3
            assert reply.tc1 > 0 and abs(reply.tc1 * 1e-9 - boot) < 0.2, (reply.tc1, boot)
            gcs.pump(0.02)
        assert statistics.median(latencies) < 0.010, latencies
        assert max(latencies) < 0.2, latencies
        # an answer (tc1 != 0) is not answered again
        since = gcs.mark()
        gcs.send(mav.MAVLink_timesync_message(123, 456))
        gcs.pump(0.5)
        assert not gcs.messages("TIMESYNC", since, s)

        for target in ((0, 0), (s, 1), (s, 0)):
            since = gcs.mark()
            gcs.send(mav.MAVLink_ping_message(987654321, 42 + target[0], *target))
            reply = gcs.wait("PING", lambda m: m.seq == 42 + target[0], 1.0, since, s)
            assert (reply.time_usec, reply.target_system, reply.target_component) == (987654321, 255, 190)
        since = gcs.mark()
        gcs.send(mav.MAVLink_ping_message(1, 7, s + 1, 1))
        gcs.pump(0.5)
        assert not gcs.messages("PING", since, s)
    finally:
        vehicle.stop()
        gcs.close()
    assert vehicle.proc.returncode == 0 and "Traceback" not in vehicle.stderr
