"""Atomic file writes: the content goes to a temporary file beside the target, then is renamed
over it, so that a crash never leaves half a file under the real name.

The one place that writes files this way for every package (drivers, controllers, fsm,
sim_drivers, introspection); it imports nothing of the project, so each layer may use it.
"""
from __future__ import annotations

import os
import secrets
from contextlib import contextmanager
from pathlib import Path

__all__ = ["atomic_write", "write_text"]


@contextmanager
def atomic_write(path, mode: str = "w", fsync: bool = True, mkdir: bool = False):
    """Open a temporary file beside `path` (`mode` "w" for text, "wb" for bytes) and yield it; on
    a clean exit it is renamed over `path`, on an exception removed. `fsync=False` skips the flush
    to disk (a crash of the process loses nothing, a power cut may); `mkdir` creates the folder."""
    if mode not in ("w", "wb"):
        raise ValueError(f"atomic_write: mode must be 'w' or 'wb', not {mode!r}")
    path = Path(path)
    if mkdir:
        path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = _create_temporary(path)
    try:
        with os.fdopen(fd, mode, **({"encoding": "utf-8"} if mode == "w" else {})) as fh:
            yield fh
            if fsync:
                fh.flush()
                os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException:
        os.unlink(tmp)
        raise


def _create_temporary(path: Path):
    """A new file beside `path` under a hidden unique name, created with the umask's permissions
    (tempfile.mkstemp's are 0600, which the rename would give the real file)."""
    while True:
        tmp = path.with_name(f".{path.name}.{secrets.token_hex(4)}.tmp")
        try:
            return os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o666), tmp
        except FileExistsError:
            continue


def write_text(path, text: str, fsync: bool = True, mkdir: bool = False) -> Path:
    """Write `text` to `path` atomically; returns the path."""
    with atomic_write(path, "w", fsync=fsync, mkdir=mkdir) as fh:
        fh.write(text)
    return Path(path)
