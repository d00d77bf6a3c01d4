"""The certificates that let an output watch take long steps through fast decaying modes
(simulate._kernels: ``_modal_watch_terms`` with ``_split_step`` and ``_ext_room``), checked against
dense evaluations of the same exponential polynomials (the period-map extrema they give:
tests/test_engine.py)."""

import cmath

import numpy as np
import pytest

from pwlreduce.engine import _kernels as K


def _poly(rng, n_fast=2, nh=2):
    """A real exponential polynomial s(τ) = Re Σ c_k e^{λ_k τ} + g·φ(t + τ): a conjugate pair of
    fast lightly damped modes, a slow pair, and a forcing of ``nh`` harmonics."""
    lf = complex(-rng.uniform(2.0, 8.0), rng.uniform(60.0, 150.0))
    ls = complex(-rng.uniform(0.01, 0.2), rng.uniform(0.5, 2.0))
    lam = np.array([[lf, lf.conjugate(), ls, ls.conjugate()]])
    cf = complex(*rng.normal(size=2)) * rng.uniform(0.1, 1.5)
    cs = complex(*rng.normal(size=2))
    c = np.array([[cf, cf.conjugate(), cs, cs.conjugate()]]) * 0.5
    g = rng.normal(size=(1, 1, 1 + 2 * nh))
    return lam, c, g, rng.uniform(0.4, 2.6), nh


def _values(lam, c, g, omega, nh, t, taus):
    """s(τ) on a grid of τ (the same expression as the kernel's, vectorised)."""
    s = np.real(np.exp(np.outer(taus, lam[0])) @ c[0]) + g[0, 0, 0]
    for h in range(1, nh + 1):
        a = (t + taus) * h * omega
        s = s + g[0, 0, 2 * h - 1] * np.cos(a) + g[0, 0, 2 * h] * np.sin(a)
    return s


def _at(lam, c, tau):
    """The coefficients moved to τ: c_k e^{λ_k τ} (the kernel evaluates at τ from the segment start)."""
    return np.array([[c[0, k] * cmath.exp(lam[0, k] * tau) for k in range(lam.shape[1])]])


def _terms(lam, c, g, co, og, omega, nh, tau, t, H, thr=10.0):
    """(D, B, SP) of one watch with modal coefficients ``c`` (of ȯ) and ``co`` (of o), forcing
    rows ``g`` (of ȯ) and ``og`` (of o), at τ with t the time at τ."""
    D, B, SP = np.empty((1, 4)), np.empty((1, 5)), np.empty((1, 8))
    z1 = np.zeros(1)
    K._modal_watch_terms(
        0, tau, t, H, c, np.abs(c), co, np.ones(lam.shape[1]), lam, np.abs(lam[0]), g, og,
        z1, z1, z1, omega, nh, thr, D, B, SP,
    )  # fmt: skip
    return D[0], B[0], SP[0]


@pytest.mark.parametrize("seed", range(40))
def test_split_certificate_holds_on_dense_samples(seed):
    rng = np.random.default_rng(seed)
    lam, c, g, omega, nh = _poly(rng)
    t = rng.uniform(0.0, 5.0)
    cleared = 0
    for tau in (0.0, 0.05, 0.2, 0.5, 1.0):
        for H in (0.01, 0.1, 0.3, 1.0):
            D, B, sp = _terms(lam, c, g, c, g, omega, nh, tau, t, H)
            taus = np.linspace(tau, tau + H, 4001)
            s = _values(lam, c, g, omega, nh, t - tau, taus)  # (the kernel's t is the time at τ)
            # the split's parts at τ: its slow value plus the fast part give s(τ), as D does
            fast = float(np.real(_at(lam, c, tau)[0, :2].sum()))
            assert sp[0] + fast == pytest.approx(s[0], rel=1e-12, abs=1e-12)
            assert D[0] == pytest.approx(s[0], rel=1e-12, abs=1e-12)
            assert sp[5] >= abs(fast) and sp[3] <= B[2] and sp[4] <= B[3]
            for sg in (1, -1):
                ok, h2 = K._split_step(sg, 0.0, sp, H)
                if ok:
                    cleared += 1
                    assert np.all(sg * s[1:] > 0.0), (tau, H, sg)
                if h2 > 0.0:
                    # the proposed step is cleared by the order-2 test: no sign change before it
                    hh = min(h2, 5.0)
                    ss = _values(lam, c, g, omega, nh, t - tau, np.linspace(tau, tau + hh, 4001)[1:-1])
                    assert np.all(sg * ss > 0.0)
    assert cleared > 0  # the test exercised the certificate


@pytest.mark.parametrize("seed", range(40))
def test_output_room_holds_on_dense_samples(seed):
    rng = np.random.default_rng(100 + seed)
    lam, c, g, omega, nh = _poly(rng)
    t = rng.uniform(0.0, 5.0)
    taus = np.linspace(0.0, 2.0, 20001)
    o = _values(lam, c, g, omega, nh, t, taus)
    # ȯ's coefficients: c λ, and the forcing rows differentiated
    dg = np.zeros_like(g)
    for h in range(1, nh + 1):
        dg[0, 0, 2 * h - 1], dg[0, 0, 2 * h] = h * omega * g[0, 0, 2 * h], -h * omega * g[0, 0, 2 * h - 1]
    omax, omin = np.array([o.max() * 1.05 + 0.01]), np.array([o.min() * 1.05 - 0.01])
    hits = 0
    for i in range(0, 15001, 500):
        tau = taus[i]
        D, B, sp = _terms(lam, c * lam, dg, c, g, omega, nh, tau, t + tau, 1.0)
        assert sp[6] == pytest.approx(o[i], rel=1e-12, abs=1e-12)
        # (band 0: the round-off band alone; a band b: o stays b inside the range, where no candidate
        # within b of the running extrema can hide)
        for band in (0.0, 0.05 * (omax[0] - omin[0])):
            hr = K._ext_room(sp[6], sp[7], D[0], B[0], B[1], 2.0**-46, band, omax[0], omin[0])
            if hr > 0.0:
                hits += 1
                seg = o[(taus > tau) & (taus <= tau + min(hr, 2.0 - tau))]
                assert np.all(seg < omax[0] - band) and np.all(seg > omin[0] + band)
            # a range the output already touches leaves no room
            assert K._ext_room(sp[6], sp[7], D[0], B[0], B[1], 2.0**-46, band, o[i], omin[0]) == 0.0
    assert hits > 0
