"""Reports tell the story: the autopilot's failsafe under the verdicts, the limit printed once, booleans as
yes/no, energy in J/kJ; `ground log info` lists the vehicle's STATUSTEXTs."""

import re

from pymavlink.dialects.v20 import common

from conftest import MISSIONS
from ground.cli import main as ground
from logs import synthetic
from logs.reader import LogReader
from vfc.cli import main


def test_the_critical_battery_report_shows_the_failsafe(capsys):
    rc = main(["fly", str(MISSIONS / "l-flight.plan"), "--sensors", "ideal", "--battery-soc", "0.085"])
    out = capsys.readouterr().out.splitlines()
    assert rc == 1
    messages = out[out.index("autopilot messages:") + 1:-1]
    failsafe = [m for m in messages if "Failsafe: critical battery, returning" in m]
    assert len(failsafe) == 1
    t = float(failsafe[0].split()[0])
    assert 10.0 < t < 30.0  # during the first leg, on the vehicle's clock
    assert any("FAIL  final descent flown" in line for line in out)


def test_report_lines_say_the_limit_once_with_yes_no_and_kilojoules(capsys):
    main(["fly", str(MISSIONS / "l-flight.plan"), "--sensors", "ideal"])
    out = capsys.readouterr().out.splitlines()
    verdicts = [line for line in out if line.startswith(("  PASS", "  FAIL"))]
    assert len(verdicts) == 14
    assert all(line.count("limit") == 1 for line in verdicts)
    assert "  PASS  no crash: yes (limit yes)" in verdicts
    # the measured figure with four significant digits, the limit once with its tolerance
    assert any(re.fullmatch(r"  PASS  leg 1: length between stops: 5\.0\d\d m \(limit 5 \+- 0\.05 m\)", line)
               for line in verdicts)
    assert re.search(r"energy used \d{4} J, left \d\d\.\d\d kJ", "\n".join(out))
    assert not any(re.search(r"\de[+-]\d", line) for line in verdicts if "kJ" in line or " J" in line)


def test_log_info_lists_the_statustexts(tmp_path, capsys):
    path = tmp_path / "s.mcap"
    synthetic.record(str(path), 60.0)
    parser = common.MAVLink(None)
    parser.robust_parsing = True
    with LogReader(path) as r:
        sent = [m.text for f in r.frames(("rx",)) for m in [parser.parse_char(f.data)]
                if m is not None and m.get_type() == "STATUSTEXT" and m.get_srcComponent() == 1]
    assert len(sent) >= 2
    assert ground(["log", "info", str(path)]) == 0
    out = capsys.readouterr().out.splitlines()
    start = out.index("vehicle messages (STATUSTEXT)")
    listed = [line for line in out[start + 1:] if re.match(r"^\s+\d+\.\d\d s  ", line)]
    assert [line.split(None, 3)[3] for line in listed] == sent
