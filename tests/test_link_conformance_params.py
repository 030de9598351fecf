"""Issue 13, acceptance 6: a PARAM_SET whose param_type does not match the parameter is refused.

`vfc run --instance 127 --params FILE`, pymavlink on a real UDP socket. A REAL32-typed write to the INT32
CAL_GYRO0_ID (the float's bits would read as 1235224680) and an INT32-typed write to the REAL32
MPC_XY_CRUISE each get a STATUSTEXT naming the parameter and a PARAM_VALUE echo with the old value, and the
parameter file is not written.
"""

from __future__ import annotations

from test_link_control import get_param, set_param
from test_link_support import Gcs, Vehicle, mav

from vfc.params import decode_param_value, encode_param_value


def test_param_set_with_the_wrong_type_is_refused_echoed_and_not_saved(tmp_path):
    path = tmp_path / "vfc.params"
    gcs = Gcs()
    vehicle = Vehicle(127, gcs.port, speed="1", extra=("--params", str(path)))
    s = vehicle.sysid
    try:
        gcs.wait_vehicle(s)
        set_param(gcs, s, "MPC_XY_CRUISE", 3.25)  # a right one is saved
        saved = path.read_bytes()
        stat = path.stat()
        gyro = get_param(gcs, s, "CAL_GYRO0_ID", "INT32")

        cases = [
            ("CAL_GYRO0_ID", 1310989.0, mav.MAV_PARAM_TYPE_REAL32, "INT32", gyro),
            ("MPC_XY_CRUISE", encode_param_value(7, "INT32"), mav.MAV_PARAM_TYPE_INT32, "REAL32", 3.25),
        ]
        for name, wire, wrong_type, kind, old in cases:
            since = gcs.mark()
            gcs.send(mav.MAVLink_param_set_message(s, 1, name.encode(), wire, wrong_type))
            echo = gcs.wait("PARAM_VALUE", lambda m: m.param_id == name, 2.0, since, s)
            assert decode_param_value(echo.param_value, kind) == old, (name, echo)
            assert echo.param_type != wrong_type
            text = gcs.wait("STATUSTEXT", lambda m: name in m.text, 2.0, since, s)
            assert "type" in text.text and text.severity <= mav.MAV_SEVERITY_WARNING, text.text
            assert get_param(gcs, s, name, kind) == old
        gcs.pump(0.3)
        assert path.read_bytes() == saved and path.stat().st_mtime_ns == stat.st_mtime_ns
    finally:
        vehicle.stop()
        gcs.close()
    assert vehicle.proc.returncode == 0 and "Traceback" not in vehicle.stderr
