"""Two-parameter continuation of codim-1 points of periodic orbits (see the package docstring)."""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field, replace
from functools import lru_cache
from typing import Any

import numpy as np

from .._util import integer as _int
from .._util import interval, single_blas
from .._util import number_in as _pos
from ..branches import ContinuationOptions, continuation
from ..branches._continuer import _Problem
from ..branches.options import check_steps
from ..engine.exact import run_exact
from ..engine.strategies import Exact
from ..errors import (
    ConvergenceError,
    DiscontinuousSensitivityError,
    ParameterError,
    RepellingManifoldError,
    SingularFastBlockError,
)
from ..periodic import PeriodMap, floquet_multipliers, solve_small
from ..reduction.build import build_model
from ..runtime.form import PWAModel
from ..sensitivity._orbit import (
    AUGMENTED_COND_MAX,
    EPS_NAMES,
    _builder,
    array_derivative,
    augmented_model,
    complex_step_builder,
)
from ..sensitivity._orbit import _Problem as _SensProblem

__all__ = ["ChartOptions", "Chart", "CodimTwoPoint", "chart", "CHART_KINDS"]

#: the codim-1 points a chart continues
CHART_KINDS = ("pd", "fold", "grazing")
#: |extremum| / max(1, its surface function's range over the orbit) below which a falling extremum
#: counts as a grazing ahead (see :meth:`_Curve._grazing_ahead`)
_NEAR_GRAZING = 1e-4
#: a step shorter than this fraction of ``ds_max`` on a pd or fold curve whose orbit crosses a
#: surface by a near-zero penetration sends the curve to its corner (:meth:`_Curve._refine_corner`)
_CRAWL = 1e-3
#: what a run at an iterate or a trial point may raise where there is no orbit or no model (the
#: corrector then fails, a trial point is discarded)
_NO_RUN = (ParameterError, ConvergenceError, SingularFastBlockError, RepellingManifoldError)
#: the codim-2 point met by a curve of one kind when another kind's test changes sign
_MEETS = {
    ("pd", "fold"): "fold-flip",
    ("fold", "pd"): "fold-flip",
    ("pd", "grazing"): "grazing-pd",
    ("grazing", "pd"): "grazing-pd",
    ("fold", "grazing"): "grazing-fold",
    ("grazing", "fold"): "grazing-fold",
    ("grazing", "grazing"): "double-grazing",
}


@dataclass(frozen=True)
class ChartOptions:
    """Options of :func:`chart` (validated at construction).

    Parameters
    ----------
    omega_window : float
        Half-width of the Ω range of the one-parameter continuation that finds the start point.
    max_points : int
        Points per direction (from the start towards smaller and towards larger p).
    ds, ds_min, ds_max : float
        Initial, smallest and largest step along the curve, measured in the (Ω, p) plane.
    tol : float
        Converged when ‖F(z) − z‖_∞ ≤ tol · max(1, ‖z‖_∞) and |g| ≤ tol.
    max_newton : int
        Corrector iterations per step.
    fd_rel_step : float
        Relative step of the forward differences of the test function g in z, Ω and p.
    bisection_tol : float
        Codim-2 points are located to this step length along the curve.
    max_angle : float
        Largest angle (radians) between successive tangents in the (Ω, p) plane.
    method : Exact
        Options of the exact engine.
    """

    omega_window: float = 0.1
    max_points: int = 500
    ds: float = 0.02
    ds_min: float = 1e-6
    ds_max: float = 0.05
    tol: float = 1e-10
    max_newton: int = 12
    fd_rel_step: float = 1e-7
    bisection_tol: float = 1e-8
    max_angle: float = 0.3
    method: Exact = field(default_factory=Exact)

    def __post_init__(self):
        o = "ChartOptions"
        check_steps(o, self)
        _int(o, "max_points", self.max_points, 1)
        _pos(o, "fd_rel_step", self.fd_rel_step, 0.0, 1e-2)
        _pos(o, "bisection_tol", self.bisection_tol)
        _pos(o, "omega_window", self.omega_window)
        _pos(o, "max_angle", self.max_angle, 0.0, math.pi)


@dataclass(frozen=True, eq=False)
class CodimTwoPoint:
    """A point where a chart's curve ends: a codim-2 point or the end of the curve.

    Attributes
    ----------
    kind : str
        ``fold-flip``, ``grazing-pd``, ``grazing-fold`` (another test function changes sign there),
        ``double-grazing`` (a grazing curve meets the grazing of another surface),
        ``span-end`` (the parameter span's end), ``curve-end`` (the corrector fails: the curve ends
        or turns too sharply) or ``max-points``.
    omega : float
    value : float
        The parameter's value.
    z0 : ndarray, shape (n,)
    multipliers : ndarray of complex, shape (n,)
    info : dict
        ``direction`` (the way the curve left the start point: -1 towards smaller p, +1 larger;
        the curve may turn in p on the way), ``reason``; a grazing: ``surfaces`` (the surfaces
        whose crossings change), and ``corner`` True where a pd or fold curve turns a corner there
        (its piece beyond, whose orbit crosses the surface, is another curve); with ``chart(..., switch=True)`` at a codim-2 point: ``switch``
        (what was done there) and ``switched_to`` (the id of the curve started there).
    """

    kind: str
    omega: float
    value: float
    z0: np.ndarray
    multipliers: np.ndarray
    info: dict = field(default_factory=dict)


@dataclass(frozen=True, eq=False)
class Chart:
    """A curve of codim-1 points in the (Ω, p) plane, ordered along the curve: the part that left the
    start point towards smaller p (reversed), the start point, the part that left it towards larger p
    (each part may turn in p on the way).

    Attributes
    ----------
    kind : str
        ``pd``, ``fold`` or ``grazing``.
    param : str
    variant : str
    omega : ndarray, shape (P,)
    value : ndarray, shape (P,)
        The parameter along the curve.
    z0 : ndarray, shape (P, n)
        The orbits' states at t = 0.
    multipliers : ndarray of complex, shape (P, n)
    stable_side : tuple of str, length P
        Where in Ω (at fixed p) the orbit is stable next to the curve: ``below``, ``above``,
        ``both`` or ``none`` (see :func:`chart`).
    start : int
        Row of the start point.
    special_points : list of CodimTwoPoint
        The ends of the curve (codim-2 points, span ends, curve ends), towards smaller p first.
    attrs : dict
        ``n_periods``, ``surface`` (grazing), ``omega0``, ``p0``, ``n_flows``, ``notes``; a curve
        switched to at a codim-2 point: ``curve`` (its id, e.g. ``full.1``) and ``link`` (the
        parent's id, the codim-2 point's kind, Ω and parameter value).
    switched : list of Chart
        The curves started at the codim-2 points of this one (``chart(..., switch=True)``), in the
        order of :attr:`special_points`; empty otherwise.
    """

    kind: str
    param: str
    variant: str
    omega: np.ndarray
    value: np.ndarray
    z0: np.ndarray
    multipliers: np.ndarray
    stable_side: tuple[str, ...]
    start: int
    special_points: list[CodimTwoPoint]
    attrs: dict = field(default_factory=dict)
    switched: list = field(default_factory=list)

    def __len__(self) -> int:
        return int(self.omega.size)

    @property
    def curve_id(self) -> str:
        """The curve's id in the CSV: the variant, or ``<variant>.<i>`` for the i-th switched curve."""
        return str(self.attrs.get("curve", self.variant))

    def curves(self) -> list[Chart]:
        """This curve and the curves switched to from it (in CSV order)."""
        return [self, *self.switched]

    def rows(self, curve: str | None = None) -> list[dict]:
        """One dict per curve point: ``curve``, ``kind``, the parameter, ``omega``, ``stable_side``."""
        name = self.curve_id if curve is None else curve
        return [
            {"curve": name, "kind": self.kind, self.param: float(p), "omega": float(w), "stable_side": s}
            for p, w, s in zip(self.value, self.omega, self.stable_side)
        ]


