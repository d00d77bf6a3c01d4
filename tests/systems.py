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
