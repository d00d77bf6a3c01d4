"""Small shared helpers: scalar validators, grid parsers, the BLAS guard, the progress bar, name lists,
atomic writes and the work/memory budgets.

The lowest module of the package after :mod:`pwlreduce.errors`: it imports only the standard
library, numpy and :mod:`pwlreduce.errors` (rich and threadpoolctl are imported when used), so
every other module may use it.

Why one module of ~670 lines: these helpers are independent and small (the largest, the progress
bar, is 130 lines); one low module keeps the import layers simple (every module may use it,
it uses none) and start-up cheap (one file to import).
"""

from __future__ import annotations

import contextlib
import contextvars
import errno
import math
import os
import re
import shutil
import signal
import stat
import sys
import tempfile
import time
import types
from collections.abc import Callable, Iterator, Mapping, Sequence
from pathlib import Path
from typing import Any, Literal

import numpy as np

from .errors import ParameterError, WorkLimitError

__all__ = [
    "VARIANTS",
    "MIN_EPS",
    "FRC_METHODS",
    "positive_float",
    "number_in",
    "finite_float",
    "parameter_values",
    "integer",
    "choice",
    "step_range",
    "frequency_grid",
    "count_range",
    "single_blas",
    "ProgressBar",
    "progress_bar",
    "MAX_GRID_POINTS",
    "atomic_write",
    "atomic_open",
    "remove_stale_temporaries",
    "output_lock",
    "check_writable",
    "MEMORY_BUDGET",
    "physical_memory",
    "check_memory",
    "format_bytes",
    "deadline",
]

#: smallest ε of a system (``--eps``): 1/ε scales its fast rows, and round-off grows like 1e-16/ε
MIN_EPS = 1e-12

#: most points a parsed grid (START:STOP:STEP or START:STOP:COUNT) may have
MAX_GRID_POINTS = 1_000_000

#: the models :func:`pwlreduce.reduction.build_model` builds (and the command line's ``--variant``)
VARIANTS = ("full", "critical", "discontinuous", "min", "max", "auto", "far-field")

#: the methods of :func:`pwlreduce.frc.compute_frc` and the command line's ``frc --method``
FRC_METHODS = ("sweep-up", "sweep-down", "continuation")


# ------------------------------------------------------------------------------------------------
# scalar validators: each raises ParameterError naming the owner and the argument
# ------------------------------------------------------------------------------------------------
def _who(owner: str | None, name: str | None) -> str:
    """``"Owner: 'name'"``, ``"argument 'name'"`` (no owner) or ``"value"`` (neither)."""
    if owner is None:
        return f"argument '{name}'" if name is not None else "value"
    return f"{owner}: '{name}'"


def _alternatives(options: Sequence[Any]) -> str:
    """``'a'``, ``'a' or 'b'``, ``'a', 'b' or 'c'``."""
    shown = [repr(o) for o in options]
    return shown[0] if len(shown) == 1 else ", ".join(shown[:-1]) + " or " + shown[-1]


def _as_float(owner: str | None, name: str | None, value, what: str = "a number") -> float:
    """``float(value)``, or a ParameterError "<owner>: '<name>' must be <what>, got <value>" (also for
    a bool: ``True`` is not a number one means)."""
    if isinstance(value, (bool, np.bool_)):
        raise ParameterError(f"{_who(owner, name)} must be {what}, got {value!r}")
    try:
        return float(value)
    except (TypeError, ValueError):
        raise ParameterError(f"{_who(owner, name)} must be {what}, got {value!r}") from None


def positive_float(owner: str | None, name: str | None, value, upper: float | None = None) -> float:
    """``value`` as a finite float > 0 (and < ``upper`` if given).

    Raises
    ------
    ParameterError
        "<owner>: '<name>' must be a finite number > 0 (or in (0, upper)), got <value>".
    """
    v = _as_float(owner, name, value, "a positive number")
    if not math.isfinite(v) or v <= 0 or (upper is not None and v >= upper):
        rng = f"in (0, {upper:g})" if upper is not None else "> 0"
        raise ParameterError(f"{_who(owner, name)} must be a finite number {rng}, got {value!r}")
    return v


def number_in(
    owner: str | None, name: str | None, value, lo: float = 0.0, hi: float = math.inf, *, incl_lo: bool = False
) -> float:
    """``value`` as a finite float in (lo, hi) (or [lo, hi) with ``incl_lo``).

    Raises
    ------
    ParameterError
        "<owner>: '<name>' must be in (lo, hi), got <value>" (or "must be a number").
    """
    x = _as_float(owner, name, value)
    ok = (x >= lo if incl_lo else x > lo) and x < hi and math.isfinite(x)
    if not ok:
        raise ParameterError(f"{_who(owner, name)} must be in {'[' if incl_lo else '('}{lo:g}, {hi:g}), got {value!r}")
    return x


def is_complex(value) -> bool:
    """``np.iscomplexobj(value)``, without its conversion of a Python number or an array's type
    lookup (the builders ask it of every value: a complex step's or a real build's)."""
    if isinstance(value, (float, int)):
        return False
    if isinstance(value, complex):
        return True
    dt = getattr(value, "dtype", None)
    if isinstance(dt, np.dtype):
        return dt.kind == "c"
    return bool(np.iscomplexobj(value))


