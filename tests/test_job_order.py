"""run_jobs with costs: the costliest jobs start first, the results come back in the jobs' order."""
import pytest

from introspection import SkillLibrary, TrainingSettings
from introspection.parallel import run_jobs

from skill_trials import make_trial

STARTED = []


def _job(name):
    STARTED.append(name)
    return name * 2


def test_costliest_jobs_start_first_and_results_keep_the_jobs_order():
    STARTED.clear()
    jobs = [(_job, (name,)) for name in "abcd"]
    assert run_jobs(jobs, 1, costs=[1, 30, 5, 30]) == ["aa", "bb", "cc", "dd"]
    assert STARTED == ["b", "d", "c", "a"]
    STARTED.clear()
    assert run_jobs(jobs, 1) == ["aa", "bb", "cc", "dd"] and STARTED == list("abcd")


def test_one_cost_per_job():
    with pytest.raises(ValueError, match="2 costs for 3 jobs"):
        run_jobs([(_job, ("a",))] * 3, 1, costs=[1, 2])


def test_library_plan_costs_are_the_modelled_frames():
    trials = [make_trial(seed, length=300) for seed in range(3)]
    settings = TrainingSettings(sweeps=2, folds=3, model_rate_hz=50.0, max_segment_s=1.0)
    lib, plan = SkillLibrary.plan_training(trials, "shdp-var1-wrench", settings)
    for (name, held, _), cost in zip(plan.chains, plan.costs):
        assert cost == 50 * (3 - len(held))      # 1 s at 50 Hz of each training segment
    assert len(plan.costs) == len(plan.jobs) == 4 * (1 + 3)         # 4 skills: the final chain and 3 inner folds
