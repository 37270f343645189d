"""Load every trial under a path: a dataset folder, a group folder or one trial folder, in the
project's own format (``trial.json``) or the HIRO layout (``R_Torques.dat``), or one ROS bag."""
from __future__ import annotations

import warnings
from pathlib import Path

from . import hiro, rosbag
from .trial import Trial, TrialError
from .trial_format import TRIAL_JSON, read_trial


# periods without rows, as a share of the rows, from which loading a trial warns (a few dropped
# samples shift a trial's onsets and windows by as few periods; more is a recording to mend)
GAPS_WARNED = 0.01


def _is_trial_folder(folder: Path) -> bool:
    return (folder / TRIAL_JSON).is_file() or hiro.is_hiro_trial(folder)


def find_trial_folders(path) -> list[Path]:
    """Trial folders at or under ``path`` (searching sub-folders until a trial folder is met)."""
    path = Path(path)
    if not path.exists():
        raise FileNotFoundError(f"{path}: no such folder")
    if path.is_file() and path.name == TRIAL_JSON:
        path = path.parent
    if not path.is_dir():
        raise TrialError(f"{path}: not a folder (give a dataset, group or trial folder)")
    if _is_trial_folder(path):
        return [path]
    found: list[Path] = []
    for child in sorted(p for p in path.iterdir() if p.is_dir() and not p.name.startswith(".")):
        if _is_trial_folder(child):
            found.append(child)
        else:
            found.extend(find_trial_folders(child))
    return found


def bags_hint(folder, then: str = " with the topic options, or `introspect import` them") -> str:
    """Where a folder holds ROS bags rather than trial folders: how to give them."""
    bags = [p for p in sorted(Path(folder).iterdir()) if rosbag.is_bag(p)] if Path(folder).is_dir() else []
    if not bags:
        return ""
    pattern = Path(folder) / ("*.bag" if all(p.suffix == ".bag" for p in bags) else "*")
    return (f"; {folder} holds {len(bags)} ROS bag{'s' * (len(bags) > 1)} ({bags[0].name}, ...): give each as "
            f"a path ({pattern}){then}")


def read_any_trial(folder) -> Trial:
    """One trial folder in either format."""
    folder = Path(folder)
    if (folder / TRIAL_JSON).is_file():
        return read_trial(folder)
    return hiro.read_hiro_trial(folder)


def load_trials(path, skip_bad: bool = False, min_skill_samples: int = 0,
                topics: rosbag.BagTopics | None = None) -> list[Trial]:
    """All trials under ``path`` sorted by name.

    A trial that cannot be read raises a TrialError naming its folder, or with ``skip_bad`` is left
    out with a warning. Skills shorter than ``min_skill_samples`` are dropped from every trial.
    A ROS bag (a ``.bag`` file or a ROS 2 bag folder) is one trial, read with ``topics`` (a bag
    that cannot be read, with ``skip_bad``, gives none and a warning).
    """
    if rosbag.is_bag(path):
        if topics is None:
            raise TrialError(f"{path}: a ROS bag needs its topics (BagTopics: wrench, pose, skill)")
        try:
            trial = rosbag.read_bag(path, topics)
        except TrialError as exc:
            if not skip_bad:
                raise
            warnings.warn(f"{exc} (skipped)", stacklevel=2)
            return []
        return [trial.without_short_skills(min_skill_samples) if min_skill_samples > 0 else trial]
    if why := rosbag.unclosed_bag(path):
        raise TrialError(why)
    folders = find_trial_folders(path)
    if not folders:
        raise TrialError(f"{path}: no trial folders (with {TRIAL_JSON} or {hiro.TORQUES}) found{bags_hint(path)}")
    trials = []
    for folder in folders:
        try:
            trial = read_any_trial(folder)
        except (TrialError, OSError, ValueError) as exc:
            msg = f"cannot read trial folder {folder}: {exc}"
            if not skip_bad:
                raise TrialError(msg) from exc
            warnings.warn(msg + " (skipped)", stacklevel=2)
            continue
        if trial.periods_without_rows >= GAPS_WARNED * len(trial):
            warnings.warn(f"{folder}: its time stamps span {trial.periods_without_rows} sample periods more than its "
                          f"{len(trial)} rows (samples dropped?): the models count rows, so put a NaN row where each "
                          "was dropped (`fill_dropped_rows` does)", stacklevel=2)
        if min_skill_samples > 0:
            trial = trial.without_short_skills(min_skill_samples)
        trials.append(trial)
    trials.sort(key=lambda tr: (tr.name, str(tr.source)))
    return trials
