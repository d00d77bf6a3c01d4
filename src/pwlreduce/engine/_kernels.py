"""The one compiled kernel of pwlreduce (numba, ``cache=True``): the only module with numba code.

Everything that runs once per look-ahead interval or per root-finding iteration lives here; the
Python driver (:class:`.exact.Propagation`) only prepares the per-region data (:mod:`._regions`),
calls :func:`propagate`, and turns its buffers into results.  Every exact computation of the
package goes through :func:`propagate`: ``simulate``/``flow``, the Filippov layer's region and
sliding phases, the period map (shooting, Floquet multipliers, sweeps, continuation).  It reports,
through one certified event loop,

* the crossings of the switching surfaces (terminal: the region changes; with the saltation
  matrix in the Jacobian), grazings, sliding onsets on jump surfaces;
* the *watches*: the zeros of the time derivatives of the lifted outputs, i.e. their interior
  extrema, folded into running maxima/minima (non-terminal);
* *marks*: time events at which the state is stored (the period boundaries of a period map).

The module is longer than the package's ~600-line guideline on purpose: the kernel and its
helpers must be compiled together, and keeping every numba function in one module is the point
of the one-engine design.

Two representations of the flow inside one region r
---------------------------------------------------
*modal* (``MODE_MODAL``): with M_r = V diag(λ) V⁻¹ and the periodic particular solution
z_p(t) = P φ(t) (M_r P − P ΩΛ = −N_r), the exact solution from (t_a, z_a) is

    z(t) = P φ(t) + Re( V diag(e^{λ (t − t_a)}) w ),     w = V⁻¹ (z_a − P φ(t_a)),

and every switching function is an exponential polynomial

    s_j(t_a + τ) = Re Σ_k c_jk e^{λ_k τ} + g_j · φ(t_a + τ),   c_jk = (S_z V)_jk w_k,
    g_j = S_phi[j] + S_z[j] P,

whose derivatives are exact and whose derivatives on [τ, τ + H] are bounded by

    |s_j^{(p)}| ≤ Σ_k |c_jk e^{λ_k τ}| |λ_k|^p e^{max(Re λ_k, 0) H} + Σ_h |g_j,h| (hΩ)^p.

*ladder* (``MODE_LADDER``, the fallback for ill-conditioned or resonant regions): the augmented
state Z = (z, φ) obeys Ż = G Z with G = PWAModel.augmented(r); the propagators
E_l = expm(G h_f 2^{-l}), l = 0 … n_levels − 1, are precomputed, steps are dyadic fractions of
h_f, and |s_j^{(p)}| on a step of length H is bounded by ‖S̃_j G^p‖₂ ‖Z‖₂ e^{μ₂(G) H} with μ₂ the
logarithmic 2-norm.

Certified root exclusion
------------------------
On an interval (τ, τ + H] and for the current side σ_j ∈ {+1, −1} of surface j, with
a_q = σ_j s_j^{(q)}(τ), K_p the bounds above and ν_j a round-off band
(``noise_rtol`` × the size of the terms of s_j), the surface is

* *clear* (no crossing) if  a_0 + ν + a_1 v − K_2 v²/2 > 0  or
  a_0 + ν + a_1 v + a_2 v²/2 − K_3 v³/6 > 0  for all v in (0, H]  (Taylor with remainder);
* *monotone* if |s'| cannot vanish:  |s_1| − K_2 H > 0  or  b_1 + b_2 v − K_3 v²/2 > 0 on (0, H]
  (b = sign · (s_1, s_2)); then it crosses iff σ s(τ + H) < −ν, and the crossing is unique;
* *unresolved* otherwise: H is reduced and the test repeated (in a modal region without
  growing modes K_p do not depend on H: the same Taylor data is classified again).

The watches ȯ_q of the outputs are classified the same way, with two more certificates in a
modal region without growing modes, so that a step need not resolve the fast decaying modes an
output carries (re-excited at every crossing, they would cut the step to the fast time scale):

* *split*: the fast decaying modes (Re λ_k < 0, |λ_k| above 16 times the slower of the forcing
  and the region's slowest mode) are bounded on the whole step by A = Σ |c_k e^{λ_k τ}|; the
  Taylor tests above applied to the rest, with the band ν − A, certify that ȯ_q keeps its sign;
* *room*: where |o_q(τ + v) − o_q(τ)| ≤ v sup|ȯ_q| (or its quadratic bound) keeps o_q strictly
  inside its running extrema over the step, no extremum there can change them: the step is
  cleared for that watch, and the side of ȯ_q is taken again at the next point.

A crossing is a sign change beyond the band ν; a trajectory that only touches the band is
reported as "grazing" (kind 1) where the quadratic Taylor model has its minimum inside the band.
The earliest crossing among all surfaces ends the segment; simultaneous crossings are processed
one after the other (zero-length segments).
"""

from __future__ import annotations

import cmath
import math

import numpy as np

from ._jit import njit  # numba.njit, or the ahead-of-time compiled entry points (see ._jit)

MODE_MODAL = 0
MODE_LADDER = 1
#: a region whose data is not prepared yet (lazily prepared models): the kernel stops on entering it
MODE_PENDING = -1

KIND_CROSSING = 0
KIND_GRAZING = 1
KIND_SLIDING = 2

STATUS_DONE = 0
STATUS_SLIDING = 1
STATUS_BUFFER = 2
#: the trajectory enters a pending region: prepare it (``_regions.prepare_region``) and call again
STATUS_REGION = 3
STATUS_TOO_MANY = -1
STATUS_STALLED = -2
STATUS_UNBOUNDED = -3

#: range of state magnitudes the kernel propagates: beyond Z_MAX (or at a non-finite state), or
#: below Z_MIN but not zero, it stops with STATUS_UNBOUNDED (every certificate is normalised, see
#: :func:`_unit`, so the range is that of the numbers themselves, not of their powers)
Z_MAX = 1e290
Z_MIN = 1e-290

#: the distance |λ_k ∓ i hΩ| of a mode from an excited harmonic, relative to max(ρ, hΩ), at or
#: below which :func:`modal_prepare` gives the region no modal form (its particular solution
#: would be a solve with a matrix singular to round-off)
RESONANT_RATIO = 1e-12

CLS_CLEAR = 0
CLS_MONOTONE = 1
CLS_UNRESOLVED = 2
CLS_ACROSS = 3

#: consecutive look-ahead steps shorter than 1e3·h_min before the kernel gives up
_MAX_SMALL_STEPS = 200_000

# -- the interface of propagate -------------------------------------------------------------------
#: the fields of :func:`propagate`'s ``region`` tuple, in order (:class:`._regions.RegionData`)
REGION_FIELDS = (
    "mode", "lam", "V", "Vinv", "P", "C", "Gs", "Pn",
    "LAD", "hf", "SGp", "SGn", "mu", "AUG",
    "M", "N", "S_z", "S_phi", "Szn", "Sphin", "Stn", "ros", "jumps", "act", "omega", "nh",
)  # fmt: skip
#: the columns of ``ext`` (q, EXT_COLS) in ``track``: where each output's running maximum and minimum
#: were reached (time, region, EXT_KIND_* of the place) and the runner-up (the best value at a time
#: more than ``EXT_SEP`` from the record's); ``EXT_BAND`` (input) widens the round-off band of
#: :func:`_ext_room`, so that every extremum within it of the record is resolved and folded in
EXT_T_MAX, EXT_R_MAX, EXT_K_MAX, EXT_2ND_MAX = 0, 1, 2, 3
EXT_T_MIN, EXT_R_MIN, EXT_K_MIN, EXT_2ND_MIN = 4, 5, 6, 7
EXT_BAND, EXT_SEP = 8, 9
EXT_COLS = 10
#: a root of ȯ_q inside a modal step (located to the event tolerance)
EXT_KIND_ROOT = 0
#: a segment's start or end (a crossing, the run's ends) or a mark: not a zero of ȯ_q
EXT_KIND_BOUNDARY = 1
#: a modal step's start where ȯ_q left its round-off band on the other side (ȯ_q within the band)
EXT_KIND_ACROSS = 2
#: anywhere in a ladder (non-modal) region
EXT_KIND_LADDER = 3

#: the fields of its ``watch`` tuple, in order (:class:`._regions.WatchData`)
WATCH_FIELDS = ("WC", "WG", "OC", "OG", "Wzn", "Wphin", "WSGp", "WSGn", "Wstn", "OP")

#: the slots of the counters ``ctr`` (int64, of length CTR_SHORT or CTR_LONG) of ``state``:
#: events so far (all of them: logged or not; ``max_events`` bounds it)
CTR_EVENTS = 0
#: the index of the next mark in ``marks`` (sorted times)
CTR_NEXT_MARK = 1
#: 1 once the watches are active
CTR_WATCHING = 2
#: the pending region entered (``STATUS_REGION``), or ``-2 - key`` for a keyed selector's
#: combination not met yet
CTR_REGION = 3
#: (CTR_LONG only) the surface and the region left of a crossing into such a combination,
#: completed by the next call (−1: none); a caller without them runs again from its start
CTR_RESUME_SURFACE = 4
CTR_RESUME_REGION = 5
CTR_SHORT = 4
CTR_LONG = 6

#: the slots of the work counters ``stats`` (int64, of length N_STATS) of ``track``: look-ahead
#: tests, rejected look-aheads, Newton refinements of a crossing, their Newton iterations
STAT_STEPS = 0
STAT_REJECTED = 1
STAT_NEWTON = 2
STAT_NEWTON_ITERS = 3
N_STATS = 4


# -- small helpers ------------------------------------------------------------------------------
# Every helper is compiled without numba's reference counting (``_nrt=False``: none allocates, and
# ``propagate`` owns every array): with it each call of a helper took and released a reference to
# each array argument (two atomic operations apiece), about a quarter of the kernel's time on a
# reduced model of several elements, whose many events make many such calls.
@njit(cache=True, _nrt=False)
def fill_phi(t, omega, nh, out):
    """φ(t) into ``out`` (same arithmetic as :func:`pwlreduce.system.forcing.basis`)."""
    out[0] = 1.0
    for h in range(1, nh + 1):
        a = t * (h * omega)
        out[2 * h - 1] = math.cos(a)
        out[2 * h] = math.sin(a)


@njit(cache=True, _nrt=False)
def _holds(sigma, code):
    """The coded statement of a lattice factor: s ≥ 0 (code 2s + 1) or s < 0 (code 2s)."""
    if code & 1:
        return sigma[code >> 1] > 0
    return sigma[code >> 1] <= 0


@njit(cache=True, _nrt=False)
def _ge(prog, off_pair, n_u, sigma, a, b):
    """h_a ≥ h_b for the pieces a, b of a lattice factor."""
    if a == b:
        return True
    if a < b:
        return _holds(sigma, prog[off_pair + a * n_u + b])
    return not _holds(sigma, prog[off_pair + b * n_u + a])


@njit(cache=True, _nrt=False)
def _group_least(prog, off_pair, n_u, sigma, gp):
    """The least piece of the lattice group at ``prog[gp]`` (its size, then its pieces): the first
    piece below all the others, else the first piece."""
    size = prog[gp]
    for ia in range(size):
        a = prog[gp + 1 + ia]
        least = True
        for ib in range(size):
            if not _ge(prog, off_pair, n_u, sigma, prog[gp + 1 + ib], a):
                least = False
                break
        if least:
            return a
    return prog[gp + 1]


