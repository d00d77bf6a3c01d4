"""Damper design on the reduced model: gradient-based minimisation of a frequency-band objective
(issue 23, item 2).

:func:`optimize` minimises, over named parameters p within bounds, an objective of the
frequency-response curve (FRC) over a band of forcing frequencies Ω, with the gradients of
:func:`~pwlreduce.sensitivity.orbit_sensitivity` (exact forward sensitivities through the engine),
on a reduced-order model (ROM) by default — the continuous ROM of the paper's Eqs. (39)–(41) for the
quarter car, or any continuous composition — and evaluates the objective of the full model (Eq. 5)
at the optimum.

Objectives
----------
For an output o (a state, or a ROM's lifted fast variable) and the period-1 orbit at (Ω, p):

* ``peak:o``: P(p) = max over Ω ∈ [Ω_a, Ω_b] of g(Ω, p), g = max over the orbit of o, the FRC's
  peak as the paper plots it (Fig. 7);
* ``amplitude:o``: the same with g = (max o − min o) / 2, half the peak-to-peak value;
* ``integral:peak:o``, ``integral:amplitude:o``: I(p) = Σ_i w_i g(Ω_i, p), the trapezoidal rule
  on the band grid with weights w(Ω) normalised to Σ w_i = 1 (by default uniform in Ω: the band
  mean of g).

A weighted sum of these, ``[W*]Q+[W*]Q…`` (e.g. ``peak:y1+peak:y3``, the front and the rear
wheel of a half car, whose optimum is interior where each term's own optimum is), is minimised
with one epigraph variable per band maximum (below).

Constraints ``Q<=L`` bound a band quantity Q (``peak:o`` or ``amplitude:o`` over the same band,
or an integral) by L, for example a limit on the travel of the suspension.

The gradient of a band maximum
------------------------------
g(Ω, p) is evaluated on the grid Ω_1 < … < Ω_N (an orbit solve per Ω, warm-started from the
orbit at the same Ω of the previous evaluation, or else from the previous Ω's orbit: a
continuation in Ω).  Every local maximum of the grid values is located on ∂g/∂Ω = 0 by Brent's
root finder between its neighbours, with ∂g/∂Ω the exact fixed-phase Ω-derivative of the orbit's
extremum (``orbit_sensitivity(..., ["omega", *params])``, the code of
:func:`~pwlreduce.sensitivity.frc_peak`), to round-off; a band edge where g rises outward is
the maximum itself, one orbit sensitivity.  Where that derivative does not exist (an orbit near
the peak grazes), the peak is located from values instead (Brent's minimiser on g, relative
tolerance 1.5e-8 in Ω).  At the maximiser Ω*(p) with ∂g/∂Ω = 0 (or at a band edge), Danskin's
envelope theorem gives

    dP/dp = ∂g/∂p (Ω*, p),

from the same orbit sensitivity at Ω* that located it: the envelope formula of the orbit's
extremum (``o_max``; ``o_min`` too for an amplitude), exact given the runtime arrays' derivatives.
The error of Ω* enters P to second order and dP/dp as ∂²g/∂Ω∂p δΩ.

Tracking
--------
Near an optimum SLSQP evaluates many nearly equal points, and evaluating the whole band at each
is most of the cost.  :func:`optimize` therefore evaluates the band only at the start and where
the parameters (scaled to [0, 1]) have moved more than ρ = ``track_radius`` (default
``TRACK_RADIUS``, 5 % of each range) from where it was last evaluated.  In between it follows the
peaks of the previous point (those at least (1 − ``TRACK_MARGIN``) of the highest), each by
Newton's method on ∂g/∂Ω = 0 from its previous Ω* (secant curvature, a few orbit sensitivities;
an edge peak by the sign of ∂g/∂Ω there): the local reduction of semi-infinite programming
(Hettich & Kortanek, SIAM Review 35, 1993).  A peak that is lost (no maximum's curvature, more
than a grid step away, a grazing) makes the point a band evaluation.  A peak that rises from
below the tracked ones between band evaluations is not seen there, so the optimum is
**certified**: the band is evaluated at SLSQP's result, and if its peaks differ from the tracked
ones SLSQP restarts from there (at most ``MAX_RESTARTS`` times).  The reported objectives are
those of the whole band at the optimum.

Where P is not differentiable — two local maxima of equal height, which is where a minimax
design usually ends (equal peaks) — the objective is minimised in epigraph form: minimise t over
(p, t) subject to t ≥ g(Ω*_k, p) for the K highest local maxima k (K = ``max_peaks``, those at
least (1 − ``peak_window``) of the highest; missing ones are padded by t ≥ (1 − window) P, which is
continuous where a peak enters), a smooth problem whose KKT points are the Clarke-stationary
points of P.  A band constraint Q ≤ L is imposed the same way, L ≥ q(Ω*_k, p) for each of its
local maxima.  SLSQP (scipy.optimize.minimize) solves it on the parameters scaled to [0, 1].
An integral objective is smooth and minimised directly (its gradient Σ_i w_i ∂g/∂p(Ω_i) costs an
orbit sensitivity per grid frequency).

Where a derivative does not exist (the extremum over the orbit reached twice with different
slopes, a grazing orbit, a fold: :class:`~pwlreduce.errors.NotDifferentiableError`; an extremum
at a kink of a ROM's lift has one, which follows its crossing),
the optimisation stops there with a message; no derivative is made up.

Counts
------
``evaluations`` counts the model evaluations: orbit solves (:func:`pwlreduce.periodic.shoot`, one
per grid frequency, and per step of a peak located from values) and orbit sensitivities (one per
step of a peak's location or tracking, and per grid frequency of an integral's gradient), of the
optimisation (ROM) and of the verification (full model).  An orbit sensitivity costs about 2–3
orbit solves in time (``bench/bench_sensitivity.py``) and counts as one.
"""

from __future__ import annotations

import math
import re
import time
from collections.abc import Callable, Iterator, Mapping, Sequence
from contextlib import contextmanager
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import scipy.optimize

from .._util import frequency_grid, single_blas
from ..errors import ConvergenceError, NotDifferentiableError, ParameterError, PwlReduceError
from ..periodic import ShootingOptions, shoot
from ..reduction.build import build_model
from ._orbit import EPS_NAMES, _builder
from ._peak import _Band, _refine

__all__ = [
    "BandQuantity",
    "BandConstraint",
    "DesignObjective",
    "DesignResult",
    "BandObjective",
    "parse_quantity",
    "parse_objective",
    "parse_constraint",
    "optimize",
    "landscape",
    "plot_landscape",
]

#: the kinds of a band quantity: the FRC's peak (max over the orbit) or half the peak-to-peak value
KINDS = ("peak", "amplitude")
#: the local maxima of a band curve taken into the epigraph form, at most
MAX_PEAKS = 3
#: a local maximum lower than (1 − PEAK_WINDOW) × the highest is left out
PEAK_WINDOW = 0.25
#: the default start: the centre of the bounds ∓ this fraction of the widths, alternating (0.4, 0.6, 0.4, ...)
START_STAGGER = 0.1
#: tracking the peaks (optimize): the band is evaluated again once the parameters (scaled to [0, 1])
#: have moved more than this from where it was last evaluated
TRACK_RADIUS = 0.05
#: the peaks tracked: those at least (1 − TRACK_MARGIN) of the highest (twice PEAK_WINDOW), so
#: that one rising into the window is followed before it enters
TRACK_MARGIN = 0.5
#: Newton steps on ∂g/∂Ω = 0 per tracked peak at most, and the relative step that ends them
TRACK_STEPS = 8
TRACK_XTOL = 1e-10
#: SLSQP restarts when the band at its optimum has peaks that tracking had not followed, at most
MAX_RESTARTS = 3
#: relative tolerance of a parameter at its bound (``at_bounds``) and of an active peak or constraint
ACTIVE_RTOL = 1e-6

