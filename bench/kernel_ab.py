"""Two versions of the compiled kernel against each other, in one process: the same runs, alternated.

    git show REV:src/pwlreduce/engine/_kernels.py > /tmp/kernel_before.py
    OPENBLAS_NUM_THREADS=1 PYTHONPATH=src .venv/bin/python bench/kernel_ab.py /tmp/kernel_before.py \\
        src/pwlreduce/engine/_kernels.py [--models half-car:auto,bilinear-stiffness:min,...] [--blocks 40]

Each kernel file is loaded as a module of its own under numba's JIT (``PWLREDUCE_NO_AOT=1``, set
here) and its ``propagate`` replaces the engine's in turn.  For each model (``NAME:VARIANT``; NAME a
catalogue model, an example system file or a file under ``bench/holdout/`` without its ``.toml``;
ε = 0.01) the job is ``PeriodMap.run`` over 64 periods from rest at the model's Ω with the
extrema of the last 4 (the sweep's job at one frequency).  First the two kernels' results are
compared (the end state and the extrema, bit for bit), then ``--blocks`` blocks of 3 runs are
timed, the kernels alternated block by block (A B A', then A' B A).  A' is a copy of A at another
path, loaded last: the module loaded first runs up to ~9 % faster on this machine for the same
code, so the control A' / A shows that bias and the noise, and B / A' is the comparison of two
modules loaded later.  It prints each kernel's best block (µs per forcing period) and the ratios
of the bests.  The three kernels are compiled anew in a numba cache directory of the run's own
(about a minute and a half).
"""

from __future__ import annotations

import argparse
import importlib.util
import os
import sys
import tempfile
import time
import warnings
from pathlib import Path

os.environ["PWLREDUCE_NO_AOT"] = "1"  # both kernels under numba's JIT, the engine's module too
# numba's on-disk cache of its own: one entry per module name, and these modules' names are not
# the engine's (the engine's cache of _kernels.py stays as it is)
os.environ["NUMBA_CACHE_DIR"] = tempfile.mkdtemp(prefix="pwlreduce_kernel_ab_")
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import numpy as np  # noqa: E402
from _systems import OMEGA  # noqa: E402
from _systems import system as _system  # noqa: E402

HERE = Path(__file__).resolve().parent

#: NAME:VARIANT of the default comparison, with the frequency of its runs
DEFAULT = (
    "bilinear-stiffness:full,bilinear-stiffness:min,bilinear-stiffness:auto,"
    "bilinear-damping:full,bilinear-damping:min,bilinear-damping:auto,"
    "half-car:full,half-car:auto,clearance:full,clearance:auto,quarter_car_bump:full,quarter_car_bump:auto,"
    "absorber_stop:full,absorber_stop:auto,full-car:full,full-car:auto"
)
PERIODS, RECORD, RUNS = 64, 4, 3


def _load(i: int, path: str):
    spec = importlib.util.spec_from_file_location(f"pwlreduce.engine._kernel_ab_{i}", path)
    if spec is None or spec.loader is None:
        raise SystemExit(f"kernel_ab: cannot load {path}")
    mod = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = mod
    spec.loader.exec_module(mod)
    return mod


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("kernel_a")
    ap.add_argument("kernel_b")
    ap.add_argument("--models", default=DEFAULT)
    ap.add_argument("--blocks", type=int, default=40)
    args = ap.parse_args()
    warnings.simplefilter("ignore")
    import pwlreduce.engine._kernels as engine_kernels
    from pwlreduce.periodic import PeriodMap
    from pwlreduce.reduction import build_model

    # a third module, a copy of A at another path, loaded last: the control.  The module loaded
    # first runs up to ~9 % faster here for the same code (seen with two copies of one kernel), so
    # B is compared with that copy too, and the copy with A shows the bias and the noise
    copy = Path(os.environ["NUMBA_CACHE_DIR"]) / "kernel_a_copy.py"
    copy.write_text(Path(args.kernel_a).read_text())
    kernels = [_load(i, str(p)).propagate for i, p in enumerate((args.kernel_a, args.kernel_b, copy))]

    def use(i: int) -> None:
        engine_kernels.propagate = kernels[i]

    print(f"kernel A: {args.kernel_a}\nkernel B: {args.kernel_b}")
    print(
        "| model | A [µs/period] | B [µs/period] | A' (A's copy) [µs/period] | B / A | B / A' | A' / A (control) | results |"
    )
    print("|---|---|---|---|---|---|---|---|")
    for spec in args.models.split(","):
        name, variant = spec.split(":")
        model = build_model(_system(name), variant)
        rt = model.runtime(OMEGA.get(name, 1.1))
        pm = PeriodMap(rt)
        z0 = np.zeros(rt.n_states)
        got = []
        for i in range(2):
            use(i)
            got.append(pm.run(z0, PERIODS, record=RECORD))
        same = np.array_equal(got[0].z_end, got[1].z_end) and np.array_equal(got[0].maxima, got[1].maxima)
        if same:
            verdict = "bit-identical"
        else:
            verdict = f"differ by {float(np.max(np.abs(got[0].z_end - got[1].z_end))):.1e}"
        times: list[list[float]] = [[], [], []]
        for b in range(args.blocks):
            for i in (0, 1, 2) if b % 2 == 0 else (2, 1, 0):
                use(i)
                t0 = time.perf_counter()
                for _ in range(RUNS):
                    pm.run(z0, PERIODS, record=RECORD)
                times[i].append((time.perf_counter() - t0) / RUNS / PERIODS * 1e6)
        a, b, c = (min(t) for t in times)
        row = f"| {spec} | {a:.2f} | {b:.2f} | {c:.2f} | {b / a:.3f} | {b / c:.3f} | {c / a:.3f} | {verdict} |"
        print(row, flush=True)


if __name__ == "__main__":
    main()
