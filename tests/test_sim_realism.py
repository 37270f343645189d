"""The realistic world: trial statistics, the structure's ringing, contact on all axes, the
tolerance model, HIRO's second 2012 protocol, and the statistics beside the HIRO 2012 trials."""
import json
import math
import warnings
from pathlib import Path

import numpy as np
import pytest

from fsm.snap import SnapAssembly
from introspection.cli import main
from introspection.commands.sim_trials import run_sim_trial
from introspection.datasets import load_trials
from sim_drivers.params import WorldParams
from sim_drivers.realism import STATISTICS, WALL_CONTACT_N, skill_bounds, trial_statistics
from sim_drivers.scenario import Scenario
from sim_drivers.scripted import run_scripted_trial
from sim_drivers.tolerances import Tolerances
from sim_drivers.world import World

HIRO = Path(__file__).resolve().parents[1].parent / "shared" / "data" / "hiro"
RATE = 200.0


def _recorded(tmp_path, seed, protocol=1, name="t", task_options=None):
    result, truth = run_sim_trial(None, seed, RATE, out=tmp_path / name, protocol=protocol,
                                  task_options=task_options)
    return result, truth, load_trials(tmp_path / name)[0]


def test_trial_statistics_of_known_signals():
    rng = np.random.default_rng(0)
    w = np.zeros((1050, 6))
    w[:500, :3] = rng.normal(0.0, 0.05, size=(500, 3))         # approach: free-motion noise
    w[600:650, 2] = np.linspace(0.0, 30.0, 50)                  # insert, peak 30 N
    w[600:650, 0] = np.tile([-3.0, 3.0], 25)                    # and a lateral spread of 5 N
    w[600:650, 1] = np.tile([4.0, -4.0], 25)
    ring = 2 * np.pi * 2.0 * np.arange(400) / RATE              # mate: 2 Hz, 3 periods past 0.5 s
    w[650:, 2] = 20.0 + 2.0 * np.sin(ring)
    w[650:, 0] = 1.0 * np.sin(ring)
    w[650:, 4] = 0.1 * np.sin(ring)
    w[650:, 3] = 0.05 * np.cos(ring)
    skills = {"approach": (0, 500), "align": (500, 600), "insert": (600, 650), "mate": (650, 1050)}
    s = trial_statistics(w, RATE, skills)
    window = w[650 + 100:]
    assert s["free_noise"] == pytest.approx(np.mean(w[:300, :3].std(axis=0)))
    assert s["free_noise"] == pytest.approx(0.05, rel=0.15)
    assert s["mate_spread"] == pytest.approx(window[:, 2].std())
    assert s["lateral_axial"] == pytest.approx(0.5)
    assert s["mate_level"] == pytest.approx(20.0)
    assert s["torque_ratio"] == pytest.approx(0.5)
    assert s["insert_peak"] == pytest.approx(30.0)
    assert s["insert_lateral"] == pytest.approx(5.0)
    with pytest.raises(ValueError, match="'mate'"):
        trial_statistics(w, RATE, {k: v for k, v in skills.items() if k != "mate"})
    with pytest.raises(ValueError, match="mate too short"):
        trial_statistics(w, RATE, {**skills, "mate": (650, 700)})


def _insert_lateral(tmp_path, seed, compliance):
    result, _, trial = _recorded(tmp_path, seed, name=f"{seed}-{compliance}",
                                 task_options={"insert_compliance": compliance})
    assert result.outcome == "success"
    insert = trial.segments("insert")[-1]
    return (trial_statistics(trial.wrench, RATE, skill_bounds(trial.skills))["insert_lateral"],
            float(np.abs(trial.wrench[insert.slice, 1]).max()))


