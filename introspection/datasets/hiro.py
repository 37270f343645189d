"""Reader for the HIRO snap-assembly recordings (R_Torques.dat, R_CartPos.dat, R_State.dat).

How the quirks of the real recordings are handled:

- Whitespace-separated text with trailing tabs: split on any whitespace.
- Lines with the wrong number of fields (two rows spliced by an interrupted write, seen in the middle
  of a few files) are dropped with a warning naming the file and line; the samples they held are
  refilled by linear interpolation on the 5 ms grid if the gap is at most ``MAX_GAP_SAMPLES``,
  otherwise the trial is rejected. Every repair is listed in ``meta["repairs"]``.
- Time stamps are mapped to the sample grid by rounding ``t * 200``; a stamp off the grid by more
  than a quarter period, or a repeated or backwards stamp, rejects the trial.
- ``R_CartPos.dat`` with more or fewer rows than ``R_Torques.dat``: both are put on the common grid
  and the trial keeps the time span where both exist (the extra rows of the longer file are
  dropped; ``meta["trimmed_samples"]`` says how many wrench samples were cut).
- No ``R_CartPos.dat`` (some failures): the pose is all NaN and ``meta["pose_missing"]`` is True;
  pose features then refuse the trial.
- ``R_State.dat``: one start time per line for approach, rotation (= align), insertion, mating.
  Times map to the nearest sample by sorted search, never by float equality. Fewer lines give
  fewer skills; more than four (2016 S-49 and S-51): the fifth time ends the mate skill (there the
  pose jumps and then stays frozen: the controller stopped; the rest belongs to no skill) and the
  extra times are kept in ``meta["extra_state_times"]``. An empty file gives a trial with
  no skills (``meta["skills_missing"]``, with a warning): it can still serve whole-trial anomaly
  scoring but not segmentation. A line holding more than one value, a non-number, decreasing
  times or times outside the recording mean the file is garbled: the trial is rejected, naming it.
- One-sample skills (the align skill from 2012 S-22 on and in 2016) are kept; drop them with
  ``Trial.without_short_skills(n)`` or ``load_trials(..., min_skill_samples=n)``.
- The outcome comes from the group folder: ``success_*`` is a success, ``failure_*`` a failure.
"""
from __future__ import annotations

import re
import warnings
from pathlib import Path

import numpy as np

from .trial import Segment, Trial, TrialError

RATE_HZ = 200.0
SKILLS = ("approach", "align", "insert", "mate")
TORQUES = "R_Torques.dat"
CARTPOS = "R_CartPos.dat"
STATE = "R_State.dat"
MAX_GAP_SAMPLES = 10


def is_hiro_trial(folder: Path) -> bool:
    return (Path(folder) / TORQUES).is_file()


def outcome_from_group(folder: Path) -> str | None:
    group = Path(folder).resolve().parent.name
    if group.startswith("success"):
        return "success"
    if group.startswith("failure"):
        return "failure"
    return None


def _parse_table(path: Path, ncol: int, repairs: list) -> np.ndarray:
    """Rows of ``ncol`` numbers; lines with another field count are dropped with a warning."""
    rows, dropped = [], []
    with open(path, encoding="utf-8", errors="replace") as f:
        for lineno, line in enumerate(f, 1):
            parts = line.split()
            if not parts:
                continue
            if len(parts) != ncol:
                dropped.append(lineno)
                continue
            try:
                rows.append([float(p) for p in parts])
            except ValueError:
                dropped.append(lineno)
    if dropped:
        msg = f"{path}: dropped {len(dropped)} malformed line(s) {dropped[:5]}"
        warnings.warn(msg, stacklevel=3)
        repairs.append(msg)
    if not rows:
        raise TrialError(f"{path}: no rows of {ncol} numbers")
    return np.asarray(rows)


def _on_grid(path: Path, table: np.ndarray, repairs: list) -> tuple[int, np.ndarray]:
    """(first grid index, values on every grid step) with short gaps linearly interpolated."""
    k_float = table[:, 0] * RATE_HZ
    k = np.rint(k_float).astype(np.int64)
    off = np.abs(k_float - k)
    if (off > 0.25).any():
        i = int(np.argmax(off > 0.25))
        raise TrialError(f"{path}: time {table[i, 0]!r} is off the {1000 / RATE_HZ:g} ms grid")
    step = np.diff(k)
    if (step <= 0).any():
        i = int(np.argmax(step <= 0)) + 1
        raise TrialError(f"{path}: time {table[i, 0]!r} repeats or goes backwards")
    values = table[:, 1:]
    if (step == 1).all():
        return int(k[0]), values
    big = step.max() - 1
    if big > MAX_GAP_SAMPLES:
        i = int(np.argmax(step)) + 1
        raise TrialError(f"{path}: {big} samples missing before time {table[i, 0]!r} "
                         f"(at most {MAX_GAP_SAMPLES} are interpolated)")
    full = np.arange(k[0], k[-1] + 1)
    filled = np.column_stack([np.interp(full, k, values[:, j]) for j in range(values.shape[1])])
    msg = f"{path}: interpolated {len(full) - len(k)} missing sample(s)"
    warnings.warn(msg, stacklevel=3)
    repairs.append(msg)
    return int(k[0]), filled


