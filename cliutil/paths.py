"""Output paths that are checked before any work starts, and files that appear only when complete.

A flight that cannot be repeated must never be lost to a bad path at its end, and a recording must never be
destroyed by a new one: `check_output` raises OutputError (one line naming the option and the path) for a
missing directory, a directory, a device, an unwritable place, an output that is also an input, or an existing
recording without --force; `atomic_write` writes next to the target and renames it into place only when the
content is complete, so a failed conversion leaves any previous file byte-identical.
"""

from __future__ import annotations

import contextlib
import os
import stat
import tempfile
from collections.abc import Iterable, Iterator
from pathlib import Path
from typing import IO


class OutputError(ValueError):
    """An output path that cannot be used; str() is one line."""


def _same_file(a: Path, b: Path) -> bool:
    try:
        return a.exists() and b.exists() and os.path.samefile(a, b)
    except OSError:
        return False


def _probe_dir(d: Path, what: str) -> None:
    """Create and delete a file in d: the only test that is true for read-only mounts, /proc and full disks'
    permission quirks alike."""
    try:
        fd, name = tempfile.mkstemp(prefix=".vfc-probe-", dir=d)
    except OSError as exc:
        raise OutputError(f"{what}: cannot write in {d}/: {exc.strerror or exc}") from None
    os.close(fd)
    os.unlink(name)


def check_output(path: str | os.PathLike | None, what: str, *, force: bool = False, keep_existing: bool = True,
                 inputs: Iterable[str | os.PathLike | None] = ()) -> Path:
    """The output path, checked: raises OutputError before any work is done.

    keep_existing: an existing file is a recording (.mcap, .tlog, trace, parameters) and is only replaced
    with force=True. An output equal to an input is refused even with force.
    """
    if path is None or str(path).strip() == "":
        raise OutputError(f"{what}: empty path")
    p = Path(path)
    label = f"{what} {p}"
    for i in inputs:
        if i is not None and (Path(i) == p or _same_file(Path(i), p)
                              or Path(os.path.abspath(i)) == Path(os.path.abspath(p))):
            raise OutputError(f"{label}: is also the input; give another output name")
    try:
        st = p.stat()
    except FileNotFoundError:
        st = None
    except OSError as exc:
        raise OutputError(f"{label}: {exc.strerror or exc}") from None
    if st is not None:
        if stat.S_ISDIR(st.st_mode):
            raise OutputError(f"{label}: is a directory; give a file name")
        if not stat.S_ISREG(st.st_mode):
            raise OutputError(f"{label}: is not a regular file")
        if keep_existing and not force:
            raise OutputError(f"{label}: already exists (recordings are never overwritten; "
                              f"give --force or another name)")
    parent = p.parent if str(p.parent) else Path(".")
    if not parent.exists():
        raise OutputError(f"{label}: directory {parent}/ does not exist")
    if not parent.is_dir():
        raise OutputError(f"{label}: {parent} is not a directory")
    _probe_dir(parent, label)
    return p


def check_output_dir(path: str | os.PathLike | None, what: str) -> Path:
    """A directory to write into: it exists, or its parent does (it will be created); raises OutputError."""
    if path is None or str(path).strip() == "":
        raise OutputError(f"{what}: empty path")
    p = Path(path)
    label = f"{what} {p}"
    if p.exists():
        if not p.is_dir():
            raise OutputError(f"{label}: exists and is not a directory")
        _probe_dir(p, label)
        return p
    parent = p.parent if str(p.parent) else Path(".")
    if not parent.is_dir():
        raise OutputError(f"{label}: directory {parent}/ does not exist")
    _probe_dir(parent, label)
    return p


def free_name(path: str | os.PathLike) -> Path:
    """path itself if it does not exist, else the first free NAME-2.EXT, NAME-3.EXT, ..."""
    p = Path(path)
    if not p.exists():
        return p
    n = 2
    while True:
        candidate = p.with_name(f"{p.stem}-{n}{p.suffix}")
        if not candidate.exists():
            return candidate
        n += 1


def temp_name(path: str | os.PathLike) -> Path:
    """A hidden sibling of path (same directory, so the final rename is atomic)."""
    p = Path(path)
    return p.with_name(f".{p.name}.{os.getpid()}.part")


def commit(tmp: str | os.PathLike, path: str | os.PathLike) -> None:
    """Move a completed temporary file into place (atomic on one file system)."""
    os.replace(tmp, path)


def discard(tmp: str | os.PathLike) -> None:
    with contextlib.suppress(OSError):
        os.unlink(tmp)


@contextlib.contextmanager
def atomic_write(path: str | os.PathLike, mode: str = "w", **kw) -> Iterator[IO]:
    """Write to a temporary sibling; on success flush, fsync and rename over path; on any error remove it,
    so path is either the complete new file or untouched."""
    tmp = temp_name(path)
    fh = open(tmp, mode, **kw)
    try:
        yield fh
        fh.flush()
        os.fsync(fh.fileno())
        fh.close()
        commit(tmp, path)
    except BaseException:
        fh.close()
        discard(tmp)
        raise
