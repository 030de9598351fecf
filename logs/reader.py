"""Reading a vfc MCAP log back: raw frames, decoded and derived channels, metadata, attachments.

A finished file is read through its summary (chunk indexes, statistics). A file without one (the recorder
was killed) is recovered: every complete chunk is read linearly, the torn end is dropped, and `recovered`
says so. Messages come in log-time order (a stable sort, so frames of one datagram keep their order).
"""

from __future__ import annotations

import io
import json
import struct
from collections.abc import Iterable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from mcap.data_stream import ReadDataStream
from mcap.exceptions import McapError
from mcap.reader import make_reader
from mcap.records import Attachment, Channel, Chunk, Metadata, Schema
from mcap.stream_reader import StreamReader, get_chunk_data_stream

from . import topics
from .schemas import unwrap_frame

MAGIC = b"\x89MCAP0\r\n"
_OP_SCHEMA, _OP_CHANNEL, _OP_MESSAGE = 0x03, 0x04, 0x05
_RECORD = struct.Struct("<BQ")
_MESSAGE = struct.Struct("<HIQQ")


class LogError(Exception):
    """A log that cannot be read; the message is one line naming the file."""


@dataclass(frozen=True)
class Frame:
    log_time: int  # vehicle time, ns on the Unix epoch
    direction: str  # "rx" or "tx"
    data: bytes  # the MAVLink frame, byte-exact
    publish_time: int = 0  # reception time (the wall schedule), ns since the Unix epoch


@dataclass(frozen=True)
class _ChunkRef:
    start: int
    end: int
    chunk: Chunk | None  # recovered files keep chunks in memory
    offset: int  # summary files read them on demand