def _short_signal_file(state: Path, time: float, line: int, spans: dict[Path, tuple[float, float]]) -> str | None:
    """When a state time lies outside some signal files but inside another: the message naming
    the files that end early (or start late) against the one that covers it."""
    half = 0.5 / RATE_HZ
    covers = {p: lo - half <= time <= hi + half for p, (lo, hi) in spans.items()}
    if all(covers.values()) or not any(covers.values()):
        return None
    other = next(p for p, c in covers.items() if c)
    short = ", ".join(f"{p} ({spans[p][0]:g} to {spans[p][1]:g} s)" for p, c in covers.items() if not c)
    return (f"{short}: does not reach {state.name}'s time {time!r} (line {line}), which {other.name} "
            f"({spans[other][0]:g} to {spans[other][1]:g} s) covers: the file is cut short")


def _read_state_times(path: Path, t: np.ndarray, spans: dict[Path, tuple[float, float]]) -> list[float]:
    text = path.read_text(encoding="utf-8", errors="replace")
    times = []
    for lineno, line in enumerate(text.splitlines(), 1):
        parts = line.split()
        if not parts:
            continue
        if len(parts) != 1:
            raise TrialError(f"{path}: garbled state file: line {lineno} holds {len(parts)} values, "
                             "expected one skill start time per line")
        try:
            times.append(float(parts[0]))
        except ValueError:
            raise TrialError(f"{path}: garbled state file: line {lineno} is not a time "
                             f"({parts[0][:30]!r})") from None
    half = 0.5 / RATE_HZ
    for i, s in enumerate(times):
        if not np.isfinite(s) or s < t[0] - half or s > t[-1] + half:
            short = np.isfinite(s) and _short_signal_file(path, s, i + 1, spans)
            if short:
                raise TrialError(short)
            raise TrialError(f"{path}: garbled state file: time {s!r} (line {i + 1}) is outside the "
                             f"recording ({t[0]:g} to {t[-1]:g} s)")
        if i and s < times[i - 1]:
            raise TrialError(f"{path}: garbled state file: time {s!r} (line {i + 1}) is before "
                             f"the previous one")
    return times


def read_hiro_trial(folder, outcome: str | None = None) -> Trial:
    """Read one HIRO trial folder. ``outcome`` defaults to the group folder's (success_*/failure_*)."""
    folder = Path(folder)
    if not (folder / TORQUES).is_file():
        raise TrialError(f"{folder}: no {TORQUES}, not a HIRO trial folder")
    if outcome is None:
        outcome = outcome_from_group(folder)
        if outcome is None:
            raise TrialError(f"{folder}: cannot tell the outcome from the group folder "
                             f"{folder.resolve().parent.name!r}: put the trial in a folder named success_* "
                             "or failure_*, as the HIRO recordings are (in Python: outcome=)")
    repairs: list[str] = []
    meta: dict = {"source_format": "hiro", "group": folder.resolve().parent.name}

    k0, wrench = _on_grid(folder / TORQUES, _parse_table(folder / TORQUES, 7, repairs), repairs)
    k1 = k0 + len(wrench)                   # grid span [k0, k1)
    spans = {folder / TORQUES: (k0 / RATE_HZ, (k1 - 1) / RATE_HZ)}
    if (folder / CARTPOS).is_file():
        p0, pose = _on_grid(folder / CARTPOS, _parse_table(folder / CARTPOS, 7, repairs), repairs)
        spans[folder / CARTPOS] = (p0 / RATE_HZ, (p0 + len(pose) - 1) / RATE_HZ)
        lo, hi = max(k0, p0), min(k1, p0 + len(pose))
        if hi <= lo:
            raise TrialError(f"{folder}: {TORQUES} and {CARTPOS} share no time span")
        meta["trimmed_samples"] = int(len(wrench) - (hi - lo))
        wrench = wrench[lo - k0:hi - k0]
        pose = pose[lo - p0:hi - p0]
        k0 = lo
        meta["pose_missing"] = False
    else:
        pose = np.full_like(wrench, np.nan)
        meta["pose_missing"] = True
    t = (k0 + np.arange(len(wrench))) / RATE_HZ

    skills: list[Segment] = []
    state = folder / STATE
    if not state.is_file():
        raise TrialError(f"{state}: file missing")
    times = _read_state_times(state, t, spans)
    meta["state_times"] = times
    if not times:
        meta["skills_missing"] = f"{STATE} is empty"
        warnings.warn(f"{state}: empty, the trial has no skill segments", stacklevel=2)
    else:
        # nearest sample: first index with t >= time - half a period
        idx = np.searchsorted(t, np.asarray(times) - 0.5 / RATE_HZ, side="left").tolist()
        bounds = idx[:len(SKILLS)] + ([idx[len(SKILLS)]] if len(idx) > len(SKILLS) else [len(t)])
        for i, name in enumerate(SKILLS[:min(len(SKILLS), len(idx))]):
            skills.append(Segment(name, int(bounds[i]), int(bounds[i + 1])))
        if len(times) > len(SKILLS):
            meta["extra_state_times"] = times[len(SKILLS):]
    if repairs:
        meta["repairs"] = repairs
    m = re.search(r"(\d{8})", folder.name)
    if m:
        meta["session"] = m.group(1)
    trial = Trial(name=folder.name, rate_hz=RATE_HZ, t=t, wrench=np.ascontiguousarray(wrench),
                  pose=np.ascontiguousarray(pose), skills=skills, outcome=outcome, anomaly=None,
                  meta=meta, source=folder)
    return trial.validate(where=str(folder))
