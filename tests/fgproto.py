"""Test helper: read a log's protobuf (foxglove.*) channels with the official decoders, independent of vfc's
reader: mcap's reader + mcap-protobuf-support's DecoderFactory (which builds the classes from the schema
stored in the file) and foxglove-schemas-protobuf's classes for the official definitions."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from mcap.reader import make_reader
from mcap_protobuf.decoder import DecoderFactory


def proto_messages(path: str | Path, topic: str) -> list[tuple[int, Any]]:
    """(log_time, decoded message) of one protobuf channel, in log-time order."""
    with open(path, "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        return [(m.log_time, d) for _, _, m, d in reader.iter_decoded_messages(topics=[topic], log_time_order=True)]


def stamp_ns(ts: Any) -> int:
    return ts.seconds * 1_000_000_000 + ts.nanos
