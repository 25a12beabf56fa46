"""Output folders and files for the command line: checked before any work, written whole or not at all."""

from __future__ import annotations

import os
from pathlib import Path


def writable_folder(path: Path | str, flag: str, error: type[Exception]) -> Path:
    """Create ``path`` if needed and check that it can be written; else raise ``error`` with one
    line naming the flag and the folder (``--out out/: the folder is not writable``)."""
    path = Path(path)
    try:
        path.mkdir(parents=True, exist_ok=True)
    except OSError as e:
        raise error(f"{flag} {path}: cannot create the folder ({e.strerror})") from None
    if not os.access(path, os.W_OK):
        raise error(f"{flag} {path}: the folder is not writable")
    return path
