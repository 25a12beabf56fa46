"""The benchmarks write their own docs: each table says its command and cores; `wetcloth bench docs` splices them in."""

import json
import os
import re
import shlex

import pytest

from wetcloth.bench.common import Output
from wetcloth.cli import main

PAGE = """# Benchmarks

Hand-written text before.

<!-- bench: bench/speed.md -->
| an old | table |
<!-- /bench -->

Between the blocks.

<!-- bench: bench/peer.md -->
<!-- /bench -->

How a page includes a table (left as it is, inside a code block):

```markdown
<!-- bench: bench/nothing-here.md -->
<!-- /bench -->
```
"""


def cli(capsys, *argv):
    rc = main([str(a) for a in argv])
    out, err = capsys.readouterr()
    return rc, out, err


def docs_folder(tmp_path, page=PAGE):
    docs = tmp_path / "docs"
    (docs / "bench").mkdir(parents=True)
    (docs / "benchmarks.md").write_text(page)
    (docs / "bench" / "speed.md").write_text("Speed\n\n| a | b |\n|---|---|\n| 1 | 2 |\n")
    (docs / "bench" / "peer.md").write_text("Peer\n\n| c |\n|---|\n| 3 |\n\n")
    return docs


def test_each_block_gets_the_current_file_and_nothing_else_changes(tmp_path, capsys):
    docs = docs_folder(tmp_path)
    rc, out, err = cli(capsys, "bench", "docs", "--docs", docs)
    assert rc == 0, err
    page = (docs / "benchmarks.md").read_text()
    assert page == PAGE.replace("| an old | table |\n", "Speed\n\n| a | b |\n|---|---|\n| 1 | 2 |\n").replace(
        "<!-- bench: bench/peer.md -->\n", "<!-- bench: bench/peer.md -->\nPeer\n\n| c |\n|---|\n| 3 |\n")
    assert out.strip() == f"{docs / 'benchmarks.md'}: 2 blocks, updated"

    # Run again: the same page, byte for byte, and it says so; a new table replaces the old one.
    assert cli(capsys, "bench", "docs", "--docs", docs)[1].strip().endswith("2 blocks, unchanged")
    assert (docs / "benchmarks.md").read_text() == page
    (docs / "bench" / "speed.md").write_text("Speed, measured again\n")
    assert cli(capsys, "bench", "docs", "--docs", docs)[0] == 0
    again = (docs / "benchmarks.md").read_text()
    assert "<!-- bench: bench/speed.md -->\nSpeed, measured again\n<!-- /bench -->\n" in again
    assert "| 1 | 2 |" not in again
    assert not [p for p in docs.iterdir() if p.name.startswith(".")]  # no temporary files left


def test_the_readme_beside_the_docs_folder_is_filled_too(tmp_path, capsys):
    """The README (in the docs folder's parent) includes a table the same way, by a path relative to it."""
    docs = docs_folder(tmp_path)
    readme = tmp_path / "README.md"
    readme.write_text("# Project\n\n<!-- bench: docs/bench/peer.md -->\nold\n<!-- /bench -->\n\nAfter.\n")
    rc, out, err = cli(capsys, "bench", "docs", "--docs", docs)
    assert rc == 0, err
    assert readme.read_text() == "# Project\n\n<!-- bench: docs/bench/peer.md -->\nPeer\n\n| c |\n|---|\n| 3 |\n" \
                                 "<!-- /bench -->\n\nAfter.\n"
    assert f"{readme}: 1 block, updated" in out


