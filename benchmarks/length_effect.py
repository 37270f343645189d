"""A trial's anomaly statistic against its recording's length, nominal and anomalous trials apart,
from `introspect crossval` JSON files (one panel each): how much of an AUC over whole recordings
is the recordings' lengths.

    python benchmarks/length_effect.py OUT.png CV_JSON... --nominal DIR... --anomalous DIR...
        [--config NAME] [--skip-bad]

CV_JSON: crossval `--json` files of the same trials (for instance the README's 2016 command with
and without `--window 0`); --nominal / --anomalous: the trial folders they were run on, read for
each trial's recorded duration. Prints per trial its duration and statistic in each file, then
per file the AUC and the rank correlation (Spearman) of statistic and duration within each side.
"""
from __future__ import annotations

import argparse
import json
import warnings
from pathlib import Path

import numpy as np
from scipy.stats import spearmanr

from introspection.datasets import TrialError, load_trials
from introspection.evaluation.metrics import roc_auc


def durations(folders, skip_bad: bool) -> dict[str, float]:
    """Recorded seconds of every trial under `folders`, by trial name."""
    out = {}
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        for folder in folders:
            try:
                trials = load_trials(folder, skip_bad=skip_bad)
            except TrialError as exc:
                raise SystemExit(f"{exc} (--skip-bad skips such trials)") from None
            for trial in trials:
                out[trial.name] = len(trial) / trial.rate_hz
    return out


def panel_data(path: Path, config: str | None):
    """(label, scores {"nominal": {...}, "anomalous": {...}}, alarms or None) of one crossval JSON."""
    doc = json.loads(path.read_text())
    configs = doc["configs"]
    name = config or next(iter(configs))
    if name not in configs:
        raise SystemExit(f"{path}: no configuration {name!r} (it holds {', '.join(configs)})")
    entry = configs[name]
    if not all(entry.get("scores", {}).get(side) for side in ("nominal", "anomalous")):
        raise SystemExit(f"{path}: {name} holds no scores of nominal and anomalous trials both "
                         "(run crossval with --anomalous)")
    window = doc.get("settings", {}).get("window_s")
    label = f"{name}, window {window:g} s" if window is not None else f"{path.stem}: {name}"
    return label, entry["scores"], entry.get("alarms")


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("out", type=Path, help="PNG to write")
    parser.add_argument("runs", type=Path, nargs="+", help="introspect crossval --json files")
    parser.add_argument("--nominal", type=Path, nargs="+", required=True)
    parser.add_argument("--anomalous", type=Path, nargs="+", required=True)
    parser.add_argument("--config", help="configuration to show (default: each file's first)")
    parser.add_argument("--skip-bad", action="store_true", help="skip trials the loader rejects")
    args = parser.parse_args()

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    panels = [panel_data(p, args.config) for p in args.runs]
    seconds = durations(args.nominal + args.anomalous, args.skip_bad)
    names = sorted({n for _, s, _ in panels for by_trial in s.values() for n in by_trial})
    missing = [n for n in names if n not in seconds]
    if missing:
        raise SystemExit(f"no recording found for {', '.join(missing)}: pass its folder")

    print(f"{'trial':>28} {'seconds':>8} " + " ".join(f"{i + 1:>10}" for i in range(len(panels))))
    for side in ("nominal", "anomalous"):
        for n in sorted({n for _, s, _ in panels for n in s[side]}):
            row = [s[side].get(n, np.nan) for _, s, _ in panels]
            print(f"{n:>28} {seconds[n]:8.1f} " + " ".join(f"{v:10.2f}" for v in row))

    fig, axes = plt.subplots(1, len(panels), figsize=(5.2 * len(panels), 4.2), squeeze=False,
                             sharey=True)
    for i, ((label, scores, alarms), ax) in enumerate(zip(panels, axes[0])):
        finite = {side: {n: v for n, v in scores[side].items() if np.isfinite(v)} for side in scores}
        auc = roc_auc(list(finite["nominal"].values()), list(finite["anomalous"].values()))["auc"]
        rho = {side: spearmanr([seconds[n] for n in d], list(d.values())).correlation
               for side, d in finite.items() if len(d) > 2}
        print(f"{i + 1}: {label}: AUC {auc:.3f}; rank correlation of statistic and length: "
              + ", ".join(f"{side} {r:+.2f}" for side, r in rho.items()))
        # the scales before the points: set after them, the axes kept the margins autoscaling had
        # given in linear terms (the top points' circles cut by the frame, an empty band below 0)
        ax.set_xscale("log")
        ax.set_yscale("symlog", linthresh=1.0)
        flagged = []
        for side, marker, colour in (("nominal", "o", "tab:blue"), ("anomalous", "^", "tab:red")):
            d = finite[side]
            ax.scatter([seconds[n] for n in d], list(d.values()), marker=marker, color=colour,
                       label=side, zorder=3)
            flagged += [(seconds[n], v) for n, v in d.items() if alarms and alarms[side].get(n)]
        if flagged:
            ax.scatter(*zip(*flagged), s=150, facecolors="none", edgecolors="black", zorder=2,
                       label="flagged at the operating point")
        ax.set_xlabel("recorded duration (s)")
        ax.set_title(f"{label}\nAUC {auc:.3f}", fontsize=9)
        ax.grid(alpha=0.3)
    axes[0][0].set_ylabel("trial statistic (crossval scores)")
    axes[0][0].legend(fontsize=8)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(args.out, dpi=110, bbox_inches="tight")
    print(f"written to {args.out}")


if __name__ == "__main__":
    main()
