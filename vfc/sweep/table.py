"""The study's results on disk: an append-only journal, and the table written from it.

`runs.jsonl` gets one line per finished run, flushed to disk as the run's result arrives, so
a killed sweep keeps everything it finished and `--resume` knows what is left (a line cut
short by the kill is ignored). `table.csv` and `table.parquet` hold one row per run of the
current spec in run order, rewritten atomically from the journal (every few seconds and at
the end), so the table never depends on the order in which runs finished.
"""

from __future__ import annotations

import csv
import json
import math
import os
from pathlib import Path

JOURNAL = "runs.jsonl"
CSV = "table.csv"
PARQUET = "table.parquet"
FIRST = ("status", "error", "all_pass", "n_verdicts", "n_failed", "failed", "sim_time_s", "energy_used_j",
         "energy_left_j", "crashed")
WALL = ("fly_wall_s", "wall_time_s", "cpu_time_s")  # the columns that differ between two runs of a study


class Journal:
    def __init__(self, directory: Path):
        self.path = Path(directory) / JOURNAL
        self._fh = None

    def read(self) -> list[dict]:
        """Every complete line; a last line cut short by a kill is dropped (and cut from the file on the
        next append, so the journal stays one JSON object per line)."""
        if not self.path.exists():
            return []
        rows, good = [], 0
        with open(self.path, "rb") as fh:
            for line in fh:
                if not line.endswith(b"\n"):
                    break
                try:
                    rows.append(json.loads(line))
                except json.JSONDecodeError:
                    break
                good += len(line)
        self._valid_bytes = good
        return rows

    def append(self, rows: list[dict]) -> None:
        if self._fh is None:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            if self.path.exists():
                self.read()
                with open(self.path, "r+b") as fh:
                    fh.truncate(self._valid_bytes)
            self._fh = open(self.path, "a", encoding="utf-8")
        self._fh.write("".join(json.dumps(r) + "\n" for r in rows))
        self._fh.flush()
        os.fsync(self._fh.fileno())

    def close(self) -> None:
        if self._fh is not None:
            self._fh.close()
            self._fh = None


def table_rows(study, results: dict[str, dict]) -> list[dict]:
    """One row per run of the study that has a result: its inputs (from the spec), then its outputs."""
    out = []
    for run in study.runs:
        res = results.get(run.key)
        if res is None:
            continue
        row = {"index": run.index, "case": run.case, **run.inputs, "key": run.key}
        for k, v in res.items():
            if k not in ("index", "key", "inputs", "case"):
                row[k] = v
        out.append(row)
    return out


def columns(rows: list[dict]) -> list[str]:
    """Inputs first, then the standard outputs, then the rest in first-seen order, wall time last."""
    seen: list[str] = []
    for r in rows:
        for k in r:
            if k not in seen:
                seen.append(k)
    head = [k for k in seen if k not in FIRST and k not in WALL and seen.index(k) <= seen.index("key")]
    rest = [k for k in seen if k not in head and k not in FIRST and k not in WALL]
    return head + [k for k in FIRST if k in seen] + rest + [k for k in WALL if k in seen]


def _cell(v) -> str:
    if v is None:
        return ""
    if isinstance(v, float):
        return repr(v)
    if isinstance(v, (list, tuple)):
        return ",".join(_cell(x) for x in v)
    return str(v)


def _replace(path: Path, write) -> None:
    tmp = path.with_name(path.name + ".tmp")
    write(tmp)
    os.replace(tmp, path)


def write_csv(path: Path, rows: list[dict]) -> None:
    cols = columns(rows) if rows else ["index"]

    def write(tmp):
        with open(tmp, "w", newline="", encoding="utf-8") as fh:
            w = csv.writer(fh)
            w.writerow(cols)
            for r in rows:
                w.writerow([_cell(r.get(c)) for c in cols])

    _replace(path, write)


def _arrow_value(v):
    if isinstance(v, (list, tuple)):
        return ",".join(_cell(x) for x in v)
    return v


def write_parquet(path: Path, rows: list[dict]) -> None:
    import pyarrow as pa
    import pyarrow.parquet as pq

    cols = columns(rows) if rows else ["index"]
    data = {}
    for c in cols:
        values = [_arrow_value(r.get(c)) for r in rows]
        kinds = {type(v) for v in values if v is not None}
        if kinds <= {int, float} and float in kinds:
            values = [None if v is None else float(v) for v in values]
        elif len(kinds) > 1:  # e.g. a column of numbers in one row and text in another
            values = [None if v is None else _cell(v) for v in values]
        data[c] = pa.array(values)
    _replace(path, lambda tmp: pq.write_table(pa.table(data), tmp))


def write_tables(directory: Path, study, results: dict[str, dict]) -> list[dict]:
    rows = table_rows(study, results)
    write_csv(Path(directory) / CSV, rows)
    write_parquet(Path(directory) / PARQUET, rows)
    return rows


def read_csv(path: Path, drop_wall: bool = True) -> list[dict]:
    """The table as written (strings), without the wall-time columns: what two runs of a study share."""
    with open(path, newline="", encoding="utf-8") as fh:
        rows = list(csv.DictReader(fh))
    if drop_wall:
        for r in rows:
            for k in WALL:
                r.pop(k, None)
    return rows


def is_number(v) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)
