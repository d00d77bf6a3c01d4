"""The outcome of the convergence test: :class:`ConvergenceResult`."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

__all__ = ["ConvergenceResult"]


@dataclass(frozen=True, eq=False)
class ConvergenceResult:
    """Outcome of the common-quadratic-Lyapunov-function test.

    Attributes
    ----------
    feasible : bool
        True iff a certificate P was found and verified: the system is (quadratically) convergent
        (for a continuous model).
    margin : float
        The certified common convergence rate α (1/time, model units): dV/dt ≤ −2 α V for
        V(δ) = δᵀ P δ in every linear subsystem.  For an infeasible or inconclusive result, the best α
        found (≤ the threshold, often negative).  Always finite.
    P : ndarray, shape (n, n), or None
        The certificate (symmetric positive definite, scaled to largest eigenvalue 1), None unless
        ``feasible``.
    solver : str
        The cvxpy solver used (``"none"`` when no SDP was needed).
    status : str
        ``"feasible"``, ``"infeasible"`` (proved: dual certificate or a non-Hurwitz region) or
        ``"inconclusive"`` (numerical boundary case).
    message : str
        What was found, and what to change when inconclusive.
    upper_bound : float
        minᵢ −max Re λ(Aᵢ): no quadratic (indeed no) common certificate can show a faster rate.
    threshold : float
        The margin (1/time) above which the result counts as feasible.
    time_scale : float
        ρ = maxᵢ ‖T⁻¹ Aᵢ T‖₂ of the balanced matrices (1/time).
    condition : float
        cond(P̂) of the best certificate in balanced coordinates (NaN if none).
    dual : tuple of ndarray or None
        Infeasibility certificate Z₁..Z_R (user coordinates, PSD; see :func:`dual_value`) when the
        status is ``"infeasible"`` by the dual, else None.
    dual_margin : float
        The dual certificate's value m (:func:`dual_value`, balanced and time-normalised units), NaN
        if not run.
    dual_cond_bound : float
        What the dual proves: every CQLF has cond(P̂) ≥ this (inf: no CQLF at all; 0: nothing).
    dual_level : float
        The level a (1/time) of the dual certificate: ``dual_value(matrices, dual, dual_level)`` is
        its value in the user's coordinates (same sign as ``dual_margin``).
    pair : (int, int, float) or None
        (i, j, λ) when AᵢAⱼ has the negative real eigenvalue λ, which proves that no CQLF exists
        (:func:`pair_certificate`).
    matrices : ndarray, shape (n_regions, n, n)
        The distinct linear parts tested.
    iterations : int
        Number of SDPs solved.
    """

    feasible: bool
    margin: float
    P: np.ndarray | None
    solver: str
    status: str
    message: str
    upper_bound: float = float("nan")
    threshold: float = float("nan")
    time_scale: float = float("nan")
    condition: float = float("nan")
    dual: tuple[np.ndarray, ...] | None = None
    dual_margin: float = float("nan")
    dual_cond_bound: float = 0.0
    dual_level: float = 0.0
    pair: tuple[int, int, float] | None = None
    matrices: np.ndarray = field(default_factory=lambda: np.zeros((0, 0, 0)), repr=False)
    iterations: int = 0

    @property
    def n_regions(self) -> int:
        return int(self.matrices.shape[0])

    @property
    def relative_margin(self) -> float:
        """margin / time_scale (dimensionless)."""
        return float(self.margin / self.time_scale) if self.time_scale > 0 else float("nan")

    def summary(self) -> dict[str, Any]:
        """``{"feasible": bool, "margin": float}`` — the shape of ``pwlreduce check --json``."""
        return {"feasible": bool(self.feasible), "margin": float(self.margin)}

    def to_dict(self) -> dict[str, Any]:
        """A JSON-serialisable summary (P as nested lists or None)."""
        return {
            "feasible": bool(self.feasible),
            "margin": float(self.margin),
            "status": self.status,
            "solver": self.solver,
            "message": self.message,
            "upper_bound": _finite_or_none(self.upper_bound),
            "threshold": _finite_or_none(self.threshold),
            "time_scale": _finite_or_none(self.time_scale),
            "condition": _finite_or_none(self.condition),
            "dual_margin": _finite_or_none(self.dual_margin),
            "dual_cond_bound": _finite_or_none(self.dual_cond_bound),
            "dual_excludes_every_P": bool(np.isinf(self.dual_cond_bound)),
            "pair": None if self.pair is None else [int(self.pair[0]), int(self.pair[1]), float(self.pair[2])],
            "n_regions": self.n_regions,
            "iterations": int(self.iterations),
            "P": None if self.P is None else np.asarray(self.P).tolist(),
        }

    def __repr__(self) -> str:
        return (
            f"ConvergenceResult(feasible={self.feasible}, margin={self.margin:.6g}, status={self.status!r}, "
            f"solver={self.solver!r}, n_regions={self.n_regions})"
        )


def _finite_or_none(x) -> float | None:
    x = float(x)
    return x if np.isfinite(x) else None