_QUANTITY = re.compile(r"^(?:(integral):)?(peak|amplitude):([A-Za-z_][A-Za-z0-9_]*)$")
_TERM = re.compile(r"^\s*(?:(\d+(?:\.\d*)?|\.\d+)\s*\*\s*)?(\S+?)\s*$")
_CONSTRAINT = re.compile(r"^\s*([^<>=]+?)\s*(<=|>=|<|>|=)\s*(.+?)\s*$")


# ------------------------------------------------------------------------------------------------
# objectives and constraints
# ------------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class BandQuantity:
    """A quantity of the FRC over the band.

    Attributes
    ----------
    kind : str
        ``"peak"`` (max over the orbit of the output) or ``"amplitude"`` ((max − min) / 2).
    output : str
        The output (a state name, or a ROM's lifted fast variable).
    integral : bool
        The weighted band integral Σ w_i g(Ω_i) instead of the band maximum.
    """

    kind: str
    output: str
    integral: bool = False

    @property
    def name(self) -> str:
        """The text form, ``[integral:]kind:output``."""
        return ("integral:" if self.integral else "") + f"{self.kind}:{self.output}"


@dataclass(frozen=True)
class BandConstraint:
    """``quantity <= limit``: the band quantity (its highest local maxima over the band, each one
    a smooth inequality, or its integral) bounded by ``limit``."""

    quantity: BandQuantity
    limit: float

    @property
    def name(self) -> str:
        """The text form, ``quantity<=limit``."""
        return f"{self.quantity.name}<={self.limit:g}"


def parse_quantity(text: str | BandQuantity) -> BandQuantity:
    """``peak:x1``, ``amplitude:x1``, ``integral:peak:x1`` or ``integral:amplitude:x1`` as a
    :class:`BandQuantity` (one given as such is returned unchanged); any other text is a
    :class:`~pwlreduce.errors.ParameterError`.  The output is checked against the model later."""
    if isinstance(text, BandQuantity):
        return text
    m = _QUANTITY.match(str(text).strip())
    if not m:
        raise ParameterError(
            f"unknown objective {text!r}: expected peak:OUTPUT, amplitude:OUTPUT, integral:peak:OUTPUT or "
            "integral:amplitude:OUTPUT (e.g. peak:x1)"
        )
    return BandQuantity(m.group(2), m.group(3), m.group(1) is not None)


@dataclass(frozen=True)
class DesignObjective:
    """What :func:`optimize` minimises: one band quantity, or a weighted sum Σ_i w_i Q_i of them
    (for example the front and the rear wheel's peaks of a half car, ``peak:y1+peak:y3``).

    Attributes
    ----------
    terms : tuple of (float, BandQuantity)
        The weights w_i > 0 and the quantities Q_i.
    """

    terms: tuple[tuple[float, BandQuantity], ...]

    @property
    def name(self) -> str:
        """The text form, ``[W*]QUANTITY+[W*]QUANTITY…`` (weights of 1 left out)."""
        return "+".join(q.name if w == 1.0 else f"{w:g}*{q.name}" for w, q in self.terms)

    @property
    def band_maxima(self) -> list[tuple[float, BandQuantity]]:
        """The terms that are band maxima (each one an epigraph variable of the optimisation)."""
        return [(w, q) for w, q in self.terms if not q.integral]

    @property
    def integrals(self) -> list[tuple[float, BandQuantity]]:
        """The terms that are band integrals (smooth: they enter the objective directly)."""
        return [(w, q) for w, q in self.terms if q.integral]

    def value(self, band: BandObjective, p) -> float:
        """Σ_i w_i Q_i(p) on ``band``'s model."""
        return float(sum(w * band.value(q, p) for w, q in self.terms))


def parse_objective(text: str | BandQuantity | DesignObjective) -> DesignObjective:
    """A :class:`DesignObjective` from ``QUANTITY`` or a weighted sum ``[W*]QUANTITY+[W*]QUANTITY…``
    (QUANTITY as :func:`parse_quantity`, W a positive decimal number, e.g. ``peak:y1+0.5*peak:y3``).

    Raises
    ------
    ParameterError
        For an empty term, a weight that is not a positive decimal number, an unknown quantity, or
        a quantity given twice.
    """
    if isinstance(text, DesignObjective):
        return text
    if isinstance(text, BandQuantity):
        return DesignObjective(((1.0, text),))
    terms: list[tuple[float, BandQuantity]] = []
    for part in str(text).split("+"):
        m = _TERM.match(part)
        if not m:
            raise ParameterError(
                f"objective {text!r}: expected QUANTITY or a sum [W*]QUANTITY+[W*]QUANTITY… (e.g. peak:y1+peak:y3), "
                f"got the term {part.strip()!r}"
            )
        w = 1.0 if m.group(1) is None else float(m.group(1))
        if not w > 0:
            raise ParameterError(f"objective {text!r}: the weight of {m.group(2)!r} must be > 0, got {m.group(1)}")
        q = parse_quantity(m.group(2))
        if any(q == other for _, other in terms):
            raise ParameterError(f"objective {text!r}: {q.name} appears twice (give it one weight)")
        terms.append((w, q))
    return DesignObjective(tuple(terms))


def parse_constraint(text: str | BandConstraint) -> BandConstraint:
    """``QUANTITY<=LIMIT`` (QUANTITY as :func:`parse_quantity`), e.g. ``amplitude:x1<=0.8``.

    Parameters
    ----------
    text : str or BandConstraint

    Returns
    -------
    BandConstraint

    Raises
    ------
    ParameterError
        For another form, another relation than ``<=`` (a band maximum bounded from below is a
        disjunction over the band, not a smooth constraint) or a limit that is not a finite number.
    """
    if isinstance(text, BandConstraint):
        return text
    m = _CONSTRAINT.match(str(text))
    if not m:
        raise ParameterError(f"constraint {text!r}: expected QUANTITY<=LIMIT, e.g. amplitude:x1<=0.8")
    if m.group(2) != "<=":
        raise ParameterError(
            f"constraint {text!r}: only QUANTITY<=LIMIT is supported (a band maximum bounded from below is not a "
            "smooth constraint)"
        )
    try:
        limit = float(m.group(3))
    except ValueError:
        raise ParameterError(f"constraint {text!r}: the limit {m.group(3)!r} is not a number") from None
    if not math.isfinite(limit):
        raise ParameterError(f"constraint {text!r}: the limit must be finite")
    return BandConstraint(parse_quantity(m.group(1)), limit)


# ------------------------------------------------------------------------------------------------
# the band evaluation
# ------------------------------------------------------------------------------------------------
@dataclass
class _Peak:
    """A refined local maximum of g over the band: Ω*, g(Ω*), the orbit's z0 there, dg/dp there
    (shape (P,); None until computed), whether it is a band edge, and ∂²g/∂Ω² (a secant
    estimate, None at an edge or when located from values) to start tracking it."""

    omega: float
    value: float
    z0: np.ndarray
    grad: np.ndarray | None = None
    at_edge: bool = False
    curvature: float | None = None


@dataclass
class _Point:
    """Everything evaluated at one parameter point p: the band (the orbit at every grid
    frequency; empty arrays, ``scanned`` False, where the peaks were tracked instead) and the
    peaks of each quantity."""

    p: np.ndarray
    maxima: np.ndarray  # (N, n_out)
    minima: np.ndarray  # (N, n_out)
    z0: np.ndarray  # (N, n)
    model: Any = None  # (the band's model; None where the peaks were tracked)
    scanned: bool = True
    peaks: dict = field(default_factory=dict)  # BandQuantity -> list[_Peak], every local maximum, highest first
    integrals: dict = field(default_factory=dict)  # BandQuantity -> (value, grad or None)


