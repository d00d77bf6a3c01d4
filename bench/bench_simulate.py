"""Benchmark of the exact simulator (issue 3): full bilinear-stiffness model vs LSODA.

    PYTHONPATH=src python bench/bench_simulate.py [--quick] [--json PATH]

* the full model of Eq. (45) (ε = 0.01, Ω = 1, from rest) for 64 forcing periods, exact
  simulator vs ``scipy.integrate.solve_ivp(method="LSODA", rtol=1e-10, atol=1e-12)`` with the
  analytic Jacobian M± (one right-hand side that picks the region by the sign of x1, as a user
  would write it); the ratio of the wall times and the agreement of the end states;
* time per forcing period of the full model and of the max-matched ROM (simulate with dense
  output, and flow without / with the Jacobian);
* a frequency sweep of 221 frequencies × 64 periods with ``flow`` (per-frequency set-up
  included) against LSODA timed on a subset of the frequencies.

numba compilation (or loading its on-disk cache) is kept out of every timing: each timed call is
made once before it is timed.  Times are the best of several repetitions.
"""

from __future__ import annotations

import argparse
import json
import time
import warnings

import numpy as np
from scipy.integrate import solve_ivp

from pwlreduce.engine import Scipy, flow, simulate
from pwlreduce.models import bilinear_stiffness
from pwlreduce.reduction import full_model, reduce


def best_time(fn, repeat: int) -> tuple[float, object]:
    out = fn()  # warm-up (numba cache load, region set-up of this Ω)
    best = np.inf
    for _ in range(repeat):
        t = time.perf_counter()
        out = fn()
        best = min(best, time.perf_counter() - t)
    return best, out


def lsoda_full(rt, t1: float):
    """solve_ivp LSODA on the full model, region by the sign of x1, analytic Jacobian."""
    M, N, sz = rt.M, rt.N, rt.S_z[0]
    ros = rt.region_of_signs
    hw = rt.omega * np.arange(1, rt.n_harmonics + 1)

    def region(z):
        return ros[1 if sz @ z >= 0 else 0]

    def rhs(t, z):
        a = t * hw
        ph = np.empty(1 + 2 * len(hw))
        ph[0] = 1.0
        ph[1::2] = np.cos(a)
        ph[2::2] = np.sin(a)
        r = region(z)
        return M[r] @ z + N[r] @ ph

    def jac(t, z):
        return M[region(z)]

    return solve_ivp(rhs, (0.0, t1), np.zeros(rt.n_states), method="LSODA", rtol=1e-10, atol=1e-12, jac=jac)


