"""Property: whatever the commands and (valid) parameters, the world's output is finite."""
import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from sim_drivers.scenario import ANOMALY_KINDS, Scenario
from sim_drivers.world import World

finite = st.floats(-1e3, 1e3, allow_nan=False, allow_infinity=False)
command = st.tuples(st.booleans(), st.lists(finite, min_size=6, max_size=6))
params = st.fixed_dictionaries({
    "friction": st.floats(0.0, 1.0),
    "contact_stiffness": st.floats(1e3, 5e5),
    "seat_stiffness": st.floats(1e3, 1e5),
    "arm_stiffness": st.floats(1e3, 5e4),
    "arm_mass": st.floats(0.5, 10.0),
    "tool_mass": st.floats(0.05, 3.0),
    "youngs_modulus": st.floats(1e8, 1e10),
    "grip_force": st.floats(1.0, 500.0),
})


@settings(max_examples=40, deadline=None)
@given(params=params, kind=st.sampled_from((None,) + ANOMALY_KINDS), seed=st.integers(0, 2 ** 31),
       commands=st.lists(command, min_size=1, max_size=8))
def test_output_never_contains_nan(params, kind, seed, commands):
    world = World(Scenario(anomaly=kind, overrides=params), seed=seed, rate_hz=200)
    base = world.pose
    for is_pose, values in commands:
        v = np.asarray(values) * 1e-3
        if is_pose:
            world.command_pose(base + v)     # around the start pose, often through the female part
        else:
            world.command_twist(v * 1e3)     # often far beyond the velocity limits
        for _ in range(25):
            t, wrench, status = world.step()
            assert np.isfinite(t) and np.all(np.isfinite(wrench))
            assert np.all(np.isfinite(world.pose)) and np.all(np.isfinite(world.twist))
            # and stays physical: the TCP never strays far from the (clipped) servo reference
            lo, hi = np.array(world.params.workspace_lo[:3]), np.array(world.params.workspace_hi[:3])
            assert np.all(world.pose[:3] > lo - 0.05) and np.all(world.pose[:3] < hi + 0.05)
            assert np.all(np.abs(wrench) <= world.sensor.full_scales * 2 + 1e-9)
