"""Held out: the design's peak tracking (``optimize(track_radius=...)``) on systems it was not
tuned on.

The tracking of the peaks between band evaluations and the certification at the optimum
(docs/damper-design.md, "Tracking the peaks") were written against the quarter car and the half
car.  Here the same designs run on the two held-out system files, ``bench/holdout/seat_car.toml``
and ``bench/holdout/stiff_damp.toml`` (in no test, and written before the tracking), once with
the band evaluated at every point (``track_radius=0``) and once with the default tracking: the
optimum, the ROM objective, the evaluations and the wall time of each.

    .venv/bin/python bench/holdout_design_tracking.py

Writes ``bench/results/design_tracking_holdout.md``.
"""

from __future__ import annotations

import platform
import sys
import time
import warnings
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent / "src"))

from pwlreduce.sensitivity import optimize  # noqa: E402

CASES = [
    ("seat_car.toml", {"c_minus": (0.05, 2.0), "c_plus": (0.05, 2.0)}, "peak:x3", "0.3:3:0.05"),
    ("seat_car.toml", {"cs_minus": (0.01, 1.0), "cs_plus": (0.01, 1.0)}, "peak:x3+peak:x1", "0.3:3:0.05"),
    ("stiff_damp.toml", {"c": (0.02, 1.0), "c_plus": (0.02, 1.0)}, "peak:x1", "0.4:2.5:0.02"),
    ("stiff_damp.toml", {"c": (0.02, 1.0), "c_plus": (0.02, 1.0)}, "amplitude:y1", "0.4:2.5:0.02"),
]


def main() -> int:
    warnings.simplefilter("ignore")
    lines = [
        "# The design's peak tracking on held-out systems (bench/holdout_design_tracking.py)",
        "",
        f"{platform.machine()}, Python {platform.python_version()}; command: `bench/holdout_design_tracking.py`",
        "",
        "| system | parameters | objective over Ω | band at every point: optimum, ROM objective, evaluations, s "
        "| tracked: optimum, ROM objective, evaluations, s | max relative difference of the optimum, of the objective |",
        "| --- | --- | --- | --- | --- | --- |",
    ]
    for name, bounds, objective, omega in CASES:
        runs = []
        for radius in (0.0, None):
            kw = {} if radius is None else {"track_radius": radius}
            t0 = time.perf_counter()
            r = optimize(None, bounds, objective, omega, "auto", system_file=HERE / "holdout" / name, **kw)
            runs.append((r, time.perf_counter() - t0))
            print(name, objective, radius, r.optimum, r.objective_rom, r.evaluations, r.messages, flush=True)
        (a, ta), (b, tb) = runs
        pa, pb = np.array(list(a.optimum.values())), np.array(list(b.optimum.values()))
        d_opt = float(np.max(np.abs(pa - pb) / np.abs(pa)))
        d_obj = abs(a.objective_rom - b.objective_rom) / abs(a.objective_rom)

        def cell(r, t):
            opt = ", ".join(f"{v:.6g}" for v in r.optimum.values())
            return f"{opt}; {r.objective_rom:.10g}; {r.evaluations}; {t:.1f}"

        lines.append(
            f"| {name} | {', '.join(bounds)} | {objective} over {omega} | {cell(a, ta)} | {cell(b, tb)} "
            f"| {d_opt:.2g}, {d_obj:.2g} |"
        )
    text = "\n".join(lines) + "\n"
    print(text)
    (HERE / "results" / "design_tracking_holdout.md").write_text(text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
