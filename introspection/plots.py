"""Figures and tables of the evaluation (matplotlib, Agg backend; files written atomically).

- ``plot_loglik_curves``: per skill, the cumulative log-likelihood curves of nominal (and anomalous)
  segments with the expected curve mu(t) and the band down to mu - threshold x sigma (Fig. 3), and
  below them the frame scores z(t) against the threshold.
- ``plot_roc``: ROC curves of several configurations on one plot (Fig. 4).
- ``plot_trial``: the wrench of a trial with its skills as coloured bands, the labelled anomaly
  onset and any alarm times.
- ``results_table``: a Markdown table like the paper's Table I from the evaluate/crossval JSON.
"""
from __future__ import annotations

from pathlib import Path
from typing import Mapping, Sequence

import matplotlib

matplotlib.use("Agg")
import matplotlib.colors  # noqa: E402
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from atomic_io import atomic_write  # noqa: E402
from introspection.skills.training_skills import task_order  # noqa: E402

SKILL_COLOURS = {"approach": "tab:blue", "align": "tab:orange", "insert": "tab:green",
                 "mate": "tab:purple", "recovering": "tab:gray"}
ONSET_COLOUR = "tab:red"
# the x, y and z lines of a wrench: none a skill band's colour or the onset's (an fz in the
# insert's green ran over the insert's band as if it were part of it)
AXIS_COLOURS = ("tab:brown", "tab:olive", "tab:cyan")
# other names' colours: the colour cycle without the skills' and the onset's, so that no band
# takes a skill's colour or the onset line's red
OTHER_COLOURS = [f"C{i}" for i in range(10) if matplotlib.colors.to_hex(f"C{i}") not in
                 {matplotlib.colors.to_hex(c) for c in (*SKILL_COLOURS.values(), ONSET_COLOUR)}]
# ROC curves of a few trials are steps that often coincide for a stretch: each configuration's
# own dashes and marker let the one drawn first show through the one drawn over it
ROC_LINESTYLES = ("-", "--", "-.", (0, (1, 1)))
ROC_MARKERS = ("o", "s", "D", "^")


def _save(fig, path) -> Path:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    with atomic_write(path, "wb") as fh:
        fig.savefig(fh, format=path.suffix[1:], dpi=110, bbox_inches="tight")
    plt.close(fig)
    return path


def _colour(name: str, i: int) -> str:
    return SKILL_COLOURS.get(name, OTHER_COLOURS[i % len(OTHER_COLOURS)])


