"""The fault table: the one place a sensor's output can be switched off, frozen or offset.

A later issue drives it from MAV_CMD_INJECT_FAILURE, `--fail` and sweeps; here it is the
hook every sample passes through, so that work only writes entries.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

KINDS = ("off", "stuck", "offset")


@dataclass
class Fault:
    kind: str                       # "off": no samples; "stuck": the last good value; "offset": value + offset
    offset: tuple[float, ...] = ()  # added to the sample's value slots, in order (for "offset")

    def __post_init__(self) -> None:
        if self.kind not in KINDS:
            raise ValueError(f"unknown fault kind {self.kind!r} (choose from {', '.join(KINDS)})")


class FaultTable:
    def __init__(self):
        self.faults: dict[str, Fault] = {}
        self.last: dict[str, np.ndarray] = {}

    def set(self, sensor: str, fault: Fault | None) -> None:
        if fault is None:
            self.faults.pop(sensor, None)
        else:
            self.faults[sensor] = fault

    def apply(self, sensor: str, sample: np.ndarray, values: tuple[int, int]) -> np.ndarray | None:
        """The sample as the faulty sensor would deliver it (slot 0, the time, is never touched)."""
        fault = self.faults.get(sensor)
        if fault is None:
            self.last[sensor] = sample
            return sample
        if fault.kind == "off":
            return None
        lo, hi = values
        out = sample.copy()
        if fault.kind == "stuck":
            if sensor in self.last:
                out[lo:hi] = self.last[sensor][lo:hi]
        else:
            off = np.zeros(hi - lo)
            off[:len(fault.offset)] = fault.offset[:hi - lo]
            out[lo:hi] += off
        return out
