"""Tests of the parameter registry: the table, checked sets, MAVLink encoding, files, indices, listeners."""

from __future__ import annotations

import math
import os
import struct
from pathlib import Path

import pytest

from vfc.param_table import INT32_MAX, INT32_MIN, PARAMS, ParamDef
from vfc.params import (
    ParamError,
    ParamRegistry,
    decode_param_value,
    encode_param_value,
    mav_param_type,
)


def f32(x: float) -> float:
    return struct.unpack("<f", struct.pack("<f", x))[0]


@pytest.fixture
def reg() -> ParamRegistry:
    return ParamRegistry()


# --- the table ----------------------------------------------------------------------


def test_every_default_lies_within_its_range() -> None:
    for d in PARAMS:
        assert d.min <= d.default <= d.max, d.name


def test_names_fit_mavlink_param_id_and_are_unique_and_uppercase() -> None:
    names = [d.name for d in PARAMS]
    assert len(names) == len(set(names))
    for name in names:
        assert len(name) <= 16, name
        assert name == name.upper() and name[0].isalpha(), name


def test_int32_defaults_and_limits_are_integral_int32() -> None:
    for d in PARAMS:
        assert d.type in ("INT32", "REAL32"), d.name
        if d.type == "INT32":
            for n in (d.default, d.min, d.max):
                assert isinstance(n, int) and INT32_MIN <= n <= INT32_MAX, d.name
        else:
            assert not d.values, d.name


def test_enum_defaults_are_enum_values_and_descriptions_are_one_line() -> None:
    for d in PARAMS:
        assert d.description and "\n" not in d.description, d.name
        if d.values:
            assert d.default in d.values, d.name


QGC_SETUP_NAMES = [
    # Airframe, Sensors, Radio, Flight modes, Power, Safety pages; toolbar; optional extras (qgc.md 2.6)
    "SYS_AUTOSTART",
    "MAV_SYS_ID",
    "SYS_AUTOCONFIG",
    "CAL_GYRO0_ID",
    "CAL_ACC0_ID",
    "CAL_MAG0_ID",
    "CAL_MAG1_ID",
    "CAL_MAG2_ID",
    "SYS_HAS_MAG",
    "COM_RC_IN_MODE",
    "RC_MAP_ROLL",
    "RC_MAP_PITCH",
    "RC_MAP_YAW",
    "RC_MAP_THROTTLE",
    "RC_MAP_FLAPS",
    "RC_MAP_AUX1",
    "RC_MAP_AUX2",
    "RC_MAP_FLTMODE",
    *(f"COM_FLTMODE{i}" for i in range(1, 7)),
    "BAT1_SOURCE",
    "BAT1_V_CHARGED",
    "BAT1_V_EMPTY",
    "BAT1_N_CELLS",
    "COM_LOW_BAT_ACT",
    "COM_RC_LOSS_T",
    "NAV_DLL_ACT",
    "NAV_RCL_ACT",
    "RTL_DESCEND_ALT",
    "RTL_LAND_DELAY",
    "RTL_RETURN_ALT",
    "BAT_LOW_THR",
    "BAT_CRIT_THR",
    "BAT_EMERGEN_THR",
    "GF_ACTION",
    "GF_MAX_HOR_DIST",
    "GF_MAX_VER_DIST",
    "COM_DL_LOSS_T",
    "MPC_XY_VEL_MAX",
    "SYS_HITL",
    "COM_DISARM_LAND",
    "LND_FLIGHT_T_HI",
    "LND_FLIGHT_T_LO",
    "PD_GRIPPER_EN",
    "SYS_VEHICLE_RESP",
    "MPC_LAND_SPEED",
    "MAV_TYPE",
]


def test_every_name_qgc_reads_exists(reg: ParamRegistry) -> None:
    missing = [n for n in QGC_SETUP_NAMES if n not in reg]
    assert missing == []


