"""`introspect train`, `evaluate` and `crossval` on small synthetic trials written to folders."""
import dataclasses
import json

import numpy as np
import pytest

from introspection import SkillLibrary, TrainingSettings
from introspection import plots
from introspection.cli import main
from introspection.datasets import TrialWriter

from skill_trials import SKILLS, make_trial

FAST = ["--sweeps", "15", "--inner-folds", "2", "--truncation", "5", "--quiet"]


def write(trial, folder, meta=None):
    with TrialWriter(folder, rate_hz=trial.rate_hz, meta=meta) as w:
        for i in range(len(trial)):
            for s in trial.skills:
                if s.start == i:
                    w.start_skill(s.name)
            w.append(trial.t[i], trial.wrench[i], trial.pose[i])
        w.finish("success")
    return folder


@pytest.fixture(scope="module")
def data(tmp_path_factory):
    root = tmp_path_factory.mktemp("trials")
    for s in range(4):
        write(make_trial(s, length=150), root / "nominal" / f"n{s}")
    for s in range(2):
        write(make_trial(50 + s, length=150, gain=3.0), root / "anomalous" / f"a{s}")
    return root


def test_train_then_evaluate_with_plots(data, tmp_path, capsys):
    lib = tmp_path / "lib"
    assert main(["train", str(data / "nominal" / "n0"), str(data / "nominal" / "n1"), "--out", str(lib),
                 "--config", "shdp-var1-wrench", *FAST]) == 0
    doc = json.loads((lib / "library.json").read_text())
    assert doc["config"] == "shdp-var1-wrench" and doc["settings"]["sweeps"] == 15
    assert list(doc["skills"]) == list(SKILLS)
    out = tmp_path / "res.json"
    assert main(["evaluate", "--library", str(lib), "--nominal", str(data / "nominal" / "n2"),
                 str(data / "nominal" / "n3"), "--anomalous", str(data / "anomalous"),
                 "--json", str(out), "--plots", str(tmp_path / "plots")]) == 0
    res = json.loads(out.read_text())
    assert res["config"] == "shdp-var1-wrench"
    assert all(res["skills"][s]["n"] == 2 for s in SKILLS)
    assert res["anomaly"]["n_nominal"] == 2 and res["anomaly"]["n_anomalous"] == 2
    # each trial's verdict at the library's own operating point, beside its score
    cal = doc["calibration"]
    assert cal["scheme"] == "conformal" and cal["n_trials"] == 2 and res["calibration"]["threshold"] == cal["threshold"]
    for side in ("nominal", "anomalous"):
        assert set(res["alarms"][side]) == set(res["scores"][side])
        for trial, flagged in res["alarms"][side].items():
            score = res["scores"][side][trial]
            assert flagged == (score is not None and score > cal["threshold"]), (trial, score)
    assert all(res["alarms"]["anomalous"].values())      # gain 3 is far off nominal
    assert {p.name for p in (tmp_path / "plots").iterdir()} == {"loglik-shdp-var1-wrench.png", "roc.png",
                                                                "table.md"}
    table = (tmp_path / "plots" / "table.md").read_text()
    assert "| shdp-var1-wrench |" in table and "paper: shdp-var2-wrench-pose" in table
    printed = capsys.readouterr()
    assert "overall accuracy" in printed.out and "note: the nominal trials run" not in printed.err
    assert "trained this library" not in printed.err
    # the fixture's anomalous trials were recorded as plain successes: said, not refused
    assert "note: --anomalous trial(s) a0, a1 succeeded and carry no anomaly label" in printed.err
    assert "--nominal trial(s)" not in printed.err
    # a training trial among the nominal ones is named: its score is no held-out figure
    assert main(["evaluate", "--library", str(lib), "--nominal", str(data / "nominal"),
                 "--json", str(tmp_path / "own.json")]) == 0
    assert ("note: --nominal trial(s) n0, n1 trained this library: their scores are not held-out figures"
            in capsys.readouterr().err)
    # anomalous recordings a quarter as long as the nominal ones: the AUC's length confound is named
    write(make_trial(60, length=40, gain=3.0), tmp_path / "short-anomalous")
    assert main(["evaluate", "--library", str(lib), "--nominal", str(data / "nominal" / "n2"),
                 "--anomalous", str(tmp_path / "short-anomalous"), "--json", str(tmp_path / "s.json")]) == 0
    assert "note: the nominal trials run 6 to 6 s, the anomalous 1.6 to 1.6 s" in capsys.readouterr().err
    # over the trials' first second alone: the JSON says so, and a skill past it is not scored
    short = tmp_path / "short.json"
    assert main(["evaluate", "--library", str(lib), "--nominal", str(data / "nominal" / "n2"),
                 "--json", str(short), "--first-seconds", "1.0"]) == 0
    cut = json.loads(short.read_text())
    assert cut["first_seconds"] == 1.0 and res["first_seconds"] is None
    assert [s for s in SKILLS if cut["skills"][s]["n"]] == [SKILLS[0]]   # 150 samples of approach at 100 Hz
    assert "--first-seconds must be positive" in _error(capsys, [
        "evaluate", "--library", str(lib), "--nominal", str(data / "nominal" / "n2"),
        "--json", str(short), "--first-seconds", "0"])


