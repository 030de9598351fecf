"""A lean MCAP writer for the recorder's hot path.

The `mcap` package's Writer spends about 3 µs per message in small stream writes; at three MCAP messages
per MAVLink frame that alone caps the recorder near 20k frames/s. This writer packs each Message record
with one struct call into a bytearray and keeps the message index as flat lists; the rare records
(schemas, channels, metadata, attachments, the summary) are written with `mcap.records`. Output: zstd
chunks with message indexes (which @mcap/core requires), chunk/attachment/metadata indexes, statistics,
summary offsets and a footer, with the data-section and summary CRCs computed as the official writer does;
schemas and channels are also written inside the chunk that first uses them, so a file without a summary
(a killed recorder) still reads back. `chunk_age_ns` says how long (on the caller's clock) the chunk in
progress has been open, so a recorder can close chunks by size or by age, whichever comes first.
"""

from __future__ import annotations

import struct
import sys
import zlib
from array import array
from typing import BinaryIO

import zstandard  # mcap's own zstd dependency
from mcap.data_stream import RecordBuilder
from mcap.opcode import Opcode
from mcap.records import (
    Attachment,
    AttachmentIndex,
    Channel,
    ChunkIndex,
    DataEnd,
    Footer,
    Header,
    Metadata,
    MetadataIndex,
    Schema,
    Statistics,
    SummaryOffset,
)

MAGIC = b"\x89MCAP0\r\n"
_MESSAGE = struct.Struct("<BQHIQQ")  # opcode, length, channel_id, sequence, log_time, publish_time
_CHUNK_HEAD = struct.Struct("<BQQQQI")  # opcode, length, start, end, uncompressed_size, uncompressed_crc
_INDEX_HEAD = struct.Struct("<BQHI")  # opcode, length, channel_id, records byte length
_LITTLE = sys.byteorder == "little"


def _record(rec: object) -> bytes:
    b = RecordBuilder()
    rec.write(b)  # type: ignore[attr-defined]
    return b.end()


