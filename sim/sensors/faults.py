"""The fault table: the one place a sensor's output can be switched off, frozen or offset.

MAV_CMD_INJECT_FAILURE, `vfc fly --fail` and sweeps drive it (vfc.failures writes the
entries); here it is the hook every sample passes through. A fault can also sit on a part
of a sample (SUBSENSORS: the IMU's gyro and accelerometer halves), and an offset can grow
at a constant rate from a start time (GNSS "wrong": a jump that then drifts), and samples can be held
back and delivered late (GNSS "delayed": each fix arrives `period` s later than it should, at the first
of the receiver's later arrivals, still stamped with its own time of validity).
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass

import numpy as np

from .layout import G_TARR, I_ACC, I_GYRO

KINDS = ("off", "stuck", "offset", "slow", "intermittent", "delayed")
# parts of one sensor's sample that can fail on their own: name -> (sensor, value slots)
SUBSENSORS = {"gyro": ("imu", (I_GYRO, I_GYRO + 3)), "accel": ("imu", (I_ACC, I_ACC + 3))}
_PARTS = {owner: tuple(p for p, (o, _) in SUBSENSORS.items() if o == owner) for owner, _ in SUBSENSORS.values()}


@dataclass
class Fault:
    kind: str                       # "off": no samples; "stuck": the last good value; "offset": value + offset;
                                    # "slow": at most one sample per `period`; "intermittent": `period` s of
                                    # samples, then `period` s of none, from t0; "delayed": every sample
                                    # `period` s late (GNSS only: its arrival slot is rewritten)
    offset: tuple[float, ...] = ()  # added to the sample's value slots, in order (for "offset")
    rate: tuple[float, ...] = ()    # the offset grows by this per second of sample time after t0 ("offset")
    t0: float = 0.0
    period: float = 1.0             # s ("slow", "intermittent")

    def __post_init__(self) -> None:
        if self.kind not in KINDS:
            raise ValueError(f"unknown fault kind {self.kind!r} (choose from {', '.join(KINDS)})")


class FaultTable:
    def __init__(self):
        self.faults: dict[str, Fault] = {}
        self.last: dict[str, np.ndarray] = {}
        self.held: dict[str, deque] = {}  # samples a "delayed" fault holds back

    def set(self, sensor: str, fault: Fault | None) -> None:
        """Set or clear (None) the fault of a sensor or of a part of one (a SUBSENSORS name)."""
        self.held.pop(sensor, None)  # a new fault, or none: what was held back is lost, as a reset receiver's
        if fault is None:
            self.faults.pop(sensor, None)
        else:
            self.faults[sensor] = fault

    def apply(self, sensor: str, sample: np.ndarray, values: tuple[int, int]) -> np.ndarray | None:
        """The sample as the faulty sensor would deliver it (slot 0, the time, is never touched)."""
        if not self.faults:  # (no fault anywhere: what _one does for each part, without the lookups)
            last = self.last
            last[sensor] = sample
            for part in _PARTS.get(sensor, ()):
                last[part] = sample
            return sample
        out: np.ndarray | None = self._one(sensor, sample, sample, values)
        for part in _PARTS.get(sensor, ()):
            if out is not None:
                out = self._one(part, sample, out, SUBSENSORS[part][1])
        return out

    def _one(self, key: str, raw: np.ndarray, sample: np.ndarray, values: tuple[int, int]) -> np.ndarray | None:
        fault = self.faults.get(key)
        if fault is None:
            self.last[key] = raw
            return sample
        if fault.kind == "off":
            return None
        t = float(raw[0])
        if fault.kind == "slow":
            kept = self.last.get(key + ":slow")
            if kept is not None and t - kept[0] < fault.period - 1e-9:
                return None
            self.last[key + ":slow"] = raw
            return sample
        if fault.kind == "intermittent":
            return sample if int((t - fault.t0) // fault.period) % 2 == 0 else None
        if fault.kind == "delayed":
            held = self.held.setdefault(key, deque())
            held.append(sample)
            due = None
            while held and float(held[0][0]) + fault.period <= t + 1e-9:
                due = held.popleft()  # the newest one that is late enough; older ones are superseded
            if due is None:
                return None
            due = due.copy()
            due[G_TARR] = raw[G_TARR]
            return due
        lo, hi = values
        out = sample.copy()
        if fault.kind == "stuck":
            if key in self.last:
                out[lo:hi] = self.last[key][lo:hi]
        else:
            n = hi - lo
            off = np.zeros(n)
            off[:len(fault.offset)] = fault.offset[:n]
            if fault.rate:
                grow = np.zeros(n)
                grow[:len(fault.rate)] = fault.rate[:n]
                off += grow * max(0.0, float(sample[0]) - fault.t0)
            out[lo:hi] += off
        return out