def main(argv=None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="fewer repetitions and sweep frequencies")
    ap.add_argument("--json", metavar="PATH", help="also write the numbers as JSON")
    args = ap.parse_args(argv)
    rep = 3 if args.quick else 10
    warnings.simplefilter("ignore")

    system = bilinear_stiffness(eps=0.01)
    fm = full_model(system)
    rom = reduce(system, "max")
    omega, n_per = 1.0, 64
    rt = fm.runtime(omega)
    T = rt.period
    t1 = n_per * T
    res: dict = {"model": "bilinear stiffness, eps=0.01, Omega=1, from rest", "periods": n_per}

    # -- 1. exact vs LSODA, 64 periods --------------------------------------------------------
    t_exact, tr = best_time(lambda: simulate(fm, (0.0, t1), omega=omega), rep)
    t_flow, fr = best_time(lambda: flow(rt, np.zeros(4), 0.0, t1), rep)
    t0 = time.perf_counter()
    ls = lsoda_full(rt, t1)
    t_lsoda = time.perf_counter() - t0
    z_ls = ls.y[:, -1]
    scale = float(np.max(np.abs(tr.z)))
    diff = float(np.max(np.abs(tr.z_end - z_ls)))
    res.update(
        t_exact_simulate_s=t_exact,
        t_exact_flow_s=t_flow,
        t_lsoda_s=t_lsoda,
        lsoda_steps=int(ls.t.size - 1),
        lsoda_rhs_evals=int(ls.nfev),
        ratio_simulate=t_lsoda / t_exact,
        ratio_flow=t_lsoda / t_flow,
        end_state_exact=tr.z_end.tolist(),
        end_state_lsoda=z_ls.tolist(),
        end_state_max_abs_diff=diff,
        end_state_rel_diff=diff / scale,
        n_events=tr.n_events,
    )
    # an independent tight reference: the event-restarted scipy backend (DOP853, rtol 1e-13)
    ref = simulate(fm, (0.0, t1), omega=omega, n_samples=2, method=Scipy("DOP853", rtol=1e-13, atol=1e-15))
    res["end_state_diff_exact_vs_dop853_1e-13"] = float(np.max(np.abs(tr.z_end - ref.z_end)))
    res["end_state_diff_lsoda_vs_dop853_1e-13"] = float(np.max(np.abs(z_ls - ref.z_end)))

    # -- 2. time per forcing period ---------------------------------------------------------------
    rt_rom = rom.runtime(omega)
    t_rom_sim, tr_rom = best_time(lambda: simulate(rom, (0.0, t1), omega=omega), rep)
    t_rom_flow, _ = best_time(lambda: flow(rt_rom, np.zeros(rt_rom.n_states), 0.0, t1), rep)
    z_ss = fr.z1  # near the steady state after 64 periods
    t_full_1p, _ = best_time(lambda: flow(rt, z_ss, t1, t1 + T), 5 * rep)
    t_full_1p_jac, _ = best_time(lambda: flow(rt, z_ss, t1, t1 + T, jacobian=True), 5 * rep)
    zr = tr_rom.z_end
    t_rom_1p_jac, _ = best_time(lambda: flow(rt_rom, zr, t1, t1 + T, jacobian=True), 5 * rep)
    res.update(
        per_period_full_simulate_s=t_exact / n_per,
        per_period_full_flow_s=t_flow / n_per,
        per_period_rom_max_simulate_s=t_rom_sim / n_per,
        per_period_rom_max_flow_s=t_rom_flow / n_per,
        one_period_call_full_flow_s=t_full_1p,
        one_period_call_full_flow_jacobian_s=t_full_1p_jac,
        one_period_call_rom_max_flow_jacobian_s=t_rom_1p_jac,
        rom_max_n_events=tr_rom.n_events,
    )

    # -- 3. frequency sweep: 221 frequencies x 64 periods --------------------------------------
    omegas = np.linspace(0.4, 2.6, 221)
    flow(fm.runtime(omegas[0]), np.zeros(4), 0.0, 1.0)  # warm-up
    t0 = time.perf_counter()
    for w in omegas:
        r_w = fm.runtime(float(w))
        flow(r_w, np.zeros(4), 0.0, n_per * 2 * np.pi / w)
    t_sweep = time.perf_counter() - t0
    sub = omegas[:: (55 if args.quick else 22)]
    t0 = time.perf_counter()
    for w in sub:
        lsoda_full(fm.runtime(float(w)), n_per * 2 * np.pi / w)
    t_lsoda_sub = time.perf_counter() - t0
    t_lsoda_sweep = t_lsoda_sub * len(omegas) / len(sub)
    res.update(
        sweep_exact_s=t_sweep,
        sweep_lsoda_estimated_s=t_lsoda_sweep,
        sweep_lsoda_frequencies_timed=int(len(sub)),
        sweep_ratio=t_lsoda_sweep / t_sweep,
    )

    print(f"Full bilinear-stiffness model (eps=0.01, Omega=1, from rest), {n_per} periods, {tr.n_events} events")
    print(f"  exact simulate (2000 samples) : {t_exact * 1e3:9.3f} ms")
    print(f"  exact flow (end state only)   : {t_flow * 1e3:9.3f} ms")
    print(
        f"  LSODA rtol=1e-10 atol=1e-12   : {t_lsoda * 1e3:9.1f} ms  ({res['lsoda_steps']} steps, {res['lsoda_rhs_evals']} rhs)"
    )
    print(f"  ratio LSODA / exact simulate  : {res['ratio_simulate']:9.0f} x")
    print(f"  ratio LSODA / exact flow      : {res['ratio_flow']:9.0f} x")
    print(f"  end state |exact - LSODA|_inf : {diff:.2e}  (relative to max|z| = {scale:.3g}: {diff / scale:.2e})")
    print(
        f"  vs DOP853 rtol 1e-13 (events) : exact {res['end_state_diff_exact_vs_dop853_1e-13']:.2e}, "
        f"LSODA {res['end_state_diff_lsoda_vs_dop853_1e-13']:.2e}"
    )
    print("Time per forcing period")
    print(
        f"  full model   simulate {res['per_period_full_simulate_s'] * 1e6:8.1f} us   flow {res['per_period_full_flow_s'] * 1e6:8.1f} us"
    )
    print(
        f"  max-ROM      simulate {res['per_period_rom_max_simulate_s'] * 1e6:8.1f} us   flow {res['per_period_rom_max_flow_s'] * 1e6:8.1f} us"
    )
    print(
        f"  one call flow(one period): full {t_full_1p * 1e6:7.1f} us, with Jacobian {t_full_1p_jac * 1e6:7.1f} us; "
        f"max-ROM with Jacobian {t_rom_1p_jac * 1e6:7.1f} us"
    )
    print(f"Sweep 221 frequencies x {n_per} periods (flow, set-up per frequency included)")
    print(
        f"  exact {t_sweep:.3f} s, LSODA estimated {t_lsoda_sweep:.1f} s (timed on {len(sub)} frequencies): "
        f"{res['sweep_ratio']:.0f} x"
    )
    print("(numba compile/cache load excluded: every timed call is made once before timing)")
    if args.json:
        with open(args.json, "w") as fh:
            json.dump(res, fh, indent=2)
    return res


if __name__ == "__main__":
    main()
