"""`ground log import` / `export` never modify their input, refuse output == input, leave any pre-existing
output untouched when a conversion fails, and never overwrite a recording without --force."""

import hashlib
import struct

from pymavlink.dialects.v20 import common

from ground.cli import main as ground
from logs.reader import LogReader


def _tlog(n: int = 50) -> bytes:
    mav = common.MAVLink(None, srcSystem=1, srcComponent=1)
    frames = []
    for i in range(n):
        msg = mav.heartbeat_encode(2, 12, 0, 0, 3) if i % 2 else mav.attitude_encode(i * 10, 0.1, 0.2, 0.3, 0, 0, 0)
        frames.append(msg.pack(mav))
    return b"".join(struct.pack(">Q", 1_700_000_000_000_000 + 20_000 * i) + f for i, f in enumerate(frames))


def _sha(p) -> str:
    return hashlib.sha256(p.read_bytes()).hexdigest()


def test_round_trip_with_default_names_never_overwrites_the_original(tmp_path, capsys):
    tlog = tmp_path / "rt.tlog"
    tlog.write_bytes(_tlog())
    tlog_sha = _sha(tlog)
    assert ground(["log", "import", str(tlog)]) == 0  # -> rt.mcap
    mcap = tmp_path / "rt.mcap"
    mcap_sha = _sha(mcap)
    with LogReader(mcap) as r:
        assert r.topics["/mavlink/rx"] == 50
    assert _sha(tlog) == tlog_sha  # the input was only read
    capsys.readouterr()
    # export back with the default name: rt.tlog exists -> refused, both files intact
    assert ground(["log", "export", str(mcap)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "rt.tlog: already exists" in err[0] and "--force" in err[0]
    # and import again: rt.mcap exists -> refused
    assert ground(["log", "import", str(tlog)]) == 2
    assert "rt.mcap: already exists" in capsys.readouterr().err
    assert _sha(tlog) == tlog_sha and _sha(mcap) == mcap_sha
    # --force replaces the output (never the input), and the result is complete
    assert ground(["log", "export", str(mcap), "--force"]) == 0
    assert _sha(mcap) == mcap_sha
    assert tlog.read_bytes() == _tlog()  # export of import is byte-exact
    assert not list(tmp_path.glob(".*.part"))  # no temporary file left behind


def test_output_equal_to_input_is_refused_even_with_force(tmp_path, capsys):
    tlog = tmp_path / "same.tlog"
    tlog.write_bytes(_tlog())
    sha = _sha(tlog)
    assert ground(["log", "import", str(tlog), "-o", str(tlog), "--force"]) == 2
    assert "is also the input" in capsys.readouterr().err
    assert ground(["log", "import", str(tlog), "-o", str(tmp_path / "same.mcap")]) == 0
    mcap = tmp_path / "same.mcap"
    msha = _sha(mcap)
    for argv in (["log", "export", str(mcap), "-o", str(mcap), "--force"],
                 ["log", "export", "--tlog", str(mcap), "-o", str(tmp_path / "." / "same.mcap"), "--force"]):
        assert ground(argv) == 2
        assert "is also the input" in capsys.readouterr().err
    assert _sha(tlog) == sha and _sha(mcap) == msha


def test_a_failed_conversion_leaves_the_existing_output_byte_identical(tmp_path, capsys):
    keep = tmp_path / "keep.mcap"
    (tmp_path / "ok.tlog").write_bytes(_tlog())
    assert ground(["log", "import", str(tmp_path / "ok.tlog"), "-o", str(keep)]) == 0
    sha = _sha(keep)
    bad_inputs = {"nosuch.tlog": None, "random.tlog": bytes(range(256)) * 16, "empty.tlog": b"",
                  "plan.tlog": b'{"fileType": "Plan"}'}
    for name, content in bad_inputs.items():
        if content is not None:
            (tmp_path / name).write_bytes(content)
        capsys.readouterr()
        rc = ground(["log", "import", str(tmp_path / name), "-o", str(keep), "--force"])
        err = capsys.readouterr().err.strip().splitlines()
        assert rc == 2 and len(err) == 1 and name in err[0], (name, err)
        assert _sha(keep) == sha, name
    assert ground(["log", "import", str(tmp_path / "dir"), "-o", str(keep), "--force"]) == 2
    assert _sha(keep) == sha
    assert not list(tmp_path.glob(".*.part"))
