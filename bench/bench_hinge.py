"""Several piecewise-linear elements (issue 13): accuracy of the continuous ROMs against ε and the
composition, and their cost against the full model.

For ``half-car`` and ``clearance`` at ε = 0.005, 0.01, 0.02: sweep-up FRCs (60 + 4 periods) of the
full model and of the ``auto`` (far-field max–min lattice), ``min``, ``max`` and ``near-field``
ROMs (the a priori choice of :mod:`pwlreduce.studies.nearfield`, from runs of the ROM at 12
frequencies of the sweep's range); the peak-normalised amplitude error away from bifurcations
(:mod:`pwlreduce.studies.measures`), its slope in ε, and the sweeps' wall times; the paper's
one-element quarter car (and with c⁺ and c⁻ swapped) and bilinear-stiffness oscillator for
comparison.  Writes ``bench/results/hinge.md``, ``hinge.json`` and
``hinge.png`` (FRCs at ε = 0.01 and the error against ε).

    .venv/bin/python bench/bench_hinge.py            # the whole study, a few minutes
    .venv/bin/python bench/bench_hinge.py --quick    # coarse grids, one ε (a smoke run)
"""

from __future__ import annotations

import argparse
import json
import platform
import sys
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent / "src"))

from pwlreduce._util import single_blas  # noqa: E402
from pwlreduce.models import bilinear_damping, bilinear_stiffness  # noqa: E402
from pwlreduce.models.vehicles import clearance, half_car  # noqa: E402
from pwlreduce.studies.measures import hinge_accuracy_study, log_slope  # noqa: E402
from pwlreduce.studies.nearfield import NEAR_FIELD, near_field_rules  # noqa: E402

CASES = {
    "clearance": (clearance, "0.3:3.0:0.025", "x1"),
    "half-car": (half_car, "0.3:2.5:0.025", "x1"),
    # one element, for comparison: the paper's quarter car (c+ < c-) and with c+ and c- swapped
    "quarter-car": (bilinear_damping, "0.5:1.5:0.01", "x1"),
    "quarter-car c+>c-": (lambda eps: bilinear_damping(eps, c_plus=0.5, c_minus=0.1), "0.5:1.5:0.01", "x1"),
    "bilinear-stiffness": (bilinear_stiffness, "0.3:3.0:0.025", "x1"),
}
VARIANTS = ("auto", "min", "max", NEAR_FIELD)
#: frequencies of the sweep's range the near-field choice runs the ROM at
N_CRITERION = 12
EPS = (0.005, 0.01, 0.02)


def run(quick: bool) -> dict:
    out: dict = {"rows": [], "frcs": {}}
    eps_values = (0.01,) if quick else EPS
    for name, (build, grid, state) in CASES.items():
        if quick:
            start, stop, _ = grid.split(":")
            grid = f"{start}:{stop}:0.1"
        lo, hi = (float(v) for v in grid.split(":")[:2])

        def near_field(system, lo=lo, hi=hi):
            return tuple(near_field_rules(system, np.linspace(lo, hi, N_CRITERION)))

        # one study over every ε: the same frequencies are left out at each ε
        rows, frcs = hinge_accuracy_study(
            build, name, eps_values, grid, VARIANTS[:-1] + ((NEAR_FIELD, near_field),), state=state
        )
        out["rows"] += rows
        out["frcs"][name] = frcs
        for r in rows:
            print(
                f"{name:10s} ε={r['eps']:<6g} {r['variant']:5s} max E = {r['max_E_over_eps']:.2f} ε, "
                f"median {r['median_E'] / r['eps']:.2f} ε ({r['n_used']}/{r['n_freq']} frequencies); "
                f"sweep {r['seconds']:.2f} s vs full {r['full_seconds']:.2f} s; "
                f"{r['n_surfaces']} surfaces, {r['n_regions']} regions"
                + (f"; near-field rules {r['rules']} ({r['choice_seconds']:.1f} s)" if "rules" in r else ""),
                flush=True,
            )
    return out


def manifold_tracking(eps: float = 0.01, omega: float = 1.0) -> list[dict]:
    """How closely the full quarter car's fast state follows its region's slow manifold: the mean
    over one steady period of |y_i − h_σ,i(x, t)| for the region σ the full state is in, with the
    exact manifolds and with the order-1 ones, against the mean |h_+,i − h_−,i| of the order-1
    pieces (what a lattice's choice changes); the premise of the near-field choice."""
    from pwlreduce.engine import simulate
    from pwlreduce.reduction import full_model
    from pwlreduce.reduction.manifolds import region_manifold
    from pwlreduce.system.hinge import HingeSystem

    system = HingeSystem.from_cpwl(bilinear_damping(eps))
    nfo = system.normal_form()
    nf, s = nfo.system, system.n_slow
    T = 2 * np.pi / omega
    t = np.linspace(60 * T, 61 * T, 4001)
    z = simulate(full_model(system), (0.0, 61 * T), omega=omega, t_eval=t).z @ nfo.T.T
    phi = np.stack([np.ones_like(t), np.cos(omega * t), np.sin(omega * t)], axis=1)
    x, y = z[:, :s], z[:, s:]
    active = (z @ nf.elements[0].normal + nf.elements[0].offset >= 0).astype(int)

    def pieces(order):
        h = {p: region_manifold(nf.region(p), order, omega) for p in (0, 1)}
        return {p: x @ h[p].H.T + phi @ h[p].V.T for p in h}

    rows = []
    exact, first = pieces("exact"), pieces(1)
    for i, name in enumerate(nf.fast_names):
        own = {k: np.where(active == 1, v[1][:, i], v[0][:, i]) for k, v in (("exact", exact), ("order 1", first))}
        rows.append(
            {
                "fast": name,
                "exact": float(np.mean(np.abs(y[:, i] - own["exact"]))),
                "order1": float(np.mean(np.abs(y[:, i] - own["order 1"]))),
                "pieces": float(np.mean(np.abs(first[1][:, i] - first[0][:, i]))),
            }
        )
    return rows


