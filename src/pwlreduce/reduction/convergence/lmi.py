"""The search for a common quadratic Lyapunov function: :func:`common_lyapunov` and its front ends.

The theory and the overview are in :mod:`pwlreduce.reduction.convergence`.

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
"""

from __future__ import annotations

import warnings
from typing import Any

import numpy as np

from ...errors import ParameterError
from .certificates import (
    _balance,
    _spectral_abscissa,
    distinct_matrices,
    dual_value,
    lyapunov_decay_rate,
    pair_certificate,
)
from .result import ConvergenceResult
from .sdp import _check_solver, _Primal, _rate_weight, _solve_dual

__all__ = [
    "common_lyapunov",
    "check_convergence",
    "model_matrices",
    "MARGIN_RTOL",
    "ROUNDOFF_FACTOR",
    "DUAL_FACTOR",
    "INFEASIBLE_COND",
    "INFEASIBLE_RTOL",
    "DEFAULT_KAPPA",
]

#: smallest certified margin, relative to the time scale ρ, that counts as "feasible"
MARGIN_RTOL = 1e-8
#: factor on n · u · cond(P̂) (round-off of the certificate check) in the feasibility threshold
ROUNDOFF_FACTOR = 100.0
#: factor on (n_regions + 1) · n · u, the round-off of the dual check (‖Âᵢ‖ ≤ 1, Σ tr Zᵢ = 1)
DUAL_FACTOR = 10.0
#: relative precision of the best rate when no CQLF exists (the search stops earlier then)
INFEASIBLE_RTOL = 0.05
#: a dual certificate that excludes every CQLF with cond(P̂) below this counts as infeasibility: a
#: P̂ with a larger condition number could not be verified in double precision anyway
INFEASIBLE_COND = 1e10
#: default bound on the condition number of the balanced certificate P̂
DEFAULT_KAPPA = 1e6

_UNIT_ROUNDOFF = np.finfo(float).eps / 2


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
            False,
            0.0,
            None,
            "none",
            "inconclusive",
            "every linear part is zero: solutions neither converge nor diverge (margin 0); no strict CQLF exists",
            upper_bound=0.0,
            threshold=0.0,
            time_scale=0.0,
            matrices=A,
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
    from ...runtime.form import PWAModel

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
    if rt.selector.keyed:
        warnings.warn(
            f"the regions of this model are built as trajectories enter them: the convergence test covers the "
            f"{rt.n_regions} built so far only",
            RuntimeWarning,
            stacklevel=3,
        )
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
    model_or_system : CPWLSystem, HingeSystem, FullModel, ReducedModel, PWAModel or array_like (n_regions, n, n)
        A system (one element, :class:`~pwlreduce.system.CPWLSystem`, or several,
        :class:`~pwlreduce.system.hinge.HingeSystem`) is turned into ``build_model(system, variant, order)``.
    variant : str or sequence of str, optional
        ``"full"`` (default), ``"critical"``, ``"discontinuous"``, ``"min"``, ``"max"``, ``"auto"``, …
        (systems only).
    order : int or "exact", optional
        Order of the slow manifolds of a ROM (systems only).
    omega : float, optional
        Forcing frequency for the runtime form; the linear parts do not depend on it (checked).
    **options
        Passed to :func:`common_lyapunov` (``kappa``, ``rtol``, ``solver``, …).

    Returns
    -------
    ConvergenceResult
        For a discontinuous model the message notes that a CQLF does not imply convergence.  For a
        model whose regions are built as trajectories enter them (a keyed lattice ROM) the test
        covers the regions built so far (a RuntimeWarning says so).

    Raises
    ------
    ParameterError
        For an argument that is none of these (the message names its type).
    """
    from ...system.cpwl import CPWLSystem
    from ...system.hinge import HingeSystem

    info: dict[str, Any] = {}
    if isinstance(model_or_system, (CPWLSystem, HingeSystem)):
        from ..build import build_model

        model = build_model(model_or_system, variant, order)
        A, info = model_matrices(model, omega)
    elif hasattr(model_or_system, "runtime") or type(model_or_system).__name__ == "PWAModel":
        A, info = model_matrices(model_or_system, omega)
    elif isinstance(model_or_system, (np.ndarray, list, tuple)) or hasattr(model_or_system, "__array__"):
        A = model_or_system
    else:
        raise ParameterError(
            "check_convergence: argument 'model_or_system' must be a CPWLSystem, a HingeSystem, a model with "
            "runtime(omega) (FullModel, ReducedModel), a PWAModel or an array of matrices "
            f"(n_regions, n, n), got {type(model_or_system).__name__}"
        )
    return _convergence_of(A, info, omega, **options)


def _convergence_of(matrices, info: dict[str, Any], omega: float = 1.0, **options) -> ConvergenceResult:
    """:func:`common_lyapunov` of the linear parts of a model (:func:`model_matrices`), with the notes
    its ``info`` calls for (a discontinuous model, Ω-dependent linear parts)."""
    res = common_lyapunov(matrices, **options)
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
