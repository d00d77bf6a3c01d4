"""The continuation algorithm: the problem F(z, Ω) = P_Ω(z) − z with its Jacobian (:class:`_Problem`),
and the pseudo-arclength predictor–corrector with the test functions, the location of special
points by bisection and the switching to period-2k branches (:class:`_Continuer`)."""

from __future__ import annotations

import math
from collections import OrderedDict
from dataclasses import dataclass

import numpy as np

from ..periodic import (
    PeriodicOrbit,
    PeriodMap,
    PeriodMapResult,
    eigvals_small,
    likely_converged,
    newton_fixed_point_run,
    orbit_from,
    solve_small,
)
from ._grazing import _GrazeGap
from ._sensitivity import omega_family, period_map_omega_derivative
from .options import ContinuationOptions

_EYES: dict = {}


def _eye(n: int) -> np.ndarray:
    """The identity of size n, read-only and shared."""
    got = _EYES.get(n)
    if got is None:
        got = _EYES[n] = np.eye(n)
        got.setflags(write=False)
    return got


# ------------------------------------------------------------------------------------------------
# the problem: residual and Jacobian
# ------------------------------------------------------------------------------------------------
class _Problem:
    """F(z, Ω) = P_Ω(z) − z for k periods, with period maps cached for a few recent Ω.

    ∂F/∂Ω is computed in closed form from the period map's run where the model allows it
    (:mod:`._sensitivity`: Ω-independent region matrices; at a jump surface the saltation of a
    crossing), else by a forward difference.
    """

    def __init__(self, model, options: ContinuationOptions):
        self.model = model
        self.opt = options
        self._maps: OrderedDict = OrderedDict()
        self.n_flows = 0
        self._derivs = None if model is None else omega_family(model)

    def pmap(self, omega: float) -> PeriodMap:
        pm = self._maps.get(omega)
        if pm is None:
            pm = PeriodMap(self.model.runtime(omega), self.opt.method)
            self._maps[omega] = pm
            if len(self._maps) > 16:
                self._maps.popitem(last=False)
        else:
            self._maps.move_to_end(omega)
        return pm

    def F(self, z, omega, k, jacobian=True):
        self.n_flows += 1
        res = self.pmap(omega).run(z, k, jacobian=jacobian, log_events=0, max_logged_events=1)
        return res.z_end - z, res.Phi

    def run(self, z, omega, k, record=False, extrema=True) -> tuple[np.ndarray, PeriodMapResult]:
        """(F, the run) at (z, Ω) with the Jacobian; with ``record`` also what an orbit needs (the
        period-boundary states, the crossings and, with ``extrema``, the output extrema).  The
        crossings are logged when ∂F/∂Ω can be taken from the run."""
        self.n_flows += 1
        log = None if (record or self._derivs is not None) else 0
        res = self.pmap(omega).run(z, k, jacobian=True, record=k if record else 0, log_events=log, extrema=extrema)
        return res.z_end - z, res

    def F_omega(self, z, omega, k, F0, res: PeriodMapResult | None = None):
        """∂F/∂Ω at (z, Ω): from the run ``res`` there when possible, else a forward difference."""
        if self._derivs is not None and res is not None and hasattr(res.run, "raw_events"):
            derivs = self._derivs(omega)
            w = None if derivs is None else period_map_omega_derivative(self.pmap(omega).rt, res.run, derivs)
            if w is not None:
                return w
        d = self.opt.fd_rel_step * max(1.0, abs(omega))
        F1, _ = self.F(z, omega + d, k, jacobian=False)
        return (F1 - F0) / d

    def orbit(
        self, z, omega, k, res: PeriodMapResult | None = None, extrema=True
    ) -> tuple[PeriodicOrbit, PeriodMapResult]:
        """The orbit through z, from the run ``res`` at z when it has what an orbit needs."""
        if res is None or res.z_periods is None or (extrema and res.maxima is None):
            _, res = self.run(z, omega, k, record=True, extrema=extrema)
        return orbit_from(self.pmap(omega).rt, z, k, res), res


