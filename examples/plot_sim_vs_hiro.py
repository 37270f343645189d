"""Plot a simulated nominal trial beside a real HIRO 2012 trial (wrench, pose, skill boundaries).

    python examples/plot_sim_vs_hiro.py [--seed S] [--trial 20121127-HIROSA-S-01] [--out FILE.png]

The HIRO recordings are looked up in ../shared/data/hiro beside the checkout, or in the folder
named by INTROSPECTION_HIRO_DATA. The simulated wrench is the sensor reading tared at the start
pose (so the tool's weight shows when the tool rotates, as gravity is not compensated here).
"""
from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
from atomic_io import atomic_write  # noqa: E402
from sim_drivers.scenario import Scenario  # noqa: E402
from sim_drivers.scripted import run_scripted_trial  # noqa: E402


def hiro_root() -> Path:
    env = os.environ.get("INTROSPECTION_HIRO_DATA")
    return Path(env) if env else Path(__file__).resolve().parents[1].parent / "shared" / "data" / "hiro"


def load_hiro(folder: Path):
    for name in ("R_Torques.dat", "R_CartPos.dat", "R_State.dat"):
        if not (folder / name).is_file():
            raise SystemExit(f"{folder}: missing {name}")
    wr = np.loadtxt(folder / "R_Torques.dat")
    pose = np.loadtxt(folder / "R_CartPos.dat")
    starts = np.atleast_1d(np.loadtxt(folder / "R_State.dat"))
    return wr, pose, starts


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--trial", default="20121127-HIROSA-S-01")
    ap.add_argument("--out", default="sim_vs_hiro.png")
    args = ap.parse_args(argv)
    folder = hiro_root() / "success_2012" / args.trial
    if not folder.is_dir():
        raise SystemExit(f"HIRO trial not found: {folder} (set INTROSPECTION_HIRO_DATA)")
    wr, pose, starts = load_hiro(folder)
    sim = run_scripted_trial(Scenario(), seed=args.seed, rate_hz=200)

    fig, ax = plt.subplots(3, 2, figsize=(14, 9), sharex="col")
    panels = [("HIRO " + args.trial, wr[:, 0], wr[:, 1:], pose[:, 0], pose[:, 1:], starts),
              (f"simulated nominal (seed {args.seed})", sim["t"], sim["wrench"], sim["t"],
               sim["pose"], [sim["t"][min(s["start"], len(sim["t"]) - 1)] for s in sim["skills"]])]
    for col, (title, t, w, tp, p, bounds) in enumerate(panels):
        for i, n in enumerate(("Fx", "Fy", "Fz")):
            ax[0, col].plot(t, w[:, i], label=n)
        for i, n in enumerate(("Mx", "My", "Mz")):
            ax[1, col].plot(t, w[:, 3 + i], label=n)
        for i, n in enumerate(("x", "y", "z")):
            ax[2, col].plot(tp, p[:, i] - p[0, i], label=f"{n} - {n}0")
        ax[0, col].set_title(title)
        ax[0, col].set_ylabel("force [N]")
        ax[1, col].set_ylabel("torque [N m]")
        ax[2, col].set_ylabel("position [m]")
        ax[2, col].set_xlabel("time [s]")
        for a in ax[:, col]:
            for b in bounds:
                a.axvline(b, color="k", ls="--", lw=0.8)
            a.legend(loc="upper left", fontsize=8)
    fig.tight_layout()
    out = Path(args.out)
    with atomic_write(out, "wb") as fh:
        fig.savefig(fh, format=out.suffix[1:], dpi=80)
    print(f"wrote {out}; simulated skills: "
          + ", ".join(f"{s['name']} {sim['t'][s['start']]:.2f} s" for s in sim["skills"])
          + f"; peak Fz {sim['wrench'][:, 2].max():.1f} N (HIRO {wr[:, 3].max():.1f} N)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