def number_dtype(*values) -> Any:
    """np.float64, or np.complex128 when any of ``values`` is complex (a builder's complex step:
    arrays built from a complex parameter keep its imaginary part; real inputs stay float64)."""
    for v in values:
        if is_complex(v):
            return np.complex128
    return np.float64


def analytic_abs(value) -> Any:
    """|x| continued analytically from the real line: x · sign(Re x) (equal to ``np.abs`` for real
    input; for a complex step's x + i h it carries h's part as d|x|/dx does, where ``np.abs`` would not)."""
    return value * np.sign(np.real(value))


def analytic_max(values) -> Any:
    """The value of the largest real part (``max`` for real values; a complex step keeps the
    imaginary part of the one chosen)."""
    values = list(values)
    return values[int(np.argmax([np.real(v) for v in values]))]


def analytic_min(values) -> Any:
    """The value of the smallest real part (see :func:`analytic_max`)."""
    values = list(values)
    return values[int(np.argmin([np.real(v) for v in values]))]


def real_or_complex(value) -> Any:
    """``float(value)``, or ``complex(value)`` for a complex value (a builder's complex step)."""
    return complex(value) if is_complex(value) else float(value)


def parameter_number(value) -> Any:
    """A parameter's value as a float, or as a complex for a complex step (a complex value with an
    imaginary part below 1e-20 max(|real part|, 1): the sensitivities' derivative of a builder)."""
    if isinstance(value, complex | np.complexfloating):
        c = complex(value)
        if c.imag != 0 and abs(c.imag) <= 1e-20 * max(abs(c.real), 1.0):
            return c
    try:
        return float(value)
    except (TypeError, ValueError):
        return float("nan")


def parameter_values(
    model: str,
    defaults: dict[str, float],
    values=None,
    positive: dict[str, str] | None = None,
    nonnegative: dict[str, str] | None = None,
) -> dict[str, float]:
    """A model's parameter defaults overridden by ``values`` (keyed by name or sympy Symbol).

    ``positive`` names the parameters that must be > 0, with what they are (``{"m": "mass"}``);
    ``nonnegative`` those that must be ≥ 0 (``{"c_plus": "damping"}``).

    Raises
    ------
    ParameterError
        For a name that is not a parameter of the model (the message lists the valid ones), a value
        that is not a finite number, a non-positive value of a ``positive`` parameter or a negative
        value of a ``nonnegative`` one.
    """
    out = dict(defaults)
    for key, value in dict(values or {}).items():
        name = str(getattr(key, "name", key))
        if name not in out:
            hint = ""
            if name in ("eps", "epsilon"):
                hint = " (ε is not a model parameter: pass it as argument 'eps')"
            elif name in ("Omega", "omega"):
                hint = " (Ω is the excitation frequency: the forcing keeps it as a variable)"
            valid = ", ".join(defaults) or "(none)"
            raise ParameterError(f"unknown parameter '{name}' for model '{model}'{hint}; valid parameters: {valid}")
        number = parameter_number(value)
        if not np.isfinite(number):
            raise ParameterError(f"parameter '{name}' of model '{model}' must be a finite number, got {value!r}")
        if positive and name in positive and not number.real > 0:
            raise ParameterError(
                f"parameter '{name}' of model '{model}' is a {positive[name]}: it must be > 0, got {value!r}"
            )
        if nonnegative and name in nonnegative and not number.real >= 0:
            raise ParameterError(
                f"parameter '{name}' of model '{model}' is a {nonnegative[name]}: it must be ≥ 0, got {value!r} "
                "(a system file, or pwlreduce.CPWLSystem.from_blocks, builds a model with a negative one)"
            )
        out[name] = number
    return out


def finite_float(owner: str | None, name: str | None, value) -> float:
    """``value`` as a finite float.

    Raises
    ------
    ParameterError
        "<owner>: '<name>' must be a (finite) number, got <value>".
    """
    x = _as_float(owner, name, value)
    if not math.isfinite(x):
        raise ParameterError(f"{_who(owner, name)} must be a finite number, got {value!r}")
    return x


def integer(owner: str | None, name: str | None, value, minimum: int) -> int:
    """``value`` as an int ≥ ``minimum`` (a Python or numpy integer, not a bool).

    Raises
    ------
    ParameterError
        "<owner>: '<name>' must be an integer ≥ <minimum>, got <value>".
    """
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < minimum:
        raise ParameterError(f"{_who(owner, name)} must be an integer ≥ {minimum}, got {value!r}")
    return int(value)


def choice(owner: str | None, name: str | None, value, options: Sequence[Any]):
    """``value`` if it is one of ``options``.

    Raises
    ------
    ParameterError
        "<owner>: '<name>' must be 'a' or 'b', got <value>".
    """
    if value not in tuple(options):
        raise ParameterError(f"{_who(owner, name)} must be {_alternatives(options)}, got {value!r}")
    return value


