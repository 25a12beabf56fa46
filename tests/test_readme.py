"""The README's promises: its Python example runs, its quickstart names real commands."""

import re
from pathlib import Path

README = (Path(__file__).resolve().parent.parent / "README.md").read_text()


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
