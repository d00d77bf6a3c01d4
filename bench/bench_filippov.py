"""Filippov simulation of the discontinuous ROM, the paper's Fig. 2 case (issue 4, items 3–4).

    .venv/bin/python bench/bench_filippov.py            # 120 forcing periods, writes bench/results/
    .venv/bin/python bench/bench_filippov.py --quick    # 60 periods, fewer repetitions

Fig. 2: Ω = 0.94, ε = 0.01, m = k = R = 1, first-order slow half-manifolds.  The caption gives
c⁺ = 0.01, c⁻ = 1.8 and the text c⁺ = 1.8, c⁻ = 0.01; both sets are simulated from rest.  For
each set this

* simulates the discontinuous ROM (Eq. 20) with the exact Filippov simulator
  (``simulate(rom, ...)``: exact region propagation, affine sliding model with exact exits) and
  with the independent scipy reference (``method=Scipy("DOP853", rtol=1e-12, atol=1e-14)``:
  solve_ivp on each region and on the nonlinear Filippov field, terminal events), checks that the
  sliding intervals agree to 1e-8, and times both (best of R runs after a warm-up call; the same
  2000-sample output grid); also the exact ``filippov_flow`` (no dense output) alone;
* counts the sliding intervals and the total sliding time in the first 20 periods (transient
  from rest) and over 20 periods after the transient (the last 20 periods of the run);
* draws the time histories x1(t), x2(t) of the full model, the discontinuous ROM and the min-
  and max-matched continuous ROMs, with the ROM's sliding intervals marked.

Outputs: ``bench/results/filippov.json``, ``filippov.md`` (the table for the README) and
``filippov_fig2.png``.
"""

from __future__ import annotations

import argparse
import json
import platform
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _timing import best_of  # noqa: E402

from pwlreduce.engine import Scipy, filippov_flow, simulate
from pwlreduce.models import bilinear_damping
from pwlreduce.reduction import build_model

RESULTS = Path(__file__).resolve().parent / "results"
OMEGA, EPS = 0.94, 0.01
SETS = {
    "caption": {"c_plus": 0.01, "c_minus": 1.8},
    "text": {"c_plus": 1.8, "c_minus": 0.01},
}
REFERENCE = Scipy(method="DOP853", rtol=1e-12, atol=1e-14)


def _best(fn, repeat: int) -> float:
    return best_of(fn, repeat, warmup=True)


def _window_stats(tr, a: float, b: float) -> dict:
    iv = [(s, e) for s, e, _ in tr.sliding_intervals if s >= a and s < b]
    return {
        "n_sliding_intervals": len(iv),
        "total_sliding_time": tr.sliding_time(a, b),
        "mean_interval": float(np.mean([e - s for s, e in iv])) if iv else 0.0,
    }