def interval(
    owner: str, name: str, value, labels: tuple[str, str] = ("lo", "hi"), positive: bool = True
) -> tuple[float, float]:
    """``value`` as a pair (lo, hi) of finite numbers with lo < hi, and 0 < lo when ``positive``
    (a frequency span or band); ``labels`` name the two ends in the messages.

    Raises
    ------
    ParameterError
        "<owner>: '<name>' must be a pair (lo, hi), got <value>" or "<owner>: need 0 < lo < hi in
        '<name>', got <value>" (without "0 < " when not ``positive``).
    """
    a, b = labels
    try:
        lo, hi = (float(v) for v in value)
    except (TypeError, ValueError):
        raise ParameterError(f"{_who(owner, name)} must be a pair ({a}, {b}), got {value!r}") from None
    if not (lo < hi and math.isfinite(lo) and math.isfinite(hi) and (lo > 0 or not positive)):
        raise ParameterError(f"{owner}: need {'0 < ' if positive else ''}{a} < {b} in '{name}', got {value!r}")
    return lo, hi


# ------------------------------------------------------------------------------------------------
# grid parsers: text → ndarray (shape (n,))
# ------------------------------------------------------------------------------------------------
def _decimals(s: str) -> int:
    """Decimal places of a number as written (``"0.01"`` → 2, ``"1e-3"`` → 3)."""
    s = s.strip().lower()
    if "e" in s:
        mant, _, exp = s.partition("e")
        return max(0, _decimals(mant) - int(exp))
    return len(s.partition(".")[2])