def _roots(coef) -> np.ndarray:
    """``np.roots`` of a short real polynomial (highest power first), its companion matrix's
    eigenvalues by :func:`~pwlreduce.periodic.eigvals_small`."""
    p = np.asarray(coef, dtype=float)
    nz = np.flatnonzero(p)
    if nz.size == 0:
        return np.zeros(0)
    trailing = p.size - 1 - int(nz[-1])
    p = p[int(nz[0]) : int(nz[-1]) + 1]
    if p.size > 1:
        A = np.diag(np.ones(p.size - 2), -1)
        A[0, :] = -p[1:] / p[0]
        r = eigvals_small(A)
    else:
        r = np.zeros(0)
    return np.concatenate([r, np.zeros(trailing, r.dtype)]) if trailing else r


@dataclass
class _Point:
    z: np.ndarray
    omega: float
    orbit: PeriodicOrbit
    tangent: np.ndarray | None  # (n + 1,), unit in the θ-norm
    s: float  # arclength along the branch
    on_grid: bool
    is_step: bool = True
    special: str | None = None
    Fw: np.ndarray | None = None  # ∂F/∂Ω there (when the tangent was computed)
    tested: tuple | None = None  # (half_ref, tangent, orbit, the tests): _Continuer.tests' cache
    grazed: tuple = ()  # a located grazing: the surfaces whose number of crossings changes there


