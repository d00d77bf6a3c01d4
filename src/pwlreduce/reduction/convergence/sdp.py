"""The semidefinite programs of the convergence test (cvxpy, imported when first solved).

:class:`_Primal` is the feasibility oracle t(α̂) of the rate search, :func:`_solve_dual` the
theorem-of-alternatives certificate; both are verified with numpy afterwards
(:mod:`pwlreduce.reduction.convergence.certificates`).
"""

from __future__ import annotations

import functools
import warnings
from typing import Any

import numpy as np

from ...errors import ParameterError

__all__ = ["SDP_SOLVERS"]

#: cvxpy solvers that handle semidefinite constraints (open source first)
SDP_SOLVERS = ("CLARABEL", "SCS", "CVXOPT", "SDPA", "MOSEK", "COPT")

#: tighter than the solvers' defaults: the slow rates of a stiff model are ~ε of the time scale
_SOLVER_OPTIONS = {
    "CLARABEL": {"tol_gap_abs": 1e-11, "tol_gap_rel": 1e-11, "tol_feas": 1e-11, "tol_ktratio": 1e-9, "max_iter": 400},
    "SCS": {"eps_abs": 1e-9, "eps_rel": 1e-9, "max_iters": 200000},
}


#: an SDP of at most this many linear subsystems runs Clarabel on one thread (:func:`_options`)
ONE_THREAD_MAX = 64


def _options(name: str, n_regions: int) -> dict:
    """The options of solver ``name`` for an SDP of ``n_regions`` linear subsystems:
    :data:`_SOLVER_OPTIONS`, and, for at most :data:`ONE_THREAD_MAX` of them, Clarabel on one
    thread where it has threads (``max_threads``, Clarabel ≥ 0.10).  Such a small SDP gains nothing
    from a second thread, which costs wall time on a shared machine (the full car's LMI: the same
    certificate, bit for bit, in 2.6 s instead of 3.9 s at load 2.5); a large one (a lattice ROM's
    1024) keeps the solver's threads."""
    opts = dict(_SOLVER_OPTIONS.get(name, {}))
    if name == "CLARABEL" and n_regions <= ONE_THREAD_MAX and _clarabel_has_threads():
        opts["max_threads"] = 1
    return opts


@functools.cache
def _clarabel_has_threads() -> bool:
    """Whether the installed Clarabel has the setting ``max_threads``."""
    try:
        import clarabel

        return hasattr(clarabel.DefaultSettings(), "max_threads")
    except (ImportError, AttributeError):
        return False


# -- the SDPs ----------------------------------------------------------------------------------
def _check_solver(solver) -> list[str]:
    import cvxpy as cp

    installed = set(cp.installed_solvers())
    if solver is None:
        order = [s for s in SDP_SOLVERS if s in installed]
        if not order:
            raise ParameterError(
                "no semidefinite-programming solver for cvxpy is installed; install 'clarabel' or 'scs' from PyPI"
            )
        return order[:2]
    name = str(solver).upper()
    if name not in SDP_SOLVERS:
        raise ParameterError(f"argument 'solver' must be one of the SDP solvers {SDP_SOLVERS}, got {solver!r}")
    if name not in installed:
        raise ParameterError(
            f"argument 'solver': {name} is not installed for cvxpy (installed: {sorted(installed)}); "
            "clarabel and scs are on PyPI"
        )
    return [name]


def _rate_weight(A: np.ndarray, transpose: bool = False) -> np.ndarray:
    """W = G^{-1/4}, G = mean of ÂᵢᵀÂᵢ (or ÂᵢÂᵢᵀ): a congruence that scales each direction by its rate^{-1/2}.

    In a stiff model the LMI Âᵢᵀ P + P Âᵢ + 2αP has eigenvalues of order 1 in the fast directions and
    of order ε near the slow boundary; W (·) Wᵀ brings both to order 1.  The congruence does not change
    the feasible set (W is invertible) and only sign(t) of the oracle is used.
    """
    n = A.shape[1]
    G = np.mean([M @ M.T if transpose else M.T @ M for M in A], axis=0)
    w, V = np.linalg.eigh(0.5 * (G + G.T))
    floor = 1e-16 * max(float(w[-1]), np.finfo(float).tiny)
    if w[-1] <= 0:
        return np.eye(n)
    w = np.maximum(w, floor)
    return (V * w**-0.25) @ V.T  # ‖Âᵢ‖ ≤ 1, so W ≽ I: the slow directions are scaled up