def test_train_overwrites_a_library_only_when_told(data, tmp_path, capsys):
    lib = tmp_path / "lib"
    lib.mkdir()
    (lib / "library.json").write_text("{}")
    train = ["train", str(data / "nominal" / "n0"), str(data / "nominal" / "n1"), "--out", str(lib),
             "--config", "shdp-var1-wrench", *FAST]
    assert "holds a trained library: choose a new folder, or pass --force" in _error(capsys, train)
    assert (lib / "library.json").read_text() == "{}"
    assert main([*train, "--force"]) == 0
    assert json.loads((lib / "library.json").read_text())["config"] == "shdp-var1-wrench"
    # recalibrating in place is what --library LIB --out LIB asks for
    assert main(["train", "--library", str(lib), "--calibration", str(data / "nominal" / "n2"),
                 str(data / "nominal" / "n3"), "--out", str(lib)]) == 0
    assert json.loads((lib / "library.json").read_text())["calibration"]["source"] == "held-out trials"


def test_evaluate_notes_trials_recorded_through_another_signal_path(tmp_path, capsys):
    sim = {"driver": "sim", "arm": "sim"}
    trials = [dataclasses.replace(make_trial(s, length=150), meta=sim) for s in range(2)]
    SkillLibrary.train(trials, "shdp-var1-wrench", TrainingSettings(sweeps=10, folds=2, truncation=5),
                       progress=False).save(tmp_path / "lib")
    write(make_trial(5, length=150), tmp_path / "t" / "same", meta=sim)
    write(make_trial(6, length=150), tmp_path / "t" / "can", meta={"driver": "jr3-can", "arm": "sim"})
    assert main(["evaluate", "--library", str(tmp_path / "lib"), "--nominal", str(tmp_path / "t"),
                 "--json", str(tmp_path / "r.json")]) == 0
    err = capsys.readouterr().err
    assert ("note: 1 trial(s) recorded through another signal path than the library's training trials "
            "(can): driver jr3-can, the library's is sim") in err, err
    assert "same" not in err


def test_evaluate_names_the_trials_it_could_not_score_and_why(tmp_path, capsys):
    SkillLibrary.train([make_trial(s, length=150) for s in range(2)], "shdp-var1-wrench-pose",
                       TrainingSettings(sweeps=10, folds=2, truncation=5), progress=False).save(tmp_path / "lib")
    write(make_trial(5, length=150), tmp_path / "nominal" / "n5")
    blind = make_trial(55, length=150, gain=3.0)
    write(dataclasses.replace(blind, pose=np.full_like(blind.pose, np.nan)), tmp_path / "anomalous" / "blind")
    assert main(["evaluate", "--library", str(tmp_path / "lib"), "--nominal", str(tmp_path / "nominal"),
                 "--anomalous", str(tmp_path / "anomalous"), "--json", str(tmp_path / "r.json")]) == 0
    assert ("not scored, 1 anomalous trial(s) (no pose recorded, configuration shdp-var1-wrench-pose "
            "needs it): blind") in capsys.readouterr().out


