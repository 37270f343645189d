"""Write a whole in-memory Trial as a trial folder in the project's format, atomically: into a
hidden temporary folder beside the target, renamed when complete (the TrialWriter records a
running trial tick by tick instead)."""
from __future__ import annotations

import json
import os
import shutil
import tempfile
from pathlib import Path

import numpy as np

from .trial import Trial, TrialError
from .trial_format import BASE_COLUMNS, FORMAT, SIGNALS_CSV, TRIAL_JSON, _json_safe


def write_trial(trial: Trial, folder) -> Path:
    """Write `trial` into the new folder `folder` (which must not exist) and return it."""
    folder = Path(folder)
    if folder.exists():
        raise FileExistsError(f"{folder} already exists")
    trial.validate()
    folder.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{folder.name}.", dir=folder.parent))
    try:
        columns = list(BASE_COLUMNS) + list(trial.extra)
        data = np.column_stack([trial.t, trial.wrench, trial.pose, *trial.extra.values()])
        with open(tmp / SIGNALS_CSV, "w", encoding="utf-8", newline="\n") as f:
            f.write(",".join(columns) + "\n")
            np.savetxt(f, data, fmt="%.17g", delimiter=",")
        doc = {"format": FORMAT, "rate_hz": float(trial.rate_hz),
               "skills": [{"name": s.name, "start": int(s.start), "end": int(s.end)} for s in trial.skills],
               "outcome": trial.outcome, "anomaly": _json_safe(trial.anomaly),
               "meta": _json_safe({**trial.meta, "finished": True})}
        try:
            text = json.dumps(doc, indent=1, allow_nan=False)
        except TypeError as exc:   # only meta holds free values
            raise TrialError(f"trial {trial.name!r}: meta holds a value JSON cannot hold ({exc}): give "
                             "numbers, text, lists and dicts") from None
        (tmp / TRIAL_JSON).write_text(text + "\n", encoding="utf-8")
        os.replace(tmp, folder)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    return folder
