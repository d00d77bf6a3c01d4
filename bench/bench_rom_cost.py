"""Where a reduced model's sweep spends its time, against its full model (issue 26).

    OPENBLAS_NUM_THREADS=1 PYTHONPATH=src .venv/bin/python bench/bench_rom_cost.py [--rounds 7]
        [--continuation-rounds 5] [--out PATH]

For the paper's two one-element models (bilinear stiffness, bilinear damping; ε = 0.01) and each
variant (full, critical, discontinuous, min, max, auto): the 221-frequency sweep (Ω = 0.4:2.6:0.01,
60 + 4 periods, extrema of the lifted outputs over the last 4) of a new model object whose
Ω-independent set-up is done (one runtime form at an Ω off the grid, untimed), split by timers
wrapped around

* ``model.runtime(Ω)`` — the runtime form at each Ω (pieces, lifts, OmegaForm),
* ``engine.exact._kernel_data`` — the engine's per-Ω region data (eigen-decompositions, modal
  forcing terms, ``engine/_regions.py``) and the output watches' data,
* ``K.propagate`` — the compiled kernel (one call per frequency),
* ``frc.detect_period``,

the rest being Python per frequency (PeriodMap.run, result assembly).  A second, untimed pass
counts the engine's work (``_engine_probe.engine_work``: events = crossings and grazings, steps =
the kernel's look-ahead tests, per forcing period).  At Ω = 1 (rest, 64 periods) it also times
``PeriodMap.run`` with the extrema of the last 4 periods (``record=4``) and without them
(``extrema=False``; the output watches' share), and, for the min/max ROMs, the same run with every
surface watched in every region (``watched`` all True) against the model's own ``watched``
(``RegionSelector.relevance``).  The timed sweep without timers (``plain``) is also taken.

Rounds alternate the models (forward, then backward); every figure is the median over rounds.
A second table times the continuation FRC (``branches.continuation`` over [0.4, 2.6] with the
exact solves at the 221 grid frequencies; ``--continuation-rounds`` alternated rounds, median),
with its period-map evaluations and the engine's events and steps per evaluation.
The machine is shared: the ratios to the full model are the figures to read.
Writes ``bench/results/rom-cost.md`` and ``bench/results/rom-cost.json``.
"""

from __future__ import annotations

import argparse
import gc
import json
import platform
import time
import warnings
from pathlib import Path

import numpy as np
from _engine_probe import engine_work
from _timing import best_of

from pwlreduce import frc, models
from pwlreduce.engine import exact
from pwlreduce.frc import SweepOptions, parse_grid, sweep
from pwlreduce.periodic import PeriodMap
from pwlreduce.reduction import build_model
from pwlreduce.runtime import PWAModel

HERE = Path(__file__).resolve().parent
SYSTEMS = ("bilinear_stiffness", "bilinear_damping")
VARIANTS = ("full", "critical", "discontinuous", "min", "max", "auto")
GRID = "0.4:2.6:0.01"
OPT = SweepOptions(periods=60, record=4)


def build(factory: str, variant: str):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        m = build_model(getattr(models, factory)(eps=0.01), variant)
    m.runtime(0.40005)  # the Ω-independent set-up, off the grid
    return m


def watching_all(rt: PWAModel) -> PWAModel:
    keep = [f for f in rt.__dataclass_fields__ if f not in ("region_of_signs", "selector", "watched")]
    return PWAModel(
        **{f: getattr(rt, f) for f in keep},
        region_of_signs=rt.selector,
        watched=np.ones((rt.n_regions, rt.n_surfaces), bool),
    )


def timed_sweep(factory: str, variant: str, grid) -> dict:
    m = build(factory, variant)
    acc = dict(runtime=0.0, kernel_data=0.0, kernel=0.0, detect=0.0)
    rt_fn, kd_fn, prop, det = m.runtime, exact._kernel_data, exact.K.propagate, frc.detect_period

    def wrap(fn, key):
        def w(*a):
            t0 = time.perf_counter()
            try:
                return fn(*a)
            finally:
                acc[key] += time.perf_counter() - t0

        return w

    m.runtime = wrap(rt_fn, "runtime")
    exact._kernel_data, exact.K.propagate = wrap(kd_fn, "kernel_data"), wrap(prop, "kernel")
    frc.detect_period = wrap(det, "detect")
    gc.collect()
    try:
        t0 = time.perf_counter()
        sweep(m, grid, OPT, progress=False)
        acc["total"] = time.perf_counter() - t0
    finally:
        exact._kernel_data, exact.K.propagate, frc.detect_period = kd_fn, prop, det
    return acc