def test_evaluate_and_crossval_print_each_skills_accuracy_and_decision_time_as_the_json_has_them(data, tmp_path,
                                                                                                capsys):
    lib = tmp_path / "lib"
    assert main(["train", str(data / "nominal" / "n0"), str(data / "nominal" / "n1"), "--out", str(lib),
                 "--config", "shdp-var1-wrench", *FAST]) == 0
    assert main(["evaluate", "--library", str(lib), "--nominal", str(data / "nominal" / "n2"),
                 str(data / "nominal" / "n3"), "--json", str(tmp_path / "e.json")]) == 0
    assert main(["crossval", str(data / "nominal"), "--folds", "2", "--configs", "shdp-var1-wrench",
                 "--json", str(tmp_path / "cv.json"), *FAST]) == 0
    out = capsys.readouterr().out.splitlines()
    for printed, res in ((out, json.loads((tmp_path / "e.json").read_text())),
                         (out, json.loads((tmp_path / "cv.json").read_text())["configs"]["shdp-var1-wrench"])):
        cells = ", ".join(f"{s} {100 * r['accuracy']:.1f} ({r['decision_time_pct']:.2f})" if r["decision_time_pct"]
                          is not None else f"{s} {100 * r['accuracy']:.1f} (n/a)" for s, r in res["skills"].items())
        line = f"per skill, accuracy % (decision time, % of the skill): {cells}"
        assert any(p.strip() == line for p in printed), (line, printed)


def test_crossval_writes_one_result_per_configuration(data, tmp_path):
    out = tmp_path / "cv.json"
    assert main(["crossval", str(data / "nominal"), "--anomalous", str(data / "anomalous"), "--folds", "2",
                 "--configs", "shdp-var1-wrench,shdp-hmm-wrench", "--json", str(out),
                 "--plots", str(tmp_path / "plots"), "--jobs", "1", *FAST]) == 0
    res = json.loads(out.read_text())
    assert list(res["configs"]) == ["shdp-var1-wrench", "shdp-hmm-wrench"]
    assert sorted(n for f in res["folds"] for n in f) == ["n0", "n1", "n2", "n3"]
    for r in res["configs"].values():
        assert r["anomaly"]["n_nominal"] == 4 and r["anomaly"]["n_anomalous"] == 2
    names = {p.name for p in (tmp_path / "plots").iterdir()}
    assert {"roc.png", "table.md", "loglik-shdp-var1-wrench.png", "loglik-shdp-hmm-wrench.png"} <= names


def test_crossval_says_what_it_flagged_and_what_it_could_not_score(data, tmp_path, capsys, monkeypatch):
    # a pose configuration cannot score anomalous recordings without pose (HIRO 2016's failures):
    # the run has no AUC for it, and says why, as evaluate does
    blind = make_trial(55, length=150, gain=3.0)
    write(dataclasses.replace(blind, pose=np.full_like(blind.pose, np.nan)), tmp_path / "anomalous" / "blind")
    titles, draw = {}, plots.plot_loglik_curves

    def titled(path, skills, rate_hz, title):
        titles[path.name] = title
        return draw(path, skills, rate_hz, title)
    monkeypatch.setattr(plots, "plot_loglik_curves", titled)
    assert main(["crossval", str(data / "nominal"), "--anomalous", str(tmp_path / "anomalous"), "--folds", "2",
                 "--configs", "shdp-var1-wrench-pose,shdp-var1-wrench", "--json", str(tmp_path / "cv.json"),
                 "--plots", str(tmp_path / "plots"), *FAST]) == 0
    # Fig. 3 draws the first fold's held-out trials alone, and its title says so
    assert titles == {
        "loglik-shdp-var1-wrench-pose.png": "shdp-var1-wrench-pose: fold 1 of 2, held out: 2 nominal, 0 anomalous trials",
        "loglik-shdp-var1-wrench.png": "shdp-var1-wrench: fold 1 of 2, held out: 2 nominal, 1 anomalous trials"}
    res = json.loads((tmp_path / "cv.json").read_text())
    out = capsys.readouterr().out
    assert res["configs"]["shdp-var1-wrench-pose"]["anomaly"] is None
    assert ("  not scored, 1 anomalous trial(s) (no pose recorded, configuration shdp-var1-wrench-pose "
            "needs it): blind") in out.splitlines()
    for config, r in res["configs"].items():
        flagged = {side: sum(v.values()) for side, v in r["alarms"].items()}
        line = (f"  flagged at each fold library's operating point: {flagged['nominal']} of 4 nominal, "
                f"{flagged['anomalous']} of {len(r['alarms']['anomalous'])} anomalous trials")
        assert line in out.splitlines(), (config, out)
    assert len(res["configs"]["shdp-var1-wrench"]["alarms"]["anomalous"]) == 1