def plot_loglik_curves(path, skills: Mapping[str, Mapping], rate_hz: float | None = None,
                       title: str | None = None) -> Path:
    """One column per skill. ``skills[name]`` holds ``curves`` (nominal cumulative log-likelihood
    curves), ``mu`` and ``sigma`` (the expected curve), ``threshold`` (the frame score above which
    a frame is anomalous: the library's `threshold_for(name)`, or the paper's k), optionally
    ``anomalous`` curves and, for a second row, ``scores`` and ``anomalous_scores`` (each curve's
    frame score z(t), `metrics.anomaly_score_curve`). The top row draws mu - threshold x sigma, the
    cumulative part of the decision; a windowed score (the library's `window_s`) alarms too, which
    only the frame-score row shows. The x axis is seconds since the skill started when ``rate_hz``
    is given, else frames; the expected curve is drawn as far as the longest curve."""
    if not skills:
        raise ValueError("plot_loglik_curves: no skills to plot")
    n = len(skills)
    with_scores = any("scores" in d for d in skills.values())
    # constrained: a panel's six-digit tick labels (a long mate's log-likelihood) would otherwise
    # be printed over its left neighbour
    fig, axes = plt.subplots(2 if with_scores else 1, n, figsize=(4.2 * n, 7.0 if with_scores else 3.6),
                             squeeze=False, layout="constrained")
    scale = 1.0 / rate_hz if rate_hz else 1.0
    xlabel = "time in skill (s)" if rate_hz else "frames in skill"
    for i, (name, d) in enumerate(skills.items()):
        colour, tau = _colour(name, i), float(d["threshold"])
        ax = axes[0][i]
        drawn = [np.asarray(c, float) for key in ("curves", "anomalous") for c in d.get(key, [])]
        # past the longest curve drawn the expected curve compares nothing (a training mate of
        # 62 s beside held-out ones of 17 s would squeeze them into a corner)
        end = max((len(c) for c in drawn), default=len(d["mu"]))
        mu = np.asarray(d["mu"], float)[:end]
        sigma = np.asarray(d["sigma"], float)[:end]
        x = np.arange(len(mu)) * scale
        shown = [mu]
        for key, grey in (("curves", True), ("anomalous", False)):
            for j, c in enumerate(d.get(key, [])):
                c = np.asarray(c, float)
                shown.append(c)
                ax.plot(np.arange(len(c)) * scale, c, color="0.55" if grey else "tab:red", lw=0.7 if grey else 0.9,
                        label=(("nominal" if grey else "anomalous") if j == 0 else None))
        line = mu - tau * sigma
        # the axes follow the curves: a calibrated threshold can lie far below every nominal curve
        low, high = min(float(np.min(c)) for c in shown), max(float(np.max(c)) for c in shown)
        pad = 0.05 * (high - low or 1.0)
        # the legend says where the line is when it leaves the panel: a band that widens from
        # sigma's floor at the skill's start drops out of it after a few frames
        below = line < low - pad
        where = " (below the panel)" if below.all() else " (partly below the panel)" if below.any() else ""
        ax.fill_between(x, line, mu, color=colour, alpha=0.2)
        ax.plot(x, mu, color=colour, lw=2, label="expected mu(t)")
        ax.plot(x, line, color=colour, lw=1, ls="--", label=f"mu - {tau:.3g} sigma{where}")
        ax.set_ylim(low - pad, high + pad)
        ax.set_title(name)
        ax.set_xlabel(xlabel)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7, loc="best")   # curves rise (the simulated world) or fall (HIRO)
        if with_scores:
            ax = axes[1][i]
            # the scale before the curves: set after them, autoscaling's margin was a linear one,
            # a decade of empty axis below the scores when the largest is in the hundreds
            ax.set_yscale("symlog", linthresh=1.0)
            for key, grey in (("scores", True), ("anomalous_scores", False)):
                for j, z in enumerate(d.get(key, [])):
                    z = np.asarray(z, float)
                    ax.plot(np.arange(len(z)) * scale, z, color="0.55" if grey else "tab:red",
                            lw=0.7 if grey else 0.9, label=(("nominal" if grey else "anomalous") if j == 0 else None))
            ax.axhline(tau, color=colour, lw=1, ls="--", label=f"threshold {tau:.3g}")
            if tau > 0:   # a decade of headroom: at the top edge the line hid in the frame and legend
                ax.set_ylim(top=max(ax.get_ylim()[1], 10 * tau))
            ax.set_xlabel(xlabel)
            ax.grid(alpha=0.3)
            ax.legend(fontsize=7, loc="best")
    axes[0][0].set_ylabel("cumulative log-likelihood (nats)")
    if with_scores:
        axes[1][0].set_ylabel("frame score z(t)")
    if title:
        fig.suptitle(title)
    return _save(fig, path)


