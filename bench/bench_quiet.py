"""Quiet crossings skipped against every crossing stopped at (``Exact(skip_quiet=...)``), per model.

    OPENBLAS_NUM_THREADS=1 PYTHONPATH=src .venv/bin/python bench/bench_quiet.py [--models NAME:VARIANT,...]
        [--blocks 15] [--grid 0.4:2.6:0.02]

For each model (``NAME:VARIANT``, ε = 0.01; NAME a catalogue model, an example file or a held-out
system of ``bench/holdout/``): its quiet surfaces (``engine._quiet.quiet_watched``: found by the
engine, or the builder's ``PWAModel.lift_only``); the sweep's job at one frequency
(``PeriodMap.run`` over 64 periods from rest with the extrema of the last 4, ``log_events=0``)
with and without the skip: the engine's events per period and the best of ``--blocks`` alternated
blocks of 3 runs (µs per forcing period); and the sweep (60 + 4 periods, sweep-up over
``--grid``) both ways: the largest difference of the extrema and end states relative to the
frequency's largest extremum, whether the detected periods agree, the two sweeps' times, and the
sweep without the skip once more (the run-to-run difference: 0, every sweep on a new model) and
with the event tolerance at 16 ulp instead of 4 (the scale of the engine's own round-off).

Writes ``bench/results/quiet.md`` and ``bench/results/quiet.json``.
"""

from __future__ import annotations

import argparse
import json
import platform
import time
import warnings
from pathlib import Path

import numpy as np
from _systems import OMEGA, system

from pwlreduce.engine._quiet import quiet_watched
from pwlreduce.engine.exact import _kernel_data
from pwlreduce.engine.strategies import Exact
from pwlreduce.frc import SweepOptions, parse_grid, sweep
from pwlreduce.periodic import PeriodMap
from pwlreduce.reduction import build_model

HERE = Path(__file__).resolve().parent
#: the ROMs with quiet surfaces among the shipped and held-out models (and controls without any)
DEFAULT = (
    "bilinear-stiffness:min,bilinear-stiffness:max,bilinear-stiffness:auto,bilinear-stiffness:full,"
    "bilinear-damping:min,bilinear-damping:auto,quarter_car_bump:auto,clearance:auto,half-car:auto,"
    "absorber_stop:auto,deadzone_mount:auto,payload_car:auto,seat_car:auto,stiff_damp:auto"
)
ON, OFF = Exact(), Exact(skip_quiet=False)
#: every crossing stopped at, the event tolerance 16 ulp instead of 4: the engine's own round-off
COARSER = Exact(skip_quiet=False, event_rtol=2.0**-48)


def _model(name: str, variant: str):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return build_model(system(name), variant)


def one_frequency(rt, blocks: int) -> dict:
    z0 = np.zeros(rt.n_states)
    maps = {"off": PeriodMap(rt, OFF), "on": PeriodMap(rt, ON)}
    runs = {k: pm.run(z0, 64, record=4, log_events=0) for k, pm in maps.items()}  # (warm-up, counts)
    best = {k: np.inf for k in maps}
    order = ["off", "on"]
    for b in range(blocks):
        for k in order if b % 2 == 0 else order[::-1]:
            t = time.perf_counter()
            for _ in range(3):
                maps[k].run(z0, 64, record=4, log_events=0)
            best[k] = min(best[k], (time.perf_counter() - t) / 3)
    return {
        "events_off": runs["off"].run.n_events / 64,
        "events_on": runs["on"].run.n_events / 64,
        "us_off": best["off"] / 64 * 1e6,
        "us_on": best["on"] / 64 * 1e6,
    }


