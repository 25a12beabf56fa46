"""What every benchmark shares: the integrators to measure, output (tables, JSON lines, plots) and files.

The integrators are whatever :data:`wetcloth.solvers.SOLVERS` holds, so a new
one shows up here once it is registered; the default is the scene schema's
default ``solver.integrator``.
"""

from __future__ import annotations

import json
import math
import os
import sys
from contextvars import ContextVar
from pathlib import Path
from typing import Iterable

from ..files import atomic_write, replacing, writable_folder
from ..scene import SCHEMA, SceneError
from ..solvers import SOLVERS

FRAME_S = 1.0 / 60.0
# The command line being run, as the user typed it: each table written to a file says it.
COMMAND: ContextVar[str] = ContextVar("wetcloth_bench_command", default="wetcloth bench")


class BenchError(SceneError):
    """A user's mistake on the ``wetcloth bench`` command line (exit status 2, one line)."""


def default_integrator() -> str:
    return SCHEMA["solver"]["integrator"].default


def is_default(name: str) -> bool:
    return name == default_integrator()


def integrators(requested: Iterable[str] | None = None) -> list[str]:
    """The registered integrators (the default first), or the requested ones after checking them."""
    known = list(SOLVERS)
    if requested:
        out = []
        for name in requested:
            if name not in SOLVERS:
                raise BenchError(f"--integrators {name!r} is not allowed: expected one of {', '.join(map(repr, known))}")
            if name not in out:
                out.append(name)
        return out
    return sorted(known, key=lambda n: (not is_default(n), known.index(n)))


def schema_accepts(name: str) -> bool:
    choices = SCHEMA["solver"]["integrator"].choices
    return choices is None or name in choices


def largest_accepted_dt_s(name: str) -> float:
    """The largest step an integrator accepts: its ``max_dt_s`` if it declares one, else the schema's bound."""
    declared = getattr(SOLVERS[name], "max_dt_s", None)
    hi = SCHEMA["solver"]["dt_s"].hi
    if declared is not None and 0 < float(declared) <= hi:
        return float(declared)
    return float(hi)


def positive_ints(flag: str, values, lo: int = 2, hi: int = 500) -> list[int]:
    for v in values:
        if not lo <= v <= hi:
            raise BenchError(f"{flag} {v} is not allowed: expected integers in [{lo}, {hi}]")
    return list(values)


def positive_float(flag: str, value: float, hi: float = 1e5) -> float:
    if not (math.isfinite(value) and 0 < value <= hi):
        raise BenchError(f"{flag} {value!r} is not allowed: expected a number in (0, {hi:g}]")
    return value


def fmt(v, digits: int = 3) -> str:
    """A number for a table: 3 significant digits, '–' for none, 'nan'/'inf' spelled out."""
    if v is None:
        return "–"
    if isinstance(v, bool):
        return "yes" if v else "no"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        if not math.isfinite(v):
            return str(v)
        if v == 0:
            return "0"
        if abs(v) >= 10 ** digits or abs(v) < 1e-3:
            return f"{v:.{digits - 1}e}"
        return f"{v:.{digits}g}"
    return str(v)


def markdown_table(header: list[str], rows: list[list]) -> str:
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    lines += ["| " + " | ".join(fmt(c) for c in r) + " |" for r in rows]
    return "\n".join(lines)


def made_by_text(made_by: list[tuple[str, int | None]]) -> str:
    """A table's last line: the command lines that measured its rows and their machines' core counts
    (``os.cpu_count()``, logical cores)."""
    def cores(n):
        return f"{n} core{'s' if n != 1 else ''}" if n else "an unknown number of cores"

    if len({n for _, n in made_by}) == 1:
        return f"Made by {' and '.join(f'`{c}`' for c, _ in made_by)} on a machine with {cores(made_by[0][1])}."
    return "Made by " + " and ".join(f"`{c}` on a machine with {cores(n)}" for c, n in made_by) + "."