@njit(cache=True, _nrt=False)
def _lattice_value(prog, pos, sigma, scratch):
    """Value of the lattice factor at ``prog[pos]`` (runtime.LatticeFactor): its piece and elements' sides.

    The max over the groups of each group's least piece: the first group minimum above all the
    others.  ``scratch`` (int64) holds the groups' minima; a factor of more groups than it holds
    takes each minimum again where it is compared (the same value, no allocation)."""
    n_u = prog[pos + 2]
    n_e = prog[pos + 3]
    n_g = prog[pos + 4]
    off_pair = prog[pos + 5]
    stored = n_g <= scratch.shape[0]
    gp = prog[pos + 7]
    for g in range(n_g if stored else 0):
        scratch[g] = _group_least(prog, off_pair, n_u, sigma, gp)
        gp += 1 + prog[gp]
    top = scratch[0] if stored else _group_least(prog, off_pair, n_u, sigma, prog[pos + 7])
    ga = prog[pos + 7]
    for ia in range(n_g):
        ma = scratch[ia] if stored else _group_least(prog, off_pair, n_u, sigma, ga)
        largest = True
        gb = prog[pos + 7]
        for ib in range(n_g):
            mb = scratch[ib] if stored else _group_least(prog, off_pair, n_u, sigma, gb)
            gb += 1 + prog[gb]
            if not _ge(prog, off_pair, n_u, sigma, ma, mb):
                largest = False
                break
        if largest:
            top = ma
            break
        ga += 1 + prog[ga]
    eb = 0
    for q in range(n_e):
        if _holds(sigma, prog[prog[pos + 6] + q * n_u + top]):
            eb |= 1 << q
    return top + n_u * eb


@njit(cache=True, _nrt=False)
def region_of(prog, sigma, scratch):
    """Region of the sides ``sigma`` (±1) from a RegionSelector's program (runtime.RegionSelector.program).

    A keyed selector's combination not met yet gives ``-2 - key`` (the driver builds its region).
    """
    nf = prog[0]
    if nf == -1:  # a dense table
        pat = 0
        for j in range(sigma.shape[0]):
            if sigma[j] > 0:
                pat |= 1 << j
        return prog[2 + pat]
    if nf >= 0:
        pos = 2
        flat = 0
        mul = 1
        for _ in range(nf):
            nbk = prog[pos]
            sub = 0
            for q in range(nbk):
                if sigma[prog[pos + 3 + q]] > 0:
                    sub |= 1 << q
            flat += prog[prog[pos + 2] + sub] * mul
            mul *= prog[pos + 1]
            pos += 3 + nbk
        return prog[prog[1] + flat]
    return _region_keyed(prog, sigma, scratch)


#: the slots of a propagate call's table of the keyed regions it has looked up (a prime)
_MEMO_SIZE = 509


@njit(cache=True, _nrt=False)
def _region_memo(prog, sigma, scratch, memo_key, memo_region):
    """:func:`region_of`, with a keyed selector's regions kept by their side pattern.

    A keyed selector evaluates every factor of its program at each lookup (a fifth of the full
    car's ``auto`` ROM's kernel instructions), while a run meets few patterns.  Up to 63 surfaces the
    pattern is one int64 key; the table (``memo_key``, ``memo_region``: -2 where empty; open
    addressing) keeps the regions built (a combination not met yet is looked up again).
    """
    m = sigma.shape[0]
    if prog[0] >= -1 or m > 63:
        return region_of(prog, sigma, scratch)
    key = 0
    for j in range(m):
        if sigma[j] > 0:
            key |= 1 << j
    size = memo_key.shape[0]
    i = key % size
    for _ in range(size):
        if memo_region[i] == -2:
            r = region_of(prog, sigma, scratch)
            if r >= 0:
                memo_key[i] = key
                memo_region[i] = r
            return r
        if memo_key[i] == key:
            return memo_region[i]
        i = i + 1 if i + 1 < size else 0
    return region_of(prog, sigma, scratch)


@njit(cache=True, _nrt=False)
def _factor_value(prog, pos, sigma, scratch):
    """(value, position of the next entry) of one factor of a keyed or hashed selector's program."""
    if prog[pos] == 0:
        nbk = prog[pos + 2]
        sub = 0
        for q in range(nbk):
            if sigma[prog[pos + 4 + q]] > 0:
                sub |= 1 << q
        return prog[prog[pos + 3] + sub], pos + 4 + nbk
    return _lattice_value(prog, pos, sigma, scratch), pos + 8


@njit(cache=True, _nrt=False)
def _region_keyed(prog, sigma, scratch):
    """:func:`region_of` for a keyed selector: the factors' combination, then its region among the
    sorted keys met so far (``-2 - key`` for a combination not met yet).

    A *hashed* selector (``prog[0] == -3``, too many combinations for one int64) keys a combination
    by Σ_k v_k c_k (mod 2**64, then its top 62 bits) and checks the stored values of the key found.
    """
    hashed = prog[0] == -3
    F = prog[1]
    pos = 6 if hashed else 4
    key = 0
    mul = 1
    for k in range(F):
        radix = prog[pos + 1]
        v, pos = _factor_value(prog, pos, sigma, scratch)
        if hashed:
            key += v * prog[prog[4] + k]  # wraps modulo 2**64
        else:
            key += v * mul
            mul *= radix
    if hashed:
        key = (key >> 2) & 4611686018427387903  # the top 62 bits, non-negative
    lo = prog[2]
    n_keys = prog[3]
    hi = lo + n_keys
    while lo < hi:
        mid = (lo + hi) // 2
        if prog[mid] < key:
            lo = mid + 1
        else:
            hi = mid
    if lo < prog[2] + n_keys and prog[lo] == key:
        if hashed:  # the combination stored with the key must be this one
            at = prog[5] + (lo - prog[2]) * F
            pos = 6
            for k in range(F):
                v, pos = _factor_value(prog, pos, sigma, scratch)
                if v != prog[at + k]:
                    return -2 - key
        return prog[lo + n_keys]
    return -2 - key


@njit(cache=True, _nrt=False)
def _fill_dphi(phi, omega, nh, out):
    """dφ/dt = ΩΛ φ into ``out``."""
    out[0] = 0.0
    for h in range(1, nh + 1):
        w = h * omega
        out[2 * h - 1] = -w * phi[2 * h]
        out[2 * h] = w * phi[2 * h - 1]


@njit(cache=True, _nrt=False)
def _cubic_positive(c0, c1, c2, c3, H):
    """Whether c0 + c1 v + c2 v² + c3 v³ > 0 for every v in (0, H], given c0 ≥ 0."""
    pH = c0 + H * (c1 + H * (c2 + H * c3))
    if not pH > 0.0:
        return False
    if c3 == 0.0:
        if c2 > 0.0:
            v = -c1 / (2.0 * c2)
            if 0.0 < v < H and not (c0 + v * (c1 + v * c2)) > 0.0:
                return False
        elif c2 == 0.0 and c0 == 0.0 and not c1 > 0.0:
            return False
        return True
    disc = 4.0 * c2 * c2 - 12.0 * c3 * c1
    if disc < 0.0:
        # p is monotone; p(0) = c0 ≥ 0 and p(H) > 0
        return c0 > 0.0 or c1 > 0.0 or (c1 == 0.0 and c2 > 0.0) or (c1 == 0.0 and c2 == 0.0 and c3 > 0.0)
    sq = math.sqrt(disc)
    for v in ((-2.0 * c2 - sq) / (6.0 * c3), (-2.0 * c2 + sq) / (6.0 * c3)):
        if 0.0 < v < H and not (c0 + v * (c1 + v * (c2 + v * c3))) > 0.0:
            return False
    if c0 == 0.0:
        # p(v) ~ c1 v (or c2 v², c3 v³) near 0: its leading coefficient must be positive
        if c1 != 0.0:
            return c1 > 0.0
        if c2 != 0.0:
            return c2 > 0.0
        return c3 > 0.0
    return True


@njit(cache=True, _nrt=False)
def _unit(s0, s1, s2, nu, K2, K3):
    """A positive divisor that brings the size of a switching function's Taylor data to ~1.

    The tests below are homogeneous of degree one in (s, s', s'', ν, K2, K3), but their squares
    (the discriminants) under- or overflow for states near 1e-160 or 1e+160; dividing everything by
    one common size first keeps them exact whatever the scale of the state.
    """
    sc = abs(s0) + nu + abs(s1) + abs(s2) + K2 + K3
    if sc > 0.0 and sc < np.inf:
        return sc
    return 1.0


@njit(cache=True, _nrt=False)
def classify(sg, s0, s1, s2, nu, nu1, K2, K3, H):
    """Classify surface j on (τ, τ + H]; see the module docstring.

    Returns
    -------
    cls : int
        CLS_CLEAR, CLS_MONOTONE, CLS_UNRESOLVED or CLS_ACROSS (already beyond the band at τ).
    """
    sc = _unit(s0, s1, s2, nu, K2, K3)
    if sc < 1e-100 or sc > 1e100:  # far from 1: normalise (squares below would under/overflow)
        s0, s1, s2, nu, nu1, K2, K3 = s0 / sc, s1 / sc, s2 / sc, nu / sc, nu1 / sc, K2 / sc, K3 / sc
    a0 = sg * s0 + nu
    if a0 < 0.0:
        return CLS_ACROSS
    a1 = sg * s1
    a2 = sg * s2
    if a0 + a1 * H - 0.5 * K2 * H * H > 0.0:
        return CLS_CLEAR
    if K3 > 0.0:
        if _cubic_positive(a0, a1, 0.5 * a2, -K3 / 6.0, H):
            return CLS_CLEAR
    elif K2 == 0.0:
        # s is affine on the interval: the end value decides
        return CLS_MONOTONE
    # monotone: s' does not vanish on (0, H]
    if abs(s1) > nu1 and abs(s1) - K2 * H > 0.0:
        return CLS_MONOTONE
    if abs(s1) > nu1:
        sgn = 1.0 if s1 > 0.0 else -1.0
        b1 = abs(s1)
    else:
        sgn = 1.0 if s2 > 0.0 else -1.0
        b1 = 0.0
    b2 = sgn * s2
    if (b1 > 0.0 or b2 > 0.0) and b1 + b2 * H - 0.5 * K3 * H * H > 0.0:
        return CLS_MONOTONE
    return CLS_UNRESOLVED


@njit(cache=True, _nrt=False)
def _clear_step(sg, s0, s1, nu, K2):
    """Largest H with a0 + a1 H − K2 H²/2 > 0 (the order-2 certificate), a0 = σ s0 + ν."""
    sc = _unit(s0, s1, 0.0, nu, K2, 0.0)
    if sc < 1e-100 or sc > 1e100:
        s0, s1, nu, K2 = s0 / sc, s1 / sc, nu / sc, K2 / sc
    a0 = sg * s0 + nu
    a1 = sg * s1
    if a0 <= 0.0:
        return 0.0
    if K2 > 0.0:
        return (a1 + math.sqrt(a1 * a1 + 2.0 * K2 * a0)) / K2
    if a1 < 0.0:
        return -a0 / a1
    return np.inf


@njit(cache=True, _nrt=False)
def _graze_point(sg, s0, s1, s2, nu, H):
    """τ-offset of a touch of the band inside (0, H], or −1."""
    a1 = sg * s1
    a2 = sg * s2
    if a1 < 0.0 and a2 > 0.0:
        v = -a1 / a2
        if 0.0 < v <= H:
            smin = sg * s0 + a1 * v + 0.5 * a2 * v * v
            if smin <= nu:
                return v
    return -1.0


# -- modal representation -------------------------------------------------------------------------
@njit(cache=True, _nrt=False)
def _mode_exp(lam, r, k, tau, e):
    """(e^{λ_k τ} of region r's mode k, whether it was computed): a mode that is exactly
    conj(λ_{k−1}) takes the conjugate of ``e``, mode k − 1's (bit for bit, and its modulus too)."""
    lk = lam[r, k]
    if k > 0 and lk.imag < 0.0 and lk.real == lam[r, k - 1].real and lk.imag == -lam[r, k - 1].imag:
        return complex(e.real, -e.imag), False
    return cmath.exp(lk * tau), True