def sweeps(model, grid) -> dict:
    """The sweeps without and with the skip, and again without it, each on a new model (a keyed
    model's second sweep differs from its first to round-off: its regions are prepared in another
    order)."""
    opt = SweepOptions(periods=60, record=4)
    out, res = {}, {}
    for k, method in (("off", OFF), ("on", ON), ("again", OFF), ("tolerance", COARSER)):
        t = time.perf_counter()
        res[k] = sweep(model(), grid, opt, method=method, progress=False)
        out[f"sweep_{k}_s"] = time.perf_counter() - t
    a, b = res["off"], res["on"]
    out["rel_tolerance"] = float(
        np.max(np.abs(res["tolerance"].maxima - a.maxima) / np.max(np.abs(a.maxima), axis=1, keepdims=True))
    )
    out["rel_again"] = float(
        np.max(np.abs(res["again"].z_end - a.z_end) / np.max(np.abs(a.z_end), axis=1, keepdims=True))
    )
    scale = np.maximum(np.max(np.abs(a.maxima), axis=1), np.max(np.abs(a.minima), axis=1))[:, None]
    out["rel_extrema"] = float(
        max(np.max(np.abs(b.maxima - a.maxima) / scale), np.max(np.abs(b.minima - a.minima) / scale))
    )
    zs = np.max(np.abs(a.z_end), axis=1, keepdims=True)
    out["rel_z_end"] = float(np.max(np.abs(b.z_end - a.z_end) / zs))
    out["periods_equal"] = int(np.sum(a.period == b.period))
    out["n_omega"] = int(grid.size)
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--models", default=DEFAULT)
    ap.add_argument("--blocks", type=int, default=15)
    ap.add_argument("--grid", default="0.4:2.6:0.02")
    ap.add_argument("--out", default=str(HERE / "results" / "quiet"))
    args = ap.parse_args()
    grid = parse_grid(args.grid)
    rows = []
    for spec in args.models.split(","):
        name, variant = spec.split(":")
        model = _model(name, variant)
        rt = model.runtime(OMEGA.get(name, 1.1))
        PeriodMap(rt).run(np.zeros(rt.n_states), 2)  # (the regions met from rest prepared)
        act_q = quiet_watched(rt, _kernel_data(rt, ON, True)[0])
        if act_q is None:
            quiet = []
        else:
            quiet = [rt.surface_names[j] for j in range(rt.n_surfaces) if not act_q[:, j].any()]
        row = {"model": name, "variant": variant, "surfaces": rt.n_surfaces, "quiet": quiet}
        row.update(one_frequency(rt, args.blocks))
        row.update(sweeps(lambda: _model(name, variant), grid))
        rows.append(row)
        print(
            f"{name}:{variant}: {len(quiet)} quiet of {rt.n_surfaces}; events/period {row['events_off']:.2f} → "
            f"{row['events_on']:.2f}; µs/period {row['us_off']:.2f} → {row['us_on']:.2f} "
            f"({row['us_on'] / row['us_off']:.2f}); sweep {row['sweep_off_s']:.2f} → {row['sweep_on_s']:.2f} s; "
            f"rel. diff extrema {row['rel_extrema']:.1e}, z_end {row['rel_z_end']:.1e}; "
            f"periods equal {row['periods_equal']}/{row['n_omega']}",
            flush=True,
        )
    cmd = "OPENBLAS_NUM_THREADS=1 PYTHONPATH=src .venv/bin/python bench/bench_quiet.py" + (
        f" --models {args.models}" if args.models != DEFAULT else ""
    )
    lines = [
        "# Quiet crossings skipped (`Exact(skip_quiet=True)`, the default) against every crossing stopped at",
        "",
        f"Command: `{cmd}` (blocks {args.blocks}, sweep grid {args.grid}, 60 + 4 periods); ε = 0.01; "
        f"{platform.machine()}, Python {platform.python_version()}, shared machine.",
        "",
        "One frequency: `PeriodMap.run`, 64 periods from rest, extrema of the last 4 (the sweep's job), "
        "best of alternated blocks.  Sweep: the largest difference relative to the frequency's largest "
        "extremum (extrema) or end state (z_end), skip against no skip.",
        "",
        "| model | quiet surfaces | events / period, every crossing → quiet skipped | µs / period | ratio "
        "| sweep (s) | rel. diff, extrema | rel. diff, z_end | periods equal | again, z_end "
        "| event tolerance 16 ulp, extrema |",
        "|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        lines.append(
            f"| {r['model']} {r['variant']} | {len(r['quiet'])} of {r['surfaces']} | {r['events_off']:.2f} → "
            f"{r['events_on']:.2f} | {r['us_off']:.2f} → {r['us_on']:.2f} | {r['us_on'] / r['us_off']:.2f} | "
            f"{r['sweep_off_s']:.2f} → {r['sweep_on_s']:.2f} | {r['rel_extrema']:.1e} | {r['rel_z_end']:.1e} | "
            f"{r['periods_equal']}/{r['n_omega']} | {r['rel_again']:.0e} | {r['rel_tolerance']:.1e} |"
        )
    Path(args.out + ".md").write_text("\n".join(lines) + "\n")
    Path(args.out + ".json").write_text(json.dumps(rows, indent=1) + "\n")


if __name__ == "__main__":
    main()