# ------------------------------------------------------------------------------------------------
# the models along the parameter
# ------------------------------------------------------------------------------------------------
class _Family:
    """The model at each value p of the parameter (cached), its continuation problem (period maps
    per Ω, ∂F/∂Ω) and ∂F/∂p by the forward sensitivity."""

    def __init__(self, make, eps, values, param, variant, complex_step, copts):
        self.make, self.eps, self.values, self.param = make, eps, dict(values), param
        self.variant, self.complex_step, self.copts = variant, complex_step, copts
        # a model with jump surfaces (the discontinuous ROM, a Filippov system) has no forward
        # sensitivity: ∂F/∂p is a difference of its exact period maps (:meth:`F_p`)
        self.difference = False
        # caches: the model at p, the period map at (Ω, p), the continuation problem at p
        # (∂F/∂Ω: closed form for the full model)
        self.model = lru_cache(maxsize=8)(self._model)
        self.pmap = lru_cache(maxsize=32)(self._pmap)
        self.prob = lru_cache(maxsize=2)(self._prob)
        self.n_flows = 0

    def _model(self, p: float):
        if self.param in EPS_NAMES:
            return self.make(p, self.values)
        return self.make(self.eps, {**self.values, self.param: p})

    def _pmap(self, omega: float, p: float, key=None) -> PeriodMap:
        rt = self.model(p).runtime(omega)
        if key == "graze":  # the switching functions as extra outputs
            rt = augmented_model(rt, [])
        return PeriodMap(rt, self.copts.method)

    def _prob(self, p: float) -> _Problem:
        return _Problem(self.model(p), self.copts)

    def run(self, z, omega, p, k, record=False, key=None):
        """The k-period map's run at (z, Ω, p) with its Jacobian (crossings logged)."""
        self.n_flows += 1
        pm = self.pmap(omega, p) if key is None else self.pmap(omega, p, key)
        return pm.run(z, k, jacobian=True, record=k if record else 0, extrema=record)

    def F_p(self, z, omega, p, k) -> np.ndarray:
        """∂F/∂p at (z, Ω, p), shape (n,): s(kT) from s(0) = 0 on the forward sensitivity system; for
        a model with jump surfaces the fourth-order central difference of the exact k-period maps at
        p ± h, p ± 2h (h = 10⁻³ max(1, |p|): truncation ~h⁴, round-off ~10⁻¹³)."""
        if self.difference:
            h = 1e-3 * max(1.0, abs(p))
            end = {d: self.pmap(omega, p + d * h).run(z, k).z_end for d in (-2, -1, 1, 2)}
            self.n_flows += 4
            return (8.0 * (end[1] - end[-1]) - (end[2] - end[-2])) / (12.0 * h)
        rt = self.pmap(omega, p).rt
        vals = self.values if self.param in EPS_NAMES else {**self.values, self.param: p}
        eps = p if self.param in EPS_NAMES else self.eps
        pb = _SensProblem(self.make, self.model(p), rt, eps, vals, (self.param,), {self.param: p}, k, self.complex_step)
        derivs = [array_derivative(pb, self.param, rt, 1e-3)]
        aug = augmented_model(rt, derivs)
        n = rt.n_states
        w0 = np.zeros(2 * n)
        w0[:n] = z
        strategy = replace(self.copts.method, cond_max=min(self.copts.method.cond_max, AUGMENTED_COND_MAX))
        self.n_flows += 1
        run = run_exact(aug, 0.0, k * rt.period, w0, strategy, 1000 * k, False, False, "chart")
        return run.z_end[n:].copy()


# ------------------------------------------------------------------------------------------------
# the augmented system and its curve
# ------------------------------------------------------------------------------------------------
@dataclass
class _Pt:
    u: np.ndarray  # (z, Ω, p), shape (n + 2,)
    Phi: np.ndarray
    g: float
    crossings: tuple
    J: np.ndarray | None = None  # (n + 1, n + 2) at this point
    tangent: np.ndarray | None = None  # (n + 2,), unit in the (Ω, p) plane
    side: str = ""
    window: tuple | None = None  # grazing of a local extremum: the window at this point


