"""What the order of the slow manifolds buys, and how often the a priori min/max choice is right.

Issue 7, items 2 and 3.  For each paper model the FRC of the full model and of the min- and
max-matched ROMs with slow half-manifolds of order 0, 1, 2, 3 and exact are swept exactly as the
paper does (sweep-up, 60 + 4 periods, from rest), and the error E(Ω) of Eq. (60) on max x1 is
summarised by its maximum and mean modulus over the frequency range; the invariance residual of
Eq. (13) of the + half-manifold at Ω = 1 is listed beside it.  Then, over a grid of parameters of
both models, the a priori choice (``variant="auto"``) is compared with the better of min and max.

Run:  .venv/bin/python bench/bench_orders.py [--quick]
Writes bench/results/orders.md, orders.json, orders.png and apriori.md.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

from threadpoolctl import threadpool_limits

from pwlreduce.frc import SweepOptions
from pwlreduce.models import bilinear_damping, bilinear_stiffness
from pwlreduce.reduction import reduce
from pwlreduce.studies.orders import ORDERS, order_study, order_table, plot_order_study

RESULTS = Path(__file__).resolve().parent / "results"

CASES = [
    # (label, builder, eps, frequency grid): the paper's ranges (Fig. 7 around the main resonance, Fig. 11)
    ("bilinear stiffness, ε = 0.01", bilinear_stiffness, 0.01, "0.4:2.6:0.01"),
    ("bilinear stiffness, ε = 0.05", bilinear_stiffness, 0.05, "0.4:2.6:0.01"),
    ("bilinear damping, ε = 0.1", bilinear_damping, 0.1, "0.5:1.5:0.01"),
]


def errors(system, omegas, options, variants, order):
    """max and mean |E| of each variant against the full model on one grid."""
    row = order_study(system, omegas, orders=(order,), variants=variants, options=options)[0]
    return {v: (row[f"{v}_max"], row[f"{v}_mean"]) for v in variants}


def orders_table(quick: bool):
    options = SweepOptions(periods=20 if quick else 60, record=4)
    rows = []
    for label, build, eps, grid in CASES:
        if quick:
            grid = grid.rsplit(":", 1)[0] + ":0.1"
        rows += order_study(build(eps=eps), grid, options=options, label=label)
        for r in rows[-len(ORDERS) :]:
            print(
                f"{label:32s} order {r['order']:5s} residual {r['residual']:.2e}  "
                + "  ".join(f"{v}: max|E| {r[v + '_max']:.2e} mean {r[v + '_mean']:.2e}" for v in ("min", "max")),
                flush=True,
            )
    return rows


def apriori_table(quick: bool):
    """How often the far-field rule picks the better of min and max (smaller max |E|)."""
    options = SweepOptions(periods=20 if quick else 60, record=4)
    grids = {
        "bilinear damping": (
            bilinear_damping,
            "0.5:1.5:" + ("0.1" if quick else "0.02"),
            [
                dict(eps=e, c_plus=cp, c_minus=cp * r)
                for e in (0.01, 0.05, 0.1)
                for cp in (0.05, 0.1, 0.2)
                for r in (0.2, 5.0)
            ],
        ),
        "bilinear stiffness": (
            bilinear_stiffness,
            "0.4:2.6:" + ("0.1" if quick else "0.02"),
            [dict(eps=e, k_minus=r) for e in (0.01, 0.03, 0.05) for r in (0.5, 1.5, 2.0, 3.0)],
        ),
    }
    rows = []
    for name, (build, grid, points) in grids.items():
        if quick:
            points = points[::4]
        for p in points:
            system = build(**p)
            auto = reduce(system, "auto")
            e = errors(system, grid, options, ("min", "max", "auto"), 1)
            best = min(("min", "max"), key=lambda v: e[v][0])
            # auto may mix rules per fast state; it is right when it is no worse than the better one
            right = e["auto"][0] <= e[best][0] * (1 + 1e-6)
            rows.append(
                dict(
                    model=name,
                    **{k: float(v) for k, v in p.items()},
                    auto="/".join(auto.rules),
                    min=e["min"][0],
                    max=e["max"][0],
                    auto_err=e["auto"][0],
                    better=best,
                    right=bool(right),
                )
            )
            print(
                f"{name:20s} {p}  auto={auto.rules}  min {e['min'][0]:.2e} max {e['max'][0]:.2e} "
                f"auto {e['auto'][0]:.2e}  {'right' if right else 'WRONG'}",
                flush=True,
            )
    return rows


def write(rows, arows, quick):
    RESULTS.mkdir(exist_ok=True)
    suffix = "_quick" if quick else ""
    (RESULTS / f"orders{suffix}.json").write_text(json.dumps(dict(orders=rows, apriori=arows), indent=1))
    head, body = order_table(rows)
    lines = ["| " + " | ".join(h.replace("|", "\\|") for h in head) + " |", "|" + "---|" * len(head)]
    lines += ["| " + " | ".join(r) + " |" for r in body]
    (RESULTS / f"orders{suffix}.md").write_text("\n".join(lines) + "\n")
    n_right = sum(r["right"] for r in arows)
    alines = [
        f"a priori choice right in {n_right} of {len(arows)} grid points",
        "",
        "| model | parameters | auto rules | max\\|E\\| min | max\\|E\\| max | max\\|E\\| auto | better | auto right |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for r in arows:
        params = ", ".join(f"{k}={r[k]:g}" for k in r if k in ("eps", "c_plus", "c_minus", "k_minus"))
        alines.append(
            f"| {r['model']} | {params} | {r['auto']} | {r['min']:.2e} | {r['max']:.2e} | {r['auto_err']:.2e} "
            f"| {r['better']} | {'yes' if r['right'] else 'no'} |"
        )
    (RESULTS / f"apriori{suffix}.md").write_text("\n".join(alines) + "\n")

    import matplotlib

    matplotlib.use("Agg")
    fig = plot_order_study(rows)
    fig.savefig(RESULTS / f"orders{suffix}.png", dpi=130)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="coarse grids, few periods (a smoke run)")
    args = ap.parse_args(argv)
    with threadpool_limits(limits=1, user_api="blas"):
        t0 = time.perf_counter()
        rows = orders_table(args.quick)
        arows = apriori_table(args.quick)
        write(rows, arows, args.quick)
    print(f"done in {time.perf_counter() - t0:.1f} s; results in {RESULTS}")


if __name__ == "__main__":
    main()