class BandObjective:
    """The band quantities of one model variant as functions of the design parameters.

    Parameters
    ----------
    build : callable
        ``build(eps, values) -> system``.
    eps : float
    values : mapping of str to float
        Fixed parameter values (overrides of the model's defaults).
    names : sequence of str
        The design parameters (P of them).
    grid : ndarray, shape (N,)
        The band's frequencies, increasing.
    variant : str or tuple of str
        The model (``full`` or a continuous ROM).
    order : int or "exact"
        Order of a ROM's slow manifolds.
    weights : ndarray, shape (N,), optional
        Integral weights (default: the trapezoidal rule, uniform in Ω, normalised to sum 1).
    options : ShootingOptions, optional
        Default ``ShootingOptions(tol=1e-12)``.
    track : (float, ndarray (P,)), optional
        (ρ, widths): track the peaks of the last point instead of evaluating the whole band at a
        point p with max_i |p_i − p_scan,i| / width_i ≤ ρ, p_scan the last point where the band
        was evaluated (the module docstring, "Tracking"). Default: the band at every point.
    source : (model, system_file), optional
        The model as given to :func:`optimize` (a name, a builder, ``(eps, build)``; or None and
        a system file), for the orbit sensitivities: a name or a system file is differentiated by
        a complex step, a builder by differences (:func:`~pwlreduce.sensitivity.orbit_sensitivity`).
        Default ``((eps, build), None)``.

    Attributes
    ----------
    orbit_solves : int
        Orbit solves (grid frequencies, and the refinement of peaks an orbit sensitivity could
        not locate).
    sensitivity_solves : int
        Orbit sensitivities (the location of peaks on ∂g/∂Ω = 0, their tracking, and the
        gradients of integrals).
    band_evaluations : int
        Parameter points at which the whole band was evaluated.
    output_names : tuple of str
    """

    def __init__(
        self,
        build: Callable,
        eps: float,
        values: Mapping[str, float],
        names: Sequence[str],
        grid: np.ndarray,
        variant="auto",
        order=1,
        weights: np.ndarray | None = None,
        options: ShootingOptions | None = None,
        track: tuple[float, np.ndarray] | None = None,
        source: tuple[Any, Any] | None = None,
    ):
        self.build = build
        self.eps = float(eps)
        self.values = dict(values)
        self.names = tuple(names)
        self.grid = np.asarray(grid, dtype=float)
        self.variant = variant
        self.order = order
        self.options = options or ShootingOptions(tol=1e-12)
        self.weights = _trapezoid(self.grid) if weights is None else np.asarray(weights, dtype=float)
        self.source = ((self.eps, build), None) if source is None else source
        self.track = None if track is None or track[0] <= 0 else (float(track[0]), np.asarray(track[1], dtype=float))
        self.orbit_solves = 0
        self.sensitivity_solves = 0
        self.band_evaluations = 0
        self._cache: dict[tuple, _Point] = {}
        self._warm: np.ndarray | None = None
        self._scan_p: np.ndarray | None = None  # the last point where the band was evaluated
        self._last: dict = {}  # BandQuantity -> the peaks of the last point evaluated
        self.output_names: tuple[str, ...] = ()

    # -- counting --------------------------------------------------------------------------
    @property
    def evaluations(self) -> int:
        """Orbit solves and orbit sensitivities so far."""
        return self.orbit_solves + self.sensitivity_solves

    @property
    def parameter_points(self) -> int:
        """The parameter points evaluated so far (the whole band, or the peaks tracked)."""
        return len(self._cache)

    # -- orbits ----------------------------------------------------------------------------
    def _shoot(self, model, omega: float, z0):
        self.orbit_solves += 1
        try:
            return shoot(model, omega, z0, options=self.options)
        except ConvergenceError:
            if z0 is None:
                raise
            self.orbit_solves += 1  # the warm start failed: from rest
            return shoot(model, omega, None, options=self.options)

    def _values(self, p) -> dict[str, float]:
        return {**self.values, **dict(zip(self.names, np.asarray(p, dtype=float).tolist()))}

    def point(self, p) -> _Point:
        """The band (the orbit at every grid frequency) at parameter values ``p`` (shape (P,))."""
        p = np.asarray(p, dtype=float)
        key = tuple(p.tolist())
        got = self._cache.get(key)
        if got is not None and got.scanned:
            return got
        model = build_model(self.build(self.eps, self._values(p)), self.variant, self.order)
        N = self.grid.size
        mx, mn, zs = [], [], []
        z = None
        for i, w in enumerate(self.grid):
            guess = self._warm[i] if self._warm is not None else z
            orb = self._shoot(model, float(w), guess)
            if orb.n_periods != 1 or orb.least_period != 1:
                raise NotDifferentiableError(f"the orbit at Ω = {w:g} is not period-1")
            z = orb.z0
            mx.append(orb.maxima)
            mn.append(orb.minima)
            zs.append(orb.z0)
            if not self.output_names:
                self.output_names = tuple(orb.output_names)
        self.band_evaluations += 1
        pt = _Point(p, np.array(mx).reshape(N, -1), np.array(mn).reshape(N, -1), np.array(zs), model)
        self._warm = pt.z0
        self._scan_p = p
        self._cache[key] = pt
        return pt

    def _index(self, q: BandQuantity) -> int:
        if q.output not in self.output_names:
            raise ParameterError(
                f"unknown output {q.output!r} in {q.name}; the outputs are {', '.join(self.output_names)}"
            )
        return self.output_names.index(q.output)

    def _g(self, q: BandQuantity, maxima: np.ndarray, minima: np.ndarray) -> np.ndarray:
        i = self._index(q)
        if q.kind == "peak":
            return maxima[..., i]
        return 0.5 * (maxima[..., i] - minima[..., i])

    def curve(self, q: BandQuantity, p) -> np.ndarray:
        """g(Ω_i, p) on the grid, shape (N,)."""
        pt = self.point(p)
        return self._g(q, pt.maxima, pt.minima)

    # -- the peaks -------------------------------------------------------------------------
    def peaks(self, q: BandQuantity, p, max_peaks: int = MAX_PEAKS, window: float = PEAK_WINDOW) -> list[_Peak]:
        """The refined local maxima of g over the band, highest first (at most ``max_peaks``, those
        at least (1 − ``window``) of the highest)."""
        p = np.asarray(p, dtype=float)
        key = tuple(p.tolist())
        pt = self._cache.get(key)
        every = None if pt is None else pt.peaks.get(q)
        if every is None:
            if (pt is None or not pt.scanned) and self._trackable(q, p):
                every = self._tracked(q, p)
            if every is not None:
                empty = np.zeros((0, 0))
                pt = self._cache.setdefault(key, _Point(p, empty, empty, empty, scanned=False))
            else:
                pt = self.point(p)
                every = self._located(q, pt)
            pt.peaks[q] = every
            self._last[q] = every
        top = every[0].value
        return [pk for pk in every if pk.value >= top - window * abs(top)][:max_peaks]

    def _located(self, q: BandQuantity, pt: _Point) -> list[_Peak]:
        """Every local maximum of the band's grid values refined: on ∂g/∂Ω = 0 with the exact
        Ω-derivative (:func:`~pwlreduce.sensitivity._peak._refine`, dg/dp in the same orbit
        sensitivities), or from values (Brent) where that derivative does not exist."""
        g = self._g(q, pt.maxima, pt.minima)
        N = g.size
        idx = [k for k in range(N) if (k == 0 or g[k] >= g[k - 1]) and (k == N - 1 or g[k] > g[k + 1])]
        if N == 1:
            idx = [0]
        refined = []
        with self._band(q, pt.p) as bd:
            for k in idx if N > 1 else ():
                try:
                    # (with the design parameters where the peaks are tracked: their gradients are asked for)
                    got = _refine(bd, self.grid, g, pt.z0, k, self.names if self.track is not None else ())
                except NotDifferentiableError:  # (e.g. a grazing orbit near the peak): located from values
                    refined.append(self._refine_by_value(q, pt, g, k))
                    continue
                if got is not None:  # (else not a local maximum after all)
                    refined.append(self._peak_from(bd, got.omega, got.res, got.at_edge, got.curvature))
        if not refined:  # one frequency, or every grid maximum a shoulder: the highest grid value
            k = int(np.argmax(g))
            refined = [_Peak(float(self.grid[k]), float(g[k]), pt.z0[k], at_edge=k in (0, N - 1))]
        refined.sort(key=lambda pk: -pk.value)
        return refined

    @contextmanager
    def _band(self, q: BandQuantity, p) -> Iterator[_Band]:
        """The orbit sensitivities of g = q's curve at p, counted in ``sensitivity_solves`` when
        the block ends (however it ends)."""
        model, system_file = self.source
        bd = _Band(model, self.variant, self.eps, self._values(p), system_file, self.order, 1, self.options, 1e-3,
                   q.output, q.kind)  # fmt: skip
        try:
            yield bd
        finally:
            self.sensitivity_solves += bd.solves

    def _peak_from(self, bd: _Band, omega: float, res, at_edge: bool, curvature) -> _Peak:
        """A _Peak from an orbit sensitivity at Ω* in ``omega`` (and the design parameters, then
        with its gradient)."""
        grad = None  # (else asked for by gradient(), which says why there is none)
        if all(n in res.derivatives for n in self.names):
            try:
                grad = np.array([bd.dg(res, n) for n in self.names])
            except NotDifferentiableError:
                pass
        return _Peak(float(omega), float(bd.g(res.values)), res.orbit.z0, grad, at_edge, curvature)

    def _trackable(self, q: BandQuantity, p: np.ndarray) -> bool:
        if self.track is None or self._scan_p is None or q not in self._last:
            return False
        radius, widths = self.track
        return bool(np.max(np.abs(p - self._scan_p) / widths) <= radius)

    def _tracked(self, q: BandQuantity, p: np.ndarray) -> list[_Peak] | None:
        """The peaks of the last point followed to p, each by Newton's method on ∂g/∂Ω = 0 from its
        Ω* (an edge peak: ∂g/∂Ω still pointing outward); None if one is lost (then the band is
        evaluated)."""
        last = self._last[q]
        top = last[0].value
        keep = [pk for pk in last if pk.value >= top - TRACK_MARGIN * abs(top)]
        out: list[_Peak] = []
        with self._band(q, p) as bd:
            for pk in keep:
                try:
                    got = self._follow(bd, pk)
                except (NotDifferentiableError, ConvergenceError):  # (a grazing near the peak): the band decides
                    got = None
                if got is None:
                    return None
                if not any(abs(got.omega - pk2.omega) <= 1e-9 * abs(got.omega) for pk2 in out):  # (merged: one)
                    out.append(got)
        out.sort(key=lambda pk: -pk.value)
        return out

    def _follow(self, bd: _Band, pk: _Peak) -> _Peak | None:
        """pk followed to the point of ``bd`` (see :meth:`_tracked`), or None if it is lost."""
        grid = self.grid
        params = ["omega", *self.names]
        w, z = pk.omega, pk.z0
        if pk.at_edge:
            res = bd.sens(w, params, z)
            h = bd.dg(res, "omega")
            # (a one-frequency band: both edges, its one value the maximum)
            outward = grid.size == 1 or (h >= 0 if w == grid[-1] else h <= 0)
            return self._peak_from(bd, w, res, True, None) if outward else None
        c = pk.curvature
        spacing = float(np.min(np.diff(grid))) if grid.size > 1 else 0.0
        prev = None
        for _ in range(TRACK_STEPS):
            res = bd.sens(w, params, z)
            h = bd.dg(res, "omega")
            if prev is not None and abs(w - prev[0]) >= 1e-7 * abs(w):
                secant = (h - prev[1]) / (w - prev[0])
                c = secant if secant < 0 else c
            if c is None or not c < 0:
                return None  # not a maximum's curvature: the band is evaluated
            step = -h / c
            if abs(step) <= TRACK_XTOL * abs(w):
                return self._peak_from(bd, w, res, False, c)
            prev, w, z = (w, h), w + step, res.orbit.z0
            if not (grid[0] < w < grid[-1]) or abs(w - pk.omega) > spacing:
                return None  # left the band, or moved by more than a grid step
        return None

    def _refine_by_value(self, q: BandQuantity, pt: _Point, g: np.ndarray, k: int) -> _Peak:
        """The maximiser of g(Ω) near grid index k from values (Brent between the neighbours),
        where the exact Ω-derivative does not exist; its gradient is asked for later."""
        grid = self.grid
        best = _Peak(float(grid[k]), float(g[k]), pt.z0[k], at_edge=k in (0, grid.size - 1))
        if grid.size == 1:
            return best
        state = {"z": pt.z0[k]}

        def neg(w: float) -> float:
            orb = self._shoot(pt.model, float(w), state["z"])
            val = float(self._g(q, orb.maxima, orb.minima))
            if val > best.value:
                best.omega, best.value, best.z0, best.at_edge = float(w), val, orb.z0, False
            return -val

        if 0 < k < grid.size - 1:
            scipy.optimize.minimize_scalar(neg, bracket=(grid[k - 1], grid[k], grid[k + 1]), method="brent")
        else:  # a band edge: the maximiser is in [edge, neighbour] (the edge itself when g decreases inward)
            j = 1 if k == 0 else grid.size - 2
            a, b = sorted((float(grid[k]), float(grid[j])))
            scipy.optimize.minimize_scalar(neg, bounds=(a, b), method="bounded", options={"xatol": 1.5e-8 * b})
        return best

    def certify(self, p, quantities: Sequence[BandQuantity], max_peaks: int, window: float) -> str | None:
        """Evaluate the whole band at p, where the peaks may have been tracked; None if its peaks
        (those within the window, at most ``max_peaks``) are the tracked ones (values to 1e-9
        relative), else what differs. The band's peaks replace the tracked ones at p."""
        p = np.asarray(p, dtype=float)
        pt = self._cache.get(tuple(p.tolist()))
        if pt is not None and pt.scanned:
            return None
        tracked = {} if pt is None else {q: self.peaks(q, p, max_peaks, window) for q in quantities if not q.integral}
        self.point(p)
        for q, old in tracked.items():
            new = self.peaks(q, p, max_peaks, window)
            same = len(new) == len(old) and all(
                abs(a.value - b.value) <= 1e-9 * max(abs(a.value), 1e-300) for a, b in zip(new, old)
            )
            if not same:
                return f"the peaks of {q.name} at Ω = {', '.join(f'{pk.omega:.6g}' for pk in new)}"
        return None

    def gradient(self, q: BandQuantity, pk: _Peak, p) -> np.ndarray:
        """dg/dp at (Ω*, p) by :func:`~pwlreduce.sensitivity.orbit_sensitivity`, shape (P,)."""
        if pk.grad is not None:
            return pk.grad
        pk.grad = self._sensitivity(q, pk.omega, pk.z0, p)
        return pk.grad

    def _sensitivity(self, q: BandQuantity, omega: float, z0: np.ndarray, p) -> np.ndarray:
        """dg/dp at (omega, p), shape (P,): one orbit sensitivity in the design parameters."""
        with self._band(q, p) as bd:
            try:
                res = bd.sens(omega, self.names, z0)
                return np.array([bd.dg(res, n) for n in self.names])
            except NotDifferentiableError as exc:
                raise NotDifferentiableError(
                    f"{q.name} at Ω = {omega:.10g}, {_fmt(dict(zip(self.names, p)))}: {exc}"
                ) from exc

    # -- values and gradients ----------------------------------------------------------------
    def value(self, q: BandQuantity, p) -> float:
        """The band maximum (refined) or the weighted integral of g at p."""
        if q.integral:
            return float(self.weights @ self.curve(q, p))
        return self.peaks(q, p)[0].value

    def integral_gradient(self, q: BandQuantity, p) -> np.ndarray:
        """Σ_i w_i ∂g/∂p(Ω_i, p), shape (P,): an orbit sensitivity per grid frequency."""
        pt = self.point(p)
        got = pt.integrals.get(q)
        if got is not None:
            return got
        grad = np.zeros(len(self.names))
        for i, w in enumerate(self.grid):
            grad += self.weights[i] * self._sensitivity(q, float(w), pt.z0[i], p)
        pt.integrals[q] = grad
        return grad

    def value_gradient(self, q: BandQuantity, p) -> tuple[float, np.ndarray]:
        """(value, gradient (P,)) of a quantity at p; for a band maximum that of its highest peak,
        raising :class:`NotDifferentiableError` if two peaks tie (then P has no gradient)."""
        if q.integral:
            return self.value(q, p), self.integral_gradient(q, p)
        pks = self.peaks(q, p)
        if len(pks) > 1 and pks[1].value >= pks[0].value - ACTIVE_RTOL * abs(pks[0].value):
            raise NotDifferentiableError(
                f"{q.name}: two peaks of equal height (Ω = {pks[0].omega:.8g} and {pks[1].omega:.8g}): the band "
                "maximum has no gradient there (a kink); the epigraph form handles it"
            )
        return pks[0].value, self.gradient(q, pks[0], p)


