"""The tutorial as a Jupyter notebook: ``examples/tutorial.ipynb`` from ``docs/tutorial.md``.

Every ```python block of the page becomes a code cell, the text between them a markdown cell (the
other code blocks — toml, console — stay in the markdown); links to the other pages point into
``docs/``.  tests/test_docs.py checks that the committed notebook is what this writes, and runs it.

    python tools/notebook.py          # rewrites examples/tutorial.ipynb
"""

from __future__ import annotations

import re
import sys
from pathlib import Path

import nbformat

ROOT = Path(__file__).resolve().parents[1]
PAGE = ROOT / "docs" / "tutorial.md"
NOTEBOOK = ROOT / "examples" / "tutorial.ipynb"
FENCE = re.compile(r"^```(\w*)\n(.*?)^```\n?", re.S | re.M)
MARKER = re.compile(r"^<!-- example: \S+ -->\n+", re.M)
LINK = re.compile(r"\]\(([\w-]+\.md)(#[^)]*)?\)")


def cells(page_text: str) -> list[tuple[str, str]]:
    """``(kind, source)`` of the notebook's cells, kind ``"markdown"`` or ``"code"``."""
    text = LINK.sub(lambda m: f"](../docs/{m.group(1)}{m.group(2) or ''})", MARKER.sub("", page_text))
    out: list[tuple[str, str]] = []
    pos = 0
    for m in FENCE.finditer(text):
        if m.group(1) != "python":
            continue
        prose = text[pos : m.start()].strip("\n")
        if prose:
            out.append(("markdown", prose))
        out.append(("code", m.group(2).rstrip("\n")))
        pos = m.end()
    tail = text[pos:].strip("\n")
    if tail:
        out.append(("markdown", tail))
    return out


def notebook(page_text: str) -> nbformat.NotebookNode:
    """The notebook of a page (cell ids numbered, so that regenerating it changes nothing)."""
    nb = nbformat.v4.new_notebook()
    nb.metadata = {
        "kernelspec": {"name": "python3", "display_name": "Python 3", "language": "python"},
        "language_info": {"name": "python"},
    }
    for i, (kind, source) in enumerate(cells(page_text)):
        cell = nbformat.v4.new_code_cell(source) if kind == "code" else nbformat.v4.new_markdown_cell(source)
        cell.id = f"cell-{i:02d}"
        nb.cells.append(cell)
    return nb


def main() -> int:
    nbformat.write(notebook(PAGE.read_text()), NOTEBOOK)
    print("wrote", NOTEBOOK.relative_to(ROOT))
    return 0


if __name__ == "__main__":
    sys.exit(main())