@pytest.mark.parametrize("page, fragments", [
    ("<!-- bench: bench/accuracy.md -->\n<!-- /bench -->\n",
     ["benchmarks.md", "bench/accuracy.md", "cannot read", "wetcloth bench accuracy --out"]),
    ("text\n<!-- bench: bench/speed.md -->\nno end\n", ["benchmarks.md:2", "has no <!-- /bench -->"]),
    ("<!-- /bench -->\n", ["benchmarks.md:1", "with no <!-- bench: FILE --> before it"]),
    ("<!-- bench: bench/speed.md -->\n<!-- bench: bench/peer.md -->\n<!-- /bench -->\n",
     ["benchmarks.md:2", "opened inside the block of line 1"]),
    ("# no blocks\n", ["--docs", "no page there has a <!-- bench: FILE --> block"]),
])
def test_a_broken_page_is_one_line_and_is_left_as_it_was(tmp_path, capsys, page, fragments):
    docs = docs_folder(tmp_path, page)
    rc, out, err = cli(capsys, "bench", "docs", "--docs", docs)
    lines = err.strip().splitlines()
    assert rc == 2 and len(lines) == 1 and "Traceback" not in err, err
    for f in fragments:
        assert f in lines[0], (f, lines[0])
    assert (docs / "benchmarks.md").read_text() == page


def test_docs_that_is_not_a_folder_is_one_line(tmp_path, capsys):
    rc, out, err = cli(capsys, "bench", "docs", "--docs", tmp_path / "missing")
    assert rc == 2 and err.count("\n") == 1 and "--docs" in err and "not a folder" in err, err


def test_a_written_table_says_its_command_and_the_cores_and_no_time(tmp_path, capsys, monkeypatch):
    """Through the command line: every table in the .md ends with the command as typed and os.cpu_count()."""
    import wetcloth.bench.extremes as extremes

    def run(args):  # a benchmark that writes two tables at once, instead of minutes of simulation
        out = Output("extremes", args.json, args.out, None)
        out.row({"table": "extremes", "a": 1.0})
        out.table("First", ["a"], [[1.0]])
        out.table("Second", ["b"], [[2]], note="a note")
        out.finish()
        return 0

    monkeypatch.setattr(extremes, "run", run)
    argv = ["bench", "extremes", "--quick", "--out", str(tmp_path / "bench dir")]
    rc, stdout, err = cli(capsys, *argv)
    assert rc == 0, err
    text = (tmp_path / "bench dir" / "extremes.md").read_text()
    n = os.cpu_count()
    made_by = f"Made by `wetcloth {shlex.join(argv)}` on a machine with {n} core{'s' if n != 1 else ''}."
    assert text.count(made_by) == 2
    assert text.index("First") < text.index(made_by) < text.index("Second") < text.rindex(made_by)
    assert made_by not in stdout  # the terminal's tables answer the command just typed
    assert not re.search(r"\d{4}-\d\d-\d\d|\d\d?:\d\d|UTC|load", text)
    (line,) = (tmp_path / "bench dir" / "extremes.jsonl").read_text().splitlines()
    assert json.loads(line) == {"table": "extremes", "a": 1.0, "command": f"wetcloth {shlex.join(argv)}", "cores": n}


def test_rows_drawn_again_keep_the_command_and_cores_that_measured_them(tmp_path):
    """`bench accuracy --from` re-emits saved rows: their tables name the runs that measured them, not the redraw."""
    out = Output("accuracy", False, tmp_path, None)
    out.row({"table": "accuracy", "a": 1, "command": "wetcloth bench accuracy --out a", "cores": 16})
    out.row({"table": "accuracy", "a": 2, "command": "wetcloth bench accuracy --out b", "cores": 16})
    out.row({"table": "accuracy", "a": 3, "command": "wetcloth bench accuracy --out a", "cores": 16})
    out.table("Accuracy", ["a"], [[1], [2], [3]])
    out.finish()
    assert (tmp_path / "accuracy.md").read_text().endswith(
        "\nMade by `wetcloth bench accuracy --out a` and `wetcloth bench accuracy --out b` on a machine with 16 cores.\n")
    assert [json.loads(line)["command"][-1] for line in (tmp_path / "accuracy.jsonl").read_text().splitlines()] == [
        "a", "b", "a"]
