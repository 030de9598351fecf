"""The parameter protocol over the autopilot's registry (fixed 0-based indices, INT32 byte-wise).

PARAM_REQUEST_LIST streams every parameter, paced on wall time so a ground
station's socket buffer never overflows; PARAM_REQUEST_READ works by index and by
name; PARAM_SET is range-checked by the registry and always echoed with PARAM_VALUE
on every link (the old value, and a STATUSTEXT, when refused). A PARAM_SET whose
param_type is not the parameter's is refused (PX4's mavlink_parameters.cpp: "param
types mismatch", nothing written): decoding a REAL32's bits as INT32 would store
garbage, and converting silently would hide a client bug. With a parameter file,
every accepted PARAM_SET is saved at once.
"""

from __future__ import annotations

import sys
import time
from collections import deque
from pathlib import Path
from typing import TYPE_CHECKING

from vfc.params import ParamError, decode_param_value, encode_param_value, mav_param_type

from .connection import Link
from .mavlink import MAVLinkMessage, mav

if TYPE_CHECKING:
    from .endpoint import Endpoint

LIST_RATE_PER_S = 1000.0  # PARAM_VALUEs per wall second during a list download (MockLink: one per 2 ms)
LIST_BURST = 20


class ParamService:
    def __init__(self, ep: "Endpoint", params_file: Path | None = None):
        self.ep = ep
        self.registry = ep.flight.params
        self.params_file = params_file
        self._queue: deque[tuple[Link, int]] = deque()
        self._budget = 0.0
        self._last = time.monotonic()

    def value_message(self, index: int) -> MAVLinkMessage:
        reg = self.registry
        name = reg.name_at(index)
        d = reg.definition(name)
        return mav.MAVLink_param_value_message(
            name.encode(), encode_param_value(reg.get(name), d.type), mav_param_type(d.type), len(reg), index
        )

    # ---- messages -----------------------------------------------------------------------
    def on_request_list(self, msg: MAVLinkMessage, link: Link) -> None:
        self._queue = deque(item for item in self._queue if item[0] is not link)
        self._queue.extend((link, i) for i in range(len(self.registry)))

    def on_request_read(self, msg: MAVLinkMessage, link: Link) -> None:
        if msg.param_index >= 0:
            if msg.param_index < len(self.registry):
                link.send(self.value_message(msg.param_index))
            return
        name = _name(msg.param_id)
        if name in self.registry:
            link.send(self.value_message(self.registry.index(name)))

    def on_set(self, msg: MAVLinkMessage, link: Link) -> None:
        reg = self.registry
        name = _name(msg.param_id)
        if name not in reg:
            self.ep.say(f"Parameter {name!r} does not exist", mav.MAV_SEVERITY_WARNING)
            return
        d = reg.definition(name)
        if msg.param_type != mav_param_type(d.type):
            self.ep.say(
                f"Parameter {name}: type {msg.param_type} does not match its type {mav_param_type(d.type)} "
                f"({d.type}), not set",
                mav.MAV_SEVERITY_WARNING,
            )
        else:
            value = decode_param_value(msg.param_value, d.type)  # NaN/inf REAL32 values: the registry refuses
            try:
                if reg.get(name) != value:
                    reg.set(name, value)
                    self._save()
            except ParamError as exc:
                self.ep.say(str(exc), mav.MAV_SEVERITY_WARNING)
        msg_out = self.value_message(reg.index(name))
        for lk in self.ep.links:
            lk.send(msg_out)

    def _save(self) -> None:
        if self.params_file is None:
            return
        try:
            self.registry.save(self.params_file, sysid=self.ep.sysid)
        except OSError as exc:
            print(f"vfc run: cannot save parameters to {self.params_file}: {exc}", file=sys.stderr)

    # ---- periodic -----------------------------------------------------------------------
    def tick(self) -> None:
        now = time.monotonic()
        self._budget = min(LIST_BURST, self._budget + (now - self._last) * LIST_RATE_PER_S)
        self._last = now
        while self._queue and self._budget >= 1.0:
            link, index = self._queue.popleft()
            link.send(self.value_message(index))
            self._budget -= 1.0


def _name(param_id: str | bytes) -> str:
    if isinstance(param_id, bytes):
        param_id = param_id.decode("ascii", errors="replace")
    return param_id.split("\0", 1)[0].strip()
