"""Convert to and from .tlog, the format QGroundControl and MAVProxy write: a repeated [uint64 big-endian
microseconds since the Unix epoch][raw MAVLink frame], with no header, no index and no direction.

Export writes the raw frames (both directions by default, as QGC's own tlogs hold them) with the low two
timestamp bits cleared (pymavlink reserves them for a link id). Import splits the stream by the frames'
own lengths, so unknown messages and signatures survive byte-exact; the direction comes from the sender
(ground-station system ids -> tx), and the viewer channels are derived by the recorder's own code.
"""

from __future__ import annotations

import struct
from collections.abc import Iterable, Iterator
from pathlib import Path

from .reader import LogError, LogReader
from .writer import GCS_SYSIDS, Recorder

_TS = struct.Struct(">Q")


def export_tlog(mcap_path: str | Path, tlog_path: str | Path, directions: Iterable[str] = ("rx", "tx")) -> int:
    """Write the log's frames as a .tlog; returns the number of frames."""
    with LogReader(mcap_path) as reader:
        frames = reader.frames(tuple(directions))
    with open(tlog_path, "wb") as f:
        # a .tlog holds reception times (as QGC writes them): the wall schedule, publish_time
        f.write(b"".join(_TS.pack(((fr.publish_time or fr.log_time) // 1000) & ~3) + fr.data for fr in frames))
    return len(frames)


def _frame_length(buf: bytes, i: int) -> int:
    """Length of the MAVLink frame starting at buf[i], or 0 if it is not a frame start."""
    magic = buf[i]
    if magic == 0xFD and i + 3 <= len(buf):
        return 12 + buf[i + 1] + (13 if buf[i + 2] & 0x01 else 0)
    if magic == 0xFE and i + 2 <= len(buf):
        return 8 + buf[i + 1]
    return 0


def read_tlog(path: str | Path) -> Iterator[tuple[int, bytes]]:
    """(microseconds, frame) records; stops at a torn or non-frame record (a tlog has no way to resync)."""
    try:
        buf = Path(path).read_bytes()
    except OSError as e:
        raise LogError(f"{path}: cannot open: {e.strerror or e}") from None
    i = 0
    while i + 8 < len(buf):
        (t_us,) = _TS.unpack_from(buf, i)
        n = _frame_length(buf, i + 8)
        if n == 0 or i + 8 + n > len(buf):
            if i == 0:
                raise LogError(f"{path}: not a .tlog (no MAVLink frame after the first timestamp)")
            return
        yield t_us, buf[i + 8:i + 8 + n]
        i += 8 + n


def _sysid(frame: bytes) -> int:
    return frame[5] if frame[0] == 0xFD else frame[3]


def import_tlog(tlog_path: str | Path, mcap_path: str | Path, gcs_sysids: frozenset[int] = GCS_SYSIDS) -> int:
    """Write a .tlog as a vfc MCAP log (side "gcs"); returns the number of frames."""
    n = 0
    with Recorder(mcap_path, side="gcs", link=f"tlog:{Path(tlog_path).name}",
                  recording={"source": str(tlog_path), "clock": "log_time = the tlog's timestamps (us) * 1000"}) as rec:
        for t_us, frame in read_tlog(tlog_path):
            rec.record_datagram(frame, "tx" if _sysid(frame) in gcs_sysids else "rx", t_us * 1000)
            n += 1
    return n
