"""The mission protocol for MISSION, FENCE and RALLY, to the letter of the MAVLink spec.

Upload: MISSION_COUNT -> we ask for each item with MISSION_REQUEST_INT (re-asking
every ITEM_TIMEOUT_S wall seconds, ITEM_RETRIES times, then cancelling) -> after the
last item the whole list is validated and the final MISSION_ACK carries the exact
MAV_MISSION_* result. The flying mission (or fence, rally) is replaced only then;
a failed or abandoned upload leaves it as it was. MISSION_ITEM_INT with QGC's non-INT
frame numbers carries 1e7-scaled lat/lon; legacy MISSION_ITEM carries degrees.
Download: MISSION_REQUEST_LIST -> MISSION_COUNT -> MISSION_ITEM_INT per request,
from a snapshot taken at the request so a concurrent upload cannot mix lists.
One upload at a time. As PX4's mavlink_mission.cpp: another partner's MISSION_COUNT
mid-upload gets MAV_MISSION_ERROR; so does a second MISSION_COUNT from the partner
once items have arrived ("busy", the upload goes on), while one before any item is
a lost request and is answered with it again; an item outside any upload, or of
another mission type, gets MAV_MISSION_ERROR (PX4 sends that ACK to its last
partner; vfc to the item's sender); the partner's MISSION_ACK(OPERATION_CANCELLED)
ends the upload at once. Opaque ids (MISSION_ACK, MISSION_COUNT, MISSION_CURRENT) are
the plan's CRC32 as PX4 computes it (plan_crc32), 0 for an empty plan, so they
change exactly when the stored plan does.
"""

from __future__ import annotations

import math
import struct
import time
import zlib
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

from ground.missionfile import MissionItem
from vfc import mission as mi
from vfc.geofence import fence_from_items
from vfc.modes import Mode

from .connection import Link
from .mavlink import MISSION_RESULT, UINT16_MAX, MAVLinkMessage, MissionAck, MissionCount, MissionCurrent, mav

if TYPE_CHECKING:
    from .endpoint import Endpoint

ITEM_TIMEOUT_S = 0.25  # devguide mission.md "Timeouts and Retries": 250 ms for items, 5 retries
ITEM_RETRIES = 5
DONE_MEMORY_S = 5.0  # re-send the final ACK if the partner re-sends its last item this soon after
MAX_ITEMS = {
    mav.MAV_MISSION_TYPE_MISSION: mi.MAX_ITEMS,
    mav.MAV_MISSION_TYPE_FENCE: 256,
    mav.MAV_MISSION_TYPE_RALLY: 32,
}
TYPE_NAMES = {
    mav.MAV_MISSION_TYPE_MISSION: "mission",
    mav.MAV_MISSION_TYPE_FENCE: "fence",
    mav.MAV_MISSION_TYPE_RALLY: "rally",
}
RALLY_POINT = mav.MAV_CMD_NAV_RALLY_POINT
GLOBAL_FRAMES = {mav.MAV_FRAME_GLOBAL, mav.MAV_FRAME_GLOBAL_RELATIVE_ALT, mav.MAV_FRAME_GLOBAL_INT,
                 mav.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT}

Partner = tuple[int, int]


@dataclass
class Upload:
    partner: Partner
    link: Link
    mission_type: int
    count: int
    items: list[MissionItem] = field(default_factory=list)
    asked: float = 0.0  # wall time of the last MISSION_REQUEST_INT
    retries: int = 0


@dataclass
class Finished:
    partner: Partner
    mission_type: int
    count: int
    result: int
    when: float