def json_safe(d: dict) -> dict:
    out = {}
    for k, v in d.items():
        if isinstance(v, float) and not math.isfinite(v):
            v = None
        out[k] = v
    return out


class Output:
    """Where a benchmark's results go: tables (markdown) or JSON lines on stdout, notes on stderr,
    and, with ``--out DIR``, the same tables and lines written to files there. Each line carries the
    command line and core count that measured it, and in the file each table ends with them."""

    def __init__(self, name: str, as_json: bool, out_dir: str | None, plot: str | None):
        self.name = name
        self.as_json = as_json
        self.out_dir = Path(out_dir) if out_dir else None
        self.plot_path = Path(plot) if plot else (self.out_dir / f"{name}.png" if self.out_dir else None)
        self.lines: list[str] = []
        self.tables: list[str] = []
        self.pages: dict[str, list[str]] = {}  # further pages (file stem: tables), each written on its own
        self.made_by: list[tuple[str, int | None]] = []  # (command line, cores) of the rows, in order
        for path, flag in ((self.out_dir, "--out"), (self.plot_path.parent if self.plot_path else None, "--plot")):
            if path is None:
                continue
            writable_folder(path, flag, BenchError)
        if self.plot_path is not None and self.plot_path.suffix.lower() not in (".png", ".svg", ".pdf"):
            raise BenchError(f"--plot {plot}: expected a file name ending in .png, .svg or .pdf")

    def row(self, obj: dict) -> None:
        """One result as a JSON line; it says the command and cores that measured it (a row drawn
        again from saved lines keeps the ones it had)."""
        obj = {**obj, "command": obj.get("command", COMMAND.get()), "cores": obj.get("cores", os.cpu_count())}
        if (obj["command"], obj["cores"]) not in self.made_by:
            self.made_by.append((obj["command"], obj["cores"]))
        line = json.dumps(json_safe(obj))
        self.lines.append(line)
        if self.as_json:
            print(line, flush=True)

    def table(self, title: str, header: list[str], rows: list[list], note: str = "") -> None:
        text = f"{title}\n\n{markdown_table(header, rows)}\n" + (f"\n{note}\n" if note else "")
        self.tables.append(text)
        if not self.as_json:
            print(text, flush=True)

    def page_table(self, stem: str, title: str, header: list[str], rows: list[list], note: str = "") -> None:
        """A table that is also written on its own, as ``stem.md`` beside the benchmark's page (for a
        page, such as the README, that includes only it)."""
        self.table(title, header, rows, note)
        self.pages.setdefault(stem, []).append(self.tables[-1])

    def note(self, text: str) -> None:
        print(text, file=sys.stderr, flush=True)

    def finish(self) -> None:
        if self.out_dir is not None:
            made_by = f"\n{made_by_text(self.made_by or [(COMMAND.get(), os.cpu_count())])}\n"
            atomic_write(self.out_dir / f"{self.name}.jsonl", "".join(l + "\n" for l in self.lines))
            atomic_write(self.out_dir / f"{self.name}.md", "\n".join(t + made_by for t in self.tables))
            for stem, tables in self.pages.items():
                atomic_write(self.out_dir / f"{stem}.md", "\n".join(t + made_by for t in tables))


def pyplot():
    """matplotlib's pyplot on the Agg backend (no display), or a clear error when it is missing."""
    try:
        import matplotlib
    except ImportError:
        raise BenchError("plots need matplotlib: pip install matplotlib (or leave out --plot/--out)") from None
    matplotlib.use("Agg", force=True)
    import matplotlib.pyplot as plt

    return plt


def save_figure(fig, path: Path) -> None:
    """Write a figure whole or not at all (a temporary file beside it, then a rename)."""
    try:
        with replacing(path) as tmp:
            fig.savefig(tmp, dpi=120, bbox_inches="tight")
    finally:
        import matplotlib.pyplot as plt

        plt.close(fig)
