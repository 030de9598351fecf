"""UDP links: one non-blocking socket per link with a fixed local port, as PX4 SITL has.

A link sends to its configured remotes and to every address that has talked to it
(QGC, MAVSDK and MAVProxy all pick the vehicle's address from the datagrams they
get, so sending and receiving must use one socket). Reads are bounded per call so
a flood cannot hold up the control loop; every datagram is parsed on its own, so a
truncated frame cannot corrupt the next one; anything malformed is counted and
dropped. With a signing key, outgoing frames are signed and every incoming frame
must be signed, RADIO_STATUS excepted (message_signing.md's example: a radio modem
cannot sign); see Signing for the checks.
"""

from __future__ import annotations

import hashlib
import socket
import time
from dataclasses import dataclass, field
from typing import Callable
from pathlib import Path

from .mavlink import MAVLink, MAVLinkMessage, mav

Address = tuple[str, int]

PEER_EXPIRY_S = 30.0  # a learned peer silent this long (wall time) is no longer sent to
RECV_BUFFER_BYTES = 1 << 20
UNSIGNED_ALLOWED = {mav.MAVLINK_MSG_ID_RADIO_STATUS}
SIGNING_EPOCH = 1420070400  # MAVLink 2 signing timestamps count 10 us units from 2015-01-01
NEW_STREAM_MAX_AGE = 6_000_000  # a new stream's first timestamp may be at most 1 minute (in 10 us) old


class Signing:
    """One vehicle's MAVLink 2 signing state (message_signing.md), shared by all its links.

    Incoming: the signature is verified first, and only then is the timestamp compared with the
    stream's last one and stored, so a forged frame cannot move a stream's timestamp (pymavlink
    2.4.50's check_signature stores it before verifying: one forged far-future frame would lock the
    real ground station out). Streams are (link id, system, component) as the sender signs them, in
    one table for the vehicle, so a frame captured on one UDP link is a replay on the other too.
    Outgoing: the timestamp is max(last + 1, wall clock), so a key-holding station that starts
    listening after any silence accepts the vehicle's frames as a new stream.
    """

    def __init__(self, key: bytes, wall: Callable[[], float] = time.time):
        self.key = key
        self.wall = wall
        self.streams: dict[tuple[int, int, int], int] = {}
        self.last_out = 0

    def now(self) -> int:
        return int((self.wall() - SIGNING_EPOCH) * 1e5)

    def next_timestamp(self) -> int:
        self.last_out = max(self.last_out + 1, self.now())
        return self.last_out

    def check(self, msgbuf: bytearray, src_system: int, src_component: int) -> bool:
        """pymavlink's check_signature hook: True if the frame is signed with our key and is new."""
        if hashlib.sha256(self.key + bytes(msgbuf[:-6])).digest()[:6] != bytes(msgbuf[-6:]):
            return False
        stream = (msgbuf[-13], src_system, src_component)
        stamp = int.from_bytes(msgbuf[-12:-6], "little")
        last = self.streams.get(stream)
        if last is None:
            if stamp + NEW_STREAM_MAX_AGE < self.now():
                return False
        elif stamp <= last:
            return False  # a replay, or older than what this stream has sent
        self.streams[stream] = stamp
        return True

    def install(self, mav_obj, link_id: int, allow_unsigned: Callable[[object, int], bool]) -> None:
        """Sign `mav_obj`'s frames with our key and check its incoming ones with `check`.

        Both ends use this rather than pymavlink's setup_signing, whose check stores a frame's
        timestamp before verifying its signature (one forged frame would lock a link out).
        """
        s = mav_obj.signing
        s.secret_key = self.key
        s.sign_outgoing = True
        s.link_id = link_id
        s.timestamp = self.next_timestamp()
        s.allow_unsigned_callback = allow_unsigned
        mav_obj.check_signature = self.check


@dataclass
class LinkStats:
    datagrams: int = 0
    messages: int = 0
    bad: int = 0  # bad CRC, truncated, bad prefix, unknown id, refused signature
    unsigned_refused: int = 0
    sent: int = 0
    send_errors: int = 0


def load_signing_key(path: str | Path) -> bytes:
    """A 32-byte key from a file: 32 raw bytes, 64 hex digits, or a passphrase (SHA-256, as MAVProxy)."""
    data = Path(path).read_bytes()
    if len(data) == 32:
        return data
    text = data.decode("utf-8", errors="replace").strip()
    try:
        key = bytes.fromhex(text)
        if len(key) == 32:
            return key
    except ValueError:
        pass
    if not text:
        raise ValueError(f"{path}: the signing key file is empty")
    return hashlib.sha256(text.encode()).digest()


