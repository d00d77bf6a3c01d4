"""Benchmark of the FRC sweeps and the continuation (issues 5 and 12).

    .venv/bin/python bench/bench_frc.py [--baseline-frequencies 6] [--versions 67a4471 ...] [--check] [--json PATH]
    .venv/bin/python bench/bench_frc.py --roms [--versions 5169c02] [--repeat 3] [--json PATH]

* **sweep speed**: the sweep-up of the full bilinear-stiffness model (ε = 0.01, Eq. 59; Ω = 0.4 …
  2.6 step 0.01, 221 frequencies; 60 + 4 periods each, extrema of all four states refined exactly)
  with the exact kernel, against the same procedure with
  ``solve_ivp(method="LSODA", rtol=1e-10, atol=1e-12)`` and the analytic Jacobian M_r.  The
  baseline is timed on a handful of the grid's frequencies in the same run (each started from the
  state the exact sweep carried to it, so it does the same work) and scaled per frequency to the
  221 frequencies.  Two baselines: restarting solve_ivp at every crossing (located by its event
  finder: the reference procedure) and one solve_ivp call per frequency with a right-hand side that
  picks the region itself (cheaper, as a user would write it); the ratio is quoted against the
  faster one.
* **continuation speed**: the continuation FRC of the same model over the same range (stability,
  special points, period-2 branch, exact solves at the 221 grid frequencies), best of 7 calls.
* **previous versions** (``--versions``, default ``e4a5e90`` — main before the watches that step
  through fast decaying modes and the leaner per-map and per-Ω paths — ``67a4471`` — the last
  landed continuation before the per-Ω family data and the compiled ∂/∂Ω — ``e7c2e15`` — main
  before the continuation work of issue 12 — and ``e398a61`` — before issue 11): the same sweep
  and continuation timed with each version's library (its ``src`` from ``git archive`` into ``/tmp/pwlreduce-frc-<commit>``, or the
  ``/tmp/pwlreduce-baseline`` worktree when it holds that commit) and with the current checkout:
  one worker process per version, the calls alternated between them (``--repeat`` times, best
  per version), with the ratios; a version with the ahead-of-time kernel (``pwlreduce warmup``)
  gets it built in its extracted tree first, as the current checkout has it.  The machine is
  shared: alternating call by call keeps the ratios fair when the load drifts.
* ``--roms``: every reduced model's sweep beside its full model's (issue 26: a reduced model
  is never slower than its full model): the paper's two one-element models (ε = 0.01; the
  critical, discontinuous, min, max and auto ROMs; Ω = 0.4:2.6:0.01) and the hinge models
  ``half_car`` and ``clearance`` (their critical, discontinuous, min, max and auto ROMs; Ω =
  0.4:2.6:0.05), 60 + 4 periods, with the engine's work per forcing period (events: crossings
  and grazings; steps: the kernel's look-ahead tests), timed in one worker process per version
  (the current checkout and ``--versions``), the calls alternated, best of ``--repeat``; each
  sweep of a new model object whose Ω-independent set-up is done (what it costs per frequency);
  "kernel": the time inside the compiled kernel in the (untimed) counting pass.
* ``--check``: the agreement numbers of the issue — every paper model and variant swept with the
  exact kernel and with the scipy reference (DOP853, rtol 1e-10, atol 1e-12, same procedure) on the
  grid 0.4:2.6:0.1 (60 + 4 periods), and continuation vs sweeps converged to round-off (400 periods)
  on the stable period-1 grid points of the full bilinear-stiffness model.

numba compilation (or loading its on-disk cache) is kept out of every timing by a warm-up call.
"""

from __future__ import annotations

import argparse
import gc
import json
import os
import platform
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
from _timing import version_src

from pwlreduce.frc import ScipySweep, SweepOptions, parse_grid, sweep
from pwlreduce.models import bilinear_damping, bilinear_stiffness

