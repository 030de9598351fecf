"""PX4's flight modes as they travel in HEARTBEAT.custom_mode (px4_custom_mode.h): main << 16 | sub << 24.

The ground station's own table, so it needs nothing from vfc and works against PX4 too.
"""

from __future__ import annotations

MODES = {  # name as QGC shows it -> (main, sub)
    "Manual": (1, 0), "Altitude": (2, 0), "Position": (3, 0), "Orbit": (3, 1), "Acro": (5, 0),
    "Offboard": (6, 0), "Stabilized": (7, 0), "Ready": (4, 1), "Takeoff": (4, 2), "Hold": (4, 3),
    "Mission": (4, 4), "Return": (4, 5), "Land": (4, 6), "Follow Me": (4, 8), "Precision Land": (4, 9),
}
ALIASES = {"loiter": "Hold", "rtl": "Return", "auto": "Mission", "posctl": "Position", "altctl": "Altitude",
           "offboard": "Offboard", "follow": "Follow Me", "precland": "Precision Land"}


def mode_name(custom_mode: int) -> str:
    main, sub = (custom_mode >> 16) & 0xFF, (custom_mode >> 24) & 0xFF
    for name, (m, s) in MODES.items():
        if m == main and s == sub:
            return name
    for name, (m, s) in MODES.items():
        if m == main and main != 4 and s == 0:
            return name
    return f"custom {main}/{sub}"


def mode_numbers(name: str) -> tuple[int, int]:
    key = name.strip()
    for candidate in (key, ALIASES.get(key.lower(), "")):
        for mode, numbers in MODES.items():
            if mode.lower() == candidate.lower():
                return numbers
    raise ValueError(f"unknown mode {name!r} (modes: {', '.join(MODES)})")
