"""Floor probe (issue 12): the engine's cost per forcing period against a hand-written numba loop
that does only the matrix–vector products and root finds of the same events, without the
certificates.

    .venv/bin/python bench/bench_floor.py

The floor loop steps each region's closed-form (modal) solution on a fixed grid of
``STEPS_PER_PERIOD`` points per forcing period, evaluates the switching functions at the grid
points, and refines a sign change by Newton's method on the same exponential polynomial; it
re-expresses the state in the new region's modal coordinates at each crossing.  It certifies
nothing (two sign changes between grid points are missed), so it is a lower bound on the work of
any exact event-driven method, not an alternative.  Both are run from rest at Ω = 1 over 64
periods (ε = 0.01), numba warmed up, best of 20; the script checks that the floor found the same
events and end state as the engine, and prints the ratio engine / floor per model.

Writes ``bench/results/floor.md`` and ``floor.json``.
"""

from __future__ import annotations

import cmath
import json
import math
import platform
import sys
import warnings
from pathlib import Path

import numpy as np
from numba import njit

from pwlreduce.engine import flow
from pwlreduce.engine._common import initial_sides
from pwlreduce.engine._regions import region_data
from pwlreduce.models import bilinear_damping, bilinear_stiffness
from pwlreduce.reduction import build_model

N_PERIODS = 64
STEPS_PER_PERIOD = 32
HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))
from _timing import best_of  # noqa: E402  (the benchmarks' one timing helper)


@njit(cache=True)
def _coords(r, t, z, Vinv, P, omega, nh, w):
    n = z.shape[0]
    nb = P.shape[2]
    phi = np.empty(nb)
    phi[0] = 1.0
    for h in range(1, nh + 1):
        phi[2 * h - 1] = math.cos(h * omega * t)
        phi[2 * h] = math.sin(h * omega * t)
    for k in range(n):
        acc = 0.0 + 0.0j
        for i in range(n):
            zi = z[i]
            for b in range(nb):
                zi -= P[r, i, b] * phi[b]
            acc += Vinv[r, k, i] * zi
        w[k] = acc


@njit(cache=True)
def _s(r, j, tau, t, w, lam, C, Gs, omega, nh):
    n = w.shape[0]
    s = Gs[r, j, 0]
    ds = 0.0
    for k in range(n):
        a = C[r, j, k] * w[k] * cmath.exp(lam[r, k] * tau)
        s += a.real
        ds += (a * lam[r, k]).real
    for h in range(1, nh + 1):
        c = math.cos(h * omega * t)
        sn = math.sin(h * omega * t)
        s += Gs[r, j, 2 * h - 1] * c + Gs[r, j, 2 * h] * sn
        ds += h * omega * (-Gs[r, j, 2 * h - 1] * sn + Gs[r, j, 2 * h] * c)
    return s, ds


@njit(cache=True)
def _state(r, tau, t, w, lam, V, P, omega, nh, out):
    n = out.shape[0]
    for i in range(n):
        acc = P[r, i, 0]
        for h in range(1, nh + 1):
            acc += P[r, i, 2 * h - 1] * math.cos(h * omega * t) + P[r, i, 2 * h] * math.sin(h * omega * t)
        for k in range(n):
            acc += (V[r, i, k] * w[k] * cmath.exp(lam[r, k] * tau)).real
        out[i] = acc


