"""Every composition of the hinge ROMs against the full model (issue 21, items 2 and 3).

For each model and ε = 0.005, 0.01, 0.02 this sweeps (sweep-up, 60 + 4 periods,
``pwlreduce.frc.sweep``) the full model and, on the same grid, the ROMs

* ``discontinuous`` (Filippov, order 1), ``auto`` (the bridged composition, the default),
  ``critical`` (order 0);
* the uniform lattices ``min``, ``max``, ``far-field``;
* per-fast-variable lists of lattice rules over {min, max, far-field}: all 3^f of them where
  3^f ≤ 81 (f fast variables); for the 3-element chain (3^6 = 729) the 9 lists that give every
  wheel the same pair (deflection rule, relative-velocity rule); none for the full car (3^8);
* the region-label rules (one region's piece for every fast variable, ``("+-",) * f``), every
  region that occurs (the full car's 16 included).

Lists whose compositions are identical (the same groups of pieces per fast variable, once the
regions whose pieces coincide are merged and groups containing another group dropped, which give
the same max–min function) are measured once; the duplicates are listed with ``same_as``.

**Item 2, the measure.** E = max over Ω₁ of |A_rom − A_full| / max over Ω₁ of A_full, with Ω₁
the grid frequencies where the *full* model's response is period 1 (nothing else left out: the
ROM's shifted bifurcations count), A = (max − min)/2 of x1 over the recorded window
(``pwlreduce.studies.measures.amplitude``); for the full car also pitch x3 and roll x5.  Reported as
max E / ε.  For comparison the JSON also has the old measure of ``pwlreduce.studies.measures``
(``peak_errors``: away from bifurcations of either FRC, normalised by the full model's peak over the
whole grid), here per pair (one ROM against the full model at one ε), not over the union of a whole
study.  Per model and ε: the best list (least E among the lattice lists, uniform ones included)
and the ratios auto / best list (target ≤ 1.25) and auto / discontinuous (target ≤ 1.5).

**Item 3, the cost.** The wall time of each sweep in this process (the engine compiled and the
kernel loaded first): for the full model and the main ROMs (discontinuous, auto, critical, the
uniform lattices and the best list) the best of 3 sweeps (``bench/_timing.best_of``) when one takes
under ``REPEAT_BELOW`` seconds, else the one sweep; the other lists and the labels are timed once
(their first sweep, which for a ROM with regions built on first entry includes building them).
The ratio full sweep time / ROM sweep time (≥ 1: the ROM is at least as fast).  Crossings per
period of the same models at 3 frequencies (the full model's resonance on Ω₁ at the first ε and
the grid points nearest a quarter and three quarters of the range): from rest, 60 + 4 periods
with ``pwlreduce.periodic.PeriodMap`` (the engine of the sweeps), the crossings it logs over the
last 4 periods divided by 4 (the engine's per-surface counters; a lattice ROM watches only the
surfaces that can change its region, so each logged crossing is a change of region).

Writes ``bench/results/compositions.md``, ``compositions.json`` (every row, and the FRCs of the
main ROMs) and ``compositions.png`` (max E/ε against ε per model); ``--quick`` writes
``compositions_quick.*`` and ``--only MODEL,…`` adds ``_partial`` to the names; ``--render``
rewrites the .md and .png from the .json of such a run without sweeping.

    OPENBLAS_NUM_THREADS=1 nice .venv/bin/python bench/bench_compositions.py            # ~16 min (2 cores)
    OPENBLAS_NUM_THREADS=1 .venv/bin/python bench/bench_compositions.py --quick         # ~1.5 min
"""

from __future__ import annotations

import argparse
import itertools
import json
import os
import platform
import sys
import time
import warnings
from dataclasses import dataclass
from pathlib import Path

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")  # tiny matrices: a multithreaded BLAS only thrashes

import numpy as np  # noqa: E402

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent / "src"))
sys.path.insert(0, str(HERE))

from _timing import best_of  # noqa: E402

