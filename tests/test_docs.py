"""The documentation runs: every code block of docs/ is part of a script that the tests run.

* every ```python block of a page is a verbatim part of the page's example script (named by the
  marker ``<!-- example: examples/NAME.py -->``); pages without a marker have no python blocks;
* every ```toml block is a verbatim part of a file in examples/;
* every script in examples/ runs (with an output directory as its argument) and writes files;
* every ``$ pwlreduce ...`` command of a page runs (in a scratch directory holding a copy of
  examples/, in the page's order); ``reproduce`` commands are only parsed (test_reproduce runs it);
* the links between the pages resolve.
"""

import os
import re
import shlex
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from pwlreduce import cli

ROOT = Path(__file__).resolve().parents[1]
DOCS = sorted((ROOT / "docs").glob("*.md"))
SCRIPTS = sorted((ROOT / "examples").glob("*.py"))
FENCE = re.compile(r"^```(\w*)\n(.*?)^```", re.S | re.M)


def _blocks(page: Path, lang: str) -> list[str]:
    return [body for kind, body in FENCE.findall(page.read_text()) if kind == lang]


def _example_of(page: Path) -> Path | None:
    m = re.search(r"<!-- example: (\S+) -->", page.read_text())
    return ROOT / m.group(1) if m else None


def test_there_is_a_tutorial_and_a_page_per_example():
    names = {p.name for p in DOCS}
    assert {"index.md", "tutorial.md", "example-bilinear-damping.md", "example-bilinear-stiffness.md",
            "reproduce.md"} <= names
    assert {p.name for p in SCRIPTS} >= {"tutorial.py", "bilinear_damping.py", "bilinear_stiffness.py"}


@pytest.mark.parametrize("page", DOCS, ids=lambda p: p.name)
def test_python_blocks_are_part_of_the_example_script(page):
    blocks = _blocks(page, "python")
    script = _example_of(page)
    if script is None:
        assert not blocks, f"{page.name} has python blocks but no '<!-- example: ... -->' marker"
        return
    text = script.read_text()
    assert blocks, f"{page.name} names {script.name} but shows none of its code"
    for body in blocks:
        assert body.strip("\n") in text, f"{page.name}: a python block is not verbatim in {script.name}:\n{body[:300]}"


@pytest.mark.parametrize("page", DOCS, ids=lambda p: p.name)
def test_toml_blocks_are_part_of_an_example_file(page):
    files = [p.read_text() for p in (ROOT / "examples").glob("*.toml")]
    for body in _blocks(page, "toml"):
        assert any(body.strip("\n") in f for f in files), f"{page.name}: a toml block is not in examples/*.toml"


@pytest.mark.parametrize("script", SCRIPTS, ids=lambda p: p.name)
def test_example_script_runs(script, tmp_path):
    out = tmp_path / "out"
    env = dict(os.environ, MPLBACKEND="Agg")
    proc = subprocess.run([sys.executable, str(script), str(out)], cwd=tmp_path, env=env,
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert proc.stdout.strip()
    assert any(out.iterdir()), f"{script.name} wrote nothing into its output directory"


@pytest.mark.parametrize("page", DOCS, ids=lambda p: p.name)
def test_console_commands_run(page, tmp_path, monkeypatch):
    shutil.copytree(ROOT / "examples", tmp_path / "examples")
    monkeypatch.chdir(tmp_path)
    parser = cli.build_parser()
    for body in _blocks(page, "console"):
        for line in body.splitlines():
            if not line.startswith("$ "):
                continue
            argv = shlex.split(line[2:])
            if argv[0] == "python":
                assert (ROOT / argv[1]).is_file(), line
                continue
            assert argv[0] == "pwlreduce", line
            if argv[1] == "reproduce":
                parser.parse_args(argv[1:])  # run by tests/test_reproduce.py
                continue
            assert cli.main(argv[1:]) == 0, line


@pytest.mark.parametrize("page", DOCS, ids=lambda p: p.name)
def test_links_resolve(page):
    for target in re.findall(r"\]\(([^)#\s]+\.md)(?:#[^)]*)?\)", page.read_text()):
        assert (page.parent / target).is_file(), f"{page.name}: broken link {target}"
