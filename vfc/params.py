"""The parameter registry: PX4-style named, typed, range-checked values.

The registry is the one place parameters live. The MAVLink parameter service
reads and writes it by name or by 0-based index (fixed for the life of the
process, as QGroundControl requires), control code reads it and subscribes to
changes instead of polling, and files use QGroundControl's .params format so a
parameter file moves freely between vfc, QGC and PX4.

REAL32 values are kept as Python floats; MAVLink carries float32, so range
limits and "equals default" are judged at float32 precision, and a value that a
ground station rounded to float32 still lands exactly on its limit.
"""

from __future__ import annotations

import contextlib
import math
import numbers
import os
import stat
import struct
import tempfile
from collections.abc import Callable, Iterator, Sequence
from pathlib import Path

from vfc.param_table import INT32_MAX, INT32_MIN, PARAMS, ParamDef, ParamType

__all__ = [
    "ParamDef",
    "ParamError",
    "ParamRegistry",
    "ParamType",
    "ParamValue",
    "decode_param_value",
    "encode_param_value",
    "mav_param_type",
]

ParamValue = int | float
Listener = Callable[[str, ParamValue], None]

_MAV_PARAM_TYPE: dict[str, int] = {"INT32": 6, "REAL32": 9}  # MAV_PARAM_TYPE_INT32 / _REAL32
_TYPE_OF_MAV: dict[int, str] = {v: k for k, v in _MAV_PARAM_TYPE.items()}


class ParamError(ValueError):
    """A refused parameter operation; the message is one line naming the parameter and the reason."""


# --- MAVLink encoding -------------------------------------------------------------


def mav_param_type(type: ParamType) -> int:
    """MAV_PARAM_TYPE number for a parameter type (6 = INT32, 9 = REAL32)."""
    try:
        return _MAV_PARAM_TYPE[type]
    except KeyError:
        raise ValueError(f"unsupported parameter type {type!r}") from None


def _f32(x: float) -> float:
    """x rounded to float32, as MAVLink carries it (+-inf beyond float32's range)."""
    try:
        return struct.unpack("<f", struct.pack("<f", x))[0]
    except OverflowError:
        return math.copysign(math.inf, x)


def _survives_python_float(i: int) -> bool:
    """False if i's bytes are a float32 signalling NaN.

    Turning such bytes into a Python float (as pymavlink does for param_value)
    sets the quiet bit, so the int32 would arrive changed.
    """
    bits = i & 0xFFFFFFFF
    exponent, mantissa = (bits >> 23) & 0xFF, bits & 0x7FFFFF
    return not (exponent == 0xFF and mantissa and not mantissa & 0x400000)


def encode_param_value(value: ParamValue, type: ParamType) -> float:
    """The float to put in param_value (PARAM_VALUE / PARAM_SET).

    INT32 is sent byte-wise, as PX4 and QGC do (MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_BYTEWISE):
    the int32's four bytes reinterpreted as a float32. REAL32 is the float itself.
    """
    mav_param_type(type)  # refuses unknown types
    if type == "REAL32":
        return _f32(float(value))
    i = int(value)
    if not INT32_MIN <= i <= INT32_MAX:
        raise ValueError(f"{i} does not fit in an int32")
    if not _survives_python_float(i):
        raise ValueError(f"{i} cannot be sent byte-wise: its bytes are a float32 signalling NaN")
    return struct.unpack("<f", struct.pack("<i", i))[0]


def decode_param_value(f: float, type: ParamType) -> ParamValue:
    """The value carried in a received param_value (the inverse of encode_param_value)."""
    mav_param_type(type)  # refuses unknown types
    if type == "REAL32":
        return float(f)
    return struct.unpack("<i", struct.pack("<f", f))[0]


# --- the registry -----------------------------------------------------------------


def _fmt(value: float, type: str) -> str:
    if math.isnan(value):
        return "NaN"
    return str(int(value)) if type == "INT32" else repr(float(value))


