"""`introspect label`: write a recorded trial's anomaly kind and onset into its trial.json."""
from __future__ import annotations

import argparse
from pathlib import Path

from introspection.datasets.labels import label_trial


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("trial", type=Path, metavar="TRIAL", help="a trial folder in the project's format")
    parser.add_argument("--kind", required=True, help="the anomaly's kind (a name of your choosing)")
    parser.add_argument("--onset", type=float, required=True, metavar="S",
                        help="when it began, in seconds from the trial's first sample")


def run(args) -> int:
    label = label_trial(args.trial, args.kind, args.onset)
    print(f"{args.trial}: anomaly {label['kind']} from {label['onset_s']:g} s")
    return 0