try:
    from pwlreduce.branches import continuation
    from pwlreduce.reduction import build_model
except ImportError:  # a version before the folders by layer (--versions): the same functions at their old paths
    from pwlreduce.continuation import continuation  # type: ignore[no-redef]
    from pwlreduce.reduce import build_model  # type: ignore[no-redef]

VARIANTS = ("full", "critical", "discontinuous", "min", "max")
HERE = Path(__file__).resolve().parent
REPO = HERE.parent


def timed(fn):
    t = time.perf_counter()
    out = fn()
    return time.perf_counter() - t, out


def bench_sweep(n_base: int) -> dict:
    model = build_model(bilinear_stiffness(), "full")
    grid = parse_grid("0.4:2.6:0.01")
    opt = SweepOptions(periods=60, record=4)
    sweep(model, grid[:2], SweepOptions(periods=2, record=1), progress=False)  # warm-up (numba cache)
    t_exact, res = min((timed(lambda: sweep(model, grid, opt, progress=False)) for _ in range(3)), key=lambda x: x[0])
    idx = np.unique(np.linspace(0, grid.size - 1, n_base).round().astype(int))
    base = {}
    for name, eng in (
        ("lsoda_restart_at_events", ScipySweep(method="LSODA", rtol=1e-10, atol=1e-12, jacobian=True)),
        ("lsoda_one_call", ScipySweep(method="LSODA", rtol=1e-10, atol=1e-12, jacobian=True, restart_at_events=False)),
    ):
        times, diffs = [], []
        for i in idx:
            z0 = np.zeros(4) if i == 0 else res.z_end[i - 1]
            t, b = timed(lambda: sweep(model, [grid[i]], opt, z0=z0, method=eng, progress=False))
            times.append(t)
            diffs.append(float(np.max(np.abs(b.maxima[0] - res.maxima[i]) / np.abs(res.maxima[i]))))
        per = float(np.mean(times))
        base[name] = {
            "frequencies": grid[idx].tolist(),
            "seconds_each": times,
            "mean_seconds_per_frequency": per,
            "estimated_seconds_221": per * grid.size,
            "max_rel_diff_maxima_vs_exact": max(diffs),
        }
    fastest = min(v["estimated_seconds_221"] for v in base.values())
    return {
        "exact_seconds": t_exact,
        "exact_seconds_per_frequency": t_exact / grid.size,
        "periods": [int(p) for p in np.unique(res.period)],
        "baselines": base,
        "speedup_vs_fastest_baseline": fastest / t_exact,
    }


def bench_continuation() -> dict:
    model = build_model(bilinear_stiffness(), "full")
    grid = parse_grid("0.4:2.6:0.01")
    continuation(model, (0.4, 0.45), progress=False)  # warm-up
    t, res = min(
        # best of 7: a quarter of a second each, on a machine whose load comes and goes
        (timed(lambda: continuation(model, (0.4, 2.6), grid=grid, progress=False)) for _ in range(7)),
        key=lambda x: x[0],
    )
    return {
        "seconds": t,
        "rows": len(res),
        "period_map_evaluations": int(res.attrs["n_flows"]),
        "branches": [
            {"id": b.id, "period": b.n_periods, "points": b.n_points, "end": b.end_reason} for b in res.branches
        ],
        "special_points": [{"kind": s.kind, "omega": s.omega, "branch": s.branch} for s in res.special_points],
    }


