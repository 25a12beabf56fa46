"""Output folders and files for the command line: checked before any work, written whole or not at all.

Every writer of the library (``wetcloth run --out``, ``wetcloth record``, ``wetcloth bench --out``)
goes through :func:`atomic_write` or :func:`replacing`: a temporary file in the same folder, then
:func:`os.replace`, so an interrupted run leaves no partial file under a final name.
"""

from __future__ import annotations

import csv
import io
import os
import tempfile
from contextlib import contextmanager
from pathlib import Path
from typing import Iterator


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


@contextmanager
def replacing(path: Path) -> Iterator[str]:
    """A temporary file name beside ``path`` (hidden, same suffix) to write to; renamed to ``path``
    when the block ends, removed if it raises."""
    path = Path(path)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.stem}.", suffix=path.suffix or ".tmp")
    os.close(fd)
    try:
        yield tmp
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(tmp, 0o666 & ~umask)  # mkstemp makes 0600; an output file is an ordinary file
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise


def atomic_write(path: Path, data: bytes | str) -> None:
    """Write ``data`` (text as UTF-8, line ends as given) to ``path`` whole or not at all."""
    if isinstance(data, str):
        data = data.encode()
    with replacing(path) as tmp, open(tmp, "wb") as f:
        f.write(data)


def csv_text(rows: list[dict]) -> str:
    """Rows of one dict each as CSV text, the first row's keys as the header (empty text for no rows)."""
    out = io.StringIO()
    if rows:
        w = csv.DictWriter(out, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)
    return out.getvalue()
