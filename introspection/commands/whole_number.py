"""argparse types of whole-number options (--seed, --jobs, --folds): a bad value is refused as the
option, `argument --seed: must be a whole number >= 0, not '-1'`, exit 2."""
from __future__ import annotations

import argparse


def at_least(least: int):
    """The type of an option whose value is a whole number >= `least`."""
    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            value = None
        if value is None or value < least:
            raise argparse.ArgumentTypeError(f"must be a whole number >= {least}, not {text!r}")
        return value
    return parse


seed = at_least(0)     # what numpy's generators take
