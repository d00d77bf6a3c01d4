"""The model catalog: built-in model names, system files and ``--set`` values → systems.

What the command line's model arguments (``MODEL`` | ``--model MODEL`` | ``--system FILE``,
``--set NAME=VALUE``, ``--eps E``) select, as plain arguments, for every layer that needs it (the
CLI, :mod:`checks <pwlreduce.reduction.checks>`, :mod:`studies <pwlreduce.studies>`), so nothing
below the CLI imports the CLI (the CLI reads its parsed arguments itself, :mod:`pwlreduce.cli._common`).

* :data:`MODELS`, :func:`get_model`, :func:`model_names`, :func:`eps_defaults` — the registry
  (:mod:`pwlreduce.models`);
* :data:`VARIANTS` — the model variants (with ``auto``) of :func:`pwlreduce.reduction.build_model`;
* :func:`load` — the symbolic and the numeric system of a model name or a system file, parameter
  values and ε (``symbolic=False``: the numeric system only, no sympy for a built-in model);
* :func:`check_no_eps` — refuse ε among the parameter values;
* :func:`system_builder` — ``(default ε, build(eps, values))`` of a model or a system file (the
  file read once per process, for studies).

A system file with ``[[element]]`` tables (several piecewise-linear elements) gives a
:class:`~pwlreduce.system.hinge.HingeSystem` and a :class:`~pwlreduce.symbolic.hinge.SymbolicHingeSystem`
wherever a one-element file gives a CPWLSystem and a SymbolicSystem; the commands dispatch on the
system's type (:func:`is_hinge`).

sympy is imported only for system files and symbolic forms.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from pathlib import Path
from typing import TYPE_CHECKING, Any, NamedTuple

from .._util import VARIANTS
from ..errors import ParameterError
from .paper import MODELS, ModelSpec, get_model

if TYPE_CHECKING:  # for the annotations only (the layers stay as they are at run time)
    from ..symbolic import SymbolicSystem
    from ..symbolic.hinge import SymbolicHingeSystem
    from ..system.cpwl import CPWLSystem
    from ..system.hinge import HingeSystem

__all__ = [
    "MODELS",
    "VARIANTS",
    "STRUCTURE_EPS",
    "LoadedModel",
    "get_model",
    "model_names",
    "eps_defaults",
    "check_no_eps",
    "load",
    "system_builder",
    "read_system_file_cached",
    "is_hinge",
]

#: ε used only to build the numeric structure when a system file sets no ε and none is given
STRUCTURE_EPS = 0.01


class LoadedModel(NamedTuple):
    """What :func:`load` returns: unpack as ``symbolic, system = ...``."""

    symbolic: SymbolicSystem | SymbolicHingeSystem | None  # None when not built (or none exists: the hinge models)
    system: CPWLSystem | HingeSystem


def is_hinge(system) -> bool:
    """Whether a (numeric or symbolic) system has several-element hinge form (an ``[[element]]``
    file or a hinge model) rather than one switching hyperplane."""
    return hasattr(system, "elements")


def model_names() -> tuple[str, ...]:
    """The built-in models' command-line names, in registry order."""
    return tuple(MODELS)


def eps_defaults() -> dict[str, float]:
    """{model name: default ε} (the values of the paper's main figures)."""
    return {name: spec.eps for name, spec in MODELS.items()}


# -- parameter values ---------------------------------------------------------------------------
def check_no_eps(values: Mapping[str, Any], how: str = "--eps E") -> None:
    """Reject ε among ``--set`` values (it is not a model parameter).

    Raises
    ------
    ParameterError
        "--set eps=...: ε is not a model parameter; give it with <how>".
    """
    for name in values:
        if name in ("eps", "epsilon"):
            raise ParameterError(f"--set {name}=...: ε is not a model parameter; give it with {how}")


# -- systems ------------------------------------------------------------------------------------
_SYSTEM_FILES: dict = {}


def read_system_file_cached(path):
    """A system file (:func:`pwlreduce.files.system_file.read_system_file`) read once per process and
    again when it changes on disk."""
    from ..files.system_file import read_system_file

    p = Path(path)
    try:
        key = (str(p.resolve()), p.stat().st_mtime_ns)
    except OSError:
        return read_system_file(p)  # raises the OSError with the file name
    if key not in _SYSTEM_FILES:
        _SYSTEM_FILES.clear()
        _SYSTEM_FILES[key] = read_system_file(p)
    return _SYSTEM_FILES[key]


