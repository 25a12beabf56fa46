"""The README's promises: its Python example runs, its commands parse, its links lead to files in the repository."""

import argparse
import contextlib
import io
import re
import shlex
from pathlib import Path
from urllib.parse import unquote

import pytest

from wetcloth.cli import parser

REPO = Path(__file__).resolve().parent.parent
README_PATH = REPO / "README.md"
README = README_PATH.read_text()
PAGES = [README_PATH, *sorted((REPO / "docs").glob("*.md"))]
SHELLS = ("", "sh", "bash", "shell", "console")  # the code blocks whose lines are commands
FENCED = re.compile(r"^ *(```|~~~).*?\n.*?^ *\1 *$", re.M | re.S)


def page_id(path: Path, repo: Path = REPO) -> str:
    return str(path.relative_to(repo))


def test_readme_python_example_runs():
    """The example under 'Python' runs as written and reports a finite, lifted, sealed cloth."""
    block = re.search(r"## Python\n\n```python\n(.*?)```", README, re.S).group(1)
    scope: dict = {}
    exec(compile(block, "README.md", "exec"), scope)
    s = scope["sim"].summary()
    assert s["finite"] and s["pull_height_m"] > 0.05
    assert s["sealed_pockets"] >= 1 and s["pocket_pressure_pa"] < 101325.0


def test_quickstart_has_exactly_two_commands_and_ci_runs_the_test_one():
    """The quickstart is two commands; .ci/run ends with the second one's test command."""
    block = re.search(r"## Quickstart\n\n```sh\n(.*?)```", README, re.S).group(1)
    commands = [line for line in block.splitlines() if line.strip()]
    assert len(commands) == 2
    test_command = commands[1].split("&&")[-1].strip()
    ci = (Path(__file__).resolve().parent.parent / ".ci" / "run").read_text()
    assert test_command in ci


# ---------------------------------------------------------------- the commands shown


def wetcloth_commands(text: str) -> list[list[str]]:
    """Every ``wetcloth ...`` command in the page's fenced code blocks, as tokens after ``wetcloth``.

    A backslash continues a line, ``#`` starts a comment, and ``&&``, ``||``, ``;`` and a lone ``|``
    separate commands (``speed|peer`` inside a word is a choice the text offers, kept as one token).
    """
    out = []
    for block in (m.group(0) for m in FENCED.finditer(text)):
        if block.lstrip(" `~").split("\n", 1)[0].strip() not in SHELLS:
            continue
        for line in block.replace("\\\n", " ").splitlines()[1:-1]:
            tokens = shlex.split(line.strip().removeprefix("$ "), comments=True)
            command: list[str] = []
            for token in tokens + [";"]:
                if token in ("&&", "||", ";", "|"):
                    if command[:1] == ["wetcloth"]:
                        out.append(command[1:])
                    command = []
                else:
                    command.append(token)
    return out


def subcommands(p: argparse.ArgumentParser) -> dict[str, argparse.ArgumentParser]:
    return next((a.choices for a in p._actions if isinstance(a, argparse._SubParsersAction)), {})


def command_problems(tokens: list[str]) -> list[str]:
    """What is wrong with one shown command: an unknown subcommand, a --help that fails, an unknown flag.

    ``[X]`` and ``A|B`` in a subcommand's place are read as the choices the text offers; each is checked.
    """
    shown = "wetcloth " + " ".join(tokens)
    problems = []
    p = parser()
    routes: list[tuple[list[str], argparse.ArgumentParser]] = [([], p)]
    rest = list(tokens)
    while rest and routes and subcommands(routes[0][1]) and not rest[0].startswith("-"):
        word = rest.pop(0)
        choices = word.strip("[]").split("|")
        next_routes = []
        for path, sp in routes:
            for choice in choices:
                if choice not in subcommands(sp):
                    problems.append(f"{shown}: {' '.join(['wetcloth', *path])} has no subcommand {choice!r}")
                else:
                    next_routes.append(([*path, choice], subcommands(sp)[choice]))
        routes = next_routes
    flags = [t.lstrip("[").split("=")[0].rstrip("]") for t in rest if t.lstrip("[").startswith("-")]
    for path, sp in routes:
        if subcommands(sp):
            problems.append(f"{shown}: {' '.join(['wetcloth', *path])} needs a subcommand")
        help_text, code = io.StringIO(), None
        with contextlib.redirect_stdout(help_text):
            try:
                p.parse_args([*path, "--help"])
            except SystemExit as e:
                code = e.code
        if code != 0 or "usage:" not in help_text.getvalue():
            problems.append(f"{shown}: wetcloth {' '.join(path)} --help failed")
        known = {s for a in sp._actions for s in a.option_strings}
        problems += [f"{shown}: wetcloth {' '.join(path)} has no option {f}" for f in flags if f not in known]
    return problems


def test_the_command_check_finds_an_unknown_subcommand_and_flag():
    assert len(wetcloth_commands(README)) >= 3  # the README shows its commands in code blocks
    assert not command_problems(["bench", "speed|accuracy", "--quick", "--out", "DIR"])
    assert command_problems(["bench", "speed|nosuch", "--quick", "--no-such-flag"]) == [
        "wetcloth bench speed|nosuch --quick --no-such-flag: wetcloth bench has no subcommand 'nosuch'",
        "wetcloth bench speed|nosuch --quick --no-such-flag: wetcloth bench speed has no option --no-such-flag"]


