"""Reading library.json's fields for `SkillLibrary.load`: each one checked, a bad value refused
with an error that names the file and the field."""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from introspection.hmm.persistence import read_arrays
from introspection.skills.values import is_number

_MISSING = object()


def read_field(where, doc: dict, name: str, read, default=_MISSING):
    """`read(doc[name])`; a missing field (without a default) or a value `read` refuses raises
    ValueError naming `where` (the file, and the entry in it) and the field."""
    if name not in doc:
        if default is _MISSING:
            raise ValueError(f"{where}: missing field {name!r}")
        return default
    try:
        return read(doc[name])
    except (TypeError, ValueError, KeyError) as exc:
        detail = f"missing {exc}" if isinstance(exc, KeyError) else str(exc)
        raise ValueError(f"{where}: field {name!r}: {detail}") from None


def positive_number(value) -> float:
    if not (is_number(value) and math.isfinite(value) and value > 0):
        raise ValueError(f"must be a positive number, not {value!r}")
    return float(value)


def mapping(value) -> dict:
    if not isinstance(value, dict):
        raise ValueError(f"must be an object, not {value!r:.60}")
    return value


def names(value) -> list[str]:
    if not isinstance(value, list) or not all(isinstance(v, str) for v in value):
        raise ValueError(f"must be a list of names, not {value!r:.60}")
    return value


def conditions(value) -> dict:
    """What the training trials were recorded through: rate_hz, drivers and arms (each optional)."""
    value = mapping(value)
    if "rate_hz" in value:
        positive_number(value["rate_hz"])
    for key in ("drivers", "arms"):
        if key in value:
            names(value[key])
    return value


def feature_floor(value) -> np.ndarray:
    """A per-feature floor: finite values >= 0."""
    if not isinstance(value, list):
        raise ValueError(f"must be a list of numbers, not {value!r:.60}")
    floor = np.asarray(value, dtype=float)
    if floor.ndim != 1 or not (np.isfinite(floor).all() and (floor >= 0).all()):
        raise ValueError("must be a list of finite numbers >= 0")
    return floor


def model_arrays(folder: Path, file, what: str) -> dict[str, np.ndarray]:
    """The arrays of a model file the library lists for `what` (a skill or kind)."""
    if not isinstance(file, str) or not file:
        raise ValueError(f"{folder / 'library.json'}: {what}: field 'file' must be a file name, not {file!r}")
    where = folder / file
    if not where.is_file():
        raise FileNotFoundError(f"{where}: missing, library.json lists it for {what}: restore it or "
                                "retrain the library")
    return read_arrays(where)
