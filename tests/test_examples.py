"""The scripts in examples/ run as their docstrings say."""
import importlib.util
from pathlib import Path

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"


def _load(name):
    spec = importlib.util.spec_from_file_location(name, EXAMPLES / f"{name}.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_the_custom_recovery_replaces_the_kits_for_a_wedged_part(capsys, tmp_path):
    example = _load("custom_recovery")
    assert example.main(["--seed", "0", "--record", str(tmp_path / "trial")]) == 0
    out = capsys.readouterr().out
    assert "recovery: wedged in insert" in out and "resume=approach" in out
    assert out.rstrip().endswith("outcome: success (no reason), 1 recoveries")
    assert (tmp_path / "trial" / "trial.json").is_file()
    assert example.main(["--anomaly", "none", "--seed", "0"]) == 0
    out = capsys.readouterr().out
    assert "recovery:" not in out and "outcome: success (no reason), 0 recoveries" in out


def test_a_task_of_your_own_is_recorded_trained_and_watched_with_its_own_kind_and_recovery(capsys):
    example = _load("peg_in_hole")
    assert example.main(["--trials", "8", "--sweeps", "20"]) == 0
    out = capsys.readouterr().out.splitlines()
    assert out[0] == "library: skills approach, search, insert; kinds jammed"
    assert out[1] == "nominal: success (no reason), skills approach search insert"
    assert out[2] == "jammed: success (no reason), skills approach search insert recovering approach search insert"
    assert out[3].endswith("anomaly in insert: kind jammed, recovery lift_and_reapproach") and len(out) == 4