def _trapezoid(grid: np.ndarray) -> np.ndarray:
    """Trapezoidal weights on ``grid`` normalised to sum 1 (one point: weight 1), shape (N,)."""
    if grid.size == 1:
        return np.ones(1)
    w = np.zeros(grid.size)
    d = np.diff(grid)
    w[:-1] += d / 2
    w[1:] += d / 2
    return w / w.sum()


def _fmt(p: Mapping[str, float]) -> str:
    return ", ".join(f"{k} = {v:.8g}" for k, v in p.items())


# ------------------------------------------------------------------------------------------------
# the result
# ------------------------------------------------------------------------------------------------
@dataclass(frozen=True, eq=False)
class DesignResult:
    """The result of :func:`optimize`.

    Attributes
    ----------
    optimum : dict of str to float
        The parameters at the optimum found on the optimisation model.
    objective_rom : float
        The objective there on the optimisation model (``variant``).
    objective_full : float or None
        The objective of the full model at the optimum (None with ``verify=False``).
    evaluations : int
        Model evaluations in all: orbit solves and orbit sensitivities of the optimisation and of
        the verification.
    path : list of dict
        The iterates, from the start: ``{param: value, ..., "objective": value}``.
    messages : list of str
        What the optimiser and the checks said.
    success : bool
        The optimiser converged (and no derivative was missing).
    objective : str
        The objective's text form (:attr:`DesignObjective.name`).
    variant : str
        The optimisation model.
    bounds : dict of str to (float, float)
    omega : ndarray, shape (N,)
        The band grid.
    peak_omega : list of float
        Ω* of the active peaks of the objective's band maxima at the optimum, term by term (empty
        for an integral).
    constraints_rom, constraints_full : dict of str to float
        Each constraint's quantity at the optimum (full: None without verification).
    at_bounds : list of str
        The parameters at (within 1e-6 of the width of) a bound.
    kkt_residual : float or None
        ‖Σ_i w_i ∇I_i + Σ_j w_j Σ_k λ_jk ∇g_jk + Σ μ ∇q − ν‖ / (the largest gradient's norm)
        minimised over the multipliers (λ ≥ 0, Σ_k λ_jk = 1 over the active peaks of each band
        maximum Q_j of the objective; μ ≥ 0 over the active constraints; ν the bounds' normal
        cone): small at a KKT point; None where a gradient was missing.
    counts : dict of str to int
        ``orbit_solves``, ``sensitivity_solves``, ``band_evaluations`` (points where the whole band
        was evaluated), ``parameter_points`` (every point evaluated, the band's or its tracked
        peaks) of the optimisation and ``full_orbit_solves``, ``full_sensitivity_solves`` of the
        verification.
    seconds : float
        Wall time.
    """

    optimum: dict[str, float]
    objective_rom: float
    objective_full: float | None
    evaluations: int
    path: list[dict[str, float]]
    messages: list[str]
    success: bool
    objective: str
    variant: str
    bounds: dict[str, tuple[float, float]]
    omega: np.ndarray
    peak_omega: list[float]
    constraints_rom: dict[str, float]
    constraints_full: dict[str, float] | None
    at_bounds: list[str]
    kkt_residual: float | None
    counts: dict[str, int]
    seconds: float

    def to_json(self) -> dict:
        """The JSON object of ``pwlreduce optimize --json``: ``{"optimum", "objective_rom",
        "objective_full", "evaluations"}`` and the other attributes."""
        return {
            "optimum": dict(self.optimum),
            "objective_rom": self.objective_rom,
            "objective_full": self.objective_full,
            "evaluations": self.evaluations,
            "objective": self.objective,
            "variant": self.variant,
            "success": self.success,
            "bounds": {k: list(v) for k, v in self.bounds.items()},
            "omega": {"start": float(self.omega[0]), "stop": float(self.omega[-1]), "points": int(self.omega.size)},
            "peak_omega": list(self.peak_omega),
            "constraints_rom": dict(self.constraints_rom),
            "constraints_full": None if self.constraints_full is None else dict(self.constraints_full),
            "at_bounds": list(self.at_bounds),
            "kkt_residual": self.kkt_residual,
            "counts": dict(self.counts),
            "path": [dict(x) for x in self.path],
            "messages": list(self.messages),
            "seconds": self.seconds,
        }


