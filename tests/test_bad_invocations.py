"""A table of bad invocations of `vfc` and `ground`: each prints exactly one error line naming the thing at
fault, exits with the documented code (cliutil.EXIT_CODES, docs/cli.md), prints no traceback, and leaves
every file that existed before byte-identical. Almost all fail before any flight or network wait, so the
table runs in-process; a sample also runs through the installed entry points."""

from __future__ import annotations

import contextlib
import hashlib
import io
import json
import subprocess
import sys
from pathlib import Path

import pytest

from cliutil import EXIT_CODES, EXIT_USAGE
from conftest import MISSIONS
from ground.cli import main as ground_main
from vfc.cli import main as vfc_main

U = EXIT_USAGE


def _tlog() -> bytes:
    """A short .tlog as QGC writes one: [uint64 BE microseconds][MAVLink 2 frame], here 20 heartbeats."""
    import struct

    from pymavlink.dialects.v20 import common

    mav = common.MAVLink(None, srcSystem=1, srcComponent=1)
    frames = [mav.heartbeat_encode(2, 12, 0, 0, 3).pack(mav) for _ in range(20)]
    return b"".join(struct.pack(">Q", 1_700_000_000_000_000 + 100_000 * i) + f for i, f in enumerate(frames))


def _plan_with(tmp: Path, name: str, change) -> str:
    doc = json.loads((MISSIONS / "hover.plan").read_text())
    change(doc["mission"]["items"])
    (tmp / name).write_text(json.dumps(doc))
    return str(tmp / name)


@pytest.fixture(scope="module")
def work(tmp_path_factory):
    """A folder of precious files: a real recording, its .tlog, a trace, a parameter file, plans, junk."""
    d = tmp_path_factory.mktemp("bad")
    assert vfc_main(["fly", str(MISSIONS / "payload-setpoint.plan"), "--sensors", "ideal", "--log", str(d / "keep.mcap"),
                     "--trace", str(d / "keep.csv")]) == 0
    (d / "keep.tlog").write_bytes(_tlog())
    (d / "keep.params").write_text("# my notes: do not lose\n1\t1\tMPC_XY_P\t0.9\t9\nFOO_BAR 3\n")
    (d / "keep.plan").write_text((MISSIONS / "hover.plan").read_text())
    (d / "dir").mkdir()
    (d / "empty.plan").write_text("")
    (d / "random.bin").write_bytes(bytes(range(256)) * 8)
    (d / "deep.plan").write_text("[" * 200_000)
    (d / "badvalue.params").write_text("1\t1\tMPC_XY_P\t1e300\t9\n")
    (d / "abc.params").write_text("1\t1\tMPC_XY_P\tabc\t9\n")
    (d / "key.hex").write_text("")
    def big(items):
        items[1:2] = [dict(items[1]) for _ in range(10_000)]

    def slow(items):
        items.insert(1, {"autoContinue": True, "command": 178, "doJumpId": 0, "frame": 2, "type": "SimpleItem",
                         "params": [1, 0, -1, 0, 0, 0, 0]})

    def renumbered(change):
        def apply(items):
            change(items)
            for n, it in enumerate(items):
                it["doJumpId"] = n + 1
        return apply

    _plan_with(d, "big10k.plan", renumbered(big))
    _plan_with(d, "minus50.plan", lambda items: items[1]["params"].__setitem__(6, -50.0))
    _plan_with(d, "speed0.plan", renumbered(slow))
    return d


