"""Scaling of the full model and the ROM with the state dimension (issue 8, item 2).

For chains (``pwlreduce.models.chain``) with n_slow = n_fast = N, i.e. n = 4N states (the ROM has 2N),
this measures

* the exact simulator's cost per forcing period (``pwlreduce.engine.simulate``; setup — the
  runtime form and the per-region decompositions — separated from the per-period cost by timing
  1 and 1 + P periods on fresh models),
* the time of one brute-force FRC sweep (``pwlreduce.frc.sweep``, the period-map engine),
* the ROM's speed-up over the full model and its accuracy max |E(Ω)| (Eq. 60, on x1),

fits the growth t ∝ n^p (least squares in log–log over n ≥ 16), plots it, and checks on the
largest case that the exact propagator stays exact: (a) a linear chain (c⁺ = c⁻) against the
closed form expm of the augmented matrix, (b) the bilinear chain against scipy's solve_ivp at
tight tolerances.

    .venv/bin/python bench/bench_scaling.py                 # n = 4 … 200, writes bench/results/
    .venv/bin/python bench/bench_scaling.py --quick         # n = 4 … 32, fewer periods

Outputs: ``bench/results/scaling.json``, ``scaling.md`` (a table for the README) and
``scaling.png``.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _timing import best_of  # noqa: E402

from pwlreduce.engine import simulate
from pwlreduce.frc import SweepOptions, frc_error, sweep
from pwlreduce.models.chain import chain
from pwlreduce.reduction import build_model

RESULTS = Path(__file__).resolve().parent / "results"


def _best(fn, repeat: int) -> float:
    return best_of(fn, repeat, warmup=False)


def _sim_cost(system, variant, omega, periods, repeat):
    """(setup seconds, seconds per period) of the exact simulator, on fresh models.

    Setup (the runtime form at Ω and the per-region decompositions) is the time of a run over
    1/100 period; the per-period cost is (time over ``periods`` periods − setup) / ``periods``.
    """
    T = 2 * np.pi / omega

    def run(p):
        model = build_model(system, variant)  # fresh: nothing cached
        simulate(model, (0.0, p * T), omega=omega, n_samples=16)

    setup = _best(lambda: run(0.01), repeat)
    total = _best(lambda: run(periods), repeat)
    return setup, max(total - setup, 0.0) / periods


def _frc(system, variant, omegas, options, repeat):
    res = None

    def run():
        nonlocal res
        res = sweep(build_model(system, variant), omegas, options, progress=False)

    return _best(run, repeat), res


def _fit(ns, ts, n_min=16):
    ns, ts = np.asarray(ns, float), np.asarray(ts, float)
    keep = (ns >= n_min) & (ts > 0) & np.isfinite(ts)
    if keep.sum() < 2:
        return float("nan"), float("nan")
    p, c = np.polyfit(np.log(ns[keep]), np.log(ts[keep]), 1)
    return float(p), float(np.exp(c))


def exactness_checks(N, eps, omega):
    """Largest case: exact vs closed form (linear) and exact vs scipy (bilinear)."""
    import scipy.linalg as sla

    out = {}
    # (a) linear chain: one region, the flow is expm of the augmented matrix
    lin = chain(eps, n_slow=N, n_fast=N, c_plus=0.3, c_minus=0.3, c=0.3)
    model = build_model(lin, "full")
    rt = model.runtime(omega)
    rng = np.random.default_rng(0)
    z0 = rng.normal(size=rt.n_states) * 0.1
    t1 = 3 * 2 * np.pi / omega
    tr = simulate(model, (0.0, t1), z0, omega=omega, t_eval=[t1])
    G = rt.augmented(0)
    w = sla.expm(G * t1) @ np.concatenate([z0, rt.phi(0.0)])
    out["linear_vs_expm_rel"] = float(np.max(np.abs(tr.z[-1] - w[: rt.n_states])) / np.max(np.abs(w[: rt.n_states])))
    # (b) bilinear chain against solve_ivp
    sysb = chain(eps, n_slow=N, n_fast=N)
    for variant in ("full", "min"):
        m = build_model(sysb, variant)
        n = m.runtime(omega).n_states
        z0 = np.zeros(n)
        te = np.linspace(0, t1, 61)
        t0 = time.perf_counter()
        ex = simulate(m, (0.0, t1), z0, omega=omega, t_eval=te)
        t_exact = time.perf_counter() - t0
        t0 = time.perf_counter()
        sc = simulate(m, (0.0, t1), z0, omega=omega, t_eval=te, method="scipy", rtol=1e-11, atol=1e-13)
        t_scipy = time.perf_counter() - t0
        scale = max(np.max(np.abs(sc.y_full)), 1e-300)
        out[f"{variant}_vs_scipy_rel"] = float(np.max(np.abs(ex.y_full - sc.y_full)) / scale)
        out[f"{variant}_events_exact"] = len(ex.events)
        out[f"{variant}_events_scipy"] = len(sc.events)
        out[f"{variant}_time_exact_s"] = t_exact
        out[f"{variant}_time_scipy_s"] = t_scipy
    out["n_states"] = 4 * N
    return out


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--sizes", default="4,8,16,32,64,128,200", help="state dimensions n (multiples of 4)")
    ap.add_argument("--eps", type=float, default=0.01)
    ap.add_argument("--omega", default="0.5:1.5:0.1", help="FRC grid START:STOP:STEP")
    ap.add_argument("--periods", type=int, default=20, help="periods before recording, per frequency")
    ap.add_argument("--record", type=int, default=2)
    ap.add_argument("--sim-periods", type=int, default=200, help="periods of the simulate timing")
    ap.add_argument("--blas-threads", type=int, default=1, help="OpenBLAS threads (0: leave as is)")
    ap.add_argument("--variant", default="min")
    ap.add_argument("--repeat", type=int, default=2, help="best of R timings")
    ap.add_argument("--quick", action="store_true", help="n = 4…32, fewer periods (a smoke run)")
    ap.add_argument("--out", default=str(RESULTS))
    args = ap.parse_args(argv)
    if args.quick:
        args.sizes, args.periods, args.sim_periods, args.repeat = "4,8,16,32", 6, 40, 1
    if args.blas_threads:
        from threadpoolctl import threadpool_limits

        threadpool_limits(limits=args.blas_threads, user_api="blas")
    sizes = [int(s) for s in args.sizes.split(",")]
    if any(n % 4 for n in sizes):
        ap.error("--sizes must be multiples of 4 (n = 4 N for N bodies and N wheels)")
    from pwlreduce.frc import parse_grid

    omegas = parse_grid(args.omega)
    options = SweepOptions(periods=args.periods, record=args.record)
    out_dir = Path(args.out)
    out_dir.mkdir(parents=True, exist_ok=True)

    # warm up every compiled kernel once (numba loads or compiles on first use)
    warm = chain(args.eps, n_slow=1, n_fast=1)
    for v in ("full", args.variant):
        simulate(build_model(warm, v), (0.0, 20.0), omega=1.0, n_samples=8)
        sweep(build_model(warm, v), [1.0], SweepOptions(periods=1, record=1), progress=False)

    rows = []
    for n in sizes:
        N = n // 4
        t0 = time.perf_counter()
        system = chain(args.eps, n_slow=N, n_fast=N)
        t_build = time.perf_counter() - t0
        row = {"n": n, "n_rom": 2 * N, "build_s": t_build}
        for label, variant in (("full", "full"), ("rom", args.variant)):
            setup, per = _sim_cost(system, variant, 1.0, args.sim_periods, args.repeat)
            t_frc, res = _frc(system, variant, omegas, options, args.repeat)
            row[f"sim_setup_{label}_s"] = setup
            row[f"sim_per_period_{label}_s"] = per
            row[f"frc_{label}_s"] = t_frc
            row[f"_res_{label}"] = res
        err = frc_error(row.pop("_res_full"), row.pop("_res_rom"), "x1")["E"].values
        row["max_abs_E"] = float(np.nanmax(np.abs(err)))
        row["speedup_sim"] = row["sim_per_period_full_s"] / max(row["sim_per_period_rom_s"], 1e-12)
        row["speedup_frc"] = row["frc_full_s"] / row["frc_rom_s"]
        rows.append(row)
        print(
            f"n={n:4d} (ROM {2 * N:3d}): sim/period full {row['sim_per_period_full_s'] * 1e3:8.3f} ms, ROM "
            f"{row['sim_per_period_rom_s'] * 1e3:8.3f} ms | FRC full {row['frc_full_s']:7.3f} s, ROM {row['frc_rom_s']:7.3f} s "
            f"(x{row['speedup_frc']:.1f}) | max|E| {row['max_abs_E']:.2e}",
            flush=True,
        )

    fits = {}
    for key in (
        "sim_per_period_full_s",
        "sim_per_period_rom_s",
        "frc_full_s",
        "frc_rom_s",
        "sim_setup_full_s",
        "sim_setup_rom_s",
    ):
        p, c = _fit([r["n"] for r in rows], [r[key] for r in rows])
        fits[key] = {"exponent": p, "prefactor": c}
    print("fitted t ∝ n^p (n ≥ 16): " + ", ".join(f"{k}: p = {v['exponent']:.2f}" for k, v in fits.items()))

    checks = exactness_checks(max(sizes) // 4, args.eps, 1.0)
    print("exactness on the largest case:", json.dumps(checks))

    meta = {
        "eps": args.eps,
        "omega": args.omega,
        "sweep": {"periods": args.periods, "record": args.record},
        "variant": args.variant,
        "blas_threads": args.blas_threads or "default",
        "sim_periods": args.sim_periods,
        "model": "chain, n_slow = n_fast = n/4, bilinear damper on wheel 1, defaults otherwise",
        "machine": f"{platform.machine()}, {os.cpu_count()} cores, Python {platform.python_version()}",
        "load_average_at_end": os.getloadavg(),
        "command": " ".join([Path(sys.executable).name, *sys.argv]),
    }
    (out_dir / "scaling.json").write_text(
        json.dumps({"meta": meta, "rows": rows, "fits": fits, "exactness": checks}, indent=2)
    )
    _write_table(out_dir / "scaling.md", rows, fits, checks, meta)
    _plot(out_dir / "scaling.png", rows, fits, meta)
    print(f"wrote {out_dir / 'scaling.json'}, {out_dir / 'scaling.md'}, {out_dir / 'scaling.png'}")
    return 0


def _write_table(path, rows, fits, checks, meta):
    lines = [
        f"Chain with n_slow = n_fast = n/4 (bilinear damper on wheel 1), ε = {meta['eps']}, ROM `{meta['variant']}`; "
        f"FRC sweep Ω = {meta['omega']}, {meta['sweep']['periods']} + {meta['sweep']['record']} periods per Ω; "
        f"simulate: {meta['sim_periods']} periods at Ω = 1 (setup excluded); {meta['machine']}, OpenBLAS threads {meta['blas_threads']}.",
        "",
        "| n (full) | n (ROM) | sim / period, full | sim / period, ROM | FRC, full | FRC, ROM | FRC speed-up | max \\|E(Ω)\\| |",
        "|---:|---:|---:|---:|---:|---:|---:|---:|",
    ]
    for r in rows:
        lines.append(
            f"| {r['n']} | {r['n_rom']} | {r['sim_per_period_full_s'] * 1e3:.3f} ms | {r['sim_per_period_rom_s'] * 1e3:.3f} ms | "
            f"{r['frc_full_s']:.2f} s | {r['frc_rom_s']:.2f} s | {r['speedup_frc']:.1f}× | {r['max_abs_E']:.1e} |"
        )
    lines += [
        "",
        "Fitted growth t ∝ n^p (n ≥ 16): "
        + ", ".join(f"{k.removesuffix('_s')}: p = {v['exponent']:.2f}" for k, v in fits.items()),
        "",
        "Setup of the exact simulator at one Ω (runtime form, per-region decompositions): "
        + ", ".join(
            f"n = {r['n']}: {r['sim_setup_full_s'] * 1e3:.1f} / {r['sim_setup_rom_s'] * 1e3:.1f} ms" for r in rows
        )
        + " (full / ROM).",
        "",
        f"Exactness at n = {checks['n_states']}: linear chain vs expm {checks['linear_vs_expm_rel']:.1e} (relative); "
        f"bilinear full model vs scipy (rtol 1e-11) {checks['full_vs_scipy_rel']:.1e}, ROM {checks['min_vs_scipy_rel']:.1e}; "
        f"events exact/scipy {checks['full_events_exact']}/{checks['full_events_scipy']} (full), "
        f"{checks['min_events_exact']}/{checks['min_events_scipy']} (ROM).",
    ]
    path.write_text("\n".join(lines) + "\n")


def _plot(path, rows, fits, meta):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    n = np.array([r["n"] for r in rows], float)
    fig, axes = plt.subplots(1, 3, figsize=(15, 4.3))
    ax = axes[0]
    for key, label, style in (
        ("sim_per_period_full_s", "simulate / period, full", "o-"),
        ("sim_per_period_rom_s", "simulate / period, ROM", "o--"),
        ("frc_full_s", "FRC sweep, full", "s-"),
        ("frc_rom_s", "FRC sweep, ROM", "s--"),
    ):
        t = np.array([r[key] for r in rows])
        line = ax.loglog(n, t, style, label=f"{label} (p = {fits[key]['exponent']:.2f})")[0]
        f = fits[key]
        if np.isfinite(f["exponent"]):
            nn = n[n >= 16]
            ax.loglog(nn, f["prefactor"] * nn ** f["exponent"], ":", color=line.get_color(), lw=1)
    ax.set_xlabel("state dimension n of the full model")
    ax.set_ylabel("seconds")
    ax.set_title(f"cost vs n (chain, ε = {meta['eps']})")
    ax.legend(fontsize=8)
    ax = axes[1]
    ax.semilogx(n, [r["speedup_frc"] for r in rows], "s-", label="FRC sweep")
    ax.semilogx(n, [r["speedup_sim"] for r in rows], "o-", label="simulate / period")
    ax.axhline(1, color="k", lw=0.8)
    ax.set_xlabel("n")
    ax.set_ylabel("t_full / t_ROM")
    ax.set_title("ROM speed-up")
    ax.legend(fontsize=8)
    ax = axes[2]
    ax.semilogx(n, [r["max_abs_E"] for r in rows], "o-")
    ax.set_xlabel("n")
    ax.set_ylabel("max |E(Ω)|")
    ax.set_title(f"ROM accuracy ({meta['variant']}, Eq. 60 on x1)")
    fig.tight_layout()
    fig.savefig(path, dpi=130)
    plt.close(fig)


if __name__ == "__main__":
    raise SystemExit(main())
