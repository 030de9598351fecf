"""Read and write QGroundControl mission files: `.plan` (JSON) and `QGC WPL 110` (text).

The model is what a PX4-style vehicle holds: mission items numbered from 0 with no home item
(home is kept apart in `Mission.home`), plus fence and rally items. Both file formats count the
home position as item 0, so DO_JUMP targets are shifted by one on the way in and out.

Checks here are syntactic and structural only (numbers are numbers, frames are MAV_FRAME values,
the JSON has QGC's layout). Whether a mission can be flown (altitudes, supported commands) is the
autopilot's decision. The one exception is a NAV item in a global frame without a finite
latitude/longitude: no file format can make that meaningful, so it is reported here.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field, fields, replace
from pathlib import Path
from typing import Any

import os

os.environ.setdefault("MAVLINK20", "1")

from pymavlink import mavutil  # noqa: E402

from logs.geodesy import EARTH_RADIUS_M, global_to_local, local_to_global  # noqa: E402,F401

_mav = mavutil.mavlink

# MAV_FRAME (common.xml, from pymavlink's dialect). 13-19 are reserved, so they are rejected.
FRAME_GLOBAL = _mav.MAV_FRAME_GLOBAL
FRAME_LOCAL_NED = _mav.MAV_FRAME_LOCAL_NED
FRAME_MISSION = _mav.MAV_FRAME_MISSION
FRAME_GLOBAL_RELATIVE_ALT = _mav.MAV_FRAME_GLOBAL_RELATIVE_ALT
GLOBAL_FRAMES = frozenset({_mav.MAV_FRAME_GLOBAL, _mav.MAV_FRAME_GLOBAL_RELATIVE_ALT, _mav.MAV_FRAME_GLOBAL_INT,
                           _mav.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, _mav.MAV_FRAME_GLOBAL_TERRAIN_ALT,
                           _mav.MAV_FRAME_GLOBAL_TERRAIN_ALT_INT})
LOCAL_FRAMES = frozenset({_mav.MAV_FRAME_LOCAL_NED, _mav.MAV_FRAME_LOCAL_ENU, _mav.MAV_FRAME_LOCAL_OFFSET_NED,
                          _mav.MAV_FRAME_BODY_NED, _mav.MAV_FRAME_BODY_OFFSET_NED, _mav.MAV_FRAME_BODY_FRD,
                          _mav.MAV_FRAME_LOCAL_FRD, _mav.MAV_FRAME_LOCAL_FLU})
KNOWN_FRAMES = GLOBAL_FRAMES | LOCAL_FRAMES | {FRAME_MISSION}

# MAV_CMD numbers this module (or its mission generator) needs by name.
CMD_NAV_WAYPOINT = _mav.MAV_CMD_NAV_WAYPOINT
CMD_NAV_LOITER_UNLIM = _mav.MAV_CMD_NAV_LOITER_UNLIM
CMD_NAV_LOITER_TURNS = _mav.MAV_CMD_NAV_LOITER_TURNS
CMD_NAV_LOITER_TIME = _mav.MAV_CMD_NAV_LOITER_TIME
CMD_NAV_RETURN_TO_LAUNCH = _mav.MAV_CMD_NAV_RETURN_TO_LAUNCH
CMD_NAV_LAND = _mav.MAV_CMD_NAV_LAND
CMD_NAV_TAKEOFF = _mav.MAV_CMD_NAV_TAKEOFF
CMD_DO_ORBIT = _mav.MAV_CMD_DO_ORBIT
CMD_NAV_LAST = _mav.MAV_CMD_NAV_LAST  # commands below this are NAV commands
CMD_CONDITION_YAW = _mav.MAV_CMD_CONDITION_YAW
CMD_DO_JUMP = _mav.MAV_CMD_DO_JUMP
CMD_DO_CHANGE_SPEED = _mav.MAV_CMD_DO_CHANGE_SPEED
CMD_FENCE_RETURN_POINT = _mav.MAV_CMD_NAV_FENCE_RETURN_POINT
CMD_FENCE_POLYGON_INCLUSION = _mav.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION
CMD_FENCE_POLYGON_EXCLUSION = _mav.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_EXCLUSION
CMD_FENCE_CIRCLE_INCLUSION = _mav.MAV_CMD_NAV_FENCE_CIRCLE_INCLUSION
CMD_FENCE_CIRCLE_EXCLUSION = _mav.MAV_CMD_NAV_FENCE_CIRCLE_EXCLUSION
CMD_RALLY_POINT = _mav.MAV_CMD_NAV_RALLY_POINT

MISSION_TYPE_MISSION = _mav.MAV_MISSION_TYPE_MISSION
MISSION_TYPE_FENCE = _mav.MAV_MISSION_TYPE_FENCE
MISSION_TYPE_RALLY = _mav.MAV_MISSION_TYPE_RALLY

INT32_MAX = 2**31 - 1  # MISSION_ITEM_INT's "no value" for x/y, the integer twin of NaN

WPL_HEADER = "QGC WPL 110"
WPL_COLUMNS = ("index", "current", "frame", "command", "param1", "param2", "param3", "param4",
               "x", "y", "z", "autocontinue")

# What QGC writes in a PX4 multirotor plan (PlanMasterController/MissionController::save).
_PLAN_FILE_VERSION = 1
_PLAN_MISSION_VERSION = 2
_PLAN_FENCE_VERSION = 2
_PLAN_RALLY_VERSION = 2
_PLAN_SHAPE_VERSION = 1
_FIRMWARE_PX4 = 12
_VEHICLE_QUADROTOR = 2
_ALT_MODE_RELATIVE = 1
# QGroundControlQmlGlobal::AltMode per frame: 1 relative, 2 absolute, 4 terrain frame.
_ALT_MODE = {_mav.MAV_FRAME_GLOBAL: 2, _mav.MAV_FRAME_GLOBAL_INT: 2, _mav.MAV_FRAME_GLOBAL_RELATIVE_ALT: 1,
             _mav.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT: 1, _mav.MAV_FRAME_GLOBAL_TERRAIN_ALT: 4,
             _mav.MAV_FRAME_GLOBAL_TERRAIN_ALT_INT: 4}
_FLATTENED_COMPLEX = ("survey", "CorridorScan")  # these store their generated items in the file

_PARAMS = ("param1", "param2", "param3", "param4", "x", "y", "z")
_PLAN_LABELS = {"frame": "frame", "command": "command", "current": "current",
                "autocontinue": "autoContinue", **{p: f"params[{i}]" for i, p in enumerate(_PARAMS)}}
_WPL_LABELS = {name: name for name in WPL_COLUMNS}


class MissionFileError(ValueError):
    """A mission that cannot be read or written. str() is one line: file, where, field, problem."""

    def __init__(self, source: str, problem: str, where: str | None = None, field: str | None = None):
        self.source, self.problem, self.where, self.field = source, problem, where, field
        text = ": ".join(part for part in (source, where, field, problem) if part)
        super().__init__(text.replace("\r", " ").replace("\n", " "))


def _same(a: Any, b: Any) -> bool:
    """Equality that treats NaN as equal to NaN, because NaN is a value in mission params."""
    if isinstance(a, float) and isinstance(b, float) and math.isnan(a) and math.isnan(b):
        return True
    return a == b


@dataclass(frozen=True)
class MissionItem:
    """One MISSION_ITEM as a vehicle stores it.

    Global frames: x = latitude deg, y = longitude deg (not 1e7-scaled), z = altitude m.
    LOCAL_NED: x, y, z = metres north, east, down. MISSION: x, y, z are params 5-7 as given.
    """

    seq: int
    frame: int
    command: int
    current: int = 0
    autocontinue: int = 1
    param1: float = 0.0
    param2: float = 0.0
    param3: float = 0.0
    param4: float = 0.0
    x: float = 0.0
    y: float = 0.0
    z: float = 0.0
    mission_type: int = MISSION_TYPE_MISSION

    def is_global(self) -> bool:
        return self.frame in GLOBAL_FRAMES

    def equivalent(self, other: MissionItem) -> bool:
        """Field-by-field equality with NaN == NaN (the dataclass == says NaN != NaN)."""
        return all(_same(getattr(self, f.name), getattr(other, f.name)) for f in fields(self))

    def to_int_fields(self) -> tuple[int, int]:
        """x, y as MISSION_ITEM_INT carries them.

        Global frames: degrees * 1e7; local frames: metres * 1e4 (MAVLink's rule); MISSION frame:
        unscaled, as QGC sends it. NaN becomes INT32_MAX, MAVLink's integer "unset".
        """
        scale = _int_scale(self.frame)
        return _to_int(self.x, scale, "x"), _to_int(self.y, scale, "y")

    @classmethod
    def from_message(cls, msg: Any) -> MissionItem:
        """An item from a pymavlink MISSION_ITEM_INT (scaled integers) or legacy MISSION_ITEM (floats)."""
        fields = (msg.seq, msg.frame, msg.command, msg.current, msg.autocontinue, msg.param1, msg.param2,
                  msg.param3, msg.param4)
        mission_type = getattr(msg, "mission_type", MISSION_TYPE_MISSION)
        if msg.get_type() == "MISSION_ITEM_INT":
            return cls.from_int_fields(*fields, msg.x, msg.y, msg.z, mission_type)
        return cls(*fields[:5], *(float(v) for v in fields[5:]), float(msg.x), float(msg.y), float(msg.z),
                   mission_type)

    @classmethod
    def from_int_fields(cls, seq: int, frame: int, command: int, current: int, autocontinue: int,
                        param1: float, param2: float, param3: float, param4: float,
                        x: int, y: int, z: float, mission_type: int = MISSION_TYPE_MISSION) -> MissionItem:
        """The inverse of to_int_fields: build an item from MISSION_ITEM_INT fields."""
        scale = _int_scale(frame)
        return cls(seq, frame, command, current, autocontinue, float(param1), float(param2),
                   float(param3), float(param4), _from_int(x, scale), _from_int(y, scale), float(z),
                   mission_type)


def _int_scale(frame: int) -> float:
    if frame in GLOBAL_FRAMES:
        return 1e7
    return 1e4 if frame in LOCAL_FRAMES else 1.0


def _to_int(value: float, scale: float, name: str) -> int:
    if math.isnan(value):
        return INT32_MAX
    scaled = value * scale
    if not math.isfinite(scaled) or not -(2**31) <= round(scaled) < INT32_MAX:
        raise ValueError(f"{name}={value!r} does not fit MISSION_ITEM_INT (x{scale:g})")
    if scale == 1.0 and not float(value).is_integer():
        raise ValueError(f"{name}={value!r}: MISSION_ITEM_INT carries MISSION-frame x/y as integers")
    return round(scaled)


def _from_int(value: int, scale: float) -> float:
    return math.nan if value == INT32_MAX else value / scale


@dataclass
class Mission:
    """A vehicle's plan: mission items (seq from 0, home not included), home, fence and rally."""

    items: list[MissionItem] = field(default_factory=list)
    home: tuple[float, float, float] | None = None  # latitude deg, longitude deg, altitude m AMSL
    fence: list[MissionItem] = field(default_factory=list)
    rally: list[MissionItem] = field(default_factory=list)
    cruise_speed: float | None = None
    hover_speed: float | None = None
    source: str | None = None
    # the plan's declared requirements (its "vfc" block): {"requirements": NAME, "limits": {KEY: number}}
    requirements: dict | None = None

    def equivalent(self, other: Mission) -> bool:
        """Same plan, NaN == NaN, ignoring where it was read from."""
        def same_items(a: list[MissionItem], b: list[MissionItem]) -> bool:
            return len(a) == len(b) and all(x.equivalent(y) for x, y in zip(a, b))

        same_home = (self.home is None and other.home is None) or (
            self.home is not None and other.home is not None
            and all(_same(float(a), float(b)) for a, b in zip(self.home, other.home)))
        return (same_home and same_items(self.items, other.items) and same_items(self.fence, other.fence)
                and same_items(self.rally, other.rally) and self.cruise_speed == other.cruise_speed
                and self.hover_speed == other.hover_speed)


# ---------------------------------------------------------------------------------------------
# Local <-> global: PX4's azimuthal equidistant projection, one module for all of vfc (logs.geodesy)


def local_target(item: MissionItem, home: tuple[float, float, float]) -> tuple[float, float, float]:
    """An item's position as (north, east, down) metres from home; NaN north/east = "where it is".

    LOCAL_NED items are already local; GLOBAL and GLOBAL_INT altitudes are AMSL, the
    other global frames relative to home. Latitude and longitude both 0 (or NaN) mean
    the vehicle's current position, as PX4 reads a take-off or landing item.
    """
    if item.frame in LOCAL_FRAMES:
        return item.x, item.y, item.z
    rel_alt = item.z - home[2] if item.frame in (_mav.MAV_FRAME_GLOBAL, _mav.MAV_FRAME_GLOBAL_INT) else item.z
    if math.isnan(item.x) or math.isnan(item.y) or (item.x == 0.0 and item.y == 0.0):
        return math.nan, math.nan, -rel_alt
    north, east, _ = global_to_local(home, item.x, item.y, 0.0)
    return north, east, -rel_alt


# ---------------------------------------------------------------------------------------------
# Shared checks


def _show(value: Any) -> str:
    """A short one-line rendering of a bad value for an error message."""
    try:
        text = json.dumps(value)
    except (TypeError, ValueError):
        text = repr(value)
    return text if len(text) <= 40 else text[:37] + "..."


def _meaning(attr: str, frame: int) -> str:
    """What params 5-7 mean in this frame, so messages say "altitude" rather than "z"."""
    if attr not in ("x", "y", "z"):
        return attr
    index = "xyz".index(attr)
    if frame in GLOBAL_FRAMES:
        return ("latitude", "longitude", "altitude")[index]
    if frame == FRAME_LOCAL_NED:
        return ("north", "east", "down")[index]
    if frame == FRAME_MISSION:
        return ("param5", "param6", "param7")[index]
    return attr


def _label(labels: dict[str, str], attr: str, frame: int) -> str:
    base, meaning = labels[attr], _meaning(attr, frame)
    return base if base == meaning else f"{base} ({meaning})"


def _check_item(item: MissionItem, name: str, where: str, labels: dict[str, str]) -> None:
    """The checks every item passes on its way in or out of a file."""
    def fail(attr: str, problem: str) -> MissionFileError:
        return MissionFileError(name, problem, where, _label(labels, attr, item.frame))

    if item.frame not in KNOWN_FRAMES:
        raise fail("frame", f"{item.frame} is not a MAV_FRAME value")
    if not 0 <= item.command <= 65535:
        raise fail("command", f"{item.command} is not a MAV_CMD value (0-65535)")
    for attr in ("current", "autocontinue"):
        if getattr(item, attr) not in (0, 1):
            raise fail(attr, f"expected 0 or 1, got {getattr(item, attr)}")
    if item.is_global() and CMD_NAV_WAYPOINT <= item.command < CMD_NAV_LAST:
        for attr in ("x", "y"):
            if not math.isfinite(getattr(item, attr)):
                value = getattr(item, attr)
                raise fail(attr, f"a NAV item in a global frame needs a finite value, got {value}")


def _check_numbering(items: list[MissionItem], mission_type: int, name: str, what: str) -> None:
    for index, item in enumerate(items):
        if item.seq != index or item.mission_type != mission_type:
            raise MissionFileError(name, f"expected seq {index} and mission_type {mission_type}, got seq "
                                   f"{item.seq} and mission_type {item.mission_type}", f"{what} {index}")


def _jump_target(value: float, first: int, last: int, what: str, name: str, where: str, label: str) -> int:
    """A DO_JUMP param1 checked to be a whole number in first..last (the numbering `what` names)."""
    if not (math.isfinite(value) and value.is_integer() and first <= value <= last):
        raise MissionFileError(name, f"expected {what} ({first}..{last}), got {value:g}", where, label)
    return int(value)


def _read(path: str | Path) -> str:
    try:
        return Path(path).read_text(encoding="utf-8-sig")
    except OSError as exc:
        raise MissionFileError(str(path), f"cannot read file: {exc.strerror or exc}") from exc
    except UnicodeDecodeError as exc:
        raise MissionFileError(str(path), f"not UTF-8 text ({exc.reason} at byte {exc.start})") from exc


def _write(path: str | Path, text: str) -> None:
    try:
        Path(path).write_text(text, encoding="utf-8")
    except OSError as exc:
        raise MissionFileError(str(path), f"cannot write file: {exc.strerror or exc}") from exc


def load(path: str | Path) -> Mission:
    """Read a .plan or QGC WPL 110 file, recognised by its content rather than its name."""
    text = _read(path)
    if text.lstrip().startswith("{"):
        return loads_plan(text, str(path))
    first = next((line.strip() for line in text.splitlines() if line.strip()), "")
    if first.startswith("QGC WPL"):
        return loads_wpl(text, str(path))
    raise MissionFileError(str(path), f"neither a QGC .plan (JSON) nor a {WPL_HEADER} file "
                           f"(starts with {_show(first[:20])})")


# ---------------------------------------------------------------------------------------------
# .plan (JSON)


def load_plan(path: str | Path) -> Mission:
    return loads_plan(_read(path), str(path))


def save_plan(mission: Mission, path: str | Path) -> None:
    _write(path, dumps_plan(mission, str(path)))


def _reject_constant(token: str) -> float:
    raise ValueError(f"{token} is not JSON (QGC writes NaN as null)")


def _number(value: Any, name: str, where: str | None, label: str, null_ok: bool = True) -> float:
    if value is None and null_ok:
        return math.nan
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        wanted = "a number or null" if null_ok else "a number"
        raise MissionFileError(name, f"expected {wanted}, got {_show(value)}", where, label)
    return float(value)


def _integer(value: Any, name: str, where: str | None, label: str) -> int:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not float(value).is_integer():
        raise MissionFileError(name, f"expected an integer, got {_show(value)}", where, label)
    return int(value)


def _get(obj: dict, key: str, kind: type, name: str, where: str | None, required: bool = True) -> Any:
    """obj[key] checked against a JSON type; None when optional and absent."""
    if key not in obj:
        if required:
            raise MissionFileError(name, "missing", where, f'"{key}"')
        return None
    value = obj[key]
    if kind is float:
        return _number(value, name, where, f'"{key}"', null_ok=False)
    if kind is int:
        return _integer(value, name, where, f'"{key}"')
    if not isinstance(value, kind):
        wanted = {dict: "an object", list: "an array", str: "a string", bool: "true or false"}[kind]
        raise MissionFileError(name, f"expected {wanted}, got {_show(value)}", where, f'"{key}"')
    return value


def _object(value: Any, name: str, where: str | None) -> dict:
    if not isinstance(value, dict):
        raise MissionFileError(name, f"expected a JSON object, got {_show(value)}", where)
    return value


def _where(seq: int, path: str) -> str:
    """"item N" (the 0-based mission seq), plus the JSON path when the two numberings differ."""
    return f"item {seq}" if path == f"mission.items[{seq}]" else f"item {seq} ({path})"


def _expect_version(obj: dict, wanted: int, name: str, where: str | None) -> None:
    version = _get(obj, "version", int, name, where)
    if version != wanted:
        raise MissionFileError(name, f"expected {wanted}, got {version}", where, '"version"')


def _coordinate(value: Any, size: int, name: str, where: str, null_ok: bool) -> tuple[float, ...]:
    names = ("latitude", "longitude", "altitude")[:size]
    if not isinstance(value, list) or len(value) != size:
        raise MissionFileError(name, f"expected [{', '.join(names)}], got {_show(value)}", where)
    return tuple(_number(v, name, where, f"[{i}] ({label})", null_ok)
                 for i, (v, label) in enumerate(zip(value, names)))


def loads_plan(text: str, name: str = "<plan>") -> Mission:
    """Parse .plan JSON. Complex items are flattened, DO_JUMP doJumpIds become 0-based seqs."""
    try:
        doc = json.loads(text, parse_constant=_reject_constant)
    except json.JSONDecodeError as exc:
        where = f"line {exc.lineno} column {exc.colno}"
        raise MissionFileError(name, f"invalid JSON: {exc.msg}", where) from exc
    except ValueError as exc:
        raise MissionFileError(name, f"invalid JSON: {exc}") from exc
    except RecursionError:
        raise MissionFileError(name, "invalid JSON: nested too deeply to be a plan") from None
    _object(doc, name, None)
    if doc.get("fileType") != "Plan":
        raise MissionFileError(name, f'expected "Plan", got {_show(doc.get("fileType"))}', None, '"fileType"')
    _expect_version(doc, _PLAN_FILE_VERSION, name, None)
    mission_json = _get(doc, "mission", dict, name, None)
    items = _plan_mission_items(mission_json, name)
    home_json = _get(mission_json, "plannedHomePosition", list, name, "mission")
    home = _coordinate(home_json, 3, name, "mission.plannedHomePosition", null_ok=True)
    fence_json = _get(doc, "geoFence", dict, name, None, required=False)
    rally_json = _get(doc, "rallyPoints", dict, name, None, required=False)
    return Mission(
        items=items,
        home=None if all(math.isnan(v) for v in home) else home,
        fence=_plan_fence(fence_json, name) if fence_json is not None else [],
        rally=_plan_rally(rally_json, name) if rally_json is not None else [],
        cruise_speed=_get(mission_json, "cruiseSpeed", float, name, "mission", required=False),
        hover_speed=_get(mission_json, "hoverSpeed", float, name, "mission", required=False),
        source=name,
        requirements=_plan_requirements(doc, name),
    )


def _plan_requirements(doc: dict, name: str) -> dict | None:
    """The plan's "vfc" block: which requirement set judges a flight of it, and limits that differ from the
    set's defaults. QGC ignores keys it does not know, so the block travels with the plan. Only its shape is
    checked here; ground.plancheck checks the names against the requirement sets."""
    block = _get(doc, "vfc", dict, name, None, required=False)
    if block is None:
        return None
    unknown = sorted(set(block) - {"requirements", "limits"})
    if unknown:
        raise MissionFileError(name, "unknown key (expected \"requirements\", \"limits\")", "vfc", f'"{unknown[0]}"')
    req = _get(block, "requirements", str, name, "vfc")
    limits = _get(block, "limits", dict, name, "vfc", required=False) or {}
    checked = {}
    for key, value in limits.items():
        number = _number(value, name, "vfc.limits", f'"{key}"', null_ok=False)
        if not math.isfinite(number):
            raise MissionFileError(name, f"expected a finite number, got {_show(value)}", "vfc.limits", f'"{key}"')
        checked[key] = number
    return {"requirements": req, "limits": checked}


def _plan_mission_items(mission_json: dict, name: str) -> list[MissionItem]:
    """Walk mission.items, expanding survey/corridor items, then resolve DO_JUMP targets."""
    _expect_version(mission_json, _PLAN_MISSION_VERSION, name, "mission")
    for key in ("firmwareType", "vehicleType", "globalPlanAltitudeMode"):
        _get(mission_json, key, int, name, "mission", required=False)
    parsed: list[tuple[MissionItem, int | None, str]] = []
    for index, obj in enumerate(_get(mission_json, "items", list, name, "mission")):
        path = f"mission.items[{index}]"
        for sub_path, sub_obj in _plan_expand(obj, path, len(parsed), name):
            seq = len(parsed)
            where = _where(seq, sub_path)
            item, jump_id = _plan_simple_item(sub_obj, seq, name, where)
            parsed.append((item, jump_id, where))
    seq_of_jump_id: dict[int, int] = {}
    for item, jump_id, _ in parsed:
        if jump_id is not None:
            seq_of_jump_id.setdefault(jump_id, item.seq)  # first one wins, as in QGC
    items = []
    for item, _, where in parsed:
        if item.command == CMD_DO_JUMP:
            label = f"{_PLAN_LABELS['param1']} (DO_JUMP target)"
            if not (math.isfinite(item.param1) and item.param1.is_integer()):
                raise MissionFileError(name, f"expected a doJumpId, got {item.param1:g}", where, label)
            if int(item.param1) not in seq_of_jump_id:
                raise MissionFileError(name, f"no item has doJumpId {item.param1:g}", where, label)
            item = replace(item, param1=float(seq_of_jump_id[int(item.param1)]))
        items.append(item)
    return items


def _plan_expand(obj: Any, path: str, seq: int, name: str) -> list[tuple[str, Any]]:
    """(path, SimpleItem json) pairs for one entry of mission.items."""
    where = _where(seq, path)
    kind = _object(obj, name, where).get("type")
    if kind == "SimpleItem":
        return [(path, obj)]
    if kind != "ComplexItem":
        raise MissionFileError(name, f'expected "SimpleItem" or "ComplexItem", got {_show(kind)}', where,
                               '"type"')
    complex_type = _get(obj, "complexItemType", str, name, where)
    if complex_type not in _FLATTENED_COMPLEX:
        raise MissionFileError(name, f"{_show(complex_type)} is not supported: only survey and CorridorScan "
                               "store their generated mission items in the file", where, '"complexItemType"')
    transect = _get(obj, "TransectStyleComplexItem", dict, name, where)
    inner = _get(transect, "Items", list, name, _where(seq, f"{path}.TransectStyleComplexItem"))
    return [(f"{path}.TransectStyleComplexItem.Items[{i}]", sub) for i, sub in enumerate(inner)]


def _plan_simple_item(obj: Any, seq: int, name: str, where: str) -> tuple[MissionItem, int | None]:
    if not isinstance(obj, dict) or obj.get("type") != "SimpleItem":
        raise MissionFileError(name, f'expected a "SimpleItem" object, got {_show(obj)}', where)
    frame = _get(obj, "frame", int, name, where)
    command = _get(obj, "command", int, name, where)
    autocontinue = _get(obj, "autoContinue", bool, name, where)
    jump_id = _get(obj, "doJumpId", int, name, where, required=False)
    params = _get(obj, "params", list, name, where)
    if len(params) != 7:
        raise MissionFileError(name, f"expected 7 values, got {len(params)}", where, '"params"')
    values = [_number(v, name, where, _label(_PLAN_LABELS, p, frame)) for v, p in zip(params, _PARAMS)]
    for key in ("Altitude", "AMSLAltAboveTerrain"):
        if key in obj:
            _number(obj[key], name, where, f'"{key}"')
    _get(obj, "AltitudeMode", int, name, where, required=False)
    item = MissionItem(seq, frame, command, 0, int(autocontinue), *values)
    _check_item(item, name, where, _PLAN_LABELS)
    return item, jump_id


def _plan_fence(fence_json: dict, name: str) -> list[MissionItem]:
    """geoFence polygons/circles/breachReturn as fence items, in the order QGC uploads them."""
    if fence_json.get("version", 1) == 1:
        return []  # QGC ignores version-1 fences, so a file that QGC opens must open here too
    _expect_version(fence_json, _PLAN_FENCE_VERSION, name, "geoFence")
    polygons, circles = [], []
    for i, poly in enumerate(_get(fence_json, "polygons", list, name, "geoFence")):
        where = f"geoFence.polygons[{i}]"
        inclusion = _get(_object(poly, name, where), "inclusion", bool, name, where)
        vertices = [_coordinate(v, 2, name, f"{where}.polygon[{j}]", null_ok=False)
                    for j, v in enumerate(_get(poly, "polygon", list, name, where))]
        if len(vertices) < 3:
            raise MissionFileError(name, f"a polygon needs at least 3 vertices, got {len(vertices)}",
                                   where, '"polygon"')
        polygons.append((inclusion, vertices))
    for i, circle in enumerate(_get(fence_json, "circles", list, name, "geoFence")):
        where = f"geoFence.circles[{i}]"
        inclusion = _get(_object(circle, name, where), "inclusion", bool, name, where)
        shape = _get(circle, "circle", dict, name, where)
        centre = _coordinate(_get(shape, "center", list, name, f"{where}.circle"), 2, name,
                             f"{where}.circle.center", null_ok=False)
        circles.append((inclusion, centre, _get(shape, "radius", float, name, f"{where}.circle")))
    breach_json = _get(fence_json, "breachReturn", list, name, "geoFence", required=False)
    breach = (None if breach_json is None
              else _coordinate(breach_json, 3, name, "geoFence.breachReturn", null_ok=False))
    return _fence_items(polygons, circles, breach)


def _fence_items(polygons: list, circles: list, breach: tuple[float, ...] | None) -> list[MissionItem]:
    """Fence items as QGC's GeoFenceManager builds them: frame GLOBAL, autocontinue 0."""
    raw = []
    for inclusion, vertices in polygons:
        command = CMD_FENCE_POLYGON_INCLUSION if inclusion else CMD_FENCE_POLYGON_EXCLUSION
        raw += [(command, FRAME_GLOBAL, float(len(vertices)), lat, lon, 0.0) for lat, lon in vertices]
    for inclusion, (lat, lon), radius in circles:
        command = CMD_FENCE_CIRCLE_INCLUSION if inclusion else CMD_FENCE_CIRCLE_EXCLUSION
        raw.append((command, FRAME_GLOBAL, radius, lat, lon, 0.0))
    if breach is not None:
        raw.append((CMD_FENCE_RETURN_POINT, FRAME_GLOBAL_RELATIVE_ALT, 0.0, *breach))
    return [MissionItem(seq, frame, command, 0, 0, p1, 0.0, 0.0, 0.0, x, y, z, MISSION_TYPE_FENCE)
            for seq, (command, frame, p1, x, y, z) in enumerate(raw)]


def _plan_rally(rally_json: dict, name: str) -> list[MissionItem]:
    _expect_version(rally_json, _PLAN_RALLY_VERSION, name, "rallyPoints")
    points = [_coordinate(p, 3, name, f"rallyPoints.points[{i}]", null_ok=False)
              for i, p in enumerate(_get(rally_json, "points", list, name, "rallyPoints"))]
    return _rally_items(points)


def _rally_items(points: list[tuple[float, ...]]) -> list[MissionItem]:
    return [MissionItem(seq, FRAME_GLOBAL_RELATIVE_ALT, CMD_RALLY_POINT, 0, 0, 0.0, 0.0, 0.0, 0.0,
                        lat, lon, alt, MISSION_TYPE_RALLY) for seq, (lat, lon, alt) in enumerate(points)]


def _json_value(value: float, name: str, where: str, label: str) -> float | None:
    if math.isnan(value):
        return None
    if math.isinf(value):
        raise MissionFileError(name, "infinity cannot be written to JSON", where, label)
    return value


def dumps_plan(mission: Mission, name: str | None = None) -> str:
    """The mission as .plan JSON laid out as QGroundControl writes it, so QGC opens it unchanged."""
    name = name or mission.source or "<mission>"
    _check_numbering(mission.items, MISSION_TYPE_MISSION, name, "item")
    mission_json: dict[str, Any] = {
        "version": _PLAN_MISSION_VERSION,
        "firmwareType": _FIRMWARE_PX4,
        "vehicleType": _VEHICLE_QUADROTOR,
        "globalPlanAltitudeMode": _ALT_MODE_RELATIVE,
        "plannedHomePosition": _home_json(mission.home, name),
        "items": [_plan_item_json(item, len(mission.items), name) for item in mission.items],
    }
    for key, speed in (("cruiseSpeed", mission.cruise_speed), ("hoverSpeed", mission.hover_speed)):
        if speed is not None:
            if not math.isfinite(speed):
                raise MissionFileError(name, f"expected a finite speed, got {speed}", "mission", f'"{key}"')
            mission_json[key] = speed
    doc = {
        "fileType": "Plan",
        "groundStation": "QGroundControl",
        "version": _PLAN_FILE_VERSION,
        "mission": mission_json,
        "geoFence": _fence_json(mission.fence, name),
        "rallyPoints": _rally_json(mission.rally, name),
    }
    if mission.requirements:
        doc["vfc"] = {"requirements": mission.requirements["requirements"],
                      **({"limits": dict(mission.requirements["limits"])}
                         if mission.requirements.get("limits") else {})}
    return json.dumps(doc, indent=4, sort_keys=True, allow_nan=False) + "\n"


def _home_json(home: tuple[float, float, float] | None, name: str) -> list[float | None]:
    if home is None:
        return [None, None, None]
    return [_json_value(float(v), name, "home", f"[{i}]") for i, v in enumerate(home)]


def _plan_item_json(item: MissionItem, count: int, name: str) -> dict[str, Any]:
    where = f"item {item.seq}"
    _check_item(item, name, where, _PLAN_LABELS)
    values = [getattr(item, p) for p in _PARAMS]
    if item.command == CMD_DO_JUMP:
        label = f"{_PLAN_LABELS['param1']} (DO_JUMP target)"
        values[0] = float(_jump_target(item.param1, 0, count - 1, "a mission seq", name, where, label) + 1)
    obj: dict[str, Any] = {
        "type": "SimpleItem",
        "command": item.command,
        "frame": item.frame,
        "autoContinue": bool(item.autocontinue),
        "doJumpId": item.seq + 1,  # QGC numbers from 1 because its home is item 0
        "params": [_json_value(v, name, where, _label(_PLAN_LABELS, p, item.frame))
                   for v, p in zip(values, _PARAMS)],
    }
    if item.is_global():
        obj["Altitude"] = obj["params"][6]
        obj["AltitudeMode"] = _ALT_MODE[item.frame]
        obj["AMSLAltAboveTerrain"] = None
    return obj


def _fence_json(fence: list[MissionItem], name: str) -> dict[str, Any]:
    """Regroup fence items into QGC's shapes; refuse items the shapes cannot reproduce exactly."""
    polygons, circles, breach = [], [], None
    index = 0
    while index < len(fence):
        item = fence[index]
        where = f"fence item {index}"
        if item.command in (CMD_FENCE_POLYGON_INCLUSION, CMD_FENCE_POLYGON_EXCLUSION):
            count = item.param1
            run = fence[index:index + int(count)] if math.isfinite(count) and count >= 3 else []
            if not count.is_integer() or len(run) != count or any(r.command != item.command for r in run):
                raise MissionFileError(name, f"expected a run of {count:g} vertices with command "
                                       f"{item.command} (param1 = vertex count, at least 3)", where)
            polygons.append((item.command == CMD_FENCE_POLYGON_INCLUSION, [(r.x, r.y) for r in run]))
            index += len(run)
            continue
        if item.command in (CMD_FENCE_CIRCLE_INCLUSION, CMD_FENCE_CIRCLE_EXCLUSION):
            circles.append((item.command == CMD_FENCE_CIRCLE_INCLUSION, (item.x, item.y), item.param1))
        elif item.command == CMD_FENCE_RETURN_POINT and breach is None:
            breach = (item.x, item.y, item.z)
        else:
            raise MissionFileError(name, f"command {item.command} cannot be stored in a .plan geoFence "
                                   "(polygon vertices, circles and one return point only)", where)
        index += 1
    _check_regenerates(fence, _fence_items(polygons, circles, breach), name, "fence item",
                       "polygons, then circles, then the return point; frame 0 (return point 3), "
                       "autocontinue 0, unused params 0")
    doc: dict[str, Any] = {
        "version": _PLAN_FENCE_VERSION,
        "polygons": [{"version": _PLAN_SHAPE_VERSION, "inclusion": inclusion,
                      "polygon": [[lat, lon] for lat, lon in vertices]} for inclusion, vertices in polygons],
        "circles": [{"version": _PLAN_SHAPE_VERSION, "inclusion": inclusion,
                     "circle": {"center": [lat, lon], "radius": radius}}
                    for inclusion, (lat, lon), radius in circles],
    }
    if breach is not None:
        doc["breachReturn"] = list(breach)
    return doc


def _rally_json(rally: list[MissionItem], name: str) -> dict[str, Any]:
    points = [(item.x, item.y, item.z) for item in rally]
    _check_regenerates(rally, _rally_items(points), name, "rally item",
                       f"command {CMD_RALLY_POINT}, frame 3, autocontinue 0, params 1-4 = 0")
    return {"version": _PLAN_RALLY_VERSION, "points": [list(p) for p in points]}


def _check_regenerates(given: list[MissionItem], rebuilt: list[MissionItem], name: str, what: str,
                       layout: str) -> None:
    """Writing must round-trip, so refuse items that reading the file back would not reproduce."""
    for index, (a, b) in enumerate(zip(given, rebuilt)):
        if not a.equivalent(b):
            raise MissionFileError(name, f"does not fit the .plan layout ({layout})", f"{what} {index}")
        for attr in ("param1", "x", "y", "z"):  # the .plan stores these as plain numbers, never null
            if not math.isfinite(getattr(a, attr)):
                raise MissionFileError(name, f"expected a finite value, got {getattr(a, attr)}",
                                       f"{what} {index}", _label(_WPL_LABELS, attr, a.frame))


# ---------------------------------------------------------------------------------------------
# QGC WPL 110 (text)


def load_wpl(path: str | Path) -> Mission:
    return loads_wpl(_read(path), str(path))


def save_wpl(mission: Mission, path: str | Path) -> None:
    _write(path, dumps_wpl(mission, str(path)))


def _wpl_row(cols: list[str], name: str, where: str) -> list[float | int]:
    """The 12 columns of one line: integers for index/current/frame/command/autocontinue."""
    values: list[float | int] = []
    frame = FRAME_MISSION
    for column, token in zip(WPL_COLUMNS, cols):
        label = _label(_WPL_LABELS, column, frame) if column in _PARAMS else column
        if column in _PARAMS:
            try:
                values.append(float(token))
            except ValueError:
                raise MissionFileError(name, f"expected a number, got {_show(token)}", where, label) from None
            continue
        try:
            values.append(int(token))
        except ValueError:
            raise MissionFileError(name, f"expected an integer, got {_show(token)}", where, label) from None
        if column == "frame":
            frame = values[-1]
    return values


def loads_wpl(text: str, name: str = "<wpl>") -> Mission:
    """Parse QGC WPL 110: line index 0 is home, index n is the item with seq n-1.

    DO_JUMP param1 in the file is a line index (home = 0, as QGC and ArduPilot count), so it is
    lowered by one here to the PX4-style seq the Mission holds.
    """
    rows: list[tuple[str, list[float | int]]] = []
    header_seen = False
    for lineno, line in enumerate(text.splitlines(), start=1):
        if not line.strip():
            continue
        if not header_seen:
            if line.strip() != WPL_HEADER:
                raise MissionFileError(name, f"expected {_show(WPL_HEADER)}, got {_show(line.strip())}",
                                       f"line {lineno}")
            header_seen = True
            continue
        cols = line.split()
        seq = len(rows) - 1
        where = f"line {lineno}" if seq < 0 else f"line {lineno} (item {seq})"
        if len(cols) != len(WPL_COLUMNS):
            raise MissionFileError(name, f"expected {len(WPL_COLUMNS)} tab-separated columns "
                                   f"({' '.join(WPL_COLUMNS)}), got {len(cols)}", where)
        values = _wpl_row(cols, name, where)
        if values[0] != len(rows):
            raise MissionFileError(name, f"expected {len(rows)} (lines are numbered from 0), got {values[0]}",
                                   where, "index")
        rows.append((where, values))
    if not header_seen:
        raise MissionFileError(name, f"empty file: expected {_show(WPL_HEADER)}")
    if not rows:
        raise MissionFileError(name, "no home line (index 0) after the header")
    lat, lon, alt = rows[0][1][8:11]
    items = []
    for where, (index, current, frame, command, *params, autocontinue) in rows[1:]:
        item = MissionItem(index - 1, frame, command, current, autocontinue, *params)
        if command == CMD_DO_JUMP:
            line = _jump_target(item.param1, 1, len(rows) - 1, "the line index of an item", name, where,
                                "param1 (DO_JUMP target)")
            item = replace(item, param1=float(line - 1))
        _check_item(item, name, where, _WPL_LABELS)
        items.append(item)
    return Mission(items=items, home=(float(lat), float(lon), float(alt)), source=name)


def _wpl_number(value: float) -> str:
    """repr keeps every bit of a double, so a WPL file reads back to the same floats."""
    return repr(float(value))


def dumps_wpl(mission: Mission, name: str | None = None) -> str:
    """The mission as QGC WPL 110 text; refuses what the format cannot hold (fence, rally, no home)."""
    name = name or mission.source or "<mission>"
    if mission.home is None:
        raise MissionFileError(name, "WPL 110 starts with the home position, and Mission.home is None")
    if mission.fence or mission.rally:
        raise MissionFileError(name, f"WPL 110 holds no fence or rally points (the mission has "
                               f"{len(mission.fence)} fence and {len(mission.rally)} rally items)")
    _check_numbering(mission.items, MISSION_TYPE_MISSION, name, "item")
    lat, lon, alt = mission.home
    lines = [WPL_HEADER, "\t".join(["0", "1", str(FRAME_GLOBAL), str(CMD_NAV_WAYPOINT), "0", "0", "0", "0",
                                    _wpl_number(lat), _wpl_number(lon), _wpl_number(alt), "1"])]
    for item in mission.items:
        where = f"item {item.seq}"
        _check_item(item, name, where, _WPL_LABELS)
        params = [getattr(item, p) for p in _PARAMS]
        if item.command == CMD_DO_JUMP:
            params[0] = float(_jump_target(item.param1, 0, len(mission.items) - 1, "a mission seq", name,
                                           where, "param1 (DO_JUMP target)") + 1)
        lines.append("\t".join([str(item.seq + 1), str(item.current), str(item.frame), str(item.command),
                                *(_wpl_number(v) for v in params), str(item.autocontinue)]))
    return "\n".join(lines) + "\n"
