"""The project's own trial format: a folder with ``trial.json`` and ``signals.csv``.

``trial.json`` holds the format tag, the rate, the skill segments (sample indices, end exclusive),
the outcome, the anomaly label and free metadata; ``signals.csv`` has a header row and one row per
tick. The writer records into a folder while the task runs:

- ``trial.json`` is replaced atomically (temporary file, then rename) at creation, at every skill
  start, when an anomaly is set and at ``finish``. Until ``finish`` it says ``"outcome": "aborted"``,
  ``meta.finished = false`` and the running skill has ``"end": null``.
- ``signals.csv`` rows are buffered and flushed at least every 10 ms of signal and before every
  ``trial.json`` write, so skill starts never point past the flushed rows.

A trial killed mid-way therefore reads as an ``"aborted"`` trial with ``meta.finished == False``:
its open last skill ends at the last complete row, and a truncated last CSV line is dropped with a
warning. ``meta`` and the anomaly label read back as of the last ``trial.json`` write.
"""
from __future__ import annotations

import functools
import json
import math
import os
import warnings
from pathlib import Path

import numpy as np

from atomic_io import write_text

from .trial import OUTCOMES, Segment, Trial, TrialError, read_json

FORMAT = "introspection-trial/1"
TRIAL_JSON = "trial.json"
SIGNALS_CSV = "signals.csv"
BASE_COLUMNS = ("t", "fx", "fy", "fz", "mx", "my", "mz", "x", "y", "z", "roll", "pitch", "yaw")
FLUSH_PERIOD_S = 0.01  # small writes: a flush costs a tick a few us, not tens, and a crash loses 10 ms
SIGNALS_BLOCK_CHARS = 1 << 20   # the text read and parsed at once (some 5,000 rows)


def _write_json(path: Path, obj: dict, final: bool = True) -> None:
    """Write `obj` atomically. Mid-trial writes (not `final`) come from the control loop: compact
    (json's C encoder; indenting takes its Python one) and not fsynced, like the signal rows,
    which a crashed process does not lose either; the final write is indented and fsynced."""
    write_text(path, json.dumps(obj, indent=1 if final else None, allow_nan=False) + "\n", fsync=final)