@njit(cache=True, _nrt=False)
def _modal_surfaces(r, tau, t, H, cw, acw, wv, awv, lam, alam, Gs, Pn, Szn, Sphin, omega, nh, D, B, act):
    """The watched surfaces at τ (``act[r, j]``): D[j] = (s, s', s'', —), B[j] = (ν-size, |s'|-size,
    K2, K3, scale); ``acw`` = |cw| and ``awv`` = |wv| (the sizes |cw_jk e^{λ_k τ}| as |cw_jk| |e^{λ_k τ}|),
    ``alam`` = |λ_k| of region r's modes."""
    m = cw.shape[0]
    n = cw.shape[1]
    for j in range(m):
        for q in range(4):
            D[j, q] = 0.0
        for q in range(5):
            B[j, q] = 0.0
    zmag = 0.0
    e = 0.0j
    ae = 0.0
    for k in range(n):
        lk = lam[r, k]
        e, fresh = _mode_exp(lam, r, k, tau, e)
        if fresh:
            ae = abs(e)
        zmag += awv[k] * ae
        lr = lk.real
        al = alam[k]  # |λ_k| (taken once per segment)
        g = 1.0 if lr <= 0.0 else math.exp(min(lr * H, 700.0))
        l2 = lk * lk
        for j in range(m):
            if not act[r, j]:
                continue
            a = cw[j, k] * e
            D[j, 0] += a.real
            D[j, 1] += (a * lk).real
            D[j, 2] += (a * l2).real
            am = acw[j, k] * ae
            B[j, 0] += am
            B[j, 1] += am * al
            B[j, 2] += am * al * al * g
            B[j, 3] += am * al * al * al * g
    phin = 1.0 + nh
    # ‖z‖ is at most Σ|w_k e^{λ_k τ}| (unit eigenvectors) + ‖P‖_F ‖φ‖
    zmag += Pn[r] * math.sqrt(phin)
    for j in range(m):
        if not act[r, j]:
            continue
        g0 = Gs[r, j, 0]
        D[j, 0] += g0
        B[j, 0] += abs(g0)
        B[j, 4] = Szn[j] * zmag + Sphin[j] * math.sqrt(phin)
    for h in range(1, nh + 1):
        wh = h * omega
        a = t * wh
        c = math.cos(a)
        sn = math.sin(a)
        for j in range(m):
            if not act[r, j]:
                continue
            gc = Gs[r, j, 2 * h - 1]
            gs = Gs[r, j, 2 * h]
            v = gc * c + gs * sn
            d = wh * (-gc * sn + gs * c)
            D[j, 0] += v
            D[j, 1] += d
            D[j, 2] += -wh * wh * v
            A = math.sqrt(gc * gc + gs * gs)
            B[j, 0] += A
            B[j, 1] += A * wh
            B[j, 2] += A * wh * wh
            B[j, 3] += A * wh * wh * wh
    return zmag


@njit(cache=True, _nrt=False)
def _modal_watch_terms(r, tau, t, H, cw, acw, coc, awv, lam, alam, WG, OG, Pn, Wzn, Wphin, omega, nh, thr, D, B, SP):
    """The watch functions ȯ_q at τ as :func:`_modal_surfaces` gives the surfaces' D and B (every
    watch), and SP[q] = (S, S', S'', K2, K3, A, o_q, |o_q|-size) in the same pass: S is ȯ_q without
    its fast decaying modes (Re λ_k < 0, |λ_k| > ``thr``), with its derivatives at τ and the bounds
    K2, K3 of its 2nd and 3rd derivatives on (τ, τ + H]; A = Σ |c_k e^{λ_k τ}| over the fast modes
    bounds their sum on the whole step (|e^{λ_k v}| ≤ 1 for v ≥ 0); o_q(τ) and the sum of its
    terms' moduli (the round-off band of :func:`_ext_room`)."""
    nq = cw.shape[0]
    n = cw.shape[1]
    for q in range(nq):
        for i in range(4):
            D[q, i] = 0.0
        for i in range(5):
            B[q, i] = 0.0
        for i in range(8):
            SP[q, i] = 0.0
    zmag = 0.0
    e = 0.0j
    ae = 0.0
    for k in range(n):
        lk = lam[r, k]
        e, fresh = _mode_exp(lam, r, k, tau, e)
        if fresh:
            ae = abs(e)
        zmag += awv[k] * ae
        lr = lk.real
        al = alam[k]  # |λ_k| (taken once per segment)
        g = 1.0 if lr <= 0.0 else math.exp(min(lr * H, 700.0))
        l2 = lk * lk
        fast = lr < 0.0 and al > thr
        for q in range(nq):
            a = cw[q, k] * e
            d0 = a.real
            d1 = (a * lk).real
            d2 = (a * l2).real
            D[q, 0] += d0
            D[q, 1] += d1
            D[q, 2] += d2
            am = acw[q, k] * ae
            b2 = am * al * al * g
            b3 = am * al * al * al * g
            B[q, 0] += am
            B[q, 1] += am * al
            B[q, 2] += b2
            B[q, 3] += b3
            if fast:
                SP[q, 5] += am
            else:
                SP[q, 0] += d0
                SP[q, 1] += d1
                SP[q, 2] += d2
                SP[q, 3] += b2
                SP[q, 4] += b3
            c = coc[q, k] * e
            SP[q, 6] += c.real
            SP[q, 7] += abs(c)
    phin = 1.0 + nh
    zmag += Pn[r] * math.sqrt(phin)
    for q in range(nq):
        g0 = WG[r, q, 0]
        D[q, 0] += g0
        B[q, 0] += abs(g0)
        B[q, 4] = Wzn[q] * zmag + Wphin[q] * math.sqrt(phin)
        SP[q, 0] += g0
        SP[q, 6] += OG[r, q, 0]
        SP[q, 7] += abs(OG[r, q, 0])
    for h in range(1, nh + 1):
        wh = h * omega
        a = t * wh
        c = math.cos(a)
        sn = math.sin(a)
        for q in range(nq):
            gc = WG[r, q, 2 * h - 1]
            gs = WG[r, q, 2 * h]
            v = gc * c + gs * sn
            d = wh * (-gc * sn + gs * c)
            D[q, 0] += v
            D[q, 1] += d
            D[q, 2] += -wh * wh * v
            A = math.sqrt(gc * gc + gs * gs)
            B[q, 0] += A
            B[q, 1] += A * wh
            B[q, 2] += A * wh * wh
            B[q, 3] += A * wh * wh * wh
            SP[q, 0] += v
            SP[q, 1] += d
            SP[q, 2] += -wh * wh * v
            SP[q, 3] += A * wh * wh
            SP[q, 4] += A * wh * wh * wh
            oc = OG[r, q, 2 * h - 1]
            os_ = OG[r, q, 2 * h]
            SP[q, 6] += oc * c + os_ * sn
            SP[q, 7] += abs(oc) + abs(os_)
    return zmag


@njit(cache=True, _nrt=False)
def _modal_s(r, j, tau, t, cw, lam, Gs, omega, nh):
    """(s_j, s_j') at τ."""
    n = cw.shape[1]
    s = 0.0
    ds = 0.0
    e = 0.0j
    for k in range(n):
        lk = lam[r, k]
        e, _ = _mode_exp(lam, r, k, tau, e)
        a = cw[j, k] * e
        s += a.real
        ds += (a * lk).real
    s += Gs[r, j, 0]
    for h in range(1, nh + 1):
        wh = h * omega
        a = t * wh
        c = math.cos(a)
        sn = math.sin(a)
        gc = Gs[r, j, 2 * h - 1]
        gs = Gs[r, j, 2 * h]
        s += gc * c + gs * sn
        ds += wh * (-gc * sn + gs * c)
    return s, ds


@njit(cache=True, _nrt=False)
def _modal_exps(r, tau, t, lam, omega, nh, ek, ph):
    """e^{λ_k τ} into ``ek`` (n,) and φ(t) into ``ph`` (:func:`fill_phi`), as :func:`_modal_s` takes
    them: computed once where several surfaces (or watches) are evaluated at one point
    (:func:`_modal_s_at`)."""
    e = 0.0j
    for k in range(ek.shape[0]):
        e, _ = _mode_exp(lam, r, k, tau, e)
        ek[k] = e
    fill_phi(t, omega, nh, ph)


@njit(cache=True, _nrt=False)
def _modal_s_at(r, j, cw, Gs, ek, ph, nh):
    """s_j at the point of :func:`_modal_exps` ``ek``, ``ph`` (the arithmetic of :func:`_modal_s`)."""
    s = 0.0
    for k in range(ek.shape[0]):
        s += (cw[j, k] * ek[k]).real
    s += Gs[r, j, 0]
    for h in range(1, nh + 1):
        s += Gs[r, j, 2 * h - 1] * ph[2 * h - 1] + Gs[r, j, 2 * h] * ph[2 * h]
    return s


@njit(cache=True, _nrt=False)
def _modal_root(r, j, sg, lo, hi, fa, fb, ta, cw, lam, Gs, omega, nh, xtol):
    """The crossing in (lo, hi] of a surface that is monotone there (safeguarded Newton); ``fa``
    and ``fb`` are s_j at ``lo`` and ``hi`` (the caller has them).

    Returns the end of the final bracket on the new side (σ s ≤ 0), within ``xtol`` of the root.
    """
    a = lo
    b = hi
    if sg * fa <= 0.0:
        return a, 0
    if sg * fb >= 0.0:
        return b, 0
    x = a - fa * (b - a) / (fb - fa)
    if not (a < x < b):
        x = 0.5 * (a + b)
    for it in range(200):
        fx, dx = _modal_s(r, j, x, ta + x, cw, lam, Gs, omega, nh)
        old_side = sg * fx > 0.0
        if old_side:
            a = x
        else:
            b = x
        if b - a <= xtol:
            return b, it + 1
        step = fx / dx if dx != 0.0 else np.inf
        xn = x - step
        if not (a < xn < b):
            if b <= xn <= b + xtol and a < b - 0.75 * xtol:
                xn = b - 0.75 * xtol  # Newton points at the new-side end (a root there): probe just inside
            elif a - xtol <= xn <= a and a + 0.75 * xtol < b:
                xn = a + 0.75 * xtol
            else:
                xn = 0.5 * (a + b)
        elif abs(step) <= 0.5 * xtol:
            # converged: one probe just past the root closes the bracket
            xn = x + 0.75 * xtol if old_side else x - 0.75 * xtol
            if not (a < xn < b):
                xn = 0.5 * (a + b)
        x = xn
    return b, 200


@njit(cache=True, _nrt=False)
def _modal_bisect(r, j, sg, lo, hi, ta, cw, lam, Gs, omega, nh, xtol):
    """Bisection for a sign change of surface j in (lo, hi] (no monotonicity known)."""
    a = lo
    b = hi
    for _ in range(200):
        if b - a <= xtol:
            break
        x = 0.5 * (a + b)
        fx, _ = _modal_s(r, j, x, ta + x, cw, lam, Gs, omega, nh)
        if sg * fx > 0.0:
            a = x
        else:
            b = x
    return b


@njit(cache=True, _nrt=False)
def _modal_state(r, tau, t, wv, lam, V, P, omega, nh, phi, out):
    """z(t_a + τ) = P φ(t) + Re(V e^{λτ} w) into ``out``."""
    n = out.shape[0]
    nb = P.shape[2]
    fill_phi(t, omega, nh, phi)
    for i in range(n):
        acc = 0.0
        for b in range(nb):
            acc += P[r, i, b] * phi[b]
        out[i] = acc
    ek = 0.0j
    for k in range(n):
        ek, _ = _mode_exp(lam, r, k, tau, ek)
        e = ek * wv[k]
        for i in range(n):
            out[i] += (V[r, i, k] * e).real


