"""Damper design on the ROM (issue 23, item 2): the ROM's optimum against the full model's optimum
on a dense grid, the model evaluations against scipy's differential evolution on the full model,
and the end-to-end command-line time.

Quarter car (``bilinear-damping``, ε = 0.1, the paper's Eq. 6 with m = k = R = 1): minimise
``peak:y1`` — the peak over Ω ∈ [0.3, 3] (step 0.02) of the wheel's excursion max y1 (ε y1 = z,
Eq. 4) — over c⁻, c⁺ ∈ [0.05, 2].  Light damping lets the body resonance (Ω ≈ 0.9) grow, heavy
damping locks body and wheel on the tyre spring (the response at the upper band edge grows):
the optimum is interior, where the two peaks are equal (a minimax: the epigraph form of
pwlreduce.sensitivity.design).

1. ``optimize`` on the ROM (variant auto), verified on the full model.
2. The full model's optimum on a dense grid: 17 × 17 over the box, then 17 × 17 over ±1 coarse
   cell around the coarse minimum (spacing 1/8 of the coarse one), each point the same refined
   band maximum.
3. ``scipy.optimize.differential_evolution`` on the full model (popsize 10, seeds 1, 2, 3, no
   polish), stopped when its best value reaches the full-model objective at the ROM's optimum (the
   same final accuracy) or after 60 generations; its model evaluations at that point, per seed and
   their median (the count varies with the seed).
4. ``pwlreduce optimize ... --json`` in a fresh process: wall time.
5. (``--constrained``) amplitude:x1 subject to peak:y1 <= 1.12 on the ROM, verified on the full
   model (no grid or DE comparison).
6. (``--half-car``) the half car, front and rear ζ⁻, ζ⁺ (4 parameters): the sum of the front and
   the rear wheel's peaks, ``peak:y1+peak:y3`` over Ω ∈ [0.3, 3] (step 0.05; each wheel's own
   peak has an interior optimum in its axle's ζ⁻, ζ⁺ as the quarter car's, so the sum has one in
   all four, where the front wheel's peak alone leaves the rear dampers free and one ends at a
   bound); the ROM's optimum verified on the full model and compared with the full model's optimum
   on a grid of 5⁴ points over the box, then 5⁴ over ±1 cell around its minimum, twice (spacing
   1/16 of the box's), and with DE (popsize 8, seeds 1, 2, 3, at most 40 generations).

Model evaluations are orbit solves (one per grid or refinement frequency) plus orbit
sensitivities (one per gradient frequency), as ``DesignResult.evaluations`` counts them.

    .venv/bin/python bench/bench_design.py [--constrained] [--half-car] [--out bench/results/design.md]
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import subprocess
import sys
import time
import warnings
from pathlib import Path

import numpy as np
import scipy.optimize

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent / "src"))

from pwlreduce.models.catalog import system_builder  # noqa: E402
from pwlreduce.sensitivity import BandObjective, optimize, parse_objective  # noqa: E402

QUARTER = {
    "model": "bilinear-damping",
    "bounds": {"c_minus": (0.05, 2.0), "c_plus": (0.05, 2.0)},
    "objective": "peak:y1",
    "omega": "0.3:3:0.02",
}
HALF = {
    "model": "half-car",
    "bounds": {
        "zeta_f_minus": (0.05, 1.0),
        "zeta_f_plus": (0.05, 1.0),
        "zeta_r_minus": (0.05, 1.0),
        "zeta_r_plus": (0.05, 1.0),
    },
    "objective": "peak:y1+peak:y3",
    "omega": "0.3:3:0.05",
}


def _full_band(case) -> BandObjective:
    from pwlreduce._util import frequency_grid

    eps, build = system_builder(case["model"])
    return BandObjective(build, eps, {}, tuple(case["bounds"]), frequency_grid(case["omega"]), "full",
                         source=(case["model"], None))  # fmt: skip


def _grid_search(case, n: int, levels: int) -> dict:
    """The full model's objective on an n^P grid, then on n^P over ±1 cell around the minimum."""
    band = _full_band(case)
    q = parse_objective(case["objective"])
    lo = np.array([b[0] for b in case["bounds"].values()])
    hi = np.array([b[1] for b in case["bounds"].values()])
    best_p, best = None, np.inf
    t0 = time.perf_counter()
    skipped = 0
    for _ in range(levels):
        axes = [np.linspace(a, b, n) for a, b in zip(lo, hi)]
        for idx in np.ndindex(*(n,) * lo.size):
            p = np.array([ax[i] for ax, i in zip(axes, idx)])
            try:
                v = q.value(band, p)
            except Exception:  # noqa: BLE001 - a point without an orbit (or a refused linear damper) is skipped
                skipped += 1
                continue
            if v < best:
                best, best_p = v, p
        cell = (hi - lo) / (n - 1)
        lo = np.maximum(best_p - cell, [b[0] for b in case["bounds"].values()])
        hi = np.minimum(best_p + cell, [b[1] for b in case["bounds"].values()])
    return {
        "optimum": dict(zip(case["bounds"], best_p.tolist())),
        "objective": float(best),
        "evaluations": band.evaluations,
        "band_evaluations": band.band_evaluations,
        "skipped": skipped,
        "seconds": time.perf_counter() - t0,
    }