def test_a_hook_pressed_on_its_slot_wall_shows_as_lateral_force_unless_the_insert_complies(tmp_path):
    # world seed 10012 (the demo's seed 0 test trial 12): the female part's offset and the part's
    # own lateral error add up past the capture; 10011, drawn from the same tolerances, stays inside
    complying = {seed: _insert_lateral(tmp_path, seed, True) for seed in (10011, 10012)}
    stiff = {seed: _insert_lateral(tmp_path, seed, False) for seed in (10011, 10012)}
    assert stiff[10012][0] > WALL_CONTACT_N > 2 * stiff[10011][0]
    # the engaged beams push along x only: a lateral force along y is the slot wall's
    assert stiff[10012][1] > 1.0 > stiff[10011][1]
    # an insert force-controlled to zero across the push gives way to the wall
    assert complying[10012][0] < min(WALL_CONTACT_N, 0.3 * stiff[10012][0])
    assert complying[10011][0] < WALL_CONTACT_N


def test_the_structure_rings_at_one_to_three_hz_after_the_snap():
    trial = run_scripted_trial(Scenario(), seed=3, rate_hz=RATE)   # a 10 s mate
    mate = next(s for s in trial["skills"] if s["name"] == "mate")
    fz = trial["wrench"][mate["start"] + 100:mate["end"], 2]
    spectrum = np.abs(np.fft.rfft(fz - fz.mean()))
    freq = np.fft.rfftfreq(len(fz), 1.0 / RATE)
    band = freq > 0.3
    peak = freq[band][np.argmax(spectrum[band])]
    assert 1.0 <= peak <= 3.0
    assert fz.std() > 0.5                                           # it rings, not a few mN
    # a stiff, quiet structure does not
    stiff = run_scripted_trial(Scenario(overrides={"mode_freq": 30.0, "mode_excitation": 0.0}),
                               seed=3, rate_hz=RATE)
    mate = next(s for s in stiff["skills"] if s["name"] == "mate")
    assert stiff["wrench"][mate["start"] + 100:mate["end"], 2].std() < 0.2


def test_the_mate_carries_force_and_moment_on_every_axis(tmp_path):
    _, _, trial = _recorded(tmp_path, seed=2)
    mate = trial.segments("mate")[0]
    sd = trial.wrench[mate.start + 100:mate.end].std(axis=0)
    assert sd[2] > 0.5
    assert math.hypot(sd[0], sd[1]) > 0.1 * sd[2]
    assert sd[3] > 1e-3 and sd[4] > 1e-3
    # about the insertion axis only the part's asymmetry (its snaps' spread) twists it, little
    # as in the HIRO mates
    assert sd[5] > 1e-4


def test_tolerances_draw_within_their_ranges_deterministically():
    tol, base = Tolerances(), WorldParams()
    draws = [tol.draw(np.random.default_rng(s), base) for s in range(40)]
    assert tol.draw(np.random.default_rng(7), base) == draws[7]
    assert draws[0] != draws[1]
    for d in draws:
        assert tol.friction[0] <= d["friction"] <= tol.friction[1]
        assert abs(d["youngs_modulus"] / base.youngs_modulus - 1) <= tol.youngs_modulus + 1e-12
        assert abs(d["female_x"]) <= tol.female_xy_max and abs(d["female_z"]) <= tol.female_z_max
        assert tol.mode_freq[0] <= d["mode_freq"] <= tol.mode_freq[1]
        tilt = math.degrees(math.acos(d["mode_dir"][2]))
        assert tol.mode_tilt_deg[0] - 1e-9 <= tilt <= tol.mode_tilt_deg[1] + 1e-9
        base.with_(**d)                                      # every draw is a valid world
    spread = np.array([d["mode_freq"] for d in draws])
    assert spread.max() - spread.min() > 0.5 * (tol.mode_freq[1] - tol.mode_freq[0])