@njit(cache=True, _nrt=False)
def _modal_coords(r, ta, z, Vinv, P, omega, nh, phi, wv, phi_ok):
    """w = V⁻¹ (z − P φ(t_a)) (``phi_ok``: ``phi`` already holds φ(t_a))."""
    n = z.shape[0]
    nb = P.shape[2]
    if not phi_ok:
        fill_phi(ta, omega, nh, phi)
    for k in range(n):
        wv[k] = 0.0
    for i in range(n):
        zi = z[i]
        for b in range(nb):
            zi -= P[r, i, b] * phi[b]
        for k in range(n):
            wv[k] += Vinv[r, k, i] * zi


@njit(cache=True, _nrt=False)
def _abs_pairs(c, out):
    """out[k] = |c[k]|, taken from out[k − 1] where c[k] is exactly conj(c[k − 1]) (the same bits)."""
    for k in range(c.shape[0]):
        if k > 0 and c[k].real == c[k - 1].real and c[k].imag == -c[k - 1].imag:
            out[k] = out[k - 1]
        else:
            out[k] = abs(c[k])


@njit(cache=True, _nrt=False)
def _watch_coefs(r, wv, WC, OC, cww, acww, coc):
    """The watches' modal coefficients of a segment with modal coordinates ``wv``."""
    for q in range(cww.shape[0]):
        for k in range(wv.shape[0]):
            cww[q, k] = WC[r, q, k] * wv[k]
            coc[q, k] = OC[r, q, k] * wv[k]
        _abs_pairs(cww[q], acww[q])


@njit(cache=True, _nrt=False)
def _modal_propagator(r, tau, lam, V, Vinv, out):
    """e^{M_r τ} = Re(V diag(e^{λτ}) V⁻¹) into ``out``."""
    n = out.shape[0]
    for i in range(n):
        for l in range(n):
            acc = 0.0 + 0.0j
            for k in range(n):
                acc += V[r, i, k] * cmath.exp(lam[r, k] * tau) * Vinv[r, k, l]
            out[i, l] = acc.real


# -- ladder representation ------------------------------------------------------------------------
@njit(cache=True, _nrt=False)
def _ladder_surfaces(r, Z, H, SGp, SGn, Stn, mu, D, B, act):
    """The watched surfaces (``act[j]``) at the ladder state Z, as :func:`_modal_surfaces`; returns ‖Z‖."""
    m = SGp.shape[1]
    na = Z.shape[0]
    nz = 0.0
    for i in range(na):
        nz += Z[i] * Z[i]
    nz = math.sqrt(nz)
    g = math.exp(min(mu[r] * H, 700.0))
    for j in range(m):
        if not act[j]:
            continue
        for q in range(3):
            acc = 0.0
            for i in range(na):
                acc += SGp[r, j, q, i] * Z[i]
            D[j, q] = acc
        mag = 0.0
        for i in range(na):
            mag += abs(SGp[r, j, 0, i] * Z[i])
        B[j, 0] = mag
        B[j, 1] = SGn[r, j, 1] * nz
        B[j, 2] = SGn[r, j, 2] * nz * g
        B[j, 3] = SGn[r, j, 3] * nz * g
        B[j, 4] = Stn[j] * nz
    return nz


@njit(cache=True, _nrt=False)
def _matvec(A, x, out):
    n = out.shape[0]
    k = x.shape[0]
    for i in range(n):
        acc = 0.0
        for l in range(k):
            acc += A[i, l] * x[l]
        out[i] = acc


@njit(cache=True, _nrt=False)
def _phi_left_mult(E, Phi, tmp, n):
    """Phi ← E[:n, :n] Phi."""
    for i in range(n):
        for l in range(n):
            acc = 0.0
            for k in range(n):
                acc += E[i, k] * Phi[k, l]
            tmp[i, l] = acc
    for i in range(n):
        for l in range(n):
            Phi[i, l] = tmp[i, l]


@njit(cache=True, _nrt=False)
def _ladder_root(r, j, sg, Z, lev, LAD, hf, SGp, xtol, Zout, Zm, want_jac, Phi, tmp, n):
    """Dyadic bisection of a sign change of surface j in (0, h_f 2^-lev]; Z at the left end.

    Writes the state at the right end of the final bracket to ``Zout`` and returns its offset.
    When ``want_jac``, ``Phi`` is advanced along the same path.
    """
    NL = LAD.shape[1]
    na = Z.shape[0]
    for i in range(na):
        Zout[i] = Z[i]
    tlo = 0.0
    l = lev
    while l + 1 < NL and hf[r] * 2.0 ** (-l) > xtol:
        l += 1
        _matvec(LAD[r, l], Zout, Zm)
        sm = 0.0
        for i in range(na):
            sm += SGp[r, j, 0, i] * Zm[i]
        if sg * sm > 0.0:
            for i in range(na):
                Zout[i] = Zm[i]
            tlo += hf[r] * 2.0 ** (-l)
            if want_jac:
                _phi_left_mult(LAD[r, l], Phi, tmp, n)
    _matvec(LAD[r, l], Zout, Zm)
    for i in range(na):
        Zout[i] = Zm[i]
    if want_jac:
        _phi_left_mult(LAD[r, l], Phi, tmp, n)
    return tlo + hf[r] * 2.0 ** (-l)


# -- watches: output extrema ----------------------------------------------------------------------
@njit(cache=True, _nrt=False)
def _watch_sides(D, B, noise_rtol, sw):
    """Side of each watch function ȯ_q at the current point: its sign, or the sign of its derivative
    where it lies within its round-off band."""
    for q in range(sw.shape[0]):
        nu = noise_rtol * (B[q, 0] + B[q, 4])
        v = D[q, 0]
        if abs(v) <= nu:
            v = D[q, 1]
        sw[q] = 1 if v >= 0.0 else -1


@njit(cache=True, _nrt=False)
def _ext_fold(q, v, t, r, kind, omax, omin, ext):
    """Fold the value v of output q at time t (region r, place ``kind``) into its running extrema,
    their places and runner-ups (``ext``, columns EXT_*)."""
    sep = ext[q, EXT_SEP]
    if v > omax[q]:
        if not abs(t - ext[q, EXT_T_MAX]) <= sep and omax[q] > ext[q, EXT_2ND_MAX]:
            ext[q, EXT_2ND_MAX] = omax[q]  # (the record it replaces, elsewhere: the runner-up)
        omax[q] = v
        ext[q, EXT_T_MAX] = t
        ext[q, EXT_R_MAX] = r
        ext[q, EXT_K_MAX] = kind
    elif v > ext[q, EXT_2ND_MAX] and not abs(t - ext[q, EXT_T_MAX]) <= sep:
        ext[q, EXT_2ND_MAX] = v
    if v < omin[q]:
        if not abs(t - ext[q, EXT_T_MIN]) <= sep and omin[q] < ext[q, EXT_2ND_MIN]:
            ext[q, EXT_2ND_MIN] = omin[q]
        omin[q] = v
        ext[q, EXT_T_MIN] = t
        ext[q, EXT_R_MIN] = r
        ext[q, EXT_K_MIN] = kind
    elif v < ext[q, EXT_2ND_MIN] and not abs(t - ext[q, EXT_T_MIN]) <= sep:
        ext[q, EXT_2ND_MIN] = v


@njit(cache=True, _nrt=False)
def _ext_modal(r, tau, t, coc, lam, OG, omega, nh, omax, omin, kind, ext):
    """Fold the outputs o_q(t_a + τ) of a modal segment (t = t_a + τ) into the running extrema."""
    for q in range(omax.shape[0]):
        v, _ = _modal_s(r, q, tau, t, coc, lam, OG, omega, nh)
        _ext_fold(q, v, t, r, kind, omax, omin, ext)


@njit(cache=True, _nrt=False)
def _ext_room(o, size, dv, S0, S1, noise_rtol, band, omax, omin):
    """Largest H for which an output o_q stays strictly inside its running extrema (omin, omax)
    on (τ, τ + H] in a modal region without growing modes (0 if it is not inside at τ).

    ``o`` = o_q(τ) and ``size`` the sum of its terms' moduli (:func:`_modal_watch_terms`), ``dv`` =
    ȯ_q(τ), ``S0``, ``S1`` bounds of |ȯ_q|, |ö_q| on the step (the watch's B[q, 0], B[q, 1]: the
    terms' moduli at τ, which no mode makes grow): o_q(τ + v) − o_q(τ) lies in [−v S0, v S0] and
    below v ȯ + v² S1/2 (above v ȯ − v² S1/2); a margin of ``noise_rtol`` × ``size`` covers the
    round-off of o, widened by ``band`` (:data:`EXT_BAND`).  Inside that room no extremum of o_q
    can change the running ones, or come within ``band`` of them: the step need not resolve the
    sign of ȯ_q.
    """
    nu = noise_rtol * size + band
    up = omax - nu - o
    dn = o - omin - nu
    if not (up > 0.0 and dn > 0.0):
        return 0.0
    h1 = min(up, dn) / S0 if S0 > 0.0 else np.inf
    # the quadratic bounds: v ȯ + v² S1/2 < up and −v ȯ + v² S1/2 < dn for v ≤ H
    h2 = np.inf
    for b, c in ((dv, up), (-dv, dn)):
        if S1 > 0.0:
            h2 = min(h2, (-b + math.sqrt(b * b + 2.0 * S1 * c)) / S1)
        elif b > 0.0:
            h2 = min(h2, c / b)
    return max(h1, h2)


@njit(cache=True, _nrt=False)
def _split_step(sg, nu, sp, H):
    """(clear on (0, H], the longest step the order-2 test allows) for a watch split by
    :func:`_modal_watch_terms` (``sp``: S, S', S'', K2, K3, A): σ ȯ + ν > 0 holds where
    σ S + ν − A > 0, which the Taylor tests of :func:`classify` certify with the rest's bounds alone."""
    s0, s1, s2, K2, K3 = sp[0], sp[1], sp[2], sp[3], sp[4]
    nu_a = nu - sp[5]
    sc = abs(s0) + abs(nu_a) + abs(s1) + abs(s2) + K2 + K3
    if sc > 0.0 and sc < np.inf and (sc < 1e-100 or sc > 1e100):
        s0, s1, s2, nu_a, K2, K3 = s0 / sc, s1 / sc, s2 / sc, nu_a / sc, K2 / sc, K3 / sc
    a0 = sg * s0 + nu_a
    if not a0 > 0.0:
        return False, 0.0
    a1 = sg * s1
    a2 = sg * s2
    h2 = (a1 + math.sqrt(a1 * a1 + 2.0 * K2 * a0)) / K2 if K2 > 0.0 else (-a0 / a1 if a1 < 0.0 else np.inf)
    ok = a0 + a1 * H - 0.5 * K2 * H * H > 0.0 or _cubic_positive(a0, a1, 0.5 * a2, -K3 / 6.0, H)
    return ok, h2


@njit(cache=True, _nrt=False)
def _ext_ladder(r, Z, OP, omax, omin, t, ext):
    """Fold the outputs o_q = OP_r[q]·Z of the augmented state (at about t) into the running extrema."""
    na = Z.shape[0]
    for q in range(omax.shape[0]):
        v = 0.0
        for i in range(na):
            v += OP[r, q, i] * Z[i]
        _ext_fold(q, v, t, r, EXT_KIND_LADDER, omax, omin, ext)