# ------------------------------------------------------------------------------------------------
# the optimisation
# ------------------------------------------------------------------------------------------------
def _bounds(params: Mapping[str, Sequence[float]]) -> dict[str, tuple[float, float]]:
    if not params:
        raise ParameterError("optimize: give at least one parameter with bounds, {name: (lo, hi)}")
    out = {}
    for name, b in params.items():
        try:
            lo, hi = (float(v) for v in b)
        except (TypeError, ValueError):
            raise ParameterError(f"optimize: the bounds of {name!r} must be two numbers (lo, hi), got {b!r}") from None
        if not (math.isfinite(lo) and math.isfinite(hi)) or lo >= hi:
            raise ParameterError(f"optimize: the bounds of {name!r} must be finite with lo < hi, got ({lo:g}, {hi:g})")
        out[str(name)] = (lo, hi)
    return out


class _Scaled:
    """The parameters scaled to u ∈ [0, 1]: p = lo + u (hi − lo)."""

    def __init__(self, bounds: Mapping[str, tuple[float, float]]):
        self.lo = np.array([b[0] for b in bounds.values()])
        self.width = np.array([b[1] - b[0] for b in bounds.values()])

    def p(self, u) -> np.ndarray:
        return self.lo + np.clip(np.asarray(u, dtype=float), 0.0, 1.0) * self.width

    def u(self, p) -> np.ndarray:
        return (np.asarray(p, dtype=float) - self.lo) / self.width


