"""Flight modes with PX4's semantics and custom_mode numbers (px4_custom_mode.h)."""

from __future__ import annotations

from enum import Enum

# PX4 main modes
MAIN_MANUAL, MAIN_ALTCTL, MAIN_POSCTL, MAIN_AUTO, MAIN_ACRO, MAIN_OFFBOARD, MAIN_STABILIZED = 1, 2, 3, 4, 5, 6, 7
# PX4 AUTO sub modes
SUB_READY, SUB_TAKEOFF, SUB_LOITER, SUB_MISSION, SUB_RTL, SUB_LAND = 1, 2, 3, 4, 5, 6
SUB_POSCTL_ORBIT = 1


class Mode(Enum):
    """(name as QGC shows it, PX4 main mode, PX4 sub mode)."""

    ALTITUDE = ("Altitude", MAIN_ALTCTL, 0)
    POSITION = ("Position", MAIN_POSCTL, 0)
    ORBIT = ("Orbit", MAIN_POSCTL, SUB_POSCTL_ORBIT)
    HOLD = ("Hold", MAIN_AUTO, SUB_LOITER)
    MISSION = ("Mission", MAIN_AUTO, SUB_MISSION)
    TAKEOFF = ("Takeoff", MAIN_AUTO, SUB_TAKEOFF)
    LAND = ("Land", MAIN_AUTO, SUB_LAND)
    RETURN = ("Return", MAIN_AUTO, SUB_RTL)
    OFFBOARD = ("Offboard", MAIN_OFFBOARD, 0)

    @property
    def label(self) -> str:
        return self.value[0]

    @property
    def custom_mode(self) -> int:
        """PX4's HEARTBEAT custom_mode: main << 16 | sub << 24."""
        return (self.value[1] << 16) | (self.value[2] << 24)

    @classmethod
    def from_px4(cls, main: int, sub: int = 0) -> "Mode | None":
        for m in cls:
            if m.value[1] == main and (m.value[2] == sub or (main != MAIN_AUTO and sub == 0 and m.value[2] == 0)):
                return m
        if main == MAIN_AUTO and sub == SUB_READY:
            return cls.HOLD
        return None

    @classmethod
    def parse(cls, text: str) -> "Mode":
        key = text.strip().upper().replace(" ", "_")
        aliases = {"LOITER": "HOLD", "RTL": "RETURN", "POSCTL": "POSITION", "ALTCTL": "ALTITUDE",
                   "AUTO": "MISSION"}
        key = aliases.get(key, key)
        try:
            return cls[key]
        except KeyError:
            raise ValueError(f"unknown mode {text!r} (modes: {', '.join(m.label for m in cls)})") from None


AUTO_MODES = {Mode.HOLD, Mode.MISSION, Mode.TAKEOFF, Mode.LAND, Mode.RETURN, Mode.ORBIT}