def test_qgc_setup_pages_are_complete_with_defaults(reg: ParamRegistry) -> None:
    assert reg.get("SYS_AUTOSTART") != 0  # Airframe
    assert reg.get("SYS_HAS_MAG") >= 1
    for name in ("CAL_GYRO0_ID", "CAL_ACC0_ID", "CAL_MAG0_ID", "CAL_MAG1_ID", "CAL_MAG2_ID"):
        assert reg.get(name) != 0, name  # Sensors
    assert reg.get("COM_RC_IN_MODE") == 1  # Radio: no RC needed
    power = [reg.get(n) for n in ("BAT1_V_CHARGED", "BAT1_V_EMPTY", "BAT1_N_CELLS")]
    assert reg.get("BAT1_SOURCE") == -1 or all(v != 0 for v in power)  # Power
    assert reg.get("SYS_HITL") == 0  # no HITL warning
    assert reg.get("MAV_TYPE") == 2 and reg.get("MAV_SYS_ID") == 1


def test_types_match_px4(reg: ParamRegistry) -> None:
    int32 = ["SYS_AUTOSTART", "COM_DL_LOSS_T", "NAV_DLL_ACT", "BAT1_N_CELLS", "CAL_ACC0_ID", "RC_MAP_ROLL"]
    real32 = [
        "MPC_XY_CRUISE",
        "COM_RC_LOSS_T",
        "COM_DISARM_LAND",
        "BAT1_CAPACITY",
        "MC_ROLL_P",
        "RTL_RETURN_ALT",
    ]
    assert [reg.definition(n).type for n in int32] == ["INT32"] * len(int32)
    assert [reg.definition(n).type for n in real32] == ["REAL32"] * len(real32)


def test_vehicle_specific_defaults(reg: ParamRegistry) -> None:
    assert reg.get("MIS_TAKEOFF_ALT") == 2.5
    assert reg.get("BAT1_N_CELLS") == 3 and reg.get("BAT1_CAPACITY") == 1500.0
    assert reg.get("BAT1_V_CHARGED") == 4.05 and reg.get("BAT1_SOURCE") == 0
    assert reg.get("VFC_SLUNG_DAMP") == 0.0
    assert reg.definition("MPC_LAND_SPEED").min == 0.01
    assert reg.set("MPC_LAND_SPEED", 0.01) == 0.01  # the seed mission lands at <= 1 cm/s


@pytest.mark.parametrize(
    "bad",
    [
        {"name": "A_NAME_LONGER_THAN_16"},
        {"name": "lower_case"},
        {"default": 5.0},  # above max
        {"type": "INT64"},
        {"type": "INT32", "default": 0.5},
        {"type": "INT32", "default": 0, "values": {1: "one"}},
        {"description": "two\nlines"},
        {"max": math.inf},
    ],
)
def test_bad_definitions_fail_at_creation(bad: dict) -> None:
    good = {
        "name": "GOOD_NAME",
        "type": "REAL32",
        "default": 0.0,
        "min": 0.0,
        "max": 1.0,
        "unit": "",
        "description": "ok",
    }
    with pytest.raises(ValueError):
        ParamDef(**{**good, **bad})


def test_registry_refuses_a_table_with_a_duplicate_name() -> None:
    with pytest.raises(ValueError, match="MC_ROLL_P"):
        ParamRegistry([*PARAMS, PARAMS[[d.name for d in PARAMS].index("MC_ROLL_P")]])