@njit(cache=True, _nrt=False)
def _refresh_sides(r, skip, act, z, phi, dphi, M, N, S_z, S_phi, Szn, Sphin, noise_rtol, sigma):
    """The sides of the surfaces region r does not watch, from their values at (z, φ).

    Region r watches only the surfaces whose crossing can change it (``act[r]``); the others'
    sides go stale inside r and are taken again where r is left (and where a run stops).  A value
    within the noise band takes the side the flow of region r moves to; an exact tie keeps the side.
    """
    m = S_z.shape[0]
    n = z.shape[0]
    nb = phi.shape[0]
    zn = -1.0  # ‖z‖ and ‖φ‖, taken at the first surface to refresh
    pn = 0.0
    for j in range(m):
        if act[r, j] or j == skip:
            continue
        if zn < 0.0:
            zn = 0.0
            for i in range(n):
                zn += z[i] * z[i]
            zn = math.sqrt(zn)
            for b in range(nb):
                pn += phi[b] * phi[b]
            pn = math.sqrt(pn)
        s = 0.0
        for i in range(n):
            s += S_z[j, i] * z[i]
        for b in range(nb):
            s += S_phi[j, b] * phi[b]
        nu = noise_rtol * (Szn[j] * zn + Sphin[j] * pn)
        if s > nu:
            sigma[j] = 1
        elif s < -nu:
            sigma[j] = -1
        else:
            ds = 0.0
            for i in range(n):
                f = 0.0
                for l in range(n):
                    f += M[r, i, l] * z[l]
                for b in range(nb):
                    f += N[r, i, b] * phi[b]
                ds += S_z[j, i] * f
            for b in range(nb):
                ds += S_phi[j, b] * dphi[b]
            if ds > 0.0:
                sigma[j] = 1
            elif ds < 0.0:
                sigma[j] = -1


@njit(cache=True, _nrt=False)
def _log_event(i, te, z, j, kind, side, rb, ra, events):
    """Write event i of the event buffers ``events`` (see :func:`propagate`)."""
    ev_t, ev_z, ev_s, ev_k, ev_d, ev_rb, ev_ra = events
    ev_t[i] = te
    for q in range(z.shape[0]):
        ev_z[i, q] = z[q]
    ev_s[i] = j
    ev_k[i] = kind
    ev_d[i] = side
    ev_rb[i] = rb
    ev_ra[i] = ra