class MissionService:
    def __init__(self, ep: "Endpoint"):
        self.ep = ep
        self.flight = ep.flight
        self.commander = ep.flight.ap.commander
        self.nav = ep.flight.ap.nav
        self.fence: list[MissionItem] = []
        self.rally: list[MissionItem] = []
        self.upload: Upload | None = None
        self.finished: Finished | None = None
        self.snapshots: dict[tuple[Partner, int], list[MissionItem]] = {}
        self._ids: dict[int, tuple[list[MissionItem], int, int]] = {}  # type -> (list, its length, crc)

    def stored(self, mission_type: int) -> list[MissionItem]:
        if mission_type == mav.MAV_MISSION_TYPE_FENCE:
            return self.fence
        if mission_type == mav.MAV_MISSION_TYPE_RALLY:
            return self.rally
        return self.nav.mission

    def opaque_id(self, mission_type: int) -> int:
        """The stored plan's CRC32 (cached while the stored list is the same object of the same length)."""
        items = self.stored(mission_type)
        cached = self._ids.get(mission_type)
        if cached is None or cached[0] is not items or cached[1] != len(items):
            cached = self._ids[mission_type] = (items, len(items), plan_crc32(items))
        return cached[2]

    # ---- sending ----------------------------------------------------------------------
    def _ack(self, link: Link, partner: Partner, result: int, mission_type: int) -> None:
        opaque = self.opaque_id(mission_type) if result == mav.MAV_MISSION_ACCEPTED and mission_type in TYPE_NAMES else 0
        link.send(MissionAck(partner[0], partner[1], result, mission_type, opaque))

    def _request(self, up: Upload) -> None:
        up.asked = time.monotonic()
        up.link.send(
            mav.MAVLink_mission_request_int_message(
                up.partner[0], up.partner[1], len(up.items), up.mission_type
            )
        )

    def mission_current(self) -> MAVLinkMessage:
        nav, c = self.nav, self.commander
        total = len(nav.mission)
        if not total:
            state = mav.MISSION_STATE_NO_MISSION
        elif nav.mission_finished:
            state = mav.MISSION_STATE_COMPLETE
        elif nav.running_mission and c.mode is Mode.MISSION:
            state = mav.MISSION_STATE_ACTIVE
        elif nav.current > 0 or nav.last_reached >= 0:
            state = mav.MISSION_STATE_PAUSED
        else:
            state = mav.MISSION_STATE_NOT_STARTED
        mode = 1 if c.mode is Mode.MISSION else 2
        return MissionCurrent(
            nav.current if total else 0,
            total if total else UINT16_MAX,
            state,
            mode,
            self.opaque_id(mav.MAV_MISSION_TYPE_MISSION),
            self.opaque_id(mav.MAV_MISSION_TYPE_FENCE),
            self.opaque_id(mav.MAV_MISSION_TYPE_RALLY),
        )

    # ---- upload -----------------------------------------------------------------------
    def on_count(self, msg: MAVLinkMessage, link: Link, partner: Partner) -> None:
        mtype = msg.mission_type
        if mtype not in TYPE_NAMES:
            return self._ack(link, partner, mav.MAV_MISSION_UNSUPPORTED, mtype)
        up = self.upload
        if up is not None and up.partner != partner:
            self.ep.say("Mission upload refused: busy with another upload", mav.MAV_SEVERITY_WARNING)
            return self._ack(link, partner, mav.MAV_MISSION_ERROR, mtype)  # PX4: MAV_MISSION_ERROR
        if up is not None and up.items:
            self.ep.say(f"Mission upload busy: already receiving item {len(up.items)}", mav.MAV_SEVERITY_WARNING)
            return self._ack(link, partner, mav.MAV_MISSION_ERROR, mtype)  # the upload goes on, as PX4's
        if up is not None and up.mission_type == mtype and up.count == msg.count:
            return self._request(up)  # a repeated MISSION_COUNT: our first request was lost
        self.upload = None
        self.snapshots.pop((partner, mtype), None)
        if msg.count > MAX_ITEMS[mtype]:
            self.ep.say(
                f"{TYPE_NAMES[mtype].capitalize()} upload refused: {msg.count} items, at most "
                f"{MAX_ITEMS[mtype]}",
                mav.MAV_SEVERITY_WARNING,
            )
            return self._ack(link, partner, mav.MAV_MISSION_NO_SPACE, mtype)
        if msg.count == 0:
            return self._finish(Upload(partner, link, mtype, 0))
        self.upload = Upload(partner, link, mtype, msg.count)
        self._request(self.upload)

    def on_item_int(self, msg: MAVLinkMessage, link: Link, partner: Partner) -> None:
        self._on_item(msg, link, partner, MissionItem.from_message(msg))

    def on_item(self, msg: MAVLinkMessage, link: Link, partner: Partner) -> None:
        """Legacy MISSION_ITEM (float lat/lon), as QGC's older code paths and MAVProxy send it."""
        self._on_item(msg, link, partner, MissionItem.from_message(msg))

    def _on_item(self, msg: MAVLinkMessage, link: Link, partner: Partner, item: MissionItem) -> None:
        up = self.upload
        if up is not None and up.partner != partner:
            self.ep.say("Mission item refused: another station is uploading", mav.MAV_SEVERITY_WARNING)
            return  # PX4: "partner id mismatch", no ACK (the upload belongs to someone else)
        if up is not None and up.mission_type != msg.mission_type:
            self.ep.say(f"Mission item refused: type {msg.mission_type} during a {TYPE_NAMES[up.mission_type]} "
                        "upload", mav.MAV_SEVERITY_WARNING)
            return self._ack(link, partner, mav.MAV_MISSION_ERROR, msg.mission_type)
        if up is None:
            f = self.finished
            if (
                f is not None
                and f.partner == partner
                and f.mission_type == msg.mission_type
                and msg.seq == f.count - 1
                and time.monotonic() - f.when < DONE_MEMORY_S
            ):
                return self._ack(link, partner, f.result, f.mission_type)  # our final ACK was lost
            self.ep.say("Mission item ignored: no upload in progress", mav.MAV_SEVERITY_WARNING)
            return self._ack(link, partner, mav.MAV_MISSION_ERROR, msg.mission_type)
        if msg.seq != len(up.items):
            return  # a duplicate or an item we did not ask for yet: the retry timer asks again
        up.items.append(item)
        up.retries = 0
        if len(up.items) == up.count:
            self.upload = None
            self._finish(up)
        else:
            self._request(up)

    def _finish(self, up: Upload) -> None:
        result = self._apply(up.mission_type, up.items)
        self.finished = Finished(up.partner, up.mission_type, up.count, result, time.monotonic())
        self._ack(up.link, up.partner, result, up.mission_type)

    def _apply(self, mtype: int, items: list[MissionItem]) -> int:
        """Validate the whole list and, if good, make it the vehicle's; the MAV_MISSION_RESULT."""
        home = self.flight.home
        try:
            if mtype == mav.MAV_MISSION_TYPE_MISSION:
                mi.validate(items, home, self.flight.params)
                if not items and self.nav.running_mission:
                    self.commander.set_mode(Mode.HOLD)
                reply = self.commander.set_mission(items, home)
            elif mtype == mav.MAV_MISSION_TYPE_FENCE:
                fence_from_items(items, home)
                reply = self.commander.set_fence(items)
            else:
                _validate_rally(items)
                self.rally = list(items)
                return mav.MAV_MISSION_ACCEPTED
        except mi.MissionError as exc:
            self.ep.say(f"{TYPE_NAMES[mtype].capitalize()} refused: {exc}", mav.MAV_SEVERITY_WARNING)
            return MISSION_RESULT.get(exc.result, mav.MAV_MISSION_ERROR)
        if not reply.ok:
            self.ep.say(f"{TYPE_NAMES[mtype].capitalize()} refused: {reply.reason}", mav.MAV_SEVERITY_WARNING)
            return mav.MAV_MISSION_ERROR
        if mtype == mav.MAV_MISSION_TYPE_FENCE:
            self.fence = list(items)
        else:
            self.ep.telemetry.send_now(mav.MAVLINK_MSG_ID_MISSION_CURRENT)
        return mav.MAV_MISSION_ACCEPTED

    def tick(self) -> None:
        up = self.upload
        if up is None or time.monotonic() - up.asked < ITEM_TIMEOUT_S:
            return
        up.retries += 1
        if up.retries > ITEM_RETRIES:
            self.upload = None
            self._ack(up.link, up.partner, mav.MAV_MISSION_OPERATION_CANCELLED, up.mission_type)
        else:
            self._request(up)

    # ---- download -----------------------------------------------------------------------
    def on_request_list(self, msg: MAVLinkMessage, link: Link, partner: Partner) -> None:
        mtype = msg.mission_type
        if mtype not in TYPE_NAMES:
            return self._ack(link, partner, mav.MAV_MISSION_UNSUPPORTED, mtype)
        if self.upload is not None and self.upload.partner == partner:
            self.upload = None  # the partner has moved on
        items = self.snapshots[(partner, mtype)] = list(self.stored(mtype))
        link.send(MissionCount(partner[0], partner[1], len(items), mtype, self.opaque_id(mtype)))

    def on_request_int(self, msg: MAVLinkMessage, link: Link, partner: Partner) -> None:
        item = self._requested(msg, link, partner)
        if item is not None:
            x, y = _int_xy(item)
            link.send(
                mav.MAVLink_mission_item_int_message(
                    partner[0],
                    partner[1],
                    item.seq,
                    item.frame,
                    item.command,
                    self._current(item),
                    item.autocontinue,
                    item.param1,
                    item.param2,
                    item.param3,
                    item.param4,
                    x,
                    y,
                    item.z,
                    item.mission_type,
                )
            )

    def on_request(self, msg: MAVLinkMessage, link: Link, partner: Partner) -> None:
        """Legacy MISSION_REQUEST: answered with a float MISSION_ITEM (lat/lon in degrees)."""
        item = self._requested(msg, link, partner)
        if item is not None:
            link.send(
                mav.MAVLink_mission_item_message(
                    partner[0],
                    partner[1],
                    item.seq,
                    item.frame,
                    item.command,
                    self._current(item),
                    item.autocontinue,
                    item.param1,
                    item.param2,
                    item.param3,
                    item.param4,
                    item.x,
                    item.y,
                    item.z,
                    item.mission_type,
                )
            )

    def _requested(self, msg: MAVLinkMessage, link: Link, partner: Partner) -> MissionItem | None:
        mtype = msg.mission_type
        if mtype not in TYPE_NAMES:
            self._ack(link, partner, mav.MAV_MISSION_UNSUPPORTED, mtype)
            return None
        items = self.snapshots.get((partner, mtype))
        if items is None:
            items = self.stored(mtype)
        if not 0 <= msg.seq < len(items):
            self._ack(link, partner, mav.MAV_MISSION_INVALID_SEQUENCE, mtype)
            return None
        return items[msg.seq]

    def _current(self, item: MissionItem) -> int:
        return int(item.mission_type == mav.MAV_MISSION_TYPE_MISSION and item.seq == self.nav.current)

    def on_ack(self, msg: MAVLinkMessage, link: Link, partner: Partner) -> None:
        """The end of a download, or (OPERATION_CANCELLED from the uploading partner) of an upload."""
        self.snapshots.pop((partner, msg.mission_type), None)
        up = self.upload
        if (
            up is not None
            and up.partner == partner
            and up.mission_type == msg.mission_type
            and msg.type == mav.MAV_MISSION_OPERATION_CANCELLED
        ):
            self.upload = None  # mission.md "Canceling Operations"; the stored plan is unchanged

    # ---- the rest -----------------------------------------------------------------------
    def on_clear_all(self, msg: MAVLinkMessage, link: Link, partner: Partner) -> None:
        mtype = msg.mission_type
        types = list(TYPE_NAMES) if mtype == mav.MAV_MISSION_TYPE_ALL else [mtype]
        if mtype not in TYPE_NAMES and mtype != mav.MAV_MISSION_TYPE_ALL:
            return self._ack(link, partner, mav.MAV_MISSION_UNSUPPORTED, mtype)
        if self.upload is not None and self.upload.mission_type in types:
            self.upload = None
        result = mav.MAV_MISSION_ACCEPTED
        for t in types:
            result = self._apply(t, []) or result
        self._ack(link, partner, result, mtype)

    def on_set_current(self, msg: MAVLinkMessage, link: Link, partner: Partner) -> None:
        if 0 <= msg.seq < len(self.nav.mission):
            self.nav.set_current(msg.seq, self.commander.est)
        else:
            self.ep.say(f"Set current refused: no mission item {msg.seq}", mav.MAV_SEVERITY_WARNING)
        self.ep.telemetry.send_now(mav.MAVLINK_MSG_ID_MISSION_CURRENT)

    def on_item_reached(self, seq: int) -> None:
        msg = mav.MAVLink_mission_item_reached_message(seq)
        for lk in self.ep.links:
            lk.send(msg)