class _Curve:
    def __init__(self, fam: _Family, kind: str, k: int, opt: ChartOptions, surface: int, which: int, elements):
        self.fam, self.kind, self.k, self.opt = fam, kind, k, opt
        self.surface, self.which = surface, which  # grazing: the surface and its max (+1) / min (−1)
        self.elements = elements  # mask of the system elements' surfaces (the grazing signature)
        self.b: np.ndarray | None = None  # the bordering vectors of Φ ± I
        self.c: np.ndarray | None = None
        self._out_index = -1  # grazing: the output of the grazed switching function
        self.grazed: tuple = ()  # grazing: the surfaces grazed at the start (a symmetric orbit grazes several)
        # grazing at a local extremum of the switching function (not its max or min over the orbit):
        # the window (phases in [0, 1] of the k periods) in which the extremum lies, else None
        self.window: tuple[float, float] | None = None

    # -- the test function -------------------------------------------------------------------
    def border(self, Phi: np.ndarray) -> None:
        """Border Φ + I (pd) or Φ − I (fold) with its singular vectors of the smallest singular value."""
        if self.kind == "grazing":
            return
        U, _, Vt = np.linalg.svd(Phi + self.sigma * np.eye(Phi.shape[0]))
        b, c = U[:, -1].copy(), Vt[-1].copy()
        # the signs of the previous bordering (so that g keeps its sign and the chord its g row)
        if self.b is not None and float(b @ self.b) < 0:
            b = -b
        if self.c is not None and float(c @ self.c) < 0:
            c = -c
        self.b, self.c = b, c

    @property
    def sigma(self) -> float:
        return 1.0 if self.kind == "pd" else -1.0

    def bordered(self, Phi: np.ndarray) -> np.ndarray:
        """[[Φ + σI, b], [cᵀ, 0]], shape (n + 1, n + 1): the bordered matrix of the test function
        g (the last entry of its solve with the last unit vector; g = 0 ⇔ Φ + σI singular)."""
        n = Phi.shape[0]
        B = np.zeros((n + 1, n + 1))
        B[:n, :n] = Phi + self.sigma * np.eye(n)
        B[:n, n] = self.b
        B[n, :n] = self.c
        return B

    def g_of(self, res) -> float:
        """The test function of a run: the bordered-system value of Φ ± I, or the extremum of the
        grazed switching function over the orbit."""
        if self.kind == "grazing":
            j = self._out_index
            return float(res.maxima[j] if self.which > 0 else res.minima[j])
        n = res.Phi.shape[0]
        rhs = np.zeros(n + 1)
        rhs[n] = 1.0
        return float(solve_small(self.bordered(res.Phi), rhs)[n])

    def evaluate(self, u: np.ndarray):
        """(F(z) − z, g, Φ, the run) at u = (z, Ω, p)."""
        n = u.size - 2
        z, om, p = u[:n], float(u[n]), float(u[n + 1])
        if self.kind == "grazing":
            res = self._graze_run(z, om, p)
        else:
            res = self.fam.run(z, om, p, self.k)
        return res.z_end - z, self.g_of(res), res.Phi, res

    def _graze_run(self, z, om, p):
        """A run on the runtime form with the switching functions as extra outputs (their exact
        extrema over the orbit, or over :attr:`window` for a local extremum)."""
        res = self.fam.run(z, om, p, self.k, record=True, key="graze")
        if self._out_index < 0:
            self._out_index = len(res.maxima) - self.fam.pmap(om, p).rt.n_surfaces + self.surface
        if self.window is not None:
            res = replace(res, **self._window_extrema(z, om, p))
        return res

    def _h(self, rt, z, t) -> float:
        """The grazed surface's switching function s_j = S_z[j]·z + S_phi[j]·φ(t)."""
        j = self.surface
        return float(rt.S_z[j] @ z[: rt.S_z.shape[1]] + rt.S_phi[j] @ rt.phi(t))

    def _window_extrema(self, z, om, p) -> dict:
        """The exact extrema of the outputs over the window (one run from t = 0 to its end); raises
        ConvergenceError if the switching function's extremum is at the window's edge (it left the
        window: the corrector then takes a shorter step)."""
        pm = self.fam.pmap(om, p, "graze")
        assert self.window is not None
        T = self.k * pm.rt.period
        ta, tb = self.window[0] * T, self.window[1] * T
        self.fam.n_flows += 1
        z = np.asarray(z, dtype=float)
        w = run_exact(pm.rt, 0.0, tb, z, self.fam.copts.method, 1000 * self.k + 1000, False, False, "chart",
                      marks=np.array([ta, tb]), extrema_from=ta)  # fmt: skip
        if w.status == 1 or w.maxima is None or w.mark_z is None:
            raise ConvergenceError(f"chart: the run to the grazing's window failed ({w.message})")
        j = self._out_index
        v = float(w.maxima[j] if self.which > 0 else w.minima[j])
        ends = [self._h(pm.rt, w.mark_z[i], t) for i, t in enumerate((ta, tb))]
        tol = 1e-12 * max(1.0, abs(v))
        if (self.which > 0 and v <= max(ends) + tol) or (self.which < 0 and v >= min(ends) - tol):
            raise ConvergenceError("chart: the switching function's local extremum left its window")
        return {"maxima": w.maxima, "minima": w.minima}

    #: samples per period that locate a local extremum of the switching function, and the window's
    #: half-width in samples
    _SAMPLES, _HALF = 1000, 2

    def recenter(self, u: np.ndarray, first: bool = False) -> None:
        """Grazing at a local extremum: centre :attr:`window` on the extremum of s_j at u (sampled at
        ``_SAMPLES`` per period): the one of the followed kind (max or min) nearest the window's
        centre, or (``first``) the local extremum of either kind nearest zero (which fixes the kind)."""
        n = u.size - 2
        z, om, p = u[:n], float(u[n]), float(u[n + 1])
        rt = self.fam.pmap(om, p, "graze").rt
        N = self._SAMPLES * self.k
        T = self.k * rt.period
        t = np.linspace(0.0, T, N + 1)
        self.fam.n_flows += 1
        w = run_exact(rt, 0.0, T, np.asarray(z, dtype=float), self.fam.copts.method, 1000 * self.k, False, False,
                      "chart", marks=t)  # fmt: skip
        if w.mark_z is None:
            raise ConvergenceError("chart: the sampled run failed")
        h = np.array([self._h(rt, w.mark_z[i], t[i]) for i in range(N)])  # (periodic: the last = the first)
        left, right = h - np.roll(h, 1), np.roll(h, -1) - h
        kinds = np.where((left > 0) & (right <= 0), 1, np.where((left < 0) & (right >= 0), -1, 0))
        if first:
            idx = np.flatnonzero(kinds)
            if idx.size == 0:
                raise ConvergenceError("chart: the switching function has no local extremum")
            i = int(idx[np.argmin(np.abs(h[idx]))])
            self.which = int(kinds[i])
        else:
            assert self.window is not None
            idx = np.flatnonzero(kinds == self.which)
            if idx.size == 0:
                raise ConvergenceError("chart: the switching function's local extremum is gone")
            c = 0.5 * (self.window[0] + self.window[1]) * N
            dist = np.abs((idx - c + N / 2) % N - N / 2)
            if dist.min() > 2 * self._HALF:  # (it merged with its neighbour: another one is not it)
                raise ConvergenceError("chart: the switching function's local extremum is gone")
            i = int(idx[np.argmin(dist)])
        a, b = (i - self._HALF) / N, (i + self._HALF) / N
        if a < 0:  # (past the period's end instead: the orbit is periodic)
            a, b = a + 1.0, b + 1.0
        self.window = (a, b)

    def jacobian(self, u: np.ndarray, g0: float, ev=None) -> np.ndarray:
        """The (n + 1, n + 2) Jacobian of (F − z, g) at u: [[Φ − I, ∂F/∂Ω, ∂F/∂p], [∂g/∂z, ∂g/∂Ω, ∂g/∂p]];
        ∂F/∂Ω closed form (full model) or a forward difference (ROMs), ∂F/∂p by the forward
        sensitivity, the g row by forward differences of g.  ``ev``: :meth:`evaluate` at u (its run
        on the base runtime form, all crossings logged, gives ∂F/∂Ω; a grazing's run is on the
        form with extra outputs, so the base form is run again)."""
        n = u.size - 2
        z, om, p = u[:n], float(u[n]), float(u[n + 1])
        prob = self.fam.prob(p)
        prob._maps[om] = self.fam.pmap(om, p)  # (the family's period map)
        if ev is None or self.kind == "grazing":
            F0, res = prob.run(z, om, self.k)
            self.fam.n_flows += 1
        else:
            F0, res = ev[0], ev[3]
        assert res.Phi is not None  # (run with the Jacobian)
        J = np.zeros((n + 1, n + 2))
        J[:n, :n] = res.Phi - np.eye(n)
        J[:n, n] = prob.F_omega(z, om, self.k, F0, res)
        J[:n, n + 1] = self.fam.F_p(z, om, p, self.k)
        h = self.opt.fd_rel_step
        for i in range(n + 2):
            d = h * max(1.0, abs(u[i])) if i < n else h * max(1.0, abs(u[i])) * 10
            v = u.copy()
            v[i] += d
            J[n, i] = (self.evaluate(v)[1] - g0) / d
        return J

    def element_mask(self, m: int) -> np.ndarray:
        """Mask of the system elements' surfaces among a form's m surfaces, shape (m,) (all of them
        when the model does not say)."""
        mask = self.elements
        return mask if mask is not None and mask.shape == (m,) else np.ones(m, dtype=bool)

    def signature(self, res) -> tuple:
        counts = res.crossings.sum(axis=1).astype(int)
        mask = self.element_mask(counts.size)
        return tuple(int(c) if e and j not in self.grazed else 0 for j, (c, e) in enumerate(zip(counts, mask)))

    def point(self, u, with_jacobian=True, ev=None) -> _Pt:
        """The curve's point at u (``ev``: :meth:`evaluate` there, if done)."""
        ev = self.evaluate(u) if ev is None else ev
        F, g, Phi, res = ev
        pt = _Pt(u.copy(), Phi, g, self.signature(res))
        if with_jacobian:
            pt.J = self.jacobian(u, g, ev)
        return pt

    def tests(self, pt: _Pt) -> dict:
        n = pt.Phi.shape[0]
        out: dict = {"grazing": pt.crossings}
        if self.kind != "pd":
            out["pd"] = float(np.linalg.det(pt.Phi + np.eye(n)))
        if self.kind != "fold":
            out["fold"] = float(np.linalg.det(pt.Phi - np.eye(n)))
        return out

    # -- tangent, corrector --------------------------------------------------------------------
    def tangent(self, pt: _Pt, t_prev: np.ndarray) -> np.ndarray:
        J = pt.J
        assert J is not None
        m = J.shape[1]
        A = np.vstack([J, t_prev[None, :]])
        rhs = np.zeros(m)
        rhs[-1] = 1.0
        try:
            t = solve_small(A, rhs)
        except np.linalg.LinAlgError:
            t = np.linalg.lstsq(A, rhs, rcond=None)[0]
        return t / math.hypot(t[-2], t[-1])

    def correct(self, u0: np.ndarray, J0: np.ndarray, a: np.ndarray, c: float, far: float):
        """Newton on (F − z, g, a·u − c) = 0 from u0, the Jacobian's Φ block exact at every iterate and
        its other entries those of J0 (a chord method: the converged point solves the exact equations).
        When an iteration reduces the residual by less than half, those entries are recomputed at the
        iterate once (the ∂F/∂Ω column varies fast along some curves, e.g. a grazing far above the
        resonance, where the chord method stalls).  Returns (u, iterations, :meth:`evaluate` at u) or
        None."""
        opt = self.opt
        n = u0.size - 2
        u = u0.copy()
        prev, refreshed = math.inf, False
        for it in range(1, opt.max_newton + 1):
            if u[n] <= 0:
                return None
            try:
                ev = self.evaluate(u)
            except _NO_RUN:
                return None  # (no orbit there, or no model: an iterate's parameter where it is not valid)
            F, g, Phi, _ = ev
            N = float(a @ u - c)
            fn = float(np.abs(F).max())
            if not (math.isfinite(fn) and math.isfinite(g)):
                return None
            if fn <= opt.tol * max(1.0, float(np.abs(u[:n]).max())) and abs(g) <= opt.tol and abs(N) <= 1e-12:
                if math.hypot(u[n] - u0[n], u[n + 1] - u0[n + 1]) > far:
                    return None
                return u, it - 1, ev
            r = max(fn, abs(g))
            if it > 2 and r > 0.5 * prev and not refreshed:
                refreshed = True
                try:
                    J0 = self.jacobian(u, g, ev)
                except (ParameterError, ConvergenceError):
                    return None
            prev = r
            A = np.vstack([J0, a[None, :]])
            A[:n, :n] = Phi - np.eye(n)
            rhs = -np.concatenate([F, [g, N]])
            try:
                du = solve_small(A, rhs)
            except np.linalg.LinAlgError:
                return None
            u = u + du
        return None

    # -- stability beside the curve ----------------------------------------------------------
    def stable_side(self, pt: _Pt) -> str:
        """Which side of the curve in Ω (at fixed p) the orbit is stable on (see :func:`chart`)."""
        J = pt.J
        assert J is not None
        n = pt.Phi.shape[0]
        u = pt.u
        mu = floquet_multipliers(pt.Phi)
        if self.kind == "grazing":
            return "both" if np.abs(mu).max() < 1.0 else "none"
        delta = 1e-4 * max(1.0, abs(u[n]))
        if self.kind == "fold":
            # the two orbits exist where w·F_Ω δ and w·F_zz[v, v] have opposite signs (v, w: the
            # right and left null vectors of Φ − I); one is stable there when the other multipliers are
            U, _, Vt = np.linalg.svd(pt.Phi - np.eye(n))
            v, w = Vt[-1], U[:, -1]
            h = 1e-4 * max(1.0, float(np.abs(u[:n]).max()))
            Fs = []
            for s in (1.0, -1.0):
                uu = u.copy()
                uu[:n] += s * h * v
                Fs.append(self.fam.run(uu[:n], uu[n], uu[n + 1], self.k).z_end - uu[:n])
            F0 = self.fam.run(u[:n], u[n], u[n + 1], self.k).z_end - u[:n]
            curv = float(w @ (Fs[0] + Fs[1] - 2 * F0)) / (h * h)
            side = "above" if float(w @ J[:n, n]) * curv < 0 else "below"
            rest = np.sort(np.abs(mu - 1.0))
            others = mu[np.argsort(np.abs(mu - 1.0))[1:]]
            return side if rest.size and np.all(np.abs(others) < 1.0) else "none"
        out = []
        for s in (-1.0, 1.0):
            dz = -np.linalg.solve(J[:n, :n], J[:n, n] * s * delta)
            res = self.fam.run(u[:n] + dz, u[n] + s * delta, u[n + 1], self.k)
            out.append(bool(np.abs(floquet_multipliers(res.Phi)).max() < 1.0))
        return {(True, True): "both", (False, False): "none", (True, False): "below", (False, True): "above"}[
            (out[0], out[1])
        ]

    # -- one direction ---------------------------------------------------------------------------
    def _span_end(self, last: _Pt, u: np.ndarray, edge: float, tau: np.ndarray, ds: float) -> _Pt | None:
        """The curve's point at p = ``edge`` (the span's end), corrected at fixed p from the point of
        the chord from ``last`` to ``u`` there; None if the corrector fails."""
        n = u.size - 2
        f = (edge - last.u[n + 1]) / (u[n + 1] - last.u[n + 1])
        e = np.zeros(n + 2)
        e[-1] = 1.0
        assert last.J is not None
        got = self.correct(last.u + f * (u - last.u), last.J, e, edge, far=ds + 1e-9)
        if got is None:
            return None
        try:
            end = self.point(got[0], ev=got[2])
        except ConvergenceError:  # (see :meth:`run_direction`)
            return None
        end.tangent = self.tangent(end, tau)
        end.side = self.stable_side(end)
        return end

    def run_direction(self, start: _Pt, direction: int, span: tuple[float, float], skip_first=()):
        """Continue from ``start`` towards p increasing (+1) or decreasing (−1); returns (points, end).

        ``skip_first``: the tests not compared on the first step (a curve switched to at a codim-2
        point starts where that test is zero, so its sign there is noise)."""
        opt = self.opt
        n = start.u.size - 2
        t0 = np.zeros(n + 2)
        t0[-1] = float(direction)
        assert start.J is not None
        tau = self.tangent(start, t0)
        if tau[-1] * direction < 0:
            tau = -tau
        start.tangent = tau
        self.border(start.Phi)
        if start.window is not None:  # (the other direction moved it)
            self.window = start.window
        last = start
        ahead_checked: _Pt | None = None
        pts: list[_Pt] = []
        ds = opt.ds
        lo, hi = span
        for _ in range(opt.max_points):
            assert last.tangent is not None and last.J is not None
            tau = last.tangent
            a = np.zeros(n + 2)
            a[n:] = tau[n:]
            up = last.u + ds * tau
            # a step whose prediction leaves the span is solved at the span's end instead: the model
            # is not asked for outside the span (where it may not exist, e.g. at a damping ≤ 0)
            p_pred = float(up[n + 1])
            if p_pred > hi or p_pred < lo:
                end = self._span_end(last, up, hi if p_pred > hi else lo, tau, ds)
                if end is not None:
                    pts.append(end)
                    return pts, self._end("span-end", end, direction, "reached the end of the span")
                ds *= 0.5
                if ds < opt.ds_min:
                    return pts, self._end("curve-end", last, direction, "the corrector fails at the span's end")
                continue
            got = self.correct(up, last.J, a, float(a @ last.u) + ds, far=0.5 * ds + 1e-9)
            if got is None and self.kind != "grazing" and last is not ahead_checked:
                # the corrector may fail because the curve turns a corner where the orbit grazes a
                # surface (see :meth:`_grazing_ahead`): then that point is the codim-2 point
                ahead_checked = last
                found = self._grazing_ahead(last, tau, ds)
                if found is not None:
                    corner, end_point = found
                    corner.side = self.stable_side(corner)
                    pts.append(corner)
                    return pts, end_point
            if got is None:
                ds *= 0.5
                if ds < opt.ds_min:
                    return pts, self._end("curve-end", last, direction, "the corrector fails (ds < ds_min)")
                continue
            u, it, ev = got
            # border Φ ± I at the new point (g's zeros do not depend on the bordering); a local
            # extremum's window centred on it
            self.border(ev[2])
            if self.window is not None:
                try:
                    self.recenter(u)
                except ConvergenceError:
                    return pts, self._end("curve-end", last, direction, "the grazed local extremum is gone")
            try:
                new = self.point(u, ev=(ev[0], self.g_of(ev[3]), ev[2], ev[3]))
            except ConvergenceError:
                # a difference of g whose local extremum reaches the window's edge: the extremum moves
                # fast, as where it is about to merge with its neighbour; a shorter step
                ds *= 0.5
                if ds < opt.ds_min:
                    return pts, self._end("curve-end", last, direction, "the grazed local extremum leaves its window")
                continue
            new.tangent = self.tangent(new, tau)
            if float(new.tangent[n:] @ tau[n:]) < math.cos(opt.max_angle) and ds > 2 * opt.ds_min:
                ds *= 0.5
                continue
            # beyond the span: land exactly on its end
            p_new = float(u[n + 1])
            if p_new > hi or p_new < lo:
                end = self._span_end(last, u, hi if p_new > hi else lo, tau, ds)
                if end is None:
                    return pts, self._end("curve-end", last, direction, "the corrector fails at the span's end")
                pts.append(end)
                return pts, self._end("span-end", end, direction, "reached the end of the span")
            # codim-2 points: another test function changes sign
            ta, tb = self.tests(last), self.tests(new)
            skip = skip_first if last is start else ()
            met = [kd for kd in ta if kd not in skip and self._changed(kd, ta[kd], tb[kd])]
            if met:
                sp, pt = self.locate(last, new, met[0], ta, ds)
                pt.side = self.stable_side(pt)
                pts.append(pt)
                return pts, sp
            new.side = self.stable_side(new)
            pts.append(new)
            last = new
            if self.kind != "grazing" and ds < _CRAWL * opt.ds_max:
                # short steps on the crossing side of a corner, where the penetration vanishes
                # quadratically and the corrector neither fails nor gets on: the corner from the
                # side where the orbit keeps off the surface (:meth:`_refine_corner`)
                near = self._crossing_near_zero(new)
                turn = None if near is None else self._refine_corner(new, self.kind, *near)
                if near is not None and turn is not None:
                    turn.side = self.stable_side(turn)
                    pts.append(turn)
                    return pts, self._corner_end(turn, near[0], direction)
            if it <= 3:
                ds = min(1.5 * ds, opt.ds_max)
            elif it >= 7:
                ds = max(0.6 * ds, opt.ds_min)
        return pts, self._end("max-points", last, direction, "max_points reached")

    def _surface_extrema(self, u: np.ndarray) -> tuple[np.ndarray, np.ndarray, tuple] | None:
        """The max and min over the k periods from u's state of every surface's switching function,
        shapes (m,), and the crossing signature of the run; None if the run fails there."""
        n = u.size - 2
        om, p = float(u[n]), float(u[n + 1])
        try:
            res = self.fam.run(u[:n], om, p, self.k, record=True, key="graze")
        except _NO_RUN:
            return None
        m = self.fam.pmap(om, p).rt.n_surfaces
        hi, lo = np.asarray(res.maxima, dtype=float), np.asarray(res.minima, dtype=float)
        return hi[hi.size - m :], lo[lo.size - m :], self.signature(res)

    def _grazing_ahead(self, last: _Pt, tau: np.ndarray, ds: float) -> tuple[_Pt, CodimTwoPoint] | None:
        """The point of a pd or fold curve between ``last`` and the failed step ``ds`` ahead where the
        orbit grazes a system element's surface, or None if no element's extremum reaches zero there.

        In a continuous piecewise-linear system the period map is C¹ at a grazing, but its Jacobian
        Φ gains a term of order √d in the depth d of the penetration (the time spent beyond the
        surface), so the pd or fold test function of Φ ± I has an infinite slope there: the curve
        turns a corner (beyond it, it follows the grazing curve closely) and the pseudo-arclength
        corrector fails.  The extremum e of the grazed switching function is smooth along the curve
        up to the corner; it is driven to zero by a safeguarded secant in the step length s on the
        corrector's side (a failed or crossed step bounds s from above).  Returns the located point
        and its :class:`CodimTwoPoint`."""
        opt = self.opt
        n = last.u.size - 2
        here, ahead = self._surface_extrema(last.u), self._surface_extrema(last.u + ds * tau)
        if here is None or ahead is None:
            return None
        (hi0, lo0, sig0), (hi1, lo1, _) = here, ahead
        mask = self.element_mask(hi0.size)
        # candidates: an element's max or min over the orbit that changes sign over the failed step,
        # or that is already near zero and falls (a curve on the crossing side approaches its corner
        # tangentially to the grazing curve: the penetration falls quadratically)
        cands = []
        for i in np.flatnonzero(mask).tolist():
            near = _NEAR_GRAZING * max(1.0, float(hi0[i] - lo0[i]))
            for which, e0, e1 in ((1, hi0[i], hi1[i]), (-1, lo0[i], lo1[i])):
                if e0 != 0.0 and ((e0 > 0) != (e1 > 0) or (abs(e0) <= near and abs(e1) < abs(e0))):
                    cands.append((abs(e0) / max(abs(e0 - e1), 1e-300), i, which, float(e0), float(e1)))
        if not cands:
            return None
        _, j, which, e_lo, e_hi = min(cands)  # the nearest zero (in the step's fraction)
        scale = max(1.0, float(hi0[j] - lo0[j]))
        av = np.zeros(n + 2)
        av[n:] = tau[n:]
        assert last.J is not None
        s_lo, s_hi, best, side = 0.0, ds, None, 0
        for _ in range(60):
            if s_hi - s_lo <= opt.bisection_tol or abs(e_lo) <= 1e-12 * scale:
                break
            s = s_lo - e_lo * (s_hi - s_lo) / (e_hi - e_lo)  # regula falsi (Illinois)
            if not s_lo < s < s_hi:
                s = 0.5 * (s_lo + s_hi)
            got = self.correct(last.u + s * tau, last.J, av, float(av @ last.u) + s, far=s + 1e-9)
            e = None
            at = None if got is None else self._surface_extrema(got[0])
            if at is not None and at[2] == sig0:  # (on the corrector's side: the same crossings)
                e = float(at[0][j] if which > 0 else at[1][j])
            if e is not None and (e > 0) == (e_lo > 0):
                s_lo, e_lo, best = s, e, got
                if side == -1:
                    e_hi *= 0.5
                side = -1
            else:
                # beyond the corner: the corrector fails or the orbit crosses; e there from the guess
                guess = self._surface_extrema(last.u + s * tau)
                s_hi, e_hi = s, -e_lo if guess is None else float(guess[0][j] if which > 0 else guess[1][j])
                if (e_hi > 0) == (e_lo > 0):  # (the guess is not past zero: halve towards the bracket)
                    e_hi = -e_lo
                if side == 1:
                    e_lo *= 0.5
                side = 1
        if best is None and abs(e_lo) <= 1e-9 * scale:
            pt = last  # (the curve starts at the corner, e.g. switched to there)
        elif best is None or abs(e_lo) > 1e-6 * scale:
            return None
        else:
            pt = self.point(best[0], ev=best[2])
            pt.tangent = self.tangent(pt, tau)
        if sig0[j] > 0:
            # the curve's orbit crosses the surface: on this side the corrector fails some way
            # before the corner (the penetration, and with it the √d term, vanishes there), so
            # the point is found again from the side where the orbit keeps off the surface
            refined = self._refine_corner(pt, self.kind, j, which)
            if refined is None:
                return None
            pt = refined
        return pt, self._corner_end(pt, j, 1 if tau[-1] > 0 else -1)

    def _corner_end(self, pt: _Pt, j: int, direction: int) -> CodimTwoPoint:
        """The grazing-pd or grazing-fold point ``pt`` where this pd or fold curve turns a corner at
        surface ``j`` (``info["corner"]`` True)."""
        n = pt.u.size - 2
        kind = _MEETS[(self.kind, "grazing")]
        name = self.fam.pmap(float(pt.u[n]), float(pt.u[n + 1])).rt.surface_names[j]
        reason = f"{kind}: the orbit grazes {name} (the curve turns a corner there)"
        return self._end(kind, pt, direction, reason, surfaces=[j], corner=True)

    def _crossing_near_zero(self, pt: _Pt) -> tuple[int, int] | None:
        """(j, which) of a system element's surface that the orbit at ``pt`` crosses with its max
        (``which`` +1) or min (−1) over the orbit beyond the surface near zero (a penetration of at
        most :data:`_NEAR_GRAZING` of the surface function's range), the smallest; else None."""
        ext = self._surface_extrema(pt.u)
        if ext is None:
            return None
        hi, lo, sig = ext
        mask = self.element_mask(hi.size)
        best = None
        for j in np.flatnonzero(mask).tolist():
            if sig[j] == 0:
                continue
            near = _NEAR_GRAZING * max(1.0, float(hi[j] - lo[j]))
            for which, e in ((1, float(hi[j])), (-1, -float(lo[j]))):
                if 0.0 < e <= near and (best is None or e < best[0]):
                    best = (e, j, which)
        return None if best is None else (best[1], best[2])

    def _refine_corner(self, b: _Pt, kind: str, j: int, which: int) -> _Pt | None:
        """The grazing-pd or grazing-fold point near ``b`` where surface ``j``'s max (``which`` +1)
        or min (−1) over the orbit reaches zero, located on the ``kind`` curve (pd or fold) from
        its side where the orbit keeps off the surface.

        Near the corner the point found on the other side is inexact: on a grazing curve the orbit
        touches the surface to the corrector's tolerance and Φ carries a term of order √d in any
        residual penetration d (see :meth:`_grazing_ahead`), so the sign change of det(Φ ± I) along
        it places the point only to about √tol; a pd or fold curve on the crossing side is lost
        by its corrector some way before the corner.  Here the ``kind`` curve is started at the
        parameter 10⁻⁴, 10⁻³, 10⁻² (relative) to either side of ``b``; where its orbit keeps off the
        surface, it is continued towards ``b`` until its corner."""
        n = b.u.size - 2
        other = _Curve(self.fam, kind, self.k, self.opt, -1, 1, self.elements)
        for rel in (1e-4, 1e-3, 1e-2):
            dp = rel * max(1.0, abs(float(b.u[n + 1])))
            for sign in (1.0, -1.0):
                u0 = b.u.copy()
                u0[n + 1] += sign * dp
                try:
                    start = _start_on(other, u0, 10 * dp)
                except _NO_RUN:
                    continue
                ext = None if start is None else other._surface_extrema(start.u)
                if start is None or ext is None:
                    continue
                e = float(ext[0][j] if which > 0 else ext[1][j])
                if (e > 0) == (which > 0):  # (its orbit crosses the surface: the corner's other side)
                    continue
                t0 = np.zeros(n + 2)
                t0[-1] = -sign
                tau = other.tangent(start, t0)
                if tau[-1] * sign > 0:
                    tau = -tau
                start.tangent = tau
                other.border(start.Phi)
                found = other._grazing_ahead(start, tau, 2 * dp / max(abs(float(tau[-1])), 1e-3))
                if found is not None and found[1].info["surfaces"] == [j]:
                    found[0].tangent = b.tangent
                    return found[0]
        return None

    @staticmethod
    def _changed(kind, x, y) -> bool:
        if kind == "grazing":
            return x != y
        return math.isfinite(x) and math.isfinite(y) and x != 0 and y != 0 and (x > 0) != (y > 0)

    def _end(self, kind, pt: _Pt, direction, reason, **info) -> CodimTwoPoint:
        n = pt.u.size - 2
        return CodimTwoPoint(
            kind,
            float(pt.u[n]),
            float(pt.u[n + 1]),
            pt.u[:n].copy(),
            floquet_multipliers(pt.Phi),
            {"direction": direction, "reason": reason, **info},
        )

    def locate(self, a: _Pt, b: _Pt, test: str, ta: dict, ds_b: float):
        """The codim-2 point between two points of the curve where test ``test`` changes: Illinois
        (continuous tests) or bisection (the grazing signature) in the step length from ``a``."""
        opt = self.opt
        n = a.u.size - 2
        tau = a.tangent
        assert tau is not None and a.J is not None
        av = np.zeros(n + 2)
        av[n:] = tau[n:]
        lo, hi = 0.0, ds_b
        f_lo, f_hi = ta[test], self.tests(b)[test]
        best = b
        side = 0
        u_lo, u_hi = a.u, b.u
        for _ in range(60):
            if hi - lo <= opt.bisection_tol:
                break
            mid = 0.5 * (lo + hi)
            if test != "grazing" and f_hi != f_lo:
                mid = hi - f_hi * (hi - lo) / (f_hi - f_lo)
                if not lo < mid < hi:
                    mid = 0.5 * (lo + hi)
            guess = u_lo + (mid - lo) / (hi - lo) * (u_hi - u_lo)
            got = self.correct(guess, a.J, av, float(av @ a.u) + mid, far=ds_b)
            if got is None:
                break
            p = self.point(got[0], with_jacobian=False, ev=got[2])
            v = self.tests(p)[test]
            if not self._changed(test, ta[test], v):
                lo, f_lo, u_lo = mid, v, p.u
                if side == -1 and test != "grazing":
                    f_hi *= 0.5
                side = -1
            else:
                hi, f_hi, u_hi, best = mid, v, p.u, p
                if side == 1 and test != "grazing":
                    f_lo *= 0.5
                side = 1
        if best.J is None:
            best.J = a.J
        best.tangent = tau
        kind = _MEETS[(self.kind, test)]
        if self.kind == "grazing" and test != "grazing" and self.window is None:
            refined = self._refine_corner(best, test, self.surface, self.which)
            if refined is not None:
                best = refined
        info = {}
        if test == "grazing":
            after = self.tests(best)["grazing"]
            info["surfaces"] = [j for j, (x, y) in enumerate(zip(ta["grazing"], after)) if x != y]
        direction = 1 if tau[-1] > 0 else -1
        return self._end(kind, best, direction, f"{kind}: the {test} test changes sign", **info), best