def _error(capsys, argv) -> str:
    assert main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "Traceback" not in err
    return err


def test_outputs_that_cannot_be_written_are_refused_before_the_work(data, tmp_path, capsys, monkeypatch):
    from introspection.commands import crossval as crossval_command
    monkeypatch.setattr(SkillLibrary, "train", None)              # reached, it would raise a TypeError
    monkeypatch.setattr(crossval_command, "run_crossval", None)
    a_file, a_folder = tmp_path / "taken.json", tmp_path / "folder"
    a_file.write_text("{}")
    a_folder.mkdir()
    nominal = str(data / "nominal")
    lib = tmp_path / "lib"
    for argv, message in [
            (["train", nominal, "--out", str(a_file)], f"--out {a_file}: exists and is not a folder"),
            (["train", nominal, "--out", str(a_file / "lib")], f"--out {a_file / 'lib'}: {a_file} is a file"),
            (["crossval", nominal, "--folds", "2", "--configs", "hmm-wrench", "--json", str(a_folder)],
             f"--json {a_folder}: is a folder, give a file name"),
            (["crossval", nominal, "--folds", "2", "--configs", "hmm-wrench", "--json", str(tmp_path / "cv.json"),
              "--plots", str(a_file)], f"--plots {a_file}: exists and is not a folder"),
            (["evaluate", "--library", str(lib), "--nominal", nominal, "--json", str(a_folder)],
             f"--json {a_folder}: is a folder, give a file name")]:
        assert message in _error(capsys, argv), argv
    assert a_file.read_text() == "{}" and not any(a_folder.iterdir())


def test_user_errors_are_one_line_and_exit_2(data, tmp_path, capsys):
    missing = str(tmp_path / "nowhere")
    assert "nowhere" in _error(capsys, ["train", missing, "--out", str(tmp_path / "l")])
    err = _error(capsys, ["train", str(data / "nominal"), "--out", str(tmp_path / "l"), "--config", "var9"])
    assert "unknown configuration 'var9'" in err
    err = _error(capsys, ["crossval", str(data / "nominal"), "--folds", "2", "--configs", "var9",
                          "--json", str(tmp_path / "x.json")])
    assert "var9" in err
    err = _error(capsys, ["crossval", str(data / "nominal"), "--folds", "9", "--configs", "hmm-wrench",
                          "--json", str(tmp_path / "x.json")])
    assert "--folds 9: more outer folds than the" in err
    err = _error(capsys, ["crossval", str(data / "nominal"), "--folds", "2", "--configs", "hmm-wrench",
                          "--first-seconds", "-1", "--json", str(tmp_path / "x.json")])
    assert "introspect crossval: error: --first-seconds must be positive, got -1" == err
    assert "nowhere: no such folder" in _error(capsys, ["evaluate", "--library", missing, "--nominal",
                                                        str(data / "nominal"), "--json", str(tmp_path / "x.json")])
    assert "no library.json" in _error(capsys, ["evaluate", "--library", str(data), "--nominal",
                                                str(data / "nominal"), "--json", str(tmp_path / "x.json")])


@pytest.mark.parametrize("option, value, words", [
    ("--inner-folds", "1", "--inner-folds must be a whole number >= 2, not 1"),
    ("--false-alarm-rate", "1.5", "--false-alarm-rate must lie in (0, 1), not 1.5"),
    ("--k", "0", "--k must be positive, not 0.0"),
    ("--consecutive", "0", "--consecutive must be a whole number >= 1, not 0")])
def test_a_refused_training_setting_is_named_by_its_option(data, tmp_path, capsys, option, value, words):
    err = _error(capsys, ["train", str(data / "nominal"), "--out", str(tmp_path / "l"), option, value])
    assert words in err, err