# --- set() ----------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("name", "value", "message"),
    [
        ("MPC_XY_CRUISE", 55.0, "MPC_XY_CRUISE: 55.0 is above the maximum 20.0 m/s"),
        ("MPC_XY_CRUISE", 0.05, "MPC_XY_CRUISE: 0.05 is below the minimum 0.1 m/s"),
        ("MC_ROLL_P", 12.5, "MC_ROLL_P: 12.5 is above the maximum 12.0"),
        ("COM_DL_LOSS_T", 400, "COM_DL_LOSS_T: 400 is above the maximum 300 s"),
        ("MC_ROLL_P", math.nan, "MC_ROLL_P: NaN is not a valid value"),
        ("MC_ROLL_P", math.inf, "MC_ROLL_P: inf is not a valid value"),
        ("MC_ROLL_P", -math.inf, "MC_ROLL_P: -inf is not a valid value"),
        ("SYS_AUTOSTART", math.nan, "SYS_AUTOSTART: NaN is not a valid value"),
        ("SYS_AUTOSTART", 4001.5, "SYS_AUTOSTART: 4001.5 is not an integer (the parameter is INT32)"),
        ("MC_ROLL_P", "4.0", "MC_ROLL_P: '4.0' is not a number"),
        (
            "NAV_DLL_ACT",
            4,
            (
                "NAV_DLL_ACT: 4 is not one of 0 (Disabled), 1 (Hold mode), 2 (Return mode), 3 (Land mode), "
                "5 (Terminate), 6 (Disarm)"
            ),
        ),
        ("FOO_BAR", 1.0, "FOO_BAR: no such parameter"),
    ],
)
def test_set_refuses_with_a_one_line_message_and_keeps_the_old_value(
    reg: ParamRegistry, name: str, value: object, message: str
) -> None:
    before = reg.snapshot()
    with pytest.raises(ParamError) as info:
        reg.set(name, value)  # type: ignore[arg-type]
    assert str(info.value) == message
    assert "\n" not in str(info.value)
    assert isinstance(info.value, ValueError)
    assert reg.snapshot() == before


def test_get_of_unknown_name_raises_param_error(reg: ParamRegistry) -> None:
    with pytest.raises(ParamError, match="^FOO_BAR: no such parameter$"):
        reg.get("FOO_BAR")


def test_every_parameter_accepts_its_boundaries(reg: ParamRegistry) -> None:
    for d in reg.defs():
        assert reg.set(d.name, d.min) == d.min, d.name
        assert reg.set(d.name, d.max) == d.max, d.name


def test_float32_rounded_limit_lands_exactly_on_the_limit(reg: ParamRegistry) -> None:
    # A GCS sends 0.01 as float32 0.009999999776..., just below the float64 minimum.
    assert f32(0.01) < 0.01
    assert reg.set("MPC_LAND_SPEED", f32(0.01)) == 0.01
    assert f32(0.6) > 0.6
    assert reg.set("MC_PITCHRATE_P", f32(0.6)) == 0.6  # the maximum
    with pytest.raises(ParamError, match="below the minimum 0.01 m/s"):
        reg.set("MPC_LAND_SPEED", 0.0099)


def test_int32_values_are_stored_as_int(reg: ParamRegistry) -> None:
    stored = reg.set("SYS_AUTOSTART", 4002.0)
    assert stored == 4002 and type(stored) is int
    assert type(reg.get("SYS_AUTOSTART")) is int
    assert type(reg.set("MC_ROLL_P", 5)) is float


def test_int32_values_that_would_not_survive_mavlink_are_refused(reg: ParamRegistry) -> None:
    # 0x7F800001 is a float32 signalling NaN: a Python float quiets it, changing the int.
    with pytest.raises(ParamError, match="CAL_MAG0_ID: 2139095041 cannot be sent byte-wise"):
        reg.set("CAL_MAG0_ID", 0x7F800001)
    assert reg.get("CAL_MAG0_ID") == 197388


# --- MAVLink byte-wise encoding ---------------------------------------------------------


def test_mav_param_type_numbers() -> None:
    assert mav_param_type("INT32") == 6
    assert mav_param_type("REAL32") == 9
    with pytest.raises(ValueError):
        mav_param_type("INT8")  # type: ignore[arg-type]


def test_int32_4001_encodes_to_the_float_with_its_bytes() -> None:
    f = encode_param_value(4001, "INT32")
    assert struct.pack("<f", f) == struct.pack("<i", 4001)
    assert f == struct.unpack("<f", struct.pack("<i", 4001))[0]


@pytest.mark.parametrize(
    "value",
    [0, 1, -1, 4001, 1310988, 197388, 2**31 - 1, -(2**31), -4194304, 0x7F800000, 0x7FC00000, 123456789],
)
def test_int32_round_trips_byte_wise(value: int) -> None:
    f = encode_param_value(value, "INT32")
    assert decode_param_value(f, "INT32") == value
    assert struct.pack("<f", f) == struct.pack("<i", value)