def _padded(peaks: list[_Peak], K: int, window: float) -> list[tuple[float, float, _Peak | None]]:
    """(factor, value, peak) ×K: the peaks, padded by (1 − window) × the highest (a constraint
    that is continuous where a peak enters the window)."""
    out: list[tuple[float, float, _Peak | None]] = [(1.0, pk.value, pk) for pk in peaks]
    while len(out) < K:
        out.append((1.0 - window, (1.0 - window) * peaks[0].value, peaks[0]))
    return out[:K]


def optimize(
    model,
    params: Mapping[str, Sequence[float]],
    objective: str | BandQuantity | DesignObjective = "peak:x1",
    omega: str | Sequence[float] = "0.5:1.5:0.01",
    variant="auto",
    constraints: Sequence[str | BandConstraint] = (),
    eps: float | None = None,
    values: Mapping[str, float] | None = None,
    *,
    system_file=None,
    order=1,
    x0: Mapping[str, float] | None = None,
    weight: Callable[[np.ndarray], np.ndarray] | None = None,
    max_iter: int = 60,
    ftol: float = 1e-10,
    max_peaks: int = MAX_PEAKS,
    peak_window: float = PEAK_WINDOW,
    verify: bool = True,
    options: ShootingOptions | None = None,
    track_radius: float = TRACK_RADIUS,
) -> DesignResult:
    """Minimise a band objective of the FRC over parameters within bounds (see the module docstring).

    Parameters
    ----------
    model : str or callable or (float, callable)
        A built-in model name, a builder ``build(eps, values) -> system`` (then ``eps`` is
        required) or ``(eps, build)``; None with ``system_file``.
    params : mapping of str to (float, float)
        The design parameters and their bounds ``{name: (lo, hi)}``, lo < hi.
    objective : str or BandQuantity or DesignObjective
        ``peak:OUTPUT``, ``amplitude:OUTPUT``, ``integral:peak:OUTPUT`` or
        ``integral:amplitude:OUTPUT``, or a weighted sum of them, ``[W*]QUANTITY+[W*]QUANTITY…``
        (:func:`parse_objective`; each band maximum of the sum has its own epigraph variable).
    omega : str or sequence of float
        The band grid, ``START:STOP:STEP`` or the frequencies (increasing).
    variant : str or sequence of str
        The optimisation model: a continuous ROM (default ``auto``) or ``full``.
    constraints : sequence of str or BandConstraint
        ``QUANTITY<=LIMIT`` over the same band, e.g. ``amplitude:x1<=0.8``.
    eps : float, optional
        ε (default: the model's).
    values : mapping of str to float, optional
        Fixed overrides of the other parameters.
    system_file : str or path, optional
        A TOML system file instead of ``model``.
    order : int or "exact"
        Order of a ROM's slow manifolds.
    x0 : mapping of str to float, optional
        The start (default: the centre of the bounds moved by ∓0.1 of the widths, alternating:
        (0.4, 0.6, 0.4, …) of each width, so that equal bounds of c⁻ and c⁺ do not start at a
        linear damper, where the ROM's regions degenerate).
    weight : callable, optional
        ``w(omega) -> weights`` (shape (N,) from shape (N,)) of an integral objective, multiplied
        into the trapezoidal rule and normalised to sum 1.
    max_iter : int
        SLSQP iterations at most.
    ftol : float
        SLSQP's tolerance on the objective.
    max_peaks : int
        K: local maxima of a band curve in the epigraph form.
    peak_window : float
        Local maxima below (1 − peak_window) × the highest are left out, in (0, 1).
    verify : bool
        Evaluate the objective and constraints of the full model at the optimum.
    options : ShootingOptions, optional
        Default ``ShootingOptions(tol=1e-12)``.
    track_radius : float
        ρ ≥ 0: the peaks are tracked (not the whole band evaluated) at points within ρ of the last
        point where the band was, in the parameters scaled to [0, 1]; 0 evaluates the band at
        every point (module docstring, "Tracking").

    Returns
    -------
    DesignResult

    Raises
    ------
    ParameterError
        For an unknown parameter or output, bad bounds, an unknown objective or constraint, a
        start outside the bounds, or the near-field variant.
    """
    with single_blas():  # once, not per orbit solve
        return _optimize(
            model, params, objective, omega, variant, constraints, eps, values, system_file, order, x0, weight,
            max_iter, ftol, max_peaks, peak_window, verify, options, track_radius,
        )  # fmt: skip


