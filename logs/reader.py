"""Reading a vfc MCAP log back: raw frames, decoded and derived channels, metadata, attachments.

A finished file is read through its summary (chunk indexes, statistics). A file without one (the recorder
was killed, or the summary is damaged) is recovered: every complete record is read linearly, the torn end is
dropped, and `recovered` says so. Every chunk's CRC is checked when it is read: a corrupt chunk is skipped
(never trusted) and listed in `damaged`, so the tools work on what is readable and say what is missing; a
linear read that meets garbage resynchronises on the next chunk whose CRC holds. Messages come in log-time
order (a stable sort, so frames of one datagram keep their order).
"""

from __future__ import annotations

import io
import json
import struct
import zlib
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


class _BadChunk(Exception):
    """A chunk that does not decompress, fails its CRC, or holds records that do not parse."""


_OP_CHUNK, _OP_HEADER, _OP_FOOTER = 0x06, 0x01, 0x02
_OP_METADATA, _OP_ATTACHMENT = 0x0C, 0x09
_KNOWN_OPS = frozenset(range(0x01, 0x10))
_COMPRESSIONS = ("", "zstd", "lz4")
_READ_ERRORS = (McapError, struct.error, ValueError, EOFError, MemoryError, UnicodeDecodeError, OverflowError,
                OSError)


@dataclass(frozen=True)
class Damage:
    """A part of the log that could not be read: a corrupt chunk (its time range known from its header or
    index) or bytes skipped while resynchronising (times between the readable neighbours)."""

    start_ns: int
    end_ns: int
    what: str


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
    chunk: Chunk | None  # unused (kept for the layout)
    offset: int  # summary files read them on demand
    data: bytes | None = None  # recovered files keep the checked, decompressed chunks in memory


def _decompressed(chunk: Chunk) -> bytes:
    """The chunk's records, decompressed and CRC-checked (a zero CRC means the writer did not compute one)."""
    try:
        stream, n = get_chunk_data_stream(chunk)
        data = stream.read(n)
    except Exception as e:  # zstd/lz4 raise their own error types on corrupt input
        raise _BadChunk(None) from e
    if len(data) != chunk.uncompressed_size or (chunk.uncompressed_crc and
                                                 zlib.crc32(data) != chunk.uncompressed_crc):
        raise _BadChunk(None)
    return data