# ------------------------------------------------------------------------------------------------
# the entry point
# ------------------------------------------------------------------------------------------------
def _start_point(model, kind: str, omega0: float, k: int, opt: ChartOptions):
    """The special point of ``kind`` nearest Ω0 of a one-parameter continuation over Ω0 ± window."""
    w = opt.omega_window
    lo = max(omega0 - w, 0.5 * omega0)
    copt = ContinuationOptions(tol=opt.tol, method=opt.method, switch_period_doubling=False)
    res = continuation(model, (lo, omega0 + w), n_periods=k, options=copt, progress=False)
    cands = [sp for sp in res.special_points if sp.kind == kind and sp.n_periods == k]
    if not cands:
        found = ", ".join(f"{sp.kind}@{sp.omega:.6g}" for sp in res.special_points) or "none"
        raise ParameterError(
            f"chart: no {kind} point of the period-{k} branch within Ω = {lo:g}…{omega0 + w:g} "
            f"(the continuation found: {found})"
        )
    return min(cands, key=lambda sp: abs(sp.omega - omega0))


@dataclass
class _Located:
    """A special point located at the parameter's base value (:func:`_located`)."""

    curve: _Curve
    fam: _Family
    start: _Pt
    n: int
    k: int
    kind: str
    param: str
    p0: float
    surface: int
    rt0: PWAModel
    base: Any
    eps: float
    values: dict
    make: Callable[..., Any]