@pytest.mark.parametrize("argv, words", [
    (["simulate", "--trials", "1", "--seed", "-1"], "argument --seed: must be a whole number >= 0, not '-1'"),
    (["train", "trials/", "--seed", "-1"], "argument --seed: must be a whole number >= 0, not '-1'"),
    (["synthetic", "--seed", "-1"], "argument --seed: must be a whole number >= 0, not '-1'"),
    (["train", "trials/", "--jobs", "0"], "argument --jobs: must be a whole number >= 1, not '0'"),
    (["crossval", "trials/", "--configs", "all", "--json", "x", "--folds", "1"],
     "argument --folds: must be a whole number >= 2, not '1'"),
    (["train", "trials/", "--min-skill-samples", "-1"], "argument --min-skill-samples: must be a whole number >= 0"),
    (["evaluate", "--library", "l", "--nominal", "n", "--json", "x", "--min-skill-samples", "-1"],
     "argument --min-skill-samples: must be a whole number >= 0")])
def test_a_bad_whole_number_is_refused_as_the_option(argv, words, capsys):
    with pytest.raises(SystemExit) as exit_:
        main(argv)
    assert exit_.value.code == 2
    assert words in capsys.readouterr().err


def test_crossval_help_names_no_calibration_trials(capsys):
    with pytest.raises(SystemExit):
        main(["crossval", "--help"])
    out = capsys.readouterr().out
    assert "--calibration" not in out
    # DATA is any folder load_trials reads, as the README says, not trial folders alone
    assert "dataset, group or trial folders (own format or HIRO)" in " ".join(out.split())


def test_a_broken_trial_is_named_or_skipped_with_a_warning(data, tmp_path, capsys):
    broken = tmp_path / "set" / "broken"
    write(make_trial(9, length=150), broken)
    (broken / "trial.json").write_text("{not json")
    for s in range(2):
        write(make_trial(s, length=150), tmp_path / "set" / f"ok{s}")
    err = _error(capsys, ["train", str(tmp_path / "set"), "--out", str(tmp_path / "l")])
    assert "broken" in err
    assert main(["train", str(tmp_path / "set"), "--out", str(tmp_path / "l"), "--skip-bad",
                 "--config", "shdp-var1-wrench", *FAST]) == 0
    captured = capsys.readouterr()
    assert "warning:" in captured.err and "broken" in captured.err
    assert "on 2 trials" in captured.out


def test_the_length_note_follows_the_lengths_as_scored():
    from introspection.commands.trial_options import length_mismatch
    long, short = [make_trial(s, length=150) for s in range(2)], [make_trial(9, length=40)]   # 6 s, 1.6 s
    assert "--first-seconds 1.6 scores every trial" in length_mismatch(long, short)
    assert length_mismatch(short, long) is not None                  # either side the longer
    assert length_mismatch(long, short, first_seconds=1.5) is None   # both cut to the same 1.5 s
    assert length_mismatch(long, long) is None and length_mismatch(long, []) is None


def test_the_nominal_side_refuses_failed_aborted_and_labelled_trials(data, tmp_path, capsys):
    from dataclasses import replace

    from introspection.commands.trial_options import nominal_only
    from introspection.datasets import write_trial
    odd = [replace(make_trial(20, length=150), name="failed", outcome="failure"),
           replace(make_trial(21, length=150), name="aborted", outcome="aborted"),
           replace(make_trial(22, length=150), name="jammed", anomaly={"kind": "wedged", "onset_s": 1.0})]
    for t in odd:
        write_trial(t, tmp_path / "mixed" / t.name)
    for argv in (["train", str(data / "nominal"), str(tmp_path / "mixed"), "--out", str(tmp_path / "l")],
                 ["crossval", str(data / "nominal"), str(tmp_path / "mixed"), "--folds", "2",
                  "--configs", "shdp-var1-wrench", "--json", str(tmp_path / "cv.json")]):
        err = _error(capsys, argv)
        assert ("trial(s) aborted (outcome aborted), failed (outcome failure), jammed (labelled anomalous: "
                "wedged) are not nominal") in err and "--skip-bad" in err
    assert not (tmp_path / "l").exists()
    nominal = make_trial(23, length=150)
    with pytest.warns(UserWarning, match="left out trial.*failed.*not nominal"):
        assert nominal_only([nominal, *odd], "DATA", skip_bad=True) == [nominal]