def _json_safe(value):
    """Replace non-finite floats (not valid JSON) by None, recursively."""
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if isinstance(value, dict):
        return {str(k): _json_safe(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_json_safe(v) for v in value]
    if isinstance(value, np.generic):
        return _json_safe(value.item())
    if isinstance(value, np.ndarray):
        return _json_safe(value.tolist())
    return value


def _floats(values) -> list:
    """Python floats (numpy scalars and arrays in, plain floats out)."""
    if isinstance(values, np.ndarray):
        return values.astype(float, copy=False).tolist()
    return [float(v) for v in values]


def _six(name: str, values) -> list:
    """The 6 values of a wrench or a pose as floats, or an error naming which and what it got."""
    try:
        if len(values) == 6:
            return _floats(values)
    except (TypeError, ValueError):
        pass
    else:
        raise ValueError(f"TrialWriter: {name} needs 6 values, got {len(values)}")
    raise ValueError(f"TrialWriter: {name} needs 6 numbers, got {values!r}")


class TrialWriter:
    """Record a trial into ``path`` (a new or empty folder), one ``append`` per control tick.

    >>> with TrialWriter(folder, rate_hz=1000, meta={"seed": 3}) as w:
    ...     w.start_skill("approach")
    ...     w.append(t, wrench, pose)
    ...     w.finish("success")

    Leaving the ``with`` block by an exception finishes the trial as ``"aborted"`` with the
    exception in ``meta["abort_reason"]``; leaving it without ``finish`` does the same.
    """

    def __init__(self, path, rate_hz: float, extra_columns=(), meta: dict | None = None):
        self.path = Path(path)
        if not (isinstance(rate_hz, (int, float)) and math.isfinite(rate_hz) and rate_hz > 0):
            raise ValueError(f"TrialWriter: rate_hz must be a positive number, got {rate_hz!r}")
        self.rate_hz = float(rate_hz)
        self.extra_columns = tuple(str(c) for c in extra_columns)
        for c in self.extra_columns:
            if c in BASE_COLUMNS or not c or "," in c or c != c.strip():
                raise ValueError(f"TrialWriter: bad extra column name {c!r}")
        if len(set(self.extra_columns)) != len(self.extra_columns):
            raise ValueError(f"TrialWriter: duplicate extra column names in {self.extra_columns}")
        self.path.mkdir(parents=True, exist_ok=True)
        if holds_trial(self.path):
            raise FileExistsError(f"TrialWriter: {self.path} already holds a trial")
        self.meta = dict(meta or {})
        self.meta["finished"] = False
        self.anomaly: dict | None = None
        self.outcome = "aborted"
        self._skills: list[list] = []          # [name, start, end or None]
        self._n = 0                            # rows appended
        self._last_t = -math.inf
        self._buf: list[str] = []
        self._flush_rows = max(1, int(self.rate_hz * FLUSH_PERIOD_S))
        self._n_extra = len(self.extra_columns)
        self._row_format = ",".join(["%.17g"] * len(BASE_COLUMNS))
        self._extra_format = ",%.17g" * self._n_extra
        self._last_extra, self._extra_text = None, ""
        self._csv = open(self.path / SIGNALS_CSV, "w", encoding="utf-8", newline="\n")
        self._csv.write(",".join(BASE_COLUMNS + self.extra_columns) + "\n")
        self._csv.flush()
        self._closed = False
        self._write_json()

    # -- per tick ---------------------------------------------------------------------------
    def append(self, t: float, wrench, pose, extra=None) -> None:
        """One row: time (s), wrench (6), pose (6), extra values (sequence in column order or dict)."""
        if self._closed:
            raise RuntimeError(f"TrialWriter: {self.path} is already finished")
        try:
            t = float(t)
        except (TypeError, ValueError):
            raise ValueError(f"TrialWriter: time must be a number of seconds, got {t!r}") from None
        if not t > self._last_t:
            raise ValueError(f"TrialWriter: time {t!r} is not after the previous row's {self._last_t!r}")
        values = [t]
        values += _six("wrench", wrench)
        values += _six("pose", pose)
        # 17 significant digits read back to the same double, at about half the cost of repr's
        # shortest-digits search (and a measured value rarely has a shorter exact form)
        row = self._row_format % tuple(values)
        if self._n_extra:
            # a tuple that is the previous row's own object holds the same values (a plugin's
            # values change once per model frame, not every tick): its text is reused
            if type(extra) is not tuple or extra is not self._last_extra:
                self._last_extra, self._extra_text = extra, self._format_extra(extra)
            row += self._extra_text
        elif extra:
            raise ValueError("TrialWriter: extra values given but no extra_columns declared")
        self._buf.append(row + "\n")
        self._last_t = t
        self._n += 1
        if len(self._buf) >= self._flush_rows:
            self._flush()

    def _format_extra(self, extra) -> str:
        if extra is None:
            extra = (math.nan,) * self._n_extra
        elif isinstance(extra, dict):
            extra = [extra.get(c, math.nan) for c in self.extra_columns]
        elif len(extra) != self._n_extra:
            raise ValueError(f"TrialWriter: {len(extra)} extra values for columns {self.extra_columns}")
        return self._extra_format % tuple(_floats(extra))

    def _flush(self) -> None:
        if self._buf:
            self._csv.write("".join(self._buf))
            self._buf.clear()
        self._csv.flush()

    # -- events -----------------------------------------------------------------------------
    @property
    def n_samples(self) -> int:
        return self._n

    def start_skill(self, name: str) -> None:
        """Start skill ``name`` at the current sample index, ending the previous one."""
        if self._closed:
            raise RuntimeError(f"TrialWriter: {self.path} is already finished")
        if not isinstance(name, str) or not name:
            raise ValueError(f"TrialWriter: bad skill name {name!r}")
        if self._skills:
            self._skills[-1][2] = self._n
        self._skills.append([name, self._n, None])
        self._flush()
        self._write_json()

    def set_anomaly(self, kind: str, onset_s: float | None) -> None:
        """Label the trial anomalous: `kind`, and `onset_s` seconds from its first sample (or None).
        A label that trial.json cannot hold is refused here, not at every later write."""
        if not isinstance(kind, str) or not kind:
            raise ValueError(f"TrialWriter: anomaly kind must be a non-empty name, got {kind!r}")
        if onset_s is not None and not (math.isfinite(float(onset_s)) and float(onset_s) >= 0):
            raise ValueError(f"TrialWriter: anomaly onset must be seconds from the trial's first sample "
                             f"(0 or more) or None, got {onset_s!r}")
        self.anomaly = {"kind": kind, "onset_s": None if onset_s is None else float(onset_s)}
        if not self._closed:
            self._flush()
            self._write_json()

    def update_meta(self, **kv) -> None:
        """Merge ``kv`` into meta; written with the next ``trial.json`` write."""
        if "finished" in kv:
            raise ValueError("TrialWriter: meta key 'finished' is kept by the writer")
        for key, value in kv.items():   # refused now, or every later trial.json write would fail
            try:
                json.dumps(_json_safe(value), allow_nan=False)
            except (TypeError, ValueError) as exc:
                raise ValueError(f"TrialWriter: meta {key!r} holds a value JSON cannot hold ({exc})") from None
        self.meta.update(kv)

    def finish(self, outcome: str) -> None:
        if self._closed:
            raise RuntimeError(f"TrialWriter: {self.path} is already finished")
        if outcome not in OUTCOMES:
            raise ValueError(f"TrialWriter: outcome {outcome!r} is not one of {OUTCOMES}")
        if self._skills:
            self._skills[-1][2] = self._n
        self._flush()
        os.fsync(self._csv.fileno())
        self._csv.close()
        self._closed = True
        self.outcome = outcome
        self.meta["finished"] = True
        self._write_json()

    def _write_json(self) -> None:
        doc = {
            "format": FORMAT,
            "rate_hz": self.rate_hz,
            "skills": [{"name": n, "start": s, "end": e} for n, s, e in self._skills],
            "outcome": self.outcome,
            "anomaly": self.anomaly,
            "meta": _json_safe(self.meta),
        }
        _write_json(self.path / TRIAL_JSON, doc, final=self._closed)

    def __enter__(self) -> "TrialWriter":
        return self

    def __exit__(self, exc_type, exc, tb) -> bool:
        if not self._closed:
            if exc is not None:
                self.meta["abort_reason"] = f"{exc_type.__name__}: {exc}"
            else:
                self.meta.setdefault("abort_reason", "writer closed without finish()")
            self.finish("aborted")
        return False


# -- reading ----------------------------------------------------------------------------------
def holds_trial(folder) -> bool:
    """`folder` holds a trial (or the start of one) that a TrialWriter would not overwrite."""
    return (Path(folder) / TRIAL_JSON).exists() or (Path(folder) / SIGNALS_CSV).exists()


def trial_recorder(folder):
    """The `recorder` argument of `fsm.run_trial` that records into `folder` in this format
    (None: no recording). The executor gets it handed in, so that fsm needs no introspection."""
    return None if folder is None else functools.partial(TrialWriter, folder)


def _field(doc: dict, key: str, where, types, required=True):
    if key not in doc:
        if required:
            raise TrialError(f"{where}: missing field {key!r}")
        return None
    value = doc[key]
    if isinstance(value, bool) or not isinstance(value, types):
        raise TrialError(f"{where}: field {key!r} has the wrong type ({type(value).__name__}: {value!r})")
    return value


def _read_signals(path: Path) -> tuple[list[str], np.ndarray]:
    """The header and the rows of a signals file, read block by block: the text of a long
    recording (half an hour at 1 kHz is some 400 MB) is never held whole, only its numbers."""
    try:
        f = open(path, encoding="utf-8")
    except FileNotFoundError:
        raise TrialError(f"{path}: file missing") from None
    with f:
        first = f.readline()
        if not first.strip():
            raise TrialError(f"{path}: empty file, expected a header row")
        header = [c.strip() for c in first.rstrip("\n").split(",")]
        if tuple(header[:len(BASE_COLUMNS)]) != BASE_COLUMNS:
            raise TrialError(f"{path}: header {header} must start with the columns {list(BASE_COLUMNS)}")
        if len(set(header)) != len(header):
            raise TrialError(f"{path}: duplicate column names in header {header}")
        if not first.endswith("\n"):
            return header, np.empty((0, len(header)))
        blocks, rest, line_no = [], "", 2          # line_no: the file's line number of a block's first line
        while chunk := f.read(SIGNALS_BLOCK_CHARS):
            lines = (rest + chunk).split("\n")
            rest = lines.pop()                       # the text after the block's last newline
            if any(lines):
                blocks.append(_parse_rows(path, lines, line_no, len(header)))
            line_no += len(lines)
    if rest:
        warnings.warn(f"{path}: dropping the truncated last line {line_no} ({rest[:40]!r})", stacklevel=3)
    if not blocks:
        return header, np.empty((0, len(header)))
    return header, blocks[0] if len(blocks) == 1 else np.concatenate(blocks)


def _parse_rows(path: Path, lines: list[str], line_no: int, ncol: int) -> np.ndarray:
    """The rows of `lines`, the first of them line `line_no` of the file; a bad line is named."""
    try:
        data = np.loadtxt(lines, delimiter=",", ndmin=2, dtype=float)
    except ValueError:
        data = None
    if data is None or data.shape[1] != ncol:
        for i, line in enumerate(lines):     # find the first bad line for the message
            parts = line.split(",")
            if len(parts) != ncol:
                raise TrialError(f"{path}: line {line_no + i} has {len(parts)} fields, expected {ncol}")
            try:
                [float(p) for p in parts]
            except ValueError:
                raise TrialError(f"{path}: line {line_no + i} holds a value that is not a number: "
                                 f"{line[:80]!r}") from None
        raise TrialError(f"{path}: cannot parse the rows")
    return data


def read_trial(path) -> Trial:
    """Read and validate a trial folder (or its ``trial.json``) in the project's format."""
    path = Path(path)
    folder = path.parent if path.name == TRIAL_JSON else path
    jpath = folder / TRIAL_JSON
    doc = read_json(jpath)
    if not isinstance(doc, dict):
        raise TrialError(f"{jpath}: expected a JSON object")
    fmt = _field(doc, "format", jpath, str)
    if fmt != FORMAT:
        raise TrialError(f"{jpath}: field 'format' is {fmt!r}, expected {FORMAT!r}")
    rate = float(_field(doc, "rate_hz", jpath, (int, float)))
    outcome = _field(doc, "outcome", jpath, str)
    if outcome not in OUTCOMES:
        raise TrialError(f"{jpath}: field 'outcome' is {outcome!r}, expected one of {OUTCOMES}")
    anomaly = doc.get("anomaly")
    meta = _field(doc, "meta", jpath, dict, required=False) or {}
    raw_skills = _field(doc, "skills", jpath, list)

    header, data = _read_signals(folder / SIGNALS_CSV)
    n = len(data)
    finished = meta.get("finished", True) is not False
    skills = []
    for i, s in enumerate(raw_skills):
        where = f"{jpath}: skills[{i}]"
        if not isinstance(s, dict):
            raise TrialError(f"{where} must be an object with name, start, end")
        name = _field(s, "name", where, str)
        start = _field(s, "start", where, int)
        end = s.get("end", "missing")
        if end is None and not finished and i == len(raw_skills) - 1:
            end = n                      # the running skill of an unfinished trial
        elif isinstance(end, bool) or not isinstance(end, int):
            raise TrialError(f"{where}: field 'end' must be an integer, got {end!r}")
        skills.append(Segment(name, start, end))
    past = [(i, s) for i, s in enumerate(skills) if max(s.start, s.end) > n]
    if past:
        i, s = past[-1]
        raise TrialError(f"{folder / SIGNALS_CSV} has {n} samples but {TRIAL_JSON}'s skills[{i}] ({s.name}) "
                         f"runs to {max(s.start, s.end)}: the file ends early (or the skill's indices are wrong)")

    extra = {c: data[:, j].copy() for j, c in enumerate(header) if j >= len(BASE_COLUMNS)}
    trial = Trial(name=folder.name, rate_hz=rate, t=data[:, 0].copy(), wrench=data[:, 1:7].copy(),
                  pose=data[:, 7:13].copy(), skills=skills, outcome=outcome, anomaly=anomaly,
                  meta=meta, extra=extra, source=folder)
    return trial.validate(where=str(folder))