@pytest.mark.parametrize("value", [0x7F800001, 0x7FBFFFFF, -8388607, -4194305])
def test_int32_signalling_nan_patterns_are_refused_by_encode(value: int) -> None:
    with pytest.raises(ValueError, match="signalling NaN"):
        encode_param_value(value, "INT32")


@pytest.mark.parametrize("value", [0.0, 0.5, -1.0, 2.5, 4.05, 0.95, 1e-3, 1500.0, -0.4, 3.4e38])
def test_real32_round_trips_at_float32_precision(value: float) -> None:
    f = encode_param_value(value, "REAL32")
    assert f == f32(value)
    assert decode_param_value(f, "REAL32") == f32(value)
    assert encode_param_value(decode_param_value(f, "REAL32"), "REAL32") == f  # exact once float32


def test_every_default_survives_encoding(reg: ParamRegistry) -> None:
    for d in reg.defs():
        back = decode_param_value(encode_param_value(d.default, d.type), d.type)
        assert back == (d.default if d.type == "INT32" else f32(d.default)), d.name


def test_int32_survives_a_real_mavlink_param_value_message() -> None:
    mavlink2 = pytest.importorskip("pymavlink.dialects.v20.common")
    link = mavlink2.MAVLink(None, srcSystem=1, srcComponent=1)
    for value in (-1, 4001, 2**31 - 1, 1310988):
        msg = mavlink2.MAVLink_param_value_message(
            b"CAL_ACC0_ID", encode_param_value(value, "INT32"), mav_param_type("INT32"), 1, 0
        )
        received = link.decode(bytearray(msg.pack(link)))
        assert decode_param_value(received.param_value, "INT32") == value


# --- files --------------------------------------------------------------------------------


def test_save_then_load_preserves_every_value_and_type(reg: ParamRegistry, tmp_path: Path) -> None:
    changes = {
        "SYS_AUTOSTART": 4002,
        "CAL_MAG2_ID": INT32_MIN,
        "CAL_ACC0_ID": INT32_MAX,
        "LND_FLIGHT_T_LO": -1042563296,
        "MC_ROLL_P": 0.123456789,
        "MPC_XY_P": f32(0.95),
        "BAT1_CAPACITY": 99999.5,
        "NAV_DLL_ACT": 3,
        "MPC_LAND_SPEED": 0.01,
        "GF_MAX_HOR_DIST": 1e-05,
        "NAV_LOITER_RAD": -80.0,
    }
    for name, value in changes.items():
        reg.set(name, value)
    path = tmp_path / "vfc.params"
    reg.save(path)

    other = ParamRegistry()
    assert other.load(path) == []
    assert other.snapshot() == reg.snapshot()
    assert all(type(other.get(n)) is type(reg.get(n)) for n, _ in reg)

    rows = [line.split("\t") for line in path.read_text().splitlines() if not line.startswith("#")]
    assert len(rows) == len(reg)
    for sysid, compid, name, value, mav_type in rows:
        assert (sysid, compid) == ("1", "1")
        assert int(mav_type) == mav_param_type(reg.definition(name).type)


def test_saved_file_has_qgc_header(reg: ParamRegistry, tmp_path: Path) -> None:
    path = tmp_path / "vfc.params"
    reg.save(path)
    lines = path.read_text().splitlines()
    assert lines[0] == "# Onboard parameters for Vehicle 1"
    assert "# Vehicle-Id Component-Id Name Value Type" in lines
    assert "1\t1\tSYS_AUTOSTART\t4001\t6" in lines
    assert "1\t1\tMIS_TAKEOFF_ALT\t2.5\t9" in lines