def check_sweeps() -> dict:
    grid = parse_grid("0.4:2.6:0.1")
    opt = SweepOptions(periods=60, record=4)
    out = {}
    for factory in (bilinear_damping, bilinear_stiffness):
        system = factory()
        for v in VARIANTS:
            model = build_model(system, v)
            z0 = np.full(model.n_states, 0.3) if v == "critical" and factory is bilinear_damping else None
            t_a, a = timed(lambda: sweep(model, grid, opt, z0=z0, progress=False))
            t_b, b = timed(lambda: sweep(model, grid, opt, z0=z0, method=ScipySweep(), progress=False))

            # relative to |max|, floored at 1e-12 (the unforced critical damping ROM decays to ~1e-20)
            def rel_of(ref):
                return np.max(np.abs(a.maxima - ref.maxima) / np.maximum(np.abs(ref.maxima), 1e-12), axis=1)

            rel = rel_of(b)
            entry = {
                "max_rel_diff_maxima": float(rel.max()),
                "worst_omega": float(grid[int(np.argmax(rel))]),
                "median_rel_diff": float(np.median(rel)),
                "periods_agree": bool(np.all(a.period == b.period)),
                "seconds_exact": t_a,
                "seconds_scipy": t_b,
            }
            line = (
                f"  {system.name:19s} {v:13s} max rel diff {rel.max():.2e} (at Ω = {grid[int(np.argmax(rel))]:.2f}), "
                f"exact {t_a:.2f} s, scipy {t_b:.1f} s"
            )
            if np.max(np.abs(b.maxima[:, : model.n_states])) < 1e-9:
                # the unforced critical damping ROM (Eq. 11): its steady state is zero; scipy's solution
                # cannot decay below its atol, the exact one decays to ~1e-60 — no relative comparison
                entry["zero_response"] = True
                entry["max_abs_diff_states"] = float(np.max(np.abs(a.maxima - b.maxima)[:, : model.n_states]))
                line += f"; zero response (unforced ROM): max abs diff of the states {entry['max_abs_diff_states']:.1e}"
            elif rel.max() > 1e-7:  # is it the reference? re-run it at rtol 1e-13
                c = sweep(model, grid, opt, z0=z0, method=ScipySweep(rtol=1e-13, atol=1e-15), progress=False)
                entry["max_rel_diff_vs_scipy_rtol_1e-13"] = float(rel_of(c).max())
                line += f"; vs scipy at rtol 1e-13: {rel_of(c).max():.2e}"
            out[f"{system.name}/{v}"] = entry
            print(line, flush=True)
    return out


def check_continuation() -> dict:
    model = build_model(bilinear_stiffness(), "full")
    grid = parse_grid("0.4:2.6:0.01")
    res = continuation(model, (0.4, 2.6), grid=grid, progress=False)
    out = {}
    for periods in (60, 400):
        sw = sweep(model, grid, SweepOptions(periods=periods, record=4), progress=False)
        rel = []
        for j, w in enumerate(sw.omega):
            rows = [
                i
                for i in res.rows(on_grid=True)
                if abs(res.omega[i] - w) < 1e-12 and res.stable[i] and res.period[i] == 1 and sw.period[j] == 1
            ]
            if rows:
                rel.append(min(np.max(np.abs(res.maxima[i] - sw.maxima[j]) / np.abs(sw.maxima[j])) for i in rows))
        rel = np.array(rel)
        out[f"sweep_{periods}_periods"] = {
            "stable_period1_grid_points": int(rel.size),
            "max_rel_diff": float(rel.max()),
            "within_1e-8": int(np.sum(rel < 1e-8)),
        }
    return out


def serve() -> None:
    """Worker mode (``--serve``): with whatever pwlreduce is on the path, answer each line of
    stdin — ``sweep`` or ``continuation`` — with one timed call as a JSON line (the API both calls
    use is the same in every version compared)."""
    model = build_model(bilinear_stiffness(), "full")
    grid = parse_grid("0.4:2.6:0.01")
    opt = SweepOptions(periods=60, record=4)
    sweep(model, grid[:2], SweepOptions(periods=2, record=1), progress=False)  # warm-up (numba cache)
    continuation(model, (0.4, 0.45), progress=False)
    print(json.dumps({"ready": True}), flush=True)
    for line in sys.stdin:
        job = line.strip()
        if job == "sweep":
            t, _ = timed(lambda: sweep(model, grid, opt, progress=False))
            print(json.dumps({"seconds": t}), flush=True)
        elif job == "continuation":
            t, res = timed(lambda: continuation(model, (0.4, 2.6), grid=grid, progress=False))
            on = [i for i in range(len(res)) if res.on_grid[i]]
            print(
                json.dumps(
                    {
                        "seconds": t,
                        "period_map_evaluations": int(res.attrs["n_flows"]),
                        "rows": len(res),
                        "special_points": [[p.kind, p.omega] for p in res.special_points],
                        "grid": {f"{res.branch[i]}:{res.omega[i]:.9f}": res.maxima[i].tolist() for i in on},
                    }
                ),
                flush=True,
            )
        else:
            break


