"""Property tests: any finite motor command keeps the state finite and the quaternion unit."""

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from sim import Environment, Plant, load_vehicle
from sim.layout import N_INTEGRATED, S_LOAD_R, S_POS, S_QUAT

F450 = Plant(load_vehicle("f450"))
SLUNG = Plant(load_vehicle("slung").with_load(0.8), Environment(ground=True))

command = st.lists(st.floats(min_value=-1e4, max_value=1e4, allow_nan=False), min_size=4, max_size=4)


@settings(max_examples=60, deadline=None)
@given(st.lists(command, min_size=10, max_size=10), st.sampled_from([F450, SLUNG]),
       st.floats(min_value=-3.0, max_value=0.0))
def test_any_motor_commands_keep_state_finite_for_1s(commands, plant, z0):
    x = plant.initial_state(position=(0.0, 0.0, z0), load_angles_rad=(0.3, -2.0))
    for cmd in commands:  # a new command every 0.1 s for 1 s
        x = plant.run(x, np.array(cmd), 1e-3, 100)
        assert np.all(np.isfinite(x[:N_INTEGRATED]))
        assert abs(np.linalg.norm(x[S_QUAT:S_QUAT + 4]) - 1.0) < 1e-12
        assert x[S_POS + 2] <= 0.0  # never below the ground
        if plant.vehicle.load is not None:
            # a cable (issue 12): never longer than its length, slack allowed; the load never underground
            assert np.linalg.norm(x[S_LOAD_R:S_LOAD_R + 3]) <= plant.vehicle.load.cable_length + 1e-9
            assert x[S_POS + 2] + x[S_LOAD_R + 2] <= 1e-12
