"""Each anomaly kind differs measurably from nominal at its onset; recoverable kinds can be
recovered, unrecoverable ones cannot."""
import numpy as np
import pytest

from sim_drivers.geometry import sensor_to_base
from sim_drivers.scenario import ANOMALY_KINDS, Scenario
from sim_drivers.scripted import run_scripted_trial

SEED = 5


@pytest.fixture(scope="module")
def nominal():
    return run_scripted_trial(Scenario(), seed=SEED)


def _window(trial, t0, seconds):
    m = (trial["t"] >= t0) & (trial["t"] < t0 + seconds)
    return trial["wrench"][m]


def _lateral_ratio(trial, t0, seconds=1.0):
    """Median horizontal / vertical contact force in base axes while in contact."""
    m = (trial["t"] >= t0) & (trial["t"] < t0 + seconds)
    fb = np.array([sensor_to_base(w, p)[:3] for w, p in zip(trial["wrench"][m], trial["pose"][m])])
    c = fb[:, 2] > 2.0
    return float(np.median(np.hypot(fb[c, 0], fb[c, 1]) / fb[c, 2]))


def _peak(trial, name, col):
    s = next(s for s in trial["skills"] if s["name"] == name)
    return np.max(np.abs(trial["wrench"][s["start"]:s["end"], col]))


@pytest.mark.parametrize("kind", ANOMALY_KINDS)
def test_anomaly_differs_from_nominal_at_onset(kind, nominal):
    trial = run_scripted_trial(Scenario(anomaly=kind), seed=SEED)
    onset = trial["anomaly"]["onset_s"]
    assert onset is not None and trial["t"][0] <= onset <= trial["t"][-1]
    a, n = _window(trial, onset, 1.0), _window(nominal, onset, 1.0)
    if kind == "misaligned":   # contact on the lead-in: lateral force and torque far above nominal
        # compare from each trial's first contact (the misaligned one touches higher, earlier)
        n = _window(nominal, nominal["meta"]["ground_truth"]["first_contact_s"], 1.0)
        assert _lateral_ratio(trial, onset) > 2 * _lateral_ratio(
            nominal, nominal["meta"]["ground_truth"]["first_contact_s"]) + 0.2
        torque = lambda w: np.max(np.abs(w[:, 3]) + np.abs(w[:, 4]))  # noqa: E731
        assert torque(a) > 2 * torque(n)
    elif kind == "wedged":     # no release, the force keeps rising past the nominal snap peak
        assert _peak(trial, "insert", 2) > 1.5 * _peak(nominal, "insert", 2)
        assert trial["meta"]["insert"] != "released"
    elif kind == "missing_part":   # no contact where nominal touches
        assert np.max(np.abs(a[:, 2])) < 1.0 and np.max(n[:, 2]) > 3.0
    elif kind == "collision":  # an impact of tens of newtons
        assert np.max(np.abs(a[:, :3] - n[:len(a), :3])) > 15.0
    elif kind == "slip":       # the grip caps the insertion force below the snap peak...
        assert np.max(trial["wrench"][:, 2]) < 0.75 * np.max(nominal["wrench"][:, 2])
        # ... and the part is gone at the end: nothing to press on while mating
        assert np.median(trial["wrench"][-100:, 2]) < 5.0 < 20.0 < np.median(nominal["wrench"][-100:, 2])
    assert trial["outcome"] == ("success" if kind == "collision" else "failure")


@pytest.mark.parametrize("kind", ["misaligned", "wedged", "collision"])
def test_recoverable_kinds_succeed_with_the_reference_recovery(kind):
    for seed in (SEED, SEED + 1):
        trial = run_scripted_trial(Scenario(anomaly=kind), seed=seed, recover=True)
        assert trial["outcome"] == "success", (kind, seed, trial["meta"])
    if kind != "collision":
        assert kind in trial["meta"]["recoveries"]


@pytest.mark.parametrize("kind", ["missing_part", "slip"])
def test_unrecoverable_kinds_fail_even_with_recovery(kind):
    trial = run_scripted_trial(Scenario(anomaly=kind), seed=SEED, recover=True)
    assert trial["outcome"] == "failure"


def test_collision_fires_at_the_requested_onset():
    trial = run_scripted_trial(Scenario(anomaly="collision", onset_s=3.0), seed=SEED)
    assert trial["anomaly"]["onset_s"] == pytest.approx(3.0, abs=2e-3)


def test_a_collision_by_default_strikes_while_the_nominal_task_runs():
    from introspection.commands.sim_trials import run_sim_trial

    task_s = min(run_sim_trial(None, seed, 200.0)[0].duration_s for seed in range(3))  # the FSM's task
    strikes = [Scenario(anomaly="collision").world_params(np.random.default_rng(s)).active_from
               for s in range(50)]
    assert 1.0 <= min(strikes) and max(strikes) < task_s - 0.5 and len(set(strikes)) == 50


def test_recoverable_kinds_are_declared():
    assert Scenario().recoverable and Scenario(anomaly="wedged").recoverable
    assert not Scenario(anomaly="slip").recoverable and not Scenario(anomaly="missing_part").recoverable


def test_anomaly_draws_vary_with_the_seed():
    offsets = {Scenario(anomaly="misaligned").world_params(np.random.default_rng(s)).female_x
               for s in range(5)}
    assert len(offsets) == 5