def plot_roc(path, rocs: Mapping[str, Mapping], title: str = "Anomaly detection ROC") -> Path:
    """``rocs[config] = {"roc": [[fpr, tpr], ...], "auc": float}`` (the evaluate JSON's ``anomaly``),
    optionally with ``operating_point``: [fpr, tpr] of the trials the library flags at its
    threshold (its `alarms`), marked on the curve."""
    if not rocs:
        raise ValueError("plot_roc: no ROC curves")
    fig, ax = plt.subplots(figsize=(4.8, 4.6))
    for i, (name, d) in enumerate(rocs.items()):
        pts = np.asarray(d["roc"], float)
        if pts.ndim != 2 or pts.shape[1] != 2:
            raise ValueError(f"plot_roc: {name!r} roc must be a list of [fpr, tpr] pairs")
        ax.plot(pts[:, 0], pts[:, 1], lw=1.6, color=f"C{i % 10}", drawstyle="default",
                ls=ROC_LINESTYLES[i % len(ROC_LINESTYLES)], label=f"{name} (AUC {d['auc']:.3f})")
        if d.get("operating_point") is not None:
            fpr, tpr = d["operating_point"]
            ax.plot([fpr], [tpr], ROC_MARKERS[i % len(ROC_MARKERS)], color=f"C{i % 10}", ms=7,
                    mfc="none", mew=1.6,
                    label=f"flagged at its threshold: FPR {fpr:.2f}, TPR {tpr:.2f}")
    ax.plot([0, 1], [0, 1], color="0.6", ls=":", lw=1)
    ax.set_xlim(-0.01, 1.01)
    ax.set_ylim(-0.01, 1.01)
    ax.set_xlabel("false positive rate")
    ax.set_ylabel("true positive rate")
    ax.set_title(title)
    ax.legend(fontsize=7, loc="lower right")
    ax.grid(alpha=0.3)
    return _save(fig, path)


def plot_trial(path, trial, alarms_s: Sequence[float] = (), title: str | None = None) -> Path:
    """Forces and torques of ``trial`` over time with skill bands, anomaly onset and alarms, in
    seconds from its first sample (as the onset and the alarms count them, whatever clock `t` is on)."""
    fig, (axf, axm) = plt.subplots(2, 1, figsize=(9, 5), sharex=True)
    t = trial.t - trial.t[0] if len(trial.t) else trial.t
    for j, (colour, force, torque) in enumerate(zip(AXIS_COLOURS, ("fx", "fy", "fz"), ("mx", "my", "mz"))):
        axf.plot(t, trial.wrench[:, j], lw=0.8, color=colour, label=force)
        axm.plot(t, trial.wrench[:, 3 + j], lw=0.8, color=colour, label=torque)
    names = list(dict.fromkeys(trial.skill_names))
    for i, s in enumerate(trial.skills):
        if len(s) == 0:
            continue
        t0 = t[s.start]
        t1 = t[s.end] if s.end < len(t) else t[-1]
        for ax in (axf, axm):
            ax.axvspan(t0, t1, color=_colour(s.name, names.index(s.name)), alpha=0.12, lw=0)
        # staggered so the names of short neighbouring skills do not overlap
        axf.text(t0, 1.01 + 0.07 * (i % 2), s.name, transform=axf.get_xaxis_transform(), fontsize=7,
                 va="bottom", color=_colour(s.name, names.index(s.name)))
    if trial.anomaly and trial.anomaly.get("onset_s") is not None:
        for ax in (axf, axm):
            ax.axvline(trial.anomaly["onset_s"], color=ONSET_COLOUR, lw=1.5,
                       label=f"anomaly: {trial.anomaly['kind']}" if ax is axf else None)
    for i, a in enumerate(alarms_s):
        for ax in (axf, axm):
            ax.axvline(a, color="black", ls="--", lw=1, label="alarm" if i == 0 and ax is axf else None)
    axf.set_ylabel("force (N)")
    axm.set_ylabel("torque (N m)")
    axm.set_xlabel("time (s)")
    # beside the axes: inside, a legend hid the contact forces' peaks near the end of the task
    for ax in (axf, axm):
        ax.legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.01, 1.0), borderaxespad=0)
    fig.suptitle(title or f"{trial.name} ({trial.outcome})", y=1.03)
    return _save(fig, path)


def _paper_row(acc, dt) -> dict:
    skills = {s: {"accuracy": a / 100, "decision_time_pct": d, "n": 20}
              for s, a, d in zip(("approach", "align", "insert", "mate"), acc, dt)}
    return {"skills": skills, "overall_accuracy": sum(acc) / 400}


