"""The skills a library is trained on: the ones asked for, checked against the training trials'."""
from __future__ import annotations

import difflib
import warnings

from introspection.datasets.trial import RECOVERY_SEGMENT

CASE_CLASH = "skill names .* differ only by case"   # the start of the warning, as a filter pattern


def _skill_owners(trials) -> dict[str, list[str]]:
    """Skill name -> the trials labelling a segment with it, in the order first seen; a recorded
    recovery ("recovering") is the executor's state, not a skill to model."""
    owners: dict[str, list[str]] = {}
    for trial in trials:
        for name in dict.fromkeys(s.name for s in trial.skills if s.name != RECOVERY_SEGMENT):
            owners.setdefault(name, []).append(trial.name)
    return owners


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