@njit(cache=True)
def floor_loop(t0, t1, z, sigma, ros, lam, V, Vinv, P, C, Gs, omega, nh, h):
    n = z.shape[0]
    m = sigma.shape[0]
    w = np.empty(n, dtype=np.complex128)
    n_ev = 0
    pat = 0
    for j in range(m):
        if sigma[j] > 0:
            pat |= 1 << j
    r = ros[pat]
    ta = t0
    _coords(r, ta, z, Vinv, P, omega, nh, w)
    t = t0
    while t < t1:
        tn = min(t + h, t1)
        hit = -1
        for j in range(m):
            s, _ = _s(r, j, tn - ta, tn, w, lam, C, Gs, omega, nh)
            if sigma[j] * s < 0.0:
                hit = j
                break
        if hit < 0:
            t = tn
            continue
        # Newton on the bracket [t, tn]
        a, b = t, tn
        x = 0.5 * (a + b)
        for _ in range(60):
            s, ds = _s(r, hit, x - ta, x, w, lam, C, Gs, omega, nh)
            if sigma[hit] * s > 0.0:
                a = x
            else:
                b = x
            xn = x - s / ds if ds != 0.0 else 0.5 * (a + b)
            if not (a < xn < b):
                xn = 0.5 * (a + b)
            if abs(xn - x) <= 1e-15 * max(1.0, abs(x)):
                x = xn
                break
            x = xn
        _state(r, x - ta, x, w, lam, V, P, omega, nh, z)
        sigma[hit] = -sigma[hit]
        pat ^= 1 << hit
        r = ros[pat]
        ta = x
        _coords(r, ta, z, Vinv, P, omega, nh, w)
        t = x
        n_ev += 1
    _state(r, t1 - ta, t1, w, lam, V, P, omega, nh, z)
    return n_ev


def main() -> None:
    rows = []
    cases = (
        ("stiffness-full", bilinear_stiffness, "full"),
        ("stiffness-max", bilinear_stiffness, "max"),
        ("stiffness-min", bilinear_stiffness, "min"),
        ("damping-full", bilinear_damping, "full"),
    )
    for name, factory, variant in cases:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            rt = build_model(factory(eps=0.01), variant).runtime(1.0)
        d = region_data(rt)
        if np.any(d.mode):
            print(f"{name}: a region needs the ladder; the floor loop covers modal regions only: skipped")
            continue
        T = rt.period
        z0 = np.zeros(rt.n_states)
        ref = flow(rt, z0, 0.0, N_PERIODS * T)
        sigma0, _ = initial_sides(rt, 0.0, z0, 2.0**-46)  # the engine's sides at the start (on a surface at rest)
        args = (
            np.asarray(rt.region_of_signs, np.int64),
            d.lam,
            d.V,
            d.Vinv,
            d.P,
            d.C,
            d.Gs,
            d.omega,
            d.nh,
            T / STEPS_PER_PERIOD,
        )

        def run_floor():
            z = z0.copy()
            n_ev = floor_loop(0.0, N_PERIODS * T, z, sigma0.copy(), *args)
            return z, n_ev

        z_f, n_f = run_floor()
        t_floor = best_of(lambda: run_floor(), 20, warmup=False)
        t_engine = best_of(lambda: flow(rt, z0, 0.0, N_PERIODS * T), 20, warmup=False)
        diff = float(np.max(np.abs(z_f - ref.z1)) / max(1.0, float(np.max(np.abs(ref.z1)))))
        same = n_f == len(ref.events) and diff < 1e-9
        rows.append(
            dict(
                model=name,
                engine_us_per_period=1e6 * t_engine / N_PERIODS,
                floor_us_per_period=1e6 * t_floor / N_PERIODS,
                ratio=t_engine / t_floor,
                events_engine=len(ref.events),
                events_floor=int(n_f),
                end_state_difference=diff,
                same_events_and_end_state=bool(same),
            )
        )
    lines = [
        "| model | engine (flow) per period | floor per period | engine / floor | events (engine, floor) | end states differ by |",
        "|---|---|---|---|---|---|",
    ]
    for r in rows:
        lines.append(
            f"| {r['model']} | {r['engine_us_per_period']:.2f} µs | {r['floor_us_per_period']:.2f} µs | "
            f"{r['ratio']:.2f} | {r['events_engine']}, {r['events_floor']} | {r['end_state_difference']:.1e} |"
        )
    md = "\n".join(lines)
    print(md)
    note = (
        f"\n\n{N_PERIODS} periods from rest at Ω = 1, ε = 0.01, best of 20; floor: fixed grid of "
        f"{STEPS_PER_PERIOD} points per period, Newton on sign changes, no certificates. "
        f"{platform.machine()}, Python {platform.python_version()}.\n"
    )
    out = HERE / "results"
    out.mkdir(exist_ok=True)
    (out / "floor.md").write_text(md + note)
    (out / "floor.json").write_text(json.dumps(rows, indent=2))


if __name__ == "__main__":
    main()