class ParamRegistry:
    """Parameter values by name and by fixed 0-based index, with change listeners."""

    def __init__(self, table: Sequence[ParamDef] = PARAMS) -> None:
        self._defs: tuple[ParamDef, ...] = tuple(table)
        self._index: dict[str, int] = {}
        for i, d in enumerate(self._defs):
            if d.name in self._index:
                raise ValueError(f"{d.name}: defined twice in the parameter table")
            self._index[d.name] = i
        self._values: list[ParamValue] = [d.default for d in self._defs]
        self._listeners: list[Listener] = []

    # lookup

    def __len__(self) -> int:
        return len(self._defs)

    def __contains__(self, name: object) -> bool:
        return name in self._index

    def __iter__(self) -> Iterator[tuple[str, ParamValue]]:
        """(name, value) pairs in index order."""
        return iter([(d.name, v) for d, v in zip(self._defs, self._values)])

    def index(self, name: str) -> int:
        try:
            return self._index[name]
        except KeyError:
            raise ParamError(f"{name}: no such parameter") from None

    def name_at(self, index: int) -> str:
        if not 0 <= index < len(self._defs):
            raise ParamError(f"index {index}: no such parameter (valid 0..{len(self._defs) - 1})")
        return self._defs[index].name

    def definition(self, name: str) -> ParamDef:
        return self._defs[self.index(name)]

    def defs(self) -> tuple[ParamDef, ...]:
        return self._defs

    def defaults(self) -> dict[str, ParamValue]:
        return {d.name: d.default for d in self._defs}

    def get(self, name: str) -> ParamValue:
        return self._values[self.index(name)]

    def snapshot(self) -> dict[str, ParamValue]:
        """A copy of every value, in index order, for logging or for a consistent read."""
        return dict(iter(self))

    def changed_since_default(self) -> dict[str, ParamValue]:
        """The parameters whose value differs from the default (at float32 precision for REAL32)."""
        return {d.name: v for d, v in zip(self._defs, self._values) if not _same(d, v, d.default)}

    # change

    def set(self, name: str, value: ParamValue) -> ParamValue:
        """Store value after checking it; return what was stored (int for INT32).

        A refused value raises ParamError and leaves the old value in place.
        Listeners are called after every successful set; an exception from one
        reaches the caller, with the new value already stored.
        """
        i = self.index(name)
        stored = _checked(self._defs[i], value)
        self._values[i] = stored
        self._notify(name, stored)
        return stored

    def reset(self, name: str | None = None) -> None:
        """Return one parameter, or all, to the default; listeners hear every value that changes."""
        indices = [self.index(name)] if name is not None else range(len(self._defs))
        for i in indices:
            d = self._defs[i]
            if self._values[i] != d.default:
                self._values[i] = d.default
                self._notify(d.name, d.default)

    def subscribe(self, callback: Listener) -> Callable[[], None]:
        """Call callback(name, value) after each change; returns a function that unsubscribes."""
        self._listeners.append(callback)
        return lambda: self._listeners.remove(callback)

    def _notify(self, name: str, value: ParamValue) -> None:
        for callback in list(self._listeners):
            callback(name, value)

    # files (QGroundControl .params format)

    def save(self, path: str | os.PathLike[str], sysid: int = 1, compid: int = 1) -> None:
        """Write every parameter in QGC's format, atomically: the file is either the old or the new one.

        An existing file is the user's: its comments, blank lines, unknown names and unreadable lines are
        kept as they are, each known parameter's value is updated on its own line, and parameters the file
        did not have are appended when they differ from their default."""
        existing = None
        try:
            existing = Path(path).read_text(encoding="utf-8")
        except (OSError, UnicodeDecodeError):
            existing = None
        if existing is not None and existing.strip():
            _write_atomic(Path(path), self._merged(existing, sysid, compid))
            return
        lines = [
            f"# Onboard parameters for Vehicle {sysid}",
            "#",
            "# Stack: PX4 Pro",
            "# Vehicle: Multi-Rotor",
            "# Written by vfc",
            "#",
            "# Vehicle-Id Component-Id Name Value Type",
        ]
        # Sorted by name, as QGC writes them, so vfc and QGC files diff cleanly.
        for d in sorted(self._defs, key=lambda d: d.name):
            value = _fmt(self._values[self._index[d.name]], d.type)
            lines.append(f"{sysid}\t{compid}\t{d.name}\t{value}\t{mav_param_type(d.type)}")
        _write_atomic(Path(path), "\n".join(lines) + "\n")

    def _merged(self, text: str, sysid: int, compid: int) -> str:
        """text with the value of every known parameter line replaced and the missing ones appended."""
        out, seen = [], set()
        for raw in text.splitlines():
            body, hash_, comment = raw.partition("#")
            fields = body.split()
            name = None
            if "=" in body:
                name = body.partition("=")[0].strip()
            elif len(fields) == 5 and fields[1] == str(compid):
                name = fields[2]
            elif len(fields) == 2:
                name = fields[0]
            if name is None or name not in self._index:
                out.append(raw)
                continue
            d = self._defs[self._index[name]]
            value = _fmt(self._values[self._index[name]], d.type)
            tail = f" {hash_}{comment}" if hash_ else ""
            if "=" in body:
                out.append(f"{name} = {value}{tail}")
            elif len(fields) == 5:
                out.append(f"{fields[0]}\t{fields[1]}\t{name}\t{value}\t{fields[4]}{tail}")
            else:
                out.append(f"{name} {value}{tail}")
            seen.add(name)
        for d in sorted(self._defs, key=lambda d: d.name):
            if d.name not in seen and not _same(d, self._values[self._index[d.name]], d.default):
                value = _fmt(self._values[self._index[d.name]], d.type)
                out.append(f"{sysid}\t{compid}\t{d.name}\t{value}\t{mav_param_type(d.type)}")
        return "\n".join(out) + "\n"

    def load(self, path: str | os.PathLike[str], compid: int = 1) -> list[str]:
        """Apply every valid value in a parameter file; return one warning line per line skipped.

        Reads QGC's tab-separated `sysid compid name value type` lines (lines of
        other components are skipped) and simple `NAME = value` or `NAME value`
        lines. '#' starts a comment. Never stops half-way.
        """
        warnings: list[str] = []
        text = Path(path).read_text(encoding="utf-8")
        for lineno, raw in enumerate(text.splitlines(), start=1):
            line = raw.split("#", 1)[0].strip()
            if not line:
                continue
            try:
                self._load_line(line, compid)
            except ParamError as e:
                warnings.append(f"{path}:{lineno}: {e}")
        return warnings

    def _load_line(self, line: str, compid: int) -> None:
        if "=" in line:
            name, _, text = (part.strip() for part in line.partition("="))
            file_type = None
        else:
            fields = line.split()
            if len(fields) == 2:
                (name, text), file_type = fields, None
            elif len(fields) == 5 and all(_is_int(f) for f in (fields[0], fields[1], fields[4])):
                _, file_compid, name, text, mav_type = fields
                if int(file_compid) != compid:
                    raise ParamError(f"{name}: belongs to component {file_compid}, not {compid}; skipped")
                file_type = _TYPE_OF_MAV.get(int(mav_type), f"MAV_PARAM_TYPE {mav_type}")
            else:
                raise ParamError(f"cannot read line {line!r}")
        d = self.definition(name)
        if file_type is not None and file_type != d.type:
            raise ParamError(f"{name}: file says {file_type} but the parameter is {d.type}; skipped")
        try:
            value: ParamValue = int(text) if _is_int(text) else float(text)
        except ValueError:
            raise ParamError(f"{name}: {text!r} is not a number") from None
        self.set(name, value)


