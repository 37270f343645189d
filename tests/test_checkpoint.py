"""A checkpoint folder keeps each finished job's result, so that a rerun after a stop runs only
what did not finish and gives the same results as one uninterrupted run."""
import pytest

from introspection import TrainingSettings, checkpoint as checkpoint_module, parallel
from introspection.checkpoint import Checkpoint
from introspection.cli import main
from introspection.evaluation import protocol
from introspection.evaluation.protocol import crossval

from skill_trials import make_trial
from test_cli_evaluation import write

CALLS = []


def _square(x):
    CALLS.append(x)
    if x == 13:
        raise RuntimeError("the process was lost")
    return x * x


def test_a_rerun_after_a_stop_runs_only_the_unfinished_jobs(tmp_path):
    store = Checkpoint(tmp_path / "ck")
    jobs = [(_square, (x,)) for x in (1, 2, 13, 4)]
    CALLS.clear()
    with pytest.raises(RuntimeError):
        run_costly_first(jobs, store)
    assert CALLS == [1, 2, 13]                       # jobs 1 and 2 finished before the stop
    assert len(list((tmp_path / "ck").glob("*.pkl"))) == 2
    jobs[2] = (_square, (3,))
    CALLS.clear()
    assert run_costly_first(jobs, store) == [1, 4, 9, 16]
    assert CALLS == [3, 4]
    CALLS.clear()
    assert run_costly_first(jobs, store) == [1, 4, 9, 16] and CALLS == []


def run_costly_first(jobs, store):
    return parallel.run_jobs(jobs, 1, costs=[4, 3, 2, 1], checkpoint=store)


def _ctrl_c_at_13(x):
    if x == 13:
        raise KeyboardInterrupt
    return x * x


def test_ctrl_c_says_what_the_checkpoint_keeps_for_the_rerun(tmp_path, capsys):
    jobs = [(_ctrl_c_at_13, (x,)) for x in (1, 2, 13, 4)]
    with pytest.raises(KeyboardInterrupt):
        parallel.run_jobs(jobs, 1, desc="crossval chains", checkpoint=Checkpoint(tmp_path / "ck"))
    assert (f"crossval chains: 2 of 4 jobs' results are kept in {tmp_path / 'ck'}, a rerun with it runs "
            "the rest") in capsys.readouterr().err
    with pytest.raises(KeyboardInterrupt):   # without a checkpoint there is nothing to say
        parallel.run_jobs(jobs, 1)
    assert "kept" not in capsys.readouterr().err


def test_other_arguments_or_other_code_are_other_jobs(tmp_path, monkeypatch):
    store = Checkpoint(tmp_path)
    key = store.key(_square, (2,))
    assert key == Checkpoint(tmp_path).key(_square, (2,))
    assert key != store.key(_square, (3,)) and key != store.key(_square, (2.0,))
    monkeypatch.setattr(checkpoint_module, "code_digest", lambda: "another version")
    assert store.key(_square, (2,)) != key


def test_an_unreadable_entry_is_run_again_and_replaced(tmp_path):
    store = Checkpoint(tmp_path)
    parallel.run_jobs([(_square, (5,))], 1, checkpoint=store)
    (entry,) = tmp_path.glob("*.pkl")
    entry.write_bytes(entry.read_bytes()[:-1])       # truncated outside the code
    CALLS.clear()
    with pytest.warns(UserWarning, match="unreadable"):
        assert parallel.run_jobs([(_square, (5,))], 1, checkpoint=store) == [25]
    assert CALLS == [5] and store.load(entry.stem) == 25


def test_a_file_is_not_a_checkpoint_folder(tmp_path):
    (tmp_path / "f").write_text("x")
    with pytest.raises(ValueError, match="not a folder"):
        Checkpoint(tmp_path / "f")


SETTINGS = TrainingSettings(sweeps=10, folds=2, truncation=5, scoring_samples=2, model_rate_hz=50.0)


