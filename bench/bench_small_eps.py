"""The exact engine as ε → 0 (issue 15): cost per forcing period flat in ε, accuracy against Radau.

    .venv/bin/python bench/bench_small_eps.py

For the full bilinear-damping and bilinear-stiffness models at ε = 1e-2 … 1e-8, Ω = 0.5, from
rest: the time per forcing period of `flow` over 64 periods (best of 5, numba warmed up), the
regions' representation (modal for all when the resonance test does not mistake the fast block,
|λ| ~ 1/ε, for a resonance), and — for ε ≥ 1e-6, where Radau still runs in seconds — the largest
difference of the slow states over 30 time units against `solve_ivp(method="Radau", rtol=1e-11,
atol=1e-14)` through the scipy reference, relative to their size.

Writes ``bench/results/small_eps.md`` and ``small_eps.json``.
"""

from __future__ import annotations

import json
import platform
import sys
import warnings
from pathlib import Path

import numpy as np

from pwlreduce.engine import Scipy, flow, simulate
from pwlreduce.engine._regions import region_data
from pwlreduce.models import bilinear_damping, bilinear_stiffness
from pwlreduce.reduction import build_model

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))
from _timing import best_of  # noqa: E402  (the benchmarks' one timing helper)

EPS = (1e-2, 1e-3, 1e-4, 1e-5, 1e-6, 1e-7, 1e-8)
OMEGA = 0.5


def main() -> None:
    rows = []
    for name, factory in (("bilinear-damping", bilinear_damping), ("bilinear-stiffness", bilinear_stiffness)):
        for eps in EPS:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                rt = build_model(factory(eps=eps), "full").runtime(OMEGA)
            data = region_data(rt)
            T = rt.period
            z0 = np.zeros(rt.n_states)
            flow(rt, z0, 0.0, 2 * T)
            per = best_of(lambda: flow(rt, z0, 0.0, 64 * T), 5, warmup=False) / 64
            diff = None
            if eps >= 1e-6:
                a = simulate(rt, (0.0, 30.0), None, n_samples=31)
                b = simulate(rt, (0.0, 30.0), None, n_samples=31, method=Scipy(method="Radau", rtol=1e-11, atol=1e-14))
                slow = slice(0, rt.n_states // 2)
                diff = float(np.abs(a.z[:, slow] - b.z[:, slow]).max() / np.abs(a.z[:, slow]).max())
            rows.append(
                dict(
                    model=name,
                    eps=eps,
                    us_per_period=1e6 * per,
                    modes=[int(x) for x in data.mode],
                    max_rel_diff_vs_radau=diff,
                )
            )
            print(rows[-1], flush=True)
    lines = ["| model | ε | flow per period | regions modal | slow states vs Radau (rel.) |", "|---|---|---|---|---|"]
    for r in rows:
        d = "—" if r["max_rel_diff_vs_radau"] is None else f"{r['max_rel_diff_vs_radau']:.1e}"
        lines.append(
            f"| {r['model']} | {r['eps']:.0e} | {r['us_per_period']:.1f} µs | "
            f"{'yes' if not any(r['modes']) else 'no ' + str(r['modes'])} | {d} |"
        )
    md = "\n".join(lines) + (
        f"\n\nΩ = {OMEGA}, from rest, `flow` over 64 periods (best of 5); Radau rtol 1e-11, "
        f"atol 1e-14 over 30 time units (ε ≥ 1e-6). {platform.machine()}, "
        f"Python {platform.python_version()}.\n"
    )
    print(md)
    out = HERE / "results"
    out.mkdir(exist_ok=True)
    (out / "small_eps.md").write_text(md)
    (out / "small_eps.json").write_text(json.dumps(rows, indent=2))


if __name__ == "__main__":
    main()