def _start_workers(commits: list[str], mode: str) -> dict:
    """One worker process (this script with ``mode``: ``--serve`` or ``--serve-roms``) per
    version, the current checkout first: {label: (process, its first JSON line)} for those that
    said they are ready (the others are reported and left out)."""
    srcs = {"current": REPO / "src"}
    for c in commits:
        src = version_src(c)
        if src is not None:
            srcs[c] = src
    out = {}
    for label, src in srcs.items():
        proc = subprocess.Popen(
            [sys.executable, str(Path(__file__).resolve()), mode],
            cwd=str(HERE),
            env=dict(os.environ, PYTHONPATH=str(src)),
            stdin=subprocess.PIPE,
            stdout=subprocess.PIPE,
            text=True,
        )
        assert proc.stdout is not None
        hello = json.loads(proc.stdout.readline() or "{}")
        if hello.get("ready"):
            out[label] = (proc, hello)
        else:
            print(f"  the worker with {src} failed to start", flush=True)
    return out


def compare_versions(commits: list[str], repeat: int) -> dict:
    """The current checkout against the given versions: one worker process per version (see
    :func:`serve`), the calls alternated between them ``repeat`` times, the best per version."""
    workers = {}
    for name, (proc, _) in _start_workers(commits, "--serve").items():
        workers[name] = proc
    best: dict = {name: {} for name in workers}
    try:
        for _ in range(repeat):
            for job in ("sweep", "continuation"):
                for name, proc in workers.items():
                    assert proc.stdin is not None and proc.stdout is not None
                    proc.stdin.write(job + "\n")
                    proc.stdin.flush()
                    got = json.loads(proc.stdout.readline())
                    b = best[name]
                    b[f"{job}_seconds"] = min(b.get(f"{job}_seconds", np.inf), got["seconds"])
                    if job == "continuation":
                        for key in ("period_map_evaluations", "rows", "special_points", "grid"):
                            b[key] = got[key]
    finally:
        for proc in workers.values():
            proc.communicate("quit\n", timeout=60)
    cur = best.get("current")
    for name, b in best.items():
        if name != "current" and cur:
            b["current_over_this_sweep"] = cur["sweep_seconds"] / b["sweep_seconds"]
            b["current_over_this_continuation"] = cur["continuation_seconds"] / b["continuation_seconds"]
            # the results: special points (same kinds in the same order) and the grid rows' maxima
            sp_a, sp_b = cur["special_points"], b["special_points"]
            same_kinds = [x[0] for x in sp_a] == [x[0] for x in sp_b]
            b["special_points_same_kinds"] = same_kinds
            b["special_points_max_abs_diff_omega"] = (
                max((abs(x[1] - y[1]) for x, y in zip(sp_a, sp_b)), default=0.0) if same_kinds else None
            )
            common = sorted(set(cur["grid"]) & set(b["grid"]))
            b["grid_rows_common"], b["grid_rows"] = len(common), [len(cur["grid"]), len(b["grid"])]
            b["grid_max_rel_diff_maxima"] = max(
                (
                    float(np.max(np.abs(np.subtract(cur["grid"][g], b["grid"][g])) / np.abs(b["grid"][g])))
                    for g in common
                ),
                default=None,
            )
    for b in best.values():
        b.pop("grid", None)
    return best


