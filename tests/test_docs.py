"""The documentation runs as written, from any directory.

* every ```python block of a page is part of the page's example script (the marker
  ``<!-- example: examples/NAME.py -->``), and the script is nothing but those blocks in the page's
  order (plus its docstring and comments); pages without a marker have no python blocks;
* the python blocks of README.md and of every page run, joined in order, from an empty temporary
  directory (so they need no file of the checkout: the example systems come from
  ``pwlreduce.examples``).  The tutorial's blocks run as the notebook examples/tutorial.ipynb,
  which is checked to be exactly the page's code (tools/notebook.py); the other pages' blocks run
  as a script.  Running a page's blocks is running its script;
* every ```toml block is a verbatim part of a shipped example file;
* every ``$ pwlreduce ...`` command of a page runs (in a scratch directory, in the page's order,
  ``$ python -m pwlreduce.examples ...`` included); ``reproduce`` commands are only parsed
  (test_reproduce runs it); every ``pwlreduce`` command of README.md parses;
* the links between the pages resolve.
"""

from __future__ import annotations

import ast
import importlib.util
import os
import re
import shlex
import subprocess
import sys
from pathlib import Path

import pytest

from pwlreduce import cli
from pwlreduce.cli import examples as pr_examples

ROOT = Path(__file__).resolve().parents[1]
DOCS = sorted((ROOT / "docs").glob("*.md"))
README = ROOT / "README.md"
SCRIPTS = sorted((ROOT / "examples").glob("*.py"))
PACKAGED = ROOT / "src" / "pwlreduce" / "examples"
FENCE = re.compile(r"^```(\w*)\n(.*?)^```", re.S | re.M)
TUTORIAL = ROOT / "docs" / "tutorial.md"
NOTEBOOK = ROOT / "examples" / "tutorial.ipynb"


def _blocks(page: Path, lang: str) -> list[str]:
    return [body for kind, body in FENCE.findall(page.read_text()) if kind == lang]


def _example_of(page: Path) -> Path | None:
    m = re.search(r"<!-- example: (\S+) -->", page.read_text())
    return ROOT / m.group(1) if m else None