# Table I of the paper (leave-one-out, 44 nominal trials), in the evaluate JSON schema, to print
# beside our results: ``results_table(ours, reference=PAPER_TABLE_I)``. The paper gives no AUC values.
PAPER_TABLE_I = {
    "paper: shdp-hmm-wrench": _paper_row((80, 100, 0, 100), (27.53, 1.20, 98.60, 8.13)),
    "paper: shdp-hmm-wrench-pose": _paper_row((85, 90, 60, 100), (18.42, 3.26, 10.70, 7.26)),
    "paper: shdp-var1-wrench": _paper_row((100, 100, 70, 100), (1.42, 1.20, 10.60, 1.34)),
    "paper: shdp-var1-wrench-pose": _paper_row((100, 100, 90, 100), (16.73, 1.20, 10.60, 1.34)),
    "paper: shdp-var2-wrench": _paper_row((100, 100, 80, 100), (1.42, 1.20, 10.70, 1.48)),
    "paper: shdp-var2-wrench-pose": _paper_row((100, 100, 95, 100), (1.42, 1.20, 10.64, 1.53)),
}


def _pct(x) -> str:
    return "n/a" if x is None else f"{100 * x:.1f}"


def _row(name: str, res: Mapping, skills: Sequence[str]) -> str:
    cells = [name]
    per = res.get("skills", {})
    for s in skills:
        r = per.get(s)
        if not r:
            cells.append("n/a")
            continue
        dt = r.get("decision_time_pct")
        cells.append(f"{_pct(r.get('accuracy'))} ({'n/a' if dt is None else f'{dt:.2f}'})")
    overall = res.get("overall_accuracy")
    cells.append("n/a" if overall is None else f"{100 * overall:.2f}")
    an = res.get("anomaly")
    cells.append("n/a" if not an or an.get("auc") is None else f"{an['auc']:.3f}")
    return "| " + " | ".join(cells) + " |"


def results_table(result: Mapping, skills: Sequence[str] | None = None,
                  reference: Mapping[str, Mapping] | None = None) -> str:
    """Markdown: one row per configuration (``result["configs"]``) or one row for an evaluate
    result; cells are accuracy % (decision time % of the skill). ``reference`` maps more row names
    to results of the same schema (for example the paper's numbers) appended below."""
    configs = dict(result["configs"]) if "configs" in result else {"result": result}
    if reference:
        configs.update(reference)
    if skills is None:
        skills = task_order([list(r.get("skills", {})) for r in configs.values()])
    head = ["configuration"] + [f"{s} acc % (decision %)" for s in skills] + ["overall acc %", "AUC"]
    lines = ["| " + " | ".join(head) + " |", "|" + "|".join(["---"] * len(head)) + "|"]
    lines += [_row(name, res, skills) for name, res in configs.items()]
    return "\n".join(lines) + "\n"


def confusion_matrix_plot(path, counts, rows: Sequence[str], columns: Sequence[str], title: str) -> Path:
    """A confusion matrix of counts (true classes as rows, called classes as columns), annotated."""
    counts = np.asarray(counts, dtype=float)
    fig, ax = plt.subplots(figsize=(1.2 * len(columns) + 2.5, 0.7 * len(rows) + 2.0))
    shares = counts / np.maximum(counts.sum(axis=1, keepdims=True), 1)
    ax.imshow(shares, cmap="Blues", vmin=0, vmax=1)
    for i in range(len(rows)):
        for j in range(len(columns)):
            ax.text(j, i, f"{int(counts[i, j])}", ha="center", va="center",
                    color="white" if shares[i, j] > 0.6 else "black")
    ax.set_xticks(range(len(columns)), columns, rotation=30, ha="right")
    ax.set_yticks(range(len(rows)), rows)
    ax.set_xlabel("called")
    ax.set_ylabel("true kind")
    ax.set_title(title)
    return _save(fig, path)
