"""Accuracy of the reduced models of systems with several elements, against ε and the composition.

For a hinge-form system (:mod:`pwlreduce.system.hinge`) :func:`hinge_accuracy_study` sweeps the FRC of
the full model and of each reduced variant at several ε and measures the peak-normalised amplitude
error away from bifurcations,

    E(Ω) = |u(Ω) − ũ(Ω)| / max_Ω u(Ω),     u = (max − min)/2 of one output over the recorded window,

(Eq. 60 divides by u(Ω) itself, which fails where a mean offset makes max x1 cross zero, as for an
asymmetric damper).  Frequencies where either model's response is not 1-periodic, and the grid
steps next to a jump of either FRC, are left out: there the ROM's O(ε) shift of a bifurcation
gives O(1) errors that say nothing about the manifolds.  The frequencies left out are the same
for every ε and variant of a study (the union of what each FRC excludes), so that the errors at
different ε are measured on the same frequencies.  Used by ``bench/bench_hinge.py`` and by
the reproduction's section on several elements.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence

import numpy as np

from ..files.frc_file import result_column
from ..frc import SweepOptions, sweep
from ..reduction.build import build_model
from ..system.cpwl import CPWLSystem
from ..system.hinge import HingeSystem

__all__ = [
    "hinge_accuracy_study",
    "usable_frequencies",
    "peak_errors",
    "amplitude",
    "study_peak_errors",
    "log_slope",
    "JUMP_FRACTION",
]

#: a change of the amplitude between neighbouring frequencies beyond this fraction of its peak is a jump
JUMP_FRACTION = 0.1


def amplitude(res, state: str) -> np.ndarray:
    """u(Ω) = (max − min)/2 of ``state`` over the recorded window of a sweep result, shape (F,)."""
    return 0.5 * (result_column(res, f"{state}_max") - result_column(res, f"{state}_min"))


def usable_frequencies(amplitudes: Sequence[np.ndarray], periods: Sequence[np.ndarray]) -> np.ndarray:
    """Mask of the frequencies away from bifurcations: every FRC 1-periodic there and no jump of
    any of them (a change > JUMP_FRACTION of its peak) at or next to it.

    Parameters
    ----------
    amplitudes, periods : sequences of ndarray, shape (F,)
        One per FRC on the same grid.
    """
    F = len(amplitudes[0])
    ok = np.ones(F, bool)
    for u, p in zip(amplitudes, periods):
        ok &= np.asarray(p) == 1
        jump = np.abs(np.diff(u)) > JUMP_FRACTION * np.max(np.abs(u))
        for k in np.flatnonzero(jump):
            ok[max(0, k - 1) : k + 3] = False
    return ok


def peak_errors(
    u: np.ndarray, u_roms: Sequence[np.ndarray], period: np.ndarray, periods_rom: Sequence[np.ndarray]
) -> tuple[np.ndarray, np.ndarray]:
    """Peak-normalised errors E(Ω) = |u − ũ| / max_Ω |u| of several ROMs, and the mask of the
    frequencies away from bifurcations (:func:`usable_frequencies` over the full FRC and all ROMs).

    Parameters
    ----------
    u, period : ndarray, shape (F,)
        The full model's amplitude and detected period.
    u_roms, periods_rom : sequences of ndarray, shape (F,)
        The same for each ROM.

    Returns
    -------
    E : ndarray, shape (n_rom, F)
    ok : ndarray of bool, shape (F,)
    """
    u = np.asarray(u, float)
    ok = usable_frequencies([u] + [np.asarray(r, float) for r in u_roms], [period] + list(periods_rom))
    peak = float(np.max(np.abs(u)))
    E = np.array([np.abs(np.asarray(r, float) - u) / peak for r in u_roms]).reshape(len(u_roms), len(u))
    return E, ok


def study_peak_errors(ds) -> dict[str, np.ndarray]:
    """The largest peak-normalised error away from bifurcations at every point of a study dataset.

    :func:`peak_errors` on the ``u_full``/``u_rom`` (the maximum of the study's output over the
    recorded window) and ``period_full``/``period_rom`` variables of a
    :func:`pwlreduce.studies.run_study` dataset, instead of its Eq. 60 ``max_abs_E``, which
    divides by u(Ω) itself (unusable where a mean offset brings the maximum near zero).

    Returns
    -------
    dict
        ``variant -> ndarray`` of the grid's shape: max E over the usable frequencies (NaN for a
        failed point or none usable); also ``"n_used"`` (int array, frequencies kept per point).
    """
    variants = [str(v) for v in ds["variant"].values]
    u_full, u_rom = ds["u_full"].values, ds["u_rom"].values
    p_full, p_rom = ds["period_full"].values, ds["period_rom"].values
    shape = u_full.shape[:-1]
    out = {v: np.full(shape, np.nan) for v in variants}
    out["n_used"] = np.zeros(shape, int)
    for idx in np.ndindex(*shape):
        if not np.all(np.isfinite(u_full[idx])) or not np.all(np.isfinite(u_rom[idx])):
            continue
        E, ok = peak_errors(u_full[idx], list(u_rom[idx]), p_full[idx], list(p_rom[idx]))
        out["n_used"][idx] = int(ok.sum())
        if ok.any():
            for k, v in enumerate(variants):
                out[v][idx] = float(np.max(E[k][ok]))
    return out


def log_slope(eps: Sequence[float], err: Sequence[float]) -> float:
    """Least-squares slope of log(err) against log(ε) (1: the error falls linearly with ε)."""
    return float(np.polyfit(np.log(np.asarray(eps, float)), np.log(np.asarray(err, float)), 1)[0])


def _label(variant) -> str:
    """The name of a variant in a study's rows: itself, its rules joined by '/', or a pair's label."""
    if isinstance(variant, str):
        return variant
    if isinstance(variant, tuple) and len(variant) == 2 and callable(variant[1]):
        return str(variant[0])
    return "/".join(variant)


def hinge_accuracy_study(
    build: Callable[[float], CPWLSystem | HingeSystem],
    name: str,
    eps_values: Sequence[float],
    grid: str,
    variants: Sequence = ("auto", "min", "max"),
    *,
    state: str = "x1",
    options: SweepOptions | None = None,
    progress: bool = False,
) -> tuple[list[dict], dict]:
    """Sweep the full model and each variant at each ε; errors away from bifurcations.

    Parameters
    ----------
    build : callable
        ``build(eps) -> HingeSystem``.
    name : str
        The model's name in the rows.
    eps_values : sequence of float
    grid : str
        ``"START:STOP:STEP"`` of the sweeps.
    variants : sequence
        Reduced variants (see :func:`pwlreduce.reduction.reduce`), or ``(label, choose)`` pairs with
        ``choose(system) -> variant`` called at each ε (an a priori choice such as
        :func:`pwlreduce.studies.nearfield.near_field_rules`; its rows carry ``rules`` and
        ``choice_seconds``).
    state : str
        The output whose amplitude is compared.
    options : SweepOptions, optional
        Sweep options (default: the paper's 60 + 4 periods, sweep-up).

    Returns
    -------
    rows : list of dict
        One per (ε, variant): ``model``, ``eps``, ``variant``, ``max_E``, ``median_E``,
        ``max_E_over_eps``, ``n_used``, ``n_freq``, ``seconds`` (the ROM's sweep), ``full_seconds``,
        ``n_surfaces``, ``n_regions`` (of the runtime form at the first frequency).
    frcs : dict
        ``(eps, label) -> SweepResult`` (``"full"`` for the full model; the label of a variant is
        the variant, its rules joined by ``/``, or the label of a ``(label, choose)`` pair).
    """
    opts = options or SweepOptions()
    rows: list[dict] = []
    frcs: dict = {}
    models: dict = {}
    chosen: dict = {}
    labels = [_label(v) for v in variants]
    for eps in eps_values:
        system = build(float(eps))
        t0 = time.perf_counter()
        full = sweep(build_model(system, "full"), grid, opts, progress=progress)
        full.attrs["seconds"] = time.perf_counter() - t0
        frcs[(eps, "full")] = full
        for v, label in zip(variants, labels):
            if isinstance(v, tuple) and len(v) == 2 and callable(v[1]):
                t0 = time.perf_counter()
                chosen[(eps, label)] = (v[1](system), time.perf_counter() - t0)
            model = models[(eps, label)] = build_model(system, chosen[(eps, label)][0] if (eps, label) in chosen else v)
            t0 = time.perf_counter()
            frcs[(eps, label)] = sweep(model, grid, opts, progress=progress)
            frcs[(eps, label)].attrs["seconds"] = time.perf_counter() - t0
    # one set of frequencies for every ε and variant, so that the errors compare like with like
    ok = usable_frequencies([amplitude(r, state) for r in frcs.values()], [r.period for r in frcs.values()])
    for eps in eps_values:
        full = frcs[(eps, "full")]
        t_full = full.attrs["seconds"]
        roms = [frcs[(eps, label)] for label in labels]
        E_all, _ = peak_errors(amplitude(full, state), [amplitude(r, state) for r in roms], full.period,
                               [r.period for r in roms])  # fmt: skip
        for label, r, E in zip(labels, roms, E_all):
            rt = models[(eps, label)].runtime(float(full.omega[0]))
            extra = {}
            if (eps, label) in chosen:
                rules, secs = chosen[(eps, label)]
                extra = {"rules": rules if isinstance(rules, str) else "/".join(rules), "choice_seconds": secs}
            rows.append(
                {
                    **extra,
                    "model": name,
                    "eps": float(eps),
                    "variant": label,
                    "max_E": float(np.max(E[ok])) if ok.any() else float("nan"),
                    "median_E": float(np.median(E[ok])) if ok.any() else float("nan"),
                    "max_E_over_eps": float(np.max(E[ok]) / eps) if ok.any() else float("nan"),
                    "n_used": int(ok.sum()),
                    "n_freq": int(len(ok)),
                    "seconds": float(r.attrs["seconds"]),
                    "full_seconds": float(t_full),
                    "n_surfaces": int(rt.n_surfaces),
                    "n_regions": int(rt.n_regions),
                }
            )
    return rows, frcs
