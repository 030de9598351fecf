"""`log info`: what a log holds, read from its summary (so it is fast on long logs)."""

from __future__ import annotations

import json
import os
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

from . import topics
from .reader import LogReader


def log_info(path: str | Path) -> dict[str, Any]:
    """Duration, vehicle, message counts and rates, recovered flag, mission, parameters and verdicts."""
    with LogReader(path) as r:
        duration = r.duration_s
        counts = r.topics
        rate = (lambda n: n / duration if duration > 0 else 0.0)
        report = r.metadata.get("report", {}).get("json")
        verdicts = json.loads(report).get("verdicts", []) if report else []
        mission = r.metadata.get("mission", {})
        return {
            "file": str(path), "size_bytes": os.path.getsize(path), "recovered": r.recovered,
            "side": r.side,
            "start_utc": datetime.fromtimestamp(r.start_ns / 1e9, UTC).isoformat() if r.start_ns else None,
            "duration_s": duration,
            "vehicle": r.metadata.get("vehicle", {}),
            "frames": {"rx": counts.get(topics.RAW_RX, 0), "tx": counts.get(topics.RAW_TX, 0)},
            "messages": {t: {"count": n, "rate_hz": rate(n)} for t, n in sorted(counts.items())
                         if t.startswith(topics.PREFIX) and t not in (topics.RAW_RX, topics.RAW_TX)},
            "channels": {t: n for t, n in sorted(counts.items()) if not t.startswith(topics.PREFIX)},
            "mission": {"name": mission.get("name"), "items": int(mission["item_count"])} if mission else None,
            "parameters": len(r.metadata.get("parameters", {})),
            "attachments": r.attachment_names,
            "verdicts": verdicts,
        }


def format_info(info: dict[str, Any]) -> str:
    """The info as a short text table."""
    v = info["vehicle"]
    lines = [f"file        {info['file']} ({info['size_bytes'] / 1e6:.2f} MB)"
             + ("  RECOVERED: the recorder did not finish this file; the torn end was dropped"
                if info["recovered"] else ""),
             f"recorded    {info['start_utc'] or '-'} from the {info['side']} side, {info['duration_s']:.1f} s",
             "vehicle     " + (f"sysid {v.get('sysid')} compid {v.get('compid')} {v.get('type', '')} "
                              f"{v.get('autopilot', '')} firmware {v.get('firmware', '-')}" if v else "-"),
             f"frames      {info['frames']['rx']} received, {info['frames']['tx']} sent",
             f"mission     {info['mission']['name']} ({info['mission']['items']} items)" if info["mission"]
             else "mission     -",
             f"parameters  {info['parameters']}",
             "", f"{'message (sysid/compid/name)':<44} {'count':>8} {'rate Hz':>9}"]
    for t, m in info["messages"].items():
        lines.append(f"{t[len(topics.PREFIX):]:<44} {m['count']:>8} {m['rate_hz']:>9.2f}")
    if info["channels"]:
        lines += ["", f"{'channel':<44} {'count':>8}"]
        lines += [f"{t:<44} {n:>8}" for t, n in info["channels"].items()]
    if info["verdicts"]:
        lines += ["", "mission verdicts"]
        for x in info["verdicts"]:
            lines.append(f"  {'PASS' if x.get('pass') else 'FAIL'}  {x.get('name')}: {x.get('value')} "
                         f"(limit {x.get('limit')}) {x.get('detail') or ''}".rstrip())
    return "\n".join(lines)
