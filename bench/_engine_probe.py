"""Timing probe of :mod:`bench_engine` (run in a fresh interpreter, against the ``src`` on ``PYTHONPATH``).

    PYTHONPATH=<checkout>/src python bench/_engine_probe.py [--lsoda N]

Prints one JSON object: for each model (the full models and the critical, discontinuous, min, max
and ``auto`` ROMs of both paper models; ε = 0.01)
the best-of-5 time of the 64-period run from rest at Ω = 1 by ``PeriodMap(rt).run(z0, 64,
record=4)`` (``period_map``; with the ``PeriodMap`` construction: ``period_map_built``; without
recording, end state only: ``period_map_end``) and by
``flow(rt, z0, 0, 64 T)`` (``flow``), and the best-of-3 time of the 221-frequency sweep
``sweep(model, parse_grid("0.4:2.6:0.01"), SweepOptions(periods=60, record=4))`` (``sweep``).
With them the engine's work per forcing period of the 64-period run and of the sweep
(``*_events_per_period``: crossings and grazings, the kernel's event count; ``*_steps_per_period``:
its look-ahead tests), counted over every engine run (a separate, untimed pass).
Each figure is null when a name it needs is missing in the version probed.  ``--lsoda N`` adds
the LSODA figures (``solve_ivp(method="LSODA", rtol=1e-10, atol=1e-12)``, analytic Jacobian, by
the scipy reference driver): the 64-period run (one call) and the 221 sweep estimated from N grid
frequencies as ``bench_frc.py`` does (each started from the state the exact sweep carried to it,
the mean time per frequency scaled to 221).
"""

from __future__ import annotations

import argparse
import json
import sys
import time
import traceback

import numpy as np
from _timing import best_of

MODELS = (
    ("stiffness-full", "bilinear_stiffness", "full"),
    ("stiffness-max", "bilinear_stiffness", "max"),
    ("stiffness-min", "bilinear_stiffness", "min"),
    ("stiffness-critical", "bilinear_stiffness", "critical"),
    ("stiffness-discontinuous", "bilinear_stiffness", "discontinuous"),
    ("stiffness-auto", "bilinear_stiffness", "auto"),
    ("damping-full", "bilinear_damping", "full"),
    ("damping-max", "bilinear_damping", "max"),
    ("damping-min", "bilinear_damping", "min"),
    ("damping-critical", "bilinear_damping", "critical"),
    ("damping-discontinuous", "bilinear_damping", "discontinuous"),
    ("damping-auto", "bilinear_damping", "auto"),
)
N_PERIODS = 64
GRID = "0.4:2.6:0.01"


def _try(label, fn):
    try:
        return fn()
    except Exception:  # a name missing in the version probed, or a failure: null, with the reason on stderr
        print(f"[probe] {label}: {traceback.format_exc(limit=1).strip().splitlines()[-1]}", file=sys.stderr)
        return None


def _model(factory: str, variant: str):
    import warnings

    from pwlreduce import models

    try:
        from pwlreduce.reduction import build_model
    except ImportError:  # a version before the folders by layer
        from pwlreduce.reduce import build_model  # type: ignore[no-redef]

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return build_model(getattr(models, factory)(eps=0.01), variant)


def engine_work(fn, n_periods: int, time_kernel: bool = False) -> dict:
    """Run ``fn()`` counting the engine's events and look-ahead steps over all its runs (the
    one-call runs and every Propagation run, a Filippov run's phases too), per forcing period;
    with ``time_kernel`` also the seconds spent in the kernel's calls (``kernel_seconds``)."""
    try:
        from pwlreduce.engine import exact
    except ImportError:  # a version before the folders by layer
        from pwlreduce.simulate import exact  # type: ignore[no-redef]

    got = [0, 0, 0.0]  # events, steps, seconds in the kernel
    # the counters' slots (named in the kernel since issue 22; an older version probed: 0 and 0)
    ev, st = getattr(exact.K, "CTR_EVENTS", 0), getattr(exact.K, "STAT_STEPS", 0)
    run_once, prop_run, kernel = exact._run_once, exact.Propagation.run, exact.K.propagate

    def timed_kernel(*args):
        t0 = time.perf_counter()
        try:
            return kernel(*args)
        finally:
            got[2] += time.perf_counter() - t0

    def counted_once(*args, **kw):
        run = run_once(*args, **kw)
        if run is not None:
            got[0] += run.n_events
            got[1] += int(run.stats[st])
        return run

    def counted_run(self, *args, **kw):
        e0, s0 = int(self.ctr[ev]), int(self.stats[st])
        try:
            return prop_run(self, *args, **kw)
        finally:
            got[0] += int(self.ctr[ev]) - e0
            got[1] += int(self.stats[st]) - s0

    exact._run_once, exact.Propagation.run = counted_once, counted_run
    if time_kernel:
        exact.K.propagate = timed_kernel
    try:
        fn()
    finally:
        exact._run_once, exact.Propagation.run, exact.K.propagate = run_once, prop_run, kernel
    out = {"events_per_period": got[0] / n_periods, "steps_per_period": got[1] / n_periods}
    return {**out, "kernel_seconds": got[2]} if time_kernel else out


