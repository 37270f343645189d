"""How a nominal snap-assembly trial looks in numbers: seven statistics of its wrench, measured per
trial from the wrench and the skill starts, to set simulated trials beside real ones.

    stats = trial_statistics(wrench, rate_hz, {"approach": (0, 1414), "insert": (...), "mate": (...)})

`wrench` is (T, 6) fx fy fz mx my mz in the sensor frame; skills map a name to (start, end) sample
indices (end exclusive; approach, insert and mate are needed, align is not used). The statistics
(names are the keys of the result):

- free_noise: free-motion force noise, the mean over Fx, Fy, Fz of the sd of each one in the
  first 60 % of the approach (before any contact) [N];
- mate_spread: sd of Fz from 0.5 s into the mate to its end [N];
- lateral_axial: hypot(sd Fx, sd Fy) / sd Fz over the same window;
- mate_level: abs(mean Fz) over that window [N];
- torque_ratio: hypot(sd Mx, sd Mz) / sd My over that window;
- insert_peak: the largest abs(Fz) in the insertion [N];
- insert_lateral: hypot(sd Fx, sd Fy) over the insertion [N].
"""
from __future__ import annotations

import numpy as np

STATISTICS = ("free_noise", "mate_spread", "lateral_axial", "mate_level", "torque_ratio",
              "insert_peak", "insert_lateral")
LABELS = {
    "free_noise": "free-motion force noise, sd in the first 60% of the approach [N]",
    "mate_spread": "mating force spread, sd of Fz from 0.5 s into the mate [N]",
    "lateral_axial": "lateral / axial spread in the mate, hypot(sd Fx, sd Fy) / sd Fz",
    "mate_level": "mating force level, abs(mean Fz) from 0.5 s into the mate [N]",
    "torque_ratio": "off-axis torque spread in the mate, hypot(sd Mx, sd Mz) / sd My",
    "insert_peak": "insertion peak abs(Fz) [N]",
    "insert_lateral": "lateral force spread in the insertion, hypot(sd Fx, sd Fy) [N]",
}
MATE_SKIP_S = 0.5
# N: a protocol 1 insert whose insert_lateral exceeds this has a hook pressed on its slot wall
# (the female part's offset and the part's own lateral error past the capture); the others push
# straight down, their beams' lateral forces cancelling front against back
WALL_CONTACT_N = 2.5


def trial_statistics(wrench, rate_hz: float, skills: dict) -> dict:
    """The seven statistics of one trial (see the module docstring); raises ValueError naming a
    missing skill or a window too short to measure."""
    w = np.asarray(wrench, float)
    if w.ndim != 2 or w.shape[1] < 6:
        raise ValueError(f"trial_statistics: wrench must be (T, 6), got shape {w.shape}")
    for name in ("approach", "insert", "mate"):
        if name not in skills:
            raise ValueError(f"trial_statistics: the trial has no {name!r} skill")
    a0, a1 = skills["approach"]
    free = w[a0:a0 + int(0.6 * (a1 - a0))]
    m0, m1 = skills["mate"]
    m0 += int(round(MATE_SKIP_S * rate_hz))
    mate = w[m0:m1]
    i0, i1 = skills["insert"]
    if len(free) < 10:
        raise ValueError(f"trial_statistics: approach too short ({a1 - a0} samples)")
    if len(mate) < 10:
        raise ValueError(f"trial_statistics: mate too short past {MATE_SKIP_S} s "
                         f"({skills['mate'][1] - skills['mate'][0]} samples)")
    if i1 <= i0:
        raise ValueError("trial_statistics: empty insert skill")
    sd = mate.std(axis=0)
    return {
        "free_noise": float(free[:, :3].std(axis=0).mean()),
        "mate_spread": float(sd[2]),
        "lateral_axial": float(np.hypot(sd[0], sd[1]) / sd[2]),
        "mate_level": float(abs(mate[:, 2].mean())),
        "torque_ratio": float(np.hypot(sd[3], sd[5]) / sd[4]),
        "insert_peak": float(np.max(np.abs(w[i0:i1, 2]))),
        "insert_lateral": lateral_spread(w[i0:i1]),
    }


def lateral_spread(wrench) -> float:
    """hypot(sd Fx, sd Fy) [N] of a stretch of wrench samples (T, 6): `insert_lateral` of an insert."""
    return float(np.hypot(*np.asarray(wrench, float)[:, :2].std(axis=0)))


def skill_bounds(segments) -> dict:
    """{name: (start, end)} from segments with name/start/end (attributes or keys); a skill that
    ran more than once (a retry) keeps its last run."""
    out = {}
    for s in segments:
        if isinstance(s, dict):
            out[s["name"]] = (int(s["start"]), int(s["end"]))
        else:
            out[s.name] = (int(s.start), int(s.end))
    return out