def _notebook_tool():
    spec = importlib.util.spec_from_file_location("_notebook_tool", ROOT / "tools" / "notebook.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_there_is_a_tutorial_and_a_page_per_example():
    names = {p.name for p in DOCS}
    assert {
        "index.md",
        "tutorial.md",
        "example-bilinear-damping.md",
        "example-bilinear-stiffness.md",
        "reproduce.md",
    } <= names
    assert {p.name for p in SCRIPTS} >= {"tutorial.py", "bilinear_damping.py", "bilinear_stiffness.py"}


@pytest.mark.parametrize("page", DOCS, ids=lambda p: p.name)
def test_example_script_is_the_pages_python_blocks(page):
    blocks = _blocks(page, "python")
    script = _example_of(page)
    if script is None:
        assert not blocks, f"{page.name} has python blocks but no '<!-- example: ... -->' marker"
        return
    text = script.read_text()
    assert blocks, f"{page.name} names {script.name} but shows none of its code"
    pieces, pos = [], 0
    for body in blocks:
        i = text.find(body.strip("\n"), pos)
        assert i >= 0, f"{page.name}: a python block is not in {script.name} (after the previous one):\n{body[:300]}"
        pieces.append(text[pos:i])
        pos = i + len(body.strip("\n"))
    pieces.append(text[pos:])
    head = ast.parse(pieces[0]).body
    assert len(head) <= 1 and all(isinstance(n, ast.Expr) and isinstance(n.value, ast.Constant) for n in head), (
        f"{script.name}: only its docstring may come before the first block"
    )
    for piece in pieces[1:]:
        extra = [ln for ln in piece.splitlines() if ln.strip() and not ln.lstrip().startswith("#")]
        assert not extra, f"{script.name} has code that {page.name} does not show: {extra[:3]}"
    assert set(SCRIPTS) == {p for p in (_example_of(d) for d in DOCS) if p}, "every script belongs to a page"


RUN_AS_SCRIPT = [README] + [p for p in DOCS if _blocks(p, "python") and p != TUTORIAL]


@pytest.mark.parametrize("page", RUN_AS_SCRIPT, ids=lambda p: p.name)
def test_python_blocks_run_from_an_empty_directory(page, tmp_path):
    code = "\n".join(_blocks(page, "python"))
    (tmp_path / "blocks.py").write_text(code)
    run = tmp_path / "run"
    run.mkdir()
    env = dict(os.environ, MPLBACKEND="Agg")
    proc = subprocess.run(
        [sys.executable, str(tmp_path / "blocks.py")], cwd=run, env=env, capture_output=True, text=True, timeout=300
    )
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert proc.stdout.strip()
    if _example_of(page) is not None:
        written = list((run / "example-output").rglob("*"))
        assert any(p.suffix == ".png" for p in written), f"{page.name} wrote no figure: {written}"


def test_the_notebook_is_the_tutorials_code():
    import nbformat

    nb = nbformat.read(NOTEBOOK, as_version=4)
    nbformat.validate(nb)
    expected = _notebook_tool().cells(TUTORIAL.read_text())
    assert [(c.cell_type, c.source) for c in nb.cells] == expected, "run `python tools/notebook.py`"
    code = [src for kind, src in expected if kind == "code"]
    assert code == [b.rstrip("\n") for b in _blocks(TUTORIAL, "python")]
    assert all(not c.get("outputs") for c in nb.cells if c.cell_type == "code"), "commit the notebook without outputs"


def test_the_notebook_runs_from_an_empty_directory(tmp_path):
    import nbformat
    from nbclient import NotebookClient

    nb = nbformat.read(NOTEBOOK, as_version=4)
    NotebookClient(nb, timeout=180, kernel_name="python3", resources={"metadata": {"path": str(tmp_path)}}).execute()
    printed = "".join(o.get("text", "") for c in nb.cells if c.cell_type == "code" for o in c.outputs)
    assert "mixed-switch eps = 0.01 states ('x', 'v', 'q')" in printed
    assert "main resonance of the full model at Omega =" in printed
    out = tmp_path / "example-output" / "tutorial"
    assert (out / "frc_x.png").stat().st_size > 1000
    assert {p.name for p in out.glob("frc_*.csv")} == {
        f"frc_{v}.csv" for v in ("full", "min", "max", "far-field", "auto")
    }


@pytest.mark.parametrize("page", DOCS, ids=lambda p: p.name)
def test_toml_blocks_are_part_of_a_shipped_example_file(page):
    files = [p.read_text() for p in PACKAGED.glob("*.toml")]
    for body in _blocks(page, "toml"):
        assert any(body.strip("\n") in f for f in files), (
            f"{page.name}: a toml block is not in pwlreduce/examples/*.toml"
        )


@pytest.mark.parametrize("page", DOCS, ids=lambda p: p.name)
def test_console_commands_run(page, tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    parser = cli.build_parser()
    for body in _blocks(page, "console"):
        for line in body.splitlines():
            if not line.startswith("$ "):
                continue
            argv = shlex.split(line[2:])
            if argv[:3] == ["python", "-m", "pwlreduce.examples"]:
                assert pr_examples.main(argv[3:]) == 0, line
                continue
            if argv[0] == "python":
                assert (ROOT / argv[1]).is_file(), line  # the page's blocks run above
                assert len(argv) == 2, f"{line}: the scripts take no arguments"
                continue
            assert argv[0] == "pwlreduce", line
            if argv[1] == "reproduce":
                parser.parse_args(argv[1:])  # run by tests/test_reproduce.py
                continue
            assert cli.main(argv[1:]) == 0, line


def _readme_commands() -> list[list[str]]:
    commands = []
    for body in _blocks(README, "sh"):
        for line in body.replace("\\\n", " ").splitlines():
            argv = shlex.split(line, comments=True)
            if argv and argv[0] == "pwlreduce":
                commands.append(argv)
    return commands


def test_readme_commands_parse():
    commands = _readme_commands()
    assert len(commands) >= 10
    parser = cli.build_parser()
    for argv in commands:
        assert "|" not in argv and not any(a.startswith("[") for a in argv), f"not a real command line: {argv}"
        args = parser.parse_args(argv[1:])  # a usage error raises (no SystemExit from this parser)
        assert args.command == argv[1]
    studies = [a for a in commands if a[1] == "study"]
    assert {"--workers", "--dask"} <= {x for a in studies for x in a}


@pytest.mark.parametrize("page", DOCS + [README], ids=lambda p: p.name)
def test_links_resolve(page):
    for target in re.findall(r"\]\(([^)#\s]+\.md)(?:#[^)]*)?\)", page.read_text()):
        assert (page.parent / target).is_file(), f"{page.name}: broken link {target}"
