"""How close the simulated world is to the real one: seven statistics of nominal trials, simulated
beside the HIRO 2012 recordings, for each of HIRO's two 2012 protocols.

    python benchmarks/realism.py [--trials 8] [--seed 0] [--hiro DIR] [--json OUT] [--stiff-insert]

Simulated: `--trials` nominal trials of each protocol (`introspect simulate --protocol 1|2`: the
executor, controller and guard on the world drawn from its tolerances, seeds seed .. seed + n - 1),
200 Hz (`--stiff-insert`: the insert held at its lateral position, the default before it complied
sideways). Real: `success_2012` under DIR (default ../shared/data/hiro beside the checkout); a trial
whose align lasts one sample is of the second protocol (S-22 on), the others of the first. The
statistics are those of `sim_drivers.realism`. Printed per statistic: the simulated median, the
HIRO range of the same protocol, and whether the median of all simulated trials lies within
[0.67 x the smallest, 1.5 x the largest] value of all HIRO 2012 trials; then the median skill
durations. The exit status is 0 when every statistic is within, 1 otherwise, 2 on bad input.
"""
from __future__ import annotations

import argparse
import json
import sys
import tempfile
import warnings
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
from introspection.commands.sim_trials import run_sim_trial  # noqa: E402
from introspection.datasets import load_trials  # noqa: E402
from sim_drivers.realism import LABELS, STATISTICS, WALL_CONTACT_N, skill_bounds, trial_statistics  # noqa: E402

SKILLS = ("approach", "align", "insert", "mate")
LOW, HIGH = 0.67, 1.5


def default_hiro() -> Path:
    return Path(__file__).resolve().parents[1].parent / "shared" / "data" / "hiro"


def measure(trial) -> tuple[dict, dict]:
    """(statistics, skill durations in s) of one loaded trial."""
    bounds = skill_bounds(trial.skills)
    durations = {name: (e - s) / trial.rate_hz for name, (s, e) in bounds.items()}
    return trial_statistics(trial.wrench, trial.rate_hz, bounds), durations


def simulated(protocol: int, n: int, seed: int, task_options: dict) -> list[tuple[dict, dict]]:
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for i in range(n):
            folder = Path(tmp) / f"{i:04d}"
            result, _ = run_sim_trial(None, seed + i, 200.0, out=folder, protocol=protocol,
                                      task_options=task_options)
            if result.outcome != "success":
                raise RuntimeError(f"simulated nominal trial (protocol {protocol}, seed {seed + i}) "
                                   f"did not succeed: {result.reason}")
            rows.append(measure(load_trials(folder)[0]))
    return rows


def hiro(root: Path) -> dict[int, list[tuple[dict, dict]]]:
    folder = root / "success_2012"
    if not folder.is_dir():
        raise FileNotFoundError(f"HIRO 2012 recordings not found: {folder} (use --hiro DIR)")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        trials = load_trials(folder)
    out = {1: [], 2: []}
    for t in trials:
        align = t.segments("align")
        protocol = 2 if align and len(align[0]) <= 1 else 1
        out[protocol].append(measure(t))
    return out


def _median(rows, key, part=0):
    return float(np.median([r[part][key] for r in rows if key in r[part]]))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--trials", type=int, default=8, help="simulated nominal trials per protocol")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--hiro", type=Path, default=default_hiro(), help="folder holding success_2012")
    ap.add_argument("--json", type=Path, help="write the figures as JSON")
    ap.add_argument("--stiff-insert", action="store_true",
                    help="the insert holds its lateral position (SnapAssembly(insert_compliance=False)) "
                         "instead of complying sideways")
    args = ap.parse_args(argv)
    if args.trials < 1:
        print(f"realism: --trials must be >= 1, got {args.trials}", file=sys.stderr)
        return 2
    try:
        real = hiro(args.hiro)
    except (FileNotFoundError, ValueError) as e:
        print(f"realism: {e}", file=sys.stderr)
        return 2
    task_options = {"insert_compliance": not args.stiff_insert}
    sim = {p: simulated(p, args.trials, args.seed, task_options) for p in (1, 2)}
    all_sim = sim[1] + sim[2]
    all_real = real[1] + real[2]
    insert = "stiff" if args.stiff_insert else "complying sideways"
    print(f"simulated: {args.trials} nominal trials per protocol (seeds {args.seed}.."
          f"{args.seed + args.trials - 1}, insert {insert}); HIRO 2012: {len(real[1])} trials of protocol 1, "
          f"{len(real[2])} of protocol 2")
    head = (f"{'statistic':<15} {'sim P1':>8} {'HIRO P1':>15} {'sim P2':>8} {'HIRO P2':>15} "
            f"{'sim all':>8} {'target (HIRO 2012)':>20}  within")
    print(head)
    report, ok_all = {"statistics": {}, "durations": {}}, True
    for key in STATISTICS:
        lo = min(r[0][key] for r in all_real)
        hi = max(r[0][key] for r in all_real)
        med = _median(all_sim, key)
        ok = LOW * lo <= med <= HIGH * hi
        ok_all &= ok
        cells = []
        for p in (1, 2):
            vals = [r[0][key] for r in real[p]]
            cells.append((_median(sim[p], key), min(vals), max(vals)))
        print(f"{key:<15} " + " ".join(f"{m:8.3f} {a:7.3f}..{b:<7.3f}" for m, a, b in cells)
              + f" {med:8.3f} {LOW * lo:9.3f}..{HIGH * hi:<9.3f}  {'yes' if ok else 'NO'}")
        report["statistics"][key] = {
            "label": LABELS[key], "sim_median": med, "hiro_min": lo, "hiro_max": hi, "within": ok,
            "protocols": {str(p): {"sim_median": c[0], "hiro_min": c[1], "hiro_max": c[2]}
                          for p, c in zip((1, 2), cells)}}
    print("median skill durations [s]:")
    for p in (1, 2):
        s = ", ".join(f"{n} {_median(sim[p], n, 1):.2f} / {_median(real[p], n, 1):.2f}" for n in SKILLS)
        print(f"  protocol {p} (sim / HIRO): {s}")
        report["durations"][str(p)] = {n: {"sim": _median(sim[p], n, 1), "hiro": _median(real[p], n, 1)}
                                       for n in SKILLS}
    # protocol 1's insert is two-humped in lateral force in the simulated world (WALL_CONTACT_N);
    # protocol 2's rotating insert carries more everywhere
    walls = {name: sum(r[0]["insert_lateral"] > WALL_CONTACT_N for r in rows)
             for name, rows in (("sim", sim[1]), ("hiro", real[1]))}
    print(f"protocol 1 inserts with a lateral force spread above {WALL_CONTACT_N:g} N: "
          f"simulated {walls['sim']} of {len(sim[1])}, HIRO {walls['hiro']} of {len(real[1])}")
    report["p1_inserts_above_wall_n"] = {"threshold_n": WALL_CONTACT_N, "sim": walls["sim"],
                                         "sim_trials": len(sim[1]), "hiro": walls["hiro"],
                                         "hiro_trials": len(real[1])}
    print("every statistic within its target" if ok_all else "some statistics are outside their target")
    if args.json:
        args.json.write_text(json.dumps(report, indent=1) + "\n", encoding="utf-8")
    return 0 if ok_all else 1


if __name__ == "__main__":
    raise SystemExit(main())