@pytest.mark.parametrize("page", PAGES, ids=page_id)
def test_every_command_shown_parses(page):
    """Each ``wetcloth`` command in a code block names real subcommands (their --help succeeds) and known flags."""
    problems = [p for tokens in wetcloth_commands(page.read_text()) for p in command_problems(tokens)]
    assert not problems, "\n".join(problems)


# ---------------------------------------------------------------- the links


def prose(text: str) -> str:
    """The page without its fenced code blocks (their brackets are code, not links)."""
    return FENCED.sub("", text)


def link_targets(text: str) -> list[str]:
    """Targets of Markdown links and images, reference definitions and HTML src/href, outside code."""
    text = re.sub(r"`[^`\n]*`", "", prose(text))
    targets = re.findall(r"!?\[[^\]]*\]\(\s*<?([^)\s>]+)>?(?:\s+\"[^\"]*\")?\s*\)", text)
    targets += re.findall(r"^ {0,3}\[[^\]]+\]:\s*<?(\S+?)>?(?:\s|$)", text, re.M)
    targets += re.findall(r"(?:src|href)=\"([^\"]+)\"", text)
    return targets


def anchors(path: Path) -> set[str]:
    """The anchors GitHub makes for a page's headings (lower case, punctuation dropped, spaces to
    hyphens, a repeat numbered), and any explicit ``id``/``name``."""
    seen: dict[str, int] = {}
    out = set()
    for heading in re.findall(r"^ {0,3}#{1,6}\s+(.+?)\s*#*\s*$", prose(path.read_text()), re.M):
        slug = re.sub(r"[^\w\- ]", "", heading.lower()).replace(" ", "-")
        out.add(slug if slug not in seen else f"{slug}-{seen[slug]}")
        seen[slug] = seen.get(slug, 0) + 1
    return out | set(re.findall(r"(?:id|name)=\"([^\"]+)\"", path.read_text()))


def link_problems(page: Path, repo: Path = REPO) -> list[str]:
    problems = []
    for target in link_targets(page.read_text()):
        if re.match(r"[A-Za-z][A-Za-z0-9+.-]*:", target):  # https:, mailto: ...: not a file of the repository
            continue
        name, _, anchor = unquote(target).partition("#")
        path = (page.parent / name).resolve() if name else page
        where = f"{page_id(page, repo)}: {target}"
        if not path.is_relative_to(repo):
            problems.append(f"{where}: outside the repository")
        elif not path.exists():
            problems.append(f"{where}: no such file in the repository")
        elif anchor and path.suffix == ".md" and anchor not in anchors(path):
            problems.append(f"{where}: {page_id(path, repo)} has no heading #{anchor}")
    return problems


def outside_paths(page: Path, repo: Path = REPO) -> list[str]:
    """Relative paths the page names (in a link or a code span) that lead out of the repository."""
    text = prose(page.read_text())
    named = link_targets(text) + [m for span in re.findall(r"`([^`\n]+)`", text)
                                  for m in re.findall(r"(?<![\w./-])(\.\./[^\s`'\")\]]*)", span)]
    return [f"{page_id(page, repo)}: {p}: outside the repository" for p in named
            if not re.match(r"[A-Za-z][A-Za-z0-9+.-]*:", p)
            and not (page.parent / unquote(p).partition("#")[0]).resolve().is_relative_to(repo)]


def test_the_link_check_finds_what_a_clone_would_miss(tmp_path):
    """A missing file, a missing heading and a path out of the repository are each found; good links pass."""
    page = tmp_path / "docs" / "page.md"
    page.parent.mkdir()
    (tmp_path / "img.png").write_bytes(b"")
    page.write_text("# A page\n\n## Its second part, with `code`\n\n"
                    "[good](../img.png) ![good](../img.png \"title\") [here](#its-second-part-with-code) "
                    "[web](https://example.org) `[not a link](nowhere.md)`\n\n"
                    "[gone](missing.md) [no heading](#nowhere) [out](../../shared/x.md)\n\n"
                    "```\n[code](nowhere.md) ../../shared/ignored\n```\n\nthe thesis in `../../shared/reference/`\n")
    assert link_problems(page, tmp_path) == ["docs/page.md: missing.md: no such file in the repository",
                                   "docs/page.md: #nowhere: docs/page.md has no heading #nowhere",
                                   "docs/page.md: ../../shared/x.md: outside the repository"]
    assert outside_paths(page, tmp_path) == ["docs/page.md: ../../shared/x.md: outside the repository",
                                   "docs/page.md: ../../shared/reference/: outside the repository"]


@pytest.mark.parametrize("page", PAGES, ids=page_id)
def test_every_relative_link_resolves_to_a_file_in_the_repository(page):
    problems = link_problems(page)
    assert not problems, "\n".join(problems)


@pytest.mark.parametrize("page", PAGES, ids=page_id)
def test_no_path_leads_outside_the_repository(page):
    """A clone has nothing beside the repository: no link or path in a code span may lead out of it."""
    problems = outside_paths(page)
    assert not problems, "\n".join(problems)
