"""``wetcloth bench docs``: fill the docs pages' ``<!-- bench: FILE -->`` blocks with the tables the benchmarks wrote.

A hand-written page includes a generated file between two comments, each alone on its line, FILE
relative to the page::

    <!-- bench: bench/speed.md -->
    (replaced by the current bench/speed.md)
    <!-- /bench -->

so ``wetcloth bench speed --out docs/bench/`` and then ``wetcloth bench docs`` regenerate the page's
tables instead of someone retyping numbers. The README beside the docs folder is filled the same way. Everything outside the blocks, and anything inside a
fenced code block, is left as it is.
"""

from __future__ import annotations

import re
from pathlib import Path
from typing import Callable

from ..files import atomic_write
from .common import BenchError

OPEN = re.compile(r"<!-- bench: (?P<file>\S+) -->")
CLOSE = "<!-- /bench -->"
BENCHMARKS = ("speed", "peer", "accuracy", "extremes")


def splice(page: str, read: Callable[[str], str], where: str = "page") -> tuple[str, int]:
    """``page`` with each block's content replaced by ``read(FILE)``, and the number of blocks.

    Raises :class:`BenchError` with one line (``where:line``) for a block left open, a block opened
    inside another, or a closing comment with no block open.
    """
    out: list[str] = []
    opened: tuple[int, str] | None = None  # (line number, FILE) of the block being replaced
    fence = ""
    blocks = 0
    for number, line in enumerate(page.splitlines(keepends=True), start=1):
        text = line.strip()
        if opened is None and (text.startswith("```") or text.startswith("~~~")):
            fence = "" if fence and text.startswith(fence) else (fence or text[:3])
        m = OPEN.fullmatch(text) if not fence else None
        if m and opened is not None:
            raise BenchError(f"{where}:{number}: a block opened inside the block of line {opened[0]}; "
                             f"close that one with {CLOSE} first")
        if m:
            opened = (number, m["file"])
            content = read(m["file"]).rstrip("\n")
            out += [line, content + "\n" if content else ""]
            blocks += 1
        elif not fence and text == CLOSE:
            if opened is None:
                raise BenchError(f"{where}:{number}: {CLOSE} with no <!-- bench: FILE --> before it")
            opened = None
            out.append(line)
        elif opened is None:
            out.append(line)
    if opened is not None:
        raise BenchError(f"{where}:{opened[0]}: <!-- bench: {opened[1]} --> has no {CLOSE} after it")
    return "".join(out), blocks


def update_page(page: Path) -> tuple[int, bool]:
    """Fill ``page``'s blocks from the files they name (relative to the page); write it if it changed.

    Returns the number of blocks and whether the page was written.
    """
    def read(name: str) -> str:
        path = page.parent / name
        try:
            return path.read_text(encoding="utf-8")
        except OSError as e:
            stem = Path(name).stem
            how = f"; write it with `wetcloth bench {stem} --out {path.parent}`" if stem in BENCHMARKS else ""
            raise BenchError(f"{page}: <!-- bench: {name} -->: cannot read {path} ({e.strerror or e}){how}") from None

    old = page.read_text(encoding="utf-8")
    new, blocks = splice(old, read, where=str(page))
    if new != old:
        atomic_write(page, new)
    return blocks, new != old


def run(args) -> int:
    folder = Path(args.docs)
    if not folder.is_dir():
        raise BenchError(f"--docs {folder}: not a folder; expected the folder of the Markdown pages (default docs)")
    total = 0
    # The docs pages, and the README beside the folder (its table for choosing an integrator).
    readme = folder.resolve().parent / "README.md"
    for page in [*sorted(folder.glob("*.md")), *([readme] if readme.is_file() else [])]:
        blocks, written = update_page(page)
        total += blocks
        if blocks:
            print(f"{page}: {blocks} block{'s' if blocks != 1 else ''}, {'updated' if written else 'unchanged'}")
    if not total:
        raise BenchError(f"--docs {folder}: no page there has a <!-- bench: FILE --> block")
    return 0
