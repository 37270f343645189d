"""The VAR models' prior on their dynamics, A ~ MN(0, Sigma, K I): its column precision K is a
training setting (`dynamics_precision`, `--dynamics-precision`), stored with the library."""
import argparse
import json

import numpy as np
import pytest

from introspection import SkillLibrary, TrainingSettings
from introspection.commands.trial_options import add_training_options, settings_from
from introspection.skills import get_config
from introspection.skills.training import fit_scorer

from skill_trials import make_trial


def _smooth_segments(n, seed, frames=120):
    """Slow two-channel oscillations sampled finely, standardised over all segments: consecutive
    frames differ by a few hundredths of their spread, as a 200 Hz wrench does."""
    rng = np.random.default_rng(seed)
    segs = []
    for _ in range(n):
        t = np.arange(frames) * 0.02 + rng.uniform(0, 2 * np.pi)
        y = np.column_stack([np.sin(t), np.cos(1.3 * t)]) * rng.uniform(0.8, 1.2)
        segs.append(y + 0.002 * rng.standard_normal(y.shape))
    return segs


def test_a_weaker_prior_on_the_dynamics_fits_few_smooth_frames_better():
    # the regressors' differences (the velocity direction) carry a few hundredths of the spread per
    # frame: K = 10 pseudo-frames of unit scale outweigh them, and the VAR(2) is shrunk towards
    # predicting zero motion; K = 0.1 leaves them to the data
    train, held_out = _smooth_segments(4, 0), _smooth_segments(3, 1)
    config = get_config("shdp-var2-wrench")
    fit = {}
    for K in (10.0, 0.1):
        settings = TrainingSettings(sweeps=40, truncation=4, scoring_samples=3, dynamics_precision=K)
        fit[K] = np.mean([sum(fit_scorer(config, settings, train, seed)[0].cumulative(y)[-1] for y in held_out)
                          for seed in range(2)])
    frames = sum(len(y) - config.lag for y in held_out)
    assert (fit[0.1] - fit[10.0]) / frames > 1.0   # nats per frame


def test_dynamics_precision_is_checked():
    with pytest.raises(ValueError, match="dynamics_precision must be positive"):
        TrainingSettings(dynamics_precision=0.0)


def test_the_option_reaches_the_settings():
    parser = argparse.ArgumentParser()
    add_training_options(parser)
    assert settings_from(parser.parse_args([])).dynamics_precision == 0.1
    assert settings_from(parser.parse_args(["--dynamics-precision", "0.5"])).dynamics_precision == 0.5


def test_the_library_stores_it_and_one_saved_before_it_loads_with_the_papers_k(tmp_path):
    trials = [make_trial(seed, length=120) for seed in range(2)]
    settings = TrainingSettings(sweeps=5, folds=2, truncation=3, scoring_samples=1, model_rate_hz=50.0,
                                dynamics_precision=0.5)
    SkillLibrary.train(trials, "shdp-var1-wrench", settings, progress=False).save(tmp_path / "lib")
    assert SkillLibrary.load(tmp_path / "lib").settings.dynamics_precision == 0.5
    path = tmp_path / "lib" / "library.json"
    doc = json.loads(path.read_text())
    del doc["settings"]["dynamics_precision"]   # as written before the setting existed
    path.write_text(json.dumps(doc))
    assert SkillLibrary.load(tmp_path / "lib").settings.dynamics_precision == 10.0