def plain_sweep(factory: str, variant: str, grid) -> float:
    m = build(factory, variant)
    gc.collect()
    t0 = time.perf_counter()
    sweep(m, grid, OPT, progress=False)
    return time.perf_counter() - t0


def at_one(factory: str, variant: str) -> dict:
    m = build(factory, variant)
    rt = m.runtime(1.0)
    z0 = np.zeros(rt.n_states)
    pm = PeriodMap(rt)
    out = dict(
        run64_extrema=best_of(lambda: pm.run(z0, 64, record=4), 7),
        run64_no_extrema=best_of(lambda: pm.run(z0, 64, record=4, extrema=False), 7),
    )
    if rt.watched is not None and not rt.watched.all() and not rt.selector.keyed:
        pa = PeriodMap(watching_all(rt))
        out["run64_watch_all"] = best_of(lambda: pa.run(z0, 64, record=4), 7)
    return out


def continuation_times(cases, rounds: int) -> dict:
    """The continuation FRC over [0.4, 2.6] with the exact solves at the 221 grid frequencies, of a
    new model object per call (Ω-independent set-up done), alternated rounds; per model the median
    seconds, the period-map evaluations and the engine's events and steps per evaluation."""
    from pwlreduce.branches import continuation

    grid = parse_grid(GRID)
    out: dict = {}
    for f, v in cases:
        try:
            continuation(build(f, v), (0.4, 0.45), progress=False)  # warm-up
        except Exception as exc:  # a variant the continuation refuses: its reason
            out[f"{f}/{v}"] = dict(error=f"{type(exc).__name__}: {str(exc)[:120]}")
            continue
        got = {}

        def run(f=f, v=v):
            got["res"] = continuation(build(f, v), (0.4, 2.6), grid=grid, progress=False)

        wk = engine_work(run, 1)
        n_flows = int(got["res"].attrs.get("n_flows", 0)) or None
        out[f"{f}/{v}"] = dict(
            seconds=[],
            n_flows=n_flows,
            events_per_flow=wk["events_per_period"] / n_flows if n_flows else None,
            steps_per_flow=wk["steps_per_period"] / n_flows if n_flows else None,
        )
    ok = [(f, v) for f, v in cases if "error" not in out[f"{f}/{v}"]]
    for r in range(rounds):
        for f, v in ok if r % 2 == 0 else ok[::-1]:
            gc.collect()
            t0 = time.perf_counter()
            continuation(build(f, v), (0.4, 2.6), grid=grid, progress=False)
            out[f"{f}/{v}"]["seconds"].append(time.perf_counter() - t0)
    for f, v in ok:
        d = out[f"{f}/{v}"]
        d["median"] = float(np.median(d["seconds"]))
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--rounds", type=int, default=7)
    ap.add_argument("--continuation-rounds", type=int, default=5, help="0: no continuation timings")
    ap.add_argument("--out", default=str(HERE / "results" / "rom-cost"))
    args = ap.parse_args()
    grid = parse_grid(GRID)
    cases = [(f, v) for f in SYSTEMS for v in VARIANTS]
    for f, v in cases:  # warm-up: the compiled kernel, each model's code paths
        sweep(build(f, v), grid[:3], SweepOptions(periods=2, record=1), progress=False)
    static, work = {}, {}
    for f, v in cases:
        m = build(f, v)
        rt = m.runtime(1.0)
        static[f"{f}/{v}"] = dict(
            n_states=rt.n_states,
            n_regions=rt.n_regions,
            n_surfaces=rt.n_surfaces,
            watched_per_region=float(rt.n_surfaces if rt.watched is None else rt.watched.sum(1).mean()),
            n_outputs=len(rt.output_names),
            continuous=bool(rt.continuous),
        )
        work[f"{f}/{v}"] = engine_work(lambda: sweep(build(f, v), grid, OPT, progress=False), 64 * grid.size)
    samples: dict[str, list] = {f"{f}/{v}": [] for f, v in cases}
    for r in range(args.rounds):
        for f, v in cases if r % 2 == 0 else cases[::-1]:
            s = timed_sweep(f, v, grid)
            s["plain"] = plain_sweep(f, v, grid)
            s.update(at_one(f, v))
            samples[f"{f}/{v}"].append(s)
        print(f"round {r + 1}/{args.rounds} done", flush=True)
    F, P = grid.size, 64 * grid.size
    res = {}
    for k, ss in samples.items():
        med = {q: float(np.median([s[q] for s in ss])) for q in ss[0]}
        med["other"] = float(
            np.median([s["total"] - s["runtime"] - s["kernel_data"] - s["kernel"] - s["detect"] for s in ss])
        )
        res[k] = dict(static=static[k], work=work[k], median=med, samples=ss)
    lines = [
        "| model | variant | n, regions, surfaces (watched / region) | runtime form / Ω | region + watch data / Ω "
        "| kernel / period | events / period | steps / period | detect + other Python / Ω | sweep (timers) "
        "| sweep (plain) | / full (plain) | 64 periods at Ω = 1: extrema; without; watch all |",
        "|" + "---|" * 13,
    ]
    for k, d in res.items():
        f, v = k.split("/")
        st, wk, md = d["static"], d["work"], d["median"]
        full = res[f"{f}/full"]["median"]["plain"]
        wall = f"; {1e3 * md['run64_watch_all']:.2f} ms" if "run64_watch_all" in md else "; —"
        lines.append(
            f"| {f} | {v} | {st['n_states']}, {st['n_regions']}, {st['n_surfaces']} ({st['watched_per_region']:.0f}) "
            f"| {1e6 * md['runtime'] / F:.0f} µs | {1e6 * md['kernel_data'] / F:.0f} µs | {1e6 * md['kernel'] / P:.2f} µs "
            f"| {wk['events_per_period']:.2f} | {wk['steps_per_period']:.1f} | {1e6 * (md['detect'] + md['other']) / F:.0f} µs "
            f"| {1e3 * md['total']:.0f} ms | {1e3 * md['plain']:.0f} ms | {md['plain'] / full:.2f} "
            f"| {1e3 * md['run64_extrema']:.2f} ms; {1e3 * md['run64_no_extrema']:.2f} ms{wall} |"
        )
    if args.continuation_rounds:
        cont = continuation_times(cases, args.continuation_rounds)
        lines += [
            "",
            "| model | variant | continuation (median) | / full | period-map evaluations | events / evaluation "
            "| steps / evaluation |",
            "|" + "---|" * 7,
        ]
        for k, d in cont.items():
            f, v = k.split("/")
            if "error" in d:
                lines.append(f"| {f} | {v} | refused: {d['error']} | — | — | — | — |")
                continue
            full_c = cont[f"{f}/full"].get("median")
            ef, sf = d["events_per_flow"], d["steps_per_flow"]
            lines.append(
                f"| {f} | {v} | {1e3 * d['median']:.0f} ms | {d['median'] / full_c:.2f} | {d['n_flows']} "
                f"| {'—' if ef is None else f'{ef:.2f}'} | {'—' if sf is None else f'{sf:.1f}'} |"
            )
        res["continuation"] = cont
    md_text = "\n".join(lines)
    print(md_text)
    note = (
        f"\n\nCommand: `OPENBLAS_NUM_THREADS=1 PYTHONPATH=src .venv/bin/python bench/bench_rom_cost.py --rounds "
        f"{args.rounds} --continuation-rounds {args.continuation_rounds}`; medians over {args.rounds} alternated rounds; sweep Ω = {GRID} (221), 60 + 4 periods; "
        f"per period = over the 221 × 64 periods; {platform.processor() or platform.machine()}, Python "
        f"{platform.python_version()}, shared machine.\n"
    )
    out = Path(args.out)
    out.parent.mkdir(exist_ok=True)
    out.with_name(out.name + ".table.md").write_text(md_text + note)
    out.with_name(out.name + ".json").write_text(json.dumps(res, indent=2))
    print(f"wrote {out}.table.md and {out}.json")


if __name__ == "__main__":
    main()
