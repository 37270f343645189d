"""Plot a simulated nominal trial beside a real HIRO 2012 trial of the same protocol (wrench, pose,
skill boundaries).

    python examples/plot_sim_vs_hiro.py [--protocol 1|2] [--seed S] [--trial NAME] [--out FILE.png]

The simulated trial is what `introspect simulate --protocol P` records (the executor on the world
drawn from its tolerances with seed S), its wrench tared at the start pose (the tool's weight
shows when the tool rotates). The HIRO trial defaults to S-01 (protocol 1) or S-25 (protocol 2);
the recordings are looked up in ../shared/data/hiro beside the checkout, or in the folder named
by INTROSPECTION_HIRO_DATA.
"""
from __future__ import annotations

import argparse
import os
import sys
import tempfile
import warnings
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
from atomic_io import atomic_write  # noqa: E402
from introspection.commands.sim_trials import run_sim_trial  # noqa: E402
from introspection.datasets import load_trials  # noqa: E402

DEFAULT_TRIALS = {1: "20121127-HIROSA-S-01", 2: "20121127-HIROSA-S-25"}


def hiro_root() -> Path:
    env = os.environ.get("INTROSPECTION_HIRO_DATA")
    return Path(env) if env else Path(__file__).resolve().parents[1].parent / "shared" / "data" / "hiro"


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--protocol", type=int, default=1, choices=(1, 2))
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--trial", help="HIRO trial folder name (default: one of the protocol)")
    ap.add_argument("--out", default="sim_vs_hiro.png")
    args = ap.parse_args(argv)
    name = args.trial or DEFAULT_TRIALS[args.protocol]
    folder = hiro_root() / "success_2012" / name
    if not folder.is_dir():
        raise SystemExit(f"HIRO trial not found: {folder} (set INTROSPECTION_HIRO_DATA)")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        real = load_trials(folder)[0]
    with tempfile.TemporaryDirectory() as tmp:
        run_sim_trial(None, args.seed, 200.0, out=Path(tmp) / "t", protocol=args.protocol)
        sim = load_trials(Path(tmp) / "t")[0]

    fig, ax = plt.subplots(3, 2, figsize=(14, 9), sharex="col")
    panels = [(f"HIRO {name}", real),
              (f"simulated nominal, protocol {args.protocol} (seed {args.seed})", sim)]
    for col, (title, trial) in enumerate(panels):
        t, w, p = trial.t - trial.t[0], trial.wrench, trial.pose
        for i, n in enumerate(("Fx", "Fy", "Fz")):
            ax[0, col].plot(t, w[:, i], label=n, lw=0.8)
        for i, n in enumerate(("Mx", "My", "Mz")):
            ax[1, col].plot(t, w[:, 3 + i], label=n, lw=0.8)
        for i, n in enumerate(("x", "y", "z")):
            ax[2, col].plot(t, p[:, i] - p[0, i], label=f"{n} - {n}0", lw=0.8)
        ax[0, col].set_ylabel("force [N]")
        ax[1, col].set_ylabel("torque [N m]")
        ax[2, col].set_ylabel("position [m]")
        ax[2, col].set_xlabel("time [s]")
        for a in ax[:, col]:
            for s in trial.skills:
                a.axvline(t[min(s.start, len(t) - 1)], color="k", ls="--", lw=0.8)
            a.legend(loc="upper left", fontsize=8)
        # which skill each boundary starts, staggered: protocol 2's align lasts one frame, so its
        # name and the insert's fall on the same line
        for i, s in enumerate(trial.skills):
            ax[0, col].text(t[min(s.start, len(t) - 1)], 1.01 + 0.07 * (i % 2), s.name, fontsize=8,
                            transform=ax[0, col].get_xaxis_transform(), va="bottom")
        ax[0, col].set_title(title, pad=26)
    fig.tight_layout()
    out = Path(args.out)
    with atomic_write(out, "wb") as fh:
        fig.savefig(fh, format=out.suffix[1:], dpi=80)
    print(f"wrote {out}; simulated skills: "
          + ", ".join(f"{s.name} {sim.t[s.start] - sim.t[0]:.2f} s" for s in sim.skills)
          + f"; peak Fz {sim.wrench[:, 2].max():.1f} N (HIRO {real.wrench[:, 2].max():.1f} N)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