def cases(d: Path) -> list[tuple[str, list[str], int, str]]:
    """(program, argv, exit code, what the error line must name)."""
    hover = str(MISSIONS / "hover.plan")
    k = {n: str(d / n) for n in ("keep.mcap", "keep.csv", "keep.tlog", "keep.params", "keep.plan", "dir",
                                  "empty.plan", "random.bin", "deep.plan", "big10k.plan", "minus50.plan",
                                  "speed0.plan", "badvalue.params", "abc.params", "key.hex")}
    nodir = "/nonexistent/d"
    fly = ["fly", hover, "--sensors", "ideal"]
    c = [
        # vfc fly: output paths, checked before flying
        ("vfc", [*fly, "--trace", f"{nodir}/t.csv"], U, nodir),
        ("vfc", [*fly, "--trace", "/dev/full"], U, "/dev/full"),
        ("vfc", [*fly, "--log", f"{nodir}/t.mcap"], U, nodir),
        ("vfc", [*fly, "--log", k["dir"]], U, "is a directory"),
        ("vfc", [*fly, "--log", "/dev/full"], U, "/dev/full"),
        ("vfc", [*fly, "--log", k["keep.mcap"]], U, "already exists"),
        ("vfc", [*fly, "--trace", k["keep.csv"]], U, "keep.csv"),
        ("vfc", ["fly", k["keep.plan"], "--trace", k["keep.plan"]], U, "is also the input"),
        ("vfc", [*fly, "--trace", str(d / "x.csv"), "--log", str(d / "x.csv")], U, "x.csv"),
        ("vfc", [*fly, "--trace", "/proc/nope/t.csv"], U, "/proc/nope"),
        # vfc fly: numbers
        ("vfc", [*fly, "--load-mass", "-1"], U, "--load-mass"),
        ("vfc", [*fly, "--load-mass", "0"], U, "--load-mass"),
        ("vfc", [*fly, "--load-mass", "nan"], U, "--load-mass"),
        ("vfc", [*fly, "--load-mass", "abc"], U, "--load-mass"),
        ("vfc", [*fly, "--gust", "-1"], U, "--gust"),
        ("vfc", [*fly, "--gust", "nan"], U, "--gust"),
        ("vfc", [*fly, "--timeout", "0"], U, "--timeout"),
        ("vfc", [*fly, "--timeout", "-5"], U, "--timeout"),
        ("vfc", [*fly, "--timeout", "nan"], U, "--timeout"),
        ("vfc", [*fly, "--drag", "-1"], U, "--drag"),
        ("vfc", [*fly, "--battery-soc", "1.5"], U, "--battery-soc"),
        ("vfc", [*fly, "--battery-soc", "nan"], U, "--battery-soc"),
        ("vfc", [*fly, "--seed", "-1"], U, "--seed"),
        ("vfc", [*fly, "--speed", "abc"], U, "--speed"),
        ("vfc", [*fly, "--speed", "0"], U, "--speed"),
        ("vfc", [*fly, "--speed", "-1"], U, "--speed"),
        ("vfc", [*fly, "--wind", "1,2"], U, "--wind"),
        ("vfc", [*fly, "--wind", "a,b,c"], U, "--wind"),
        ("vfc", [*fly, "--load-angles", "0,0"], U, "--load-angles"),
        ("vfc", [*fly, "--load-angles", "x"], U, "--load-angles"),
        # vfc fly: names
        ("vfc", [*fly, "--vehicle", "nope"], U, "nope"),
        ("vfc", [*fly, "--param", "FOO=1"], U, "FOO"),
        ("vfc", [*fly, "--param", "MPC_XY_P=nan"], U, "MPC_XY_P"),
        ("vfc", [*fly, "--param", "MPC_XY_P=abc"], U, "MPC_XY_P"),
        ("vfc", [*fly, "--param", "MPC_XY_P"], U, "MPC_XY_P"),
        ("vfc", [*fly, "--requirements", "nope"], U, "nope"),
        # vfc fly: mission files the vehicle cannot fly
        ("vfc", ["fly", str(d / "nosuch.plan")], U, "nosuch.plan"),
        ("vfc", ["fly", k["dir"]], U, "dir"),
        ("vfc", ["fly", k["empty.plan"]], U, "empty.plan"),
        ("vfc", ["fly", k["random.bin"]], U, "random.bin"),
        ("vfc", ["fly", k["deep.plan"]], U, "deep.plan"),
        ("vfc", ["fly", k["big10k.plan"]], U, "10002 items"),
        ("vfc", ["fly", k["minus50.plan"]], U, "below home"),
        ("vfc", ["fly", k["speed0.plan"]], U, "speed 0"),
        ("vfc", ["fly"], U, "mission"),
        # vfc run (every case fails before a socket is bound)
        ("vfc", ["run", "--instance", "999"], U, "--instance"),
        ("vfc", ["run", "--instance", "160", "--params", k["dir"]], U, "--params"),
        ("vfc", ["run", "--instance", "160", "--params", k["random.bin"]], U, "random.bin"),
        ("vfc", ["run", "--instance", "160", "--params", f"{nodir}/p.params"], U, nodir),
        ("vfc", ["run", "--instance", "160", "--log", f"{nodir}/x.mcap"], U, nodir),
        ("vfc", ["run", "--instance", "160", "--log", k["keep.mcap"]], U, "already exists"),
        ("vfc", ["run", "--instance", "160", "--vehicle", "nope"], U, "nope"),
        ("vfc", ["run", "--instance", "160", "--home", "100,0,0"], U, "--home"),
        ("vfc", ["run", "--instance", "160", "--gcs", "nonsense"], U, "nonsense"),
        ("vfc", ["run", "--instance", "160", "--gcs", "999.0.0.1:5"], U, "999.0.0.1"),
        ("vfc", ["run", "--instance", "160", "--speed", "0"], U, "--speed"),
        ("vfc", ["run", "--instance", "160", "--signing-key", f"{nodir}/key"], U, nodir),
        ("vfc", ["run", "--instance", "160", "--signing-key", k["key.hex"]], U, "key.hex"),
        # vfc openloop
        ("vfc", ["openloop", "--csv", f"{nodir}/x.csv"], U, nodir),
        ("vfc", ["openloop", "--csv", k["keep.csv"]], U, "already exists"),
        ("vfc", ["openloop", "--dt", "0"], U, "--dt"),
        ("vfc", ["openloop", "--dt", "-0.001"], U, "--dt"),
        ("vfc", ["openloop", "--t-end", "0.5"], U, "--t-end"),
        ("vfc", ["openloop", "--seeds", "-1"], U, "--seeds"),
        ("vfc", ["openloop", "--sigma-pos", "-1"], U, "--sigma-pos"),
        ("vfc", ["openloop", "--sigma-pos", "nan"], U, "--sigma-pos"),
        # vfc demo (before the autopilot starts)
        ("vfc", ["demo", "--output-dir", "/dev/null"], U, "/dev/null"),
        ("vfc", ["demo", "--output-dir", "/proc/nope"], U, "/proc/nope"),
        ("vfc", ["demo", "--instance", "999"], U, "--instance"),
        ("vfc", ["demo", "--mission", k["empty.plan"]], U, "empty.plan"),
        ("vfc", ["demo", "--speed", "abc"], U, "--speed"),
        ("vfc", ["sim-check", "--case", "nope"], U, "nope"),
        ("vfc", ["nope"], U, "nope"),
        # ground: connection options
        ("ground", ["status", "--url", "nonsense"], U, "nonsense"),
        ("ground", ["status", "--url", "udpin:127.0.0.1:99999"], U, "99999"),
        ("ground", ["status", "--url", "udpin::14550"], U, "--url"),
        ("ground", ["status", "--timeout", "-1"], U, "--timeout"),
        ("ground", ["status", "--timeout", "nan"], U, "--timeout"),
        ("ground", ["status", "--sysid", "300"], U, "--sysid"),
        ("ground", ["status", "--signing-key", f"{nodir}/key"], U, nodir),
        ("ground", ["watch", "--duration", "-1"], U, "--duration"),
        # ground: parameters
        ("ground", ["param", "set", "MPC_XY_P", "1e39"], U, "MPC_XY_P"),
        ("ground", ["param", "set", "MPC_XY_P", "-1e300"], U, "MPC_XY_P"),
        ("ground", ["param", "set", "MPC_XY_P", "abc"], U, "value"),
        ("ground", ["param", "set", "MPC_XY_P"], U, "value"),
        ("ground", ["param", "save", f"{nodir}/p.params"], U, nodir),
        ("ground", ["param", "save", k["keep.params"]], U, "already exists"),
        ("ground", ["param", "save", k["dir"]], U, "is a directory"),
        ("ground", ["param", "load", str(d / "nosuch.params")], U, "nosuch.params"),
        ("ground", ["param", "load", k["dir"]], U, "is a directory"),
        ("ground", ["param", "load", k["random.bin"]], U, "random.bin"),
        ("ground", ["param", "load", k["badvalue.params"]], U, "badvalue.params:1"),
        ("ground", ["param", "load", k["abc.params"]], U, "abc.params:1"),
        # ground: missions
        ("ground", ["mission", "download", f"{nodir}/x.plan"], U, nodir),
        ("ground", ["mission", "download", k["keep.plan"]], U, "already exists"),
        ("ground", ["mission", "check", k["deep.plan"]], U, "deep.plan"),
        ("ground", ["mission", "check", k["big10k.plan"]], U, "10002 items"),
        ("ground", ["mission", "check", k["minus50.plan"]], U, "below home"),
        ("ground", ["mission", "check", k["speed0.plan"]], U, "speed 0"),
        ("ground", ["mission", "check", k["random.bin"]], U, "random.bin"),
        ("ground", ["mission", "upload", str(d / "nosuch.plan")], U, "nosuch.plan"),
        ("ground", ["mission", "upload"], U, "file"),
        ("ground", ["mission", "nope"], U, "nope"),
        # ground: commands
        ("ground", ["goto", "nan", "nan", "nan"], U, "latitude"),
        ("ground", ["goto", "1e300", "0", "0"], U, "latitude"),
        ("ground", ["goto", "47", "-inf", "0"], U, "longitude"),
        ("ground", ["goto", "47", "8", "inf"], U, "altitude"),
        ("ground", ["takeoff", "inf"], U, "altitude"),
        ("ground", ["takeoff", "abc"], U, "ALT"),
        ("ground", ["mode"], U, "name"),
        # ground fly
        ("ground", ["fly", str(d / "nosuch.plan")], U, "nosuch.plan"),
        ("ground", ["fly", hover, "--log", f"{nodir}/x.mcap"], U, nodir),
        ("ground", ["fly", hover, "--log", k["keep.mcap"]], U, "already exists"),
        ("ground", ["fly", hover, "--max-time", "0"], U, "--max-time"),
        ("ground", ["fly", hover, "--requirements", "nope"], U, "nope"),
        ("ground", ["fly", hover, "--url", "nonsense"], U, "nonsense"),
        # ground log: recording and conversions
        ("ground", ["log", "-o", k["keep.mcap"]], U, "already exists"),
        ("ground", ["log", "-o", f"{nodir}/x.mcap"], U, nodir),
        ("ground", ["log", "-o", str(d / "x.mcap"), "--duration", "-1"], U, "--duration"),
        ("ground", ["log", "-o", str(d / "x.mcap"), "--duration", "nan"], U, "--duration"),
        ("ground", ["log", "import", str(d / "nosuch.tlog"), "-o", k["keep.mcap"]], U, "nosuch.tlog"),
        ("ground", ["log", "import", k["keep.tlog"], "-o", k["keep.tlog"]], U, "is also the input"),
        ("ground", ["log", "import", k["keep.tlog"]], U, "already exists"),
        ("ground", ["log", "import", k["random.bin"], "-o", str(d / "new.mcap")], U, "random.bin"),
        ("ground", ["log", "import", k["keep.mcap"], "-o", str(d / "new.mcap")], U, "keep.mcap"),
        ("ground", ["log", "export", k["keep.mcap"], "-o", k["keep.mcap"]], U, "is also the input"),
        ("ground", ["log", "export", "--tlog", k["keep.mcap"], "-o", k["keep.mcap"]], U, "is also the input"),
        ("ground", ["log", "export", k["keep.mcap"]], U, "already exists"),
        ("ground", ["log", "export", str(d / "nosuch.mcap")], U, "nosuch.mcap"),
        ("ground", ["log", "export", k["random.bin"], "-o", str(d / "new.tlog")], U, "random.bin"),
        ("ground", ["log", "info", str(d / "nosuch.mcap")], U, "nosuch.mcap"),
        ("ground", ["log", "info", k["random.bin"]], U, "random.bin"),
        ("ground", ["log", "plot", str(d / "nosuch.mcap")], U, "nosuch.mcap"),
        ("ground", ["log", "plot", k["keep.mcap"], "-o", "/dev/null"], U, "/dev/null"),
        ("ground", ["replay", str(d / "nosuch.mcap")], U, "nosuch.mcap"),
        ("ground", ["replay", k["keep.mcap"], "--speed", "0"], U, "speed"),
        ("ground", ["nope"], U, "nope"),
    ]
    return c