# -- the driver -------------------------------------------------------------------------------------
@njit(cache=True)
def propagate(t_stop, state, region, watch, settings, track, events, segments):
    """Propagate (t, z) of ``state`` to ``t_stop`` through every switching event, with watches and marks.

    Terminal events are the crossings of the switching surfaces (the region changes); the
    non-terminal *watches* are the time derivatives ȯ_q of the lifted outputs o_q = L_r z + K_r φ,
    whose sign changes are the interior extrema of the outputs (certified exactly like the
    surfaces: ȯ_q is an exponential polynomial in a modal region, a row of G_r^p Z in a ladder
    region); *marks* are time events at which the state is stored.

    The arguments come in tuples grouped by role (the driver, :class:`.exact.Propagation`, builds
    ``region``, ``watch`` once per model and the others per call; their arrays are updated in place):

    Parameters
    ----------
    t_stop : float
        The time to stop at.
    state : tuple
        ``(t, H, z, sigma, graze, Phi, ctr)``: the start time, the first look-ahead step, the
        state z (n,), the side ±1 of each surface ``sigma`` (m,) int64, ``graze`` (m,) bool
        (grazing already reported), the Jacobian ``Phi`` (n, n) and the counters ``ctr``
        (int64, :data:`CTR_SHORT` or :data:`CTR_LONG` slots ``CTR_*``: the events so far, the next
        mark, the watches switched on, the pending region entered at ``STATUS_REGION`` and, with
        ``CTR_LONG`` slots, the crossing into it that the next call completes).
    region : tuple
        The region data, the fields :data:`REGION_FIELDS` of :class:`._regions.RegionData` in
        that order (the modal and ladder data, the fields, the surfaces, the selector's program,
        Ω and the number of harmonics).
    watch : tuple
        The watches, the fields :data:`WATCH_FIELDS` of :class:`._regions.WatchData` (q = 0: none).
    settings : tuple
        ``(xrtol, noise_rtol, tscale, max_events, want_jac, record, log_from, ext_from)``: the
        event tolerance relative to max(|t|, ``tscale``), the round-off band, the bound of
        ``ctr[CTR_EVENTS]``, whether to advance ``Phi`` and to record segments, the time from
        which events are logged and the extrema tracked.
    track : tuple
        ``(marks, mark_z, omax, omin, counts, stats, ext)``: the sorted mark times (n_marks,), the
        state at each mark ``mark_z`` (n_marks, n), the extrema of the outputs (q,), the logged
        crossings of each surface ``counts`` (m, 2), the work counters ``stats``
        (:data:`N_STATS` slots ``STAT_*``) and where the extrema were reached ``ext`` (q,
        :data:`EXT_COLS`; columns ``EXT_*``, with the inputs ``EXT_BAND`` and ``EXT_SEP``).
    events : tuple
        The event buffers ``(ev_t, ev_z, ev_s, ev_k, ev_d, ev_rb, ev_ra)`` of equal length:
        time, state (·, n), surface, kind, side entered, region before and after.
    segments : tuple
        The segment buffers ``(seg_t, seg_r, seg_z)`` (start time, region, state; one entry more
        than the event buffers; scratch without ``record``).

    Returns
    -------
    status, n_events, n_segments, t, H
        ``status`` is one of the ``STATUS_*`` codes (``STATUS_BUFFER``: the event buffers are
        full; call again from ``t``), then the events and segments written, the time reached and
        the look-ahead step to go on with.

    Notes
    -----
    * ``mark_z[i]`` receives the state at ``marks[i]``;
    * ``omax``, ``omin``: the extrema of the outputs over the times t ≥ ``ext_from`` (segment
      ends, marks and the roots of ȯ_q), once the watches are active — they switch on at the
      start time or at the first mark at or after ``ext_from``;
    * events at t ≥ ``log_from`` are written to the buffers and counted in ``counts[j, side > 0]``;
      earlier ones only count towards ``max_events``.
    """
    t_start, H0, z, sigma, graze, Phi, ctr = state
    (
        mode, lam, V, Vinv, P, C, Gs, Pn,
        LAD, hf, SGp, SGn, mu, AUG,
        M, N, S_z, S_phi, Szn, Sphin, Stn, ros, jumps, act, omega, nh,
    ) = region  # fmt: skip
    WC, WG, OC, OG, Wzn, Wphin, WSGp, WSGn, Wstn, OP = watch
    xrtol, noise_rtol, tscale, max_events, want_jac, record, log_from, ext_from = settings
    marks, mark_z, omax, omin, counts, stats, ext = track
    seg_t, seg_r, seg_z = segments
    n = z.shape[0]
    m = sigma.shape[0]
    nq = WC.shape[1]
    nb = P.shape[2]
    na = n + nb
    cap = events[0].shape[0]  # (every event buffer has that length)
    nmk = marks.shape[0]
    phi = np.empty(nb)
    dphi = np.empty(nb)
    wv = np.empty(n, dtype=np.complex128)
    cw = np.empty((m, n), dtype=np.complex128)
    cww = np.empty((nq, n), dtype=np.complex128)
    acw = np.empty((m, n))
    acww = np.empty((nq, n))
    cand = np.empty(m, dtype=np.int64)  # the monotone surfaces that change sign on a step,
    cand_se = np.empty(m)  # their values at its end
    cand_est = np.empty(m)  # and the secant estimate of their crossing
    awv = np.empty(n)
    ek = np.empty(n, dtype=np.complex128)  # e^{λ_k τ} and φ at τ = tau_x of the segment (_modal_exps)
    phx = np.empty(nb)
    alam = np.empty(n)  # |λ_k| of the segment's region
    lat = np.empty(64, dtype=np.int64)  # the lattice factors' group minima (region_of)
    n_memo = _MEMO_SIZE if ros[0] < -1 else 1  # the keyed regions looked up (_region_memo; keyed selectors)
    memo_key = np.empty(n_memo, dtype=np.int64)
    memo_region = np.full(n_memo, -2, dtype=np.int64)
    coc = np.empty((nq, n), dtype=np.complex128)
    D = np.empty((m, 4))
    B = np.empty((m, 5))
    Dw = np.empty((nq, 4))
    Bw = np.empty((nq, 5))
    cls = np.empty(m, dtype=np.int64)
    clsw = np.empty(nq, dtype=np.int64)
    sw = np.ones(nq, dtype=np.int64)
    wall = np.ones(nq, dtype=np.bool_)  # every watch is watched
    wst = np.zeros(nq, dtype=np.bool_)  # side of ȯ_q to take again (a step cleared by the range)
    hroom = np.zeros(nq)
    SPw = np.empty((nq, 8))
    Z = np.empty(na)
    Zn = np.empty(na)
    Zb = np.empty(na)
    Zm = np.empty(na)
    Zc = np.empty(na)
    Zw = np.empty(na)
    zt = np.empty(n)
    fb = np.empty(n)
    fa = np.empty(n)
    E = np.empty((n, n))
    tmp = np.empty((n, n))
    t = t_start
    H = H0
    n_ev = 0
    n_seg = 0
    NL = LAD.shape[1]
    if nq > 0 and ctr[CTR_WATCHING] == 0 and t_start >= ext_from:
        ctr[CTR_WATCHING] = 1
    # the crossing to complete at the top of the loop (surface jx at t, from region rx and side ox;
    # the sides already flipped, φ and φ' taken at t): the one the last call stopped at (its region
    # was not built), then each one a segment ends with.  One crossing tail, inline rather than a
    # call: as a call (~25 array arguments) it made the 64-period flow of the full stiffness model
    # ~4 % slower (measured when the tail was made one).
    jx, rx, ox = -1, -1, 0
    phi_ok = False  # φ, φ' hold their values at t (a crossing's tail)
    if ctr.shape[0] == CTR_LONG and ctr[CTR_RESUME_SURFACE] >= 0:
        jx, rx = ctr[CTR_RESUME_SURFACE], ctr[CTR_RESUME_REGION]
        ox = -sigma[jx]
        ctr[CTR_RESUME_SURFACE] = -1
        fill_phi(t, omega, nh, phi)
        _fill_dphi(phi, omega, nh, dphi)
        phi_ok = True
    r_known = -1  # the region of ``sigma`` where the crossing's tail found it (-1: not known)
    while True:
        if jx >= 0:
            j, r, old = jx, rx, ox
            jx = -1
            ra = _region_memo(ros, sigma, lat, memo_key, memo_region)
            r_known = ra
            if ra < 0:  # a region not built yet: the driver builds it, the next call completes the crossing
                ctr[CTR_REGION] = ra
                if ctr.shape[0] == CTR_LONG:  # (a caller without these slots runs again from its start)
                    ctr[CTR_RESUME_SURFACE] = j
                    ctr[CTR_RESUME_REGION] = r
                return STATUS_REGION, n_ev, n_seg, t, H
            # the sliding test of a jump surface, the event, the saltation
            db = 0.0
            da = 0.0
            if jumps[j] or want_jac:
                _fields_both_sides(r, ra, z, phi, M, N, fb, fa)
            for i in range(n if jumps[j] or want_jac else 0):
                db += S_z[j, i] * fb[i]
                da += S_z[j, i] * fa[i]
            for b in range(nb if jumps[j] or want_jac else 0):
                db += S_phi[j, b] * dphi[b]
                da += S_phi[j, b] * dphi[b]
            ctr[CTR_EVENTS] += 1
            if jumps[j] and db * da < 0.0:
                # a sliding onset is always reported: the Filippov layer takes over from here
                sigma[j] = old
                _log_event(n_ev, t, z, j, KIND_SLIDING, -old, r, -1, events)
                n_ev += 1
                return STATUS_SLIDING, n_ev, n_seg, t, H
            if t >= log_from:
                _log_event(n_ev, t, z, j, KIND_CROSSING, -old, r, ra, events)
                n_ev += 1
                counts[j, 1 if old < 0 else 0] += 1
            graze[j] = False
            if want_jac and ra != r and db != 0.0:
                # saltation S = I + (f_after − f_before) ∇sᵀ / (∇s·f_before + ∂s/∂t)
                for i in range(n):
                    coef = (fa[i] - fb[i]) / db
                    for l in range(n):
                        E[i, l] = (1.0 if i == l else 0.0) + coef * S_z[j, l]
                _phi_left_mult(E, Phi, tmp, n)
            if ctr[CTR_EVENTS] > max_events:
                return STATUS_TOO_MANY, n_ev, n_seg, t, H
        if n_ev >= cap:
            return STATUS_BUFFER, n_ev, n_seg, t, H
        r = r_known if r_known >= 0 else _region_memo(ros, sigma, lat, memo_key, memo_region)
        r_known = -1
        if r < 0 or mode[r] == MODE_PENDING:
            ctr[CTR_REGION] = r
            return STATUS_REGION, n_ev, n_seg, t, H
        if record:
            seg_t[n_seg] = t
            seg_r[n_seg] = r
            for i in range(n):
                seg_z[n_seg, i] = z[i]
            n_seg += 1
        ta = t
        u = 0.0
        tau_x = -1.0  # (ek, phx hold nothing of this segment)
        ladder = mode[r] == MODE_LADDER
        # in a modal region without growing modes the bounds do not depend on H: a rejected
        # look-ahead is retested from the same Taylor data (no new evaluation at the same point)
        fixed_bounds = False
        if not ladder:
            fixed_bounds = True
            for k in range(n):
                if lam[r, k].real > 0.0:
                    fixed_bounds = False
        # the fast decaying modes of the watches' split (:func:`_modal_split`): beyond 16 times the
        # slower of the forcing and the region's slowest mode
        thr = 0.0
        if not ladder:
            lmin = np.inf
            for k in range(n):
                alam[k] = abs(lam[r, k])
                lmin = min(lmin, alam[k])
            thr = 16.0 * max(nh * omega, lmin if lmin < np.inf else 0.0)
        reuse = False
        if ladder:
            fill_phi(ta, omega, nh, phi)
            for i in range(n):
                Z[i] = z[i]
            for b in range(nb):
                Z[n + b] = phi[b]
            lev = 0
            while lev + 1 < NL and hf[r] * 2.0 ** (-lev) > H:
                lev += 1
        else:
            _modal_coords(r, ta, z, Vinv, P, omega, nh, phi, wv, phi_ok)
            _abs_pairs(wv, awv)
            for j in range(m):
                if not act[r, j]:
                    continue
                for k in range(n):
                    cw[j, k] = C[r, j, k] * wv[k]
                _abs_pairs(cw[j], acw[j])
        phi_ok = False
        wact = ctr[CTR_WATCHING] == 1
        if wact and not ladder:
            _watch_coefs(r, wv, WC, OC, cww, acww, coc)
        if wact:
            # the outputs at the segment start (a lift may jump across a surface) and the watch sides
            if ladder:
                _ext_ladder(r, Z, OP, omax, omin, ta, ext)
                _ladder_surfaces(r, Z, H, WSGp, WSGn, Wstn[r], mu, Dw, Bw, wall)
            else:
                _ext_modal(r, 0.0, ta, coc, lam, OG, omega, nh, omax, omin, EXT_KIND_BOUNDARY, ext)
                _modal_watch_terms(
                    r, 0.0, ta, H, cww, acww, coc, awv, lam, alam,
                    WG, OG, Pn, Wzn[r], Wphin[r], omega, nh, thr, Dw, Bw, SPw,
                )  # fmt: skip
            _watch_sides(Dw, Bw, noise_rtol, sw)
            for q in range(nq):
                wst[q] = False
        # ---- march through the segment ----
        code = 0  # 0 reached t_stop, 1 crossing, 2 grazing, -2 stalled
        jev = -1
        tau_ev = 0.0
        n_small = 0
        at_lim = False
        Hfree = H
        while True:
            tnow = ta + u
            mi = ctr[CTR_NEXT_MARK]
            is_mark = mi < nmk and marks[mi] <= t_stop
            tlim = marks[mi] if is_mark else t_stop
            rem = tlim - tnow
            if at_lim or rem <= 0.0:
                at_lim = False
                if not is_mark:
                    code = 0
                    break
                # a mark: store the state, fold the outputs in, maybe switch the watches on
                if ladder:
                    for i in range(n):
                        mark_z[mi, i] = Z[i]
                else:
                    _modal_state(r, u, tnow, wv, lam, V, P, omega, nh, phi, zt)
                    for i in range(n):
                        mark_z[mi, i] = zt[i]
                ctr[CTR_NEXT_MARK] = mi + 1
                if nq > 0 and not wact and marks[mi] >= ext_from:
                    ctr[CTR_WATCHING] = 1
                    wact = True
                    if not ladder:
                        _watch_coefs(r, wv, WC, OC, cww, acww, coc)
                    if ladder:
                        _ladder_surfaces(r, Z, H, WSGp, WSGn, Wstn[r], mu, Dw, Bw, wall)
                    else:
                        _modal_watch_terms(
                            r, u, tnow, H, cww, acww, coc, awv, lam, alam,
                            WG, OG, Pn, Wzn[r], Wphin[r], omega, nh, thr, Dw, Bw, SPw,
                        )  # fmt: skip
                    _watch_sides(Dw, Bw, noise_rtol, sw)
                if wact:
                    if ladder:
                        _ext_ladder(r, Z, OP, omax, omin, tnow, ext)
                    else:
                        _ext_modal(r, u, tnow, coc, lam, OG, omega, nh, omax, omin, EXT_KIND_BOUNDARY, ext)
                if not ladder:
                    H = max(H, Hfree)
                continue
            if ladder:
                while lev + 1 < NL and hf[r] * 2.0 ** (-lev) > rem:
                    lev += 1
                H = hf[r] * 2.0 ** (-lev)
                if H > rem:
                    # remainder below the finest level: one first-order step (error O((‖G‖ rem)²))
                    _matvec(AUG[r], Z, Zm)
                    for i in range(na):
                        Z[i] += rem * Zm[i]
                    if want_jac:
                        for i in range(n):
                            for l in range(n):
                                E[i, l] = (1.0 if i == l else 0.0) + rem * AUG[r, i, l]
                        _phi_left_mult(E, Phi, tmp, n)
                    u = tlim - ta
                    at_lim = True
                    continue
                last = False
            else:
                last = False
                Hfree = H
                if H >= rem:
                    H = rem
                    last = True
            xtol = xrtol * max(abs(tnow), tscale)
            hmin = 64.0 * xtol
            if ladder:
                zmag = _ladder_surfaces(r, Z, H, SGp, SGn, Stn, mu, D, B, act[r])
            elif not reuse:
                zmag = _modal_surfaces(
                    r, u, tnow, H, cw, acw, wv, awv, lam, alam, Gs, Pn, Szn, Sphin, omega, nh, D, B, act
                )
            if not zmag < Z_MAX or 0.0 < zmag < Z_MIN:
                return STATUS_UNBOUNDED, n_ev, n_seg, tnow, H
            stats[STAT_STEPS] += 1
            unresolved = False
            across = -1
            # the longest step the order-2 certificates allow from here (a proposal for the next
            # step, verified there): once a fast transient has decayed it is far beyond 2H, so the
            # march does not double its way up from the fast time scale (cost flat as ε → 0)
            h_clear = np.inf
            # only worth its cost where the march is far below the forcing's time scale
            propose = not ladder and H * omega < 0.01
            n_open = 0  # the watched surfaces that the step can bring to zero
            for j in range(m):
                if not act[r, j]:
                    cls[j] = CLS_CLEAR
                    continue
                nu = noise_rtol * (B[j, 0] + B[j, 4])
                nu1 = noise_rtol * B[j, 1]
                c = classify(sigma[j], D[j, 0], D[j, 1], D[j, 2], nu, nu1, B[j, 2], B[j, 3], H)
                cls[j] = c
                if c != CLS_CLEAR:
                    n_open += 1
                if c == CLS_ACROSS:
                    across = j
                elif c == CLS_UNRESOLVED:
                    unresolved = True
                elif propose:
                    h_clear = min(h_clear, _clear_step(sigma[j], D[j, 0], D[j, 1], nu, B[j, 2]))
            if across >= 0:
                code = 1
                jev = across
                tau_ev = u
                if ladder:
                    for i in range(na):
                        Zc[i] = Z[i]
                break
            if wact:
                if ladder:
                    _ladder_surfaces(r, Z, H, WSGp, WSGn, Wstn[r], mu, Dw, Bw, wall)
                elif not reuse:
                    _modal_watch_terms(
                        r, u, tnow, H, cww, acww, coc, awv, lam, alam,
                        WG, OG, Pn, Wzn[r], Wphin[r], omega, nh, thr, Dw, Bw, SPw,
                    )  # fmt: skip
                for q in range(nq):
                    nu = noise_rtol * (Bw[q, 0] + Bw[q, 4])
                    nu1 = noise_rtol * Bw[q, 1]
                    if wst[q]:
                        # the side of ȯ_q after steps cleared by the range (as _watch_sides takes it)
                        v = Dw[q, 0] if abs(Dw[q, 0]) > nu else Dw[q, 1]
                        sw[q] = 1 if v >= 0.0 else -1
                        wst[q] = False
                    c = classify(sw[q], Dw[q, 0], Dw[q, 1], Dw[q, 2], nu, nu1, Bw[q, 2], Bw[q, 3], H)
                    if c == CLS_ACROSS:
                        # ȯ_q left its band on the other side at τ: the extremum is here
                        sw[q] = -sw[q]
                        if ladder:
                            _ext_ladder(r, Z, OP, omax, omin, tnow, ext)
                        else:
                            _ext_modal(r, u, tnow, coc, lam, OG, omega, nh, omax, omin, EXT_KIND_ACROSS, ext)
                        c = classify(sw[q], Dw[q, 0], Dw[q, 1], Dw[q, 2], nu, nu1, Bw[q, 2], Bw[q, 3], H)
                        if c == CLS_ACROSS:
                            c = CLS_UNRESOLVED
                    hroom[q] = 0.0
                    if c != CLS_CLEAR and fixed_bounds:
                        # the fast modes bounded by their moduli: the step need not resolve them
                        ok, hs = _split_step(sw[q], nu, SPw[q], H)
                        if ok:
                            c = CLS_CLEAR
                        hroom[q] = hs
                    if c != CLS_CLEAR and fixed_bounds:
                        # o_q cannot leave its running extrema on the step: its extrema there do not count
                        hr = _ext_room(
                            SPw[q, 6],
                            SPw[q, 7],
                            Dw[q, 0],
                            Bw[q, 0],
                            Bw[q, 1],
                            noise_rtol,
                            ext[q, EXT_BAND],
                            omax[q],
                            omin[q],
                        )
                        hroom[q] = max(hroom[q], hr)
                        if hr > H:
                            c = CLS_CLEAR
                            wst[q] = True
                    clsw[q] = c
                    if c == CLS_UNRESOLVED:
                        unresolved = True
                    elif propose:
                        hc = _clear_step(sw[q], Dw[q, 0], Dw[q, 1], nu, Bw[q, 2])
                        h_clear = min(h_clear, max(hc, hroom[q]))
            reuse = False
            if unresolved and H > hmin:
                stats[STAT_REJECTED] += 1
                Hn = 0.25 * H
                Hc = np.inf
                for j in range(m):
                    if cls[j] == CLS_UNRESOLVED:
                        nu = noise_rtol * (B[j, 0] + B[j, 4])
                        Hc = min(Hc, _clear_step(sigma[j], D[j, 0], D[j, 1], nu, B[j, 2]))
                if wact:
                    for q in range(nq):
                        if clsw[q] == CLS_UNRESOLVED:
                            nu = noise_rtol * (Bw[q, 0] + Bw[q, 4])
                            Hc = min(Hc, max(_clear_step(sw[q], Dw[q, 0], Dw[q, 1], nu, Bw[q, 2]), 0.999 * hroom[q]))
                if 0.999 * Hc > Hn:
                    Hn = 0.999 * Hc
                if ladder:
                    lev_n = lev + 1
                    while lev_n + 1 < NL and hf[r] * 2.0 ** (-lev_n) > Hn:
                        lev_n += 1
                    if lev_n >= NL:
                        lev_n = NL - 1
                    if lev_n != lev:
                        lev = lev_n
                        continue
                    # finest level reached: treat as a tiny interval below
                else:
                    H = max(Hn, hmin)
                    reuse = fixed_bounds
                    continue
            # resolved (or unresolved at the finest scale): look for sign changes at the end
            if ladder:
                _matvec(LAD[r, lev], Z, Zn)
            best = np.inf
            jbest = -1
            jgraze = -1
            vgraze = 0.0
            nc = 0
            for j in range(m):
                if not act[r, j]:
                    continue
                c = cls[j]
                sg = sigma[j]
                nu = noise_rtol * (B[j, 0] + B[j, 4])
                if c == CLS_CLEAR:
                    if ladder:
                        continue  # grazing reports need the state at an arbitrary τ: modal only
                    if not graze[j]:
                        vg = _graze_point(sg, D[j, 0], D[j, 1], D[j, 2], nu, H)
                        if vg > 0.0 and u > 0.0 and (jgraze < 0 or vg < vgraze):
                            jgraze = j
                            vgraze = vg
                    elif sg * D[j, 0] > 1e4 * nu:
                        graze[j] = False
                    continue
                if ladder:
                    se = 0.0
                    for i in range(na):
                        se += SGp[r, j, 0, i] * Zn[i]
                elif n_open > 1:  # (the exponentials at the step's end, once for every surface)
                    if tau_x != u + H:
                        tau_x = u + H
                        _modal_exps(r, tau_x, ta + tau_x, lam, omega, nh, ek, phx)
                    se = _modal_s_at(r, j, cw, Gs, ek, phx, nh)
                else:
                    se, _ = _modal_s(r, j, u + H, ta + (u + H), cw, lam, Gs, omega, nh)
                if sg * se < -nu:
                    if ladder:
                        tr = u + _ladder_root(r, j, sg, Z, lev, LAD, hf, SGp, xtol, Zb, Zm, False, Phi, tmp, n)
                    elif c == CLS_MONOTONE:  # refined below, earliest estimate first
                        cand[nc] = j
                        cand_se[nc] = se
                        a0 = sg * D[j, 0]
                        cand_est[nc] = u + H * (a0 / (a0 - sg * se)) if a0 > 0.0 else u
                        nc += 1
                        continue
                    else:
                        tr = _modal_bisect(r, j, sg, u, u + H, ta, cw, lam, Gs, omega, nh, xtol)
                    if tr < best or (tr == best and j < jbest):
                        best = tr
                        jbest = j
            if nc > 0:
                # the earliest crossing among the monotone surfaces: refine the one estimated first,
                # then only those still on their old side there have a later crossing (one each on
                # the step) and need no refinement; the others are refined on the same bracket as
                # before, so the surface and time found are those of refining every one of them
                k0 = 0
                for k in range(1, nc):
                    if cand_est[k] < cand_est[k0]:
                        k0 = k
                for pass_ in range(2):
                    for k in range(nc):
                        j = cand[k]
                        if (pass_ == 0) != (k == k0):
                            continue
                        sg = sigma[j]
                        if pass_ == 1 and best < np.inf:
                            nu = noise_rtol * (B[j, 0] + B[j, 4])
                            sb, _ = _modal_s(r, j, best, ta + best, cw, lam, Gs, omega, nh)
                            if sg * sb > nu:
                                continue  # still on its old side at the earliest so far: crosses later
                        stats[STAT_NEWTON] += 1
                        tr, nit = _modal_root(r, j, sg, u, u + H, D[j, 0], cand_se[k], ta, cw, lam, Gs, omega, nh, xtol)
                        stats[STAT_NEWTON_ITERS] += nit
                        if tr < best or (tr == best and j < jbest):
                            best = tr
                            jbest = j
            ends = 0  # 0: the step is cleared, 1: a crossing ends it, 2: a grazing
            if jbest >= 0 and (jgraze < 0 or best <= u + vgraze):
                ends = 1
                tau_end = best
            elif jgraze >= 0 and not ladder:
                ends = 2
                tau_end = u + vgraze
            else:
                tau_end = u + H
            if wact:
                # interior extrema of the outputs on (τ, τ_end]: the sign changes of ȯ_q
                if ladder and ends == 1:
                    _ladder_root(r, jbest, sigma[jbest], Z, lev, LAD, hf, SGp, xtol, Zc, Zm, False, Phi, tmp, n)
                for q in range(nq):
                    if clsw[q] == CLS_CLEAR:
                        continue
                    nu = noise_rtol * (Bw[q, 0] + Bw[q, 4])
                    if ladder:
                        se = 0.0
                        src = Zc if ends == 1 else Zn
                        for i in range(na):
                            se += WSGp[r, q, 0, i] * src[i]
                    else:
                        if tau_x != tau_end:  # (once for every watch and surface evaluated there)
                            tau_x = tau_end
                            _modal_exps(r, tau_x, ta + tau_x, lam, omega, nh, ek, phx)
                        se = _modal_s_at(r, q, cww, WG, ek, phx, nh)
                    if sw[q] * se < -nu:
                        if ladder:
                            _ladder_root(r, q, sw[q], Z, lev, LAD, hf, WSGp, xtol, Zw, Zm, False, Phi, tmp, n)
                            v = 0.0
                            for i in range(na):
                                v += OP[r, q, i] * Zw[i]
                            _ext_fold(q, v, tnow, r, EXT_KIND_LADDER, omax, omin, ext)
                        else:
                            if clsw[q] == CLS_MONOTONE:
                                tr, _ = _modal_root(
                                    r, q, sw[q], u, tau_end, Dw[q, 0], se, ta, cww, lam, WG, omega, nh, xtol
                                )
                            else:
                                tr = _modal_bisect(r, q, sw[q], u, tau_end, ta, cww, lam, WG, omega, nh, xtol)
                            v, _ = _modal_s(r, q, tr, ta + tr, coc, lam, OG, omega, nh)
                            _ext_fold(q, v, ta + tr, r, EXT_KIND_ROOT, omax, omin, ext)
                        sw[q] = -sw[q]
            if ends == 1:
                code = 1
                jev = jbest
                tau_ev = best
                if ladder:
                    _ladder_root(r, jbest, sigma[jbest], Z, lev, LAD, hf, SGp, xtol, Zc, Zm, want_jac, Phi, tmp, n)
                break
            if ends == 2:
                code = 2
                jev = jgraze
                tau_ev = u + vgraze
                break
            # advance over the cleared interval
            if H < 1e3 * hmin:
                n_small += 1
                if n_small > _MAX_SMALL_STEPS:
                    return STATUS_STALLED, n_ev, n_seg, tnow, H
            else:
                n_small = 0
            if ladder:
                for i in range(na):
                    Z[i] = Zn[i]
                if want_jac:
                    _phi_left_mult(LAD[r, lev], Phi, tmp, n)
                u += H
                if lev > 0:
                    lev -= 1
            else:
                u += H
                if last:
                    u = tlim - ta
                    at_lim = True
                    H = Hfree
                    continue
                H = max(2.0 * H, 0.5 * (h_clear - H)) if h_clear < np.inf else 2.0 * H
        # ---- end of segment at τ ----
        if code == 0:
            tau_ev = t_stop - ta
        te = ta + tau_ev
        if ladder:
            # Z (or Zc at a crossing) is the state at τ; Phi followed every ladder step
            src = Zc if code == 1 else Z
            for i in range(n):
                z[i] = src[i]
            if wact:
                _ext_ladder(r, src, OP, omax, omin, te, ext)
            H = hf[r] * 2.0 ** (-lev)
        else:
            _modal_state(r, tau_ev, te, wv, lam, V, P, omega, nh, phi, z)
            if wact:
                _ext_modal(r, tau_ev, te, coc, lam, OG, omega, nh, omax, omin, EXT_KIND_BOUNDARY, ext)
            if want_jac:
                _modal_propagator(r, tau_ev, lam, V, Vinv, E)
                _phi_left_mult(E, Phi, tmp, n)
        for i in range(n):
            if not abs(z[i]) < Z_MAX:
                return STATUS_UNBOUNDED, n_ev, n_seg, te, H
        if code == 0:
            fill_phi(t_stop, omega, nh, phi)
            _fill_dphi(phi, omega, nh, dphi)
            _refresh_sides(r, -1, act, z, phi, dphi, M, N, S_z, S_phi, Szn, Sphin, noise_rtol, sigma)
            return STATUS_DONE, n_ev, n_seg, t_stop, H
        t = te
        if code == 2:
            graze[jev] = True
            ctr[CTR_EVENTS] += 1
            if te >= log_from:
                _log_event(n_ev, te, z, jev, KIND_GRAZING, sigma[jev], r, r, events)
                n_ev += 1
            if ctr[CTR_EVENTS] > max_events:
                return STATUS_TOO_MANY, n_ev, n_seg, t, H
            continue
        # a crossing of surface jev at te: the sides flipped and refreshed here, completed at the top of the loop
        jx, rx, ox = jev, r, sigma[jev]
        sigma[jx] = -ox
        if ladder:  # (a modal segment's end state filled φ(te))
            fill_phi(te, omega, nh, phi)
        _fill_dphi(phi, omega, nh, dphi)
        phi_ok = True
        _refresh_sides(r, jx, act, z, phi, dphi, M, N, S_z, S_phi, Szn, Sphin, noise_rtol, sigma)


