"""The skills a library is trained on: the ones asked for, checked against the training trials'."""
from __future__ import annotations

import difflib
import warnings

from introspection.datasets.trial import RECOVERY_SEGMENT

CASE_CLASH = "skill names .* differ only by case"   # the start of the warning, as a filter pattern


def task_order(orders) -> list[str]:
    """Every name of the sequences `orders` in task order: one that an earlier sequence lacks (a
    trial without HIRO 2016's align) goes before the name it precedes where it is present (after
    the one it follows, if none), not after the last; names between the same neighbours keep the
    order first seen (the calibration's skill groups are runs of consecutive skills)."""
    merged: list[str] = []
    for order in orders:
        order = list(order)
        for i, name in enumerate(order):
            if name in merged:
                continue
            after = next((n for n in order[i + 1:] if n in merged), None)
            before = next((n for n in reversed(order[:i]) if n in merged), None)
            merged.insert(merged.index(after) if after is not None
                          else len(merged) if before is None else merged.index(before) + 1, name)
    return merged


def _skill_owners(trials) -> dict[str, list[str]]:
    """Skill name -> the trials labelling a segment with it, the names in task order; a recorded
    recovery ("recovering") is the executor's state, not a skill to model."""
    trials = list(trials)
    sequences = [list(dict.fromkeys(s.name for s in trial.skills if s.name != RECOVERY_SEGMENT))
                 for trial in trials]
    owners: dict[str, list[str]] = {name: [] for name in task_order(sequences)}
    for trial, names in zip(trials, sequences):
        for name in names:
            owners[name].append(trial.name)
    return owners


def skill_names(trials) -> list[str]:
    """The skills the trials label segments with, in task order (recorded recoveries aside)."""
    return list(_skill_owners(trials))


def training_skills(trials, skills=None) -> list[str]:
    """`skills` (a list of names; None for every skill of the trials), refused where a training
    trial has no skill of that name; warns of the trials' skill names that differ only by case
    (a labelling slip that would train two models of one skill)."""
    if isinstance(skills, str):
        # a string is iterable too: it would be read letter by letter as skill names
        raise TypeError(f"skills={skills!r} is a string: give a list of skill names, e.g. skills=[{skills!r}]")
    owners = _skill_owners(trials)
    _warn_of_case_variants(owners)
    if not skills:
        return list(owners)
    skills = list(skills)
    for name in skills:
        if not isinstance(name, str):
            raise TypeError(f"skills: {name!r} is not a skill name (a string)")
    missing = [name for name in skills if name not in owners]
    if missing:
        raise ValueError(f"no training trial has a skill named {', '.join(_with_hint(n, owners) for n in missing)}; "
                         f"the trials' skills: {', '.join(owners) or 'none'}")
    return skills


def unmodelled_skills(modelled, trials) -> dict[tuple[str, ...], list[str]]:
    """The skills the trials hold that `modelled` lacks (recorded recoveries aside), each set of
    them with the trials that hold it: a trial of another task, or of a skill left out."""
    modelled = set(modelled)
    found: dict[tuple[str, ...], list[str]] = {}
    for trial in trials:
        missing = tuple(dict.fromkeys(s.name for s in trial.skills
                                      if s.name not in modelled and s.name != RECOVERY_SEGMENT))
        if missing:
            found.setdefault(missing, []).append(trial.name)
    return found


def _with_hint(name: str, known) -> str:
    close = difflib.get_close_matches(name, known, n=1)
    return f"{name!r} (did you mean {close[0]!r}?)" if close else repr(name)


def _warn_of_case_variants(owners: dict[str, list[str]]) -> None:
    spellings: dict[str, list[str]] = {}
    for name in owners:
        spellings.setdefault(name.casefold(), []).append(name)
    for names in spellings.values():
        if len(names) > 1:
            where = "; ".join(f"{name!r} in {_listed(owners[name])}" for name in names)
            warnings.warn(f"skill names {' and '.join(repr(n) for n in names)} differ only by case ({where}): "
                          "they train as separate skills; label the trials with one spelling")


def _listed(names: list[str], most: int = 5) -> str:
    shown = ", ".join(names[:most])
    return shown + (f" and {len(names) - most} more" if len(names) > most else "")