#: the seeds of differential_evolution (its count to a target varies with the seed: the median is reported)
DE_SEEDS = (1, 2, 3)


def _de(case, target: float, maxiter: int, popsize: int, seed: int = 1) -> dict:
    """differential_evolution on the full model until best <= target."""
    band = _full_band(case)
    q = parse_objective(case["objective"])
    track = {"best": np.inf, "at": None, "band_at": None}

    def f(p):
        try:
            v = q.value(band, p)
        except Exception:  # noqa: BLE001 - no orbit there: a bad value for DE, honestly infinite
            return np.inf
        if v < track["best"]:
            track["best"] = v
        if track["at"] is None and v <= target:
            track["at"] = band.evaluations
            track["band_at"] = band.band_evaluations
        return v

    t0 = time.perf_counter()
    res = scipy.optimize.differential_evolution(
        f,
        list(case["bounds"].values()),
        seed=seed,
        popsize=popsize,
        maxiter=maxiter,
        tol=0.0,
        polish=False,
        callback=lambda *a, **k: track["at"] is not None,
    )
    return {
        "reached": track["at"] is not None,
        "evaluations_to_target": track["at"],
        "band_evaluations_to_target": track["band_at"],
        "evaluations": band.evaluations,
        "band_evaluations": band.band_evaluations,
        "best": float(track["best"]),
        "x": dict(zip(case["bounds"], np.asarray(res.x).tolist())),
        "seconds": time.perf_counter() - t0,
        "seed": seed,
    }


def _de_lines(des: list[dict], target: float, design_evaluations: int, maxiter: int) -> list[str]:
    """One line per seed and the median ratio: DE's evaluations to ``target`` over the design's."""
    out = []
    ratios = []
    for de in des:
        if de["reached"]:
            ratio = de["evaluations_to_target"] / design_evaluations
            out.append(
                f"  seed {de['seed']}: reached {target:.8g} after {de['evaluations_to_target']} evaluations "
                f"({de['band_evaluations_to_target']} band evaluations), {ratio:.3g}× the design's; {de['seconds']:.3g} s"
            )
        else:  # a lower bound on what DE would need
            ratio = de["evaluations"] / design_evaluations
            out.append(
                f"  seed {de['seed']}: did NOT reach {target:.8g} in {maxiter} generations: best {de['best']:.8g} "
                f"after {de['evaluations']} evaluations ({ratio:.3g}× the design's, a lower bound); {de['seconds']:.3g} s"
            )
        ratios.append(ratio)
    med = float(np.median(ratios))
    out.append(
        f"  median over the seeds: {med:.3g}× the design's {design_evaluations} evaluations "
        f"({'≥' if med >= 10 else '<'} 10×; range {min(ratios):.3g}–{max(ratios):.3g})"
    )
    return out


def _cli(case) -> dict:
    argv = [sys.executable, "-m", "pwlreduce", "optimize", case["model"]]
    for name, (lo, hi) in case["bounds"].items():
        argv += ["--param", f"{name}={lo:g}:{hi:g}"]
    argv += ["--objective", case["objective"], "--omega", case["omega"], "--json"]
    env = dict(os.environ, PYTHONPATH=str(HERE.parent / "src"), OPENBLAS_NUM_THREADS="1")
    t0 = time.perf_counter()
    p = subprocess.run(argv, capture_output=True, text=True, env=env, timeout=600)
    seconds = time.perf_counter() - t0
    out = json.loads(p.stdout) if p.returncode == 0 else None
    return {"command": " ".join(["pwlreduce", *argv[3:]]), "seconds": seconds, "returncode": p.returncode, "out": out}