from pwlreduce._util import single_blas  # noqa: E402
from pwlreduce.examples import example_path  # noqa: E402
from pwlreduce.files.system_file import read_system_file  # noqa: E402
from pwlreduce.frc import SweepOptions, parse_grid, sweep  # noqa: E402
from pwlreduce.models.chain import chain  # noqa: E402
from pwlreduce.models.vehicles import clearance, full_car, half_car  # noqa: E402
from pwlreduce.periodic import PeriodMap  # noqa: E402
from pwlreduce.reduction import build_model  # noqa: E402
from pwlreduce.reduction.lattice import HINGE_RULES  # noqa: E402
from pwlreduce.studies.measures import amplitude, log_slope, peak_errors  # noqa: E402

EPS = (0.005, 0.01, 0.02)
QUICK_EPS = (0.01,)
OPTS = SweepOptions(periods=60, record=4, direction="up")
#: the ROMs measured in full (best-of timing and crossings) besides the lists
MAIN = ("discontinuous", "auto", "critical", "min", "max", "far-field")
UNIFORM = HINGE_RULES  # ("min", "max", "far-field")
#: exhaustive lists where there are at most this many
MAX_EXHAUSTIVE = 81
#: a sweep faster than this is repeated (best of REPEAT sweeps)
REPEAT_BELOW = 5.0
REPEAT = 3
#: crossings: periods from rest, of which the last LOGGED are counted
CROSS_PERIODS, CROSS_LOGGED = 64, 4
#: the issue's targets: auto within these factors of the best list and of the discontinuous ROM
TARGET_BEST, TARGET_DISC = 1.25, 1.5


@dataclass(frozen=True)
class Case:
    """One model of the bench: how to build it at ε, its grids, its outputs and which lists."""

    build: object
    grid: str
    quick_grid: str
    states: tuple[str, ...] = ("x1",)
    #: "exhaustive" (3^f lists, f the fast variables), "per-wheel" (one rule pair repeated per
    #: wheel: fast variables are (deflection, relative velocity) per wheel) or "none"
    lists: str = "exhaustive"


def _bump(eps: float):
    return read_system_file(example_path("quarter_car_bump.toml")).build(eps)


CASES = {
    "half-car": Case(half_car, "0.3:2.5:0.025", "0.3:2.5:0.1"),
    "clearance": Case(clearance, "0.3:3.0:0.025", "0.3:3.0:0.1"),
    # 2 bodies on 2 wheels with a damper each: all in phase, so the bodies move together and x1 is
    # the quarter car's (the lists that treat the wheels differently break the symmetry)
    "chain-2": Case(lambda eps: chain(eps, n_elements=2), "0.3:2.5:0.025", "0.3:2.5:0.1"),
    # one more body than wheels: no such symmetry, two resonances in the grid
    "chain-2-3b": Case(lambda eps: chain(eps, n_elements=2, n_slow=3, n_fast=2), "0.3:2.5:0.025", "0.3:2.5:0.1"),
    "chain-3-4b": Case(
        lambda eps: chain(eps, n_elements=3, n_slow=4, n_fast=3), "0.3:2.5:0.025", "0.3:2.5:0.1", lists="per-wheel"
    ),
    "bump-stop": Case(_bump, "0.3:2.0:0.02", "0.3:2.0:0.1"),
    "full-car": Case(full_car, "0.3:3.0:0.05", "0.3:3.0:0.15", states=("x1", "x3", "x5"), lists="none"),
}