#: the models of --roms: (system, its factory's module and name, its ε or None for the default,
#: the frequency grid, the variants besides "full")
ROM_SYSTEMS = (
    (
        "bilinear_stiffness",
        "pwlreduce.models",
        0.01,
        "0.4:2.6:0.01",
        ("critical", "discontinuous", "min", "max", "auto"),
    ),
    ("bilinear_damping", "pwlreduce.models", 0.01, "0.4:2.6:0.01", ("critical", "discontinuous", "min", "max", "auto")),
    (
        "half_car",
        "pwlreduce.models.vehicles",
        None,
        "0.4:2.6:0.05",
        ("critical", "discontinuous", "min", "max", "auto"),
    ),
    (
        "clearance",
        "pwlreduce.models.vehicles",
        None,
        "0.4:2.6:0.05",
        ("critical", "discontinuous", "min", "max", "auto"),
    ),
)
ROM_OPTIONS = dict(periods=60, record=4)


def _rom_models() -> dict:
    """name → (model, grid) for every model of ROM_SYSTEMS."""
    import importlib
    import warnings

    out = {}
    for name, module, eps, grid, variants in ROM_SYSTEMS:
        factory = getattr(importlib.import_module(module), name)
        system = factory() if eps is None else factory(eps)
        for v in ("full",) + variants:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                out[f"{name}/{v}"] = (build_model(system, v), parse_grid(grid))
    return out


def _engine_work(model, grid) -> dict:
    """The sweep's procedure (frc.sweep: the state carried from one frequency to the next), run
    again for the engine's counters: events (crossings and grazings, the kernel's event count)
    and steps (its look-ahead tests) per forcing period over the sweep, summed over every engine
    run (the one-call runs and each :class:`Propagation` run, the Filippov layer's phases too),
    and the seconds spent in the kernel (``_engine_probe.engine_work``)."""
    from _engine_probe import engine_work

    from pwlreduce._util import single_blas
    from pwlreduce.periodic import PeriodMap

    opt = SweepOptions(**ROM_OPTIONS)
    total = opt.periods + opt.record

    def run() -> None:
        z = np.zeros(model.n_states)
        with single_blas():
            for om in grid:
                pm = PeriodMap(model.runtime(float(om)), None, opt.max_events_per_period)
                z = pm.run(z, total, record=opt.record, log_events=0).z_end

    return engine_work(run, total * len(grid), time_kernel=True)


def serve_roms() -> None:
    """Worker mode of ``--roms`` (``--serve-roms``): answer ``sweep <name>`` with one timed sweep
    of that model and ``work <name>`` with its engine counters, each as a JSON line.

    Each timed sweep is of a new model object of the same system whose Ω-independent set-up is
    done (one runtime form at an Ω off the grid, untimed), so that it times the work per
    frequency and no runtime form kept from an earlier sweep (a model keeps its last 64).
    """
    from pwlreduce._util import single_blas

    models = _rom_models()
    opt = SweepOptions(**ROM_OPTIONS)
    for model, grid in models.values():  # warm-up: numba, and each system's Ω-independent set-up
        sweep(model, grid[:2], SweepOptions(periods=2, record=1), progress=False)
    # what the worker holds from here on is left out of the garbage collector's passes (they would
    # grow with it, and with the models' kept runtime forms), and each timed sweep starts collected
    gc.collect()
    gc.freeze()
    print(json.dumps({"ready": True, "models": list(models)}), flush=True)
    for line in sys.stdin:
        job, _, name = line.strip().partition(" ")
        if job == "sweep":
            model, grid = models[name]
            fresh = build_model(model.system, name.split("/")[1])
            with single_blas():
                fresh.runtime(0.37)
            gc.collect()
            t, _ = timed(lambda: sweep(fresh, grid, opt, progress=False))
            print(json.dumps({"seconds": t}), flush=True)
        elif job == "work":
            print(json.dumps(_engine_work(*models[name])), flush=True)
        else:
            break


