"""MkDocs hook: execute the example pages while building the site.

A page with the marker ``<!-- example: examples/NAME.py -->`` has its ```python blocks run in order
in one namespace, in an empty temporary directory (so, as in tests/test_docs.py, nothing of the
checkout is needed).  After each block the page shows what it printed and the figures (PNG) it
wrote, embedded as data URIs, and the warnings pwlreduce gave (a page that builds a composition the
paper shows to be wrong shows the warning a user would see).  An exception, or any other warning,
fails the build.
"""

from __future__ import annotations

import base64
import contextlib
import io
import os
import re
import tempfile
import time
import warnings
from pathlib import Path

FENCE = re.compile(r"^```(\w*)\n(.*?)^```\n?", re.S | re.M)
MARKER = "<!-- example: "


def _figures(workdir: Path, seen: set[Path]) -> list[str]:
    out = []
    for png in sorted(workdir.rglob("*.png")):
        if png in seen:
            continue
        seen.add(png)
        data = base64.b64encode(png.read_bytes()).decode("ascii")
        out.append(f"![{png.name}](data:image/png;base64,{data})\n")
    return out


def _shown_warnings(caught: list) -> list[str]:
    """The pwlreduce warnings of one block as text lines; any other warning is re-issued."""
    from pwlreduce.errors import SlowFastWarning

    lines = []
    for w in caught:
        if issubclass(w.category, SlowFastWarning):
            lines.append(f"{w.category.__name__}: {w.message}")
        else:
            warnings.warn_explicit(w.message, w.category, w.filename, w.lineno)
    return lines


def _run_page(markdown: str, name: str) -> str:
    parts: list[str] = []
    namespace: dict = {"__name__": "__main__"}
    seen: set[Path] = set()
    pos = 0
    cwd = os.getcwd()
    with tempfile.TemporaryDirectory(prefix="pwlreduce-docs-") as tmp:
        os.chdir(tmp)
        try:
            for i, m in enumerate(FENCE.finditer(markdown)):
                parts.append(markdown[pos : m.end()])
                pos = m.end()
                if m.group(1) != "python":
                    continue
                printed = io.StringIO()
                with contextlib.redirect_stdout(printed), warnings.catch_warnings(record=True) as caught:
                    warnings.simplefilter("always")
                    exec(compile(m.group(2), f"{name}, python block {i + 1}", "exec"), namespace)
                text = printed.getvalue().rstrip()
                text = "\n".join([text] * bool(text) + _shown_warnings(caught))
                if text:
                    parts.append(f"\n```text\n{text}\n```\n\n")
                parts.extend(_figures(Path(tmp), seen))
        finally:
            os.chdir(cwd)
            import matplotlib.pyplot as plt

            plt.close("all")
    parts.append(markdown[pos:])
    return "".join(parts)


def on_page_markdown(markdown, page, config, files, **kwargs):
    if MARKER not in markdown:
        return markdown
    t0 = time.perf_counter()
    out = _run_page(markdown, page.file.src_uri)
    print(f"INFO    -  executed {page.file.src_uri} in {time.perf_counter() - t0:.1f} s")
    return out
