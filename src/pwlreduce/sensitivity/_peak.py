"""Sensitivities of a frequency-response curve's peak over a band: its value and its frequency.

For an output o and the period-k orbit at (Ω, p), let g(Ω, p) be the maximum of o over the orbit
(``quantity="peak"``, the FRC as the paper plots it, Fig. 7) or half its peak-to-peak value
(``quantity="amplitude"``).  The band's peak is P(p) = max over Ω ∈ [Ω_a, Ω_b] of g(Ω, p), reached
at Ω*(p).

* **Location.**  g is evaluated on a grid of the band (orbits shot with a continuation's warm
  start), the highest local maxima are refined by Brent's root finder (scipy.optimize.brentq) on
  ∂g/∂Ω = 0, with ∂g/∂Ω the exact fixed-phase derivative of the orbit's extremum
  (:class:`~pwlreduce.sensitivity.OmegaDerivative`, the envelope formula): Ω* to round-off, not
  to the √ε_mach of a maximum located from values.
* **The peak's value.**  At an interior maximum ∂g/∂Ω(Ω*) = 0, so by the envelope theorem

      dP/dp = ∂g/∂p (Ω*, p),

  one :func:`~pwlreduce.sensitivity.orbit_sensitivity` at Ω* (exact given the runtime arrays'
  derivatives: a complex step for a built-in model or a system file, full model or tabled ROM,
  Richardson differences of the arrays otherwise).
* **The peak's frequency.**  By the implicit function theorem on ∂g/∂Ω (Ω*(p), p) = 0,

      dΩ*/dp = −(∂²g/∂Ω∂p) / (∂²g/∂Ω²).

  The two second derivatives are **differences**: Richardson-extrapolated central differences
  in Ω (steps δ, δ/2, δ/4, δ = ``omega_step`` Ω*, error O(δ⁶)) of the exact first derivatives
  ∂g/∂Ω and ∂g/∂p, from orbit sensitivities at Ω* ± δ, Ω* ± δ/2, Ω* ± δ/4.  No difference in p
  is taken.

Where a derivative does not exist it is named in ``not_differentiable`` with the reason and no
number is given:

* the period-k branch has a period doubling (a real Floquet multiplier crosses −1) or a fold
  (+1) inside the band: the FRC's peak may jump to another branch (both derivatives);
* the orbit at the peak grazes a switching surface: a grazing (or nearly grazing) orbit met while
  the peak is located on ∂g/∂Ω = 0 raises :class:`~pwlreduce.errors.NotDifferentiableError` with
  the reason; the orbit at Ω* not differentiable in a parameter flags both names; its switching
  changing within ±δ of Ω* (the FRC is not twice differentiable there) flags the frequency;
* the peak is at a kink of the FRC (the orbit's maximum switches between two local maxima in
  time, ∂g/∂Ω jumps across 0), or two peaks of the band are of equal height (both);
* the peak is at the band's edge: Ω* is the edge, not a stationary point, so dΩ*/dp is not
  defined by the implicit function theorem (dP/dp = ∂g/∂p at the edge is given).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np
import scipy.optimize

from .._util import interval, single_blas
from .._util import richardson as _richardson
from ..errors import ConvergenceError, NotDifferentiableError, ParameterError
from ..periodic import ShootingOptions, shoot
from ._orbit import OMEGA_NAMES, _params, _problem, orbit_sensitivity

__all__ = ["PeakSensitivity", "frc_peak_sensitivity", "frc_peak", "PEAK_QUANTITIES"]

#: the band quantities g(Ω): the output's maximum over the orbit, or half its peak-to-peak value
PEAK_QUANTITIES = ("peak", "amplitude")
#: local maxima of the grid values within this fraction of the highest are refined (the refined
#: values may reorder them)
REFINE_WINDOW = 0.05
#: two refined peaks closer than this (relative) are a tie: the band's peak jumps between them
PEAK_TIE_RTOL = 1e-9
#: |∂g/∂Ω| at the located Ω*, relative to its values at the bracket's ends, above which Ω* is a kink
KINK_RTOL = 1e-6


@dataclass(frozen=True, eq=False)
class PeakSensitivity:
    """The FRC's peak over a band and its derivatives in named parameters.

    Attributes
    ----------
    output : str
    quantity : str
        ``peak`` (g = max over the orbit of the output) or ``amplitude`` (g = (max − min)/2).
    band : (float, float)
    variant : str
    params : tuple of str
    parameter_values : dict of str to float
    values : dict of str to float
        ``<key>_peak`` (P) and ``<key>_peak_omega`` (Ω*), key the output (peak) or
        ``<output>_amplitude``.
    derivatives : dict of str to dict of str to float
        ``derivatives[param][name]``; a name without a derivative is absent.
    not_differentiable : dict of str to str
        The names without a derivative and why.
    partials : dict
        At Ω*: ``g_omega`` (∂g/∂Ω, ≈ 0 at an interior peak), ``g_omega_omega`` (∂²g/∂Ω²),
        ``g_omega_p`` ({param: ∂²g/∂Ω∂p}); those computed.
    grid : ndarray, shape (N,)
    curve : ndarray, shape (N,)
        g on the grid.
    at_edge : bool
        The peak is at the band's edge.
    orbit_solves : int
        Orbit solves and orbit sensitivities, all told.
    notes : tuple of str
    """

    output: str
    quantity: str
    band: tuple[float, float]
    variant: str
    params: tuple[str, ...]
    parameter_values: dict[str, float]
    values: dict[str, float]
    derivatives: dict[str, dict[str, float]]
    not_differentiable: dict[str, str]
    partials: dict = field(default_factory=dict)
    grid: np.ndarray = field(default_factory=lambda: np.zeros(0), repr=False)
    curve: np.ndarray = field(default_factory=lambda: np.zeros(0), repr=False)
    at_edge: bool = False
    orbit_solves: int = 0
    notes: tuple[str, ...] = ()

    @property
    def key(self) -> str:
        return self.output if self.quantity == "peak" else f"{self.output}_amplitude"


class _Band:
    """g(Ω) and its exact derivatives on one model (the orbit sensitivities warm-started)."""

    def __init__(self, model, variant, eps, values, system_file, order, n_periods, options, rel_step, output, quantity):
        self.args = dict(
            variant=variant, eps=eps, values=values, system_file=system_file, order=order, n_periods=n_periods,
            options=options, rel_step=rel_step,
        )  # fmt: skip
        self.model, self.output, self.quantity = model, output, quantity
        self.solves = 0

    def g(self, vals: Mapping[str, float]) -> float:
        o = self.output
        if self.quantity == "peak":
            return float(vals[f"{o}_max"])
        return 0.5 * float(vals[f"{o}_max"] - vals[f"{o}_min"])

    def dg(self, res, p: str) -> float:
        """d g / d p from an orbit sensitivity (NotDifferentiableError with the reason if absent)."""
        o, d, bad = self.output, res.derivatives[p], res.not_differentiable
        names = [f"{o}_max"] if self.quantity == "peak" else [f"{o}_max", f"{o}_min"]
        for nm in names:
            if nm not in d:
                raise NotDifferentiableError(bad.get(nm, f"{nm} has no derivative"))
        if self.quantity == "peak":
            return float(d[names[0]])
        return 0.5 * float(d[names[0]] - d[names[1]])

    def sens(self, omega: float, params: Sequence[str], z0):
        self.solves += 1
        try:
            return orbit_sensitivity(self.model, float(omega), list(params), z0=z0, **self.args)
        except ConvergenceError as exc:
            if "switching is not resolved" not in str(exc):
                raise
            raise NotDifferentiableError(
                f"the orbit at Ω = {omega:.12g} nearly grazes a switching surface (its switching is not resolved to the "
                f"sensitivities' tolerance: {exc})"
            ) from exc


def _locate(bd: _Band, base, grid: np.ndarray, options: ShootingOptions, k: int):
    """Shoot along the grid, flag branch bifurcations, refine the highest local maxima on ∂g/∂Ω = 0.

    Returns (curve, z0s, why_not, peak) with peak = (Ω*, P, z0 there, at_edge, second_best) or None."""
    N = grid.size
    curve = np.empty(N)
    zs: list = []
    det_p, det_m, sig = [], [], []
    z = None
    why: str | None = None
    for i, w in enumerate(grid):
        try:
            orb = shoot(base, float(w), z, n_periods=k, options=options)
        except ConvergenceError:
            orb = shoot(base, float(w), None, n_periods=k, options=options)
        bd.solves += 1
        if bd.output not in orb.output_names:
            raise ParameterError(
                f"frc_peak: unknown output {bd.output!r}; the outputs are {', '.join(orb.output_names)}"
            )
        j = orb.output_names.index(bd.output)
        curve[i] = bd.g({f"{bd.output}_max": orb.maxima[j], f"{bd.output}_min": orb.minima[j]})
        z = orb.z0
        zs.append(orb.z0)
        n = orb.monodromy.shape[0]
        det_p.append(float(np.linalg.det(orb.monodromy + np.eye(n))))
        det_m.append(float(np.linalg.det(orb.monodromy - np.eye(n))))
        sig.append(orb.crossings.sum(axis=1))
        if why is None and orb.least_period != orb.n_periods and k == 1:
            why = f"the orbit at Ω = {w:.6g} is not of least period {k}"
    for i in range(N - 1):
        if why is not None:
            break
        if det_p[i] * det_p[i + 1] < 0:
            why = (
                f"the period-{k} branch has a period doubling between Ω = {grid[i]:.6g} and {grid[i + 1]:.6g}, inside "
                "the band: the FRC's peak may jump to the period-doubled branch there"
            )
        elif det_m[i] * det_m[i + 1] < 0:
            why = (
                f"the period-{k} branch has a fold between Ω = {grid[i]:.6g} and {grid[i + 1]:.6g}, inside the band: "
                "the FRC's peak may jump to another branch there"
            )
    return curve, zs, why, sig


@dataclass
class _Refined:
    """A local maximum of g located on ∂g/∂Ω = 0 (or a band edge where g rises outward).

    ``res`` is the orbit sensitivity at Ω* (in ``omega`` and the ``extra`` parameters of
    :func:`_refine`); ``curvature`` a secant estimate of ∂²g/∂Ω² there (None at an edge);
    ``why`` the reason Ω* is a kink of the FRC, else None."""

    omega: float
    value: float
    z0: np.ndarray
    at_edge: bool
    why: str | None
    res: object
    curvature: float | None


def _refine(bd: _Band, grid, curve, zs, idx: int, extra: Sequence[str] = ()) -> _Refined | None:
    """The local maximum of g at grid index ``idx`` (None if it is not one after all), with the
    derivatives of g in the ``extra`` parameters at Ω* (each step an orbit sensitivity in
    ``omega`` and ``extra``, none repeated at a frequency already evaluated)."""
    N = grid.size
    cache: dict = {}

    def g_omega(w, z0):
        res = cache.get(w)
        if res is None:
            res = cache[w] = bd.sens(w, ["omega", *extra], z0)
        return bd.dg(res, "omega"), res

    def edge(w, res):
        return _Refined(w, bd.g(res.values), res.orbit.z0, True, None, res, None)

    lo_i, hi_i = max(idx - 1, 0), min(idx + 1, N - 1)
    lo, hi = float(grid[lo_i]), float(grid[hi_i])
    if idx == 0:  # the edge first: where g rises outward the maximum is the edge itself
        d_lo, r_lo = g_omega(lo, zs[lo_i])
        if d_lo <= 0:
            return edge(lo, r_lo)
    if idx == N - 1:
        d_hi, r_hi = g_omega(hi, zs[hi_i])
        if d_hi >= 0:
            return edge(hi, r_hi)
    d_lo, _ = g_omega(lo, zs[lo_i])
    d_hi, _ = g_omega(hi, zs[hi_i])
    if idx == 0 and d_lo > 0 and d_hi > 0 or idx == N - 1 and d_lo < 0 and d_hi < 0:
        return None  # (not a local maximum after all)
    if not (d_lo > 0 > d_hi):
        # a grid point on either side: the maximum is in [grid[idx-1], grid[idx]] or [grid[idx], grid[idx+1]]
        d_mid, _ = g_omega(float(grid[idx]), zs[idx])
        if d_lo > 0 > d_mid:
            hi, d_hi = float(grid[idx]), d_mid
        elif d_mid > 0 > d_hi:
            lo, d_lo = float(grid[idx]), d_mid
        else:
            return None
    state = {"z": zs[idx]}

    def f(w):
        d, res = g_omega(w, state["z"])
        state["z"] = res.orbit.z0
        return d

    w = scipy.optimize.brentq(f, lo, hi, xtol=4 * np.finfo(float).eps * hi, rtol=4 * np.finfo(float).eps, maxiter=100)
    d_star, res = g_omega(w, state["z"])
    why = None
    if abs(d_star) > KINK_RTOL * max(abs(d_lo), abs(d_hi)):
        why = (
            f"the peak at Ω = {w:.12g} is a kink of the FRC (∂g/∂Ω jumps from {d_lo:.3g} to {d_hi:.3g} without "
            "vanishing: the orbit's maximum switches between two local maxima in time there)"
        )
    return _Refined(w, bd.g(res.values), res.orbit.z0, False, why, res, _curvature(bd, cache, w))


def _curvature(bd: _Band, cache: Mapping[float, object], w: float) -> float | None:
    """∂²g/∂Ω² at w as the secant of ∂g/∂Ω to the nearest evaluated frequency at least 1e-7 w
    away (a start for tracking the peak; None if there is none)."""
    far = [v for v in cache if abs(v - w) >= 1e-7 * abs(w)]
    if not far:
        return None
    v = min(far, key=lambda v: abs(v - w))
    return (bd.dg(cache[w], "omega") - bd.dg(cache[v], "omega")) / (w - v)


def _peak(bd: _Band, base, band, n_grid, options, k):
    a, b = band
    grid = np.linspace(a, b, int(n_grid))
    curve, zs, why, sig = _locate(bd, base, grid, options, k)
    N = grid.size
    idx = [i for i in range(N) if (i == 0 or curve[i] >= curve[i - 1]) and (i == N - 1 or curve[i] > curve[i + 1])]
    top = float(np.max(curve))
    idx = [i for i in idx if curve[i] >= top - REFINE_WINDOW * abs(top)]
    found = []
    for i in idx:
        got = _refine(bd, grid, curve, zs, i)
        if got is not None:
            found.append(got)
    if not found:
        raise ConvergenceError("frc_peak: no maximum of the FRC found in the band")
    found.sort(key=lambda x: -x.value)
    best = found[0]
    if why is None and best.why is not None:
        why = best.why
    if why is None and len(found) > 1 and found[1].value >= best.value - PEAK_TIE_RTOL * max(abs(best.value), 1e-300):
        why = (
            f"two peaks of the band are of equal height (Ω = {best.omega:.12g} and {found[1].omega:.12g}): the band's "
            "maximum jumps between them"
        )
    return grid, curve, best, why


def _options(options):
    return options or ShootingOptions(tol=1e-12)


def frc_peak(
    model, band, output: str, variant="auto", quantity: str = "peak", eps: float | None = None,
    values: Mapping[str, float] | None = None, *, system_file=None, order=1, n_periods: int = 1,
    n_grid: int = 41, options: ShootingOptions | None = None,
) -> tuple[float, float]:  # fmt: skip
    """The FRC's peak over a band and its frequency, (P, Ω*), located as in
    :func:`frc_peak_sensitivity` (on ∂g/∂Ω = 0, exact), without derivatives.

    Parameters are those of :func:`frc_peak_sensitivity` (without ``params``).

    Returns
    -------
    peak : float
    omega : float
    """
    res = frc_peak_sensitivity(
        model, band, (), output, variant, quantity, eps, values, system_file=system_file, order=order,
        n_periods=n_periods, n_grid=n_grid, options=options,
    )  # fmt: skip
    return res.values[f"{res.key}_peak"], res.values[f"{res.key}_peak_omega"]


def frc_peak_sensitivity(
    model, band, params: str | Sequence[str], output: str, variant="auto", quantity: str = "peak",
    eps: float | None = None, values: Mapping[str, float] | None = None, *, system_file=None, order=1,
    n_periods: int = 1, n_grid: int = 41, options: ShootingOptions | None = None, rel_step: float = 1e-3,
    omega_step: float = 1e-3,
) -> PeakSensitivity:  # fmt: skip
    """Derivatives of an FRC's peak value and peak frequency over a band (see the module docstring).

    Parameters
    ----------
    model : str or callable or (float, callable)
        As :func:`~pwlreduce.sensitivity.orbit_sensitivity`.
    band : (float, float)
        (Ω_a, Ω_b).
    params : str or sequence of str
        The parameters (model parameters, ``eps``); empty for the values only.
    output : str
        The output whose FRC it is (a state, or a ROM's lifted fast variable).
    variant : str or sequence of str
        ``full`` or a continuous ROM.
    quantity : str
        ``peak`` (g = max over the orbit) or ``amplitude`` (g = (max − min)/2).
    eps, values, system_file, order, n_periods, options, rel_step
        As :func:`~pwlreduce.sensitivity.orbit_sensitivity`.
    n_grid : int
        Frequencies of the grid that brackets the peaks (≥ 3).
    omega_step : float
        δ/Ω* of the central differences of the second derivatives in Ω.

    Returns
    -------
    PeakSensitivity
        ``values`` ``<key>_peak`` and ``<key>_peak_omega``; their derivatives per parameter or
        the reason in ``not_differentiable``.

    Raises
    ------
    ParameterError
        For a bad band, output, quantity or parameter.
    NotDifferentiableError
        If an orbit met while the peak is located on ∂g/∂Ω = 0 grazes (or nearly grazes) a
        switching surface: a peak at a grazing.
    ConvergenceError
        If an orbit or the peak is not found.
    """
    a, b = interval("frc_peak", "band", band, ("Ω_a", "Ω_b"))
    if quantity not in PEAK_QUANTITIES:
        raise ParameterError(f"frc_peak: 'quantity' must be one of {', '.join(PEAK_QUANTITIES)}, got {quantity!r}")
    if int(n_grid) < 3:
        raise ParameterError(f"frc_peak: 'n_grid' must be ≥ 3, got {n_grid!r}")
    if not (0 < float(omega_step) < 0.1):
        raise ParameterError(f"frc_peak: 'omega_step' must be in (0, 0.1), got {omega_step!r}")
    names = () if (not isinstance(params, str) and len(params) == 0) else _params(params)
    if any(p in OMEGA_NAMES for p in names):
        raise ParameterError("frc_peak: Ω is the band's variable, not a parameter of the peak")
    options = _options(options)
    k = int(n_periods)
    pb = _problem(model, a, names or ("omega",), variant, eps, values, system_file, order, k, rel_step, "frc_peak")
    bd = _Band(model, variant, pb.eps, pb.values, system_file, order, k, options, rel_step, output, quantity)
    key = output if quantity == "peak" else f"{output}_amplitude"
    vk, wk = f"{key}_peak", f"{key}_peak_omega"
    bad: dict[str, str] = {}
    derivatives: dict[str, dict[str, float]] = {p: {} for p in names}
    partials: dict = {}
    with single_blas():
        try:
            grid, curve, best, why = _peak(bd, pb.base, (a, b), n_grid, options, k)
        except NotDifferentiableError as exc:  # (the orbit near a peak is not differentiable in Ω)
            raise NotDifferentiableError(f"frc_peak: the FRC's peak cannot be located on ∂g/∂Ω = 0: {exc}") from exc
        w_star, P, z_star, at_edge = best.omega, best.value, best.z0, best.at_edge
        values_out = {vk: float(P), wk: float(w_star)}
        if why is not None:
            bad[vk] = bad[wk] = why
        elif names:
            try:
                res = bd.sens(w_star, [*names, "omega"], z_star)
                partials["g_omega"] = bd.dg(res, "omega")
                for p in names:
                    derivatives[p][vk] = bd.dg(res, p)
            except NotDifferentiableError as exc:
                bad[vk] = bad[wk] = f"the orbit at the peak is not differentiable: {exc}"
            if at_edge:
                bad.setdefault(
                    wk,
                    f"the peak is at the band's edge Ω = {w_star:.12g} (∂g/∂Ω = {partials.get('g_omega', math.nan):.3g} "
                    "≠ 0 there): not a stationary point, so the peak frequency has no implicit-function derivative",
                )
            if wk not in bad:
                try:
                    _second(bd, names, w_star, z_star, res, omega_step, partials, derivatives, wk)
                except NotDifferentiableError as exc:
                    bad[wk] = str(exc)
    notes = (
        "peak: located on ∂g/∂Ω = 0 by brentq with ∂g/∂Ω the exact fixed-phase derivative (OmegaDerivative)",
        "peak value: envelope theorem, dP/dp = ∂g/∂p at Ω* (forward sensitivity, exact given the arrays' derivatives)",
        "peak frequency: implicit function theorem, dΩ*/dp = −g_Ωp/g_ΩΩ; g_ΩΩ and g_Ωp are Richardson-extrapolated "
        f"central differences in Ω (δ = {omega_step:g} Ω*, δ/2, δ/4) of the exact ∂g/∂Ω and ∂g/∂p",
    )
    return PeakSensitivity(
        output=output,
        quantity=quantity,
        band=(a, b),
        variant=variant if isinstance(variant, str) else ",".join(variant),
        params=names,
        parameter_values={p: pb.p0[p] for p in names},
        values=values_out,
        derivatives=derivatives,
        not_differentiable=bad,
        partials=partials,
        grid=grid,
        curve=curve,
        at_edge=at_edge,
        orbit_solves=bd.solves,
        notes=notes,
    )


def _second(bd: _Band, names, w_star, z_star, res0, omega_step, partials, derivatives, wk) -> None:
    """g_ΩΩ and g_Ωp at Ω* (Richardson differences of the exact first derivatives) and dΩ*/dp."""
    sig0 = res0.orbit.crossings.sum(axis=1)
    delta = omega_step * w_star
    d_om, d_p = [], []
    for hh in (delta, delta / 2, delta / 4):
        row = []
        for sg in (1, -1):
            r = bd.sens(w_star + sg * hh, [*names, "omega"], z_star)
            if not np.array_equal(r.orbit.crossings.sum(axis=1), sig0):
                raise NotDifferentiableError(
                    f"the orbit's switching changes between Ω* = {w_star:.12g} and {w_star + sg * hh:.12g} (a grazing "
                    "next to the peak): the FRC is not twice differentiable there, so the peak frequency's derivative "
                    "is not given"
                )
            row.append(r)
        d_om.append((bd.dg(row[0], "omega") - bd.dg(row[1], "omega")) / (2 * hh))
        d_p.append(np.array([(bd.dg(row[0], p) - bd.dg(row[1], p)) / (2 * hh) for p in names]))
    g_ww = float(_richardson([np.array(x) for x in d_om]))
    g_wp = _richardson(d_p)
    partials["g_omega_omega"] = g_ww
    partials["g_omega_p"] = {p: float(v) for p, v in zip(names, g_wp)}
    scale = max(abs(x) for x in d_om)
    if not g_ww < -1e-9 * max(scale, 1e-300):
        raise NotDifferentiableError(
            f"the peak at Ω = {w_star:.12g} is degenerate (∂²g/∂Ω² = {g_ww:.3g}, not < 0): the peak frequency's "
            "derivative is not given"
        )
    for p, v in zip(names, g_wp):
        derivatives[p][wk] = float(-v / g_ww)