# -- which compositions ---------------------------------------------------------------------------
def rule_lists(f: int, mode: str, quick: bool) -> list[tuple[str, ...]]:
    """The non-uniform lists of lattice rules measured for a model with f fast variables."""
    if mode == "exhaustive" and len(UNIFORM) ** f <= MAX_EXHAUSTIVE:
        lists = list(itertools.product(UNIFORM, repeat=f))
    elif mode in ("exhaustive", "per-wheel"):  # too many: one (deflection, velocity) pair per wheel
        lists = [pair * (f // 2) for pair in itertools.product(UNIFORM, repeat=2)]
    else:
        lists = []
    lists = [r for r in lists if len(set(r)) > 1]  # the uniform ones are measured as such
    if quick:  # a few, spread over the product
        lists = lists[:: max(1, len(lists) // 3)][:3]
    return lists


def label_rules(system, quick: bool) -> list[tuple[str, ...]]:
    """One uniform list per region label that occurs (the quick run: the first and the last)."""
    labels = [system.label(p) for p in system.patterns]
    if quick:
        labels = [labels[0], labels[-1]]
    return [(lab,) * system.n_fast for lab in labels]


def describe(variant) -> str:
    """A row's name: the variant string, ``label +-`` or the rules joined by ``/``."""
    if isinstance(variant, str):
        return variant
    if len(set(variant)) == 1 and variant[0] not in UNIFORM:
        return f"label {variant[0]}"
    return "/".join(variant)


def composition_key(model) -> tuple | None:
    """A canonical form of a lattice ROM's composition: per fast variable the set of its groups,
    each the set of distinct pieces it takes the minimum of (regions with identical pieces at two
    frequencies merged), groups that contain another group dropped (max(min A, min B) = min A for
    A ⊆ B).  Two ROMs with one key have one reduced field.  None for the non-lattice ROMs."""
    if getattr(model, "kind", None) != "matched":
        return None
    hs = [model.manifolds(om) for om in (1.0, 3.0**0.5)]
    key = []
    for i, choice in enumerate(model.choices):
        reps: list[tuple[str, np.ndarray]] = []
        piece_of = {}
        for lab in hs[0]:
            row = np.concatenate([np.concatenate([h[lab].H[i], h[lab].V[i]]) for h in hs])
            scale = max(1.0, float(np.max(np.abs(row))))
            for q, r in reps:
                if np.max(np.abs(r - row)) <= 1e-12 * scale:
                    piece_of[lab] = q
                    break
            else:
                reps.append((lab, row))
                piece_of[lab] = lab
        groups = {frozenset(piece_of[r] for r in g) for g in choice.groups}
        minimal = frozenset(g for g in groups if not any(o < g for o in groups))
        key.append(minimal)
    return tuple(key)


# -- one sweep and its measures -------------------------------------------------------------------
def timed_sweep(model, grid: str, repeat: bool) -> tuple:
    """(result, seconds of the first sweep, best seconds, sweeps timed)."""
    t0 = time.perf_counter()
    res = sweep(model, grid, OPTS, progress=False)
    first = time.perf_counter() - t0
    best, n = first, 1
    if repeat and first < REPEAT_BELOW:
        best = min(first, best_of(lambda: sweep(model, grid, OPTS, progress=False), REPEAT - 1, warmup=False))
        n = REPEAT
    return res, first, best, n


def measures(full, rom, states) -> dict:
    """The new measure (max over Ω₁ of |ΔA| / max over Ω₁ of A_full) and the old one, per state."""
    p1 = full.period == 1
    out = {}
    for st in states:
        uf, ur = amplitude(full, st), amplitude(rom, st)
        d = np.abs(ur - uf)
        k = int(np.argmax(np.where(p1, d, -np.inf)))
        E_old, ok = peak_errors(uf, [ur], full.period, [rom.period])
        out[st] = {
            "E": float(d[k] / np.max(uf[p1])),
            "omega_at_max": float(full.omega[k]),
            "E_old": float(np.max(E_old[0][ok])) if ok.any() else float("nan"),
            "n_used_old": int(ok.sum()),
        }
    out["rom_not_period1_on_omega1"] = int(np.count_nonzero(rom.period[p1] != 1))
    return out


def crossings_per_period(model, omegas) -> dict:
    """Crossings per period over the last CROSS_LOGGED of CROSS_PERIODS periods from rest, per Ω."""
    out = {}
    for om in omegas:
        rt = model.runtime(float(om))
        res = PeriodMap(rt, max_events_per_period=OPTS.max_events_per_period).run(
            np.zeros(rt.n_states), CROSS_PERIODS, log_events=CROSS_LOGGED
        )
        out[f"{om:g}"] = float(np.sum(res.crossings)) / CROSS_LOGGED
    return out


def measure(system, variant, grid, full, states, cross_omegas, main: bool, done: dict) -> dict:
    """Build one ROM, sweep it and measure it; a failure is a row with ``error``.

    ``done`` maps composition keys to the rows measured so far: a list whose composition is one of
    them is not swept again (its row copies the numbers and says ``same_as``); the main ROMs are
    swept all the same (and say ``same_as`` too).
    """
    row: dict = {"variant": describe(variant), "rules": None if isinstance(variant, str) else list(variant)}
    try:
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            t0 = time.perf_counter()
            model = build_model(system, variant)
            row["build_seconds"] = time.perf_counter() - t0
        row["warnings"] = sorted({f"{w.category.__name__}: {str(w.message)[:200]}" for w in caught})
        key = composition_key(model)
        if not main and key is not None and key in done:
            src = done[key]
            row.update({k: v for k, v in src.items() if k not in _OWN_KEYS})
            row["same_as"] = src["variant"]
            return row
        res, first, best, n = timed_sweep(model, grid, repeat=main)
        rt = model.runtime(float(res.omega[0]))
        row.update(first_seconds=first, seconds=best, n_timed=n, n_surfaces=int(rt.n_surfaces),
                   n_regions=int(rt.n_regions), **measures(full, res, states))  # fmt: skip
        if main:
            row["crossings"] = crossings_per_period(model, cross_omegas)
            row["frc"] = frc_record(res, states)
        if key is not None and key in done:  # a main ROM is measured all the same
            row["same_as"] = done[key]["variant"]
        elif key is not None:
            done[key] = row
    except Exception as exc:  # a ROM that fails to build or to sweep is a result too
        row["error"] = f"{type(exc).__name__}: {exc}"[:400]
    return row


#: what a duplicate's row does not copy from the row measured
_OWN_KEYS = ("variant", "rules", "kind", "warnings", "build_seconds", "crossings", "frc", "same_as")


def frc_record(res, states) -> dict:
    return {
        "omega": res.omega.round(6).tolist(),
        "period": res.period.tolist(),
        **{f"A_{st}": [float(f"{a:.6g}") for a in amplitude(res, st)] for st in states},
    }


def representative_omegas(full, grid: str) -> list[float]:
    """The full model's resonance on Ω₁ and the grid points nearest 1/4 and 3/4 of the range."""
    om = parse_grid(grid)
    A = np.where(full.period == 1, amplitude(full, "x1"), -np.inf)
    picks = [float(full.omega[int(np.argmax(A))])]
    for frac in (0.25, 0.75):
        picks.append(float(om[int(np.argmin(np.abs(om - (om[0] + frac * (om[-1] - om[0])))))]))
    return sorted(set(round(p, 6) for p in picks))


def progress(name: str, eps: float, row: dict, full_seconds: float) -> None:
    if "error" in row:
        print(f"  {name:9s} ε={eps:<6g} {row['variant']:28s} FAILED: {row['error']}", flush=True)
        return
    same = f" (same as {row['same_as']})" if row.get("same_as") else ""
    cross = f"; crossings/period {row['crossings']}" if "crossings" in row else ""
    print(
        f"  {name:9s} ε={eps:<6g} {row['variant']:28s} max E = {row['x1']['E'] / eps:6.3f} ε "
        f"(old {row['x1']['E_old'] / eps:.3f} ε); sweep {row['seconds']:.2f} s, full/ROM "
        f"{full_seconds / row['seconds']:.2f}×{cross}{same}",
        flush=True,
    )


# -- one model ------------------------------------------------------------------------------------
def run_model(name: str, case: Case, eps_values, quick: bool) -> dict:
    grid = case.quick_grid if quick else case.grid
    out: dict = {"grid": grid, "states": list(case.states), "per_eps": {}}
    cross_omegas: list[float] | None = None
    for eps in eps_values:
        t_model = time.perf_counter()
        system = case.build(float(eps))
        full_model = build_model(system, "full")
        full, first, best, n = timed_sweep(full_model, grid, repeat=True)
        if cross_omegas is None:
            cross_omegas = representative_omegas(full, grid)
            out["crossing_omegas"] = cross_omegas
        full_row = {"variant": "full", "first_seconds": first, "seconds": best, "n_timed": n,
                    "n_omega1": int(np.count_nonzero(full.period == 1)), "n_omega": int(full.omega.size),
                    "crossings": crossings_per_period(full_model, cross_omegas), "frc": frc_record(full, case.states)}  # fmt: skip
        print(f"{name} ε={eps:g}: full sweep {best:.2f} s ({full_row['n_omega1']}/{full_row['n_omega']} period 1), "
              f"{system.n_fast} fast variables; crossings/period {full_row['crossings']}", flush=True)  # fmt: skip
        rows = []
        done: dict = {}  # composition key -> the row measured

        def add(variant, main: bool, kind: str) -> dict:
            row = measure(system, variant, grid, full, case.states, cross_omegas, main, done)
            row["kind"] = kind
            rows.append(row)
            progress(name, eps, row, best)
            return row

        for v in MAIN:
            add(v, True, "uniform" if v in UNIFORM else v)
        for rules in rule_lists(system.n_fast, case.lists, quick):
            add(rules, False, "list")
        for rules in label_rules(system, quick):
            add(rules, False, "label")
        best_row = best_list(rows)
        if best_row is not None and best_row["kind"] == "list":  # time it and count its crossings too
            again = measure(system, tuple(best_row["rules"]), grid, full, case.states, cross_omegas, True, {})
            for k in ("seconds", "n_timed", "crossings", "frc"):
                if k in again:
                    best_row[k] = again[k]
            best_row["seconds"] = min(best_row["seconds"], best_row["first_seconds"])
            progress(name, eps, best_row, best)
        out["per_eps"][f"{eps:g}"] = {"full": full_row, "roms": rows,
                                      "model_seconds": time.perf_counter() - t_model}  # fmt: skip
    return out


def best_list(rows: list[dict]) -> dict | None:
    """The lattice list (uniform included) with the least E of x1; ties: the first."""
    cands = [r for r in rows if r["kind"] in ("uniform", "list") and "error" not in r]
    return min(cands, key=lambda r: r["x1"]["E"]) if cands else None


def best_label(rows: list[dict]) -> dict | None:
    cands = [r for r in rows if r["kind"] == "label" and "error" not in r]
    return min(cands, key=lambda r: r["x1"]["E"]) if cands else None


# -- summary and output ---------------------------------------------------------------------------
def summarise(results: dict) -> list[dict]:
    """Per model and ε: the errors of the main ROMs, the best list and label, the ratios and verdicts."""
    summary = []
    for name, res in results.items():
        for e, block in res["per_eps"].items():
            eps = float(e)
            by = {r["variant"]: r for r in block["roms"]}

            def E(row, st="x1"):
                return row[st]["E"] if row is not None and "error" not in row else float("nan")

            bl, lab = best_list(block["roms"]), best_label(block["roms"])
            auto, disc = by.get("auto"), by.get("discontinuous")
            r_best, r_disc = E(auto) / E(bl), E(auto) / E(disc)
            lists = [r for r in block["roms"] if r["kind"] in ("uniform", "list")]
            summary.append(
                {
                    "model": name,
                    "eps": eps,
                    "E_over_eps": {v: E(by.get(v)) / eps for v in MAIN},
                    "best_list": bl["variant"] if bl else None,
                    "best_list_E_over_eps": E(bl) / eps,
                    "best_label": lab["variant"] if lab else None,
                    "best_label_E_over_eps": E(lab) / eps,
                    "auto_over_best": r_best,
                    "auto_over_best_pass": bool(r_best <= TARGET_BEST),
                    "auto_over_disc": r_disc,
                    "auto_over_disc_pass": bool(r_disc <= TARGET_DISC),
                    "n_lists": len(lists),
                    "n_lists_distinct": sum(1 for r in lists if not r.get("same_as")),
                    "worst_list": max(lists, key=lambda r: E(r))["variant"] if lists else None,
                    "worst_list_E_over_eps": max(E(r) for r in lists) / eps if lists else float("nan"),
                    "failed": [r["variant"] for r in block["roms"] if "error" in r],
                }
            )
    for name in results:  # the slope of log E against log ε (1: E falls like ε; 2: like ε²)
        ss = sorted((s for s in summary if s["model"] == name), key=lambda s: s["eps"])
        eps = [s["eps"] for s in ss]
        slopes = {}
        for v, get in (("auto", lambda s: s["E_over_eps"]["auto"]),
                       ("discontinuous", lambda s: s["E_over_eps"]["discontinuous"]),
                       ("best list", lambda s: s["best_list_E_over_eps"])):  # fmt: skip
            E = [get(s) * s["eps"] for s in ss]
            ok = len(eps) > 1 and all(np.isfinite(E)) and min(E) > 0
            slopes[v] = log_slope(eps, E) if ok else float("nan")
        for s in ss:
            s["slope_in_eps"] = slopes
    return summary


def _f(x: float, spec: str = ".3f") -> str:
    return "—" if x is None or not np.isfinite(x) else format(x, spec)


def _e(x: float | None) -> str:
    """E/ε for the tables: two decimals, two significant digits below 0.1 (auto's errors are small)."""
    if x is None or not np.isfinite(x):
        return "—"
    return f"{x:.2g}" if abs(x) < 0.1 else f"{x:.2f}"


def markdown(results: dict, summary: list[dict], meta: dict) -> str:
    eps_list = sorted({s["eps"] for s in summary})
    eps_txt = ", ".join(f"{e:g}" for e in eps_list)
    L = ["# Compositions of the hinge ROMs against the full model (issue 21, items 2 and 3)", ""]
    L += [
        f"max E / ε at ε = {eps_txt}; E = max over Ω₁ of |A_rom − A_full| / max over Ω₁ of A_full, Ω₁ the "
        "frequencies where the full model is period 1, A = (max − min)/2 of x1. Best list: the least E among "
        "the lattice lists over {min, max, far-field} (uniform ones included) at that ε.",
        "",
        "## Accuracy",
        "",
        "| model | discontinuous | auto | critical | min | max | far-field | best list (rules) | best label | "
        "slope of log E in log ε: auto, disc., best list |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for name in results:
        ss = [s for s in summary if s["model"] == name]
        cells = [", ".join(_e(s["E_over_eps"][v]) for s in ss) for v in MAIN]
        bl = ", ".join(f"{_e(s['best_list_E_over_eps'])} ({s['best_list']})" for s in ss)
        lab = ", ".join(f"{_e(s['best_label_E_over_eps'])} ({s['best_label']})" for s in ss)
        sl = ", ".join(_f(ss[0]["slope_in_eps"][v], ".2f") for v in ("auto", "discontinuous", "best list"))
        L.append(f"| {name} | " + " | ".join(cells) + f" | {bl} | {lab} | {sl} |")
    L += [
        "",
        "## Targets: auto / best list ≤ 1.25, auto / discontinuous ≤ 1.5",
        "",
        "| model | ε | auto E/ε | best list E/ε | best list | auto / best | | discontinuous E/ε | auto / disc. | "
        "| lists (distinct) | worst list E/ε |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for s in summary:
        L.append(
            f"| {s['model']} | {s['eps']:g} | {_f(s['E_over_eps']['auto'])} | {_f(s['best_list_E_over_eps'])} | "
            f"{s['best_list']} | {_f(s['auto_over_best'], '.2f')} | {'pass' if s['auto_over_best_pass'] else 'FAIL'} | "
            f"{_f(s['E_over_eps']['discontinuous'])} | {_f(s['auto_over_disc'], '.2f')} | "
            f"{'pass' if s['auto_over_disc_pass'] else 'FAIL'} | {s['n_lists']} ({s['n_lists_distinct']}) | "
            f"{_f(s['worst_list_E_over_eps'])} ({s['worst_list']}) |"
        )
    failed = [(s["model"], s["eps"], v) for s in summary for v in s["failed"]]
    if failed:
        L += ["", "Failed ROMs: " + "; ".join(f"{m} ε = {e:g}: {v}" for m, e, v in failed)]
    L += ["", "## Other outputs and the old measure", ""]
    L += [
        "Old measure (hinge_study.peak_errors per pair: away from bifurcations of either FRC, normalised by the "
        "full model's peak over the grid), max E / ε at each ε; and, for the full car, pitch x3 and roll x5 "
        "(new measure):",
        "",
        "| model | output | measure | discontinuous | auto | min | max | far-field | best list |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for name, res in results.items():
        for st in res["states"]:
            for meas in ("E_old",) if st == "x1" else ("E", "E_old"):
                cells = []
                for v in ("discontinuous", "auto", "min", "max", "far-field", None):
                    vals = []
                    for e, block in res["per_eps"].items():
                        rows = block["roms"]
                        r = best_list(rows) if v is None else next((x for x in rows if x["variant"] == v), None)
                        val = r[st][meas] if r and "error" not in r else None
                        vals.append(_e(val / float(e)) if val is not None else "—")
                    cells.append(", ".join(vals))
                L.append(f"| {name} | {st} | {'old' if meas == 'E_old' else 'new'} | " + " | ".join(cells) + " |")
    L += [
        "",
        "## Cost: sweep time and crossings per period",
        "",
        "Sweep wall time at each ε (best of 3 under 5 s), the ratio full sweep / ROM sweep (≥ 1: the ROM is at "
        f"least as fast) and crossings per period at the Ω given, at ε = {eps_list[len(eps_list) // 2]:g}.",
        "",
        "| model | model variant | sweep [s] | full / ROM | crossings per period (Ω: n) | surfaces | regions |",
        "|---|---|---|---|---|---|---|",
    ]
    e_mid = f"{eps_list[len(eps_list) // 2]:g}"
    for name, res in results.items():
        blocks = res["per_eps"]
        full_t = ", ".join(f"{b['full']['seconds']:.2f}" for b in blocks.values())
        cr = blocks[e_mid]["full"]["crossings"]
        L.append(f"| {name} | full | {full_t} | 1 | {', '.join(f'{k}: {v:g}' for k, v in cr.items())} | | |")
        for v in MAIN + (None,):
            per = []
            for b in blocks.values():
                r = best_list(b["roms"]) if v is None else next(x for x in b["roms"] if x["variant"] == v)
                per.append((b["full"]["seconds"], r))
            rm = next(r for e, r in zip(blocks, (p[1] for p in per)) if e == e_mid)
            if any("error" in r for _, r in per):
                L.append(f"| {name} | {v or 'best list'} | failed | | | | |")
                continue
            secs = ", ".join(f"{r['seconds']:.2f}" for _, r in per)
            ratio = ", ".join(f"{tf / r['seconds']:.2f}" for tf, r in per)
            cr = rm.get("crossings", {})
            label = v if v else f"best list ({rm['variant']})"
            L.append(
                f"| {name} | {label} | {secs} | {ratio} | {', '.join(f'{k}: {x:g}' for k, x in cr.items())} | "
                f"{rm['n_surfaces']} | {rm['n_regions']} |"
            )
    L += ["", "## Notes", ""]
    L += [f"* {n}" for n in meta["notes"]]
    return "\n".join(L) + "\n"


def plot(results: dict, summary: list[dict], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    names = list(results)
    cols = min(3, len(names))
    rows = (len(names) + cols - 1) // cols
    fig, axes = plt.subplots(rows, cols, figsize=(4.6 * cols, 3.8 * rows), squeeze=False)
    for ax, name in zip(axes.flat, names):
        ss = sorted((s for s in summary if s["model"] == name), key=lambda s: s["eps"])
        e = [s["eps"] for s in ss]
        for v, style in (("min", "C4:"), ("max", "C5:"), ("far-field", "C6:")):
            ax.plot(e, [s["E_over_eps"][v] for s in ss], style, lw=1, marker=".", label=v)
        ax.plot(e, [s["E_over_eps"]["discontinuous"] for s in ss], "C1s--", label="discontinuous")
        ax.plot(e, [s["best_list_E_over_eps"] for s in ss], "C2^-", label="best list")
        ax.plot(e, [s["E_over_eps"]["auto"] for s in ss], "C0o-", lw=2, label="auto")
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.set_title(name)
        ax.set_xlabel("ε")
        ax.set_ylabel("max E / ε (x1)")
        ax.grid(True, which="both", alpha=0.3)
    spare = list(axes.flat)[len(names) :]
    for ax in spare:
        ax.axis("off")
    handles, labels = axes.flat[0].get_legend_handles_labels()
    if spare:  # the legend in the first empty panel, where it hides nothing
        spare[0].legend(handles, labels, loc="center", fontsize=9)
    else:
        axes.flat[0].legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def _jsonable(x):
    if isinstance(x, dict):
        return {str(k): _jsonable(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_jsonable(v) for v in x]
    if isinstance(x, (np.floating, float)):
        return None if not np.isfinite(x) else float(x)
    if isinstance(x, np.integer):
        return int(x)
    return x


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="coarse grids, one ε, a few lists and labels")
    ap.add_argument("--only", help="comma-separated models (default: all): " + ", ".join(CASES))
    ap.add_argument(
        "--render", action="store_true", help="rewrite the .md and .png from the .json of a run (no sweeps)"
    )
    args = ap.parse_args()
    stem = ("compositions_quick" if args.quick else "compositions") + ("_partial" if args.only else "")
    if args.render:
        data = json.loads((HERE / "results" / f"{stem}.json").read_text())
        write(data["models"], data["meta"], stem, json_too=False)
        return
    names = args.only.split(",") if args.only else list(CASES)
    eps_values = QUICK_EPS if args.quick else EPS
    t_start, load0 = time.perf_counter(), os.getloadavg()[0]
    results = {}
    with single_blas():
        # the kernel loaded and every kind of model touched once before anything is timed
        warm = half_car(0.01)
        for v in ("full",) + MAIN:
            sweep(build_model(warm, v), [1.0], SweepOptions(periods=1, record=1), progress=False)
        for name in names:
            t0 = time.perf_counter()
            results[name] = run_model(name, CASES[name], eps_values, args.quick)
            results[name]["seconds"] = time.perf_counter() - t0
            print(f"{name}: {results[name]['seconds']:.0f} s", flush=True)
    total = time.perf_counter() - t_start
    notes = [
        "Grids (sweep-up, 60 + 4 periods): " + "; ".join(f"{n}: {r['grid']}" for n, r in results.items()) + ".",
        "Lists: all 3^f lists over {min, max, far-field} where 3^f ≤ 81 (half car, chain-2, chain-2-3b: f = 4; clearance, "
        "bump stop: f = 2); chain-3-4b (f = 6): the 9 lists that repeat one (deflection, relative velocity) pair per "
        "wheel; full car (f = 8): the uniform ones only (so the best list there is among those, and on chain-3-4b "
        "among its 9). Labels: every region that occurs, as a uniform rule. Lists with identical compositions are "
        "measured once (same_as in the JSON; the uniform ones are swept even so); 'lists (distinct)' counts the "
        "uniform ones too.",
        "chain-2 is chain(ε, n_elements=2) (2 bodies on 2 wheels, a bilinear damper at each): every wheel is "
        "forced in phase, so the bodies move together and x1 is the quarter car's; chain-2-3b is chain(ε, "
        "n_elements=2, n_slow=3, n_fast=2) and chain-3-4b chain(ε, n_elements=3, n_slow=4, n_fast=3) (one body more "
        "than wheels: no such symmetry, two resonances on the grid).",
        f"Crossings: PeriodMap from rest, {CROSS_PERIODS} periods, the crossings logged over the last "
        f"{CROSS_LOGGED} periods divided by {CROSS_LOGGED}, at Ω = "
        + "; ".join(f"{n}: {', '.join(f'{o:g}' for o in r['crossing_omegas'])}" for n, r in results.items())
        + ".",  # fmt: skip
        "Timing: best of 3 sweeps for the full model and the main ROMs when one takes under 5 s, else one sweep; "
        "other lists and labels one sweep (the first, which builds a keyed ROM's regions as it goes).",
        f"Total run time {total:.0f} s; {platform.machine()}, {os.cpu_count()} cores, Python "
        f"{platform.python_version()}; load average {load0:.2f} at the start, {os.getloadavg()[0]:.2f} at the end "
        "(1 min; the machine is shared).",
    ]
    meta = {"quick": args.quick, "eps": list(eps_values), "total_seconds": total, "notes": notes,
            "targets": {"auto_over_best": TARGET_BEST, "auto_over_disc": TARGET_DISC}}  # fmt: skip
    write(results, meta, stem)


def write(results: dict, meta: dict, stem: str, json_too: bool = True) -> None:
    """The summary, then ``results/<stem>.json`` (compact: one line), ``.md`` and ``.png``."""
    summary = summarise(results)
    res_dir = HERE / "results"
    res_dir.mkdir(exist_ok=True)
    if json_too:
        data = _jsonable({"meta": meta, "summary": summary, "models": results})
        (res_dir / f"{stem}.json").write_text(json.dumps(data, separators=(",", ":")) + "\n")
    md = markdown(results, summary, meta)
    (res_dir / f"{stem}.md").write_text(md)
    plot(results, summary, res_dir / f"{stem}.png")
    print(md)


if __name__ == "__main__":
    main()
