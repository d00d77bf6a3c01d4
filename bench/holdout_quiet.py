"""A held-out system for the quiet crossings: ``bench/holdout/sensor_car.toml`` (written this stop
from the docs, in no test or other benchmark), the quarter car with a bilinear damper and a bump
stop with a fast sensor filter of x1 that nothing feeds back.

    OPENBLAS_NUM_THREADS=1 .venv/bin/python bench/holdout_quiet.py

At ε = 0.01 and 0.02, for the ``auto``, ``discontinuous`` and ``min`` ROMs: the quiet surfaces the
engine skips, the issue-21 error of x1 against the full model (E = max over the full model's
period-1 frequencies of |A_rom − A_full| / max A_full, A half the peak-to-peak value; in units of
ε), and the sweep (Ω = 0.3:2.0:0.02, 60 + 4 periods) with every crossing stopped at against the
quiet ones skipped: the largest difference of the extrema relative to the frequency's largest, the
detected periods, the two sweeps' wall times.  Prints its lines (``bench/results/quiet_holdout.txt``).
"""

import time
import warnings
from pathlib import Path

import numpy as np

from pwlreduce.engine._quiet import quiet_watched
from pwlreduce.engine.exact import _kernel_data
from pwlreduce.engine.strategies import Exact
from pwlreduce.files.system_file import read_system_file
from pwlreduce.frc import SweepOptions, parse_grid, sweep
from pwlreduce.periodic import PeriodMap
from pwlreduce.reduction import build_model

spec = read_system_file(Path(__file__).resolve().parent / "holdout" / "sensor_car.toml")
grid = parse_grid("0.3:2.0:0.02")
opt = SweepOptions(periods=60, record=4)
for eps in (0.01, 0.02):
    sysm = spec.build(eps)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        full = build_model(sysm, "full")
        res = {}
        for v in ("auto", "discontinuous", "min"):
            try:
                res[v] = build_model(sysm, v)
            except Exception as e:
                print(v, "refused:", type(e).__name__, str(e)[:100])
    F = sweep(full, grid, opt, progress=False)
    p1 = F.period == 1
    i = F.output_names.index("x1")
    Af = 0.5 * (F.maxima[:, i] - F.minima[:, i])
    for v, m in res.items():
        rt = m.runtime(1.0)
        PeriodMap(rt).run(np.zeros(rt.n_states), 5)
        aq = quiet_watched(rt, _kernel_data(rt, Exact(), True)[0])
        nq = 0 if aq is None else int((~aq.any(0)).sum())
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            m_off, m_on = build_model(sysm, v), build_model(sysm, v)
        t0 = time.perf_counter()
        a = sweep(m_off, grid, opt, method=Exact(skip_quiet=False), progress=False)
        t1 = time.perf_counter()
        b = sweep(m_on, grid, opt, progress=False)
        t2 = time.perf_counter()
        Aa = 0.5 * (b.maxima[:, i] - b.minima[:, i])
        E = np.max(np.abs(Aa - Af)[p1]) / np.max(Af[p1])
        sc = np.max(np.abs(a.maxima), axis=1, keepdims=True)
        d = np.max(np.abs(b.maxima - a.maxima) / sc)
        print(
            f"eps={eps} {v}: quiet surfaces {nq} of {rt.n_surfaces}; E(x1) = {E / eps:.3f} eps; skip vs every crossing: extrema {d:.1e}, periods equal {np.array_equal(a.period, b.period)}; sweep {t1 - t0:.2f} -> {t2 - t1:.2f} s"
        )
