"""The live Foxglove view: a foxglove-sdk WebSocket server fed with the recorder's own channels.

A Recorder with `live=LiveServer(...)` sends every viewer, decoded and internal channel (not the raw frames)
to the server as it writes it to the MCAP, byte for byte, with the same topics, schemas and vehicle-time
stamps, so a Foxglove layout saved on a log works live. The server runs on foxglove-sdk's own threads;
log() only queues (per client, dropping the oldest data when a client falls behind), so the vehicle's loop
never waits for a client. Binds 127.0.0.1 unless told otherwise. Clients must offer the WebSocket
subprotocol foxglove.sdk.v1 (the Foxglove app does).
"""

from __future__ import annotations

import time

BROADCAST_PERIOD_NS = 100_000_000  # the server's Time message at most 10 Hz (vehicle time)


def parse_hostport(text: str, default_host: str = "127.0.0.1") -> tuple[str, int]:
    """`[HOST:]PORT` -> (host, port); port 0 picks a free one."""
    host, sep, port = text.rpartition(":")
    if not port.isdigit() or not 0 <= int(port) < 65536:
        raise ValueError(f"--foxglove: expected [HOST:]PORT, got {text!r}")
    return (host if sep and host else default_host), int(port)


class LiveServer:
    """The McapWriter-like sink the Recorder tees into: register_schema / register_channel / add_message."""

    def __init__(self, host: str = "127.0.0.1", port: int = 8765, name: str = "vfc"):
        import foxglove
        from foxglove.websocket import Capability

        self._foxglove = foxglove
        self.ctx = foxglove.Context()
        self.server = foxglove.start_server(name=name, host=host, port=port, capabilities=[Capability.Time],
                                            context=self.ctx)
        self.host = host
        self._schemas: dict[int, object] = {}
        self._channels: dict[int, object] = {}
        self._last_time = -BROADCAST_PERIOD_NS
        self._last_wall = -BROADCAST_PERIOD_NS
        self._closed = False

    @property
    def port(self) -> int:
        return self.server.port

    @property
    def url(self) -> str:
        return f"ws://{self.host}:{self.port}"

    def register_schema(self, name: str, encoding: str, data: bytes) -> int:
        sid = len(self._schemas) + 1
        self._schemas[sid] = self._foxglove.Schema(name=name, encoding=encoding, data=data)
        return sid

    def register_channel(self, topic: str, message_encoding: str, schema_id: int,
                         metadata: dict[str, str] | None = None) -> int:
        cid = len(self._channels) + 1
        self._channels[cid] = self._foxglove.Channel(topic, message_encoding=message_encoding,
                                                     schema=self._schemas[schema_id], context=self.ctx,
                                                     metadata=metadata or {})
        return cid

    def add_message(self, channel_id: int, log_time: int, data: bytes, publish_time: int | None = None,
                    now_ns: int = 0) -> None:
        if self._closed:
            return
        self._channels[channel_id].log(data, log_time=log_time)
        if log_time - self._last_time >= BROADCAST_PERIOD_NS:
            now = time.monotonic_ns()
            if now - self._last_wall >= BROADCAST_PERIOD_NS:  # and at most 10 Hz of wall time
                self._last_time, self._last_wall = log_time, now
                self.server.broadcast_time(log_time)  # Foxglove's clock follows the vehicle's

    def has_sinks(self, channel_id: int) -> bool:
        """Whether a client subscribes to this channel now."""
        return self._channels[channel_id].has_sinks()

    def close(self) -> None:
        if not self._closed:
            self._closed = True
            self.server.stop()
            time.sleep(0.01)


def open_live(spec: str, name: str) -> LiveServer:
    """A server from a `--foxglove [HOST:]PORT` option; ValueError with a one-line reason if it cannot bind."""
    host, port = parse_hostport(spec)
    try:
        return LiveServer(host, port, name)
    except (RuntimeError, OSError) as e:
        raise ValueError(f"--foxglove {spec}: cannot serve on {host}:{port}: "
                         f"{str(e).removeprefix('FoxgloveError: ')}") from None