@njit(cache=True)
def dense_modal(t_eval, seg_t, seg_r, seg_z, n_seg, t_end, mode, lam, V, Vinv, P, omega, nh, out_z, out_r):
    """State at each t_eval ≤ t_end from the recorded segments (modal regions only).

    ``out_r`` receives the region of each sample; samples in a ladder region get ``-1 - r`` and
    are left to the caller; samples after ``t_end`` get ``-10**9``.
    """
    n = seg_z.shape[1]
    nb = P.shape[2]
    phi = np.empty(nb)
    wv = np.empty(n, dtype=np.complex128)
    zt = np.empty(n)
    za = np.empty(n)
    cur = -1
    i = 0
    for q in range(t_eval.shape[0]):
        t = t_eval[q]
        if t > t_end:
            out_r[q] = -(10**9)
            continue
        while i + 1 < n_seg and seg_t[i + 1] <= t:
            i += 1
        r = seg_r[i]
        if mode[r] != MODE_MODAL:
            out_r[q] = -1 - r
            continue
        if cur != i:
            for l in range(n):
                za[l] = seg_z[i, l]
            _modal_coords(r, seg_t[i], za, Vinv, P, omega, nh, phi, wv, False)
            cur = i
        _modal_state(r, t - seg_t[i], t, wv, lam, V, P, omega, nh, phi, zt)
        for l in range(n):
            out_z[q, l] = zt[l]
        out_r[q] = r


# -- per-Ω region preparation ---------------------------------------------------------------------
@njit(cache=True)
def modal_prepare(M, N, lam, V, S_z, S_phi, omega, nh, P, sep, C, Gs, Pn):
    """:func:`_modal_prepare`, the entry point (one signature: the region data's argument types)."""
    _modal_prepare(M, N, lam, V, S_z, S_phi, omega, nh, P, sep, C, Gs, Pn)