def _located(
    model, point, param, variant, opt: ChartOptions, n_periods, eps, values, system_file, order, who: str, span=None,
    differences: bool = False,
) -> _Located:  # fmt: skip
    """Check the arguments of :func:`chart` (without the span's own checks) and locate its start
    point on the minimally augmented system at the parameter's base value (``span``: check that it
    holds the base value).  Also used by :func:`pwlreduce.charts.special_point_sensitivity`.

    ``differences``: a model with jump surfaces is taken, with ∂F/∂p by differences
    (:meth:`_Family.F_p`); otherwise it is refused (DiscontinuousSensitivityError)."""
    try:
        kind, omega0 = str(point[0]).lower(), float(point[1])
    except (TypeError, ValueError, IndexError):
        raise ParameterError(f"{who}: 'point' must be (kind, omega), got {point!r}") from None
    if kind not in CHART_KINDS:
        raise ParameterError(f"{who}: the point's kind must be one of {', '.join(CHART_KINDS)}, got {kind!r}")
    if not (omega0 > 0 and math.isfinite(omega0)):
        raise ParameterError(f"{who}: the point's Ω must be positive, got {omega0!r}")
    k = int(n_periods)
    if k < 1:
        raise ParameterError(f"{who}: 'n_periods' must be ≥ 1, got {n_periods!r}")
    eps0, build = _builder(model, system_file, who)
    eps = eps0 if eps is None else float(eps)
    if eps is None:
        raise ParameterError(f"{who}: give 'eps' (the system sets none)")
    values = {str(a): float(b) for a, b in dict(values or {}).items()}
    if variant == "near-field" or (not isinstance(variant, str) and "near-field" in variant):
        raise ParameterError(
            f"{who}: variant 'near-field' is chosen from runs of the ROM and may change with the parameter; "
            "give the rules it chose (e.g. max,min)"
        )

    def make(e, vals):
        return build_model(build(e, vals), variant, order)

    param = str(param)
    if param in EPS_NAMES:
        p0 = eps
    elif param in values:
        p0 = values[param]
    else:
        known = dict(getattr(build(eps, values), "params", {}) or {})
        if param not in known:
            raise ParameterError(
                f"{who}: unknown parameter {param!r}; the parameters are eps, {', '.join(sorted(known))}"
            )
        p0 = float(known[param])
    if span is not None and not span[0] <= p0 <= span[1]:
        raise ParameterError(f"{who}: the span {span[0]:g}…{span[1]:g} must contain the base value {param} = {p0:g}")
    complex_step = complex_step_builder(model, system_file)
    copts = ContinuationOptions(tol=opt.tol, method=opt.method)
    fam = _Family(make, eps, values, param, variant, complex_step, copts)
    base = fam.model(p0)
    fam.difference = bool(np.count_nonzero(base.runtime(omega0).jumps)) or not getattr(base, "continuous", True)
    if fam.difference and not differences:
        raise DiscontinuousSensitivityError(
            f"{who}: the {getattr(base, 'variant', variant)} model has jump surfaces (a Filippov system): its "
            "parameter sensitivities are not implemented (pwlreduce.sensitivity); use the full model or a "
            "continuous ROM (auto, min, max, far-field, critical)"
        )
    sp = _start_point(base, kind, omega0, k, opt)
    surface, which = -1, 1
    rt0 = base.runtime(sp.omega)
    _check_period(rt0, sp, kind, k, opt)
    elements = rt0.element_surfaces
    if kind == "grazing":
        grazed = [j for j in sp.info.get("surface_indices", []) if 0 <= j < rt0.n_surfaces]
        if not grazed:
            raise ParameterError(f"{who}: the grazing at Ω = {sp.omega:.6g} names no surface of the model")
        surface = grazed[0]
    curve = _Curve(fam, kind, k, opt, surface, which, elements)
    curve.grazed = tuple(grazed) if kind == "grazing" else ()
    u0 = np.concatenate([sp.z0, [sp.omega, p0]])
    n = sp.z0.size
    start = _start_on(curve, u0, max(opt.omega_window, 1.0))
    if start is None:
        raise ConvergenceError(f"{who}: the {kind} point near Ω = {sp.omega:.6g} does not converge at {param} = {p0:g}")
    return _Located(curve, fam, start, n, k, kind, param, p0, surface, rt0, base, eps, values, make)