def _optimize(
    model, params, objective, omega, variant, constraints, eps, values, system_file, order, x0, weight,
    max_iter, ftol, max_peaks, peak_window, verify, options, track_radius,
) -> DesignResult:  # fmt: skip
    t_start = time.perf_counter()
    eps0, build = _builder(model, system_file, "optimize")
    eps = eps0 if eps is None else float(eps)
    if eps is None:
        raise ParameterError("optimize: give 'eps' (the system sets none)")
    bounds = _bounds(params)
    names = tuple(bounds)
    obj = parse_objective(objective)
    cons = [parse_constraint(c) for c in constraints]
    if isinstance(variant, str) and variant == "near-field":
        raise ParameterError(
            "optimize: variant 'near-field' is not supported (it changes with the parameters): use full or another "
            "ROM (auto, min, max, far-field, critical, discontinuous)"
        )
    grid = frequency_grid(omega)
    if np.any(np.diff(grid) <= 0):
        raise ParameterError("optimize: the band's frequencies must increase")
    if not (isinstance(max_peaks, int) and max_peaks >= 1) or not (0 < peak_window < 1):
        raise ParameterError("optimize: 'max_peaks' must be an integer ≥ 1 and 'peak_window' in (0, 1)")
    if not (isinstance(track_radius, (int, float)) and 0 <= track_radius <= 1):
        raise ParameterError(f"optimize: 'track_radius' must be a number in [0, 1], got {track_radius!r}")
    fixed = {str(k): float(v) for k, v in dict(values or {}).items()}
    known = dict(getattr(build(eps, fixed), "params", {}) or {})
    for name in names:
        if name in EPS_NAMES:
            raise ParameterError("optimize: ε is not a design parameter (give it with eps=)")
        if name not in known:
            raise ParameterError(f"optimize: unknown parameter {name!r}; the parameters are {', '.join(sorted(known))}")
        if name in fixed:
            raise ParameterError(f"optimize: {name!r} is both a design parameter and a fixed value")
    weights = None
    if weight is not None:
        weights = _trapezoid(grid) * np.asarray(weight(grid), dtype=float).reshape(grid.shape)
        if not np.all(np.isfinite(weights)) or np.any(weights < 0) or weights.sum() <= 0:
            raise ParameterError("optimize: the weights must be finite, ≥ 0 and not all 0")
        weights = weights / weights.sum()
    scale = _Scaled(bounds)
    if x0 is None:  # the centre, staggered: equal bounds must not start at c⁺ = c⁻ (a linear damper, a degenerate ROM)
        u0 = 0.5 + START_STAGGER * (-1.0) ** (np.arange(len(names)) + 1)
    else:
        unknown = set(x0) - set(names)
        if unknown:
            raise ParameterError(f"optimize: x0 names {', '.join(sorted(unknown))}, not design parameters")
        u0 = scale.u([float(x0.get(n, 0.5 * (bounds[n][0] + bounds[n][1]))) for n in names])
        if np.any(u0 < 0) or np.any(u0 > 1):
            raise ParameterError("optimize: x0 must be inside the bounds")
    vname = variant if isinstance(variant, str) else ",".join(variant)
    source = (model, system_file)
    band = BandObjective(
        build, eps, fixed, names, grid, variant, order, weights, options, (track_radius, scale.width), source
    )
    p0 = scale.p(u0)
    band.point(p0)
    for q in [*(q for _, q in obj.terms), *(c.quantity for c in cons)]:
        band._index(q)  # unknown outputs: an error before any optimisation
    messages: list[str] = []
    path: list[dict[str, float]] = []
    accepted: list[np.ndarray] = []

    def record(u) -> None:
        p = scale.p(u)
        accepted.append(np.clip(np.asarray(u, dtype=float), 0.0, 1.0))
        path.append({**dict(zip(names, p.tolist())), "objective": obj.value(band, p)})

    record(u0)
    run = _Run(band, scale, obj, cons, max_peaks, peak_window)
    success = False
    u_best = u0
    try:
        # x = (u, t_1, …, t_J): an epigraph variable per band maximum of the objective, started at its value
        u_start = u0
        for attempt in range(1 + MAX_RESTARTS):
            p_start = scale.p(u_start)
            x_init = np.append(u_start, [band.value(q, p_start) for _, q in obj.band_maxima])
            res = scipy.optimize.minimize(
                run.fun,
                x_init,
                jac=run.jac,
                method="SLSQP",
                bounds=[(0.0, 1.0)] * len(names) + [(None, None)] * run.J,
                constraints=run.constraints(),
                callback=lambda x: record(x[: len(names)]),
                options={"maxiter": int(max_iter), "ftol": float(ftol)},
            )
            u_best = np.clip(res.x[: len(names)], 0.0, 1.0)
            success = bool(res.success)
            messages.append(f"SLSQP: {res.message} ({res.nit} iterations)")
            lost = band.certify(scale.p(u_best), [q for _, q in obj.band_maxima] + [c.quantity for c in cons],
                                max_peaks, peak_window)  # fmt: skip
            if lost is None:
                break
            messages.append(f"the band at the optimum has {lost}, which tracking had not followed: SLSQP restarted")
            u_start, success = u_best, False
    except PwlReduceError as exc:  # no derivative (or no orbit) at a point tried: the last iterate is the result
        u_best = accepted[-1]
        messages.append(f"stopped: {exc}")
        band.certify(scale.p(u_best), (), max_peaks, peak_window)  # its band evaluated, the tracked peaks replaced
    p_best = scale.p(u_best)
    if not path or any(abs(path[-1][n] - v) > 0 for n, v in zip(names, p_best.tolist())):
        record(u_best)
    obj_rom = obj.value(band, p_best)
    peak_omega = [pk.omega for _, q in obj.band_maxima for pk in _active(band.peaks(q, p_best, max_peaks, peak_window))]
    cons_rom = {c.name: band.value(c.quantity, p_best) for c in cons}
    for c in cons:
        if cons_rom[c.name] > c.limit * (1 + ACTIVE_RTOL) + ACTIVE_RTOL:
            success = False
            messages.append(f"constraint {c.name} violated at the optimum: {cons_rom[c.name]:.8g}")
    at_bounds = [n for n, u in zip(names, u_best.tolist()) if min(u, 1.0 - u) <= ACTIVE_RTOL]
    kkt = None
    try:
        kkt = run.kkt(u_best)
    except PwlReduceError as exc:
        messages.append(f"no KKT residual: {exc}")
    optimum = dict(zip(names, p_best.tolist()))
    obj_full = None
    cons_full = None
    counts = {
        "orbit_solves": band.orbit_solves,
        "sensitivity_solves": band.sensitivity_solves,
        "band_evaluations": band.band_evaluations,
        "parameter_points": band.parameter_points,
    }
    total = band.evaluations
    if verify:
        full = BandObjective(build, eps, fixed, names, grid, "full", order, weights, options, None, source)
        obj_full = obj.value(full, p_best)
        cons_full = {c.name: full.value(c.quantity, p_best) for c in cons}
        counts["full_orbit_solves"] = full.orbit_solves
        counts["full_sensitivity_solves"] = full.sensitivity_solves
        total += full.evaluations
    return DesignResult(
        optimum=optimum,
        objective_rom=obj_rom,
        objective_full=obj_full,
        evaluations=total,
        path=path,
        messages=messages,
        success=success,
        objective=obj.name,
        variant=vname,
        bounds=bounds,
        omega=grid,
        peak_omega=peak_omega,
        constraints_rom=cons_rom,
        constraints_full=cons_full,
        at_bounds=at_bounds,
        kkt_residual=kkt,
        counts=counts,
        seconds=time.perf_counter() - t_start,
    )


def _active(peaks: list[_Peak]) -> list[_Peak]:
    """The peaks as high as the highest to 1e-5 relative (the active ones of the epigraph form)."""
    top = peaks[0].value
    return [pk for pk in peaks if pk.value >= top - 1e-5 * max(abs(top), 1e-12)]


class _Run:
    """SLSQP's functions on x = (u, t_1, …, t_J): the scaled parameters and an epigraph variable
    t_j per band maximum Q_j of the objective, minimising Σ_j w_j t_j + Σ_i w_i I_i(p) (the band
    integrals I_i) subject to t_j ≥ g_j(Ω*_k, p) for the K highest peaks k of each Q_j and the
    constraints."""

    def __init__(self, band: BandObjective, scale: _Scaled, obj: DesignObjective, cons, K: int, window: float):
        self.band, self.scale, self.obj, self.cons, self.K, self.window = band, scale, obj, cons, K, window
        self.P = len(band.names)
        self.maxima = obj.band_maxima
        self.J = len(self.maxima)

    def _p(self, x) -> np.ndarray:
        return self.scale.p(np.clip(np.asarray(x[: self.P], dtype=float), 0.0, 1.0))

    def fun(self, x) -> float:
        p = self._p(x)
        out = sum(w * self.band.value(q, p) for w, q in self.obj.integrals)
        return float(out + sum(w * x[self.P + j] for j, (w, _) in enumerate(self.maxima)))

    def _integral_gradient(self, p) -> np.ndarray:
        """Σ_i w_i ∇I_i (in u) of the objective's band integrals, shape (P,)."""
        g = np.zeros(self.P)
        for w, q in self.obj.integrals:
            g = g + w * self.band.integral_gradient(q, p) * self.scale.width
        return g

    def jac(self, x) -> np.ndarray:
        g = np.zeros(self.P + self.J)
        g[: self.P] = self._integral_gradient(self._p(x))
        g[self.P :] = [w for w, _ in self.maxima]
        return g

    def _rows(self, q: BandQuantity, p, K: int) -> list[tuple[float, float, _Peak | None]]:
        if q.integral:
            return [(1.0, self.band.value(q, p), None)]
        return _padded(self.band.peaks(q, p, K, self.window), K, self.window)

    def _grad(self, q: BandQuantity, factor: float, pk: _Peak | None, p) -> np.ndarray:
        if pk is None:
            return self.band.integral_gradient(q, p) * self.scale.width
        return factor * self.band.gradient(q, pk, p) * self.scale.width

    def con(self, x) -> np.ndarray:
        p = self._p(x)
        out = []
        for j, (_, q) in enumerate(self.maxima):
            out += [x[self.P + j] - v for _, v, _ in self._rows(q, p, self.K)]
        for c in self.cons:
            out += [c.limit - v for _, v, _ in self._rows(c.quantity, p, 1 if c.quantity.integral else self.K)]
        return np.array(out, dtype=float)

    def con_jac(self, x) -> np.ndarray:
        p = self._p(x)
        rows = []
        for j, (_, q) in enumerate(self.maxima):
            e = np.zeros(self.J)
            e[j] = 1.0
            for f, _, pk in self._rows(q, p, self.K):
                rows.append(np.append(-self._grad(q, f, pk, p), e))
        for c in self.cons:
            for f, _, pk in self._rows(c.quantity, p, 1 if c.quantity.integral else self.K):
                rows.append(np.append(-self._grad(c.quantity, f, pk, p), np.zeros(self.J)))
        return np.array(rows, dtype=float).reshape(len(rows), self.P + self.J)

    def constraints(self) -> list[dict]:
        if not self.J and not self.cons:
            return []
        return [{"type": "ineq", "fun": self.con, "jac": self.con_jac}]

    def kkt(self, u) -> float:
        """The KKT residual at u (see :class:`DesignResult`)."""
        p = self.scale.p(u)
        groups = [
            np.array([w * self.band.gradient(q, pk, p) * self.scale.width for pk in _active(self.band.peaks(q, p))])
            for w, q in self.maxima
        ]
        act = []
        for c in self.cons:
            tol = 1e-5 * max(abs(c.limit), 1e-12)
            rows = self._rows(c.quantity, p, 1 if c.quantity.integral else self.K)
            for f, v, pk in rows:
                if v >= c.limit - tol and f == 1.0:
                    act.append(self._grad(c.quantity, f, pk, p))
        return _kkt_residual(groups, self._integral_gradient(p), np.array(act).reshape(-1, self.P), u)