def _crc32_part(data: bytes, crc: int) -> int:
    """PX4's crc32part (NuttX): the reflected CRC-32 table walk without zlib's pre- and post-inversion."""
    return zlib.crc32(data, crc ^ 0xFFFFFFFF) ^ 0xFFFFFFFF


def plan_crc32(items: list[MissionItem]) -> int:
    """The opaque id PX4 gives a plan: crc32_for_mission_item over the items as MISSION_ITEM_INT carries
    them (packed frame u8, command u16, autocontinue u8, param1-4 f32, then x and y as their int32 bytes
    and z as f32, since PX4 reads the INT message through the float struct), chained from 0."""
    crc = 0
    for it in items:
        x, y = _int_xy(it)
        data = struct.pack("<BHB4fiif", it.frame, it.command, it.autocontinue, it.param1, it.param2,
                           it.param3, it.param4, x, y, it.z)
        crc = _crc32_part(data, crc)
    return crc


def _int_xy(item: MissionItem) -> tuple[int, int]:
    try:
        return item.to_int_fields()
    except ValueError:  # a legacy float MISSION_ITEM with a fractional MISSION-frame x/y
        return tuple(int(round(v)) if math.isfinite(v) else 0 for v in (item.x, item.y))  # type: ignore[return-value]


def _validate_rally(items: list[MissionItem]) -> None:
    for seq, it in enumerate(items):
        if it.command != RALLY_POINT:
            raise mi.MissionError(
                seq, f"command {it.command} is not a rally point", "MAV_MISSION_UNSUPPORTED"
            )
        if it.frame not in GLOBAL_FRAMES:
            raise mi.MissionError(
                seq, f"rally frame {it.frame} is not supported", "MAV_MISSION_UNSUPPORTED_FRAME"
            )
        for value, lim, code in (
            (it.x, 90.0, "MAV_MISSION_INVALID_PARAM5"),
            (it.y, 180.0, "MAV_MISSION_INVALID_PARAM6"),
            (it.z, math.inf, "MAV_MISSION_INVALID_PARAM7"),
        ):
            if not (math.isfinite(value) and abs(value) <= lim):
                raise mi.MissionError(seq, f"rally point coordinate {value} is invalid", code)
