"""`--seed` values: whole numbers >= 0 (what numpy's generators take), refused as the option."""
from __future__ import annotations

import argparse


def seed(text: str) -> int:
    """argparse type of a --seed: a bad value is reported as `argument --seed: ...`, exit 2."""
    try:
        value = int(text)
    except ValueError:
        value = None
    if value is None or value < 0:
        raise argparse.ArgumentTypeError(f"must be a whole number >= 0, not {text!r}")
    return value