def _design(case, constraints=()) -> dict:
    r = optimize(case["model"], case["bounds"], case["objective"], case["omega"], "auto", constraints)
    return r.to_json()


def _progress(text: str) -> None:
    print(f"[{time.strftime('%H:%M:%S')}] {text}", file=sys.stderr, flush=True)


def _fmt_p(p: dict) -> str:
    return ", ".join(f"{k} = {v:.5g}" for k, v in p.items())


def _quarter(lines: list[str], data: dict) -> None:
    case = QUARTER
    rom = _design(case)
    data["quarter_rom"] = rom
    lines += [
        "## Quarter car (bilinear-damping, ε = 0.1)",
        "",
        f"objective {case['objective']} over Ω = {case['omega']}, bounds "
        + ", ".join(f"{k} ∈ [{a:g}, {b:g}]" for k, (a, b) in case["bounds"].items()),
        "",
        f"ROM (auto) optimum: {_fmt_p(rom['optimum'])}; at a bound: {rom['at_bounds'] or 'none'}; "
        f"peak frequencies {', '.join(f'{w:.6g}' for w in rom['peak_omega'])}; KKT residual {rom['kkt_residual']:.3g}",
        f"  objective ROM {rom['objective_rom']:.8g}, full model at the ROM optimum {rom['objective_full']:.8g}",
        f"  evaluations {rom['evaluations']} (ROM: {rom['counts']['orbit_solves']} orbit solves, "
        f"{rom['counts']['sensitivity_solves']} sensitivities at {rom['counts']['parameter_points']} parameter "
        f"points, the whole band at {rom['counts']['band_evaluations']}; full-model verification: {rom['counts']['full_orbit_solves']} orbit solves), {rom['seconds']:.3g} s; "
        f"{rom['messages'][-1]}",
    ]
    _progress("quarter car: dense grid")
    grid = _grid_search(case, 17, 2)
    data["quarter_grid"] = grid
    gap = (rom["objective_full"] - grid["objective"]) / grid["objective"]
    lines += [
        "",
        f"full model, dense grid (17 × 17, then 17 × 17 over ±1 cell): optimum {_fmt_p(grid['optimum'])}, "
        f"objective {grid['objective']:.8g} ({grid['evaluations']} evaluations, {grid['seconds']:.3g} s)",
        f"  full-model objective at the ROM optimum vs the grid optimum: {100 * gap:+.4f} % "
        f"({'within' if abs(gap) <= 0.01 or gap < 0 else 'NOT within'} 1 %)",
        f"  ROM objective at its optimum vs the grid optimum: "
        f"{100 * (rom['objective_rom'] - grid['objective']) / grid['objective']:+.4f} %",
    ]
    _progress("quarter car: differential evolution")
    des = [_de(case, rom["objective_full"], maxiter=60, popsize=10, seed=sd) for sd in DE_SEEDS]
    data["quarter_de"] = des
    lines += [
        "",
        f"differential_evolution on the full model (popsize 10, seeds {', '.join(map(str, DE_SEEDS))}, no polish), "
        f"stopped at the full-model objective of the ROM design ({rom['objective_full']:.8g}):",
        *_de_lines(des, rom["objective_full"], rom["evaluations"], 60),
    ]
    _progress("quarter car: command line")
    cli = _cli(case)
    data["quarter_cli"] = cli
    lines += [
        "",
        f"end to end from a fresh process: `{cli['command']}`: {cli['seconds']:.3g} s "
        f"(exit {cli['returncode']}; target ≤ 30 s)",
    ]
    if cli["out"]:
        o = cli["out"]
        lines.append(
            f"  optimum {_fmt_p(o['optimum'])}, objective_rom {o['objective_rom']:.8g}, "
            f"objective_full {o['objective_full']:.8g}, evaluations {o['evaluations']}"
        )


