"""The import structure of the package: no cycles, and imports only go down the layers.

Every import of a pwlreduce module in ``src/pwlreduce/**/*.py`` counts, at module level and inside
functions alike (a function-local import hides a cycle from Python, not from this test); only
imports under ``if TYPE_CHECKING:`` (never executed) are left out.  The
layers, lowest first, are the package's folders (a module may import modules of its own layer or
below; within a layer the graph must still be acyclic):

0. ``errors``, ``_util``, ``examples`` — exceptions, small helpers and the example files (numpy
   and the standard library only);
1. the systems: ``system/`` (the hinge form, the paper's CPWL front end, the forcing),
   ``symbolic/``, ``files/`` (system files and FRC files), ``models/`` (the shipped systems), and
   the package itself (``pwlreduce/__init__.py``: it imports ``errors`` and loads the public names
   of the layers above on first access);
2. ``runtime/`` — the runtime form of a model and its region selector.  It sits *below* the
   reduction layer: ``reduction`` builds and takes :class:`~pwlreduce.runtime.PWAModel` objects;
3. ``reduction/`` — manifolds, the full and reduced models, the convergence LMI and checks;
4. ``engine/`` — the simulator;
5. ``periodic`` — period maps and shooting on the engine;
6. ``branches/`` — continuation, and ``sensitivity/`` — parameter sensitivities of periodic orbits;
7. ``frc`` — sweeps and :func:`~pwlreduce.frc.compute_frc`, which dispatches to ``branches``, and
   ``charts/`` — two-parameter continuation of codim-1 points (on ``branches`` and ``sensitivity``);
8. ``studies/`` — parameter studies, the order study, the near-field choice and the measures;
9. ``plot``;
10. the top: ``reproduce/``, ``cli/`` and the ``python -m`` entry points (``__main__``, and the
    ``__main__`` of a package such as ``examples/__main__.py``: it runs its command from ``cli/``).

The command-line parsers live in ``cli/`` only: no other module imports argparse.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

PKG = Path(__file__).resolve().parents[1] / "src" / "pwlreduce"

LAYERS: list[tuple[str, ...]] = [
    ("errors", "_util", "examples"),
    ("system", "symbolic", "files", "models", ""),
    ("runtime",),
    ("reduction",),
    ("engine",),
    ("periodic",),
    ("branches", "sensitivity"),
    ("frc", "charts"),
    ("studies",),
    ("plot",),
    ("reproduce", "cli", "__main__"),
]


def _module_name(path: Path) -> str:
    """'pwlreduce.engine.exact' for src/pwlreduce/engine/exact.py ('pwlreduce' for __init__)."""
    parts = list(path.relative_to(PKG.parent).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts = parts[:-1]
    return ".".join(parts)


def _imports(path: Path, modules: set[str]) -> set[str]:
    """The pwlreduce modules ``path`` imports, anywhere in the file."""
    name = _module_name(path)
    package = name if path.name == "__init__.py" else name.rpartition(".")[0]
    out: set[str] = set()
    tree = ast.parse(path.read_text(), filename=str(path))
    # imports for type checkers only (``if TYPE_CHECKING:``) never run: they are no dependency
    typing_only = {
        id(n)
        for block in ast.walk(tree)
        if isinstance(block, ast.If) and isinstance(block.test, ast.Name) and block.test.id == "TYPE_CHECKING"
        for stmt in block.body
        for n in ast.walk(stmt)
    }
    for node in ast.walk(tree):
        if id(node) in typing_only:
            continue
        if isinstance(node, ast.Import):
            targets = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")
                base = base[: len(base) - node.level + 1]
                stem = ".".join(base + ([node.module] if node.module else []))
            else:
                stem = node.module or ""
            # `from . import x` / `from .pkg import mod` import modules; `from .mod import name` the module
            targets = [f"{stem}.{a.name}" if f"{stem}.{a.name}" in modules else stem for a in node.names]
        else:
            continue
        for target in targets:
            while target and target not in modules:
                target = target.rpartition(".")[0]
            if target and target.startswith("pwlreduce") and target != name:
                out.add(target)
    return out


def _graph() -> dict[str, set[str]]:
    files = sorted(PKG.rglob("*.py"))
    modules = {_module_name(f) for f in files}
    return {_module_name(f): _imports(f, modules) for f in files}


def _layer(module: str) -> int:
    rel = module.removeprefix("pwlreduce").removeprefix(".")
    top = rel.split(".")[0]
    if rel.split(".")[-1] == "__main__":  # a `python -m` entry point runs a command of the top layer
        top = "__main__"
    for i, names in enumerate(LAYERS):
        if top in names:
            return i
    raise AssertionError(f"module {module} is in no layer of tests/test_layers.py: add it to LAYERS")


def _cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """The strongly connected components with more than one module (Tarjan)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on: set[str] = set()
    out: list[list[str]] = []

    def visit(v):
        index[v] = low[v] = len(index)
        stack.append(v)
        on.add(v)
        for w in graph.get(v, ()):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                out.append(sorted(comp))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return out


def test_the_graph_is_complete():
    graph = _graph()
    # the imports the tests rely on are seen, module level and function-local alike
    assert "pwlreduce.files.frc_file" in graph["pwlreduce.branches.result"]
    assert "pwlreduce.branches" in graph["pwlreduce.frc"]
    assert "pwlreduce.engine.exact" in graph["pwlreduce.periodic"]
    assert "pwlreduce.engine._kernels" in graph["pwlreduce.engine.exact"]  # `from . import _kernels`
    for module in graph:
        _layer(module)


def test_no_import_cycles():
    assert _cycles(_graph()) == []


def test_imports_go_down_the_layers():
    graph = _graph()
    upward = sorted(
        f"{a} (layer {_layer(a)}) imports {b} (layer {_layer(b)})"
        for a, targets in graph.items()
        for b in targets
        if _layer(b) > _layer(a)
    )
    assert upward == []


@pytest.mark.parametrize("module", ["pwlreduce.reduction.checks", "pwlreduce.studies", "pwlreduce.reproduce"])
def test_nothing_below_the_cli_imports_the_cli(module):
    assert not any(m == "pwlreduce.cli" or m.startswith("pwlreduce.cli.") for m in _graph()[module])


def test_main_modules_are_entry_points_of_the_top_layer():
    graph = _graph()
    assert _layer("pwlreduce.examples.__main__") == _layer("pwlreduce.cli") == len(LAYERS) - 1
    assert "pwlreduce.cli.examples" in graph["pwlreduce.examples.__main__"]
    assert not any(m.startswith("pwlreduce.cli") for m in graph["pwlreduce.examples"])


def _imports_argparse(path: Path) -> bool:
    tree = ast.parse(path.read_text(), filename=str(path))
    for node in ast.walk(tree):
        if isinstance(node, ast.Import) and any(a.name.split(".")[0] == "argparse" for a in node.names):
            return True
        if isinstance(node, ast.ImportFrom) and not node.level and (node.module or "").split(".")[0] == "argparse":
            return True
    return False


def test_argparse_only_in_the_cli():
    users = sorted(str(f.relative_to(PKG)) for f in PKG.rglob("*.py") if _imports_argparse(f))
    outside = [u for u in users if not u.startswith("cli/")]
    assert outside == []
    assert "cli/_common.py" in users and "cli/examples.py" in users  # the finder sees them


def test_cycle_finder_finds_a_cycle():
    assert _cycles({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}) == [["a", "b", "c"]]