def chart(
    model, point, param: str, span, *, variant="full", options: ChartOptions | None = None, n_periods: int = 1,
    eps: float | None = None, values: Mapping[str, float] | None = None, system_file=None, order=1,
    switch: bool = False,
) -> Chart:  # fmt: skip
    """Continue a period doubling, fold or grazing point of a periodic orbit in a second parameter.

    The start point is the special point of the given kind nearest Ω0 found by a one-parameter
    continuation (:func:`pwlreduce.branches.continuation`) over Ω0 ± ``options.omega_window`` at
    the parameter's base value; from it the curve is continued towards smaller and larger p until
    the span's ends, a curve end or a codim-2 point.

    Minimally augmented system.  Unknowns u = (z, Ω, p), shape (n + 2,); equations

        F(z, Ω, p) − z = 0  (n rows: the exact k-period map),   g(z, Ω, p) = 0,

    and the pseudo-arclength condition in the (Ω, p) plane, τ_Ω (Ω − Ω₁) + τ_p (p − p₁) = ds.
    g: ``pd`` the bordered-system function of Φ + I, [[Φ + I, b], [cᵀ, 0]] (v, g) = (0, 1) with b,
    c the singular vectors of the smallest singular value at the previous point (g = 0 exactly where
    Φ + I is singular, whatever the bordering); ``fold`` the same of Φ − I (a multiplier +1: a
    fold of the Ω-branch); ``grazing`` the extremum (max or min, the one at zero at the start) of
    the grazed surface's switching function over the orbit, the engine's exact output extrema.

    Derivatives.  ∂F/∂z = Φ exact at every iterate; ∂F/∂Ω in closed form for the full model and the
    continuous ROMs of one structure (a forward difference for the others, :mod:`pwlreduce.branches`), ∂F/∂p = s(kT) of the forward
    sensitivity system (:mod:`pwlreduce.sensitivity`: a complex step of the runtime arrays for a
    built-in model or a system file, full model or tabled ROM, Richardson differences otherwise; a model with jump surfaces, the
    discontinuous ROM, has no forward sensitivity: ∂F/∂p is the fourth-order central difference of
    its exact period maps, through the Filippov layer where it slides).  The derivatives of g in z, Ω and p are
    forward differences of g (step ``options.fd_rel_step`` · max(1, |u_i|) in z, ten times that in Ω
    and p): no closed form of the period map's second derivatives.  The corrector is a chord
    method: the Φ block is exact at each iterate, the other columns and the g row those of the
    previous point of the curve (recomputed once at the iterate when an iteration reduces the
    residual by less than half); the residual that decides convergence is exact, so the located
    points are exact to ``options.tol``.

    Codim-2 points are sign changes along the curve of the other tests: det(Φ − I) on a pd curve
    and det(Φ + I) on a fold curve (``fold-flip``), det(Φ ± I) on a grazing curve
    (``grazing-pd``, ``grazing-fold``), and the crossings per period of the system elements'
    surfaces on a pd or fold curve (``grazing-pd``, ``grazing-fold``) and on a grazing curve (of
    the surfaces not grazed at the start: ``double-grazing``); they are located by
    Illinois steps or bisection along the curve, and the curve stops there.  A pd or fold curve
    also stops where it turns a corner at a grazing (the Jacobian's √depth term; ``info["corner"]``,
    :meth:`_Curve._grazing_ahead`), located where the grazed extremum reaches zero on the side
    where the orbit keeps off the surface.

    Switching (``switch=True``).  At each codim-2 point where the curve stops, the other curve
    through it is started and continued both ways (to the span's ends, its curve ends or its own
    codim-2 points, where it is not switched again): at ``fold-flip`` the fold curve of a pd curve
    (the pd curve of a fold curve), at ``grazing-pd`` / ``grazing-fold`` the grazing curve of the
    surface whose crossings change (from a pd or fold curve) or the pd / fold curve (from a grazing
    curve), at ``double-grazing`` the grazing curve of the second surface; at a corner also the
    pd or fold curve's piece beyond it (:func:`_beyond_corner`).  Its start is the
    codim-2 point solved on the new curve's equations at the point's parameter value; the test that
    is zero there (the parent's) is not compared on the first step.  The new curves are
    :attr:`Chart.switched`, with ids ``<variant>.1``, ``<variant>.2``, … and the link in
    ``attrs["link"]`` and the codim-2 point's ``info["switched_to"]``.

    ``stable_side``: pd, at Ω ± 1e-4 max(1, Ω) beside the curve (the orbit moved to first order),
    which side has all multipliers inside the unit circle; fold, the side where the two orbits
    exist if the other multipliers are inside the unit circle (one of the pair is stable there),
    else ``none``; grazing, ``both`` or ``none`` from the multipliers on the curve (the monodromy
    is continuous across a grazing of a continuous system).

    Parameters
    ----------
    model : str or callable or (float, callable)
        A built-in model name, a builder ``build(eps, values) -> system`` or ``(eps, build)``;
        None with ``system_file``.
    point : (str, float)
        (kind, Ω0): kind one of ``pd``, ``fold``, ``grazing``.
    param : str
        The second parameter: a model parameter or ``eps``.
    span : (float, float)
        The range of the parameter; it must contain the base value.
    variant : str or sequence of str
        ``full`` or a ROM (:func:`pwlreduce.reduction.build_model`).
    eps : float, optional
    values : mapping of str to float, optional
        Parameter overrides; the base value of ``param`` is taken from here or the model.
    system_file : path, optional
    order : int or "exact"
    n_periods : int
        k of the branch.
    options : ChartOptions, optional
    switch : bool
        Also start and continue the curves that meet at the codim-2 points found (see above).

    Returns
    -------
    Chart

    Raises
    ------
    ParameterError
        For a bad point, span, parameter or variant (``near-field``), or no point of the kind near Ω0.
    ConvergenceError
        If the start point does not converge.
    """
    opt = options or ChartOptions()
    lo, hi = interval("chart", "span", span, positive=False)
    with single_blas():
        st = _located(
            model, point, param, variant, opt, n_periods, eps, values, system_file, order, "chart", (lo, hi), True
        )
        curve, start, param, p0, surface, rt0, fam = st.curve, st.start, st.param, st.p0, st.surface, st.rt0, st.fam
        down, end_lo = curve.run_direction(start, -1, (lo, hi))
        up, end_hi = curve.run_direction(start, 1, (lo, hi))
        name = variant if isinstance(variant, str) else ",".join(variant)
        out = _as_chart(curve, param, name, down, start, up, [end_lo, end_hi], p0, surface, rt0)
        if switch:
            for sp2 in out.special_points:
                if sp2.kind in _SWITCH_KINDS:
                    s = _switch(fam, curve, sp2, param, name, (lo, hi), rt0, f"{name}.{len(out.switched) + 1}")
                    if s is not None:
                        out.switched.append(s)
                    if s is not None and sp2.info.get("corner"):
                        b = _beyond_corner(
                            fam, curve, sp2, s, param, name, (lo, hi), rt0, f"{name}.{len(out.switched) + 1}"
                        )
                        if b is not None:
                            out.switched.append(b)
        out.attrs["n_flows"] = fam.n_flows
    return out


