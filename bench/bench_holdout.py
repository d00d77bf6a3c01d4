"""Held-out systems: the default continuous ROM (``auto``) on models nothing was tuned on.

Each file in ``SYSTEMS`` was written from the docs after the rules it checks were fixed, and no
test or other benchmark was tuned on it:

* ``bench/holdout/seat_car.toml`` (after the bridged composition, its band width and its rules):
  a quarter car in the paper's Sect. 2 coordinates with a seat (two more slow states) on the body,
  a bilinear suspension damper (an element of a fast coordinate), a bilinear seat damper (an
  element of the slow states) and a bump stop on the suspension deflection x − z = x1 − ε y1 (a
  normal that depends on ε), forced by the road at O(ε) like the paper's quarter car.  (The
  lattice rules refuse the bump stop's O(ε) fast normal part.)
* ``bench/holdout/double_stop_car.toml`` (stop 39): issue 21's quarter car with a bilinear damper,
  a bump stop and a rebound stop.  It showed the old rule for leaving Möbius terms out to be
  wrong (``auto`` 0.85 ε against the discontinuous ROM's 0.36 ε at ε = 0.01); it was used to find
  that, so it is no longer held out for the rule that replaced it.
* ``bench/holdout/engine_mount_car.toml`` (stop 41, written to check a first replacement, "an
  order below the truncation error", and looked at while the rule was settled): the quarter car
  with an engine on a mount that stiffens beyond a gap, a bilinear damper and a bump stop.
* ``bench/holdout/skyhook_car.toml`` (stop 41, written after the rule was settled: "below the
  truncation error of every region where the term acts"; the check of that rule): the quarter
  car with a bilinear damper, an on/off skyhook damper on the body's velocity and a rebound stop.
* ``bench/holdout/soft_tyre_car.toml`` (stop 41): a bilinear damper, a tyre that goes soft as it
  unloads and a bump stop.  The damper and the tyre both act in the wheel's equation, so the
  critical manifold couples them: the case the bridged composition's premise does not cover.
  Until stop 42 ``auto`` was the far-field lattice there; since, it is the bridged composition
  built all the same (with a warning), a rule settled on this system and on
  ``progressive_tyre_car.toml`` (stop 42: a damper, a tyre that stiffens when compressed far, a
  rebound stop) and checked on ``stop_tyre_car.toml`` (stop 42, written before the rule and run
  only after it: a bump stop and a stiffening tyre, linear damping).  The ``far-field`` rows are
  the old fallback.
* Five systems written in earlier stops as checks of other things, and run against ``auto``'s
  accuracy first in stop 42, after its rules were settled (no rule of ``auto`` was looked at on
  them): ``absorber_stop`` (a tuned-mass absorber with a bilinear damper and a bump stop; the
  sensitivities' complex-step rebuilds), ``deadzone_mount`` (a force-driven mount with a bilinear
  damper and a two-sided stop; the continuation's dF/dΩ), ``payload_car`` (a payload on a soft
  mount hitting the body through a stop, with the bilinear damper; the sensitivities' extrema),
  ``sensor_car`` (issue 21's quarter car with a fast filter that nothing feeds back; the quiet
  crossings) and ``stiff_damp`` (the bilinear-stiffness oscillator with an offset stop and a
  bilinear damper; the ROMs' dF/dΩ).

At ε = 0.005, 0.01, 0.02: sweep-up FRCs (60 + 4 periods) of the full model and of the ``auto``,
``discontinuous`` and ``critical`` ROMs, the error of issue 21 (max over the frequencies where the
full model is 1-periodic of |A_rom − A_full| / max A_full, A half the peak-to-peak value of x1),
and the sweeps' wall times (fresh models, after one warm-up sweep per variant).

    .venv/bin/python bench/bench_holdout.py            # ~8 min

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

from pwlreduce.errors import ElementError  # noqa: E402
from pwlreduce.files.system_file import read_system_file  # noqa: E402
from pwlreduce.frc import SweepOptions, sweep  # noqa: E402
from pwlreduce.reduction import build_model  # noqa: E402
from pwlreduce.studies.measures import amplitude  # noqa: E402

#: each held-out system file and its grid
SYSTEMS = {
    "seat_car": "0.3:2.5:0.05",
    "double_stop_car": "0.3:2.0:0.02",
    "engine_mount_car": "0.3:2.5:0.02",
    "skyhook_car": "0.3:2.5:0.02",
    "soft_tyre_car": "0.3:2.5:0.05",
    "absorber_stop": "0.3:2.0:0.02",
    "deadzone_mount": "0.3:2.0:0.02",
    "payload_car": "0.3:2.0:0.02",
    "sensor_car": "0.3:2.0:0.02",
    "stiff_damp": "0.3:2.0:0.02",
    "progressive_tyre_car": "0.3:2.5:0.05",
    "stop_tyre_car": "0.3:2.5:0.05",
}
EPS = (0.005, 0.01, 0.02)
VARIANTS = ("auto", "discontinuous", "critical", "far-field")


def _quiet_model(system, variant):
    with warnings.catch_warnings():  # the critical ROM says it is unforced: measured below
        warnings.simplefilter("ignore")
        return build_model(system, variant)


def run() -> list[dict]:
    rows = []
    for name, grid in SYSTEMS.items():
        sf = read_system_file(HERE / "holdout" / f"{name}.toml")
        warm = sf.build(EPS[0])  # the process's one-time costs (first calls) outside the timings
        variants = []
        for v in ("full",) + VARIANTS:
            try:
                model = _quiet_model(warm, v)
            except ElementError as exc:  # (the lattices refuse a normal with an O(ε) fast part)
                print(f"{name:18s} {v}: refused ({str(exc)[:80]}…)", flush=True)
                continue
            sweep(model, "0.5:0.7:0.1", SweepOptions(), progress=False)
            variants += [v] if v != "full" else []
        for eps in EPS:
            system = sf.build(eps)
            t0 = time.perf_counter()
            full = sweep(build_model(system, "full"), grid, SweepOptions(), progress=False)
            t_full = time.perf_counter() - t0
            u = amplitude(full, "x1")
            ok = np.asarray(full.period) == 1
            for v in variants:
                model = _quiet_model(system, v)
                t0 = time.perf_counter()
                res = sweep(model, grid, SweepOptions(), progress=False)
                t_rom = time.perf_counter() - t0
                err = float(np.max(np.abs(amplitude(res, "x1") - u)[ok]) / np.max(u[ok]))
                rows.append({"system": name, "grid": grid, "eps": eps, "variant": v, "max_E": err,
                             "max_E_over_eps": err / eps, "n_period1": int(ok.sum()), "n_freq": int(ok.size),
                             "t_full": t_full, "t_rom": t_rom, "speed": t_full / t_rom})  # fmt: skip
                print(
                    f"{name:18s} ε = {eps:<6g} {v:14s} max E = {err / eps:8.3f} ε   sweep {t_rom:.2f} s, "
                    f"full {t_full:.2f} s",
                    flush=True,
                )
    return rows


def write(rows: list[dict]) -> None:
    out = HERE / "results"
    out.mkdir(exist_ok=True)
    (out / "holdout.json").write_text(
        json.dumps({"rows": rows, "systems": SYSTEMS, "python": platform.python_version()}, indent=1)
    )
    lines = [
        "| system | variant | max E / ε at ε = " + ", ".join(f"{e:g}" for e in EPS)
        + " | auto / discontinuous | auto / far-field | full sweep / ROM sweep |",
        "|---|---|---|---|---|---|",
    ]  # fmt: skip
    for name in SYSTEMS:
        by = {v: [r for r in rows if r["system"] == name and r["variant"] == v] for v in VARIANTS}
        for v in VARIANTS:
            if not by[v]:
                lines.append(f"| {name} | {v} | refused (a normal with an O(ε) fast part) | | | |")
                continue
            ratio, ratio_ff = (
                (
                    ", ".join(f"{a['max_E'] / d['max_E']:.2f}" for a, d in zip(by["auto"], by[other]))
                    if v == "auto" and by[other]
                    else ""
                )
                for other in ("discontinuous", "far-field")
            )
            lines.append(
                f"| {name} | {v} | " + ", ".join(f"{r['max_E_over_eps']:.3g}" for r in by[v])
                + f" | {ratio} | {ratio_ff} | "
                + ", ".join(f"{r['speed']:.2f}×" for r in by[v]) + " |"
            )  # fmt: skip
    lines += ["", "bench/holdout/<system>.toml, sweep-up 60 + 4 periods on the grids Ω = "
              + "; ".join(f"{k}: {g}" for k, g in SYSTEMS.items())
              + "; E = max over the full model's 1-periodic frequencies of |A_rom − A_full| / max A_full "
              f"(A: half the peak-to-peak value of x1); {platform.machine()}, Python {platform.python_version()}."]  # fmt: skip
    (out / "holdout.md").write_text("\n".join(lines) + "\n")


if __name__ == "__main__":
    write(run())