def _snapshot(d: Path) -> dict[str, str]:
    return {str(p.relative_to(d)): hashlib.sha256(p.read_bytes()).hexdigest()
            for p in sorted(d.rglob("*")) if p.is_file()}


def _run_in_process(prog: str, argv: list[str]) -> tuple[int, str, str]:
    out, err = io.StringIO(), io.StringIO()
    main = vfc_main if prog == "vfc" else ground_main
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        try:
            rc = main(argv)
        except SystemExit as exc:  # argparse
            rc = exc.code
    return rc, out.getvalue(), err.getvalue()


def _check(prog, argv, code, culprit, rc, err):
    lines = [line for line in err.splitlines() if line.strip()]
    assert rc == code, f"{prog} {' '.join(argv)}: exit {rc}, expected {code}: {err!r}"
    assert code in EXIT_CODES
    assert len(lines) == 1, f"{prog} {' '.join(argv)}: {len(lines)} error lines: {err!r}"
    assert "Traceback" not in err
    assert culprit in lines[0], f"{prog} {' '.join(argv)}: {lines[0]!r} does not name {culprit!r}"


def test_at_least_80_bad_invocations_each_give_one_line_the_code_and_touch_nothing(work):
    table = cases(work)
    assert len(table) >= 80 and {p for p, *_ in table} == {"vfc", "ground"}
    before = _snapshot(work)
    for prog, argv, code, culprit in table:
        rc, _, err = _run_in_process(prog, argv)
        _check(prog, argv, code, culprit, rc, err)
        assert _snapshot(work) == before, f"{prog} {' '.join(argv)} changed a file"


def test_a_sample_through_the_installed_commands_prints_no_traceback(work):
    table = cases(work)
    sample = table[::9]
    before = _snapshot(work)
    procs = [(prog, argv, code, culprit,
              subprocess.Popen([sys.executable, "-m", f"{prog}.cli", *argv], stdout=subprocess.PIPE,
                               stderr=subprocess.PIPE, text=True))
             for prog, argv, code, culprit in sample]
    for prog, argv, code, culprit, p in procs:
        _, err = p.communicate(timeout=120)
        _check(prog, argv, code, culprit, p.returncode, err)
    assert _snapshot(work) == before
