"""Systems shared by the tests: hand-built paper models and random continuous CPWL systems."""

from __future__ import annotations

import numpy as np

from pwlreduce import CPWLSystem, Forcing


def quarter_car_blocks(eps=0.1, c_plus=0.1, c_minus=0.5, m=1.0, k=1.0, R=1.0) -> CPWLSystem:
    """Eqs. (1)–(6) written out by hand as ε-polynomial blocks (independent of models.py)."""
    A = np.array([[0, 1], [-k / m, 0]])
    B = tuple([np.array([[0, 0], [0, -c / m]]), np.array([[0, 0], [k / m, 0]])] for c in (c_plus, c_minus))
    C = [np.array([[0, 1], [-k / m, 0]]), np.array([[0, 0], [-k / m, 0]])]
    # g2 = -k/m (x1 - ε y1)(1 + ε) - c/m (1 + ε) y2 + k/m (y1 - r)
    D = tuple(
        [np.array([[0, -1], [k / m, -c / m]]), np.array([[0, 0], [k / m, -c / m]]), np.array([[0, 0], [k / m, 0]])]
        for c in (c_plus, c_minus)
    )
    forcing = Forcing.from_terms(4, {("sin", 1): [0, 0, 0, -k / m * R]})
    return CPWLSystem.from_blocks(A, B, C, D, [0, 0, 0, 1.0], eps, forcing, name="quarter car")


def random_continuous_system(rng, n_slow=2, n_fast=2, eps=0.01, normal=None, n_harmonics=1, scale_u=1.0) -> CPWLSystem:
    """A random continuous CPWL system with attracting fast blocks: K⁻ = K⁺ + u nᵀ."""
    n = n_slow + n_fast
    for _ in range(100):
        Kp = rng.normal(size=(n, n))
        # make D⁺ stable: shift its spectrum
        D = Kp[n_slow:, n_slow:]
        Kp[n_slow:, n_slow:] = D - (np.max(np.linalg.eigvals(D).real) + 1.0) * np.eye(n_fast)
        nrm = rng.normal(size=n) if normal is None else np.asarray(normal, float)
        u = scale_u * rng.normal(size=n) * 0.3
        Km = Kp + np.outer(u, nrm)
        if np.all(np.linalg.eigvals(Km[n_slow:, n_slow:]).real < -0.1):
            break
    terms = {("const", 0): rng.normal(size=n) * 0.1}
    for j in range(1, n_harmonics + 1):
        terms[("cos", j)] = rng.normal(size=n)
        terms[("sin", j)] = rng.normal(size=n)
    return CPWLSystem(n_slow, Kp, Km, Forcing.from_terms(n, terms), nrm, eps)


def random_hinge_system(rng, n_elements=3, n_slow=2, n_fast=2, eps=0.01, kinds=None):
    """A random slow–fast hinge system (pwlreduce.system.hinge) with attracting fast blocks in every region.

    Element kinds: ``"slow"`` (a normal on the slow states), ``"fast"`` (on a fast state of its own,
    with slow components too: a mixed normal), ``"pair"`` (a clearance: two parallel elements
    with offsets ±δ on a fast state of their own, counted as two elements).  Offsets are random
    (some zero).  ``kinds`` fixes the list; by default it is drawn (at most ``n_fast`` fast classes).
    """
    from pwlreduce.system.hinge import Element, HingeSystem

    n = n_slow + n_fast
    for _ in range(200):
        if kinds is None:
            pool = []
            free = list(range(n_fast))
            while len(pool) < n_elements:
                k = rng.choice(["slow", "fast", "pair"] if free else ["slow"])
                if k == "pair" and len(pool) + 2 > n_elements:
                    k = "slow" if not free else "fast"
                if k != "slow":
                    free.pop(0)
                pool.append(str(k))
                if k == "pair":
                    pool.append("pair-")
            kind_list = pool[:n_elements]
        else:
            kind_list = list(kinds)
        K = rng.normal(size=(n, n)) * 0.7
        D = K[n_slow:, n_slow:]
        K[n_slow:, n_slow:] = D - (np.max(np.linalg.eigvals(D).real) + 1.5) * np.eye(n_fast)
        A = K[:n_slow, :n_slow]
        K[:n_slow, :n_slow] = A - (max(np.max(np.linalg.eigvals(A).real), 0.0) + 0.2) * np.eye(n_slow)
        elements = []
        p = 0
        for q, k in enumerate(kind_list):
            if k == "pair-":
                e = elements[-1]
                elements.append(Element(f"e{q}", -e.normal, -e.gain.coef[0, :, 0], e.offset))
                continue
            normal = np.zeros(n)
            normal[:n_slow] = rng.normal(size=n_slow)
            if k in ("fast", "pair"):
                normal[n_slow + p] = 1.0 + rng.uniform()
                p += 1
            offset = 0.0 if rng.uniform() < 0.4 else -abs(rng.normal()) * 0.5
            if k == "pair":
                offset = -0.3 - abs(rng.normal()) * 0.3
            gain = rng.normal(size=n) * 0.4
            elements.append(Element(f"e{q}", normal, gain, offset))
        ok = True
        for pat in range(1 << len(elements)):
            Kp = K.copy()
            for j, e in enumerate(elements):
                if (pat >> j) & 1:
                    Kp += np.outer(e.gain.coef[0, :, 0], e.normal)
            if not np.all(np.linalg.eigvals(Kp[n_slow:, n_slow:]).real < -0.2):
                ok = False
                break
        if not ok:
            continue
        terms = {("const", 0): rng.normal(size=n) * 0.2, ("cos", 1): rng.normal(size=n), ("sin", 1): rng.normal(size=n)}
        return HingeSystem(n_slow, K, tuple(elements), Forcing.from_terms(n, terms), eps, name="random")
    raise RuntimeError("no random hinge system with attracting fast blocks")