def compare_roms(commits: list[str], repeat: int) -> dict:
    """Every ROM's sweep beside its full model's, for the current checkout and each of
    ``commits``: one worker process per version (:func:`serve_roms`), every sweep alternated
    between the versions ``repeat`` times (best per version and model), the engine counters
    once per version."""
    workers, names = {}, None
    for label, (proc, hello) in _start_workers(commits, "--serve-roms").items():
        workers[label] = proc
        names = hello["models"] if names is None else [n for n in names if n in hello["models"]]
    out: dict = {label: {} for label in workers}

    def ask(proc, line: str) -> dict:
        assert proc.stdin is not None and proc.stdout is not None
        proc.stdin.write(line + "\n")
        proc.stdin.flush()
        return json.loads(proc.stdout.readline())

    try:
        for name in names or []:
            for label, proc in workers.items():
                out[label][name] = ask(proc, f"work {name}")
        for _ in range(repeat):
            for name in names or []:
                for label, proc in workers.items():
                    got = ask(proc, f"sweep {name}")
                    row = out[label][name]
                    row["sweep_seconds"] = min(row.get("sweep_seconds", np.inf), got["seconds"])
    finally:
        for proc in workers.values():
            proc.communicate("quit\n", timeout=60)
    for rows in out.values():  # each ROM against its full model, in the same version
        for name, row in rows.items():
            full = rows.get(name.split("/")[0] + "/full")
            if full:
                row["over_full"] = row["sweep_seconds"] / full["sweep_seconds"]
    return out


def rom_table(res: dict) -> str:
    """The ROM rows beside their full models', the current checkout against each other version."""
    cur = res.get("current", {})
    others = [label for label in res if label != "current"]
    head = "| model | sweep | / full model | events / period | steps / period | kernel |"
    head += "".join(f" {c}: sweep | {c}: / full | now / {c} |" for c in others)
    lines = [head, "|" + "---|" * (6 + 3 * len(others))]
    for name, row in cur.items():
        line = (
            f"| {name} | {row['sweep_seconds']:.3f} s | {row.get('over_full', 1.0):.2f} | "
            f"{row['events_per_period']:.2f} | {row['steps_per_period']:.1f} | {row['kernel_seconds']:.3f} s |"
        )
        for c in others:
            b = res[c].get(name)
            if b is None:
                line += " — | — | — |"
            else:
                line += f" {b['sweep_seconds']:.3f} s | {b.get('over_full', 1.0):.2f} | {row['sweep_seconds'] / b['sweep_seconds']:.2f} |"
        lines.append(line)
    return "\n".join(lines)