def _number(text: str, what: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise ParameterError(f"{what} must be a number, got {text!r}") from None
    if not math.isfinite(value):
        raise ParameterError(f"{what} must be a finite number, got {text!r}")
    return value


def frequency_grid(text: str | Sequence[float]) -> np.ndarray:
    """A frequency grid: ``START:STOP:STEP`` (:func:`step_range`) or a sequence of numbers
    (validated: finite, > 0), as an array of shape (n,) (:func:`pwlreduce.frc.parse_grid`).

    Raises
    ------
    ParameterError
        For malformed text, an empty sequence or a frequency that is not finite and > 0.
    """
    if not isinstance(text, str):
        try:
            arr = np.asarray(text, dtype=float)
        except (TypeError, ValueError):
            arr = np.full(1, np.nan)
        if arr.ndim > 1:
            raise ParameterError(f"frequency grid: expected a vector of frequencies, got an array of shape {arr.shape}")
        arr = arr.reshape(-1)
        if arr.size == 0 or not np.all(np.isfinite(arr)) or np.any(arr <= 0):
            raise ParameterError("frequency grid: expected finite frequencies > 0")
        return arr
    return step_range(text, "frequency grid")


def step_range(
    text: str, what: str = "frequency grid", *, allow_list: bool = False, down_hint: bool = True
) -> np.ndarray:
    """``START:STOP:STEP`` → START, START + STEP, … up to STOP (included when it falls on the
    grid), rounded to the decimals written (so 0.43 is 0.43); all values must be > 0.

    Parameters
    ----------
    text : str
    what : str
        Name of the grid in the messages.
    allow_list : bool
        Also accept ``V1,V2,...`` (or one number) without colons.
    down_hint : bool
        For STOP < START, mention ``--method sweep-down``.

    Returns
    -------
    ndarray, shape (n,)

    Raises
    ------
    ParameterError
        For malformed text, non-finite numbers, START or STOP ≤ 0, STEP ≤ 0 or STOP < START.
    """
    text = str(text).strip()
    if allow_list and ":" not in text:
        vals = [_number(v, what) for v in text.split(",") if v.strip()]
        if not vals:
            raise ParameterError(f"{what} must be START:STOP:STEP or V1,V2,..., got {text!r}")
        out = np.array(vals)
        if np.any(out <= 0):
            raise ParameterError(f"{what} {text!r}: frequencies must be > 0")
        return out
    parts = text.split(":")
    if len(parts) != 3:
        raise ParameterError(f"{what} must be START:STOP:STEP, got {text!r}")
    try:
        start, stop, step = (float(p) for p in parts)
    except ValueError:
        raise ParameterError(f"{what} START:STOP:STEP must hold three numbers, got {text!r}") from None
    if not all(math.isfinite(v) for v in (start, stop, step)):
        raise ParameterError(f"{what} {text!r}: START, STOP and STEP must be finite")
    if start <= 0 or stop <= 0:
        raise ParameterError(f"{what} {text!r}: START and STOP must be > 0")
    if step <= 0:
        raise ParameterError(f"{what} {text!r}: STEP must be > 0")
    if stop < start:
        hint = " (use --method sweep-down to go down)" if down_hint else ""
        raise ParameterError(f"{what} {text!r}: STOP must be ≥ START{hint}")
    span = (stop - start) / step * (1 + 1e-12) + 1e-9
    if span >= MAX_GRID_POINTS:
        raise ParameterError(
            f"{what} {text!r} has {math.floor(span) + 1:.4g} points, more than the limit of {MAX_GRID_POINTS}: "
            "use a larger STEP"
        )
    n = int(math.floor(span)) + 1
    decimals = max(_decimals(parts[0]), _decimals(parts[2]))
    grid = start + step * np.arange(n)
    return np.round(grid, min(decimals + 3, 15))


def count_range(text: str, what: str) -> np.ndarray:
    """``START:STOP:COUNT`` → COUNT equally spaced values, both ends included; ``V1,V2,...`` → the
    listed values (one number: one value).

    Returns
    -------
    ndarray, shape (n,)

    Raises
    ------
    ParameterError
        For malformed text, non-finite numbers, COUNT not an integer ≥ 1, or COUNT = 1 with
        START ≠ STOP.
    """
    text = str(text).strip()
    if ":" not in text:
        return np.array([_number(v, f"{what}: value") for v in text.split(",") if v.strip()], dtype=float)
    parts = text.split(":")
    if len(parts) != 3:
        raise ParameterError(f"{what}: expected START:STOP:COUNT, got {text!r}")
    start = _number(parts[0], f"{what}: START")
    stop = _number(parts[1], f"{what}: STOP")
    count = _number(parts[2], f"{what}: COUNT")
    if not count.is_integer() or count < 1:
        raise ParameterError(f"{what}: COUNT must be an integer ≥ 1, got {parts[2]!r}")
    if count > MAX_GRID_POINTS:
        raise ParameterError(f"{what}: COUNT {parts[2]!r} is more than the limit of {MAX_GRID_POINTS} points")
    if count == 1 and start != stop:
        raise ParameterError(f"{what}: COUNT = 1 needs START = STOP, got {text!r}")
    return np.linspace(start, stop, int(count))


def richardson(d: Sequence):
    """Richardson extrapolation of central differences D(h), D(h/2), …, D(h/2^(k−1)), k ≥ 2 (error
    O(h^(2k)); the runtime arrays take k = 3: R = (16 R₂ − R₁)/15, R_i = (4 D(h/2^i) − D(h/2^(i−1)))/3)."""
    rows = list(d)
    f = 4.0
    while len(rows) > 1:
        rows = [(f * b - a) / (f - 1.0) for a, b in zip(rows, rows[1:])]
        f *= 4.0
    return rows[0]


# ------------------------------------------------------------------------------------------------
# a complex step's rebuild
# ------------------------------------------------------------------------------------------------
_COMPLEX_STEP_BUILD: contextvars.ContextVar[bool] = contextvars.ContextVar("complex_step_build", default=False)


@contextlib.contextmanager
def complex_step_build():
    """A context in which a system is rebuilt at a complex parameter p + ih for the complex step of
    :class:`pwlreduce.sensitivity.ComplexStepDerivative`: its real part is a real build that has
    been validated already (the base model's), and its structure is checked against that build
    afterwards, so the systems skip their pure checks there (:func:`in_complex_step_build`: the
    continuity, magnitude and fast-block checks, which compute nothing the build keeps)."""
    token = _COMPLEX_STEP_BUILD.set(True)
    try:
        yield
    finally:
        _COMPLEX_STEP_BUILD.reset(token)


def in_complex_step_build() -> bool:
    """Whether a :func:`complex_step_build` context is open."""
    return _COMPLEX_STEP_BUILD.get()


# ------------------------------------------------------------------------------------------------
# BLAS threads
# ------------------------------------------------------------------------------------------------
def single_blas():
    """A context in which BLAS/LAPACK run on one thread (threadpoolctl; a no-op without it).

    Every matrix here is tiny: a multi-threaded BLAS only adds synchronisation, and on a busy
    machine its spinning threads make each small solve (the ROMs' manifolds, built once per Ω)
    a hundred times slower.

    Nested inside another such context (the command line's, a sweep's) it does nothing: the
    limit is already 1, and threadpoolctl's scan of the loaded libraries (a few ms: it reads
    /proc/self/maps) would otherwise be paid again by every orbit solve.
    """
    if _BLAS_DEPTH[0]:
        return contextlib.nullcontext()
    controller = _blas_controller()
    if controller is None:  # pragma: no cover - threadpoolctl is a declared dependency
        return contextlib.nullcontext()
    return _counted(controller.limit(limits=1, user_api="blas"))


#: how many single_blas contexts are open (in this process)
_BLAS_DEPTH = [0]
#: (number of modules loaded when made, ThreadpoolController) for threadpoolctl < 3.6
_BLAS_CONTROLLER: list = [None]


def _blas_controller():
    """threadpoolctl's controller of the loaded libraries, kept between calls (its scan reads
    /proc/self/maps: 2–2.5 ms on this machine, once per top-level orbit solve before) and made again when more
    modules were imported since, as threadpoolctl's own ``get_cached_controller`` (3.6+) does."""
    try:
        import threadpoolctl
    except ImportError:  # pragma: no cover
        return None
    cached = getattr(threadpoolctl, "get_cached_controller", None)
    if cached is not None:
        return cached()
    got = _BLAS_CONTROLLER[0]
    if got is None or got[0] != len(sys.modules):
        got = _BLAS_CONTROLLER[0] = (len(sys.modules), threadpoolctl.ThreadpoolController())
    return got[1]


@contextlib.contextmanager
def _counted(limits):
    _BLAS_DEPTH[0] += 1
    try:
        with limits:
            yield limits
    finally:
        _BLAS_DEPTH[0] -= 1


# ------------------------------------------------------------------------------------------------
# progress bar
# ------------------------------------------------------------------------------------------------
def _maybe_terminal() -> bool:
    """False when rich's ``Console(stderr=True).is_terminal`` is surely False (stderr not a tty and
    none of the environment variables that force it): rich is then not imported (start-up time)."""
    if os.environ.get("TTY_COMPATIBLE") or os.environ.get("FORCE_COLOR") is not None:
        return True
    try:
        return sys.stderr is not None and sys.stderr.isatty()
    except (AttributeError, ValueError):
        return False


class ProgressBar:
    """A rich progress bar on stderr, shown only when enabled and stderr is a terminal.

    Use as a context manager; inside, ``advance(n, **fields)``, ``update(**fields)`` (rich's task
    fields: ``description``, ``completed``, custom fields) and ``step(label)`` (a context that
    counts one step and shows its label) and ``done(label, seconds)`` (a step run elsewhere) work whether or not the bar is shown.

    Parameters
    ----------
    total : int, float or None
        Steps (an int shows "i/n") or an amount (a float shows a percentage).
    description : str
        Initial task description.
    enabled : bool
        False: nothing is shown.
    prefix : str, optional
        A bold label before the description (e.g. "study").
    spinner : bool
        A spinner column in front.
    fields : mapping, optional
        Custom task fields with initial values, each shown as "<value> <name>" (e.g. failed=0).
    remaining : bool
        A time-remaining column.
    transient : bool
        Remove the bar when done.
    completed : int
        Steps already done.
    plain : bool
        When enabled but stderr is not a terminal, print one line per :meth:`step` instead.
    """

    def __init__(
        self,
        total: float | None,
        description: str = "",
        enabled: bool = True,
        *,
        prefix: str | None = None,
        spinner: bool = False,
        fields: dict | None = None,
        remaining: bool = False,
        transient: bool = True,
        completed: int = 0,
        plain: bool = False,
    ):
        self.total = total
        self.description = description
        self.enabled = bool(enabled)
        self.prefix = prefix
        self.spinner = spinner
        self.fields = dict(fields or {})
        self.remaining = remaining
        self.transient = transient
        self.completed = completed
        self.plain = plain
        self.i = 0
        self._prog: Any = None  # a rich Progress while shown (rich is imported on demand)
        self._task: Any = None

    @property
    def shown(self) -> bool:
        """True while the rich bar is displayed."""
        return self._prog is not None

    def __enter__(self) -> ProgressBar:
        if not self.enabled or not _maybe_terminal():
            return self
        try:
            from rich.console import Console

            console = Console(stderr=True)
            if not console.is_terminal:
                return self
            from rich.progress import (
                BarColumn,
                MofNCompleteColumn,
                Progress,
                ProgressColumn,
                SpinnerColumn,
                TaskProgressColumn,
                TextColumn,
                TimeElapsedColumn,
                TimeRemainingColumn,
            )

            text = f"[bold]{self.prefix}[/bold] {{task.description}}" if self.prefix else "{task.description}"
            counted = isinstance(self.total, (int, np.integer))
            columns: list[ProgressColumn] = [SpinnerColumn()] if self.spinner else []
            columns += [TextColumn(text), BarColumn(), MofNCompleteColumn() if counted else TaskProgressColumn()]
            columns += [TextColumn(f"{{task.fields[{k}]}} {k}") for k in self.fields]
            columns += [TimeElapsedColumn(), *([TimeRemainingColumn()] if self.remaining else [])]
            prog = Progress(*columns, console=console, transient=self.transient)
            prog.__enter__()
            self._task = prog.add_task(self.description, total=self.total, completed=self.completed, **self.fields)
            self._prog = prog
        except Exception:  # pragma: no cover - rich missing or broken terminal
            self._prog = None
        return self

    def __exit__(self, *exc) -> Literal[False]:
        if self._prog is not None:
            prog, self._prog = self._prog, None
            prog.__exit__(*exc)
        return False

    def advance(self, n: float = 1.0, **fields) -> None:
        if self._prog is not None:
            self._prog.update(self._task, advance=n, **fields)

    def update(self, **fields) -> None:
        if self._prog is not None:
            self._prog.update(self._task, **fields)

    @contextlib.contextmanager
    def step(self, label: str):
        """One counted step labelled ``label`` (plain lines "[ i/n] label …" when ``plain`` and no terminal)."""
        self.i += 1
        t0 = time.perf_counter()
        lines = self.enabled and self.plain and self._prog is None
        if self._prog is not None:
            self._prog.update(self._task, description=label)
        elif lines:
            print(f"[{self.i:2d}/{self.total}] {label} …", file=sys.stderr, flush=True)
        try:
            yield
        finally:
            dt = time.perf_counter() - t0
            if self._prog is not None:
                self._prog.update(self._task, advance=1)
            elif lines:
                print(f"        done in {dt:.1f} s", file=sys.stderr, flush=True)

    def done(self, label: str, seconds: float) -> None:
        """Count one step that ran elsewhere (another process) and took ``seconds``: a plain line
        "[ i/n] label … done in … s" when ``plain`` and no terminal."""
        self.i += 1
        if self._prog is not None:
            self._prog.update(self._task, description=f"{label} (done)", advance=1)
        elif self.enabled and self.plain:
            print(f"[{self.i:2d}/{self.total}] {label} … done in {seconds:.1f} s", file=sys.stderr, flush=True)


def progress_bar(total: float | None, description: str, enabled: bool = True, **options) -> ProgressBar:
    """A :class:`ProgressBar` (a context manager yielding itself); see there for ``options``."""
    return ProgressBar(total, description, enabled, **options)


# ------------------------------------------------------------------------------------------------
# atomic writes and output paths
# ------------------------------------------------------------------------------------------------
def _write_error(path, exc: OSError) -> OSError:
    return OSError(f"cannot write {path}: {exc.strerror or exc}")


@contextlib.contextmanager
def atomic_open(path, mode: str = "w", **kwargs) -> Iterator[Any]:
    """A file opened for writing whose content replaces ``path`` only when the block ends without error.

    Writes to a temporary file in the same directory and renames it onto ``path`` (``os.replace``):
    a run killed mid-write leaves the previous file intact.  A symbolic link is followed: its
    target is replaced, the link stays.  A device or a FIFO (``/dev/null``, ``/dev/stdout``, a
    shell's process substitution) is written through, never replaced by a regular file; a FIFO
    without a reader is refused rather than waited on.  ``mode`` is ``"w"`` or ``"wb"``;
    ``kwargs`` go to :func:`open` (``newline``, ``encoding``).

    Raises
    ------
    OSError
        "cannot write <path>: <reason>".
    """
    path = Path(path)
    target = _write_target(path)
    if target is None:  # a device or a FIFO
        with _open_through(path, mode, **kwargs) as fh:
            yield fh
        return
    with _temporary(target) as tmp:
        try:
            fh = open(tmp, mode, **kwargs)
        except OSError as exc:
            raise _write_error(path, exc) from None
        try:
            with fh:
                yield fh
        except OSError as exc:  # (a full disk while writing or flushing: the message names the path)
            raise _write_error(path, exc) from None


def atomic_write(path, content: str | bytes | Callable[[str], Any], needs_bytes: int | None = None, **kwargs) -> Path:
    """Write ``content`` to ``path`` atomically (see :func:`atomic_open`).

    Parameters
    ----------
    path : str or path-like
    content : str, bytes or callable
        Text (``kwargs`` go to :func:`open`, e.g. ``encoding``), bytes, or a function
        ``save(tmp_path)`` that writes the file itself (``fig.savefig``, ``Dataset.to_netcdf``;
        the temporary path keeps the suffix of ``path``).
    needs_bytes : int, optional
        About how large the file will be: a disk with less free space is refused before
        writing (h5py can crash outright on a full disk, so it is not left to find out).

    Returns
    -------
    Path

    Raises
    ------
    OSError
        "cannot write <path>: <reason>" ("No space left on device …" included).
    """
    path = Path(path)
    if needs_bytes is not None:
        _check_space(path, needs_bytes)
    if callable(content):
        target = _write_target(path)
        if target is None:  # a device or a FIFO: the file written aside, then copied through
            with tempfile.TemporaryDirectory(prefix="pwlreduce-") as aside:
                tmp = Path(aside) / f"out{path.suffix}"
                try:
                    content(str(tmp))
                except OSError as exc:
                    raise _write_error(path, exc) from None
                with _open_through(path, "wb") as fh, open(tmp, "rb") as src:
                    shutil.copyfileobj(src, fh)
            return path
        with _temporary(target) as tmp:
            try:
                content(str(tmp))
            except OSError as exc:
                raise _write_error(path, exc) from None
        return path
    with atomic_open(path, "wb" if isinstance(content, bytes) else "w", **kwargs) as fh:
        fh.write(content)
    return path


def _check_space(path: Path, nbytes: int) -> None:
    """Refuse to start a write of about ``nbytes`` where the disk has less free space (with a
    margin for the format's overhead)."""
    target = _write_target(path)
    if target is None:
        return
    try:
        free = shutil.disk_usage(target.parent).free
    except OSError:
        return  # (no such directory: the write says so)
    need = int(1.1 * nbytes) + 2**20
    if free < need:
        raise OSError(
            f"cannot write {path}: No space left on device (it needs about {need / 2**20:.3g} MiB, "
            f"{free / 2**20:.3g} MiB are free); free some space or give a path on another disk"
        )


def _write_target(path: Path) -> Path | None:
    """The regular file an atomic write replaces: ``path``, or a symbolic link's final target;
    None for a device or a FIFO (written through)."""
    real = Path(os.path.realpath(path)) if path.is_symlink() else path
    try:
        st = os.stat(real)
    except OSError:
        return real  # (a new file)
    if stat.S_ISCHR(st.st_mode) or stat.S_ISBLK(st.st_mode) or stat.S_ISFIFO(st.st_mode) or stat.S_ISSOCK(st.st_mode):
        return None
    return real


@contextlib.contextmanager
def _open_through(path: Path, mode: str, **kwargs) -> Iterator[Any]:
    """``path`` (a device or a FIFO) opened for writing in place; a FIFO without a reader is an error."""
    try:
        fd = os.open(path, os.O_WRONLY | os.O_NONBLOCK)
        os.set_blocking(fd, True)
    except OSError as exc:
        if exc.errno == errno.ENXIO:
            raise OSError(f"cannot write {path}: it is a FIFO that no process reads") from None
        raise _write_error(path, exc) from None
    with open(fd, mode, **kwargs) as fh:
        yield fh


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # another user's process
        return True
    return True


#: a temporary without its writer's PID (pwlreduce before 2026-12) is stale after this many seconds
_UNSTAMPED_STALE_S = 3600.0


def remove_stale_temporaries(path: str | os.PathLike) -> list[Path]:
    """Delete the temporaries beside ``path`` left by a run killed while writing it; returns
    what was removed.

    They are ``.NAME.part-PID-XXXX.SUFFIX`` (an atomic write, :func:`atomic_open`) and
    ``.NAME.tmp-PID`` / ``.NAME.old-PID`` (a study's checkpoint), whose process PID no longer
    runs, and the unstamped ``.NAME.XXXXXXXX.part.SUFFIX`` of earlier versions once they are an
    hour old.
    """
    path = Path(path)
    name = re.escape(path.name)
    stamped = re.compile(rf"^\.{name}\.(tmp|old|part)-(\d+)(-[^/]*)?$")
    unstamped = re.compile(rf"^\.{name}\.[A-Za-z0-9_]{{8}}\.part(\.[^./]+)?$")
    removed: list[Path] = []
    try:
        entries = list(path.parent.iterdir())
    except OSError:
        return removed
    now = time.time()
    for entry in entries:
        m = stamped.match(entry.name)
        if m:
            stale = int(m.group(2)) != os.getpid() and not _alive(int(m.group(2)))
        else:
            try:
                stale = bool(unstamped.match(entry.name)) and now - entry.lstat().st_mtime > _UNSTAMPED_STALE_S
            except OSError:
                stale = False
        if stale:
            try:
                shutil.rmtree(entry) if entry.is_dir() and not entry.is_symlink() else entry.unlink()
                removed.append(entry)
            except OSError:
                pass  # not ours to remove (permissions): it is ignored all the same
    return removed


@contextlib.contextmanager
def _temporary(path: Path) -> Iterator[Path]:
    directory = path.parent
    remove_stale_temporaries(path)
    try:
        fd, name = tempfile.mkstemp(prefix=f".{path.name}.part-{os.getpid()}-", suffix=path.suffix, dir=directory)
    except OSError as exc:
        raise _write_error(path, exc) from None
    os.close(fd)
    tmp = Path(name)
    try:
        yield tmp
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(tmp, 0o666 & ~umask)  # mkstemp's 0600 → what open() would have given
        try:
            os.replace(tmp, path)
        except OSError as exc:
            raise _write_error(path, exc) from None
    except BaseException:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        raise


@contextlib.contextmanager
def output_lock(path, what: str = "output") -> Iterator[None]:
    """Hold an OS lock on ``path`` as an output for the duration of the block.

    The lock is ``fcntl.flock`` on ``.NAME.lock`` beside ``path`` (removed at the end), so two
    runs started together on one output cannot both write it: the second is refused at once.
    The OS drops the lock of a killed process.

    Raises
    ------
    ParameterError
        "<what> <path> is being written by another run (process PID)".
    """
    try:
        import fcntl
    except ImportError:  # pragma: no cover - not a POSIX system: no lock
        yield
        return
    path = Path(path)
    lock = path.with_name(f".{path.name}.lock")
    while True:
        fd = os.open(lock, os.O_RDWR | os.O_CREAT, 0o644)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            holder = os.read(fd, 32).decode(errors="replace").strip() or "?"
            os.close(fd)
            raise ParameterError(
                f"{what} {str(path)!r} is being written by another run (process {holder}); wait for it to end or "
                "give another path"
            ) from None
        try:  # (the file locked must still be the one at that path: a run ending may have removed it)
            same = os.path.samestat(os.fstat(fd), os.stat(lock))
        except FileNotFoundError:
            same = False
        if same:
            break
        os.close(fd)
    try:
        os.ftruncate(fd, 0)
        os.write(fd, str(os.getpid()).encode())
        yield
    finally:
        with contextlib.suppress(OSError):
            os.unlink(lock)
        os.close(fd)


def check_writable(path, what: str) -> bool:
    """Check, before any work, that ``path`` can be written; returns whether it exists (an overwrite).

    Creates and removes a temporary file in its directory (the test an atomic write will need;
    a symbolic link's target's directory).  A device or a FIFO (written through, see
    :func:`atomic_open`) must be writable and is not an overwrite.

    Raises
    ------
    OSError
        "cannot write <what> <path>: <reason>" (no such directory, permission, a directory).
    """
    p = _write_target(Path(path))
    if p is None:
        if not os.access(path, os.W_OK):
            raise OSError(f"cannot write {what} {path}: permission denied")
        return False
    if p.is_dir():
        raise OSError(f"cannot write {what} {path}: it is a directory")
    if not p.parent.is_dir():
        raise OSError(f"cannot write {what} {path}: no such directory {str(p.parent) or '.'}")
    exists = p.exists()
    try:
        fd, name = tempfile.mkstemp(prefix=f".{p.name}.", suffix=".check", dir=p.parent)
    except OSError as exc:
        raise OSError(f"cannot write {what} {path}: {exc.strerror or exc}") from None
    os.close(fd)
    os.unlink(name)
    return exists


# ------------------------------------------------------------------------------------------------
# work and memory budgets
# ------------------------------------------------------------------------------------------------
def format_bytes(n: float) -> str:
    """``1536`` → ``"1.5 KiB"``."""
    for unit in ("B", "KiB", "MiB", "GiB", "TiB", "PiB"):
        if abs(n) < 1024 or unit == "PiB":
            return f"{n:.3g} {unit}"
        n /= 1024
    return f"{n:.3g} PiB"  # pragma: no cover


#: bytes one result may take without ``--force`` (a 2e7-sample trajectory of 8 states is ~2.7 GiB)
MEMORY_BUDGET = 2 * 1024**3


def physical_memory() -> int:
    """Bytes of physical memory (16 GiB where it cannot be read)."""
    try:
        return int(os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES"))
    except (AttributeError, ValueError, OSError):  # pragma: no cover - not POSIX
        return 16 * 1024**3


def check_memory(nbytes: float, what: str, how: str | None = None, force: bool = False) -> None:
    """Refuse a result estimated at ``nbytes`` bytes.

    Beyond :data:`MEMORY_BUDGET` unless ``force``; beyond half the physical memory always (it
    would not fit).

    Raises
    ------
    WorkLimitError
        "<what> needs about <size>, more than ...; <how>".
    """
    hard = physical_memory() // 2
    if nbytes > hard:
        raise WorkLimitError(
            f"{what} needs about {format_bytes(nbytes)}, more than half the physical memory "
            f"({format_bytes(hard)}): {how.replace(' (or --force)', '') if how else 'reduce the problem size'}"
        )
    if nbytes > MEMORY_BUDGET and not force:
        hint = f"; {how}" if how else ""
        raise WorkLimitError(
            f"{what} needs about {format_bytes(nbytes)}, more than the budget of {format_bytes(MEMORY_BUDGET)}{hint}"
        )


@contextlib.contextmanager
def deadline(seconds: float | None, message: str) -> Iterator[None]:
    """Raise :class:`~pwlreduce.errors.WorkLimitError` (``message``) if the block runs longer than ``seconds``.

    Uses SIGALRM (interrupts pure-Python work such as sympy at the next bytecode); a no-op for
    ``seconds`` None or ≤ 0, off the main thread or where SIGALRM does not exist.
    """
    import threading

    usable = (
        seconds is not None
        and seconds > 0
        and hasattr(signal, "setitimer")
        and threading.current_thread() is threading.main_thread()
    )
    if not usable:
        yield
        return
    assert seconds is not None  # usable

    def expire(signum, frame):
        raise WorkLimitError(message)

    previous = signal.signal(signal.SIGALRM, expire)
    # re-fires every second, in case a library swallows the first exception (sympy catches some)
    signal.setitimer(signal.ITIMER_REAL, float(seconds), 1.0)
    try:
        yield
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0.0)
        signal.signal(signal.SIGALRM, previous)


def user_stacklevel() -> int:
    """The ``stacklevel`` of ``warnings.warn`` that names the caller's first frame outside this
    package (the user's line, however deep inside pwlreduce the warning is raised)."""
    root = str(Path(__file__).resolve().parent)
    frame: types.FrameType | None = sys._getframe(1)
    level = 1
    while frame is not None and str(Path(frame.f_code.co_filename).resolve()).startswith(root):
        frame, level = frame.f_back, level + 1
    return level


#: ``long_name`` and ``description`` of the two dimensions that trajectory and FRC datasets share:
#: the model's states and the lifted outputs (one convention, issue 25)
DIMENSION_ATTRS = {
    "state": {"long_name": "model state", "description": "state of the model (a ROM: its slow states)"},
    "output": {"long_name": "output", "description": "the lifted full state, in the user's coordinates"},
}


def lazy_exports(package: str, modules: Mapping[str, str]):
    """``(__getattr__, __dir__, __all__)`` for a package whose public names live in its
    submodules, imported on first access (PEP 562): ``modules`` maps each submodule (relative to
    ``package``) to its public names, separated by white space.  Keeps ``import pwlreduce.x``
    light (the command line starts without sympy)."""
    import importlib

    module = sys.modules[package]
    names = {name: sub for sub, listed in modules.items() for name in listed.split()}

    def __getattr__(name: str):
        sub = names.get(name)
        if sub is None:
            raise AttributeError(f"module {package!r} has no attribute {name!r}")
        value = getattr(importlib.import_module(f".{sub}", package), name)
        setattr(module, name, value)
        return value

    def __dir__():
        return sorted(set(vars(module)) | set(names))

    return __getattr__, __dir__, list(names)