def random_hinge_builder(seed: int, n_elements: int = 2, eps: float = 0.05):
    """(ε, build) of a seeded random hinge system (:func:`random_hinge_system`) with named parameters:
    ``b<q>`` element q's offset, ``g<q>`` a factor on its gain, ``a`` a factor on the forcing.

    ``build(eps, values) -> HingeSystem``; a parallel pair's second element follows its first
    (its offset and gain factor are those of the first).
    """
    from pwlreduce.system.hinge import Element, HingeSystem

    rng = np.random.default_rng(seed)
    base = random_hinge_system(rng, n_elements=n_elements, eps=eps)
    els = base.elements
    # the pairs: an element whose normal is minus its predecessor's (random_hinge_system's "pair-")
    lead = [q - 1 if q > 0 and np.array_equal(els[q].normal, -els[q - 1].normal) else q for q in range(len(els))]
    defaults = {"a": 1.0}
    for q, e in enumerate(els):
        if lead[q] == q:
            defaults[f"b{q}"] = float(e.offset)
            defaults[f"g{q}"] = 1.0
    forcing = base.forcing

    def build(eps_, values=None):
        p = {**defaults, **dict(values or {})}
        new = []
        for q, e in enumerate(els):
            ql = lead[q]
            gain = np.asarray(e.gain.coef[0, :, 0]) * p[f"g{ql}"]
            new.append(Element(e.name, e.normal, gain, p[f"b{ql}"]))
        return HingeSystem(
            base.n_slow, base.K, tuple(new), Forcing(p["a"] * forcing.coef), eps_, name=f"random-{seed}", params=p
        )

    return eps, build


def richardson_reference(model, omega, param, variant, p0, eps, z0, h_rel, system_file=None, values=None) -> dict:
    """Richardson-extrapolated central differences (steps h, h/2, h/4, h = h_rel |p0|) of every
    quantity of ``orbit_values`` in ``param`` (``"eps"`` or a parameter; ``values`` the other fixed
    ones), the orbits re-shot from ``z0``: the reference of the sensitivity tests."""
    from pwlreduce._util import richardson as _richardson
    from pwlreduce.sensitivity import orbit_values

    base = dict(values or {})
    h = h_rel * abs(p0)
    d = []
    for hh in (h, h / 2, h / 4):
        v = []
        for sg in (1, -1):
            p = p0 + sg * hh
            e, vals = (p, base) if param == "eps" else (eps, {**base, param: p})
            v.append(orbit_values(model, omega, variant, eps=e, values=vals or None, z0=z0, system_file=system_file)[0])
        d.append({k: (v[0][k] - v[1][k]) / (2 * hh) for k in v[0]})
    return {k: float(_richardson([np.array(x[k]) for x in d])) for k in d[0]}