def main() -> None:
    if sys.argv[1:] == ["--serve"]:
        serve()
        return
    if sys.argv[1:] == ["--serve-roms"]:
        serve_roms()
        return
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument(
        "--baseline-frequencies", type=int, default=6, help="grid frequencies the LSODA baseline is timed on"
    )
    ap.add_argument(
        "--versions",
        nargs="*",
        default=["e4a5e90", "67a4471", "e7c2e15", "e398a61"],
        help="earlier commits timed against the current checkout (none: skip)",
    )
    ap.add_argument("--repeat", type=int, default=5, help="alternated calls per version in that comparison")
    ap.add_argument("--check", action="store_true", help="also the agreement checks (a few minutes)")
    ap.add_argument(
        "--roms",
        action="store_true",
        help="only the ROM sweeps beside their full models' (current checkout and --versions, alternated)",
    )
    ap.add_argument("--json", default=None, help="write the results to this JSON file")
    args = ap.parse_args()
    out = {"machine": platform.processor() or platform.machine(), "python": platform.python_version()}
    if args.roms:
        print(
            f"ROM sweeps beside their full models (60 + 4 periods; versions: current, {', '.join(args.versions) or '-'}; "
            f"one process each, calls alternated, best of {args.repeat})",
            flush=True,
        )
        out["roms"] = compare_roms(args.versions, args.repeat)
        print(rom_table(out["roms"]))
        if args.json:
            with open(args.json, "w") as fh:
                json.dump(out, fh, indent=2)
            print(f"wrote {args.json}")
        return

    print("sweep-up, full bilinear-stiffness model, ε = 0.01, Ω = 0.4:2.6:0.01, 60 + 4 periods", flush=True)
    s = bench_sweep(args.baseline_frequencies)
    out["sweep"] = s
    print(f"  exact kernel: {s['exact_seconds']:.3f} s ({1e3 * s['exact_seconds_per_frequency']:.2f} ms per frequency)")
    for name, b in s["baselines"].items():
        print(
            f"  {name}: {b['mean_seconds_per_frequency']:.2f} s per frequency on {len(b['frequencies'])} frequencies "
            f"-> {b['estimated_seconds_221']:.0f} s for 221 (max rel diff of the maxima vs exact "
            f"{b['max_rel_diff_maxima_vs_exact']:.1e})"
        )
    print(f"  speed-up vs the faster baseline: {s['speedup_vs_fastest_baseline']:.0f}x")

    print("continuation, same model and range, with stability", flush=True)
    c = bench_continuation()
    out["continuation"] = c
    print(f"  {c['seconds']:.3f} s (best of 7), {c['rows']} rows, {c['period_map_evaluations']} period-map evaluations")
    for b in c["branches"]:
        print(f"    branch {b['id']}: period {b['period']}, {b['points']} points, {b['end']}")
    print("    special points: " + ", ".join(f"{p['kind']} {p['omega']:.6f}" for p in c["special_points"]))
    lsoda = min(b["estimated_seconds_221"] for b in s["baselines"].values())
    print(f"  the faster LSODA sweep (above) / this continuation: {lsoda / c['seconds']:.0f}x")

    if args.versions:
        print(f"previous versions: one process each, calls alternated, best of {args.repeat}", flush=True)
        v = compare_versions(args.versions, args.repeat)
        out["versions"] = v
        cur = v.get("current")
        for name, b in v.items():
            if name == "current" or cur is None:
                continue
            print(
                f"  current vs {name}: sweep {cur['sweep_seconds']:.3f} s vs {b['sweep_seconds']:.3f} s "
                f"({b['current_over_this_sweep']:.2f}x the time); continuation {cur['continuation_seconds']:.3f} s vs "
                f"{b['continuation_seconds']:.3f} s ({b['current_over_this_continuation']:.2f}x the time; "
                f"{cur['period_map_evaluations']} vs {b['period_map_evaluations']} period maps)"
            )
            sp = b["special_points_max_abs_diff_omega"]
            print(
                f"    results: special points {'same kinds, Ω within ' + format(sp, '.1e') if sp is not None else 'differ'}"
                f"; {b['grid_rows_common']} common grid rows (of {b['grid_rows'][0]} and {b['grid_rows'][1]}), maxima "
                f"within {b['grid_max_rel_diff_maxima']:.1e} (relative)"
            )

    if args.check:
        print(
            "agreement: exact sweep vs scipy sweep (DOP853, rtol 1e-10), grid 0.4:2.6:0.1, 60 + 4 periods", flush=True
        )
        out["check_sweeps"] = check_sweeps()
        print(
            "agreement: continuation vs sweep on the stable period-1 grid points (full bilinear stiffness)", flush=True
        )
        out["check_continuation"] = check_continuation()
        for k, v in out["check_continuation"].items():
            print(
                f"  {k}: {v['within_1e-8']} of {v['stable_period1_grid_points']} within 1e-8, max rel diff {v['max_rel_diff']:.1e}"
            )
    if args.json:
        with open(args.json, "w") as fh:
            json.dump(out, fh, indent=2)
        print(f"wrote {args.json}")


if __name__ == "__main__":
    main()