@njit(cache=True)
def _modal_prepare(M, N, lam, V, S_z, S_phi, omega, nh, P, sep, C, Gs, Pn):
    """The Ω-dependent modal data of every region, in place (see :mod:`._regions`).

    * ``P[r]``: the periodic particular solution, M_r P − P ΩΛ = −N_r, one complex solve
      (M_r + i w I) q = −(N_c + i N_s), q = P_c + i P_s, per excited harmonic w = hΩ;
    * ``sep[r]``: the resonance ratio min_k |λ_k ∓ i w| / max(|λ_k|, w, 1e-9 ρ) over the excited
      harmonics (ρ the spectral radius; inf when nothing is excited);
    * ``C[r] = S_z V_r``, ``Gs[r] = S_φ + S_z P_r``, ``Pn[r] = ‖P_r‖_F``.

    Per mode the particular solution's coefficient is (V⁻¹N)_k / (λ_k − i w), and the modal
    formula z = P φ + V e^{λτ} w cancels terms larger than z by the inverse of the resonance
    ratio; each mode is measured against its own size (so a stiff fast block, |λ| ~ 1/ε, does not
    make a slow mode look resonant), the floor 1e-9 ρ keeps a mode that is zero to round-off (an
    integrator) resonant with the constant term.
    """
    R = lam.shape[0]
    n = lam.shape[1]
    nb = N.shape[2]
    m = S_z.shape[0]
    A = np.empty((n, n), dtype=np.complex128)
    rhs = np.empty(n, dtype=np.complex128)
    for r in range(R):
        rho = 0.0
        for k in range(n):
            rho = max(rho, abs(lam[r, k]))
        sep[r] = np.inf
        for i in range(n):
            for b in range(nb):
                P[r, i, b] = 0.0
        for h in range(nh + 1):
            excited = False
            for i in range(n):
                if h == 0:
                    excited = excited or N[r, i, 0] != 0.0
                else:
                    excited = excited or N[r, i, 2 * h - 1] != 0.0 or N[r, i, 2 * h] != 0.0
            if not excited:
                continue
            w = h * omega
            ratio = np.inf
            near = np.inf
            for k in range(n):
                den = max(abs(lam[r, k]), w, 1e-9 * rho)
                dist = min(abs(lam[r, k] - 1j * w), abs(lam[r, k] + 1j * w))
                ratio = min(ratio, dist / den if den > 0.0 else 0.0)
                near = min(near, dist)
            sep[r] = min(sep[r], ratio)
            if not (sep[r] > 0.0 and near > RESONANT_RATIO * max(rho, w)):
                # (a mode at the harmonic to round-off, as a singular M_r with a constant term: no
                # particular solution to solve for; sep 0 sends the region to the ladder)
                sep[r] = 0.0
                continue
            for i in range(n):
                for l in range(n):
                    A[i, l] = M[r, i, l]
                A[i, i] += 1j * w
                if h == 0:
                    rhs[i] = -N[r, i, 0]
                else:
                    rhs[i] = -(N[r, i, 2 * h - 1] + 1j * N[r, i, 2 * h])
            q = np.linalg.solve(A, rhs)
            for i in range(n):
                if h == 0:
                    P[r, i, 0] = q[i].real
                else:
                    P[r, i, 2 * h - 1] = q[i].real
                    P[r, i, 2 * h] = q[i].imag
        acc = 0.0
        for i in range(n):
            for b in range(nb):
                acc += P[r, i, b] * P[r, i, b]
        Pn[r] = math.sqrt(acc)
        for j in range(m):
            for k in range(n):
                c = 0.0 + 0.0j
                for i in range(n):
                    c += S_z[j, i] * V[r, i, k]
                C[r, j, k] = c
            for b in range(nb):
                g = S_phi[j, b]
                for i in range(n):
                    g += S_z[j, i] * P[r, i, b]
                Gs[r, j, b] = g


# -- the Ω-derivative of a period map (continuation) --------------------------------------------
@njit(cache=True, _nrt=False)
def _fields_both_sides(r, q, z, phi, M, N, f_r, f_q):
    """The fields of regions r and q at (z, φ), f = M z + N φ, into ``f_r`` and ``f_q`` (the two
    sides of a crossing: its saltation, a jump surface's sliding test)."""
    n = z.shape[0]
    nb = phi.shape[0]
    for i in range(n):
        acc_r = 0.0
        acc_q = 0.0
        for l in range(n):
            acc_r += M[r, i, l] * z[l]
            acc_q += M[q, i, l] * z[l]
        for b in range(nb):
            acc_r += N[r, i, b] * phi[b]
            acc_q += N[q, i, b] * phi[b]
        f_r[i] = acc_r
        f_q[i] = acc_q


@njit(cache=True, _nrt=False)
def _sens_q(r, t, Pd, P, omega, nh, phi, q):
    """q_r(t) = (P'_r + t P_r Λ) φ(t) into ``q`` (``phi``: scratch)."""
    n = q.shape[0]
    nb = P.shape[2]
    fill_phi(t, omega, nh, phi)
    for i in range(n):
        a = 0.0
        for b in range(nb):
            a += Pd[r, i, b] * phi[b]
        c = 0.0
        for h in range(1, nh + 1):  # (Λφ)_cos = −h sin, (Λφ)_sin = h cos
            c += P[r, i, 2 * h] * (h * phi[2 * h - 1]) - P[r, i, 2 * h - 1] * (h * phi[2 * h])
        q[i] = a + t * c


@njit(cache=True)
def omega_sensitivity(
    t_ev, z_ev, s_ev, rb, ra, t_end, z_end, r_end, lam, V, Vinv, M, N, P, dN, S_z, S_phi, dS_phi, jumps,
    used, sep_min, omega, nh, out,
):  # fmt: skip
    """dz(t_end)/dΩ of a run from t = 0 of a model whose M_r do not depend on Ω, into ``out``
    (see :mod:`pwlreduce.branches._sensitivity`).

    P'_r solves M_r P' − P' ΩΛ = P_r Λ − ∂N_r/∂Ω (``dN[r]``, shape (R, n, nb)), by
    :func:`_modal_prepare`, for the regions r with ``used[r]`` (those the run visits: the others'
    data may not be prepared).  The segments are the run's logged crossings (events with
    ``ra != rb``, both ≥ 0, at times ``t_ev``, states ``z_ev``, of surfaces ``s_ev``; ``r_end`` is
    the region of a run without any, else ignored); over a segment [t_a, t_b] of region r

        v ← Re(V_r e^{λ_r (t_b − t_a)} V_r⁻¹ (v − q_r(t_a))) + q_r(t_b),
        q_r(t) = (P'_r + t P_r Λ) φ(t),

    from v(0) = 0, and ``out`` = v(t_end) − (t_end/Ω) ż(t_end).  At a crossing τ of a jump
    surface j (``jumps[j]``: the field differs on its two sides) v takes the saltation

        v⁺ = v⁻ + (f⁻ − f⁺) τ',   τ' = −(S_z[j] v⁻ + ∂S_phi[j]/∂Ω φ(τ) + τ S_phi[j] Λ φ(τ)) / ṡ_j⁻,

    f∓ = M z(τ) + N φ(τ) of the regions before and after, ṡ_j⁻ = S_z[j] f⁻ + Ω S_phi[j] Λ φ(τ)
    (``dS_phi`` = ∂S_phi/∂Ω, shape (m, nb); ∂φ/∂Ω = t Λ φ at fixed t).  Returns 0, or (``out``
    untouched) 1 for a run without crossings and ``r_end < 0``, 2 when a harmonic of P'_r's
    equation is closer to the spectrum than ``sep_min`` (the separation of :func:`_modal_prepare`),
    3 when a jump surface is crossed with ṡ_j⁻ = 0 (grazing: no τ').
    """
    R = P.shape[0]
    m = S_z.shape[0]
    # N of modal_prepare: −(P Λ − ∂N/∂Ω), with (PΛ)_cos = h P_sin, (PΛ)_sin = −h P_cos
    Ym = np.empty(P.shape)
    for r in range(R):
        for i in range(P.shape[1]):
            Ym[r, i, 0] = dN[r, i, 0]
            for h in range(1, nh + 1):
                Ym[r, i, 2 * h - 1] = dN[r, i, 2 * h - 1] - h * P[r, i, 2 * h]
                Ym[r, i, 2 * h] = dN[r, i, 2 * h] + h * P[r, i, 2 * h - 1]
    rs = np.flatnonzero(used)
    k = rs.size
    Pd_used = np.zeros((k, P.shape[1], P.shape[2]))
    sep = np.empty(k)
    scratch_C = np.empty((k, m, P.shape[1]), dtype=np.complex128)
    _modal_prepare(
        M[rs], Ym[rs], lam[rs], V[rs], S_z, S_phi, omega, nh, Pd_used, sep, scratch_C, np.empty((k, m, P.shape[2])),
        np.empty(k),
    )  # fmt: skip
    Pd = np.zeros(P.shape)
    for q in range(k):
        if not sep[q] >= sep_min:
            return 2
        Pd[rs[q]] = Pd_used[q]
    n = z_end.shape[0]
    nb = P.shape[2]
    n_ev = t_ev.shape[0]
    phi = np.empty(nb)
    lphi = np.zeros(nb)  # Λφ
    f_minus = np.empty(n)  # the fields before and after a jump surface
    f_plus = np.empty(n)
    q = np.empty(n)
    v = np.zeros(n)
    w = np.empty(n, dtype=np.complex128)
    r = -1
    for i in range(n_ev):
        if ra[i] != rb[i] and ra[i] >= 0 and rb[i] >= 0:
            r = rb[i]
            break
    if r < 0:
        if r_end < 0:
            return 1
        r = r_end
    ta = 0.0
    i = 0
    while True:
        tb = t_end
        nxt = -1
        while i < n_ev:
            cross = ra[i] != rb[i] and ra[i] >= 0 and rb[i] >= 0
            i += 1
            if cross:
                tb = t_ev[i - 1]
                nxt = ra[i - 1]
                break
        _sens_q(r, ta, Pd, P, omega, nh, phi, q)
        for k in range(n):
            acc = 0.0 + 0.0j
            for l in range(n):
                acc += Vinv[r, k, l] * (v[l] - q[l])
            w[k] = acc * cmath.exp(lam[r, k] * (tb - ta))
        _sens_q(r, tb, Pd, P, omega, nh, phi, q)
        for l in range(n):
            acc = 0.0 + 0.0j
            for k in range(n):
                acc += V[r, l, k] * w[k]
            v[l] = acc.real + q[l]
        if nxt < 0:
            break
        j = s_ev[i - 1]
        if jumps[j]:
            z = z_ev[i - 1]
            fill_phi(tb, omega, nh, phi)
            for h in range(1, nh + 1):
                lphi[2 * h - 1] = -h * phi[2 * h]
                lphi[2 * h] = h * phi[2 * h - 1]
            rate = 0.0
            ds = 0.0
            for b in range(nb):
                rate += omega * S_phi[j, b] * lphi[b]
                ds += dS_phi[j, b] * phi[b] + tb * S_phi[j, b] * lphi[b]
            _fields_both_sides(r, nxt, z, phi, M, N, f_minus, f_plus)
            for l in range(n):
                rate += S_z[j, l] * f_minus[l]
                ds += S_z[j, l] * v[l]
            if not (rate != 0.0 and math.isfinite(rate)):
                return 3
            tau_d = -ds / rate
            for l in range(n):
                v[l] += (f_minus[l] - f_plus[l]) * tau_d
        r = nxt
        ta = tb
    fill_phi(t_end, omega, nh, phi)
    c = t_end / omega
    for l in range(n):
        acc = 0.0
        for k in range(n):
            acc += M[r, l, k] * z_end[k]
        for b in range(nb):
            acc += N[r, l, b] * phi[b]
        out[l] = v[l] - c * acc
    return 0