def test_load_reads_a_qgc_written_file(reg: ParamRegistry, tmp_path: Path) -> None:
    path = tmp_path / "qgc.params"
    path.write_text(
        "# Onboard parameters for Vehicle 1\n#\n# Stack: PX4 Pro\n# Vehicle: Multi-Rotor\n# Version: 1.15.0 \n"
        "# Git Revision: 0000000000000000\n#\n# Vehicle-Id Component-Id Name Value Type\n"
        "1\t1\tMPC_XY_P\t0.949999988079071045\t9\n"
        "1\t1\tMPC_XY_CRUISE\t4.000000000000000000\t9\n"
        "1\t1\tCOM_DL_LOSS_T\t20\t6\n"
    )
    assert reg.load(path) == []
    assert reg.get("MPC_XY_CRUISE") == 4.0 and reg.get("COM_DL_LOSS_T") == 20
    assert "MPC_XY_P" not in reg.changed_since_default()  # 0.95 at float32 precision


def test_load_warns_about_bad_lines_and_applies_the_rest(reg: ParamRegistry, tmp_path: Path) -> None:
    path = tmp_path / "mixed.params"
    path.write_text(
        "# a comment\n"
        "1\t1\tMPC_XY_CRUISE\t7.5\t9\n"  # 2: ok
        "1\t1\tFOO_BAR\t1\t9\n"  # 3: unknown name
        "MC_ROLL_P = 5.5\n"  # 4: ok
        "1\t1\tMPC_TKO_SPEED\t99.0\t9\n"  # 5: out of range
        "this is not a parameter line\n"  # 6: unreadable
        "1\t1\tSYS_AUTOSTART\t4001\t9\n"  # 7: type mismatch
        "1\t100\tMC_YAW_P\t2.0\t9\n"  # 8: another component
        "MC_PITCH_P 6.0   # trailing comment\n"  # 9: ok
        "MC_YAW_P = abc\n"  # 10: not a number
        "MC_YAW_P = nan\n"  # 11: NaN
        "\n"
        "1\t1\tCOM_DL_LOSS_T\t30\t6\n"  # 13: ok
    )
    warnings = reg.load(path)

    assert reg.get("MPC_XY_CRUISE") == 7.5
    assert reg.get("MC_ROLL_P") == 5.5 and reg.get("MC_PITCH_P") == 6.0
    assert reg.get("COM_DL_LOSS_T") == 30
    assert reg.get("MPC_TKO_SPEED") == 1.5 and reg.get("MC_YAW_P") == 2.8 and reg.get("SYS_AUTOSTART") == 4001
    assert [w.split(": ", 1)[0] for w in warnings] == [f"{path}:{n}" for n in (3, 5, 6, 7, 8, 10, 11)]
    assert all("\n" not in w for w in warnings)
    assert "FOO_BAR: no such parameter" in warnings[0]
    assert "MPC_TKO_SPEED: 99.0 is above the maximum 5.0 m/s" in warnings[1]
    assert "MC_YAW_P: NaN is not a valid value" in warnings[6]


def test_save_to_a_read_only_directory_raises_and_keeps_the_old_file(
    reg: ParamRegistry, tmp_path: Path
) -> None:
    if os.geteuid() == 0:
        pytest.skip(
            "root ignores directory permissions; test_crash_during_save_keeps_the_old_file covers this"
        )
    path = tmp_path / "vfc.params"
    reg.save(path)
    old = path.read_bytes()
    reg.set("SYS_AUTOSTART", 4002)
    tmp_path.chmod(0o555)
    try:
        with pytest.raises(PermissionError):
            reg.save(path)
    finally:
        tmp_path.chmod(0o755)
    assert path.read_bytes() == old


@pytest.mark.parametrize("failing", ["replace", "fsync"])
def test_crash_during_save_keeps_the_old_file(
    reg: ParamRegistry, tmp_path: Path, monkeypatch: pytest.MonkeyPatch, failing: str
) -> None:
    path = tmp_path / "vfc.params"
    reg.save(path)
    old = path.read_bytes()
    reg.set("SYS_AUTOSTART", 4002)

    def crash(*args: object) -> None:
        raise OSError("simulated crash")

    monkeypatch.setattr(os, failing, crash)
    with pytest.raises(OSError, match="simulated crash"):
        reg.save(path)
    monkeypatch.undo()
    assert path.read_bytes() == old
    assert sorted(p.name for p in tmp_path.iterdir()) == ["vfc.params"]  # no temp file left behind