def test_crossval_resumed_from_its_checkpoint_equals_the_uninterrupted_run(tmp_path, monkeypatch):
    trials = [make_trial(seed, length=160) for seed in range(3)]
    anomalous = [make_trial(100, length=160, gain=3.0, name="anomalous-0")]
    kw = dict(folds=3, configs=["shdp-var1-wrench"], settings=SETTINGS, progress=False)
    plain = crossval(trials, anomalous, **kw)
    store = Checkpoint(tmp_path)
    first = crossval(trials, anomalous, checkpoint=store, **kw)
    stored = len(list(tmp_path.glob("*.pkl")))
    assert stored == 3 * 4 * 3           # 3 folds x 4 skills x (final + 2 inner chains)

    def no_chain_again(jobs, *args):
        again = [fn for fn, _ in jobs if fn.__name__ == "run_fold"]
        assert not again, f"{len(again)} chains run again"
        return run_here(jobs, *args)
    run_here = parallel._in_processes
    monkeypatch.setattr(parallel, "_in_processes", no_chain_again)
    again = crossval(trials, anomalous, checkpoint=store, **kw)
    timings = ("wall_seconds",)
    assert {k: v for k, v in again.items() if k not in timings} == {k: v for k, v in first.items() if k not in timings}
    assert {k: v for k, v in first.items() if k not in timings + ("seconds",)} == \
        {k: v for k, v in plain.items() if k not in timings + ("seconds",)}


def test_ctrl_c_in_the_scoring_round_says_the_chains_are_kept(tmp_path, monkeypatch, capsys):
    trials = [make_trial(seed, length=160) for seed in range(2)]

    def ctrl_c(*args):
        raise KeyboardInterrupt
    monkeypatch.setattr(protocol, "_score_job", ctrl_c)
    with pytest.raises(KeyboardInterrupt):
        crossval(trials, [], folds=2, configs=["shdp-var1-wrench"], settings=SETTINGS, progress=False,
                 checkpoint=Checkpoint(tmp_path))
    assert (f"crossval scoring: every chain's result is kept in {tmp_path}, a rerun with it runs the scoring "
            "alone") in capsys.readouterr().err


def test_crossval_command_with_a_file_as_checkpoint_is_exit_2(tmp_path, capsys):
    for s in range(3):
        write(make_trial(s, length=150), tmp_path / "trials" / f"n{s}")
    (tmp_path / "ck").write_text("not a folder")
    assert main(["crossval", str(tmp_path / "trials"), "--folds", "3", "--configs", "shdp-hmm-wrench",
                 "--json", str(tmp_path / "x.json"), "--checkpoint", str(tmp_path / "ck"), "--quiet"]) == 2
    assert "not a folder" in capsys.readouterr().err
    assert not (tmp_path / "x.json").exists()


def test_train_resumed_from_its_checkpoint_runs_no_chain_again_and_saves_the_same_library(tmp_path, monkeypatch):
    import json
    for s in range(3):
        write(make_trial(s, length=150), tmp_path / "trials" / f"n{s}")
    fast = ["--config", "shdp-var1-wrench", "--sweeps", "10", "--inner-folds", "2", "--truncation", "5",
            "--model-rate", "50", "--quiet"]
    ck = tmp_path / "ck"
    assert main(["train", str(tmp_path / "trials"), "--out", str(tmp_path / "a"), "--checkpoint", str(ck), *fast]) == 0
    assert len(list(ck.glob("*.pkl"))) == 4 * 3      # 4 skills x (final + 2 inner chains)

    def no_chain_again(jobs, *args):
        assert not jobs, f"{len(jobs)} chains run again"
        return run_here(jobs, *args)
    run_here = parallel._in_processes
    monkeypatch.setattr(parallel, "_in_processes", no_chain_again)
    assert main(["train", str(tmp_path / "trials"), "--out", str(tmp_path / "b"), "--checkpoint", str(ck), *fast]) == 0
    first, again = (json.loads((tmp_path / n / "library.json").read_text()) for n in "ab")
    assert again == first


def test_train_with_a_file_as_checkpoint_or_with_library_is_exit_2(tmp_path, capsys):
    write(make_trial(0, length=150), tmp_path / "trials" / "n0")
    (tmp_path / "ck").write_text("not a folder")
    assert main(["train", str(tmp_path / "trials"), "--out", str(tmp_path / "lib"), "--checkpoint",
                 str(tmp_path / "ck"), "--quiet"]) == 2
    assert "not a folder" in capsys.readouterr().err and not (tmp_path / "lib").exists()
    assert main(["train", "--library", str(tmp_path / "lib"), "--calibration", str(tmp_path / "trials"),
                 "--checkpoint", str(tmp_path / "ck2")]) == 2
    assert "--library trains none" in capsys.readouterr().err and not (tmp_path / "ck2").exists()