def probe_model(model, lsoda_frequencies: int) -> dict:
    out = {}
    rt = model.runtime(1.0)
    z0 = np.zeros(rt.n_states)
    T = 2 * np.pi / 1.0

    def period_map():
        from pwlreduce.periodic import PeriodMap

        pm = PeriodMap(rt)
        out["period_map"] = best_of(lambda: pm.run(z0, N_PERIODS, record=4), 5)
        out["period_map_end"] = best_of(lambda: pm.run(z0, N_PERIODS), 5)
        out["period_map_built"] = best_of(lambda: PeriodMap(rt).run(z0, N_PERIODS, record=4), 5)

    def flow():
        from pwlreduce.engine import flow as fl

        out["flow"] = best_of(lambda: fl(rt, z0, 0.0, N_PERIODS * T), 5)

    def sweep():
        from pwlreduce.frc import SweepOptions, parse_grid
        from pwlreduce.frc import sweep as sw

        grid = parse_grid(GRID)
        opt = SweepOptions(periods=60, record=4)
        sw(model, grid[:2], SweepOptions(periods=2, record=1), progress=False)  # warm-up
        best, res = np.inf, None
        for _ in range(3):
            t0 = time.perf_counter()
            res = sw(model, grid, opt, progress=False)
            best = min(best, time.perf_counter() - t0)
        out["sweep"] = best
        return res

    def work():
        from pwlreduce.frc import SweepOptions, parse_grid
        from pwlreduce.frc import sweep as sw
        from pwlreduce.periodic import PeriodMap

        pm = PeriodMap(rt)
        for key, val in engine_work(lambda: pm.run(z0, N_PERIODS, record=4), N_PERIODS).items():
            out[f"run_{key}"] = val
        grid = parse_grid(GRID)
        for key, val in engine_work(
            lambda: sw(model, grid, SweepOptions(periods=60, record=4), progress=False), 64 * grid.size
        ).items():
            out[f"sweep_{key}"] = val

    out["period_map"] = out["period_map_end"] = out["period_map_built"] = out["flow"] = out["sweep"] = None
    _try("PeriodMap", period_map)
    _try("flow", flow)
    res = _try("sweep", sweep)
    _try("engine work", work)
    if lsoda_frequencies:
        out.update(lsoda_64=None, lsoda_sweep_estimate=None)

        def lsoda_run():
            from pwlreduce.engine import Scipy
            from pwlreduce.engine.reference import run_reference

            eng = Scipy(method="LSODA", rtol=1e-10, atol=1e-12, jacobian=True)
            t0 = time.perf_counter()
            run_reference(rt, 0.0, N_PERIODS * T, z0, eng, max_events=None)
            out["lsoda_64"] = time.perf_counter() - t0

        def lsoda_sweep():
            from pwlreduce.frc import ScipySweep, SweepOptions, parse_grid
            from pwlreduce.frc import sweep as sw

            grid = parse_grid(GRID)
            opt = SweepOptions(periods=60, record=4)
            eng = ScipySweep(method="LSODA", rtol=1e-10, atol=1e-12, jacobian=True)
            idx = np.unique(np.linspace(0, grid.size - 1, lsoda_frequencies + 2)[1:-1].round().astype(int))
            times = []
            for i in idx:
                zs = res.z_end[i - 1] if (res is not None and i > 0) else np.zeros(rt.n_states)
                t0 = time.perf_counter()
                sw(model, [grid[i]], opt, z0=zs, method=eng, progress=False)
                times.append(time.perf_counter() - t0)
            out["lsoda_sweep_frequencies"] = grid[idx].tolist()
            out["lsoda_sweep_estimate"] = float(np.mean(times)) * grid.size

        _try("LSODA 64-period run", lsoda_run)
        _try("LSODA sweep", lsoda_sweep)
    return out


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--lsoda", type=int, default=0, help="also the LSODA figures, the sweep from this many frequencies")
    args = ap.parse_args()
    import pwlreduce

    out = {"pwlreduce": pwlreduce.__file__, "models": {}}
    for name, factory, variant in MODELS:
        model = _try(f"build {name}", lambda: _model(factory, variant))
        out["models"][name] = probe_model(model, args.lsoda) if model is not None else None
        print(f"[probe] {name} done", file=sys.stderr, flush=True)
    print(json.dumps(out))


if __name__ == "__main__":
    main()