class McapWriter:
    """Writes one MCAP file: start() is implicit, finish() writes the summary and footer."""

    def __init__(self, stream: BinaryIO, *, chunk_size: int = 512 * 1024, profile: str = "", library: str = "",
                 compression_level: int = 3):
        self._out = stream
        self._chunk_size = chunk_size
        self._zstd = zstandard.ZstdCompressor(level=compression_level)
        self._schemas: dict[int, Schema] = {}
        self._channels: dict[int, Channel] = {}
        self._chunk = bytearray()
        self._index: dict[int, list[int]] = {}
        self._cstart = self._cend = 0
        self._counts: dict[int, int] = {}
        self._start = self._end = 0
        self._messages = 0
        self._chunk_messages = 0
        self._chunk_indexes: list[ChunkIndex] = []
        self._metadata_indexes: list[MetadataIndex] = []
        self._attachment_indexes: list[AttachmentIndex] = []
        self._pos = 0
        self._crc = 0  # running CRC-32 of the data section (magic included, DataEnd excluded)
        self._opened_ns = 0
        self._write(MAGIC + _record(Header(profile=profile, library=library)))

    def _write(self, data: bytes) -> None:
        self._out.write(data)
        self._crc = zlib.crc32(data, self._crc)
        self._pos += len(data)

    def register_schema(self, name: str, encoding: str, data: bytes) -> int:
        sid = len(self._schemas) + 1
        self._schemas[sid] = rec = Schema(id=sid, name=name, encoding=encoding, data=data)
        self._chunk += _record(rec)
        return sid

    def register_channel(self, topic: str, message_encoding: str, schema_id: int,
                         metadata: dict[str, str] | None = None) -> int:
        cid = len(self._channels) + 1
        self._channels[cid] = rec = Channel(id=cid, topic=topic, message_encoding=message_encoding,
                                            schema_id=schema_id, metadata=metadata or {})
        self._chunk += _record(rec)
        self._counts[cid] = 0
        return cid

    def add_message(self, channel_id: int, log_time: int, data: bytes, publish_time: int | None = None,
                    now_ns: int = 0) -> None:
        """One message; publish_time defaults to log_time, sequence counts from 1 per channel. `now_ns` (any
        clock) stamps when a new chunk was opened, for chunk_age_ns."""
        buf = self._chunk
        idx = self._index.get(channel_id)
        if idx is None:
            idx = self._index[channel_id] = []
        if not self._chunk_messages:
            self._cstart = self._cend = log_time
            self._opened_ns = now_ns
        elif log_time < self._cstart:
            self._cstart = log_time
        elif log_time > self._cend:
            self._cend = log_time
        idx.append(log_time)
        idx.append(len(buf))
        seq = self._counts[channel_id] = self._counts[channel_id] + 1
        buf += _MESSAGE.pack(5, 22 + len(data), channel_id, seq & 0xFFFFFFFF, log_time,
                             log_time if publish_time is None else publish_time)
        buf += data
        self._chunk_messages += 1
        if len(buf) >= self._chunk_size:
            self.flush_chunk()

    def chunk_age_ns(self, now_ns: int) -> int:
        """How long the chunk in progress has been open (0 if it holds no message)."""
        return now_ns - self._opened_ns if self._chunk_messages else 0

    @property
    def chunk_count(self) -> int:
        return len(self._chunk_indexes)

    @property
    def small_chunks(self) -> int:
        """Chunks closed before they reached half the chunk size (by age, or a flush)."""
        return sum(1 for c in self._chunk_indexes if c.uncompressed_size < self._chunk_size // 2)

    def flush_chunk(self) -> None:
        """Close the chunk in progress (if it holds messages) and write it with its message indexes."""
        if not self._chunk_messages:
            return
        raw = bytes(self._chunk)
        packed = self._zstd.compress(raw)
        body_len = 28 + 8 + 8 + len(packed)  # times, size, crc; "zstd" with its length; records length
        start = self._pos
        head = _CHUNK_HEAD.pack(Opcode.CHUNK, body_len, self._cstart, self._cend, len(raw), zlib.crc32(raw))
        self._write(head + struct.pack("<I", 4) + b"zstd" + struct.pack("<Q", len(packed)) + packed)
        chunk_len = self._pos - start
        offsets: dict[int, int] = {}
        pieces = []
        index_start = self._pos
        at = index_start
        for cid, flat in self._index.items():
            if not flat:
                continue
            arr = array("Q", flat)
            if not _LITTLE:
                arr.byteswap()
            data = arr.tobytes()
            rec = _INDEX_HEAD.pack(Opcode.MESSAGE_INDEX, 6 + len(data), cid, len(data)) + data
            offsets[cid] = at
            at += len(rec)
            pieces.append(rec)
        self._write(b"".join(pieces))
        self._start = self._cstart if self._messages == 0 else min(self._start, self._cstart)
        self._end = max(self._end, self._cend)
        self._messages += self._chunk_messages
        self._chunk_indexes.append(ChunkIndex(
            message_start_time=self._cstart, message_end_time=self._cend, chunk_start_offset=start,
            chunk_length=chunk_len, message_index_offsets=offsets, message_index_length=self._pos - index_start,
            compression="zstd", compressed_size=len(packed), uncompressed_size=len(raw)))
        self._chunk = bytearray()
        self._index = {}
        self._chunk_messages = 0

    def add_metadata(self, name: str, data: dict[str, str]) -> None:
        rec = _record(Metadata(name=name, metadata=data))
        self._metadata_indexes.append(MetadataIndex(offset=self._pos, length=len(rec), name=name))
        self._write(rec)

    def add_attachment(self, log_time: int, create_time: int, name: str, media_type: str, data: bytes) -> None:
        rec = _record(Attachment(log_time=log_time, create_time=create_time, name=name, media_type=media_type,
                                 data=data))
        self._attachment_indexes.append(AttachmentIndex(
            offset=self._pos, length=len(rec), log_time=log_time, create_time=create_time, data_size=len(data),
            name=name, media_type=media_type))
        self._write(rec)

    def flush(self) -> None:
        self.flush_chunk()
        self._out.flush()

    def finish(self) -> None:
        """Data end, the summary (schemas, channels, statistics, indexes), summary offsets, footer."""
        self.flush_chunk()
        self._write(_record(DataEnd(data_section_crc=self._crc)))
        summary_start = self._pos
        self._crc = 0  # from here: the summary CRC (summary records, offsets, the footer's fixed fields)
        groups: list[tuple[int, list[object]]] = [
            (Opcode.SCHEMA, list(self._schemas.values())),
            (Opcode.CHANNEL, list(self._channels.values())),
            (Opcode.STATISTICS, [Statistics(
                message_count=self._messages, schema_count=len(self._schemas), channel_count=len(self._channels),
                attachment_count=len(self._attachment_indexes), metadata_count=len(self._metadata_indexes),
                chunk_count=len(self._chunk_indexes), message_start_time=self._start,
                message_end_time=self._end, channel_message_counts=dict(self._counts))]),
            (Opcode.CHUNK_INDEX, list(self._chunk_indexes)),
            (Opcode.ATTACHMENT_INDEX, list(self._attachment_indexes)),
            (Opcode.METADATA_INDEX, list(self._metadata_indexes)),
        ]
        offsets = []
        for opcode, records in groups:
            if not records:
                continue
            data = b"".join(_record(r) for r in records)
            offsets.append(SummaryOffset(group_opcode=opcode, group_start=self._pos, group_length=len(data)))
            self._write(data)
        offset_start = self._pos
        self._write(b"".join(_record(o) for o in offsets))
        footer_head = struct.pack("<BQQQ", Opcode.FOOTER, 8 + 8 + 4, summary_start, offset_start)
        crc = zlib.crc32(footer_head, self._crc)
        self._write(_record(Footer(summary_start=summary_start, summary_offset_start=offset_start,
                                   summary_crc=crc)) + MAGIC)
        self._out.flush()


def rechunk(src: str, dst: str, chunk_size: int = 1024 * 1024, library: str = "") -> None:
    """Copy a finished MCAP file into one with `chunk_size` chunks: the same records in the same order (schemas,
    channels and their ids, messages with their times and sequence numbers, metadata, attachments), only
    chunked anew. A live recorder closes a chunk every second or two so that a crash loses little; the finished
    file then costs what large chunks cost (zstd does better on more data, and there are fewer indexes)."""
    import io

    from mcap.data_stream import ReadDataStream
    from mcap.records import Attachment as _Attachment, Chunk, Header as _Header, Metadata as _Metadata
    from mcap.stream_reader import StreamReader, get_chunk_data_stream

    message = struct.Struct("<HIQQ")
    head = struct.Struct("<BQ")
    with open(src, "rb") as fin, open(dst, "wb") as fout:
        w: McapWriter | None = None
        for rec in StreamReader(fin, emit_chunks=True).records:
            if isinstance(rec, _Header):
                w = McapWriter(fout, chunk_size=chunk_size, profile=rec.profile, library=library or rec.library)
            elif isinstance(rec, Chunk):
                stream, n = get_chunk_data_stream(rec)
                data = stream.read(n)
                i = 0
                while i + 9 <= n:
                    op, length = head.unpack_from(data, i)
                    body, i = i + 9, i + 9 + length
                    if op == Opcode.MESSAGE:
                        cid, _seq, log_time, publish_time = message.unpack_from(data, body)
                        w.add_message(cid, log_time, data[body + 22:i], publish_time)
                    elif op == Opcode.SCHEMA:
                        r = Schema.read(ReadDataStream(io.BytesIO(data[body:i])))
                        assert w.register_schema(r.name, r.encoding, r.data) == r.id
                    elif op == Opcode.CHANNEL:
                        r = Channel.read(ReadDataStream(io.BytesIO(data[body:i])))
                        assert w.register_channel(r.topic, r.message_encoding, r.schema_id, r.metadata) == r.id
            elif isinstance(rec, _Metadata):
                w.add_metadata(rec.name, rec.metadata)
            elif isinstance(rec, _Attachment):
                w.add_attachment(rec.log_time, rec.create_time, rec.name, rec.media_type, rec.data)
            elif isinstance(rec, DataEnd):
                break
        w.finish()
