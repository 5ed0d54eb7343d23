"""Writing files so that a reader never sees half of one (SPEC §8: nothing half-written)."""

from __future__ import annotations

import os
import tempfile
from pathlib import Path

from companion.errors import ConfigError


def atomic_write(path: str | os.PathLike, text: str) -> None:
    """Write ``text`` to ``path`` atomically: a temporary file in the same directory, fsync,
    then ``os.replace``. On any error the temporary file is removed and ``path`` is untouched."""
    target = Path(path)
    directory = target.parent if str(target.parent) else Path(".")
    fd, tmp = tempfile.mkstemp(prefix=f".{target.name}.", suffix=".tmp", dir=directory)
    try:
        with os.fdopen(fd, "w", encoding="utf-8", newline="") as f:
            f.write(text)
            f.flush()
            os.fsync(f.fileno())
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(tmp, 0o666 & ~umask)
        os.replace(tmp, target)
    except BaseException:
        try:
            os.unlink(tmp)
        except FileNotFoundError:
            pass
        raise



def check_output_path(path: str | os.PathLike, option: str) -> None:
    """Refuse, before any work, an output ``path`` that cannot be written: its directory is
    missing (Beeline creates no directories), is not a directory or not writable, or ``path``
    itself is a directory. Raises ConfigError naming ``option`` (e.g. ``--out``); writes nothing."""
    text = str(path)
    if not text.strip():
        raise ConfigError(f"{option}: empty file name")
    target = Path(text)
    if target.is_dir():
        raise ConfigError(f"{option} {text}: is a directory, not a file")
    parent = target.parent if str(target.parent) else Path(".")
    if not parent.exists():
        raise ConfigError(f"{option} {text}: directory {parent} does not exist (Beeline creates no directories)")
    if not parent.is_dir():
        raise ConfigError(f"{option} {text}: {parent} is not a directory")
    if not os.access(parent, os.W_OK | os.X_OK):
        raise ConfigError(f"{option} {text}: directory {parent} is not writable")
