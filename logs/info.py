"""`log info`: what a log holds, read from its summary, with every chunk's CRC checked (damage is reported,
never hidden behind a summary that still counts the lost messages), and the autopilot's STATUSTEXTs."""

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
        r.verify()
        duration = r.duration_s
        counts = r.topics
        rate = (lambda n: n / duration if duration > 0 else 0.0)
        report = r.metadata.get("report", {}).get("json")
        verdicts = json.loads(report).get("verdicts", []) if report else []
        mission = r.metadata.get("mission", {})
        return {
            "file": str(path), "size_bytes": os.path.getsize(path), "recovered": r.recovered,
            "torn": r.torn, "damage": r.damage_summary,
            "statustext": _statustexts(r),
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


def _statustexts(r: LogReader) -> list[dict[str, Any]]:
    """The vehicle's STATUSTEXTs (t from the start of the log, severity, text), from the decoded channel."""
    out = []
    for topic in r.decoded_topics("STATUSTEXT"):
        if topic.split("/")[2] == "255":
            continue
        for t, msg in r.json_messages(topic):
            text = msg.get("text", "")
            if text:
                out.append({"t_s": round((t - r.start_ns) / 1e9, 3), "severity": msg.get("severity"),
                            "text": text})
    out.sort(key=lambda m: m["t_s"])
    return out


_SEVERITY = {0: "EMERGENCY", 1: "ALERT", 2: "CRITICAL", 3: "ERROR", 4: "WARNING", 5: "NOTICE", 6: "INFO",
             7: "DEBUG"}


def _verdict_line(x: dict[str, Any]) -> str:
    from cliutil.fmt import fmt_limit, fmt_value  # the report's own formatting (units, yes/no, J/kJ)

    try:
        value = fmt_value(float(x.get("value")), x.get("unit", ""))
        limit = fmt_limit({**x, "unit": x.get("unit", ""), "limit": float(x.get("limit"))})
    except (TypeError, ValueError):
        value, limit = x.get("value"), x.get("limit")
    shown = f"  ({x['detail']})" if x.get("detail") else ""
    return f"  {'PASS' if x.get('pass') else 'FAIL'}  {x.get('name')}: {value} (limit {limit}){shown}"


def format_info(info: dict[str, Any]) -> str:
    """The info as a short text table."""
    v = info["vehicle"]
    if info.get("damage"):
        state = f"  DAMAGED: {info['damage']} (skipped; the rest is read)"
    elif info["recovered"] and info.get("torn", True):
        state = "  RECOVERED: the recorder did not finish this file; the torn end was dropped"
    elif info["recovered"]:
        state = "  RECOVERED: the file has no summary; read front to back"
    else:
        state = ""
    lines = [f"file        {info['file']} ({info['size_bytes'] / 1e6:.2f} MB)" + state,
             f"recorded    {info['start_utc'] or '-'} from the {info['side']} side, {info['duration_s']:.1f} s",
             "vehicle     " + (" ".join(f"{k} {v[k]}" for k in ("name", "sysid", "compid") if v.get(k) is not None)
                              + f" {v.get('type', '')} {v.get('autopilot', '')}".rstrip()
                              + (f" firmware {v['firmware']}" if v.get("firmware") else "") if v else "-"),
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
    if info.get("statustext"):
        lines += ["", "vehicle messages (STATUSTEXT)"]
        lines += [f"  {m['t_s']:8.2f} s  {_SEVERITY.get(m['severity'], m['severity'])!s:<9} {m['text']}"
                  for m in info["statustext"]]
    if info["verdicts"]:
        lines += ["", "mission verdicts"]
        lines += [_verdict_line(x) for x in info["verdicts"]]
    return "\n".join(lines)