def run_set(name: str, params: dict, periods: int, repeat: int, n_samples: int) -> dict:
    system = bilinear_damping(eps=EPS, **params)
    rom = build_model(system, "discontinuous", 1)
    rt = rom.runtime(OMEGA)
    T = rt.period
    t_end = periods * T
    span = (0.0, t_end)
    ex = simulate(rom, span, omega=OMEGA, n_samples=n_samples)
    sc = simulate(rom, span, omega=OMEGA, n_samples=n_samples, method=REFERENCE)
    a, b = np.array(ex.sliding_intervals), np.array(sc.sliding_intervals)
    same = a.shape == b.shape
    diff = float(np.max(np.abs(a[:, :2] - b[:, :2]))) if same and a.size else (0.0 if same else np.inf)
    t_exact = _best(lambda: simulate(rom, span, omega=OMEGA, n_samples=n_samples), repeat)
    t_flow = _best(lambda: filippov_flow(rt, np.zeros(2), 0.0, t_end), repeat)
    t_scipy = _best(
        lambda: simulate(rom, span, omega=OMEGA, n_samples=n_samples, method=REFERENCE), max(1, repeat // 2)
    )
    # where the steady sliding happens: state and sides at the onsets of the last period
    last = [e for e in ex.events if e.kind == "sliding-start" and e.t >= t_end - T]
    ends = [e for e in ex.events if e.kind == "sliding-end" and e.t >= t_end - T]
    labels = rt.region_labels
    return {
        "params": params,
        "periods": periods,
        "period": T,
        "n_events": ex.n_events,
        "n_sliding_intervals": len(ex.sliding_intervals),
        "transient_first_20_periods": _window_stats(ex, 0.0, 20 * T),
        "steady_last_20_periods": _window_stats(ex, t_end - 20 * T, t_end),
        "first_sliding_onset": ex.sliding_intervals[0][0] if ex.sliding_intervals else None,
        "steady_onset_x1": float(last[0].z[0]) if last else None,
        "steady_arrives_from": labels[last[0].region_before] if last else None,
        "steady_leaves_to": labels[ends[0].region_after] if ends else None,
        "reference_same_number_of_intervals": same,
        "max_interval_difference_vs_scipy": diff,
        "max_state_difference_vs_scipy": float(np.max(np.abs(ex.z - sc.z))),
        "time_exact_simulate_s": t_exact,
        "time_exact_flow_s": t_flow,
        "time_scipy_reference_s": t_scipy,
        "speed_ratio_simulate": t_scipy / t_exact,
        "speed_ratio_flow": t_scipy / t_flow,
        "n_samples": n_samples,
    }


def plot(path: Path, periods: int) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    styles = {
        "full": dict(color="k", ls=":", lw=1.6, label="full model"),
        "discontinuous": dict(color="#e6b800", lw=1.4, label="discontinuous ROM (Filippov)"),
        "min": dict(color="tab:blue", lw=1.0, label="continuous ROM, min"),
        "max": dict(color="tab:orange", lw=1.0, ls="--", label="continuous ROM, max"),
    }
    fig, axes = plt.subplots(2, 2, figsize=(12, 6.2), sharex="col")
    for col, (name, params) in enumerate(SETS.items()):
        system = bilinear_damping(eps=EPS, **params)
        T = 2 * np.pi / OMEGA
        t_end = periods * T
        window = (t_end - 2.5 * T, t_end)
        tt = np.linspace(*window, 3000)
        trs = {}
        for v in styles:
            model = build_model(system, v, 1)
            tr = simulate(model, (0.0, t_end), omega=OMEGA, t_eval=np.concatenate([[0.0], tt]))
            trs[v] = tr
        for row, state in enumerate(("x1", "x2")):
            ax = axes[row, col]
            for v, st in styles.items():
                tr = trs[v]
                i = tr.output_names.index(state)
                ax.plot(tr.t[1:], tr.y_full[1:, i], **st)
            for a, b, _ in trs["discontinuous"].sliding_intervals:
                if b >= window[0]:
                    ax.axvspan(max(a, window[0]), b, color="tab:red", alpha=0.35, lw=0.8)
            ax.set_ylabel(state)
            ax.grid(alpha=0.3)
        c = f"c⁺ = {params['c_plus']:g}, c⁻ = {params['c_minus']:g}"
        axes[0, col].set_title(f"{name} parameters: {c}\n(sliding of the discontinuous ROM shaded red)", fontsize=10)
        axes[1, col].set_xlabel("t")
        axes[1, col].set_xlim(*window)
    axes[0, 0].legend(fontsize=8, loc="upper left")
    fig.suptitle(
        f"Fig. 2 case: Ω = {OMEGA}, ε = {EPS}, m = k = R = 1, steady state after {periods - 3} periods", fontsize=11
    )
    fig.tight_layout()
    fig.savefig(path, dpi=130)
    plt.close(fig)


def markdown(res: dict) -> str:
    lines = [
        "| parameter set | sliding intervals, periods 1–20 | sliding time, periods 1–20 | sliding intervals, last 20 periods | sliding time, last 20 periods | max Δ interval vs scipy | exact simulate | exact flow | scipy reference | speed-up (simulate / flow) |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for name, r in res["sets"].items():
        p = r["params"]
        tr, st = r["transient_first_20_periods"], r["steady_last_20_periods"]
        lines.append(
            f"| {name}: c⁺ = {p['c_plus']:g}, c⁻ = {p['c_minus']:g} | {tr['n_sliding_intervals']} | {tr['total_sliding_time']:.4f} "
            f"| {st['n_sliding_intervals']} | {st['total_sliding_time']:.6f} | {r['max_interval_difference_vs_scipy']:.1e} "
            f"| {1e3 * r['time_exact_simulate_s']:.1f} ms | {1e3 * r['time_exact_flow_s']:.1f} ms | {1e3 * r['time_scipy_reference_s']:.0f} ms "
            f"| {r['speed_ratio_simulate']:.0f}× / {r['speed_ratio_flow']:.0f}× |"
        )
    return "\n".join(lines) + "\n"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--periods", type=int, default=120, help="forcing periods of each run (≥ 40)")
    ap.add_argument("--repeat", type=int, default=5, help="best of R timings")
    ap.add_argument("--samples", type=int, default=2000)
    ap.add_argument("--quick", action="store_true", help="60 periods, 2 repetitions")
    args = ap.parse_args()
    if args.quick:
        args.periods, args.repeat = 60, 2
    RESULTS.mkdir(exist_ok=True)
    res = {
        "case": {"omega": OMEGA, "eps": EPS, "m": 1.0, "k": 1.0, "R": 1.0, "order": 1, "start": "rest"},
        "reference": {"method": REFERENCE.method, "rtol": REFERENCE.rtol, "atol": REFERENCE.atol},
        "machine": {"python": platform.python_version(), "processor": platform.processor() or platform.machine()},
        "sets": {},
    }
    for name, params in SETS.items():
        r = run_set(name, params, args.periods, args.repeat, args.samples)
        res["sets"][name] = r
        st = r["steady_last_20_periods"]
        print(
            f"{name:8s} c+={params['c_plus']:g} c-={params['c_minus']:g}: {r['n_sliding_intervals']} sliding intervals in "
            f"{args.periods} periods (first onset t={r['first_sliding_onset']:.6g}); last 20 periods: "
            f"{st['n_sliding_intervals']} intervals, total {st['total_sliding_time']:.9f}; "
            f"max |Δ| vs scipy {r['max_interval_difference_vs_scipy']:.2e}; "
            f"exact {1e3 * r['time_exact_simulate_s']:.1f} ms (flow {1e3 * r['time_exact_flow_s']:.1f} ms), "
            f"scipy {1e3 * r['time_scipy_reference_s']:.0f} ms -> {r['speed_ratio_simulate']:.0f}x / {r['speed_ratio_flow']:.0f}x"
        )
        assert r["reference_same_number_of_intervals"] and r["max_interval_difference_vs_scipy"] < 1e-8, r
    (RESULTS / "filippov.json").write_text(json.dumps(res, indent=2))
    (RESULTS / "filippov.md").write_text(markdown(res))
    plot(RESULTS / "filippov_fig2.png", args.periods)
    print(f"wrote {RESULTS / 'filippov.json'}, filippov.md, filippov_fig2.png")


if __name__ == "__main__":
    main()