class _Continuer:
    def __init__(self, model, lo, hi, grid, options: ContinuationOptions, bar):
        self.prob = _Problem(model, options)
        self.opt = options
        self.lo, self.hi = float(lo), float(hi)
        self.grid = None if grid is None else np.unique(np.asarray(grid, dtype=float))
        self.bar = bar
        self.half_ref = None  # PD eigenvector of the current period-2k branch
        self._W: dict = {}  # the θ-weights per state dimension
        self.half_max = 0.0

    # -- norms -------------------------------------------------------------------------------
    def W(self, n):
        w = self._W.get(n)
        if w is None:
            w = np.full(n + 1, self.opt.theta / n)
            w[-1] = 1.0 - self.opt.theta
            w.setflags(write=False)
            self._W[n] = w
        return w

    def unit(self, t):
        w = self.W(t.size - 1)
        return t / math.sqrt(float(np.sum(w * t * t)))

    def inner(self, a, b):
        return float(np.sum(self.W(a.size - 1) * a * b))

    def is_grid(self, omega):
        if self.grid is None:
            return False
        i = np.searchsorted(self.grid, omega)
        for j in (i - 1, i):
            if 0 <= j < self.grid.size and abs(self.grid[j] - omega) <= 1e-12 * max(1.0, omega):
                return True
        return False

    # -- tangent -----------------------------------------------------------------------------
    def tangent(self, z, omega, k, Phi, t_prev, F0=None, res=None):
        n = z.size
        if F0 is None:  # ≈ 0, but the difference quotient needs it
            F0, _ = self.prob.F(z, omega, k, jacobian=False)
        Fw = self.prob.F_omega(z, omega, k, F0, res)
        A = np.zeros((n + 1, n + 1))
        A[:n, :n] = Phi - _eye(n)
        A[:n, n] = Fw
        A[n] = self.W(n) * t_prev
        rhs = np.zeros(n + 1)
        rhs[n] = 1.0
        try:
            t = solve_small(A, rhs)
        except np.linalg.LinAlgError:
            t = np.linalg.lstsq(A, rhs, rcond=None)[0]
        return self.unit(t), Fw

    # -- correctors --------------------------------------------------------------------------
    def correct_arclength(self, z0, om0, k, tau, u_base, ds, Fw0=None, far_ok=False, extrema=True):
        """Newton on F = 0, ⟨τ, u − u_base⟩ = ds from the predictor (z0, om0).

        With ``Fw0`` (∂F/∂Ω at a nearby point, e.g. the base point's) the Ω-column of the
        Jacobian starts from it and is updated by secants, F(u⁺) − F(u) − (Φ⁺ − I)Δz = ∂F/∂Ω ΔΩ +
        O(|Δu|²), instead of a forward difference per iteration: every forward difference costs a
        model build at Ω + δ, which dominates the cost for reduced models.  The z-block is exact.

        The evaluation that will probably be the converged one also records what the orbit there
        needs (:meth:`_Problem.run`); returns (z, Ω, Φ, iterations, that run) or None.
        """
        opt = self.opt
        n = z0.size
        z, om = z0.copy(), float(om0)
        wt = self.W(n) * tau
        Fw = None if Fw0 is None else np.array(Fw0, dtype=float)
        F_prev = None
        du = None
        # without extrema the orbit's extra data (period-boundary states) cost nothing: always
        final, f_prev = not extrema, np.nan
        for it in range(1, opt.max_newton + 1):
            if not (self.lo - 0.5 * (self.hi - self.lo) - 1 < om) or om <= 0:
                return None
            F, res = self.prob.run(z, om, k, record=final, extrema=extrema)
            Phi = res.Phi
            N = float(np.dot(wt[:n], z - u_base[:n]) + wt[n] * (om - u_base[n]) - ds)
            fn = float(np.abs(F).max())
            if not math.isfinite(fn):
                return None
            if fn <= opt.tol * max(1.0, float(np.abs(z).max())) and abs(N) <= 1e-9 * max(ds, 1e-12) + 1e-14:
                du = np.concatenate([z - z0, [om - om0]])
                if not far_ok and math.sqrt(self.inner(du, du)) > 0.5 * max(ds, 1e-12) + 1e-12:
                    return None  # converged far from the predictor: possibly another branch
                return z, om, Phi, it - 1, res
            if Fw0 is not None and F_prev is not None and abs(du[n]) > 1e-7 * max(1.0, abs(om)):
                Fw = (F - F_prev - (Phi - _eye(n)) @ du[:n]) / du[n]
            if Fw0 is None or Fw is None or it > 4:
                Fw = self.prob.F_omega(z, om, k, F, res)
            F_prev = F
            J = np.empty((n + 1, n + 1))  # [[Φ − I, ∂F/∂Ω], [wτ]], every entry set
            np.subtract(Phi, _eye(n), out=J[:n, :n])
            J[:n, n] = Fw
            J[n] = wt
            rhs = np.empty(n + 1)
            np.negative(F, out=rhs[:n])
            rhs[n] = -N
            try:
                du = solve_small(J, rhs)
            except np.linalg.LinAlgError:
                return None
            z = z + du[:n]
            om = om + float(du[n])
            if om <= 0:
                return None
            final = not extrema or likely_converged(fn, f_prev, opt.tol * max(1.0, float(np.abs(z).max())))
            f_prev = fn
        return None

    def correct_fixed(self, z0, om, k):
        """Newton at fixed Ω; returns (z, iterations, the run at z) or None."""

        def evaluate(z, final):
            return self.prob.run(z, om, k, record=final)[1]

        z, fn, it, ok, res = newton_fixed_point_run(
            self.prob.pmap(om), z0, k, self.opt.tol, self.opt.max_newton, evaluate
        )
        if not ok:
            return None
        return z, it, res

    # -- points ------------------------------------------------------------------------------
    def make_point(self, z, om, k, t_prev, s, is_step=True, with_tangent=True, res=None, extrema=True):
        """A point with its orbit (from ``res``, the run at z, when it has what the orbit needs)."""
        orb, res = self.prob.orbit(z, om, k, res, extrema)
        F0 = orb.z_periods[-1] - np.asarray(z, float)
        tan, Fw = self.tangent(z, om, k, orb.monodromy, t_prev, F0, res) if with_tangent else (None, None)
        return _Point(z=z, omega=om, orbit=orb, tangent=tan, s=s, on_grid=self.is_grid(om), is_step=is_step, Fw=Fw)

    # -- tests -------------------------------------------------------------------------------
    def tests(self, p: _Point):
        """Test functions: continuous values (fold, pd, bp, half) or discrete signatures (ns, grazing
        of the elements' surfaces, internal: of a reduced model's internal surfaces);
        kept on the point while its orbit, its tangent and the branch's half reference stay the same."""
        got = p.tested
        if got is not None and got[0] is self.half_ref and got[1] is p.tangent and got[2] is p.orbit:
            return got[3]
        out = self._tests(p)
        p.tested = (self.half_ref, p.tangent, p.orbit, out)
        return out

    def element_mask(self, omega: float) -> np.ndarray | None:
        """Which surfaces of the runtime form at Ω are a system element's (PWAModel.surface_elements);
        None without a model (every surface counts as an element's)."""
        model = self.prob.model
        return None if model is None else model.runtime(omega).element_surfaces

    def _tests(self, p: _Point):
        mu = p.orbit.multipliers
        n = mu.size
        Phi = p.orbit.monodromy
        pd = float(np.linalg.det(Phi + _eye(n)))
        bp = float(np.linalg.det(Phi - _eye(n)))
        cplx = np.abs(mu.imag) > 1e-9 * np.maximum(np.abs(mu), 1e-300)
        ns = (int(np.sum(cplx & (np.abs(mu) > 1.0))), int(np.sum(np.abs(mu) > 1.0)))
        fold = float(p.tangent[-1]) if p.tangent is not None else np.nan
        counts = p.orbit.crossings.sum(axis=1).astype(int)
        elem = self.element_mask(p.omega)
        if elem is None or elem.shape != counts.shape:  # (surfaces changed with Ω: every one counts)
            elem = np.ones(counts.shape, dtype=bool)
        # crossings per surface of the system's elements, and of the ROM's internal surfaces (the
        # others' counts zeroed, so that a change of one kind is located on a surface of that kind)
        sig = tuple(int(c) if e else 0 for c, e in zip(counts, elem))
        internal = tuple(0 if e else int(c) for c, e in zip(counts, elem))
        half = np.nan
        if self.half_ref is not None and p.orbit.z_periods is not None:
            k = p.orbit.n_periods
            half = float(np.dot(self.half_ref, p.z - p.orbit.z_periods[k // 2]))
        return {"fold": fold, "pd": pd, "bp": bp, "ns": ns, "grazing": sig, "internal": internal, "half": half}

    @staticmethod
    def _flip(x, y):
        return math.isfinite(x) and math.isfinite(y) and x != 0 and y != 0 and (x > 0) != (y > 0)

    def changes(self, a: _Point, b: _Point):
        ta, tb = self.tests(a), self.tests(b)
        out = []
        fold = self._flip(ta["fold"], tb["fold"])
        if fold:
            out.append("fold")
        if self._flip(ta["pd"], tb["pd"]):
            out.append("pd")
        if self._flip(ta["bp"], tb["bp"]) and not fold:
            out.append("bp")
        if ta["ns"][0] != tb["ns"][0] and ta["ns"][1] != tb["ns"][1]:
            out.append("ns")
        if ta["grazing"] != tb["grazing"]:
            out.append("grazing")
        if ta["internal"] != tb["internal"]:
            out.append("internal")
        if self._flip(ta["half"], tb["half"]):
            # the period-2k orbit passes through a period-k one (a period doubling of the parent)
            assert a.orbit.z_periods is not None  # orbits are evaluated with their period marks
            za = a.z - a.orbit.z_periods[a.orbit.n_periods // 2]
            if np.abs(za).max() <= 0.25 * self.half_max:
                out.append("half")
        return out, ta

    def locate(self, a: _Point, b: _Point, kind: str, k: int, ta: dict):
        """Locate the point between two steps where test ``kind`` changes (Illinois / bisection in arclength)."""
        opt = self.opt
        u_a = np.concatenate([a.z, [a.omega]])
        u_b = np.concatenate([b.z, [b.omega]])
        tau = a.tangent
        total = self.inner(tau, u_b - u_a)
        if total <= 0:
            return _Point(b.z, b.omega, b.orbit, b.tangent, b.s, False, False, kind)
        continuous = kind in ("fold", "pd", "bp", "half")
        lo, hi = 0.0, total
        # the test values drive the Illinois steps of the continuous tests only (unused otherwise)
        f_lo, f_hi = (ta[kind], self.tests(b)[kind]) if continuous else (np.nan, np.nan)
        best = None
        side = 0
        # the converged points at the bracket ends: the predictor interpolates between them (a
        # point on the hyperplane ⟨τ, u − u_a⟩ = mid, closer to the branch as the bracket shrinks)
        u_lo, u_hi = u_a, u_b
        graze = _GrazeGap(ta[kind], self.tests(b)[kind], k) if kind in ("grazing", "internal") else None
        widths = [hi - lo]
        tol = opt.internal_tol if kind == "internal" else opt.bisection_tol
        for _ in range(opt.max_bisection):
            if hi - lo <= tol:
                break
            mid = 0.5 * (lo + hi)
            if (
                continuous
                and math.isfinite(f_lo)
                and math.isfinite(f_hi)
                and f_hi != f_lo
                and (len(widths) < 3 or widths[-1] <= 0.5 * widths[-3])
            ):
                # Illinois (a bisection step whenever two steps did not halve the bracket); a root
                # estimate close to an end is kept a quarter of the tolerance inside, so that the
                # bracket closes at the tolerance instead of by halvings
                mid = hi - f_hi * (hi - lo) / (f_hi - f_lo)
                margin = min(0.25 * opt.bisection_tol, 0.01 * (hi - lo))
                if not lo < mid < hi:
                    mid = 0.5 * (lo + hi)
                mid = min(max(mid, lo + margin), hi - margin)
            elif graze is not None and (len(widths) < 3 or widths[-1] <= 0.5 * widths[-3]):
                # (a bisection step whenever two secant steps did not halve the bracket)
                mid = graze.next(side, 0.5 * tol, mid)
                if not lo < mid < hi:
                    mid = 0.5 * (lo + hi)
            up = u_lo + ((mid - lo) / (hi - lo)) * (u_hi - u_lo)
            c = self.correct_arclength(
                up[:-1], up[-1], k, tau, u_a, mid, a.Fw if self.opt.secant_omega else None, extrema=False
            )
            if c is None:
                break
            z, om, Phi, _, res = c
            # the iterates need only the tests: no extrema (the located point gets them below)
            p = self.make_point(z, om, k, tau, a.s + mid, False, kind == "fold", res, extrema=False)
            v = self.tests(p)[kind]
            same = (v == ta[kind]) if not continuous else not self._flip(v, ta[kind])
            if graze is not None:
                graze.add(mid, res, same)
            u_mid = np.concatenate([z, [om]])
            if same:
                u_lo = u_mid
                lo, f_lo = mid, v
                if side == -1 and continuous:
                    f_hi *= 0.5
                side = -1
            else:
                u_hi = u_mid
                hi, f_hi = mid, v
                best = p
                if side == 1 and continuous:
                    f_lo *= 0.5
                side = 1
            widths.append(hi - lo)
            if continuous and v == 0:
                break
        if best is None:
            best = _Point(b.z, b.omega, b.orbit, b.tangent, b.s, False, False)
        else:
            best.orbit, _ = self.prob.orbit(best.z, best.omega, k)  # with the extrema
            if best.tangent is None:
                best.tangent = a.tangent
        if not continuous:  # the surfaces whose crossings change there (grazing, internal)
            after = self.tests(best)[kind]
            best.grazed = tuple(j for j, (x, y) in enumerate(zip(ta[kind], after)) if x != y)
        best.special = kind
        best.is_step = False
        best.on_grid = False
        return best

    # -- one branch --------------------------------------------------------------------------
    def run_branch(self, first: _Point, k: int, bid: int, max_steps: int, half_ref=None):
        """Continue from ``first`` (with its tangent); returns (points, specials, end_reason).

        ``half_ref`` (a period-2k branch started at a period doubling): the −1 eigenvector there;
        the branch ends where the orbit passes through a period-k orbit again.
        """
        opt = self.opt
        self.half_ref = half_ref
        self.half_max = 0.0
        if half_ref is not None:
            assert first.orbit.z_periods is not None  # orbits are evaluated with their period marks
            self.half_max = float(np.abs(first.z - first.orbit.z_periods[k // 2]).max())
        pts = [first]
        specials = []
        ds = opt.ds
        last = first
        prev: _Point | None = None  # the step before ``last``: the predictors' curvature
        n = first.z.size
        reason = "max_steps"
        for _ in range(max_steps):
            tau = last.tangent
            assert tau is not None  # every step point carries its tangent
            u = np.concatenate([last.z, [last.omega]])
            frac = (1.0 - opt.theta) * tau[-1] ** 2
            new = None
            inserted: list[_Point] = []
            direction = 1.0 if tau[-1] > 0 else -1.0
            # a boundary or a grid frequency ahead in natural mode
            target = None
            if frac >= opt.natural_fraction:
                om_reach = last.omega + ds * tau[-1]
                cands = []
                if self.grid is not None:
                    if direction > 0:
                        j = np.searchsorted(self.grid, last.omega * (1 + 1e-12) + 1e-14, side="left")
                        if j < self.grid.size:
                            cands.append(self.grid[j])
                    else:
                        j = np.searchsorted(self.grid, last.omega * (1 - 1e-12) - 1e-14, side="right") - 1
                        if j >= 0:
                            cands.append(self.grid[j])
                cands.append(self.hi if direction > 0 else self.lo)
                cands = [c for c in cands if (c - last.omega) * direction > 1e-14]
                if cands:
                    g = min(cands, key=lambda c: abs(c - last.omega))
                    if (g - om_reach) * direction <= 1e-12:
                        target = g
            if target is not None:
                dz = tau[:n] / tau[-1] * (target - last.omega)
                if prev is not None and (prev.omega - last.omega) * (target - last.omega) < 0:
                    # quadratic in Ω through the previous step: z(Ω) ≈ z₁ + z'ΔΩ + c ΔΩ²
                    h0 = prev.omega - last.omega
                    dz = dz + (prev.z - last.z - tau[:n] / tau[-1] * h0) * ((target - last.omega) / h0) ** 2
                c = self.correct_fixed(last.z + dz, target, k)
                if c is not None:
                    z, it, res = c
                    uz = np.concatenate([z, [target]])
                    s_new = last.s + math.sqrt(max(self.inner(uz - u, uz - u), 0.0))
                    new = self.make_point(z, target, k, tau, s_new, res=res)
                    new_it = it
                    # keep ds near the length of the steps actually taken
                    ds = min(ds, max(2.0 * (s_new - last.s), opt.ds_min))
            if new is None:
                up = u + ds * tau
                if prev is not None:
                    # quadratic through the previous step in σ = ⟨τ, u' − u⟩, on the hyperplane of
                    # the corrector: u(σ) ≈ u + στ + cσ² with c ⟂ τ
                    u0 = np.concatenate([prev.z, [prev.omega]])
                    sig0 = self.inner(tau, u0 - u)
                    if sig0 < -1e-3 * ds:
                        up = up + (u0 - u - sig0 * tau) * (ds / sig0) ** 2
                ds_try = ds
                c = self.correct_arclength(up[:n], up[n], k, tau, u, ds_try, last.Fw if self.opt.secant_omega else None)
                if c is None:
                    ds *= 0.5
                    if ds < opt.ds_min:
                        reason = "corrector failed (ds < ds_min)"
                        break
                    continue
                z, om, Phi, new_it, res = c
                new = self.make_point(z, om, k, tau, last.s + ds_try, res=res)
            # step acceptance: angle between tangents
            cosang = self.inner(tau, new.tangent)
            if cosang < math.cos(opt.max_angle) and ds > 2 * opt.ds_min:
                if cosang < 0:
                    # the tangent flipped: keep orientation along the step
                    new.tangent = -new.tangent
                    cosang = -cosang
                if cosang < math.cos(opt.max_angle):
                    ds = max(0.5 * ds, opt.ds_min)
                    continue
            # grid points passed by an arclength step
            if self.grid is not None and not new.on_grid:
                inserted = self.insert_grid(last, new, k)
            # special points
            kinds: list[str]
            ta: dict = {}
            if opt.detect_bifurcations or half_ref is not None:
                kinds, ta = self.changes(last, new)
            else:
                kinds = []
            if not opt.detect_bifurcations:
                kinds = [kd for kd in kinds if kd == "half"]
            if "half" in kinds and "fold" in kinds:
                # a period-2k branch runs into a period doubling of the period-k orbit as into a
                # pitchfork: Ω turns back there, so the fold test locates it robustly
                kinds.remove("half")
                kinds[kinds.index("fold")] = "fold+half"
            for kind in kinds:
                sp = self.locate(last, new, "fold" if kind == "fold+half" else kind, k, ta)
                if kind == "fold+half":
                    sp.special = "half"
                inserted.append(sp)
                specials.append(sp)
            inserted.sort(key=lambda p: p.s)
            pts.extend(inserted)
            pts.append(new)
            prev, last = last, new
            self.bar.advance(
                0,
                description=f"continuation: branch {bid} (k={k}) Ω = {new.omega:.4f}",
                completed=max(0.0, min(self.hi, new.omega) - self.lo),
            )
            # adapt the step
            if new_it <= 2:
                ds = min(ds * 1.5, opt.ds_max)
            elif new_it >= 5:
                ds = max(ds * 0.6, opt.ds_min)
            # stops
            if half_ref is not None:
                self.half_max = max(self.half_max, float(np.abs(new.z - new.orbit.z_periods[k // 2]).max()))
                ends = [p for p in inserted if p.special == "half"]
                if ends:
                    # end the branch at the period-k orbit it meets (drop what lies beyond)
                    e = ends[0]
                    e.special = "bp"
                    keep = [p for p in pts if p.s <= e.s]
                    pts[:] = keep
                    specials[:] = [sp for sp in specials if sp.s <= e.s]
                    reason = "met a period-k/2 orbit (period doubling of the parent)"
                    break
                if new.orbit.least_period < k:
                    reason = "collapsed onto a period-k/2 orbit"
                    break
            if new.omega >= self.hi * (1 - 1e-12) - 1e-14 and new.tangent[-1] > 0:
                reason = "reached the upper end of the range"
                break
            if new.omega <= self.lo * (1 + 1e-12) + 1e-14 and new.tangent[-1] < 0:
                reason = "reached the lower end of the range"
                break
            if new.omega > self.hi or new.omega < self.lo:
                # an arclength step overshot the range: end exactly on its boundary instead
                edge = self.hi if new.omega > self.hi else self.lo
                prev = pts[-2] if len(pts) >= 2 else last
                f = (edge - prev.omega) / (new.omega - prev.omega) if new.omega != prev.omega else 1.0
                guess = prev.z + min(max(f, 0.0), 1.0) * (new.z - prev.z)
                end_name = "reached the " + ("upper" if edge == self.hi else "lower") + " end of the range"
                if any(p.omega == edge for p in inserted):
                    pts.pop()  # the boundary was a grid frequency, already solved
                    reason = end_name
                    break
                c = self.correct_fixed(guess, edge, k)
                if c is not None:
                    pts.pop()
                    pts.append(
                        self.make_point(
                            c[0],
                            edge,
                            k,
                            prev.tangent if prev.tangent is not None else tau,
                            prev.s + f * (new.s - prev.s),
                            res=c[2],
                        )
                    )
                    reason = end_name
                else:
                    reason = "left the range"
                break
        return pts, specials, reason

    def insert_grid(self, a: _Point, b: _Point, k: int):
        """Solve exactly at every grid frequency strictly between two consecutive steps."""
        lo, hi = sorted((a.omega, b.omega))
        assert self.grid is not None and a.tangent is not None and b.tangent is not None  # grid steps only
        gs = self.grid[(self.grid > lo * (1 + 1e-12) + 1e-14) & (self.grid < hi * (1 - 1e-12) - 1e-14)]
        out: list[_Point] = []
        if gs.size == 0:
            return out
        ua = np.concatenate([a.z, [a.omega]])
        ub = np.concatenate([b.z, [b.omega]])
        L = b.s - a.s
        ta, tb = a.tangent * L, b.tangent * L  # derivatives w.r.t. the normalized parameter

        # cubic Hermite in σ ∈ [0, 1]
        def herm(sig):
            h00 = 2 * sig**3 - 3 * sig**2 + 1
            h10 = sig**3 - 2 * sig**2 + sig
            h01 = -2 * sig**3 + 3 * sig**2
            h11 = sig**3 - sig**2
            return h00 * ua + h10 * ta + h01 * ub + h11 * tb

        # Ω(σ) as a cubic polynomial
        c3 = 2 * ua[-1] + ta[-1] - 2 * ub[-1] + tb[-1]
        c2 = -3 * ua[-1] - 2 * ta[-1] + 3 * ub[-1] - tb[-1]
        c1 = ta[-1]
        c0 = ua[-1]
        for g in gs:
            roots = _roots([c3, c2, c1, c0 - g]) if abs(c3) > 0 else _roots([c2, c1, c0 - g])
            sigs = sorted(float(r.real) for r in roots if abs(r.imag) < 1e-9 and -1e-9 <= r.real <= 1 + 1e-9)
            if not sigs:
                sigs = [(g - a.omega) / (b.omega - a.omega)]
            for sg in sigs:
                guess = herm(min(max(sg, 0.0), 1.0))
                c = self.correct_fixed(guess[:-1], float(g), k)
                if c is None:
                    continue
                z, _, res = c
                if any(np.abs(p.z - z).max() <= 1e-8 * max(1.0, np.abs(z).max()) and p.omega == g for p in out):
                    continue
                p = self.make_point(z, float(g), k, a.tangent, a.s + sg * L, is_step=False, with_tangent=False, res=res)
                out.append(p)
        return out

    # -- branch switching at a period doubling ----------------------------------------------
    def switch_pd(self, sp: _Point, k: int):
        """The first point of the period-2k branch at a period doubling, with its tangent."""
        opt = self.opt
        n = sp.z.size
        mu, V = np.linalg.eig(sp.orbit.monodromy)
        i = int(np.argmin(np.abs(mu + 1.0)))
        v = np.real(V[:, i])
        v = v / np.linalg.norm(v)
        t0 = np.concatenate([v, [0.0]])
        tp = sp.tangent
        t0 = t0 - self.inner(t0, tp) / self.inner(tp, tp) * tp
        t0 = self.unit(t0)
        u0 = np.concatenate([sp.z, [sp.omega]])
        k2 = 2 * k
        scale = max(1.0, float(np.abs(sp.z).max()))
        for attempt in range(5):
            ds = opt.pd_amplitude * scale * (4.0**attempt) * math.sqrt(opt.theta / n)
            up = u0 + ds * t0
            # (far_ok: at a nonsmooth period doubling Ω may move like the amplitude, not its square)
            c = self.correct_arclength(up[:n], up[n], k2, t0, u0, ds, far_ok=True)
            if c is None:
                continue
            z, om, Phi, _, res = c
            p = self.make_point(z, om, k2, t0, ds, res=res)
            if p.orbit.least_period == k2:
                return p, v
        return None, v