def summarise(rows: list[dict]) -> list[dict]:
    summary = []
    for name in CASES:
        by = {(r["eps"], r["variant"]): r for r in rows if r["model"] == name}
        eps_values = sorted({e for e, _ in by})
        for v in VARIANTS:
            errs = [by[(e, v)]["max_E"] for e in eps_values]
            summary.append(
                {
                    "model": name,
                    "variant": v,
                    "rules": {e: by[(e, v)]["rules"] for e in eps_values} if v == NEAR_FIELD else None,
                    "max_E_over_eps": {e: by[(e, v)]["max_E_over_eps"] for e in eps_values},
                    "slope": log_slope(eps_values, errs) if len(eps_values) > 1 else float("nan"),
                    "speed_up": float(
                        np.median([by[(e, v)]["full_seconds"] / by[(e, v)]["seconds"] for e in eps_values])
                    ),
                }
            )
    return summary


def plot(out: dict, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(2, len(CASES), figsize=(5.5 * len(CASES), 7.5), squeeze=False)
    for col, name in enumerate(CASES):
        frcs = out["frcs"][name]
        eps0 = 0.01
        ax = axes[0, col]
        for v, style in (("full", "k-"), ("auto", "C0--"), ("min", "C1:"), ("max", "C2:"), (NEAR_FIELD, "C3-.")):
            r = frcs[(eps0, v)]
            i = r.output_names.index(CASES[name][2])
            ax.plot(r.omega, 0.5 * (r.maxima[:, i] - r.minima[:, i]), style, lw=1.2, label=v)
        ax.set_title(f"{name}, ε = {eps0:g}: amplitude of {CASES[name][2]}")
        ax.set_xlabel("Ω")
        ax.legend()
        ax = axes[1, col]
        rows = [r for r in out["rows"] if r["model"] == name]
        for v, mk in (("auto", "o-"), ("min", "s--"), ("max", "^--"), (NEAR_FIELD, "D-")):
            pts = sorted((r["eps"], r["max_E"]) for r in rows if r["variant"] == v)
            ax.loglog([p[0] for p in pts], [p[1] for p in pts], mk, label=v)
        e = np.array(sorted({r["eps"] for r in rows}))
        if len(e) > 1:
            ax.loglog(e, e, "k:", lw=0.8, label="ε")
        ax.set_xlabel("ε")
        ax.set_ylabel("max E away from bifurcations")
        ax.legend()
    fig.tight_layout()
    fig.savefig(path, dpi=110)


def write(out: dict, summary: list[dict], quick: bool) -> None:
    res = HERE / "results"
    res.mkdir(exist_ok=True)
    stem = "hinge_quick" if quick else "hinge"
    track = out.get("tracking", [])
    (res / f"{stem}.json").write_text(
        json.dumps({"rows": out["rows"], "summary": summary, "tracking": track}, indent=1, default=str)
    )
    lines = [
        "| model | variant | max E / ε at ε = "
        + ", ".join(f"{e:g}" for e in sorted(summary[0]["max_E_over_eps"]))
        + " | slope in ε | full sweep / ROM sweep |",
        "|---|---|---|---|---|",
    ]
    for s in summary:
        errs = ", ".join(f"{v:.2f}" for _, v in sorted(s["max_E_over_eps"].items()))
        lines.append(f"| {s['model']} | {s['variant']} | {errs} | {s['slope']:.2f} | {s['speed_up']:.2f}× |")
    lines += ["", "Near-field rules per fast variable (at each ε):", ""]
    for s in summary:
        if s["rules"]:
            rules = sorted(s["rules"].items())
            same = len({r for _, r in rules}) == 1
            txt = rules[0][1] if same else "; ".join(f"ε = {e:g}: {r}" for e, r in rules)
            lines.append(f"* {s['model']}: {txt}")
    if track:
        lines += [
            "",
            "The full quarter car's fast state against its region's slow manifold (ε = 0.01, Ω = 1, one steady "
            "period; mean |y − h_σ| with σ the full state's region; `bench_hinge.manifold_tracking`):",
            "",
            "| fast | exact h_σ | order-1 h_σ | order-1 pieces \\|h₊ − h₋\\| |",
            "|---|---|---|---|",
        ]
        lines += [f"| {r['fast']} | {r['exact']:.1e} | {r['order1']:.1e} | {r['pieces']:.1e} |" for r in track]
    lines += [
        "",
        "E(Ω) = |u − ũ| / max u, u the amplitude (max − min)/2 of x1 over the recorded window, on the "
        "frequencies where every FRC is 1-periodic and away from jumps (pwlreduce.studies.measures); sweep-up, "
        f"60 + 4 periods; grids {', '.join(f'{k}: {v[1]}' for k, v in CASES.items())}; near-field: "
        f"pwlreduce.studies.nearfield.near_field_rules at {N_CRITERION} frequencies of the grid's range. "
        f"{platform.machine()}, Python {platform.python_version()}.",
    ]
    (res / f"{stem}.md").write_text("\n".join(lines) + "\n")
    plot(out, res / f"{stem}.png")
    print("\n".join(lines))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="coarse grids and one ε")
    args = ap.parse_args()
    with single_blas():
        out = run(args.quick)
        out["tracking"] = manifold_tracking()
    write(out, summarise(out["rows"]), args.quick)


if __name__ == "__main__":
    main()