def _check_records(data: bytes) -> None:
    """A chunk's records tile it exactly (a CRC of zero leaves only this check)."""
    i, n = 0, len(data)
    while i + 9 <= n:
        _op, length = _RECORD.unpack_from(data, i)
        i += 9 + length
    if i != n:
        raise _BadChunk(None)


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
        self.torn = False  # a linear read ended in an incomplete record (the recorder was killed)
        self.damaged: list[Damage] = []
        self._bad: set[int] = set()  # indexes into _chunks of chunks known to be corrupt
        try:
            summary = self._read_summary()
        except _READ_ERRORS:
            summary = None
        if summary is None:
            self._recover()

    # ---- opening ----------------------------------------------------------------------
    def _read_summary(self) -> Any:
        self._f.seek(0)
        reader = make_reader(self._f)
        try:
            summary = reader.get_summary()
        except _READ_ERRORS:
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
        """Read every record of a file without a usable summary, front to back. A chunk is kept only if its
        CRC holds; garbage is skipped by searching for the next chunk that parses and checks out."""
        self.recovered = True
        self.schemas.clear()
        self.channels.clear()
        self.metadata.clear()
        self._attachments.clear()
        self._chunks = []
        self._f.seek(0)
        buf = self._f.read()
        n = len(buf)
        pos = len(MAGIC)
        skipped_from: int | None = None
        while pos + 9 <= n:
            op, length = _RECORD.unpack_from(buf, pos)
            end = pos + 9 + length
            record = None
            if op in _KNOWN_OPS and end <= n:
                try:
                    record = self._parse_record(op, buf[pos + 9:end])
                except _BadChunk as e:
                    ref = e.args[0]
                    if ref is not None:  # a chunk whose header reads but whose content is corrupt
                        self.damaged.append(Damage(ref.message_start_time, ref.message_end_time, "corrupt chunk"))
                        pos = end
                        continue
                except _READ_ERRORS:
                    pass
                else:
                    if skipped_from is not None:
                        self._note_skipped()
                        skipped_from = None
                    pos = end
                    if op == _OP_FOOTER:
                        break
                    continue
            nxt = self._next_chunk(buf, pos + 1)
            if nxt is None:
                if op in _KNOWN_OPS and end > n and skipped_from is None:
                    self.torn = True  # the recorder's last, incomplete write
                else:
                    self._note_skipped()
                break
            skipped_from = pos if skipped_from is None else skipped_from  # garbage: resync on the next chunk
            pos = nxt
        self._finish_counts()

    def _next_chunk(self, buf: bytes, start: int) -> int | None:
        """Offset of the next chunk record at or after start that parses and passes its CRC."""
        i = buf.find(b"\x06", start)
        n = len(buf)
        while i != -1 and i + 9 <= n:
            length = int.from_bytes(buf[i + 1:i + 9], "little")
            if i + 9 + length <= n and length >= 40:
                try:
                    chunk = Chunk.read(ReadDataStream(io.BytesIO(buf[i + 9:i + 9 + length])))
                    if chunk.compression in _COMPRESSIONS:
                        _decompressed(chunk)
                        return i
                except (_BadChunk, *_READ_ERRORS):
                    pass
            i = buf.find(b"\x06", i + 1)
        return None

    def _parse_record(self, op: int, body: bytes):
        stream = ReadDataStream(io.BytesIO(body))
        if op == _OP_CHUNK:
            chunk = Chunk.read(stream)
            if chunk.compression not in _COMPRESSIONS:
                raise ValueError("unknown compression")
            try:
                data = _decompressed(chunk)
            except _BadChunk:
                raise _BadChunk(chunk) from None
            self._chunks.append(_ChunkRef(chunk.message_start_time, chunk.message_end_time, None, 0, data))
        elif op == _OP_SCHEMA:
            r = Schema.read(stream)
            self.schemas[r.id] = r
        elif op == _OP_CHANNEL:
            r = Channel.read(stream)
            self.channels[r.id] = r
        elif op == _OP_METADATA:
            r = Metadata.read(stream)
            self.metadata[r.name] = dict(r.metadata)
        elif op == _OP_ATTACHMENT:
            r = Attachment.read(stream)
            self._attachments[r.name] = r
        return op

    def _note_skipped(self) -> None:
        """Bytes skipped between the last readable chunk and the next: their time span is the gap."""
        self.damaged.append(Damage(-1, -1, "unreadable bytes"))

    def _finish_counts(self) -> None:
        counts: dict[int, int] = {}
        first, last = None, None
        for cid, t, _, _ in self._scan(self._chunks, None, None, None):
            counts[cid] = counts.get(cid, 0) + 1
            first = t if first is None or t < first else first
            last = t if last is None or t > last else last
        self.counts = counts
        self.start_ns, self.end_ns = first or 0, last or 0

    def verify(self) -> list[Damage]:
        """Check every chunk's CRC (a summary file's are otherwise read only on demand); the damage found.
        With damage, the message counts are recounted from the readable chunks (a summary's statistics
        count messages that can no longer be read)."""
        before = len(self._bad)
        counts: dict[int, int] = {}
        for cid, _t, _p, _ in self._scan(self._chunks, None, None, None):
            counts[cid] = counts.get(cid, 0) + 1
        if len(self._bad) != before or self.damaged:
            self.counts = counts
        return self.damaged

    @property
    def missing_s(self) -> float:
        """Seconds of the log inside corrupt chunks or skipped bytes: the union of the corrupt chunks' time
        ranges and, when bytes were skipped, of the gaps between the readable chunks around them."""
        spans = [(d.start_ns, d.end_ns) for d in self.damaged if 0 <= d.start_ns <= d.end_ns]
        if any(d.start_ns < 0 for d in self.damaged):
            good = sorted((c.start, c.end) for i, c in enumerate(self._chunks) if i not in self._bad)
            spans += [(a1, b0) for (_a0, a1), (b0, _b1) in zip(good, good[1:]) if b0 - a1 > 0.5e9]
        total, cur = 0, None
        for a, b in sorted(spans):  # chunks of different channels overlap in time
            if cur is None or a > cur[1]:
                if cur is not None:
                    total += cur[1] - cur[0]
                cur = [a, b]
            else:
                cur[1] = max(cur[1], b)
        if cur is not None:
            total += cur[1] - cur[0]
        return total / 1e9

    @property
    def damage_summary(self) -> str:
        """'N chunks corrupt, X s missing' (empty when the log is intact)."""
        if not self.damaged:
            return ""
        chunks = sum(d.what == "corrupt chunk" for d in self.damaged)
        skipped = sum(d.what != "corrupt chunk" for d in self.damaged)
        parts = [f"{chunks} chunk{'s' if chunks != 1 else ''} corrupt"] if chunks else []
        if skipped:
            parts.append(f"{skipped} unreadable stretch{'es' if skipped != 1 else ''} skipped")
        return ", ".join(parts) + f", {self.missing_s:.1f} s missing"

    # ---- messages ---------------------------------------------------------------------
    def _chunk_data(self, ref: _ChunkRef) -> bytes:
        if ref.data is not None:
            return ref.data
        try:
            self._f.seek(ref.offset)
            op, length = _RECORD.unpack(self._f.read(9))
            if op != _OP_CHUNK:
                raise _BadChunk(None)
            chunk = Chunk.read(ReadDataStream(io.BytesIO(self._f.read(length))))
        except _READ_ERRORS:
            raise _BadChunk(None) from None
        return _decompressed(chunk)

    def _scan(self, chunks: Iterable[_ChunkRef], wanted: set[int] | None, start: int | None,
              end: int | None) -> Iterator[tuple[int, int, int, bytes]]:
        """(channel id, log_time, publish_time, data) of the messages in these chunks, in file order. Channel and schema
        records met inside chunks are registered (an unfinished file has them nowhere else)."""
        index = {id(c): i for i, c in enumerate(self._chunks)}
        for ref in chunks:
            k = index.get(id(ref), -1)
            if k in self._bad:
                continue
            try:
                data = self._chunk_data(ref)
                _check_records(data)
            except _BadChunk:
                self._bad.add(k)
                self.damaged.append(Damage(ref.start, ref.end, "corrupt chunk"))
                continue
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
