"""One grid point: :func:`evaluate_point` (FRC sweeps of the full model and each variant)."""

from __future__ import annotations

import math
import os
import time
import warnings
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..errors import ParameterError
from .spec import StudySpec, _sweep_options

STATUS_OK = "ok"
STATUS_FAILED = "failed"
STATUS_PENDING = ""


@dataclass
class PointResult:
    """What :func:`evaluate_point` returns for one grid point (arrays NaN where not computed)."""

    index: tuple[int, ...]
    status: str
    error: str
    u_full: np.ndarray  # (n_omega,)
    u_rom: np.ndarray  # (n_variant, n_omega)
    time_full: float
    time_rom: np.ndarray  # (n_variant,)
    period_full: np.ndarray | None = None  # (n_omega,)
    period_rom: np.ndarray | None = None  # (n_variant, n_omega)
    worker: str = ""
    warning: str = ""

    def __post_init__(self):
        if self.period_full is None:
            self.period_full = np.full(np.shape(self.u_full), np.nan)
        if self.period_rom is None:
            self.period_rom = np.full(np.shape(self.u_rom), np.nan)


def _one_line(text: object) -> str:
    return " ".join(str(text).split())


def _describe_exception(exc: BaseException) -> str:
    msg = _one_line(str(exc)) or "(no message)"
    return f"{type(exc).__name__}: {msg}"


def _variant_arg(variant: str):
    # a lone region label (+-) is a rule list of one rule
    return tuple(variant.split("/")) if "/" in variant or set(variant) <= {"+", "-"} else variant


def _model_variant(system, variant: str, spec: StudySpec, omega: np.ndarray):
    """The argument of ``build_model`` for a study's variant: rules a/b/... as a tuple, and
    ``near-field`` (alone or among the rules) chosen from runs of the ROM at the study's frequencies."""
    arg = _variant_arg(variant)
    if arg == "near-field" or (isinstance(arg, tuple) and "near-field" in arg):
        from .nearfield import resolve_variant

        arg = resolve_variant(system, arg, spec.order, omega)
    return arg


def _sweep_amplitudes(
    model, omega: np.ndarray, output: str, options: Mapping[str, Any]
) -> tuple[np.ndarray, np.ndarray]:
    """u(Ω) — the maximum of ``output`` over the recorded window — and the detected period at each
    Ω of one brute-force FRC sweep (:func:`pwlreduce.frc.sweep`), in the order of ``omega``."""
    from ..frc import sweep

    res = sweep(model, omega, _sweep_options(options), progress=False)
    if output not in res.output_names:
        raise ParameterError(f"study: output {output!r} is not an output of the model ({', '.join(res.output_names)})")
    col = res.output_names.index(output)
    order = {float(w): i for i, w in enumerate(res.omega)}
    rows = [order[float(w)] for w in omega]
    return np.asarray(res.maxima[rows, col], dtype=float), np.asarray(res.period[rows], dtype=float)


def evaluate_point(spec: StudySpec, index: Sequence[int]) -> PointResult:
    """FRCs of the full model and every variant at one grid point, and never an exception.

    Any error (building the system, a reduced model, a sweep) is caught: the point gets
    ``status="failed"`` and the message names the model that failed; what was computed is kept.
    Warnings (e.g. a large ε) are collected into ``warning`` instead of being printed by workers.
    """
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        r = _evaluate_point(spec, index)
    seen = []
    for w in caught:
        text = f"{w.category.__name__}: {_one_line(w.message)}"
        if text not in seen:
            seen.append(text)
    r.warning = "; ".join(seen)
    return r


def _evaluate_point(spec: StudySpec, index: Sequence[int]) -> PointResult:
    index = tuple(int(i) for i in index)
    r = _failed(spec, index, "")
    assert r.period_full is not None and r.period_rom is not None  # filled by __post_init__
    r.worker = f"{os.uname().nodename}:{os.getpid()}"
    errors: list[str] = []
    omega = np.asarray(spec.omega)
    assert spec.output is not None  # resolved by StudySpec (the model's first state by default)
    try:
        from ..reduction.build import build_model

        system = spec.system_at(index)
    except Exception as exc:  # noqa: BLE001 - recorded, never fatal
        r.error = f"system: {_describe_exception(exc)}"
        return r
    try:
        t0 = time.perf_counter()
        r.u_full[:], r.period_full[:] = _sweep_amplitudes(build_model(system, "full"), omega, spec.output, spec.sweep)
        r.time_full = time.perf_counter() - t0
    except Exception as exc:  # noqa: BLE001
        errors.append(f"full: {_describe_exception(exc)}")
    for v, variant in enumerate(spec.variants):
        try:
            t0 = time.perf_counter()
            model = build_model(system, _model_variant(system, variant, spec, omega), spec.order)
            r.u_rom[v], r.period_rom[v] = _sweep_amplitudes(model, omega, spec.output, spec.sweep)
            r.time_rom[v] = time.perf_counter() - t0
        except Exception as exc:  # noqa: BLE001
            errors.append(f"{variant}: {_describe_exception(exc)}")
    r.status = STATUS_FAILED if errors else STATUS_OK
    r.error = "; ".join(errors)
    return r


_WARM = False


def warm_engine() -> None:
    """Load the compiled kernel once in this process (numba's cache, ~1 s) with one tiny sweep
    of a built-in model, so that the first point of a worker costs no more than the others.
    Errors are ignored: a point that fails reports its own."""
    global _WARM
    if _WARM:
        return
    from ..frc import SweepOptions, sweep
    from ..models.paper import bilinear_damping
    from ..reduction.build import build_model

    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            sweep(build_model(bilinear_damping(), "full"), [1.0], SweepOptions(periods=1, record=1), progress=False)
    except Exception:  # noqa: BLE001, S110
        pass
    _WARM = True


def _failed(spec: StudySpec, index, message: str) -> PointResult:
    n_om, n_var = len(spec.omega), len(spec.variants)
    return PointResult(
        tuple(index),
        STATUS_FAILED,
        message,
        np.full(n_om, np.nan),
        np.full((n_var, n_om), np.nan),
        math.nan,
        np.full(n_var, np.nan),
    )
