"""The simulated world: nominal signature, determinism, lockstep time, limits, bad input, and the
contact where the lead-in meets the slot's edge."""
import math

import numpy as np
import pytest

from introspection.commands.sim_trials import run_sim_trial
from introspection.datasets import load_trials
from sim_drivers import physics as ph
from sim_drivers.geometry import START_POSE
from sim_drivers.params import WorldParams
from sim_drivers.scenario import Scenario
from sim_drivers.scripted import run_scripted_trial
from sim_drivers.world import World


@pytest.fixture(scope="module")
def nominal():
    return run_scripted_trial(Scenario(), seed=0, rate_hz=200)


def _segment(trial, name):
    s = next(s for s in trial["skills"] if s["name"] == name)
    return trial["wrench"][s["start"]:s["end"]]


def test_nominal_trial_has_the_real_signature(nominal):
    assert nominal["outcome"] == "success"
    skills = nominal["skills"]
    assert [s["name"] for s in skills] == ["approach", "align", "insert", "mate"]
    assert skills[0]["start"] == 0 and skills[-1]["end"] == len(nominal["t"])
    assert all(a["end"] == b["start"] for a, b in zip(skills, skills[1:]))
    approach = _segment(nominal, "approach")
    assert np.max(np.abs(approach[:-10, :3])) < 0.5           # free motion reads ~0 after the tare
    align = _segment(nominal, "align")
    assert np.median(align[:, 2]) > 5.0                       # held in contact
    assert np.max(np.abs(align[:, 0])) > 2.0                  # lateral force while aligning
    insert = _segment(nominal, "insert")
    k = int(np.argmax(insert[:, 2]))
    assert 25.0 < insert[k, 2] < 60.0                         # snap peak, HIRO 2012: 25 to 44 N
    mate = _segment(nominal, "mate")
    after = np.concatenate([insert[k:, 2], mate[:40, 2]])
    assert np.min(after) < 0.6 * insert[k, 2]                 # the release drop
    ringing = np.diff(np.sign(np.diff(mate[:60, 2])))
    assert np.count_nonzero(ringing) >= 4                     # oscillation after the snap
    assert 20.0 <= np.median(mate[len(mate) // 2:, 2]) <= 45.0   # mating plateau


def test_same_seed_same_trial_bit_for_bit(nominal):
    again = run_scripted_trial(Scenario(), seed=0, rate_hz=200)
    for key in ("t", "wrench", "pose"):
        assert np.array_equal(again[key], nominal[key])
    assert again["skills"] == nominal["skills"]
    other = run_scripted_trial(Scenario(), seed=1, rate_hz=200)
    assert not np.array_equal(other["wrench"][:len(nominal["wrench"])], nominal["wrench"][:len(other["wrench"])])


def test_step_advances_one_period_and_pose_does_not():
    w = World(seed=2, rate_hz=250)
    p0 = w.pose
    assert w.t == 0.0 and np.array_equal(w.pose, p0)
    t1, _, _ = w.step()
    t2, wrench, status = w.step()
    assert math.isclose(t1, 0.004) and math.isclose(t2, 0.008)
    assert wrench.shape == (6,) and status == 0


def test_weight_shows_when_the_tool_rotates():
    w = World(Scenario(vary=False), seed=0, rate_hz=200)
    for _ in range(20):
        w.step()
    w.tare()
    target = START_POSE.copy()
    target[4] = 0.0
    w.command_pose(target)
    for _ in range(200):
        _, wrench, _ = w.step()
    mass = w.params.tool_mass + w.params.part_mass
    # tared at pitch 22.5 deg; at pitch 0 the weight has left the sensor x axis
    assert wrench[0] == pytest.approx(-mass * 9.81 * math.sin(START_POSE[4]), abs=0.3)


def test_commands_beyond_limits_are_clipped_and_counted():
    w = World(seed=0)
    w.command_pose([5.0, 0.0, 0.3, 0.0, 0.0, 0.0])
    w.command_twist([0.0, 0.0, -10.0, 0.0, 0.0, 0.0])
    w.command_twist([0.0, 0.0, -0.01, 0.0, 0.0, 0.0])
    assert w.clipped_commands == 2
    for _ in range(50):
        w.step()
    assert w.twist[2] >= -w.params.max_lin_vel - 1e-12


@pytest.mark.parametrize("bad", [[np.nan, 0, 0, 0, 0, 0], [0, 0, np.inf, 0, 0, 0], [0, 0, 0]])
def test_bad_commands_raise(bad):
    w = World(seed=0)
    with pytest.raises(ValueError, match="command"):
        w.command_pose(bad)
    with pytest.raises(ValueError, match="command"):
        w.command_twist(bad)


def test_bad_parameters_raise():
    with pytest.raises(ValueError, match="anomaly: unknown kind 'tipped'"):
        Scenario(anomaly="tipped")
    with pytest.raises(ValueError, match="contact_stiffness must be > 0"):
        Scenario(overrides={"contact_stiffness": -1.0})
    with pytest.raises(ValueError, match="arm_mass must be > 0"):
        Scenario(overrides={"arm_mass": -2.0})
    with pytest.raises(ValueError, match="tool_mass must be > 0"):
        World(Scenario(overrides={"tool_mass": 0.0}))
    with pytest.raises(ValueError, match="no field"):
        Scenario(overrides={"stiffness": 1.0})
    with pytest.raises(ValueError, match="rate_hz 300"):
        World(rate_hz=300)
    with pytest.raises(ValueError, match="onset_s"):
        Scenario(anomaly="collision", onset_s=float("nan"))
    with pytest.raises(ValueError, match="onset_s does not apply to 'missing_part'"):
        Scenario(anomaly="missing_part", onset_s=2.0)


def test_snap_force_follows_beam_theory():
    p = WorldParams()
    inertia = p.beam_width * p.beam_thickness ** 3 / 12
    assert p.deflection_force == pytest.approx(3 * p.youngs_modulus * inertia * p.undercut / p.beam_length ** 3)
    ta = math.tan(p.lead_angle)
    assert p.mating_force == pytest.approx(p.deflection_force * (p.friction + ta) / (1 - p.friction * ta))


def test_saturation_is_flagged_and_clipped_to_the_full_scale():
    impact = Scenario(anomaly="collision", onset_s=0.1,
                      overrides={"collision_force": 600.0, "collision_dir": (1.0, 0.0, 0.0)})
    w = World(impact, seed=0, rate_hz=200)
    statuses, fx = [], []
    for _ in range(100):
        _, wrench, status = w.step()
        statuses.append(status)
        fx.append(wrench[0])
    fs = w.sensor.full_scales[0]
    assert any(statuses) and w.sensor.saturated == sum(1 for s in statuses if s)
    assert np.max(fx) == pytest.approx(fs)                         # clipped at the full scale (no tare)
    assert statuses[-1] == 0                                       # the impact is over


def test_finer_physics_steps_give_the_same_trial_shape():
    # the structure's white shake is drawn per physics step (another realisation at 4 kHz): off
    quiet = {"mode_excitation": 0.0}
    nominal = run_scripted_trial(Scenario(overrides=quiet), seed=0, rate_hz=200)
    fine = run_scripted_trial(Scenario(overrides={**quiet, "physics_hz": 4000.0}), seed=0, rate_hz=200)
    assert fine["outcome"] == "success"
    for a, b in zip(fine["skills"], nominal["skills"]):
        # within 100 ms: the release is a force drop that may land on another cycle of the ringing
        assert abs(a["start"] - b["start"]) <= 20
    peak_fine, peak = np.max(fine["wrench"][:, 2]), np.max(nominal["wrench"][:, 2])
    assert abs(peak_fine - peak) < 0.15 * peak


def test_a_hook_below_the_rim_meets_a_continuous_surface_at_the_capture_radius():
    # the valley where the lead-in funnel meets the slot's edge: force and its direction turn
    # smoothly across r = capture (chosen face by face, they jumped by several newtons)
    p = WorldParams().as_array()
    cap, height = WorldParams().capture, -5e-5      # 0.05 mm below the rim
    forces = []
    for r in cap + np.arange(-20e-6, 60e-6, 1e-6):
        f = np.zeros(3)
        ph._surface_force(p, r, 0.0, r, height, np.zeros(3), f)
        forces.append(f.copy())
    forces = np.array(forces)
    assert forces[0] == pytest.approx([0.0, 0.0, WorldParams().contact_stiffness * -height])
    assert forces[-1][0] < 0 and forces[-1][0] == pytest.approx(-forces[-1][2])   # the funnel's 45 deg
    assert np.abs(np.diff(forces, axis=0)).max() < 0.5                               # N per micrometre


def test_a_world_at_the_tolerance_edge_aligns_without_contact_chatter(tmp_path):
    # world seed 1760043 (female part 0.42 mm off, plus the arm's own error): its front hooks rest
    # at the capture radius, below the rim, while the align turns. Its sensed lateral force must
    # move as the contact does, not jump at the physics rate (the 99th percentile of |second
    # difference| of Fy was 6.8 N, 0.15 N on a world whose hooks stay inside the slot)
    result, _ = run_sim_trial(None, 1760043, 200.0, detect=False, out=tmp_path / "edge")
    trial = load_trials(tmp_path / "edge")[0]
    assert result.outcome == "success"
    fy = trial.wrench[trial.segments("align")[0].slice, 1]
    assert np.abs(fy).max() > 5.0     # the hooks do press on the lead-in: the case is still met
    assert np.percentile(np.abs(np.diff(fy, 2)), 99) < 1.5
