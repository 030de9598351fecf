"""Damaged MCAP logs are reported, not trusted: chunk CRCs are checked, corrupt chunks are skipped and counted
("N chunks corrupt, X s missing"), and plot, export and replay work on the readable chunks or exit 2 with one
line; no tool exits 0 having produced nothing."""

import json
import random
import re

import pytest

from ground.cli import main as ground
from logs import synthetic
from logs.reader import LogReader
from vehicle_proc import free_udp_port

DURATION_S = 240.0
# Small chunks, so that damage hits a few of many. A closing Recorder re-chunks a live file into chunk_size chunks,
# so this (not the wall-time pace of the recording) fixes how many there are: about 3 MiB in 256 KiB chunks.
CHUNK_SIZE = 256 * 1024


@pytest.fixture(scope="module")
def intact(tmp_path_factory):
    path = tmp_path_factory.mktemp("damaged") / "intact.mcap"
    synthetic.record(str(path), DURATION_S, chunk_size=CHUNK_SIZE)
    with LogReader(path) as r:
        frames = len(r.frames())
        assert r.verify() == [] and r.damage_summary == "" and len(r._chunks) >= 10
        chunks = [(c.offset, c.start, c.end) for c in r._chunks]
    return path, frames, chunks


def _zeroed(intact, tmp_path):
    """5,000 zero bytes in the middle of the file (inside one chunk's compressed data)."""
    path, _, chunks = intact
    data = bytearray(path.read_bytes())
    offset = chunks[len(chunks) // 2][0] + 200
    data[offset:offset + 5000] = bytes(5000)
    out = tmp_path / "zeros.mcap"
    out.write_bytes(data)
    return out


def _flipped(intact, tmp_path, n=4):
    """n flipped bytes, spread over the data section (a few chunks hit, most intact)."""
    path, _, chunks = intact
    data = bytearray(path.read_bytes())
    rnd = random.Random(7)
    lo, hi = chunks[1][0], chunks[-2][0]
    for _ in range(n):
        data[rnd.randrange(lo, hi)] ^= 0xFF
    out = tmp_path / "flipped.mcap"
    out.write_bytes(data)
    return out


def _run(capsys, argv):
    rc = ground(argv)
    cap = capsys.readouterr()
    return rc, cap.out, [line for line in cap.err.splitlines() if line.strip()]


@pytest.mark.parametrize("damage", [_zeroed, _flipped])
def test_info_reports_the_damage(intact, tmp_path, capsys, damage):
    bad = damage(intact, tmp_path)
    rc, out, err = _run(capsys, ["log", "info", str(bad)])
    assert rc == 0 and err == []
    m = re.search(r"DAMAGED: (\d+) chunks? corrupt.* ([\d.]+) s missing", out.splitlines()[0])
    assert m, out.splitlines()[0]
    n_bad, missing = int(m.group(1)), float(m.group(2))
    assert 1 <= n_bad < len(intact[2]) and 0.0 < missing < DURATION_S
    rc, out, _ = _run(capsys, ["log", "info", str(bad), "--json"])
    info = json.loads(out)
    assert info["damage"] and not info["recovered"]
    # the counts are those of the readable chunks, fewer than the summary's statistics claim
    with LogReader(intact[0]) as r:
        full = r.topics
    assert sum(m["count"] for m in info["messages"].values()) < sum(
        n for t, n in full.items() if t.startswith("/mavlink/") and t not in ("/mavlink/rx", "/mavlink/tx"))


@pytest.mark.parametrize("damage", [_zeroed, _flipped])
def test_plot_export_and_replay_work_on_the_readable_chunks(intact, tmp_path, capsys, damage):
    bad = damage(intact, tmp_path)
    _, intact_frames, _ = intact
    rc, out, err = _run(capsys, ["log", "plot", str(bad), "-o", str(tmp_path / "plots")])
    assert rc == 0 and len(err) == 1 and "DAMAGED" in err[0] and "chunk" in err[0]
    pngs = sorted(tmp_path.glob("plots/*.png"))
    assert len(pngs) >= 3 and all(p.stat().st_size > 10_000 for p in pngs)
    rc, out, err = _run(capsys, ["log", "export", str(bad), "-o", str(tmp_path / "x.tlog")])
    assert rc == 0 and len(err) == 1 and "DAMAGED" in err[0]
    n = int(re.search(r": (\d+) frames", out).group(1))
    assert 0 < n < intact_frames
    port = free_udp_port()
    rc, out, err = _run(capsys, ["replay", str(bad), "--speed", "inf", "--to", f"udpout:127.0.0.1:{port}",
                                 "--no-answer"])
    assert rc == 0 and "DAMAGED" in err[0]
    assert 0 < json.loads(out.strip().splitlines()[-1])["sent"] < intact_frames


def test_a_log_with_nothing_readable_exits_2_with_one_line(intact, tmp_path, capsys):
    path, _, chunks = intact
    data = bytearray(path.read_bytes())
    for offset, *_ in chunks:  # every chunk's data corrupted
        data[offset + 60:offset + 80] = bytes(20)
    bad = tmp_path / "allbad.mcap"
    bad.write_bytes(data)
    rc, out, err = _run(capsys, ["log", "info", str(bad)])
    assert rc == 0 and f"DAMAGED: {len(chunks)} chunks corrupt" in out
    for argv in (["log", "plot", str(bad), "-o", str(tmp_path / "p")],
                 ["log", "export", str(bad), "-o", str(tmp_path / "y.tlog")],
                 ["replay", str(bad), "--speed", "inf", "--to", f"udpout:127.0.0.1:{free_udp_port()}"]):
        rc, out, err = _run(capsys, argv)
        assert rc == 2, argv
        assert len([e for e in err if "DAMAGED" not in e]) == 1, (argv, err)
    assert not (tmp_path / "y.tlog").exists() and not list((tmp_path / "p").glob("*.png"))


@pytest.mark.parametrize("size", [8, 30])
def test_a_stub_starting_with_the_magic_is_named_in_one_line(intact, tmp_path, capsys, size):
    stub = tmp_path / f"stub{size}.mcap"
    stub.write_bytes(intact[0].read_bytes()[:size])
    rc, out, err = _run(capsys, ["log", "export", str(stub), "-o", str(tmp_path / "s.tlog")])
    assert rc == 2 and len(err) == 1 and str(stub) in err[0]