# --- indices ------------------------------------------------------------------------------


def test_indices_are_table_order_and_identical_across_registries() -> None:
    a, b = ParamRegistry(), ParamRegistry()
    assert len(a) == len(b) == len(PARAMS)
    for i, d in enumerate(PARAMS):
        assert a.name_at(i) == b.name_at(i) == d.name
        assert a.index(d.name) == i
    assert [name for name, _ in a] == [d.name for d in PARAMS]


def test_indices_do_not_move_after_sets_loads_and_resets(reg: ParamRegistry, tmp_path: Path) -> None:
    before = [reg.name_at(i) for i in range(len(reg))]
    reg.set("MC_ROLL_P", 5.0)
    reg.set("SYS_AUTOSTART", 4002)
    path = tmp_path / "p.params"
    reg.save(path)
    reg.load(path)
    reg.reset("MC_ROLL_P")
    reg.reset()
    assert [reg.name_at(i) for i in range(len(reg))] == before


def test_name_at_out_of_range_raises(reg: ParamRegistry) -> None:
    with pytest.raises(ParamError, match="no such parameter"):
        reg.name_at(len(reg))
    with pytest.raises(ParamError):
        reg.name_at(-1)


# --- listeners, reset, snapshot -----------------------------------------------------------


def test_subscribers_hear_each_successful_set_once_and_no_refused_set(reg: ParamRegistry) -> None:
    heard: list[tuple[str, float]] = []
    reg.subscribe(lambda name, value: heard.append((name, value)))
    reg.set("MC_ROLL_P", 5.0)
    reg.set("SYS_AUTOSTART", 4002.0)
    reg.set("MC_ROLL_P", 5.0)  # same value again is still a successful set
    for name, value in (("MC_ROLL_P", 99.0), ("MC_ROLL_P", math.nan), ("FOO_BAR", 1.0)):
        with pytest.raises(ParamError):
            reg.set(name, value)
    assert heard == [("MC_ROLL_P", 5.0), ("SYS_AUTOSTART", 4002), ("MC_ROLL_P", 5.0)]
    assert type(heard[1][1]) is int


def test_unsubscribed_listener_hears_nothing(reg: ParamRegistry) -> None:
    heard: list[str] = []
    unsubscribe = reg.subscribe(lambda name, value: heard.append(name))
    reg.set("MC_ROLL_P", 5.0)
    unsubscribe()
    reg.set("MC_ROLL_P", 6.0)
    assert heard == ["MC_ROLL_P"]


def test_reset_restores_defaults_and_notifies_only_changes(reg: ParamRegistry) -> None:
    reg.set("MC_ROLL_P", 5.0)
    reg.set("NAV_DLL_ACT", 2)
    heard: list[tuple[str, float]] = []
    reg.subscribe(lambda name, value: heard.append((name, value)))
    reg.reset("MC_ROLL_P")
    assert reg.get("MC_ROLL_P") == 4.0 and reg.get("NAV_DLL_ACT") == 2
    reg.reset()
    assert reg.snapshot() == reg.defaults()
    assert heard == [("MC_ROLL_P", 4.0), ("NAV_DLL_ACT", 0)]
    with pytest.raises(ParamError, match="FOO_BAR: no such parameter"):
        reg.reset("FOO_BAR")


def test_changed_since_default(reg: ParamRegistry) -> None:
    assert reg.changed_since_default() == {}
    reg.set("MPC_XY_P", f32(0.95))  # the default as a GCS echoes it back
    reg.set("MC_YAW_P", 3.0)
    reg.set("COM_DL_LOSS_T", 20)
    assert reg.changed_since_default() == {"MC_YAW_P": 3.0, "COM_DL_LOSS_T": 20}


def test_snapshot_is_a_copy(reg: ParamRegistry) -> None:
    snap = reg.snapshot()
    snap["MC_ROLL_P"] = 99.0
    assert reg.get("MC_ROLL_P") == 4.0
    assert list(snap) == [d.name for d in PARAMS]