class _Primal:
    """minimise t s.t. W(ÂᵢᵀP + PÂᵢ + 2αP)Wᵀ ≼ tI, I/κ ≼ P ≼ I, tr P ≥ 1; compiled once (α a parameter)."""

    def __init__(self, A: np.ndarray, kappa: float, weight: np.ndarray):
        import cvxpy as cp

        n = A.shape[1]
        self.n_regions = int(A.shape[0])
        eye = np.eye(n)
        W = weight
        self.P = cp.Variable((n, n), symmetric=True)
        self.t = cp.Variable()
        self.alpha = cp.Parameter()
        # normalised as I/κ ≼ P ≼ I, tr P ≥ 1: every certificate with cond(P) ≤ κ, scaled to λ_max = 1,
        # satisfies this (so no certificate is lost), P is of the same magnitude as t (which the
        # interior-point solvers need), and P cannot shrink towards 0 when α is infeasible, so t(α)
        # grows at the same scale on both sides of the optimum (for the regula falsi)
        cons = [self.P >> eye / kappa, self.P << eye, cp.trace(self.P) >= 1.0]
        for Ai in A:
            S = Ai.T @ self.P + self.P @ Ai
            X = W @ (0.5 * (S + S.T) + 2 * self.alpha * self.P) @ W.T
            cons.append(0.5 * (X + X.T) << self.t * eye)
        self.problem = cp.Problem(cp.Minimize(self.t), cons)

    def solve(self, alpha: float, solvers: list[str]):
        """(P, t, solver, status) or (None, nan, solver, status) when every solver fails."""
        import cvxpy as cp

        self.alpha.value = float(alpha)
        last = ("", "not run")
        for name in solvers:
            try:
                with warnings.catch_warnings():  # "may be inaccurate": the certificate is verified anyway
                    warnings.simplefilter("ignore", UserWarning)
                    self.problem.solve(solver=name, **_options(name, self.n_regions))
            except (cp.error.SolverError, ArithmeticError, ValueError) as exc:
                last = (name, f"solver error: {exc}")
                continue
            status = self.problem.status
            if status in (cp.OPTIMAL, cp.OPTIMAL_INACCURATE) and self.P.value is not None and self.t.value is not None:
                return np.array(self.P.value), float(self.t.value), name, status
            last = (name, status)
        return None, float("nan"), last[0], last[1]


def _solve_dual(A: np.ndarray, solvers: list[str], level: float = 0.0):
    """max β s.t. Zᵢ ≽ 0, Σ tr Zᵢ = 1, Σ((Âᵢ+aI)Zᵢ + Zᵢ(Âᵢ+aI)ᵀ) ≽ βI, β ≤ 1 (a = ``level``).

    Returns (Z, solver) with the Zᵢ projected onto the PSD cone and renormalised, or (None, solver);
    the certificate is then checked by :func:`dual_value`.  (Unlike the primal, the dual is best
    conditioned without the rate weight: tried on the stiff models, the weight lowers the verified
    β by orders of magnitude.)
    """
    import cvxpy as cp

    R, n, _ = A.shape
    eye = np.eye(n)
    Z = [cp.Variable((n, n), symmetric=True) for _ in range(R)]
    beta = cp.Variable()
    S: Any = sum((Ai + level * eye) @ Zi + Zi @ (Ai + level * eye).T for Ai, Zi in zip(A, Z))
    cons = [Zi >> 0 for Zi in Z] + [sum(cp.trace(Zi) for Zi in Z) == 1, 0.5 * (S + S.T) >> beta * eye, beta <= 1]
    prob = cp.Problem(cp.Maximize(beta), cons)
    for name in solvers:
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", UserWarning)
                prob.solve(solver=name, **_options(name, R))
        except (cp.error.SolverError, ArithmeticError, ValueError):
            continue
        if prob.status in (cp.OPTIMAL, cp.OPTIMAL_INACCURATE) and all(Zi.value is not None for Zi in Z):
            Zs = [_psd_part(np.array(Zi.value)) for Zi in Z]
            total = sum(float(np.trace(Zi)) for Zi in Zs)
            if total <= 0:
                return None, name
            return [Zi / total for Zi in Zs], name
    return None, solvers[-1] if solvers else ""


def _psd_part(Z: np.ndarray) -> np.ndarray:
    Z = 0.5 * (Z + Z.T)
    w, V = np.linalg.eigh(Z)
    return (V * np.clip(w, 0.0, None)) @ V.T