def load(
    model: str | None = None,
    system_file: str | None = None,
    values: Mapping[str, float] | None = None,
    eps: float | None = None,
    *,
    require_eps: bool = True,
    symbolic: bool | None = None,
) -> LoadedModel:
    """The SymbolicSystem and the numeric CPWLSystem of a built-in model or a system file.

    Parameters
    ----------
    model : str, optional
        A name in :data:`MODELS` …
    system_file : str, optional
        … or a TOML system file (exactly one of the two).
    values : mapping, optional
        Parameter overrides (``--set``).
    eps : float, optional
        ε; default the model's (the registry's, or the file's ``eps``).
    require_eps : bool
        For a system file without ``eps`` and no ``eps``: an error (True) or the placeholder
        :data:`STRUCTURE_EPS` (for output that does not depend on ε).
    symbolic : bool or None
        Build the symbolic system: True always, False never (the result's ``symbolic`` is None
        for a built-in model, and sympy is not imported), None for every model except generated
        families (the chain, slow for large members).  A system file always gives it.

    Returns
    -------
    LoadedModel

    Raises
    ------
    ParameterError
        For neither or both of model and file, an unknown parameter in ``values``, or no ε.
    SystemFileError, ContinuityError, OSError
        From reading the system file.
    """
    if (model is None) == (system_file is None):
        raise ParameterError("give either a model name or a system file, not both or neither")
    values = dict(values or {})
    if system_file is not None:
        from ..files.system_file import read_system_file

        sf = read_system_file(system_file)
        e = eps if eps is not None else sf.eps
        if e is None:
            if require_eps:
                raise ParameterError(f"system file {system_file} sets no 'eps': give --eps E")
            e = STRUCTURE_EPS
        return LoadedModel(sf.system, sf.build(e, values))
    assert model is not None  # exactly one of model and system_file
    spec = get_model(model)
    e = eps if eps is not None else spec.eps
    _check_size(model, values)
    try:
        system = spec.build(e, values)
    except ArithmeticError as exc:  # ZeroDivisionError, OverflowError: e.g. --set m=0
        shown = ", ".join(f"{k}={v:g}" for k, v in values.items()) or "the defaults"
        raise ParameterError(
            f"model {model}: the parameter values ({shown}) cannot be evaluated ({type(exc).__name__}: {exc}); "
            "check --set (a mass or a damping of 0, huge or tiny magnitudes)"
        ) from None
    want = symbolic if symbolic is not None else spec.numeric is None
    return LoadedModel(spec.symbolic_for(values)[0] if want else None, system)


def _check_size(model: str, values: Mapping[str, Any]) -> None:
    """Refuse a generated model (the chain: ``n_slow``/``n_fast`` bodies) whose dense matrices would not fit.

    Raises
    ------
    WorkLimitError
        With the number of states and the memory estimate.
    """
    from .._util import check_memory

    if not {"n_slow", "n_fast"} & set(values):
        return
    bodies = [v for k, v in values.items() if k in ("n_slow", "n_fast")]
    if not all(isinstance(v, (int, float)) and float(v).is_integer() and v >= 0 for v in bodies):
        return  # the model's own validation names the bad value
    n_slow = int(values.get("n_slow", 2))  # the chain's defaults
    n_fast = int(values.get("n_fast", 2))
    n = 2 * (n_slow + n_fast)
    # K± with their ε-terms, the blocks, the manifolds and the kernel's tables: ~32 dense n × n arrays
    check_memory(
        32 * 8 * float(n) ** 2,
        f"model {model} with n_slow={n_slow}, n_fast={n_fast} ({n} states)",
        "use fewer bodies (n_slow, n_fast)",
    )


def system_builder(model: str | None = None, system_file: str | None = None) -> tuple[float | None, Callable]:
    """``(default ε, build)`` with ``build(eps, values) -> CPWLSystem`` (or HingeSystem) for a model or a system file.

    The system file is read once per process (:func:`read_system_file_cached`); its default ε
    may be None.
    """
    if model is not None:
        spec: ModelSpec = get_model(model)
        return spec.eps, lambda eps, values: spec.build(eps, values)
    sf = read_system_file_cached(system_file)
    return sf.eps, lambda eps, values: sf.build(eps, values)
