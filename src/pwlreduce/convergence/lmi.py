"""The convergence property: a common quadratic Lyapunov function (CQLF) by an LMI.

Pavlov et al. (the paper's ref. [37]) show that a continuous piecewise-affine system with a
time-dependent input is (quadratically) convergent — every solution tends to one bounded steady
state, period-1 under periodic forcing, so there are no coexisting periodic solutions and no sub- or
superharmonic resonances — when its linear subsystems share a quadratic Lyapunov function,

    P = Pᵀ ≻ 0,        Aᵢᵀ P + P Aᵢ ≺ 0    for every region i,

and the paper (Sect. 4.2) quotes the converse: a CQLF exists if and only if the system is
*quadratically* convergent.  The forcing (the affine part N φ(t) of each region) plays no role; only
the distinct linear parts ``M[r]`` of the runtime form (:class:`~pwlreduce.runtime.PWAModel`) enter.
For two regions whose matrices differ by a rank-one term (one switching hyperplane, as in every
CPWL full model here) there is a closed-form test (Shorten & Narendra, IEEE TAC 2003, for companion
forms; Shorten, Mason, O'Cairbre & Curran, Int. J. Control 2004, for any rank-one difference): a
CQLF of Hurwitz A₁, A₂ exists iff A₁A₂ has no negative real eigenvalue.  The "only if" half holds
for any pair and is used here as a certificate (:func:`pair_certificate`); the tests use both.

What ``margin`` means
---------------------
The LMI is solved as a generalised eigenvalue problem: the largest α such that

    Aᵢᵀ P + P Aᵢ ≼ −2 α P    for all i,     I ≼ P̂ ≼ κ I,

i.e. V(δ) = δᵀ P δ satisfies dV/dt ≤ −2 α V for the difference δ of any two solutions in every
linear subsystem: two solutions approach each other at least like e^{−α t} in the P-norm.  So the
``margin`` α is a **common exponential convergence rate in the model's time units (1/time)**; it does
not change under a change of state coordinates (unlike a margin of Aᵀ P + P A ≼ −α I), it is at most
the slowest decay rate of the subsystems (``upper_bound`` = minᵢ −max Re λ(Aᵢ)), it reaches that
bound for a single diagonalisable matrix (up to the κ cap and the bisection tolerance), and
**margin > 0 ⇔ convergent** (P is a CQLF).  P̂ is P in balanced, time-normalised coordinates
(below); κ (default 10⁶) caps its condition number so the problem is bounded.

The reported margin is never the solver's number: it is recomputed with numpy from the certificate
as minᵢ −½ λ_max(L⁻¹ (Âᵢᵀ P̂ + P̂ Âᵢ) L⁻ᵀ) with P̂ = L Lᵀ (Cholesky, ``eigvalsh``), times ρ
(:func:`lyapunov_decay_rate`).  The balancing T and ρ are powers of two, so Â = T⁻¹AT/ρ is exact
and this is the check of the returned P = T⁻ᵀ P̂ T⁻¹ against the user's matrices, without the
ill-conditioning that P has in the user's coordinates of a stiff model.

Numerical safeguards
--------------------
* **Balancing and time scale.**  Stiff full models (fast eigenvalues of order 1/ε) are first
  balanced by one diagonal similarity T for all regions (``scipy.linalg.matrix_balance`` of Σ|Aᵢ|)
  and divided by the time scale ρ ≥ maxᵢ ‖T⁻¹ Aᵢ T‖₂, so the LMI sees matrices of norm ≤ 1.
* **Rate weight.**  Near the optimum the LMI is of order 1 in the fast directions and of order ε in
  the slow ones; the oracle applies the congruence W (·) Wᵀ, W = (mean ÂᵢᵀÂᵢ)^{-1/4}, which brings
  both to order 1 without changing the feasible set.  With balancing and weight the certified rate
  of the quarter-car full model stays within 0.3 % of ``upper_bound`` from ε = 0.1 down to
  ε = 10⁻⁷ (below ε ≈ 5·10⁻⁷ the rate is under ``margin_rtol`` of the time scale, see
  Thresholds); without either, it degrades from ε ≈ 10⁻⁶.
* **Search.**  For fixed α̂ the SDP ``minimise t s.t. W(Âᵢᵀ P̂ + P̂ Âᵢ + 2 α̂ P̂)Wᵀ ≼ t I,
  I/κ ≼ P̂ ≼ I, tr P̂ ≥ 1`` (the same certificates as I ≼ P̂ ≼ κ I, up to scale) is always feasible
  (no solver "infeasible" status to interpret); α̂ is feasible iff t ≤ 0, and t(α̂) is monotone.
  The search probes just below ``upper_bound`` first (the common rate is often close to the
  slowest subsystem's), then runs a safeguarded regula falsi on t(α̂) between the certified rate
  of P̂ = I and the smallest infeasible α̂, until the bracket is below ``rtol`` (relative); the
  problem is compiled once (a cvxpy parameter for α̂).  Solver failures fall back to the next
  solver (CLARABEL, then SCS), with tolerances tighter than their defaults.
* **Thresholds.**  ``feasible`` needs the certified α̂ = α/ρ to exceed
  ``max(margin_rtol, ROUNDOFF_FACTOR · n · u · cond(P̂))`` (u the unit round-off; default
  ``margin_rtol = MARGIN_RTOL = 1e-8``): the second term bounds the round-off of the check itself,
  the first refuses rates that are eight orders of magnitude below the fastest time scale of the
  model, which the model's own matrices (computed in floating point) cannot resolve reliably.  So a
  solver "optimal" with α ≈ 10⁻⁹ ρ is reported ``"inconclusive"``, not feasible.
* **Infeasibility: a pair.**  When no P is certified, every pair of regions is tried first: if
  AᵢAⱼ has a (robustly) negative real eigenvalue, no CQLF exists (:func:`pair_certificate`; for
  two Hurwitz regions across one hyperplane this test is exact, see above).
* **Infeasibility: the dual.**  Otherwise the dual (theorem of alternatives) is
  solved at a level a ≤ 0 (a = half the smallest rate the search found infeasible when that is
  < 0, else a = 0): Zᵢ ≽ 0 with Σ tr Zᵢ = 1 maximising the smallest eigenvalue m of
  Σᵢ((Âᵢ + aI)Zᵢ + Zᵢ(Âᵢ + aI)ᵀ).  For every P ≻ 0 with rate α, tr(P Σ₀) = Σ tr(Zᵢ(ÂᵢᵀP + PÂᵢ)) ≤
  −2α tr(PZ), so m > 0 proves that no CQLF exists at all, and m ≤ 0 at a < 0 still proves that
  every CQLF has cond(P̂) ≥ 2|a| / (|m| n) (:func:`dual_value`).  The latter matters because the
  certificate is often singular (modes that take no part in the obstruction), so that m is 0 up
  to round-off.  m is recomputed with numpy (Zᵢ projected onto the PSD cone and renormalised) and
  lowered by ``DUAL_FACTOR · (n_regions + 1) · n · u`` for round-off.  The status is
  ``"infeasible"`` when a region is not Hurwitz, a pair certificate exists, or the dual excludes
  every P with cond(P̂) < ``INFEASIBLE_COND`` = 10¹⁰ (a P̂ more ill-conditioned than that could
  not be verified in double precision anyway; the message and ``dual_cond_bound`` say which);
  otherwise ``"inconclusive"`` (a boundary case, or a CQLF that needs cond(P̂) > κ).  Without a
  CQLF the best rate is located to ``INFEASIBLE_RTOL`` = 5 % only.

Regions of a reduced model that no trajectory can visit still enter the test, which makes it
sufficient but possibly conservative.  For a *discontinuous* model (the discontinuous ROM, Eq. 20)
a CQLF of the linear parts does not imply convergence: Pavlov et al.'s result needs a continuous
right-hand side (a Filippov system needs further conditions on the jump); the result says so.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass, field
from typing import Any, Sequence

import numpy as np
import scipy.linalg as sla

from ..errors import DimensionError, NonFiniteError, ParameterError

__all__ = [
    "ConvergenceResult",
    "common_lyapunov",
    "check_convergence",
    "lyapunov_decay_rate",
    "model_matrices",
    "distinct_matrices",
    "MARGIN_RTOL",
    "ROUNDOFF_FACTOR",
    "DUAL_FACTOR",
    "INFEASIBLE_COND",
    "INFEASIBLE_RTOL",
    "PAIR_RTOL",
    "pair_certificate",
    "dual_value",
    "DEFAULT_KAPPA",
    "SDP_SOLVERS",
]

#: smallest certified margin, relative to the time scale ρ, that counts as "feasible"
MARGIN_RTOL = 1e-8
#: factor on n · u · cond(P̂) (round-off of the certificate check) in the feasibility threshold
ROUNDOFF_FACTOR = 100.0
#: factor on (n_regions + 1) · n · u, the round-off of the dual check (‖Âᵢ‖ ≤ 1, Σ tr Zᵢ = 1)
DUAL_FACTOR = 10.0
#: relative size (of max |eig(AᵢAⱼ)|) of a negative real eigenvalue, and of its separation from the
#: others, that counts as a pair certificate (:func:`pair_certificate`)
PAIR_RTOL = 1e-8
#: relative precision of the best rate when no CQLF exists (the search stops earlier then)
INFEASIBLE_RTOL = 0.05
#: a dual certificate that excludes every CQLF with cond(P̂) below this counts as infeasibility: a
#: P̂ with a larger condition number could not be verified in double precision anyway
INFEASIBLE_COND = 1e10
#: default bound on the condition number of the balanced certificate P̂
DEFAULT_KAPPA = 1e6
#: relative tolerance for merging equal region matrices
DISTINCT_RTOL = 1e-12
#: cvxpy solvers that handle semidefinite constraints (open source first)
SDP_SOLVERS = ("CLARABEL", "SCS", "CVXOPT", "SDPA", "MOSEK", "COPT")

_UNIT_ROUNDOFF = np.finfo(float).eps / 2

#: tighter than the solvers' defaults: the slow rates of a stiff model are ~ε of the time scale
_SOLVER_OPTIONS = {
    "CLARABEL": {"tol_gap_abs": 1e-11, "tol_gap_rel": 1e-11, "tol_feas": 1e-11, "tol_ktratio": 1e-9, "max_iter": 400},
    "SCS": {"eps_abs": 1e-9, "eps_rel": 1e-9, "max_iters": 200000},
}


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


# -- matrices ----------------------------------------------------------------------------------
def _as_matrices(matrices) -> np.ndarray:
    try:
        arr = np.asarray(matrices)
    except (TypeError, ValueError):
        raise DimensionError(
            "argument 'matrices' must be a sequence of square (n, n) arrays of one size or an array of shape (n_regions, n, n)"
        ) from None
    if arr.dtype == object:
        raise DimensionError(
            "argument 'matrices' must be square (n, n) arrays all of the same size, got a ragged sequence"
        )
    if np.iscomplexobj(arr):
        raise ParameterError("argument 'matrices' must be real, got complex entries")
    try:
        arr = arr.astype(float)
    except (TypeError, ValueError):
        raise ParameterError("argument 'matrices' must hold numbers") from None
    if arr.ndim == 2:
        arr = arr[None]
    if arr.ndim != 3 or arr.shape[1] != arr.shape[2] or arr.shape[0] == 0 or arr.shape[1] == 0:
        raise DimensionError(
            f"argument 'matrices' must have shape (n_regions, n, n) with n_regions ≥ 1 and n ≥ 1 (or be one (n, n) matrix), got {np.shape(matrices)}"
        )
    if not np.all(np.isfinite(arr)):
        raise NonFiniteError("argument 'matrices' has NaN or infinite entries")
    return arr


def distinct_matrices(matrices, rtol: float = DISTINCT_RTOL) -> np.ndarray:
    """The distinct matrices of a stack (relative tolerance ``rtol`` of the largest entry)."""
    arr = _as_matrices(matrices)
    scale = max(float(np.max(np.abs(arr))), np.finfo(float).tiny)
    kept: list[np.ndarray] = []
    for M in arr:
        if not any(np.max(np.abs(M - K)) <= rtol * scale for K in kept):
            kept.append(M)
    return np.stack(kept)


def lyapunov_decay_rate(P, matrices) -> float:
    """Certified rate of V(δ) = δᵀ P δ: min over i of −½ λ_max(L⁻¹ (AᵢᵀP + PAᵢ) L⁻ᵀ), P = L Lᵀ.

    Plain numpy (Cholesky, triangular solves by ``numpy.linalg.solve``, ``eigvalsh``), independent of
    any SDP solver.  Returns −inf when P is not positive definite.

    Parameters
    ----------
    P : array_like, shape (n, n)
        Symmetrised before use.
    matrices : array_like, shape (n_regions, n, n) or (n, n)
    """
    arr = _as_matrices(matrices)
    P = np.asarray(P, dtype=float)
    if P.shape != arr.shape[1:]:
        raise DimensionError(f"argument 'P' must have shape {arr.shape[1:]}, got {P.shape}")
    P = 0.5 * (P + P.T)
    try:
        L = np.linalg.cholesky(P)
    except np.linalg.LinAlgError:
        return float("-inf")
    rate = float("inf")
    for A in arr:
        S = A.T @ P + P @ A
        X = np.linalg.solve(L, S)
        G = np.linalg.solve(L, X.T)  # L⁻¹ S L⁻ᵀ (S symmetric)
        lam = float(np.max(np.linalg.eigvalsh(0.5 * (G + G.T))))
        rate = min(rate, -0.5 * lam)
    return rate


def _spectral_abscissa(A: np.ndarray) -> float:
    return float(np.max(np.linalg.eigvals(A).real))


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
        I = np.eye(n)
        W = weight
        self.P = cp.Variable((n, n), symmetric=True)
        self.t = cp.Variable()
        self.alpha = cp.Parameter()
        # normalised as I/κ ≼ P ≼ I, tr P ≥ 1: every certificate with cond(P) ≤ κ, scaled to λ_max = 1,
        # satisfies this (so no certificate is lost), P is of the same magnitude as t (which the
        # interior-point solvers need), and P cannot shrink towards 0 when α is infeasible, so t(α)
        # grows at the same scale on both sides of the optimum (for the regula falsi)
        cons = [self.P >> I / kappa, self.P << I, cp.trace(self.P) >= 1.0]
        for Ai in A:
            S = Ai.T @ self.P + self.P @ Ai
            X = W @ (0.5 * (S + S.T) + 2 * self.alpha * self.P) @ W.T
            cons.append(0.5 * (X + X.T) << self.t * I)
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
                    self.problem.solve(solver=name, **_SOLVER_OPTIONS.get(name, {}))
            except (cp.error.SolverError, ArithmeticError, ValueError) as exc:
                last = (name, f"solver error: {exc}")
                continue
            status = self.problem.status
            if status in (cp.OPTIMAL, cp.OPTIMAL_INACCURATE) and self.P.value is not None:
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
    I = np.eye(n)
    Z = [cp.Variable((n, n), symmetric=True) for _ in range(R)]
    beta = cp.Variable()
    S = sum((Ai + level * I) @ Zi + Zi @ (Ai + level * I).T for Ai, Zi in zip(A, Z))
    cons = [Zi >> 0 for Zi in Z] + [sum(cp.trace(Zi) for Zi in Z) == 1, 0.5 * (S + S.T) >> beta * I, beta <= 1]
    prob = cp.Problem(cp.Maximize(beta), cons)
    for name in solvers:
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", UserWarning)
                prob.solve(solver=name, **_SOLVER_OPTIONS.get(name, {}))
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


def dual_value(matrices, Z: Sequence[np.ndarray], level: float = 0.0) -> float:
    """λ_min(Σᵢ((Aᵢ + aI)Zᵢ + Zᵢ(Aᵢ + aI)ᵀ)) with numpy, a = ``level``: the dual certificate's value.

    For Zᵢ ⪰ 0 with Σ tr Zᵢ = 1 and any P ≻ 0 with AᵢᵀP + PAᵢ ⪯ −2αP for all i,
    tr(P Σ₀) = Σᵢ tr(Zᵢ(AᵢᵀP + PAᵢ)) ≤ −2α tr(PZ) with Z = Σ Zᵢ, Σ₀ the sum at a = 0.  So a value
    m = dual_value > 0 at a ≤ 0 proves α < a ≤ 0 for every P (no CQLF at all), and a value m ≤ 0 at
    a < 0 still proves α ≤ a + |m| n cond(P)/2, i.e. every CQLF has cond(P) ≥ 2|a| / (|m| n).
    """
    A = _as_matrices(matrices)
    if len(Z) != A.shape[0]:
        raise DimensionError(f"argument 'Z' must hold {A.shape[0]} matrices, one per region, got {len(Z)}")
    I = np.eye(A.shape[1])
    S = sum((Ai + level * I) @ np.asarray(Zi, float) + np.asarray(Zi, float) @ (Ai + level * I).T for Ai, Zi in zip(A, Z))
    return float(np.min(np.linalg.eigvalsh(0.5 * (S + S.T))))


def pair_certificate(matrices, rtol: float = PAIR_RTOL) -> tuple[int, int, float] | None:
    """A pair (i, j) for which AᵢAⱼ has a negative real eigenvalue λ, or None.

    Such a pair has no CQLF: if P were one, P would also be a Lyapunov function of Aⱼ⁻¹
    (Aⱼ⁻ᵀ(AⱼᵀP + PAⱼ)Aⱼ⁻¹ = PAⱼ⁻¹ + Aⱼ⁻ᵀP ≺ 0), hence of Aᵢ + μAⱼ⁻¹ for μ = −λ > 0, which would
    make that matrix Hurwitz, but (Aᵢ + μAⱼ⁻¹)Aⱼ v = (AᵢAⱼ − λ)v = 0 for an eigenvector v.  For two
    Hurwitz matrices whose difference has rank one (two regions across one hyperplane) the
    converse holds too (Shorten et al.): no negative real eigenvalue ⇒ a CQLF exists.

    Only eigenvalues that LAPACK returns as real, simple (separated from the others by more than
    ``rtol`` · max |eig|) and below −``rtol`` · max |eig| count, so that round-off cannot create one.

    Returns
    -------
    (i, j, λ) or None
    """
    A = _as_matrices(matrices)
    R = A.shape[0]
    for i in range(R):
        for j in range(R):
            if i == j:
                continue
            ev = np.linalg.eigvals(A[i] @ A[j])
            scale = float(np.max(np.abs(ev)))
            if scale == 0:
                continue
            for lam in ev[(ev.imag == 0) & (ev.real < -rtol * scale)].real:
                others = np.abs(ev - lam)
                if np.sum(others <= rtol * scale) == 1:  # simple (only itself is that close)
                    return i, j, float(lam)
    return None


def _balance(A: np.ndarray) -> np.ndarray:
    """Diagonal scaling d (T = diag(d)) balancing T⁻¹ Aᵢ T for all i at once."""
    _, (scale, _) = sla.matrix_balance(np.sum(np.abs(A), axis=0), permute=False, separate=True)
    scale = np.asarray(scale, dtype=float)
    return 2.0 ** np.round(np.log2(scale))  # powers of two (LAPACK's already are): T⁻¹AT is exact


# -- entry points ------------------------------------------------------------------------------
def common_lyapunov(
    matrices,
    *,
    kappa: float = DEFAULT_KAPPA,
    rtol: float = 1e-3,
    max_iter: int = 60,
    solver: str | None = None,
    balance: bool = True,
    weight: bool = True,
    certify_infeasible: bool = True,
    pair_test: bool = True,
    margin_rtol: float = MARGIN_RTOL,
) -> ConvergenceResult:
    """Find P = Pᵀ ≻ 0 with AᵢᵀP + PAᵢ ≼ −2αP for all i and the largest rate α (see module docs).

    Parameters
    ----------
    matrices : array_like, shape (n_regions, n, n), or one (n, n) matrix
        The linear parts of the regions (equal ones are merged).
    kappa : float, optional
        Bound κ > 1 on cond(P̂) in balanced coordinates (default 10⁶).
    rtol : float, optional
        Relative width of the final bisection bracket on α (0 < rtol < 1; default 10⁻³).
    max_iter : int, optional
        Maximum number of bisection steps.
    solver : str, optional
        cvxpy SDP solver; default CLARABEL with SCS as fallback.
    balance : bool, optional
        Balance the matrices by a diagonal similarity first (recommended for stiff models).
    weight : bool, optional
        Rate-normalising congruence of the LMI (recommended for stiff models; see module docs).
    certify_infeasible : bool, optional
        Solve the dual for an infeasibility certificate when no P is found (and no pair proves it).
    pair_test : bool, optional
        Try the pair certificate (:func:`pair_certificate`) before the dual.
    margin_rtol : float, optional
        Smallest margin, relative to the time scale ρ, accepted as feasible (default 10⁻⁸).

    Returns
    -------
    ConvergenceResult

    Raises
    ------
    DimensionError, NonFiniteError, ParameterError
        For malformed matrices or options.
    """
    A = distinct_matrices(matrices)
    try:
        kappa = float(kappa)
    except (TypeError, ValueError):
        raise ParameterError(f"argument 'kappa' must be a number > 1, got {kappa!r}") from None
    if not np.isfinite(kappa) or kappa <= 1:
        raise ParameterError(f"argument 'kappa' must be a finite number > 1, got {kappa!r}")
    try:
        rtol = float(rtol)
    except (TypeError, ValueError):
        raise ParameterError(f"argument 'rtol' must be a number in (0, 1), got {rtol!r}") from None
    if not (0 < rtol < 1):
        raise ParameterError(f"argument 'rtol' must be in (0, 1), got {rtol!r}")
    try:
        margin_rtol = float(margin_rtol)
    except (TypeError, ValueError):
        raise ParameterError(f"argument 'margin_rtol' must be a number in [0, 1), got {margin_rtol!r}") from None
    if not (0 <= margin_rtol < 1):
        raise ParameterError(f"argument 'margin_rtol' must be in [0, 1), got {margin_rtol!r}")
    if isinstance(max_iter, bool) or not isinstance(max_iter, (int, np.integer)) or max_iter < 0:
        raise ParameterError(f"argument 'max_iter' must be a non-negative integer, got {max_iter!r}")
    solvers = _check_solver(solver)
    R, n, _ = A.shape

    # balanced, time-normalised matrices Â = T⁻¹ A T / ρ
    d = _balance(A) if balance else np.ones(n)
    Ab = (A * d[None, None, :]) / d[None, :, None]  # T⁻¹ Aᵢ T with T = diag(d)
    rho = max(float(np.linalg.norm(M, 2)) for M in Ab)
    if rho > 0.0:
        rho = float(2.0 ** np.ceil(np.log2(rho)))  # a power of two: the scaling is exact
    else:
        return ConvergenceResult(
            False, 0.0, None, "none", "inconclusive",
            "every linear part is zero: solutions neither converge nor diverge (margin 0); no strict CQLF exists",
            upper_bound=0.0, threshold=0.0, time_scale=0.0, matrices=A,
        )
    Ah = Ab / rho
    ub_hat = min(-_spectral_abscissa(M) for M in Ah)  # normalised upper bound on any common rate
    hi = ub_hat
    best_rate, best_P = lyapunov_decay_rate(np.eye(n), Ah), np.eye(n)
    lo = best_rate
    used, last_status, iterations = "none", "", 0
    primal = None

    def cond(P):
        w = np.linalg.eigvalsh(P)
        return float(w[-1] / w[0]) if w[0] > 0 else float("inf")

    def threshold(P):
        return max(margin_rtol, ROUNDOFF_FACTOR * n * _UNIT_ROUNDOFF * cond(P))

    # search on the normalised rate: a first probe just below the upper bound (often enough: the
    # common rate is close to the slowest subsystem's), then safeguarded regula falsi on the
    # oracle value t(α) (monotone; the last feasible and infeasible probes), else bisection
    feas_pt = infeas_pt = None  # (α, t) of the last probes on each side
    widths: list[float] = []
    for k in range(max_iter):
        width = hi - lo
        tol = rtol if hi > 0 else max(rtol, INFEASIBLE_RTOL)  # no CQLF: the best rate needs less precision
        if width <= tol * max(abs(hi), abs(lo)) + 1e-3 * max(margin_rtol, _UNIT_ROUNDOFF):
            break
        if best_rate > threshold(best_P) and best_rate >= hi - rtol * abs(hi):
            break
        slow = len(widths) >= 2 and width > 0.5 * widths[-2]  # no halving in two steps: bisect
        if k == 0:
            mid = max(hi - 0.5 * rtol * abs(hi), lo + 0.5 * width)
        elif feas_pt is not None and infeas_pt is not None and infeas_pt[1] > feas_pt[1] and not slow:
            (a0, t0), (a1, t1) = feas_pt, infeas_pt
            mid = a0 + (a1 - a0) * (-t0) / (t1 - t0)
            mid = min(max(mid, lo + 0.02 * width), hi - 0.02 * width)
        else:
            mid = lo + 0.5 * width
        widths.append(width)
        if primal is None:
            primal = _Primal(Ah, kappa, _rate_weight(Ah) if weight else np.eye(n))
        P, t, used, last_status = primal.solve(mid, solvers)
        iterations += 1
        if P is None:
            break
        rate = lyapunov_decay_rate(P, Ah)
        if rate > best_rate:
            best_rate, best_P = rate, 0.5 * (P + P.T)
        if t <= 0 or rate >= mid:
            lo, feas_pt = max(lo, mid, rate), (mid, t)
        else:
            hi, infeas_pt = mid, (mid, t)
        lo = max(lo, best_rate)

    # the certificate in the user's coordinates, largest eigenvalue 1
    Tinv = np.diag(1.0 / d)
    P_user = Tinv @ best_P @ Tinv
    P_user = 0.5 * (P_user + P_user.T)
    P_user = P_user / np.max(np.linalg.eigvalsh(P_user))
    # T and ρ are powers of two, so Â = T⁻¹AT/ρ is exact and the numpy check of P̂ against Â is the
    # check of P against A (done there to avoid the conditioning of P in stiff user coordinates)
    margin = rho * best_rate + 0.0  # (no "-0")
    thr_hat = threshold(best_P)
    thr = rho * thr_hat
    kwargs = dict(
        upper_bound=rho * ub_hat,
        threshold=thr,
        time_scale=rho,
        condition=cond(best_P),
        matrices=A,
        iterations=iterations,
    )
    upper = kwargs["upper_bound"]
    if margin > thr:
        msg = (
            f"common quadratic Lyapunov function found for {R} linear subsystem(s): certified convergence rate "
            f"{margin:.6g} /time (upper bound {upper:.6g}), cond(P̂) = {kwargs['condition']:.3g}"
        )
        return ConvergenceResult(True, float(margin), P_user, used, "feasible", msg, **kwargs)

    unstable = [i for i, M in enumerate(A) if _spectral_abscissa(M / rho) > thr_hat]
    pair = None if (unstable or not pair_test) else pair_certificate(Ah)
    if pair is not None:
        pair = (pair[0], pair[1], pair[2] * rho**2)  # eigenvalue of AᵢAⱼ in the user's units
    kwargs["pair"] = pair
    beta, Z, cond_bound, level = float("nan"), None, 0.0, 0.0
    if certify_infeasible and not unstable and pair is None:
        # the dual at a level a between the infeasible end of the search and 0 (see dual_value)
        level = 0.5 * hi if hi < 0 else 0.0
        Zh, dual_solver = _solve_dual(Ah, solvers, level)
        used = used if used != "none" else dual_solver
        iterations += 1
        kwargs["iterations"] = iterations
        if Zh is not None:
            beta = dual_value(Ah, Zh, level)
            m = beta - DUAL_FACTOR * (R + 1) * n * _UNIT_ROUNDOFF  # guaranteed lower bound on the true value
            if m > 0:
                cond_bound = float("inf")
            elif level < 0:
                cond_bound = 2 * abs(level) / (max(-m, np.finfo(float).tiny) * n)
            if cond_bound >= INFEASIBLE_COND:
                T = np.diag(d)
                Z = tuple(T @ Zi @ T for Zi in Zh)
    kwargs["dual_margin"] = beta
    kwargs["dual_cond_bound"] = cond_bound
    kwargs["dual_level"] = rho * level
    if Z is not None or unstable or pair is not None:
        if unstable:
            why = f"linear subsystem(s) {unstable} not Hurwitz (upper bound on the rate {upper:.6g})"
        elif pair is not None:
            why = (
                f"the product of linear subsystems {pair[0]} and {pair[1]} has the negative real eigenvalue "
                f"{pair[2]:.6g}, which no pair with a common Lyapunov function has"
            )
        else:
            scope = "" if np.isinf(cond_bound) else f" with cond(P̂) < {cond_bound:.2g}"
            why = f"a verified dual certificate Zᵢ ⪰ 0 excludes every P{scope}"
        msg = (
            f"no common quadratic Lyapunov function for the {R} linear subsystem(s): {why}; "
            f"best rate found {margin:.4g} /time"
        )
        return ConvergenceResult(False, float(margin), None, used, "infeasible", msg, dual=Z, **kwargs)
    hint = (
        " The best P̂ is at the condition bound: retry with a larger 'kappa'."
        if kwargs["condition"] >= 0.5 * kappa
        else " The problem is at the boundary of feasibility (margin ≈ 0)."
    )
    msg = (
        f"inconclusive: best certified rate {margin:.3g} /time is below the threshold {thr:.3g} "
        f"(upper bound {upper:.3g}) and no infeasibility certificate was found (dual value {beta:.3g}; "
        f"last solver status {last_status or 'n/a'}).{hint}"
    )
    return ConvergenceResult(False, float(margin), None, used, "inconclusive", msg, **kwargs)


def model_matrices(model, omega: float = 1.0) -> tuple[np.ndarray, dict[str, Any]]:
    """The distinct linear parts M[r] of a model's runtime form, and facts about them.

    Parameters
    ----------
    model : FullModel, ReducedModel, PWAModel
        Anything with ``runtime(omega) -> PWAModel``, or a PWAModel.
    omega : float
        Forcing frequency used to build the runtime form (the linear parts do not depend on it; this
        is checked against a second frequency).

    Returns
    -------
    matrices : ndarray, shape (n_regions, n, n)
    info : dict
        ``omega_independent`` (bool or None for a bare PWAModel), ``continuous`` (bool),
        ``n_runtime_regions`` (int).
    """
    from ..runtime import PWAModel

    if isinstance(model, PWAModel):
        rt, other = model, None
    elif hasattr(model, "runtime"):
        rt = model.runtime(omega)
        other = model.runtime(1.7 * float(omega) + 0.3)
    else:
        raise ParameterError(
            f"expected a CPWLSystem, a model with runtime(omega) (FullModel, ReducedModel) or a PWAModel, got {type(model).__name__}"
        )
    info: dict[str, Any] = {"continuous": bool(rt.continuous), "n_runtime_regions": int(rt.n_regions)}
    if other is None:
        info["omega_independent"] = None
    else:
        same = other.M.shape == rt.M.shape and np.allclose(
            other.M, rt.M, rtol=0, atol=1e-12 * max(1.0, float(np.max(np.abs(rt.M))))
        )
        info["omega_independent"] = bool(same)
        if not same:
            warnings.warn(
                "the linear parts of this model depend on the forcing frequency Ω: the convergence test holds "
                f"for Ω = {omega:g} only",
                RuntimeWarning,
                stacklevel=3,
            )
    return distinct_matrices(rt.M), info


def check_convergence(model_or_system, variant="full", order=1, omega: float = 1.0, **options) -> ConvergenceResult:
    """The convergence LMI for a system, a model, a runtime form or a stack of matrices.

    Parameters
    ----------
    model_or_system : CPWLSystem, FullModel, ReducedModel, PWAModel or array_like (n_regions, n, n)
        A :class:`~pwlreduce.system.CPWLSystem` is turned into ``build_model(system, variant, order)``.
    variant : str, optional
        ``"full"`` (default), ``"critical"``, ``"discontinuous"``, ``"min"``, ``"max"``, … (systems only).
    order : int or "exact", optional
        Order of the slow manifolds of a ROM (systems only).
    omega : float, optional
        Forcing frequency for the runtime form; the linear parts do not depend on it (checked).
    **options
        Passed to :func:`common_lyapunov` (``kappa``, ``rtol``, ``solver``, …).

    Returns
    -------
    ConvergenceResult
        For a discontinuous model the message notes that a CQLF does not imply convergence.
    """
    from ..system import CPWLSystem

    info: dict[str, Any] = {}
    if isinstance(model_or_system, CPWLSystem):
        from ..reduce import build_model

        model = build_model(model_or_system, variant, order)
        A, info = model_matrices(model, omega)
    elif hasattr(model_or_system, "runtime") or type(model_or_system).__name__ == "PWAModel":
        A, info = model_matrices(model_or_system, omega)
    else:
        A = model_or_system
    res = common_lyapunov(A, **options)
    notes = []
    if info.get("continuous") is False:
        notes.append(
            "the model's field jumps across a switching surface: a CQLF of its linear parts does not imply "
            "convergence (Pavlov et al.'s result needs a continuous right-hand side)"
        )
    if info.get("omega_independent") is False:
        notes.append(f"the linear parts depend on Ω: result for Ω = {omega:g} only")
    if notes:
        from dataclasses import replace

        res = replace(res, message=res.message + ". Note: " + "; ".join(notes))
    return res
