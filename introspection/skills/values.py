"""What counts as a number where settings and library fields are checked: a bool is no number
(JSON's true would otherwise pass as 1), nor is NaN."""
from __future__ import annotations

import math
from numbers import Real


def is_number(value) -> bool:
    return isinstance(value, Real) and not isinstance(value, bool) and not math.isnan(value)


def is_whole(value) -> bool:
    """A finite number with no fractional part (5.0 counts)."""
    return is_number(value) and math.isfinite(value) and int(value) == value


def is_int_at_least(value, least: int) -> bool:
    """An int (not 5.0) >= `least`: a count read back from a file."""
    return isinstance(value, int) and not isinstance(value, bool) and value >= least
