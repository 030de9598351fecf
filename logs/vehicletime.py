"""Vehicle time for every message of a ground-side log, from the vehicle's own boot clock.

A flight must be read on the vehicle's clock: at `--speed 5` a 135 s flight arrives in 27 s of wall time,
and the landing's 1 cm/s only reads right against time_boot_ms. Each sender (sysid, compid) gets one
offset, fixed when its first stamped message arrives (offset = reception time - boot time), so its
vehicle time sits on the Unix epoch next to the reception time and then runs at the vehicle's pace.
Messages without a stamp of their own (HEARTBEAT, STATUSTEXT, PARAM_VALUE, the station's own frames) get
the sender's last vehicle time: telemetry leaves in bursts on one tick, so that is exact for most and at most
one stamped message's period early for the rest. Only when the sender has been quiet for HOLD_NS is the
time advanced by the reception time since then at the vehicle's observed rate (a lost link still moves on).
A boot clock that jumps back (a reboot) re-anchors the sender without going back in time.
"""

from __future__ import annotations

from typing import Any

HOLD_NS = 500_000_000  # wall time after the last stamped message during which its time is held
REBOOT_JUMP_NS = 1_000_000_000  # a stamp this far behind the last one is a new boot, not jitter
MAX_USEC_BOOT = 10**14  # time_usec above this (3 years) is Unix time, not time since boot (MAVLink's rule)

_FIELDS: dict[type, tuple[str, int] | None] = {}


def boot_ns(msg: Any) -> int | None:
    """The message's time since boot in ns (time_boot_ms, or a boot-based time_usec), or None."""
    cls = type(msg)
    spec = _FIELDS.get(cls, False)
    if spec is False:
        names = getattr(cls, "fieldnames", ())
        spec = _FIELDS[cls] = (("time_boot_ms", 1_000_000) if "time_boot_ms" in names
                               else ("time_usec", 1000) if "time_usec" in names else None)
    if spec is None:
        return None
    value = getattr(msg, spec[0], None)
    if not isinstance(value, int) or value < 0 or (spec[1] == 1000 and not 0 < value < MAX_USEC_BOOT):
        return None
    return value * spec[1]


class _Source:
    __slots__ = ("offset", "last", "last_recv", "first", "first_recv")

    def __init__(self, offset: int, t: int, recv: int):
        self.offset, self.last, self.last_recv, self.first, self.first_recv = offset, t, recv, t, recv

    def rate(self) -> float:
        """Vehicle seconds per reception second so far (the speed factor); 1 until measurable."""
        span = self.last_recv - self.first_recv
        return (self.last - self.first) / span if span > 100_000_000 else 1.0


class VehicleClock:
    """Maps (sender, boot time, reception time) to vehicle time in Unix-epoch ns."""

    def __init__(self) -> None:
        self._sources: dict[tuple[int, int], _Source] = {}
        self._latest: _Source | None = None

    def stamp(self, key: tuple[int, int], boot: int | None, recv_ns: int) -> int:
        src = self._sources.get(key)
        if boot is None:
            src = src or self._sources.get((key[0], 1)) or self._latest
            if src is None:
                return recv_ns
            quiet = recv_ns - src.last_recv
            return src.last if quiet <= HOLD_NS else src.last + int((quiet - HOLD_NS) * src.rate())
        if src is None:
            start = recv_ns if self._latest is None else max(recv_ns, self.stamp(key, None, recv_ns))
            src = self._sources[key] = _Source(start - boot, start, recv_ns)
        elif src.offset + boot < src.last - REBOOT_JUMP_NS:
            src.offset = src.last - boot
            src.first, src.first_recv = src.last, recv_ns
        t = src.offset + boot
        src.last, src.last_recv = t, recv_ns
        self._latest = src
        return t

    def summary(self) -> dict[str, str]:
        """For the log's `time_sync` record: per sender, the epoch offset of its boot clock (ns) and the vehicle
        seconds per reception second observed (the speed factor it flew at)."""
        out = {}
        for (sysid, compid), src in sorted(self._sources.items()):
            out[f"{sysid}/{compid}.boot_offset_ns"] = str(src.offset)
            out[f"{sysid}/{compid}.vehicle_s_per_wall_s"] = f"{src.rate():.4f}"
        return out
