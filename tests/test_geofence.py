"""The uploaded geofence is enforced: leaving an inclusion circle triggers GF_ACTION."""

import math

import pytest

from ground import missionfile as mf
from ground.station import Station, VehicleRefused
from vehicle_proc import VehicleProcess, wait_until

HOME = (47.397742, 8.545594, 488.0)


def test_leaving_the_fence_circle_holds_the_vehicle_and_says_why():
    with VehicleProcess(instance=24, speed=5.0) as vp:
        st = Station(vp.url)
        v = st.wait_vehicle(15.0)
        fence = [mf.MissionItem(0, 0, mf.CMD_FENCE_CIRCLE_INCLUSION, 0, 0, 6.0, 0, 0, 0, HOME[0], HOME[1], 0.0, 1)]
        st.mission_upload(fence, mission_type=1)
        assert len(st.mission_download(mission_type=1)) == 1
        st.takeoff(2.0)
        assert wait_until(lambda: st.pump(0.05) is not None and v.mode == "Hold" and v.last("LOCAL_POSITION_NED")
                          and -v.last("LOCAL_POSITION_NED").z > 1.9, 20.0)
        st.param_set("MPC_XY_CRUISE", 1.0)  # braking from 1 m/s takes about 0.6 m
        lat, lon, _ = mf.local_to_global(HOME, 15.0, 0.0, 0.0)
        st.goto(lat, lon, 2.0)  # 15 m north: through the 6 m fence
        assert wait_until(lambda: st.pump(0.05) is not None and any("Geofence" in t for _, _, t in v.statustext),
                          20.0)
        # it brakes and holds at the edge: read every position report until it is stopped (a loaded machine
        # may hand the station its telemetry late), never farther than 1 m past the fence
        farthest = [0.0]

        def stopped() -> bool:
            st.pump(0.05)
            pos = v.last("LOCAL_POSITION_NED")
            farthest[0] = max(farthest[0], math.hypot(pos.x, pos.y))
            return math.hypot(pos.vx, pos.vy) < 0.05 and v.mode == "Hold"

        assert wait_until(stopped, 20.0), (v.mode, v.last("LOCAL_POSITION_NED"))
        pos = v.last("LOCAL_POSITION_NED")
        assert 6.0 < math.hypot(pos.x, pos.y) < 7.0 and farthest[0] < 7.0, farthest  # stopped at the edge
        st.close()


def test_a_fence_polygon_with_too_few_vertices_is_refused():
    with VehicleProcess(instance=25, speed=2.0) as vp:
        st = Station(vp.url)
        st.wait_vehicle(15.0)
        bad = [mf.MissionItem(i, 0, mf.CMD_FENCE_POLYGON_INCLUSION, 0, 0, 2.0, 0, 0, 0, HOME[0] + 1e-4 * i, HOME[1],
                              0.0, 1) for i in range(2)]
        with pytest.raises(VehicleRefused, match="MAV_MISSION_"):
            st.mission_upload(bad, mission_type=1)
        st.close()
