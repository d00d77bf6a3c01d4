"""A held-out system: the default continuous ROM (``auto``) on a model nothing was tuned on.

``bench/holdout/seat_car.toml`` was written from the docs after the bridged composition, its band
width and its rules were fixed, and was not used by any test or other benchmark: a quarter car in
the paper's Sect. 2 coordinates with a seat (two more slow states) on the body, a bilinear
suspension damper (an element of a fast coordinate), a bilinear seat damper (an element of the
slow states) and a bump stop on the suspension deflection x − z = x1 − ε y1 (a normal that depends
on ε), forced by the road at O(ε) like the paper's quarter car.  At ε = 0.005, 0.01, 0.02:
sweep-up FRCs (60 + 4 periods) of the full model and of the ``auto``, ``discontinuous`` and
``critical`` ROMs on Ω = 0.3:2.5:0.05, the error of issue 21 (max over the frequencies where the
full model is 1-periodic of |A_rom − A_full| / max A_full, A half the peak-to-peak value of x1),
and the sweeps' wall times (fresh models, after one warm-up sweep per variant).  (The lattice rules refuse the bump stop's O(ε) fast normal part.)

    .venv/bin/python bench/bench_holdout.py

Writes ``bench/results/holdout.md`` and ``holdout.json``.
"""

from __future__ import annotations

import json
import os
import platform
import sys
import time
import warnings
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent / "src"))
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

from pwlreduce.files.system_file import read_system_file  # noqa: E402
from pwlreduce.frc import SweepOptions, sweep  # noqa: E402
from pwlreduce.reduction import build_model  # noqa: E402
from pwlreduce.studies.measures import amplitude  # noqa: E402

GRID = "0.3:2.5:0.05"
EPS = (0.005, 0.01, 0.02)
VARIANTS = ("auto", "discontinuous", "critical")


def run() -> list[dict]:
    sf = read_system_file(HERE / "holdout" / "seat_car.toml")
    warm = sf.build(
        EPS[0]
    )  # the process's one-time costs (the compiled kernel's import, first calls) outside the timings
    for v in ("full",) + VARIANTS:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            sweep(build_model(warm, v), "0.5:0.7:0.1", SweepOptions(), progress=False)
    rows = []
    for eps in EPS:
        system = sf.build(eps)
        t0 = time.perf_counter()
        full = sweep(build_model(system, "full"), GRID, SweepOptions(), progress=False)
        t_full = time.perf_counter() - t0
        u = amplitude(full, "x1")
        ok = np.asarray(full.period) == 1
        for v in VARIANTS:
            with warnings.catch_warnings():  # the critical ROM says it is unforced: measured below
                warnings.simplefilter("ignore")
                model = build_model(system, v)
            t0 = time.perf_counter()
            res = sweep(model, GRID, SweepOptions(), progress=False)
            t_rom = time.perf_counter() - t0
            err = float(np.max(np.abs(amplitude(res, "x1") - u)[ok]) / np.max(u))
            rows.append({"eps": eps, "variant": v, "max_E": err, "max_E_over_eps": err / eps, "n_period1": int(ok.sum()),
                         "n_freq": int(ok.size), "t_full": t_full, "t_rom": t_rom, "speed": t_full / t_rom})  # fmt: skip
            print(
                f"ε = {eps:<6g} {v:14s} max E = {err / eps:8.3f} ε   sweep {t_rom:.2f} s, full {t_full:.2f} s",
                flush=True,
            )
    return rows


def write(rows: list[dict]) -> None:
    out = HERE / "results"
    out.mkdir(exist_ok=True)
    (out / "holdout.json").write_text(
        json.dumps({"rows": rows, "grid": GRID, "python": platform.python_version()}, indent=1)
    )
    lines = [
        "| variant | max E / ε at ε = " + ", ".join(f"{e:g}" for e in EPS) + " | full sweep / ROM sweep |",
        "|---|---|---|",
    ]
    for v in VARIANTS:
        rs = [r for r in rows if r["variant"] == v]
        lines.append(
            f"| {v} | " + ", ".join(f"{r['max_E_over_eps']:.3g}" for r in rs) + " | "
            + ", ".join(f"{r['speed']:.2f}×" for r in rs) + " |"
        )  # fmt: skip
    lines += ["", f"bench/holdout/seat_car.toml, sweep-up 60 + 4 periods on Ω = {GRID}; E = max over the full model's "
              "1-periodic frequencies of |A_rom − A_full| / max A_full (A: half the peak-to-peak value of x1); "
              f"{platform.machine()}, Python {platform.python_version()}."]  # fmt: skip
    (out / "holdout.md").write_text("\n".join(lines) + "\n")


if __name__ == "__main__":
    write(run())