def test_distinct_trials_that_share_a_name_are_told_apart_by_their_folders(tmp_path):
    from argparse import Namespace

    from introspection.commands.trial_options import load_all
    from introspection.datasets import write_trial
    for folder in ("a", "b", "x/c", "y/c"):
        for s in range(2):
            write_trial(make_trial(s, length=20), tmp_path / folder / f"000{s}-nominal")
    write_trial(make_trial(5, length=20), tmp_path / "a" / "lone")
    args = Namespace(skip_bad=False, min_skill_samples=2)
    names = [t.name for t in load_all([tmp_path / "a", tmp_path / "b", tmp_path / "x", tmp_path / "y"], args)]
    assert names == ["a/0000-nominal", "a/0001-nominal", "lone", "b/0000-nominal", "b/0001-nominal",
                     "x/c/0000-nominal", "x/c/0001-nominal", "y/c/0000-nominal", "y/c/0001-nominal"]
    with pytest.raises(ValueError, match=r"--nominal: trial\(s\) given more than once: .*a[/\\]0001-nominal$"):
        load_all([tmp_path / "a", tmp_path / "b" / ".." / "a" / "0001-nominal"], args, "--nominal")


def test_side_notes_name_trials_whose_recording_says_the_other_side():
    from dataclasses import replace

    from introspection.commands.evaluate import side_notes

    failed = replace(make_trial(1, length=60), name="f", outcome="failure")
    labelled = replace(make_trial(2, length=60), name="j", anomaly={"kind": "jam", "onset_s": 0.1})
    plain = replace(make_trial(3, length=60), name="p")
    assert side_notes([plain], [failed, labelled]) == []
    assert side_notes([failed, plain], [plain]) == [
        "note: --nominal trial(s) f (outcome failure) are not nominal recordings",
        "note: --anomalous trial(s) p succeeded and carry no anomaly label"]


def test_the_table_gives_the_papers_rows_only_beside_the_papers_skills(tmp_path):
    from introspection.commands.evaluation_output import write_plots
    row = {"accuracy": 1.0, "decision_time_pct": 2.0, "n": 3}
    for name, skills in (("snap", ("approach", "insert")), ("own", ("reach", "press"))):
        result = {"skills": {s: row for s in skills}, "overall_accuracy": 1.0}
        write_plots(tmp_path / name, result, {}, 200.0)
        table = (tmp_path / name / "table.md").read_text()
        assert ("paper: shdp-var2-wrench-pose" in table) == (name == "snap"), table
        assert ("mate" in table) == (name == "snap"), table


def _renamed(trial, names: dict, name: str):
    """`trial` with its skills renamed by `names`: a trial of another task."""
    return dataclasses.replace(trial, name=name, skills=[dataclasses.replace(s, name=names.get(s.name, s.name))
                                                         for s in trial.skills])


def test_trials_of_skills_the_library_has_no_model_of_are_named(data, tmp_path, capsys):
    lib = tmp_path / "lib"
    assert main(["train", str(data / "nominal" / "n0"), str(data / "nominal" / "n1"), "--out", str(lib),
                 "--config", "shdp-var1-wrench", *FAST]) == 0
    write(_renamed(make_trial(5, length=150), {"align": "search"}, "peg"), tmp_path / "other" / "peg")
    write(_renamed(make_trial(6, length=150), {s: f"step{i}" for i, s in enumerate(SKILLS)}, "apart"),
          tmp_path / "other" / "apart")
    capsys.readouterr()
    assert main(["evaluate", "--library", str(lib), "--nominal", str(data / "nominal" / "n2"),
                 "--anomalous", str(tmp_path / "other"), "--json", str(tmp_path / "e.json")]) == 0
    out, err = capsys.readouterr()
    assert ("note: 1 trial(s) hold skills that the library has no model of, step0, step1, step2, step3 "
            "(skills modelled: approach, align, insert, mate): those segments are not scored and an anomaly "
            "in them goes unseen (apart)") in err, err
    assert ("note: 1 trial(s) hold skills that the library has no model of, search (skills modelled: approach, "
            "align, insert, mate)") in err, err
    assert ("not scored, 1 anomalous trial(s) (none of its skills (step0, step1, step2, step3) is among the "
            "library's (approach, align, insert, mate): a trial of another task): apart") in out, out
    assert main(["crossval", str(data / "nominal"), "--anomalous", str(tmp_path / "other" / "peg"), "--folds", "2",
                 "--configs", "hmm-wrench", "--json", str(tmp_path / "cv.json"), *FAST]) == 0
    assert ("note: 1 trial(s) hold skills that each fold library has no model of, search (skills modelled: "
            "approach, align, insert, mate)") in capsys.readouterr().err