def _constrained(lines: list[str], data: dict) -> None:
    case = {**QUARTER, "objective": "amplitude:x1"}
    r = _design(case, ["peak:y1<=1.12"])
    data["quarter_constrained"] = r
    lines += [
        "",
        "### Constrained: amplitude:x1 subject to peak:y1 <= 1.12 (same band and bounds)",
        "",
        f"ROM optimum {_fmt_p(r['optimum'])}; at a bound: {r['at_bounds'] or 'none'}; KKT residual "
        f"{r['kkt_residual']:.3g}",
        f"  objective ROM {r['objective_rom']:.8g}, full {r['objective_full']:.8g}; constraint ROM "
        f"{r['constraints_rom']['peak:y1<=1.12']:.8g}, full {r['constraints_full']['peak:y1<=1.12']:.8g}",
        f"  evaluations {r['evaluations']}, {r['seconds']:.3g} s; {r['messages'][-1]}",
    ]


def _half(lines: list[str], data: dict) -> None:
    case = HALF
    _progress("half car: design")
    t0 = time.perf_counter()
    r = optimize(case["model"], case["bounds"], case["objective"], case["omega"], "auto").to_json()
    data["half_rom"] = r
    lines += [
        "",
        "## Half car (half-car, ε = 0.1): front and rear ζ⁻, ζ⁺",
        "",
        f"objective {case['objective']} (the front and the rear wheel's peaks) over Ω = {case['omega']}, bounds "
        + ", ".join(f"{k} ∈ [{a:g}, {b:g}]" for k, (a, b) in case["bounds"].items()),
        "",
        f"ROM (auto) optimum: {_fmt_p(r['optimum'])}; at a bound: {r['at_bounds'] or 'none'}; KKT residual "
        + ("n/a" if r["kkt_residual"] is None else f"{r['kkt_residual']:.3g}"),
        f"  objective ROM {r['objective_rom']:.8g}, full {r['objective_full']:.8g}; evaluations {r['evaluations']}, "
        f"{time.perf_counter() - t0:.3g} s; {r['messages'][-1]}",
    ]
    _progress("half car: grid")
    grid = _grid_search(case, 5, 3)
    data["half_grid"] = grid
    gap = (r["objective_full"] - grid["objective"]) / grid["objective"]
    lines += [
        f"full model, grid (5⁴ over the box, then 5⁴ over ±1 cell around the minimum, twice): optimum "
        f"{_fmt_p(grid['optimum'])}, objective {grid['objective']:.8g} ({grid['evaluations']} evaluations, "
        f"{grid['skipped']} points skipped, {grid['seconds']:.3g} s)",
        f"  full-model objective at the ROM optimum vs the grid optimum: {100 * gap:+.4f} % "
        f"({'within' if abs(gap) <= 0.01 or gap < 0 else 'NOT within'} 1 %)",
    ]
    _progress("half car: differential evolution")
    des = [_de(case, r["objective_full"], maxiter=40, popsize=8, seed=sd) for sd in DE_SEEDS]
    data["half_de"] = des
    lines += [
        f"differential_evolution on the full model (popsize 8, seeds {', '.join(map(str, DE_SEEDS))}, 40 generations "
        f"at most, no polish), stopped at the full-model objective of the ROM design ({r['objective_full']:.8g}):",
        *_de_lines(des, r["objective_full"], r["evaluations"], 40),
    ]


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default=str(HERE / "results" / "design.md"))
    ap.add_argument("--constrained", action="store_true")
    ap.add_argument("--half-car", action="store_true")
    args = ap.parse_args()
    warnings.simplefilter("ignore")
    lines = [
        "# Damper design on the ROM (bench/bench_design.py)",
        "",
        f"{platform.processor() or platform.machine()}, {os.cpu_count()} cores, Python {platform.python_version()}; "
        f"command: `{' '.join(['bench/bench_design.py', *sys.argv[1:]])}`",
        "",
    ]
    data: dict = {}
    _quarter(lines, data)
    if args.constrained:
        _constrained(lines, data)
    if args.half_car:
        _half(lines, data)
    text = "\n".join(lines) + "\n"
    print(text)
    Path(args.out).write_text(text)
    Path(args.out).with_suffix(".json").write_text(json.dumps(data, indent=1, default=float))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
