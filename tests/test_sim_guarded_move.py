"""The documented geometry holds when driven through the driver interfaces: a guarded move from
the start pose along the nominal approach direction touches after CONTACT_DISTANCE."""
import numpy as np
import pytest

from sim_drivers.backends import open_sim
from sim_drivers.geometry import CONTACT_DISTANCE, FEMALE_ORIGIN, NOMINAL_APPROACH_DIR, START_POSE
from sim_drivers.scenario import Scenario


@pytest.mark.parametrize("seed", [0, 1])
def test_guarded_approach_touches_at_the_documented_distance(seed):
    sensor, arm, world = open_sim(Scenario(), seed=seed, rate_hz=500)
    sensor.start()
    for _ in range(50):
        sensor.read()
    sensor.zero()
    arm.command_twist(np.concatenate([0.01 * NOMINAL_APPROACH_DIR, np.zeros(3)]))
    for _ in range(4000):
        if sensor.read().force[2] > 3.0:  # +Fz: the environment pushes back on the tool
            break
    else:
        pytest.fail("no contact within 8 s")
    arm.stop()
    travelled = START_POSE[2] - arm.state().pose[2]
    assert travelled == pytest.approx(CONTACT_DISTANCE, abs=1.5e-3)
    assert arm.state().pose[2] == pytest.approx(FEMALE_ORIGIN[2], abs=1.5e-3)
    assert world.first_contact_s is not None


def test_missing_part_finds_no_contact_through_the_interfaces():
    sensor, arm, world = open_sim(Scenario(anomaly="missing_part"), seed=0, rate_hz=500)
    sensor.start()
    sensor.zero()
    arm.command_twist([0.0, 0.0, -0.02, 0.0, 0.0, 0.0])
    peak = max(abs(sensor.read().force[2]) for _ in range(2000))   # 4 s: 80 mm down
    assert peak < 1.0
    assert world.onset_s is not None and world.first_contact_s is None