def parse_address(text: str) -> Address:
    host, sep, port = text.rpartition(":")
    if not sep or not port.isdigit() or not 0 < int(port) < 65536:
        raise ValueError(f"expected HOST:PORT, got {text!r}")
    return (host or "127.0.0.1", int(port))


@dataclass
class Link:
    """One UDP socket bound to `bind`, sending to `remotes` plus learned peers."""

    name: str
    bind: Address
    remotes: list[Address]
    sysid: int
    compid: int = 1
    signing_key: bytes | None = None  # a Signing of its own is made from it; Endpoint shares one per key
    link_id: int = 0
    signing: Signing | None = None
    stats: LinkStats = field(default_factory=LinkStats)
    peers: dict[Address, float] = field(default_factory=dict)  # address -> last datagram (monotonic)
    gcs_heartbeat: float | None = None  # monotonic time of the last GCS heartbeat on this link
    tap: Callable[[str, bytes], None] | None = None  # sees every datagram: ("rx" | "tx", bytes), e.g. a log

    def __post_init__(self) -> None:
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        try:
            self.sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, RECV_BUFFER_BYTES)
        except OSError:
            pass
        self.sock.bind(self.bind)
        self.sock.setblocking(False)
        self.mav = MAVLink(None, self.sysid, self.compid)
        self.mav.robust_parsing = True
        if self.signing is None and self.signing_key is not None:
            self.signing = Signing(self.signing_key)
        if self.signing is not None:
            self.use_signing(self.signing)

    def use_signing(self, signing: Signing) -> None:
        """Sign with `signing`'s key and check incoming frames against its (shared) stream table."""
        self.signing = signing
        signing.install(self.mav, self.link_id, self._allow_unsigned)

    def _allow_unsigned(self, _mav, msg_id: int) -> bool:
        if msg_id in UNSIGNED_ALLOWED:
            return True
        self.stats.unsigned_refused += 1
        return False

    @property
    def local_port(self) -> int:
        return self.sock.getsockname()[1]

    def receive(self, max_datagrams: int) -> list[tuple[MAVLinkMessage, Address]]:
        """Up to max_datagrams datagrams' worth of good messages, with the sender's address."""
        out: list[tuple[MAVLinkMessage, Address]] = []
        now = time.monotonic()
        for _ in range(max_datagrams):
            try:
                data, addr = self.sock.recvfrom(65535)
            except (BlockingIOError, InterruptedError):
                break
            except OSError:  # e.g. ECONNREFUSED reported for an earlier send
                continue
            self.stats.datagrams += 1
            if self.tap is not None:
                self.tap("rx", data)
            good = self._parse(data)
            if good:
                self.peers[addr] = now
                out.extend((m, addr) for m in good)
        return out

    def _parse(self, data: bytes) -> list[MAVLinkMessage]:
        m = self.mav
        m.buf = bytearray()  # a datagram holds whole frames: never carry bytes over to the next one
        m.buf_index = 0
        m.expected_length = mav.HEADER_LEN_V1 + 2
        try:
            msgs = m.parse_buffer(data) or []
        except Exception:  # pymavlink raises on some malformed input even with robust parsing
            self.stats.bad += 1
            return []
        good = []
        for msg in msgs:
            if isinstance(msg, (mav.MAVLink_bad_data, mav.MAVLink_unknown)):
                self.stats.bad += 1
            else:
                good.append(msg)
        if m.buf_len() > 0:  # a truncated frame at the end of the datagram
            self.stats.bad += 1
        self.stats.messages += len(good)
        return good

    def targets(self) -> list[Address]:
        now = time.monotonic()
        for addr in [a for a, t in self.peers.items() if now - t > PEER_EXPIRY_S]:
            del self.peers[addr]
        return list(dict.fromkeys([*self.remotes, *self.peers]))

    def send(self, msg: MAVLinkMessage, to: Address | None = None) -> None:
        """Send to one address, or to every remote and peer; never blocks, never raises."""
        if self.signing is not None:
            self.mav.signing.timestamp = self.signing.next_timestamp()
        try:
            buf = msg.pack(self.mav)
        except Exception:
            self.stats.send_errors += 1
            return
        self.mav.seq = (self.mav.seq + 1) % 256
        if self.tap is not None:
            self.tap("tx", bytes(buf))
        for addr in [to] if to is not None else self.targets():
            try:
                self.sock.sendto(buf, addr)
                self.stats.sent += 1
            except OSError:
                self.stats.send_errors += 1

    def close(self) -> None:
        self.sock.close()