def test_vary_false_is_the_centre_world_and_bad_tolerances_are_named():
    rng = np.random.default_rng(3)
    assert Scenario(vary=False).world_params(rng) == WorldParams()
    w = World(Scenario(vary=False), seed=3)
    assert np.all(w.sensor.sens[:6] == 0.0)                  # no sensor bias
    varied = World(Scenario(), seed=3)
    assert np.any(varied.sensor.sens[:6] != 0.0) and varied.params != WorldParams()
    with pytest.raises(ValueError, match="Tolerances.friction"):
        Tolerances(friction=(0.4, 0.2))
    with pytest.raises(ValueError, match="Tolerances.undercut"):
        Tolerances(undercut=0.7)
    with pytest.raises(ValueError, match="Scenario.tolerances"):
        Scenario(tolerances={"friction": (0.2, 0.3)})


def test_executor_trial_is_bit_identical_per_seed(tmp_path):
    run_sim_trial(None, 4, RATE, out=tmp_path / "a")
    run_sim_trial(None, 4, RATE, out=tmp_path / "b")
    run_sim_trial(None, 5, RATE, out=tmp_path / "c")
    a, b, c = ((tmp_path / x / "signals.csv").read_bytes() for x in "abc")
    assert a == b and a != c


def test_protocol_two_is_hiros_second_2012_protocol(tmp_path):
    result, truth, trial = _recorded(tmp_path, seed=1, protocol=2)
    assert result.outcome == "success" and truth["assembled"] and result.anomalies == 0
    assert trial.skill_names == ["approach", "align", "insert", "mate"]
    lengths = {s.name: len(s) / RATE for s in trial.skills}
    assert len(trial.segments("align")[0]) == 1                  # a one-sample align
    assert 4.5 < lengths["approach"] < 6.0 and 5.0 < lengths["insert"] < 8.5   # HIRO: 5.2, 6.6 s
    assert trial.pose[0, 4] == pytest.approx(math.radians(16.75), abs=1e-3)
    insert = trial.segments("insert")[0]
    assert abs(trial.pose[insert.end, 4]) < math.radians(1.0)  # upright by the snap
    mate = trial.segments("mate")[0]
    assert np.median(trial.wrench[mate.slice, 2]) == pytest.approx(20.0, abs=3.0)
    with pytest.raises(ValueError, match="protocol"):
        Scenario(protocol=3)
    with pytest.raises(ValueError, match="protocol"):
        SnapAssembly(protocol=3)


@pytest.mark.skipif(not (HIRO / "success_2012").is_dir(),
                    reason=f"HIRO recordings not found at {HIRO}")
def test_simulated_statistics_lie_near_the_hiro_2012_trials(tmp_path):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        real = [trial_statistics(t.wrench, t.rate_hz, skill_bounds(t.skills))
                for t in load_trials(HIRO / "success_2012")]
    sim = []
    for protocol in (1, 2):
        for seed in range(4):
            _, _, trial = _recorded(tmp_path, seed, protocol, name=f"{protocol}-{seed}")
            sim.append(trial_statistics(trial.wrench, RATE, skill_bounds(trial.skills)))
    for key in STATISTICS:
        lo, hi = min(r[key] for r in real), max(r[key] for r in real)
        med = float(np.median([s[key] for s in sim]))
        assert 0.67 * lo <= med <= 1.5 * hi, (key, med, lo, hi)


def test_simulate_records_protocol_two(tmp_path):
    out = tmp_path / "sim"
    assert main(["simulate", "--trials", "1", "--protocol", "2", "--seed", "3", "--out", str(out),
                 "--quiet"]) == 0
    summary = json.loads((out / "summary.json").read_text())
    assert summary["protocol"] == 2 and summary["trials"][0]["outcome"] == "success"
    trial = load_trials(out)[0]
    assert len(trial.segments("align")[0]) == 1
    assert trial.meta["task_params"]["protocol"] == 2
    with pytest.raises(SystemExit) as exc:
        main(["simulate", "--trials", "1", "--protocol", "3", "--out", str(tmp_path / "x")])
    assert exc.value.code == 2