# --- helpers ----------------------------------------------------------------------


def _is_int(text: str) -> bool:
    try:
        int(text)
    except ValueError:
        return False
    return True


def _same(d: ParamDef, a: ParamValue, b: ParamValue) -> bool:
    return a == b if d.type == "INT32" else _f32(a) == _f32(b)


def _checked(d: ParamDef, value: object) -> ParamValue:
    """value as it would be stored for d, or ParamError saying why not."""
    if not isinstance(value, numbers.Real):
        raise ParamError(f"{d.name}: {value!r} is not a number")
    if isinstance(value, numbers.Integral):
        v: ParamValue = int(value)
    else:
        v = float(value)
        if not math.isfinite(v):
            raise ParamError(f"{d.name}: {_fmt(v, 'REAL32')} is not a valid value")
    if d.type == "INT32":
        if not float(v).is_integer():
            raise ParamError(f"{d.name}: {v!r} is not an integer (the parameter is INT32)")
        v = int(v)
    else:
        v = float(v)
        # Judged at float32 precision: a limit a ground station sent as float32 is the limit.
        if v < d.min and _f32(v) == _f32(d.min):
            v = d.min
        elif v > d.max and _f32(v) == _f32(d.max):
            v = d.max
    unit = f" {d.unit}" if d.unit else ""
    if v < d.min:
        raise ParamError(f"{d.name}: {_fmt(v, d.type)} is below the minimum {_fmt(d.min, d.type)}{unit}")
    if v > d.max:
        raise ParamError(f"{d.name}: {_fmt(v, d.type)} is above the maximum {_fmt(d.max, d.type)}{unit}")
    if d.values and v not in d.values:
        choices = ", ".join(f"{k} ({text})" for k, text in d.values.items())
        raise ParamError(f"{d.name}: {v} is not one of {choices}")
    if d.type == "INT32" and not _survives_python_float(int(v)):
        raise ParamError(f"{d.name}: {v} cannot be sent byte-wise over MAVLink (a float32 signalling NaN)")
    return v


def _write_atomic(path: Path, text: str) -> None:
    """Write text to path via a temporary file and os.replace, so a crash leaves old or new, never half."""
    directory = path.parent
    mode = stat.S_IMODE(path.stat().st_mode) if path.exists() else 0o644
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=directory)
    try:
        with os.fdopen(fd, "w", encoding="utf-8", newline="\n") as f:
            f.write(text)
            f.flush()
            os.fsync(f.fileno())
        os.chmod(tmp, mode)
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(tmp)
        raise
    # Make the rename itself durable; best effort, as some file systems cannot fsync a directory.
    with contextlib.suppress(OSError):
        dir_fd = os.open(directory, os.O_RDONLY)
        try:
            os.fsync(dir_fd)
        finally:
            os.close(dir_fd)