class LogReader:
    """An open log. `recovered` is True when the file had no summary (unfinished) and was read linearly."""

    def __init__(self, path: str | Path):
        self.path = Path(path)
        try:
            self._f = open(self.path, "rb")
        except OSError as e:
            raise LogError(f"{self.path}: cannot open: {e.strerror or e}") from None
        if self._f.read(8) != MAGIC:
            self._f.close()
            raise LogError(f"{self.path}: not an MCAP file (bad magic)")
        self.schemas: dict[int, Schema] = {}
        self.channels: dict[int, Channel] = {}
        self.metadata: dict[str, dict[str, str]] = {}
        self._attachments: dict[str, Attachment] = {}
        self._chunks: list[_ChunkRef] = []
        self.counts: dict[int, int] = {}
        self.start_ns = self.end_ns = 0
        self.recovered = False
        try:
            summary = self._read_summary()
        except (McapError, struct.error, ValueError, EOFError) as e:
            raise LogError(f"{self.path}: broken MCAP file: {e}") from None
        if summary is None:
            self._recover()

    # ---- opening ----------------------------------------------------------------------
    def _read_summary(self) -> Any:
        self._f.seek(0)
        reader = make_reader(self._f)
        try:
            summary = reader.get_summary()
        except (McapError, struct.error, ValueError, EOFError):
            return None
        if summary is None or summary.statistics is None:
            return None
        self.schemas = dict(summary.schemas)
        self.channels = dict(summary.channels)
        self.counts = dict(summary.statistics.channel_message_counts)
        self.start_ns, self.end_ns = summary.statistics.message_start_time, summary.statistics.message_end_time
        self._chunks = [_ChunkRef(c.message_start_time, c.message_end_time, None, c.chunk_start_offset)
                        for c in summary.chunk_indexes]
        for m in reader.iter_metadata():
            self.metadata[m.name] = dict(m.metadata)
        for a in reader.iter_attachments():
            self._attachments[a.name] = a
        return summary

    def _recover(self) -> None:
        """Read every complete record of an unfinished file; stop quietly at the torn end."""
        self.recovered = True
        self._f.seek(0)
        records = StreamReader(self._f, emit_chunks=True, record_size_limit=1 << 30).records
        try:
            for r in records:
                if isinstance(r, Chunk):
                    self._chunks.append(_ChunkRef(r.message_start_time, r.message_end_time, r, 0))
                elif isinstance(r, Schema):
                    self.schemas[r.id] = r
                elif isinstance(r, Channel):
                    self.channels[r.id] = r
                elif isinstance(r, Metadata):
                    self.metadata[r.name] = dict(r.metadata)
                elif isinstance(r, Attachment):
                    self._attachments[r.name] = r
        except (McapError, struct.error, ValueError, EOFError, MemoryError):
            pass  # the torn last record
        counts: dict[int, int] = {}
        first, last = None, None
        for cid, t, _, _ in self._scan(self._chunks, None, None, None):
            counts[cid] = counts.get(cid, 0) + 1
            first = t if first is None or t < first else first
            last = t if last is None or t > last else last
        self.counts = counts
        self.start_ns, self.end_ns = first or 0, last or 0

    # ---- messages ---------------------------------------------------------------------
    def _chunk_data(self, ref: _ChunkRef) -> bytes:
        chunk = ref.chunk
        if chunk is None:
            self._f.seek(ref.offset + 9)
            chunk = Chunk.read(ReadDataStream(self._f))
        stream, n = get_chunk_data_stream(chunk)
        return stream.read(n)

    def _scan(self, chunks: Iterable[_ChunkRef], wanted: set[int] | None, start: int | None,
              end: int | None) -> Iterator[tuple[int, int, int, bytes]]:
        """(channel id, log_time, publish_time, data) of the messages in these chunks, in file order. Channel and schema
        records met inside chunks are registered (an unfinished file has them nowhere else)."""
        for ref in chunks:
            data = self._chunk_data(ref)
            view = memoryview(data)
            i, n = 0, len(data)
            while i + 9 <= n:
                op, length = _RECORD.unpack_from(data, i)
                body = i + 9
                i = body + length
                if op == _OP_MESSAGE:
                    cid, _seq, t, pub = _MESSAGE.unpack_from(data, body)
                    if (wanted is None or cid in wanted) and (start is None or t >= start) \
                            and (end is None or t < end):
                        yield cid, t, pub, bytes(view[body + 22:i])
                elif op == _OP_CHANNEL:
                    ch = Channel.read(ReadDataStream(io.BytesIO(data[body:i])))
                    self.channels.setdefault(ch.id, ch)
                elif op == _OP_SCHEMA:
                    sc = Schema.read(ReadDataStream(io.BytesIO(data[body:i])))
                    self.schemas.setdefault(sc.id, sc)

    def _messages(self, topic_names: Iterable[str], start_ns: int | None,
                  end_ns: int | None) -> list[tuple[str, int, int, bytes]]:
        names = set(topic_names)
        wanted = {cid for cid, ch in self.channels.items() if ch.topic in names}
        if not wanted:
            return []
        chunks = [c for c in self._chunks if (start_ns is None or c.end >= start_ns)
                  and (end_ns is None or c.start < end_ns)]
        return [(self.channels[cid].topic, t, pub, d) for cid, t, pub, d in self._scan(chunks, wanted, start_ns,
                                                                                      end_ns)]

    def messages(self, topic_names: Iterable[str], start_ns: int | None = None,
                 end_ns: int | None = None) -> list[tuple[str, int, bytes]]:
        """(topic, log_time, data) of the given topics with log_time (vehicle time) in [start_ns, end_ns), in
        log-time order."""
        out = [(topic, t, d) for topic, t, _, d in self._messages(topic_names, start_ns, end_ns)]
        out.sort(key=lambda m: m[1])
        return out

    def frames(self, directions: Iterable[str] = ("rx", "tx"), start_ns: int | None = None,
               end_ns: int | None = None, order: str = "arrival") -> list[Frame]:
        """The raw MAVLink frames of the given directions (log_time window), byte-exact, in the order they
        crossed the socket (publish_time; "arrival") or in vehicle time ("vehicle")."""
        by_topic = {topics.RAW_TOPICS[d]: d for d in directions}
        out = [Frame(t, by_topic[topic], unwrap_frame(d), pub)
               for topic, t, pub, d in self._messages(by_topic, start_ns, end_ns)]
        out.sort(key=(lambda f: f.publish_time) if order == "arrival" else (lambda f: f.log_time))
        return out

    @property
    def side(self) -> str:
        return self.metadata.get("recording", {}).get("side", "gcs")

    def vehicle_frames(self, start_ns: int | None = None, end_ns: int | None = None,
                       order: str = "arrival") -> list[Frame]:
        """The frames the vehicle sent: rx in a ground-station log, tx in a vehicle-side log."""
        return self.frames([topics.vehicle_direction(self.side)], start_ns, end_ns, order)

    def json_messages(self, topic: str) -> list[tuple[int, dict[str, Any]]]:
        """(log_time, object) of one JSON channel."""
        return [(t, json.loads(d)) for _, t, d in self.messages([topic])]

    def json_topics(self, topic_names: Iterable[str]) -> dict[str, list[tuple[int, dict[str, Any]]]]:
        """(log_time, object) of several JSON channels, read in one pass over the file."""
        out: dict[str, list[tuple[int, dict[str, Any]]]] = {t: [] for t in topic_names}
        loads = json.loads
        for topic, t, d in self.messages(out):
            out[topic].append((t, loads(d)))
        return out

    # ---- channels, metadata, attachments ------------------------------------------------
    @property
    def topics(self) -> dict[str, int]:
        """Message count per topic."""
        out: dict[str, int] = {}
        for cid, ch in self.channels.items():
            out[ch.topic] = out.get(ch.topic, 0) + self.counts.get(cid, 0)
        return out

    def decoded_topics(self, message: str, sysid: int | None = None) -> list[str]:
        """Decoded channels of one MAVLink message name (e.g. "ATTITUDE"), autopilot (compid 1) first."""
        found = []
        for ch in self.channels.values():
            parts = ch.topic.split("/")  # "", "mavlink", sysid, compid, NAME
            if len(parts) == 5 and parts[1] == "mavlink" and parts[4] == message \
                    and (sysid is None or parts[2] == str(sysid)):
                found.append((parts[3] != "1", int(parts[2]), ch.topic))
        return [t for *_, t in sorted(found)]

    def vehicle_topic(self, message: str) -> str | None:
        """The decoded channel of one message type from the vehicle's autopilot (the first vehicle sysid)."""
        sysid = self.metadata.get("vehicle", {}).get("sysid")
        names = [t for t in self.decoded_topics(message, int(sysid) if sysid else None)
                 if t.split("/")[2] != "255"]
        return names[0] if names else None

    def vehicle_messages(self, message: str) -> list[tuple[int, dict[str, Any]]]:
        """The decoded messages of one type from the vehicle's autopilot."""
        topic = self.vehicle_topic(message)
        return self.json_messages(topic) if topic else []

    def attachment(self, name: str) -> bytes | None:
        a = self._attachments.get(name)
        return None if a is None else a.data

    @property
    def attachment_names(self) -> list[str]:
        return list(self._attachments)

    @property
    def duration_s(self) -> float:
        return (self.end_ns - self.start_ns) / 1e9 if self.end_ns > self.start_ns else 0.0

    def close(self) -> None:
        self._f.close()

    def __enter__(self) -> LogReader:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
