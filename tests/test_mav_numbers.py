"""Issue 11 acceptance 5: no MAV_CMD / MAV_FRAME / MAV_MISSION number is typed into the project's source;
they all come from pymavlink's dialect. A grep over every module, with the patterns shown to catch the
forms they forbid."""

from __future__ import annotations

import re
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("sim", "vfc", "ground", "logs", "missions")
_INTS = r"(frozenset\(|set\(|\(|\[|\{)?\s*-?\d+(\s*,\s*-?\d+)*\s*[)\]}]*\)?"
PATTERNS = [
    # a name for a command, frame or mission type/result bound to literal numbers
    re.compile(r"^\s*(?!\w*VERSION\b)\w*(CMD|FRAMES?|MISSION_TYPE|MISSION_RESULT|MAV_MISSION|FENCE_\w+|RALLY\w*|HERE_OK)"
               r"\w*(\s*,\s*\w+)*\s*=\s*" + _INTS + r"\s*(#.*)?$"),
    # an item's command / frame / mission type compared with literal numbers
    re.compile(r"\.(command|frame|mission_type)\s*(==|!=|>=|<=|<|>|in|not in)\s*" + _INTS),
    re.compile(r"[\"'](command|frame|mission_type)[\"']\s*[:,]\s*\d+"),
]
UINT16_MAX = "65535"  # `0 <= item.command <= 65535` checks the field's range, not a command


def _hit(line: str) -> bool:
    return UINT16_MAX not in line and any(p.search(line) for p in PATTERNS)


def offending(text: str) -> list[str]:
    return [line.strip() for line in text.splitlines() if _hit(line)]


def test_the_patterns_catch_hand_typed_numbers():
    bad = ["CMD_NAV_WAYPOINT = 16", "GLOBAL_FRAMES = {0, 3, 5, 6}", "FENCE_A, FENCE_B = 5000, 5001",
           "RALLY_POINT = 5100", "MISSION_TYPE_FENCE = 1", "    if it.command == 20:",
           "if m.mission_type == 0 and x:", "if item.frame in (0, 5) else 1", '{"command": 22, "frame": 3}',
           'getattr(m, "mission_type", 0) == t', 'int(obj.get("frame", 0))']
    good = ["CMD_NAV_WAYPOINT = mav.MAV_CMD_NAV_WAYPOINT", "if it.command == CMD_NAV_LAND:",
            "_PLAN_MISSION_VERSION = 2", "_PLAN_FENCE_VERSION = 2", "if not 0 <= item.command <= 65535:", "x = plant.initial_state(position=(0, 0, -1))"]
    assert [offending(b) for b in bad] == [[b.strip()] for b in bad]
    assert [offending(g) for g in good] == [[] for _ in good]


# common.xml numbers that the pinned pymavlink release does not define yet: allowed only in the one line
# that names them, and only while pymavlink lacks them (the test fails once it has them, to switch over)
MISSING_FROM_PYMAVLINK = {
    "UNSUPPORTED_MAV_FRAME": "vfc/link/mavlink.py",  # MAV_RESULT_COMMAND_UNSUPPORTED_MAV_FRAME
}


def test_no_mavlink_number_is_defined_in_the_source():
    from pymavlink.dialects.v20 import common

    for name in MISSING_FROM_PYMAVLINK:
        full = name if name.startswith("MAV_") else f"MAV_RESULT_COMMAND_{name}"
        assert not hasattr(common, full), f"pymavlink now defines {full}: use it instead of the literal"
    found = []
    for pkg in PACKAGES:
        for path in sorted((ROOT / pkg).rglob("*.py")):
            rel = str(path.relative_to(ROOT))
            for line in offending(path.read_text(encoding="utf-8")):
                if not any(line.startswith(f"{n} =") and rel == f for n, f in MISSING_FROM_PYMAVLINK.items()):
                    found.append(f"{rel}: {line}")
    assert found == []
