"""Parameter sensitivities of a sliding orbit of a model with jump surfaces (the discontinuous ROM).

The orbit is the Filippov layer's run over [0, kT]: region phases (the runtime model's regions)
and sliding phases on a jump surface j, where the state follows the Filippov field
F = f⁻ + α (f⁺ − f⁻), α = σ⁻/(σ⁻ − σ⁺).  For a jump of constant direction d on the surface (the
paper's ROMs; :mod:`pwlreduce.engine._sliding`) F is affine, F = M_F z + N_F φ with

    M_F = P M⁻,   N_F = P N⁻ − d (S_phi[j] ΩΛ) / (S_z[j]·d),   P = I − d S_z[j]ᵀ / (S_z[j]·d),

and, F and this affine field being equal wherever s_j = 0 for every p, the sensitivity s = ∂z/∂p
(which keeps S_z[j] s + ∂s_j/∂p = 0 along the sliding motion) obeys

    ṡ = M_F s + M_F' z + N_F' φ,

the per-region system of :mod:`._orbit` with (M_F, N_F) as the region's arrays: one Van Loan
exponential per phase segment.  M_F', N_F' are the derivatives of the formula above taken through
the runtime arrays' derivatives (a complex step of the formula at the complex build, d chosen as
a column of [M⁺ − M⁻, N⁺ − N⁻] W for a fixed basis W of the surface's kernel: rational, so
analytic; or the Richardson differences of the rebuilt models).

At the boundaries:

* a crossing of a surface (region to region): the saltation of :class:`._orbit._Saltation` (none
  on a continuous surface);
* a sliding entry on j at τ from region r: τ' = −(S_z[j] s⁻ + ∂s_j/∂p)/ṡ⁻_j and
  s⁺ = s⁻ + (F − f_r)(−τ') = S s⁻ + (F − f_r) ∂s_j/∂p / ṡ⁻_j, S = I + (F − f_r) S_z[j]ᵀ / ṡ⁻_j (the
  Filippov layer's Jacobian there);
* a sliding exit into the side ρ (σ_ρ = S_z[j] f_ρ + S_phi[j] ΩΛφ reaches 0, F = f_ρ there): s is
  continuous (the saltation is I, and so is its derivative: F − f_ρ = α(f⁺ − f⁻) vanishes along
  the orbit), the exit time moves by τ' = −(∇σ_ρ · s + ∂σ_ρ/∂p)/σ̇_ρ.

The outputs' lift along a sliding phase is the Filippov-weighted (1 − α) lift⁻ + α lift⁺,
rational in (z, t); its extrema are located by Brent on the rate (a complex step of the lift in
time), and their derivatives (the envelope formula, the time by the implicit function theorem)
are complex steps of the lift and its rate along (s, p).  An extremum at a sliding entry (where
the weighted lift jumps) is a one-sided limit, differentiated along the entry (dt*/dp = τ').

A sliding phase through t = 0 starts on the surface: the entry saltation at t = 0 (τ' = 0).  Ω is a
parameter at fixed phase (:class:`._orbit.OmegaDerivative`): the sliding field of the θ-form.

Not covered (DiscontinuousSensitivityError): a sliding field of non-constant jump direction (the
general nonlinear sliding ODE), a repulsive sliding point, a keyed region selector.  A crossing
of another surface k during a sliding motion is a boundary with the saltation on s_k between the
sliding fields (or into the region the motion leaves to), as the Filippov layer's Jacobian.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import scipy.linalg
import scipy.optimize

from .._util import richardson as _richardson
from ..engine._sliding import affine_sliding_field
from ..engine.filippov import FilippovRun, run_filippov
from ..errors import ConvergenceError, DiscontinuousSensitivityError
from ..runtime.form import PWAModel

#: samples per forcing period of the extrema's search on a sliding orbit
SAMPLES_PER_PERIOD = 400
#: the complex step of the lift's functions (relative to the scale of its argument)
CS = 1e-30


def refuse(who: str, why: str) -> DiscontinuousSensitivityError:
    return DiscontinuousSensitivityError(f"{who}: sliding orbit: {why}; its sensitivities are not implemented")


# ------------------------------------------------------------------------------------------------
# the affine sliding field and its derivatives
# ------------------------------------------------------------------------------------------------
def field_choice(Mm, Mp, Nm, Np, a, b) -> tuple[int, int]:
    """(m, k): the pivot of the surface's row [S_z, S_phi] and the column of the jump restricted to
    the kernel that gives d (decided on real parts, once, at the base values)."""
    St = np.concatenate([a, b]).real
    m = int(np.argmax(np.abs(St)))
    J = np.hstack([Mp - Mm, Np - Nm]).real
    cols = J - np.outer(J[:, m], St / St[m])
    return m, int(np.argmax(np.linalg.norm(cols, axis=0)))


def sliding_field(Mm, Mp, Nm, Np, a, b, Lam, choice) -> tuple[np.ndarray, np.ndarray]:
    """(M_F, N_F) of the affine sliding field (see the module docstring); complex-analytic."""
    m, k = choice
    St = np.concatenate([a, b])
    J = np.hstack([Mp - Mm, Np - Nm])
    d = J[:, k] - J[:, m] * (St[k] / St[m])
    return affine_sliding_field(d, Mm, Nm, a, b, Lam)


def field_derivatives(rt: PWAModel, derivs, kinds, j: int, rm: int, rp: int, choice, who: str):
    """[(M_F', N_F')] per parameter, through the runtime arrays' derivatives ``derivs`` of the
    kinds ``kinds`` ("complex", "richardson" or "omega", as :func:`._orbit.array_derivative`
    made them)."""
    Lam = rt.Lambda
    out = []
    w0 = rt.omega
    for dv, kind in zip(derivs, kinds):

        def at(form, kind=kind):
            if kind == "omega":
                # Ω at fixed phase θ = Ωt (OmegaDerivative): the field in θ is
                # (M_F, N_F)(M/Ω, N/Ω, Λ/Ω) = (M_F, N_F)/Ω (degree 1) with Λ/Ω fixed; its derivative
                # times Ω is the fixed-phase (M_F', N_F') of the t-form's convention
                w = form.omega
                MF, NF = sliding_field(form.M[rm] / w, form.M[rp] / w, form.N[rm] / w, form.N[rp] / w, form.S_z[j],
                                       form.S_phi[j], Lam / w0, choice)  # fmt: skip
                return MF * w0, NF * w0
            return sliding_field(form.M[rm], form.M[rp], form.N[rm], form.N[rp], form.S_z[j], form.S_phi[j], Lam,
                                 choice)  # fmt: skip

        if kind == "complex":
            MF, NF = at(dv.forms[0, 1])
            out.append((np.imag(MF) / dv._h, np.imag(NF) / dv._h))
        else:
            dm, dn = [], []
            for lv, hh in enumerate(dv.steps):
                up, dn_ = at(dv.forms[lv, 1]), at(dv.forms[lv, -1])
                dm.append((up[0] - dn_[0]) / (2 * hh))
                dn.append((up[1] - dn_[1]) / (2 * hh))
            out.append((_richardson(dm), _richardson(dn)))
    return out


# ------------------------------------------------------------------------------------------------
# the orbit's segments
# ------------------------------------------------------------------------------------------------
@dataclass
class _Seg:
    t0: float
    t1: float
    kind: str  # "region" or "slide"
    r: int  # the region (-1 sliding)
    z0: np.ndarray
    M: np.ndarray
    N: np.ndarray
    dM: list  # per parameter
    dN: list
    # sliding: the surface, its two regions
    j: int = -1
    rm: int = -1
    rp: int = -1


@dataclass
class _Boundary:
    """Between segment i and i + 1 at t: "cross" (surface j, region to region), "entry" (region
    to sliding on j) or "exit" (sliding on j to region ``r_after``)."""

    kind: str
    t: float
    j: int
    S: np.ndarray | None = None
    c: np.ndarray | None = None  # (n, P)
    rate: float = math.nan
    jump: np.ndarray | None = None  # f_after − f_before


def phi_c(rt: PWAModel, t) -> np.ndarray:
    """φ(t) for a real or complex time (the basis of :meth:`PWAModel.phi`)."""
    out = [np.ones_like(t * 1.0)]
    for h in range(1, rt.n_harmonics + 1):
        out += [np.cos(h * rt.omega * t), np.sin(h * rt.omega * t)]
    return np.array(out)


class SlidingOrbit:
    """The sliding orbit's segments, the sensitivities along them, the extrema and their
    derivatives, and the monodromy's derivative (see the module docstring)."""

    def __init__(self, rt: PWAModel, T: float, z0: np.ndarray, options, k: int, who: str, derivs=(), kinds=()):
        self.rt, self.T, self.who = rt, T, who
        self.derivs = list(derivs)
        max_events = options.max_events_per_period * k
        fr: FilippovRun = run_filippov(rt, 0.0, T, np.asarray(z0, float), options.method, max_events, False, True,
                                       who, extrema_from=0.0)  # fmt: skip
        self.fr = fr
        if rt.selector.keyed:
            raise refuse(who, "a keyed region selector")
        P = len(self.derivs)
        n = rt.n_states
        self.rows = [dv.rows(0, rt.n_regions) for dv in self.derivs]
        segs: list[_Seg] = []
        fields: dict = {}
        for ph in fr.phases:
            if ph.kind == "region":
                run = ph.run
                assert run is not None  # (recorded)
                st = np.append(np.asarray(run.seg_t, dtype=float), ph.t1)
                for i, r in enumerate(np.asarray(run.seg_r, np.int64)):
                    if st[i + 1] > st[i]:
                        r = int(r)
                        segs.append(_Seg(float(st[i]), float(st[i + 1]), "region", r, np.asarray(run.seg_z[i], dtype=float),
                                         rt.M[r], rt.N[r], [d["M"][r] for d in self.rows],
                                         [d["N"][r] for d in self.rows]))  # fmt: skip
            elif ph.kind == "slide":
                sm = ph.sm
                assert sm is not None and sm.M is not None and sm.N is not None and ph.run is not None  # (affine)
                if ph.t1 <= ph.t0:
                    continue
                key = (sm.surface, sm.region_minus, sm.region_plus)
                if key not in fields:
                    j, rm, rp = key
                    ch = field_choice(rt.M[rm], rt.M[rp], rt.N[rm], rt.N[rp], rt.S_z[j], rt.S_phi[j])
                    MF, NF = sliding_field(rt.M[rm], rt.M[rp], rt.N[rm], rt.N[rp], rt.S_z[j], rt.S_phi[j], rt.Lambda,
                                           ch)  # fmt: skip
                    if not (
                        np.allclose(MF, sm.M, rtol=1e-10, atol=1e-12 * np.abs(sm.M).max())
                        and np.allclose(NF, sm.N, rtol=1e-10, atol=1e-12 * max(np.abs(sm.N).max(), 1.0))
                    ):
                        raise ConvergenceError(f"{who}: the sliding field on {rt.surface_names[j]} is not reproduced")
                    fields[key] = (MF, NF, field_derivatives(rt, self.derivs, kinds, j, rm, rp, ch, who))
                MF, NF, dF = fields[key]
                xi0 = np.asarray(ph.run.seg_z[0], dtype=float)
                zs = sm.U @ xi0 + sm.Zphi @ rt.phi(ph.t0)
                segs.append(_Seg(ph.t0, ph.t1, "slide", -1, zs, MF, NF, [d[0] for d in dF], [d[1] for d in dF],
                                 sm.surface, sm.region_minus, sm.region_plus))  # fmt: skip
            else:
                raise refuse(who, f"the sliding field on {rt.surface_names[ph.surface]} has no constant jump direction")
        # a sliding phase through t = 0 ≡ kT: the orbit starts on the surface, sliding (the Filippov
        # layer's entry saltation at the start, from the side the start is assigned to)
        self.start: _Boundary | None = None
        self.start_seg: _Seg | None = None
        if (
            not segs
            or (segs[0].kind == "slide") != (segs[-1].kind == "slide")
            or (segs[0].kind == "slide" and segs[0].j != segs[-1].j)
        ):
            raise refuse(who, "a sliding phase that begins or ends at the period's start t = 0")
        if segs[0].kind == "slide":
            ev0 = fr.events[0] if fr.events else None
            if ev0 is None or ev0.kind != "sliding-start" or ev0.t != 0.0 or ev0.region_before < 0:
                raise refuse(who, "a sliding phase through t = 0 whose start is not a sliding onset")
            r0 = int(ev0.region_before)
            self.start_seg = _Seg(0.0, 0.0, "region", r0, segs[0].z0, rt.M[r0], rt.N[r0],
                                  [d["M"][r0] for d in self.rows], [d["N"][r0] for d in self.rows])  # fmt: skip
        for ev in fr.events:
            if ev.kind == "repulsive":
                raise refuse(who, f"a repulsive sliding point on {ev.surface_name} (t = {ev.t:.12g})")
        self.segs = segs
        self.n, self.P = n, P
        if self.start_seg is not None:
            self.start = self._entry(self.start_seg, segs[0], 0.0, segs[0].j)
        # the boundaries and their saltations
        cross = {float(ev.t): ev for ev in fr.events if ev.kind == "crossing"}
        self.bounds: list[_Boundary] = []
        # (a crossing of another surface k during a sliding motion: the sliding field changes, or
        # the motion leaves the surface there; its saltation is on s_k, the Filippov layer's)
        while_sliding = {
            float(ev.t): int(ev.surface) for ev in fr.events if ev.kind == "crossing" and ev.region_before < 0
        }
        for a_, b_ in zip(segs[:-1], segs[1:]):
            t = a_.t1
            if a_.kind == "slide" and t in while_sliding:
                self.bounds.append(self._entry(a_, b_, t, while_sliding[t]))
                continue
            if a_.kind == "region" and b_.kind == "region":
                got = cross.get(t)
                if got is None:
                    raise ConvergenceError(f"{who}: a region change at t = {t:.12g} that is no logged crossing")
                j = int(got.surface)
            elif b_.kind == "slide":
                j = b_.j
            else:
                j = a_.j
            if a_.kind == "slide":  # an exit: s continuous, τ' from σ_ρ = 0
                self.bounds.append(_Boundary("exit", t, j))
                continue
            self.bounds.append(self._entry(a_, b_, t, j))
        # the segments' exponentials
        self.E, self.F, self.J, self.Z = [], [], [], []
        for sg in segs:
            H = self.matrix(sg)
            X = scipy.linalg.expm(H * (sg.t1 - sg.t0))
            Za = np.concatenate([sg.z0, rt.phi(sg.t0)])
            self.Z.append(Za)
            self.E.append(X[:n, :n])
            self.F.append(np.array([X[q * n : (q + 1) * n, P * n : P * n + n] for q in range(P)]).reshape(P, n, n))
            self.J.append(np.array([X[q * n : (q + 1) * n, P * n :] @ Za for q in range(P)]).reshape(P, n))

    def _entry(self, a_: _Seg, b_: _Seg, t: float, j: int) -> _Boundary:
        """The boundary from a_ into b_ at t on surface j: a crossing (with the saltation of a jump
        surface) or a sliding entry (the saltation into the sliding field)."""
        rt, n = self.rt, self.n
        z, ph = b_.z0, rt.phi(t)
        fa, fb = a_.M @ z + a_.N @ ph, b_.M @ z + b_.N @ ph
        sz = rt.S_z[j]
        rate = float(sz @ fa + rt.S_phi[j] @ (rt.Lambda @ ph))
        kind = "entry" if b_.kind == "slide" and a_.kind == "region" else "cross"
        bd = _Boundary(kind, t, j, rate=rate, jump=fb - fa)
        if kind == "entry" or rt.jumps[j] or a_.kind == "slide":
            bd.S = np.eye(n) + np.outer((fb - fa) / rate, sz)
            gp = np.array([dv.dS_z[j] @ z + dv.dS_phi[j] @ ph for dv in self.derivs])
            bd.c = np.outer((fb - fa) / rate, gp) if self.P else np.zeros((n, 0))
        return bd

    # -- propagation --
    def matrix(self, sg: _Seg) -> np.ndarray:
        rt, n, P = self.rt, self.n, self.P
        H = np.zeros((P * n + n + rt.n_basis,) * 2)
        for q in range(P):
            a = q * n
            H[a : a + n, a : a + n] = sg.M
            H[a : a + n, P * n : P * n + n] = sg.dM[q]
            H[a : a + n, P * n + n :] = sg.dN[q]
        H[P * n : P * n + n, P * n : P * n + n] = sg.M
        H[P * n : P * n + n, P * n + n :] = sg.N
        H[P * n + n :, P * n + n :] = rt.Lambda
        return H

    def monodromy(self) -> np.ndarray:
        Phi = np.eye(self.n) if self.start is None or self.start.S is None else self.start.S.copy()
        for i, E in enumerate(self.E):
            Phi = E @ Phi
            if i < len(self.bounds) and self.bounds[i].S is not None:
                Phi = self.bounds[i].S @ Phi
        return Phi

    def _run(self, s0: np.ndarray):
        s = s0.copy()
        if self.start is not None:
            s = self.start.S @ s + self.start.c
        starts, ends = [], []
        for i in range(len(self.segs)):
            starts.append(s)
            s = self.E[i] @ s + self.J[i].T
            ends.append(s)
            if i < len(self.bounds) and self.bounds[i].S is not None:
                s = self.bounds[i].S @ s + self.bounds[i].c
        return s, starts, ends

    def period_map_derivative(self) -> np.ndarray:
        """∂F/∂p (n, P): s(kT) from s(0) = 0."""
        self.dF = self._run(np.zeros((self.n, self.P)))[0]
        return self.dF

    def periodic(self, dz: np.ndarray) -> np.ndarray:
        """The sensitivities from s(0) = dz*/dp along the orbit (kept at the segments' starts and
        ends, and the boundaries' dτ/dp); returns s(kT)."""
        P = self.P
        self.dz = dz
        end, self.s_start, self.s_end = self._run(dz)
        self.dtau = np.array([self._tau_derivative(i) for i in range(len(self.bounds))]).reshape(len(self.bounds), P)
        return end

    def _tau_derivative(self, i: int) -> np.ndarray:
        """dτ/dp (P,) at boundary i."""
        rt, bd = self.rt, self.bounds[i]
        a_, b_ = self.segs[i], self.segs[i + 1]
        z, ph = b_.z0, rt.phi(bd.t)
        lam = rt.Lambda
        j, sz = bd.j, rt.S_z[bd.j]
        sm = self.s_end[i]
        out = np.empty(self.P)
        if bd.kind != "exit":
            for q, dv in enumerate(self.derivs):
                out[q] = -(sz @ sm[:, q] + dv.dS_z[j] @ z + dv.dS_phi[j] @ ph) / bd.rate
            return out
        # exit into region ρ: σ_ρ = S_z[j] (M_ρ z + N_ρ φ) + S_phi[j] ΩΛφ = 0
        rho = b_.r
        Mr, Nr = rt.M[rho], rt.N[rho]
        F = a_.M @ z + a_.N @ ph
        rate = float(sz @ (Mr @ F + Nr @ (lam @ ph)) + rt.S_phi[j] @ (lam @ (lam @ ph)))
        f = Mr @ z + Nr @ ph
        for q, (dv, d) in enumerate(zip(self.derivs, self.rows)):
            hp = dv.dS_z[j] @ f + sz @ (d["M"][rho] @ z + d["N"][rho] @ ph) + dv.dS_phi[j] @ (lam @ ph)
            out[q] = -(sz @ (Mr @ sm[:, q]) + hp) / rate
        return out

    def at(self, t: float, i: int | None = None):
        """(z, s (n, P)) at t inside segment i (default: the one holding t)."""
        n, P = self.n, self.P
        if i is None:
            i = self.segment_of(t)
        sg = self.segs[i]
        X = scipy.linalg.expm(self.matrix(sg) * (t - sg.t0))
        Za = self.Z[i]
        z = X[P * n : P * n + n, P * n :] @ Za
        s = X[:n, :n] @ self.s_start[i] if P else np.zeros((n, 0))
        for q in range(P):
            s[:, q] += X[q * n : (q + 1) * n, P * n :] @ Za
        return z, s

    def state(self, t: float, i: int) -> np.ndarray:
        sg = self.segs[i]
        G = np.zeros((self.n + self.rt.n_basis,) * 2)
        G[: self.n, : self.n], G[: self.n, self.n :], G[self.n :, self.n :] = sg.M, sg.N, self.rt.Lambda
        return (scipy.linalg.expm(G * (t - sg.t0)) @ self.Z[i])[: self.n]

    def segment_of(self, t: float) -> int:
        t0 = np.array([s.t0 for s in self.segs])
        return int(np.clip(np.searchsorted(t0, t, side="right") - 1, 0, len(self.segs) - 1))

    # -- the monodromy's derivative --
    def _salt_derivative(self, bd: _Boundary, a_: _Seg, b_: _Seg, s_minus: np.ndarray, dtau: np.ndarray):
        """dS/dp (P, n, n) of boundary bd's saltation matrix along the orbit (see
        :meth:`._orbit._Saltation.derivative`), a_ → b_ the fields before and after."""
        rt, n, P = self.rt, self.n, self.P
        lam = rt.Lambda
        z, ph = b_.z0, rt.phi(bd.t)
        lph = lam @ ph
        sz, j = rt.S_z[bd.j], bd.j
        fa = a_.M @ z + a_.N @ ph
        assert bd.jump is not None
        dS = np.empty((P, n, n))
        for q, dv in enumerate(self.derivs):
            zt = s_minus[:, q] + fa * dtau[q]
            pt = lph * dtau[q]
            dfa = a_.M @ zt + a_.N @ pt + a_.dM[q] @ z + a_.dN[q] @ ph
            dfb = b_.M @ zt + b_.N @ pt + b_.dM[q] @ z + b_.dN[q] @ ph
            drate = dv.dS_z[j] @ fa + sz @ dfa + dv.dS_phi[j] @ lph + rt.S_phi[j] @ (lam @ pt)
            dS[q] = (np.outer(dfb - dfa, sz) + np.outer(bd.jump, dv.dS_z[j])) / bd.rate - np.outer(bd.jump, sz) * (
                drate / bd.rate**2
            )
        return dS

    def monodromy_derivative(self) -> tuple[np.ndarray, np.ndarray]:
        """(Φ, dΦ/dp): the segments' Fréchet derivatives (with the boundaries' Δt'), the saltation
        matrices' derivatives at the crossings of jump surfaces and the sliding entries."""
        n, P, K = self.n, self.P, len(self.segs)
        dt_ext = np.zeros((K + 1, P))
        dt_ext[1:K] = self.dtau
        ddt = np.diff(dt_ext, axis=0)
        Phi, dPhi = np.eye(n), np.zeros((P, n, n))
        if self.start is not None and self.start_seg is not None:  # (at t = 0, fixed: τ' = 0, s⁻ = dz*/dp)
            assert self.start.S is not None
            dPhi = self._salt_derivative(self.start, self.start_seg, self.segs[0], self.dz, np.zeros(P))
            Phi = self.start.S.copy()
        for i in range(K):
            E = self.E[i]
            dE = self.F[i] + ddt[i][:, None, None] * (self.segs[i].M @ E)[None]
            dPhi = E @ dPhi + dE @ Phi
            Phi = E @ Phi
            if i < K - 1 and self.bounds[i].S is not None:
                bd = self.bounds[i]
                dS = self._salt_derivative(bd, self.segs[i], self.segs[i + 1], self.s_end[i], self.dtau[i])
                dPhi = bd.S @ dPhi + dS @ Phi
                Phi = bd.S @ Phi
        return Phi, dPhi

    # -- the outputs --
    def _arrays(self, sg: _Seg, i: int, d: int | None, h: float):
        rt = self.rt

        def A(name, r):
            base = getattr(rt, name)[r]
            return base if d is None else base + 1j * h * self.rows[d][name][r]

        M, N = (sg.M, sg.N) if d is None else (sg.M + 1j * h * sg.dM[d], sg.N + 1j * h * sg.dN[d])
        if sg.kind == "region":
            return M, N, A("L", sg.r)[i], A("K", sg.r)[i], None
        j = sg.j
        sz = rt.S_z[j] if d is None else rt.S_z[j] + 1j * h * self.derivs[d].dS_z[j]
        sp = rt.S_phi[j] if d is None else rt.S_phi[j] + 1j * h * self.derivs[d].dS_phi[j]
        w = (sz, sp, A("M", sg.rm), A("M", sg.rp), A("N", sg.rm), A("N", sg.rp), A("L", sg.rm)[i], A("L", sg.rp)[i],
             A("K", sg.rm)[i], A("K", sg.rp)[i])  # fmt: skip
        return M, N, None, None, w

    def output(self, sg: _Seg, i: int, z, t, d: int | None = None, h: float = 0.0):
        """(o_i, ȯ_i) at (z, t) on segment sg, in closed form (rational in (z, φ(t)); real or
        complex z, t; the arrays perturbed by i h A' of parameter d when given).  On a sliding
        segment o = o⁻ + α Δo, α = σ⁻/(σ⁻ − σ⁺), with the field ż = F of the segment:
        ȯ = ȯ⁻ + α̇ Δo + α Δȯ, α̇ = (σ̇⁻ D − σ⁻ Ḋ)/D², D = σ⁻ − σ⁺."""
        lam = self.rt.Lambda
        M, N, L, K, w = self._arrays(sg, i, d, h)
        ph = phi_c(self.rt, t)
        dph = lam @ ph
        dz = M @ z + N @ ph
        if w is None:
            return L @ z + K @ ph, L @ dz + K @ dph
        sz, sp, Mm, Mp, Nm, Np, Lm, Lp, Km, Kp = w
        gt, dgt = sp @ dph, sp @ (lam @ dph)
        s_m, s_p = sz @ (Mm @ z + Nm @ ph) + gt, sz @ (Mp @ z + Np @ ph) + gt
        ds_m, ds_p = sz @ (Mm @ dz + Nm @ dph) + dgt, sz @ (Mp @ dz + Np @ dph) + dgt
        D, dD = s_m - s_p, ds_m - ds_p
        al = s_m / D
        dal = (ds_m * D - s_m * dD) / D**2
        om, dom = Lm @ z + Km @ ph, Lm @ dz + Km @ dph
        do, ddo = Lp @ z + Kp @ ph - om, Lp @ dz + Kp @ dph - dom
        return om + al * do, dom + dal * do + al * ddo

    # -- the extrema --
    def extrema(self, rate_rtol: float, tie_rtol: float, outputs=None):
        """{(i, name, "max"|"min"): [candidates]} and the values: the extrema of the outputs over
        the orbit, candidates (value, t, segment, side, kink) with side 0 inside a segment, −1 the
        limit at its end, +1 the value at the start of the next (one-sided extrema where the
        output jumps).  ``rate_rtol``: a rate below it relative to the largest is zero;
        ``tie_rtol``: the relative tie of two extrema."""
        rt, T = self.rt, self.T
        no = len(rt.output_names)
        which = range(no) if outputs is None else outputs
        n_s = SAMPLES_PER_PERIOD * max(1, round(T / rt.period))
        grid = np.linspace(0.0, T, n_s + 1)
        per = []  # per segment: (ts, z (k, n), o (k, no), do (k, no))
        for i, sg in enumerate(self.segs):
            inner = grid[(grid > sg.t0) & (grid < sg.t1)]
            ts = np.concatenate([[sg.t0], inner, [sg.t1]])
            G = np.zeros((self.n + rt.n_basis,) * 2)
            G[: self.n, : self.n], G[: self.n, self.n :], G[self.n :, self.n :] = sg.M, sg.N, rt.Lambda
            X = scipy.linalg.expm(G[None] * (ts - sg.t0)[:, None, None])
            zz = (X @ self.Z[i])[:, : self.n]
            o = np.empty((ts.size, no))
            do = np.empty((ts.size, no))
            for q in range(no):  # (the closed forms take the grid's states as columns)
                a, b = self.output(sg, q, zz.T, ts)
                o[:, q], do[:, q] = np.real(a), np.real(b)
            per.append((ts, zz, o, do))
        values: dict = {}
        found_all: dict = {}
        K = len(self.segs)
        for i in which:
            oname = rt.output_names[i]
            big = max(max(float(np.max(np.abs(p[3][:, i]))) for p in per), 1e-300)
            size = max(max(float(np.max(np.abs(p[2][:, i]))) for p in per), 1e-300)
            tiny = rate_rtol * big
            for sign, tag in ((1.0, "max"), (-1.0, "min")):
                cands = []
                for g, (ts, zz, o, do) in enumerate(per):
                    sg = self.segs[g]
                    r = sign * do[:, i]
                    for cc in np.flatnonzero((r[:-1] > tiny) & (r[1:] < -tiny)):

                        def f(t, g=g, sg=sg):
                            return sign * float(np.real(self.output(sg, i, self.state(t, g), t)[1]))

                        t = scipy.optimize.brentq(f, ts[cc], ts[cc + 1], xtol=1e-15 * T, rtol=4 * np.finfo(float).eps)
                        v = float(np.real(self.output(sg, i, self.state(t, g), t)[0]))
                        cands.append((v, t, g, 0, False, False))
                    # the boundary at the segment's end (the last one: T ≡ 0, the first segment's start)
                    h_ = (g + 1) % K
                    tsn, _, on, don = per[h_]
                    oL, oR = o[-1, i], on[0, i]
                    rL, rR = sign * do[-1, i], sign * don[0, i]
                    tb = ts[-1] if g < K - 1 else 0.0
                    # (the output jumps at an event; T ≡ 0 is none: the shooting's residual there)
                    if g < K - 1 and abs(oL - oR) > 1e-12 * size:
                        if sign * (oL - oR) > 0 and rL >= -tiny:
                            cands.append((float(oL), float(ts[-1]), g, -1, False, False))
                        if sign * (oR - oL) > 0 and rR <= tiny:
                            cands.append((float(oR), float(tsn[0]), h_, 1, False, False))
                    elif rL > tiny and rR < -tiny:
                        cands.append((float(oR), float(tb), h_, 1, g < K - 1, False))  # (a kink at an event)
                    elif (abs(rL) <= tiny or abs(rR) <= tiny) and (
                        (rL if abs(rL) > tiny else sign * do[-2, i]) > 0
                        and (rR if abs(rR) > tiny else sign * don[1, i]) < 0
                    ):
                        cands.append((float(oR), float(tb), h_, 1, False, False))  # (ȯ = 0 at the boundary)
                # a segment where the output is constant (a sliding motion that holds it, e.g. x2 = 0
                # sticking): an extremum reached on an interval when the rate before it is of the
                # one sign and after it of the other; its value follows the segment's start
                wrap = self.start is not None  # (a sliding phase through t = 0: segments K − 1 and 0)
                for g, (ts, zz, o, do) in enumerate(per):
                    if g == 0 or np.any(np.abs(do[:, i]) > tiny):
                        continue
                    if g == K - 1 and not (wrap and K > 2 and not np.any(np.abs(per[0][3][:, i]) > tiny)):
                        continue
                    before, after = sign * per[g - 1][3][:, i], sign * per[(g + 1) % K if g < K - 1 else 1][3][:, i]
                    left = next((x for x in before[::-1] if abs(x) > tiny), 0.0)
                    right = next((x for x in after if abs(x) > tiny), 0.0)
                    if left > 0 > right:
                        cands.append((float(o[0, i]), float(ts[0]), g, 1, False, True))
                if not cands:
                    raise ConvergenceError(f"{self.who}: no extremum of output {oname} found on the sliding orbit")
                best = max(sign * c[0] for c in cands)
                assert self.fr.maxima is not None and self.fr.minima is not None  # (extrema_from = 0)
                eng = float(self.fr.maxima[i] if sign > 0 else self.fr.minima[i])
                # (the engine samples a Filippov-weighted lift along a sliding phase, 257 samples and
                # a parabola: its extremum there is good to ~1e-7; the one located here is exact)
                at_slide = any(self.segs[c[2]].kind == "slide" and sign * c[0] >= best - tie_rtol * size for c in cands)
                if abs(best - sign * eng) > (1e-6 if at_slide else 1e-8) * size:
                    raise ConvergenceError(
                        f"{self.who}: the extremum of {oname} located at {sign * best!r} is not the engine's {eng!r}"
                    )
                found = [c for c in cands if sign * c[0] >= best - tie_rtol * size]
                values[f"{oname}_{tag}"] = sign * best
                values[f"{oname}_t_{tag}"] = float(found[0][1])
                found_all[i, oname, tag] = found
        return values, found_all

    def extremum_derivative(self, c, i: int):
        """(dval (P,), dt (P,), degenerate) of candidate c of output i (see :meth:`extrema`)."""
        v, t, g, side = c[:4]
        sg = self.segs[g]
        P, h = self.P, CS
        dval, dt = np.empty(P), np.empty(P)
        if side == 0 or (side == 1 and g == 0 and t == 0.0):
            z, S = self.at(t, g)
            F = sg.M @ z + sg.N @ self.rt.phi(t)
            dd = self.output(sg, i, z + 1j * h * F, t + 1j * h)[1]
            ddo = float(np.imag(dd)) / h
            scale = abs(float(np.real(self.output(sg, i, z, t)[1]))) + abs(ddo) * self.T
            for q in range(P):
                o, do = self.output(sg, i, z + 1j * h * S[:, q], t, q, h)
                dval[q] = float(np.imag(o)) / h
                dt[q] = -float(np.imag(do)) / h / ddo if ddo != 0 else math.nan
            return dval, dt, not (abs(ddo) > 1e-9 * max(scale, 1e-300) / self.T)
        # a one-sided extremum at boundary b (between segments b and b + 1), along the crossing
        b = g if side == -1 else g - 1
        before = self.segs[b]
        z = self.segs[b + 1].z0
        fb = before.M @ z + before.N @ self.rt.phi(t)
        for q in range(P):
            tq = self.dtau[b, q]
            zt = self.s_end[b][:, q] + fb * tq
            o, _ = self.output(sg, i, z + 1j * h * zt, t + 1j * h * tq, q, h)
            dval[q] = float(np.imag(o)) / h
            dt[q] = tq
        return dval, dt, False
