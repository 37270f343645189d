"""A folder of finished jobs' results, so that a long run that stops (a killed process, a lost
cluster, a power cut) resumes where it was: a rerun with the same folder runs only the jobs whose
result is not in it.

A job's result is filed under a digest of the job (its function and arguments, pickled) and of the
source of this package, so a job with other inputs, or run by changed code, is never matched with
an old result. Each result is written atomically the moment its job finishes; an entry that cannot
be read (a file broken outside this code) is run again and overwritten, with a warning.
"""
from __future__ import annotations

import hashlib
import pickle
import warnings
from functools import lru_cache
from pathlib import Path
from typing import Callable

from atomic_io import atomic_write

MISSING = object()   # what `Checkpoint.load` returns for a job not (readably) stored


@lru_cache(maxsize=1)
def code_digest() -> str:
    """Digest of every Python source file of the `introspection` package (names and contents)."""
    root = Path(__file__).resolve().parent
    h = hashlib.sha256()
    for path in sorted(root.rglob("*.py")):
        h.update(str(path.relative_to(root)).encode())
        h.update(path.read_bytes())
    return h.hexdigest()


class Checkpoint:
    """Results of finished jobs in `folder` (created if missing)."""

    def __init__(self, folder):
        self.folder = Path(folder)
        if self.folder.exists() and not self.folder.is_dir():
            raise ValueError(f"checkpoint {self.folder}: exists and is not a folder")
        self.folder.mkdir(parents=True, exist_ok=True)

    def key(self, fn: Callable, args: tuple) -> str:
        """The job's file name: a digest of the code, the function and its arguments."""
        h = hashlib.sha256(code_digest().encode())
        h.update(pickle.dumps((fn, args), protocol=pickle.HIGHEST_PROTOCOL))
        return h.hexdigest()

    def _path(self, key: str) -> Path:
        return self.folder / f"{key}.pkl"

    def load(self, key: str):
        """The stored result of job `key`, or `MISSING`."""
        path = self._path(key)
        if not path.exists():
            return MISSING
        try:
            with open(path, "rb") as fh:
                return pickle.load(fh)
        except Exception as exc:   # truncated or foreign file: run the job again
            warnings.warn(f"checkpoint {path.name}: unreadable ({type(exc).__name__}), running the job again")
            return MISSING

    def save(self, key: str, result) -> None:
        with atomic_write(self._path(key), "wb", fsync=False) as fh:
            pickle.dump(result, fh, protocol=pickle.HIGHEST_PROTOCOL)