def _beyond_corner(fam: _Family, parent: _Curve, sp: CodimTwoPoint, graze: Chart, param, name, span, rt, curve_id):
    """The pd or fold curve beyond the corner ``sp`` of ``parent``'s curve: its piece whose orbit
    crosses the grazed surface, which leaves the corner tangent to the grazing curve ``graze``.

    The corrector cannot start on it at the corner (there the √d term of Φ is singular), so it is
    found a little way along the grazing curve: at the grazing curve's first points beyond
    10⁻² max(1, |p|) from the corner on either side, a continuation in Ω (± ``omega_window``/10)
    at that p finds the nearest point of the parent's kind whose orbit crosses the surface, and
    the curve is continued both ways from it (one way ends at the corner).  Returns None (and says
    why in ``sp.info["beyond"]``) if neither side has one."""
    j = sp.info["surfaces"][0]
    gap = 1e-2 * max(1.0, abs(sp.value))
    w = parent.opt.omega_window / 10
    for side in (-1, 1):
        idx = range(graze.start - 1, -1, -1) if side < 0 else range(graze.start + 1, len(graze))
        far_pts = [i for i in idx if abs(graze.value[i] - sp.value) >= gap]
        if not far_pts:
            continue
        i = far_pts[0]
        p, om = float(graze.value[i]), float(graze.omega[i])
        try:
            cand = _start_point(fam.model(p), parent.kind, om, parent.k, replace(parent.opt, omega_window=w))
        except _NO_RUN:
            continue
        curve = _Curve(fam, parent.kind, parent.k, parent.opt, -1, 1, parent.elements)
        u0 = np.concatenate([cand.z0, [cand.omega, p]])
        start = _start_on(curve, u0, 10 * w)
        if start is None or start.crossings[j] == 0:  # (the piece whose orbit keeps off: the parent's)
            continue
        down, end_lo = curve.run_direction(start, -1, span)
        up, end_hi = curve.run_direction(start, 1, span)
        out = _as_chart(curve, param, name, down, start, up, [end_lo, end_hi], p, -1, rt)
        out.attrs.update(curve=curve_id, link={"curve": name, "kind": sp.kind, "omega": sp.omega, "value": sp.value})
        sp.info["beyond"] = f"the {parent.kind} curve beyond the corner: {curve_id}"
        return out
    sp.info["beyond"] = f"no {parent.kind} point on the crossing side found along the grazing curve"
    return None