def _kkt_residual(groups: list[np.ndarray], fixed: np.ndarray, act: np.ndarray, u: np.ndarray) -> float:
    """min ‖fixed + Σ_j Σ_k λ_jk G_jk + Σ μ_i act_i − Σ ν_i (±e_i)‖ / (the largest gradient's norm)
    over λ ≥ 0 with Σ_k λ_jk = 1 for each group j (the active peaks' gradients of a band maximum of
    the objective: its subdifferential is their convex hull), μ ≥ 0 (the active constraints) and
    ν ≥ 0 on the bounds that u is at; ``fixed`` (P,) is the smooth part's gradient (the integrals)."""
    P = u.size
    cols = [g for G in groups for g in G]
    cols += list(act)
    for i in range(P):  # the normal cone of the box: at u_i = 0, −∇ may push below: +e_i; at 1: −e_i
        e = np.zeros(P)
        if u[i] <= ACTIVE_RTOL:
            e[i] = -1.0
            cols.append(e)
        elif u[i] >= 1 - ACTIVE_RTOL:
            e[i] = 1.0
            cols.append(e)
    norms = [float(np.linalg.norm(fixed))] + [float(np.max(np.linalg.norm(G, axis=1))) for G in groups if len(G)]
    scale = max(max(norms), 1e-300)
    if not cols:
        return float(np.linalg.norm(fixed) / scale)
    J = len(groups)
    A = np.zeros((P + J, len(cols)))
    A[:P] = np.array(cols).T
    b = np.zeros(P + J)
    b[:P] = -fixed
    k = 0
    for j, G in enumerate(groups):  # Σ_k λ_jk = 1, as rows weighted like the gradients
        A[P + j, k : k + len(G)] = scale
        b[P + j] = scale
        k += len(G)
    _, r = scipy.optimize.nnls(A, b)
    return float(r / scale)


# ------------------------------------------------------------------------------------------------
# the landscape
# ------------------------------------------------------------------------------------------------
def landscape(
    model,
    result: DesignResult,
    n: int = 9,
    eps: float | None = None,
    values: Mapping[str, float] | None = None,
    *,
    system_file=None,
    order=1,
    constraints: Sequence[str | BandConstraint] = (),
    options: ShootingOptions | None = None,
) -> dict:
    """The objective (and the constraints' quantities) of ``result``'s model on a coarse grid over
    its first two parameters (the others at the optimum), or along the one parameter.

    Parameters
    ----------
    model, eps, values, system_file, order, options
        As given to :func:`optimize`.
    result : DesignResult
    n : int
        Grid points per parameter (≥ 2).
    constraints : sequence of str or BandConstraint
        As given to :func:`optimize`.

    Returns
    -------
    dict
        ``axes`` (list of (name, ndarray (n,))), ``objective`` (ndarray (n,) or (n, n), indexed
        [i_first, i_second]), ``constraints`` ({name: (limit, ndarray)}), ``evaluations``.
    """
    if n < 2:
        raise ParameterError("landscape: n must be ≥ 2")
    eps0, build = _builder(model, system_file, "landscape")
    eps = eps0 if eps is None else float(eps)
    if eps is None:
        raise ParameterError("landscape: give 'eps' (the system sets none)")
    names = tuple(result.bounds)
    shown = names[:2]
    fixed = {str(k): float(v) for k, v in dict(values or {}).items()}
    band = BandObjective(
        build, float(eps), fixed, names, result.omega, result.variant, order, None, options, None, (model, system_file)
    )
    obj = parse_objective(result.objective)
    cons = [parse_constraint(c) for c in constraints]
    axes = [(name, np.linspace(*result.bounds[name], n)) for name in shown]
    shape = (n,) * len(shown)
    land_values = np.full(shape, np.nan)
    cvals = {c.name: (c.limit, np.full(shape, np.nan)) for c in cons}
    for idx in np.ndindex(*shape):
        p = dict(result.optimum)
        for (name, ax), i in zip(axes, idx):
            p[name] = float(ax[i])
        x = [p[nm] for nm in names]
        try:
            land_values[idx] = obj.value(band, x)
            for c in cons:
                cvals[c.name][1][idx] = band.value(c.quantity, x)
        except PwlReduceError:
            continue  # left blank (NaN): no orbit there
    return {"axes": axes, "objective": land_values, "constraints": cvals, "evaluations": band.evaluations}


def plot_landscape(result: DesignResult, land: Mapping[str, Any], ax=None):
    """Draw ``land`` (:func:`landscape`) with the optimiser's path and the optimum.

    Parameters
    ----------
    result : DesignResult
    land : dict
        From :func:`landscape`.
    ax : matplotlib Axes, optional

    Returns
    -------
    matplotlib Axes
    """
    import matplotlib.pyplot as plt

    if ax is None:
        _, ax = plt.subplots(figsize=(6.4, 5.0))
    axes = land["axes"]
    path = result.path
    if len(axes) == 2:
        (n1, a1), (n2, a2) = axes
        obj = land["objective"]
        finite = obj[np.isfinite(obj)]
        # levels at quantiles of the values: the valley around the optimum is resolved, not just the corners
        levels = np.unique(np.quantile(finite, np.linspace(0.0, 1.0, 21))) if finite.size else 20
        cs = ax.contourf(a1, a2, obj.T, levels=levels, cmap="viridis")
        ax.figure.colorbar(cs, ax=ax, label=result.objective)
        for cname, (limit, vals) in land["constraints"].items():
            if np.isfinite(vals).sum() >= 4:
                ax.contour(a1, a2, vals.T, levels=[limit], colors="w", linestyles="--")
                ax.plot([], [], "w--", label=f"{cname} (boundary)")
        ax.plot([x[n1] for x in path], [x[n2] for x in path], "o-", color="tab:red", ms=3, label="optimiser path")
        ax.plot([result.optimum[n1]], [result.optimum[n2]], "*", color="tab:orange", ms=14, label="optimum")
        ax.set_xlabel(n1)
        ax.set_ylabel(n2)
    else:
        (n1, a1) = axes[0]
        ax.plot(a1, land["objective"], "-", color="tab:blue", label=result.objective)
        ax.plot([x[n1] for x in path], [x["objective"] for x in path], "o-", color="tab:red", ms=3, label="path")
        ax.plot([result.optimum[n1]], [result.objective_rom], "*", color="tab:orange", ms=14, label="optimum")
        ax.set_xlabel(n1)
        ax.set_ylabel(result.objective)
    ax.legend(loc="best", fontsize=8)
    ax.set_title(f"{result.objective} over Ω ∈ [{result.omega[0]:g}, {result.omega[-1]:g}] ({result.variant})")
    return ax