def _check_period(rt, sp, kind: str, k: int, opt: ChartOptions) -> None:
    """Refuse a start point of a period-k continuation whose orbit has a smaller period d (a divisor
    of k): its curve is the period-d orbit's (a grazing), or the k-branch meets the d-orbit there
    (a ``fold`` of the 2-period map where the period-2 branch closes on the period-1 orbit is the
    latter's period doubling)."""
    if k == 1:
        return
    pm = PeriodMap(rt, opt.method)
    scale = max(1.0, float(np.abs(sp.z0).max()))
    # where the k-branch closes on the d-orbit it is a pitchfork of the k-map: a point located to
    # tol in Ω lies only ~√tol from the d-orbit (4e-5 at tol = 1e-10 on the stiffness model's
    # pd@2.6001, from engine changes at round-off; 9e-8 before them), so the test allows 10 √tol
    near = max(1e-7, 10.0 * float(np.sqrt(opt.tol)))
    for d in (d for d in range(1, k) if k % d == 0):
        if float(np.abs(pm.run(sp.z0, d).z_end - sp.z0).max()) <= near * scale:
            hint = "its period doubling: pd" if kind == "fold" and k == 2 * d else kind
            raise ParameterError(
                f"chart: the {kind} point at Ω = {sp.omega:.6g} of the period-{k} continuation is on an orbit of "
                f"period {d}; chart {hint}@{sp.omega:.6g} with n_periods (--periods) {d}"
            )


#: the codim-2 points at which :func:`chart` (``switch=True``) starts the curve that meets there
_SWITCH_KINDS = ("fold-flip", "grazing-pd", "grazing-fold", "double-grazing")


def _start_on(curve: _Curve, u0: np.ndarray, far: float) -> _Pt | None:
    """The point of ``curve`` at u0's parameter from u0 (the test function bordered at u0), with its
    Jacobian and stable side, or None if the corrector fails."""
    n = u0.size - 2
    if curve.kind == "grazing":
        res = curve._graze_run(u0[:n], float(u0[n]), float(u0[n + 1]))
        j = curve._out_index
        hi, lo = float(res.maxima[j]), float(res.minima[j])
        curve.which = 1 if abs(hi) <= abs(lo) else -1
        if min(abs(hi), abs(lo)) > 1e-6 * max(1.0, hi - lo):
            # not its max or min over the orbit: a local extremum grazes (e.g. a damper's relative
            # velocity in a fast oscillation)
            try:
                curve.recenter(u0, first=True)
            except ConvergenceError:
                return None
    _, _, Phi0, _ = curve.evaluate(u0)
    curve.border(Phi0)
    first = curve.point(u0)
    assert first.J is not None
    e = np.zeros(n + 2)
    e[-1] = 1.0
    got = curve.correct(u0, first.J, e, float(u0[n + 1]), far=far)
    if got is None:
        return None
    start = curve.point(got[0], ev=got[2])
    start.side = curve.stable_side(start)
    start.window = curve.window
    return start


def _as_chart(curve: _Curve, param, name, down, start, up, ends, p0, surface, rt) -> Chart:
    pts = [*reversed(down), start, *up]
    U = np.array([p.u for p in pts])
    n = U.shape[1] - 2
    return Chart(
        kind=curve.kind,
        param=param,
        variant=name,
        omega=U[:, n].copy(),
        value=U[:, n + 1].copy(),
        z0=U[:, :n].copy(),
        multipliers=np.array([floquet_multipliers(p.Phi) for p in pts]),
        stable_side=tuple(p.side for p in pts),
        start=len(down),
        special_points=list(ends),
        attrs={
            "n_periods": curve.k,
            "surface": None if surface < 0 else rt.surface_names[surface],
            "omega0": float(start.u[n]),
            "p0": p0,
            "n_flows": curve.fam.n_flows,
        },
    )


def _switch(fam: _Family, parent: _Curve, sp: CodimTwoPoint, param, name, span, rt, curve_id) -> Chart | None:
    """The other curve through the codim-2 point ``sp`` of ``parent``'s curve, continued both ways
    from it: at ``fold-flip`` the fold (pd) curve of a pd (fold) curve; at ``grazing-pd`` and
    ``grazing-fold`` the grazing curve of the surfaces in ``sp.info["surfaces"]`` (from a pd or fold
    curve) or the pd or fold curve (from a grazing curve); at ``double-grazing`` the grazing curve of
    the other surface.  Returns None (and says why in ``sp.info["switch"]``) if its start does not
    converge.  The link: ``sp.info["switched_to"]`` is the new curve's id, its ``attrs["curve"]``
    that id and ``attrs["link"]`` (the parent's curve id, ``sp.kind``)."""
    other = {"fold-flip": "fold" if parent.kind == "pd" else "pd", "double-grazing": "grazing"}.get(sp.kind)
    if other is None:  # grazing-pd, grazing-fold
        other = sp.kind.split("-")[1] if parent.kind == "grazing" else "grazing"
    surface, grazed = -1, ()
    if other == "grazing":
        grazed = tuple(j for j in sp.info.get("surfaces", []) if 0 <= j < rt.n_surfaces)
        if not grazed:
            sp.info["switch"] = "no surface named at the point"
            return None
        surface = grazed[0]
    curve = _Curve(fam, other, parent.k, parent.opt, surface, 1, parent.elements)
    curve.grazed = grazed
    u0 = np.concatenate([sp.z0, [sp.omega, sp.value]])
    start = _start_on(curve, u0, 1e-3 * max(1.0, abs(sp.omega)))
    if start is None:
        sp.info["switch"] = f"the {other} curve's start does not converge"
        return None
    # at the start the parent's test is zero: its sign there is not compared
    skip = (parent.kind,)
    down, end_lo = curve.run_direction(start, -1, span, skip_first=skip)
    up, end_hi = curve.run_direction(start, 1, span, skip_first=skip)
    out = _as_chart(curve, param, name, down, start, up, [end_lo, end_hi], sp.value, surface, rt)
    parent_id = name
    out.attrs.update(curve=curve_id, link={"curve": parent_id, "kind": sp.kind, "omega": sp.omega, "value": sp.value})
    sp.info["switched_to"] = curve_id
    sp.info["switch"] = f"the {other} curve {curve_id} starts here"
    return out
