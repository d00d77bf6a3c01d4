"""The full car (issue 13): FRCs of the full model and of the ROMs that build for it, their cost,
and a 20-point design study over the damper ratios.

The full car (:func:`pwlreduce.models.vehicles.full_car`: heave, pitch, roll, four wheels, four
bilinear dampers, 16 regions) has these ROMs: ``critical`` (the exact critical manifold, order 0,
a max–min lattice: 256 regions on 4 surfaces), ``discontinuous`` (order 1, Filippov) and the
order-1 continuous lattice ROMs ``auto``, ``min`` and ``max`` (the body couples the four dampers
at O(ε): up to 16 distinct pieces per fast variable, 488–620 surfaces, lattice factors evaluated
from the sides and regions built when a trajectory first enters them).

``frc``: sweep-up FRCs (60 + 4 periods) on Ω = 0.3 … 3.0, step 0.01 (the body's heave, pitch and
roll resonances at Ω ≈ 1.0–1.3; the wheel hop is at Ω ≈ 1/ε, outside), at ε = 0.025, 0.05, 0.1
(0.1 is the model's default); the peak-normalised amplitude error E = |u − ũ| / max u away from
bifurcations (:func:`pwlreduce.studies.measures.peak_errors`) of heave x1, pitch x3 and roll x5; the
wall times (best of 3, ``bench/_timing.best_of``; of 1 for the continuous ROMs, whose sweeps take
minutes): the sweep of the 271 frequencies (more than a model caches runtime forms for, so it
includes the per-Ω set-up; the continuous ROMs' regions are those the first sweep met), a repeated
sweep of 28 frequencies with cached runtime forms (the integration alone; a continuous ROM keeps
8 runtime forms, so it pays the set-up there too) and building each model, with the ROMs'
speed-ups over the full model in the same run; the first sweep (regions built on the way) is in
the JSON (``t_first``).

``study``: front and rear rebound/compression ratios ζ⁺/ζ⁻ on a 5 × 4 grid (ζ⁻ = 0.1 held),
Ω = 0.3 … 3.0 step 0.02, variants critical, discontinuous and min, through
:func:`pwlreduce.studies.run_study` with 2 worker processes; per point the largest error away from
bifurcations (:func:`pwlreduce.studies.measures.study_peak_errors`, on the maximum of x1 that the study
records) and the speed-up time_full / time_rom (the study's time_rom includes building the ROM);
then the same study with ``--variant critical`` from the command line in a fresh process.

Writes ``bench/results/fullcar.md``, ``fullcar.json`` and ``fullcar.png``.

    .venv/bin/python bench/bench_fullcar.py            # everything, ~30 min on 2 cores
    .venv/bin/python bench/bench_fullcar.py --quick    # coarse grids, one ε, no CLI run
    .venv/bin/python bench/bench_fullcar.py --cli-only # the study from the command line, critical and auto
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent / "src"))
sys.path.insert(0, str(HERE))

from _timing import best_of  # noqa: E402

from pwlreduce._util import single_blas  # noqa: E402
from pwlreduce.files.frc_file import result_column  # noqa: E402
from pwlreduce.frc import SweepOptions, sweep  # noqa: E402
from pwlreduce.models.vehicles import VEHICLE_EPS, full_car  # noqa: E402
from pwlreduce.reduction import build_model  # noqa: E402
from pwlreduce.runtime import RuntimeCache  # noqa: E402
from pwlreduce.studies import StudySpec, parse_range, run_study  # noqa: E402
from pwlreduce.studies.measures import amplitude, log_slope, peak_errors, study_peak_errors  # noqa: E402

VARIANTS = ("critical", "discontinuous")
#: the order-1 continuous lattice ROMs (FRCs only: their sweeps take minutes)
CONTINUOUS = ("auto", "min", "max")
ROMS = VARIANTS + CONTINUOUS
#: the variants of the design study (min: the fastest continuous ROM of the full car)
STUDY_VARIANTS = VARIANTS + ("min",)
STATES = {"x1": "heave", "x3": "pitch", "x5": "roll"}
EPS = (0.025, 0.05, VEHICLE_EPS)
GRID = "0.3:3.0:0.01"
#: a grid of ≤ RuntimeCache.size frequencies: repeated sweeps reuse the runtime forms
WARM_GRID = "0.3:3.0:0.1"
STUDY_GRID = ("zeta_f_plus/zeta_f_minus=1.5:4.5:5", "zeta_r_plus/zeta_r_minus=1.5:4.5:4")
STUDY_OMEGA = "0.3:3.0:0.02"
QUICK = {"grid": "0.3:3.0:0.1", "eps": (VEHICLE_EPS,), "study_omega": "0.3:3.0:0.1"}
OPTS = SweepOptions(periods=60, record=4, direction="up")


def _timed(fn):
    t0 = time.perf_counter()
    out = fn()
    return out, time.perf_counter() - t0


def warm_up() -> None:
    """Load the kernel and touch every model kind once (one frequency, one period) before timing."""
    system = full_car(VEHICLE_EPS, v=21.0)
    for v in ("full",) + ROMS:
        sweep(build_model(system, v), [1.0], SweepOptions(periods=1, record=1), progress=False)


def frc_run(eps_values, grid: str, repeat: int = 3) -> tuple[list[dict], dict]:
    """FRCs, errors and wall times at each ε; returns (rows, frcs[(eps, model)])."""
    rows, frcs = [], {}
    warm_up()
    for eps in eps_values:
        system = full_car(eps)
        res, t = {}, {}
        for v in ("full",) + ROMS:
            model, t_build = _timed(lambda v=v: build_model(system, v))
            res[v], t_first = _timed(lambda m=model: sweep(m, grid, OPTS, progress=False))
            # the fine grid holds more frequencies than a model caches runtime forms: every sweep
            # of it pays the per-Ω set-up again; the coarse one stays cached (integration only)
            k = 1 if v in CONTINUOUS else repeat
            t_best = best_of(lambda m=model: sweep(m, grid, OPTS, progress=False), k, warmup=False)
            t_warm = best_of(lambda m=model: sweep(m, WARM_GRID, OPTS, progress=False), k, warmup=True)
            rt = model.runtime(float(res[v].omega[0]))
            t[v] = {"build": t_build, "first": t_first, "best": t_best, "warm": t_warm, "surfaces": rt.n_surfaces,
                    "regions": rt.n_regions}  # fmt: skip
            frcs[(eps, v)] = res[v]
        errs = {}
        for st in STATES:
            E, ok = peak_errors(
                amplitude(res["full"], st),
                [amplitude(res[v], st) for v in ROMS],
                res["full"].period,
                [res[v].period for v in ROMS],
            )
            errs[st] = (E, ok)
        # the same on the maximum of x1 (what a study records), and over every frequency
        means = {v: 0.5 * (result_column(res[v], "x1_max") + result_column(res[v], "x1_min")) for v in res}
        peak = float(np.max(amplitude(res["full"], "x1")))
        E_max, ok_max = peak_errors(
            result_column(res["full"], "x1_max"),
            [result_column(res[v], "x1_max") for v in ROMS],
            res["full"].period,
            [res[v].period for v in ROMS],
        )
        for k, v in enumerate(ROMS):
            row = {"eps": float(eps), "variant": v, "n_freq": int(len(res["full"].omega))}
            for st, (E, ok) in errs.items():
                row[f"max_E_{st}"] = float(np.max(E[k][ok])) if ok.any() else float("nan")
                row[f"median_E_{st}"] = float(np.median(E[k][ok])) if ok.any() else float("nan")
                row[f"n_used_{st}"] = int(ok.sum())
            row["max_E_x1_all"] = float(np.max(errs["x1"][0][k]))
            # the mean offset of x1 (the asymmetric dampers' jacking), its error relative to the amplitude's peak
            row["max_E_x1mean"] = float(np.max(np.abs(means[v] - means["full"])[errs["x1"][1]]) / peak)
            row["max_E_x1max"] = float(np.max(E_max[k][ok_max])) if ok_max.any() else float("nan")
            row["omega_worst_x1"] = float(res["full"].omega[np.flatnonzero(errs["x1"][1])[np.argmax(
                errs["x1"][0][k][errs["x1"][1]])]]) if errs["x1"][1].any() else float("nan")  # fmt: skip
            for key in ("build", "first", "best", "warm"):
                row[f"t_{key}"] = t[v][key]
                row[f"t_full_{key}"] = t["full"][key]
                row[f"speedup_{key}"] = t["full"][key] / t[v][key]
            row["speedup_with_build"] = (t["full"]["build"] + t["full"]["best"]) / (t[v]["build"] + t[v]["best"])
            row["n_surfaces"], row["n_regions"] = t[v]["surfaces"], t[v]["regions"]
            row["full_regions"] = t["full"]["regions"]
            rows.append(row)
            print(
                f"ε={eps:<6g} {v:13s} max E(x1) = {row['max_E_x1']:.3f} ({row['max_E_x1'] / eps:.2f} ε) at "
                f"Ω = {row['omega_worst_x1']:.2f}, median {row['median_E_x1']:.3f}; x3 {row['max_E_x3']:.3f}, "
                f"x5 {row['max_E_x5']:.3f}, mean of x1 {row['max_E_x1mean']:.3f} ({row['n_used_x1']}/{row['n_freq']} frequencies); sweep best "
                f"{row['t_best']:.3f} s vs full {row['t_full_best']:.3f} s ({row['speedup_best']:.2f}×), cached "
                f"{row['t_warm']:.4f} vs {row['t_full_warm']:.4f} s ({row['speedup_warm']:.2f}×), build "
                f"{row['t_build']:.2f} s; "
                f"{row['n_surfaces']} surfaces, {row['n_regions']} regions",
                flush=True,
            )
    return rows, frcs


def study_spec(omega: str, variants=STUDY_VARIANTS) -> StudySpec:
    return StudySpec(
        grid=STUDY_GRID, omega=tuple(parse_range(omega)), variants=tuple(variants), model="full-car",
        sweep={"periods": 60, "record": 4, "direction": "up"},
    )  # fmt: skip


def study_run(omega: str, workers: int = 2) -> dict:
    """The 20-point study in this process (2 worker processes); per-point errors and speed-ups."""
    spec = study_spec(omega)
    ds, wall = _timed(lambda: run_study(spec, None, workers=workers, progress=False))
    errs = study_peak_errors(ds)
    fr = ds["zeta_f_plus_over_zeta_f_minus"].values
    rr = ds["zeta_r_plus_over_zeta_r_minus"].values
    points = []
    for i, j in np.ndindex(*spec.shape):
        p = {"front_ratio": float(fr[i]), "rear_ratio": float(rr[j]), "status": str(ds["status"].values[i, j]),
             "error": str(ds["error"].values[i, j]), "time_full": float(ds["time_full"].values[i, j]),
             "n_used": int(errs["n_used"][i, j])}  # fmt: skip
        for k, v in enumerate(spec.variants):
            p[f"max_E_{v}"] = float(errs[v][i, j])
            p[f"time_{v}"] = float(ds["time_rom"].values[i, j, k])
            p[f"speedup_{v}"] = p["time_full"] / p[f"time_{v}"]
        points.append(p)
    n_ok = int(ds.attrs["n_ok"])
    print(f"study: {n_ok}/{spec.n_points} points ok in {wall:.1f} s with {workers} workers", flush=True)
    for p in points:
        print(
            f"  ζf⁺/ζf⁻ = {p['front_ratio']:<5g} ζr⁺/ζr⁻ = {p['rear_ratio']:<5g} "
            + "; ".join(f"{v}: max E {p[f'max_E_{v}']:.3f}, speed-up {p[f'speedup_{v}']:.2f}×" for v in spec.variants)
            + (f"  [{p['status']}: {p['error']}]" if p["status"] != "ok" else ""),
            flush=True,
        )
    return {"wall_s": wall, "workers": workers, "n_ok": n_ok, "n_points": spec.n_points, "points": points,
            "omega": omega, "grid": list(STUDY_GRID), "variants": list(spec.variants)}  # fmt: skip


def cli_run(omega: str, variant: str = "critical") -> dict:
    """``pwlreduce study full-car ... --variant VARIANT --workers 2`` in a fresh process."""
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "fullcar.nc"
        cmd = [sys.executable, "-m", "pwlreduce", "study", "full-car"]
        for g in STUDY_GRID:
            cmd += ["--grid", g]
        cmd += ["--omega", omega, "--variant", variant, "--workers", "2", "--out", str(out), "--no-progress"]
        env = dict(os.environ, PYTHONPATH=str(HERE.parent / "src"))
        t0 = time.perf_counter()
        proc = subprocess.run(cmd, env=env, capture_output=True, text=True, check=False)
        wall = time.perf_counter() - t0
    shown = "pwlreduce " + " ".join(cmd[3:-3]) + " --out fullcar.nc"
    print(f"CLI: {shown}\n  wall {wall:.1f} s (fresh process), exit {proc.returncode}\n  {proc.stdout.strip()}",
          flush=True)  # fmt: skip
    return {"command": shown, "wall_s": wall, "returncode": proc.returncode, "stdout": proc.stdout,
            "stderr": proc.stderr[-2000:]}  # fmt: skip


def plot(frcs: dict, rows: list[dict], study: dict, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(2, 3, figsize=(16, 8.5))
    eps0 = max(r["eps"] for r in rows)
    styles = {"full": ("k", "-"), "critical": ("C3", ":"), "discontinuous": ("C0", "--"), "auto": ("C1", "-."),
              "min": ("C2", (0, (3, 1, 1, 1))), "max": ("C4", (0, (5, 2)))}  # fmt: skip
    for ax, (st, label) in zip(axes[0], STATES.items()):
        for v, (c, ls) in styles.items():
            r = frcs[(eps0, v)]
            ax.plot(r.omega, amplitude(r, st), color=c, ls=ls, lw=1.3, label=v)
        ax.set_title(f"full car, ε = {eps0:g}: amplitude of {st} ({label})")
        ax.set_xlabel("Ω")
        ax.legend()
    ax = axes[1, 0]
    eps = sorted({r["eps"] for r in rows})
    for st, c in zip(STATES, ("C0", "C1", "C2")):
        pts = [next(r[f"max_E_{st}"] for r in rows if r["eps"] == e and r["variant"] == "discontinuous") for e in eps]
        ax.loglog(eps, pts, "o-", color=c, label=f"discontinuous, amplitude of {st}")
    pts = [next(r["max_E_x1mean"] for r in rows if r["eps"] == e and r["variant"] == "discontinuous") for e in eps]
    ax.loglog(eps, pts, "^--", color="C4", label="discontinuous, mean of x1")
    for v, mk in zip(CONTINUOUS, ("v", "D", "s")):
        pts = [next(r["max_E_x1"] for r in rows if r["eps"] == e and r["variant"] == v) for e in eps]
        ax.loglog(eps, pts, mk + "-.", color=styles[v][0], mfc="none", label=f"{v}, amplitude of x1")
    pts = [next(r["max_E_x1"] for r in rows if r["eps"] == e and r["variant"] == "critical") for e in eps]
    ax.loglog(eps, pts, "ks:", label="critical, every output (no response)")
    if len(eps) > 1:
        ax.loglog(eps, eps, "k:", lw=0.8, label="ε")
    ax.set_xlabel("ε")
    ax.set_ylabel("max E away from bifurcations")
    ax.legend(fontsize=8)
    ax.set_title("error against ε")
    pts = study["points"]
    fr = sorted({p["front_ratio"] for p in pts})
    rr = sorted({p["rear_ratio"] for p in pts})

    def grid_of(key):
        g = np.full((len(fr), len(rr)), np.nan)
        for p in pts:
            g[fr.index(p["front_ratio"]), rr.index(p["rear_ratio"])] = p[key]
        return g

    for ax, key, title in ((axes[1, 1], "max_E_discontinuous", "discontinuous ROM: max E on max x1 (study)"),
                           (axes[1, 2], "speedup_discontinuous", "discontinuous ROM: time_full / time_rom (study)")):  # fmt: skip
        g = grid_of(key)
        hf, hr = 0.5 * (fr[1] - fr[0]) if len(fr) > 1 else 0.5, 0.5 * (rr[1] - rr[0]) if len(rr) > 1 else 0.5
        im = ax.imshow(g.T, origin="lower", aspect="auto", cmap="viridis",
                       extent=(fr[0] - hf, fr[-1] + hf, rr[0] - hr, rr[-1] + hr))  # fmt: skip
        for i, a in enumerate(fr):
            for j, b in enumerate(rr):
                ax.text(a, b, f"{g[i, j]:.3f}" if "E" in key else f"{g[i, j]:.2f}", ha="center", va="center",
                        color="w", fontsize=8)  # fmt: skip
        fig.colorbar(im, ax=ax)
        ax.set_xlabel("front ζ⁺/ζ⁻")
        ax.set_ylabel("rear ζ⁺/ζ⁻")
        ax.set_title(title)
    fig.tight_layout()
    fig.savefig(path, dpi=110)


def write(out: dict, quick: bool) -> None:
    res = HERE / "results"
    res.mkdir(exist_ok=True)
    stem = "fullcar_quick" if quick else "fullcar"
    rows, study = out["rows"], out["study"]
    (res / f"{stem}.json").write_text(json.dumps({k: v for k, v in out.items() if k != "frcs"}, indent=1))
    eps = sorted({r["eps"] for r in rows})
    lines = [
        f"Full car (14 states, 4 bilinear dampers, 16 regions), sweep-up Ω = {out['grid']}, 60 + 4 periods; "
        f"E = |u − ũ| / max u away from bifurcations (pwlreduce.studies.measures), u = (max − min)/2.",
        "",
        "| ε | ROM | max E x1 (heave) | / ε | at Ω | median E x1 | max E x3 (pitch) | max E x5 (roll) | "
        "max E x1, every Ω | max E on max x1 | mean of x1: max error / max u | surfaces, regions |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        lines.append(
            f"| {r['eps']:g} | {r['variant']} | {r['max_E_x1']:.4f} | {r['max_E_x1'] / r['eps']:.2f} | "
            f"{r['omega_worst_x1']:.2f} | {r['median_E_x1']:.4f} | {r['max_E_x3']:.4f} | {r['max_E_x5']:.4f} | "
            f"{r['max_E_x1_all']:.4f} | {r['max_E_x1max']:.4f} | {r['max_E_x1mean']:.4f} | {r['n_surfaces']}, "
            f"{r['n_regions']} |"
        )
    if len(eps) > 1:
        out["slopes"] = {}
        for v in ROMS[1:]:
            d = [r for r in rows if r["variant"] == v]
            slopes = {st: log_slope([r["eps"] for r in d], [r[f"max_E_{st}"] for r in d]) for st in STATES}
            slopes["x1 mean"] = log_slope([r["eps"] for r in d], [r["max_E_x1mean"] for r in d])
            lines += ["", f"Slope of log max E against log ε, {v} ROM: "
                      + ", ".join(f"{st} {s:.2f}" for st, s in slopes.items()) + "."]  # fmt: skip
            out["slopes"][v] = slopes
    lines += [
        "",
        f"Wall times, best of 3 (bench/_timing.best_of; of 1 for {', '.join(CONTINUOUS)}), speed-up = full / ROM "
        "in the same run: a sweep of the "
        f"{rows[0]['n_freq']} frequencies ("
        + (
            f"more than the {RuntimeCache.size} runtime forms a model caches, so every sweep pays the per-Ω set-up: "
            "the cost a user sees"
            if rows[0]["n_freq"] > RuntimeCache.size
            else "cached after the first sweep"
        )
        + "), a repeated sweep of the 28 frequencies "
        f"{WARM_GRID} with the runtime forms cached (integration only), and building the model once:",
        "",
        f"| ε | ROM | sweep ({rows[0]['n_freq']} Ω) | full | speed-up | cached sweep (28 Ω) | full | speed-up | "
        "build | full | build + sweep: speed-up |",
        "|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        lines.append(
            f"| {r['eps']:g} | {r['variant']} | {r['t_best']:.3f} s | {r['t_full_best']:.3f} s | "
            f"{r['speedup_best']:.2f}× | {r['t_warm']:.4f} s | {r['t_full_warm']:.4f} s | {r['speedup_warm']:.2f}× | "
            f"{r['t_build']:.2f} s | {r['t_full_build']:.1e} s | {r['speedup_with_build']:.2f}× |"
        )
    pts = study["points"]
    sv = study["variants"]
    lines += [
        "",
        f"Design study: {' × '.join(study['grid'])} (ζ⁻ = 0.1 held), Ω = {study['omega']}, "
        f"{study['n_ok']}/{study['n_points']} points ok, wall time {study['wall_s']:.1f} s with "
        f"{study['workers']} workers (pwlreduce.studies.run_study). E on the maximum of x1 "
        "(pwlreduce.studies.measures.study_peak_errors); speed-up = time_full / time_rom (ROM build included).",
        "",
        "| front ζ⁺/ζ⁻ | rear ζ⁺/ζ⁻ | " + " | ".join(f"{v} max E | {v} speed-up" for v in sv) + " | full sweep |",
        "|---|---|" + "---|---|" * len(sv) + "---|",
    ]
    for p in pts:
        lines.append(
            f"| {p['front_ratio']:g} | {p['rear_ratio']:g} | "
            + " | ".join(f"{p[f'max_E_{v}']:.4f} | {p[f'speedup_{v}']:.2f}×" for v in sv)
            + f" | {p['time_full']:.2f} s |"
        )
    for v in sv:
        e = [p[f"max_E_{v}"] for p in pts]
        s = [p[f"speedup_{v}"] for p in pts]
        lines.append(f"\n{v}: max E over the grid {np.nanmax(e):.4f} (median {np.nanmedian(e):.4f}); speed-up "
                     f"median {np.nanmedian(s):.2f}× (range {np.nanmin(s):.2f}–{np.nanmax(s):.2f}×).")  # fmt: skip
    if out.get("cli"):
        c = out["cli"]
        lines += ["", f"Command line, fresh process: `{c['command']}`: {c['wall_s']:.1f} s (exit {c['returncode']})."]
    la = out["load"]
    lines += ["", f"{platform.machine()}, {os.cpu_count()} cores, Python {platform.python_version()}; load average "
              f"{la['start'][0]:.2f} at the start, {la['end'][0]:.2f} at the end (1 min; the machine is shared)."]  # fmt: skip
    (res / f"{stem}.md").write_text("\n".join(lines) + "\n")
    (res / f"{stem}.json").write_text(json.dumps({k: v for k, v in out.items() if k != "frcs"}, indent=1))
    plot(out["frcs"], rows, study, res / f"{stem}.png")
    print("\n".join(lines))


def cli_only(repeat: int) -> None:
    """The study from the command line with ``critical`` and ``auto`` (the default ROM), alternated."""
    load0 = os.getloadavg()
    runs: dict[str, list[dict]] = {"critical": [], "auto": []}
    for _ in range(repeat):
        for v in runs:
            runs[v].append(cli_run(STUDY_OMEGA, v))
    load1 = os.getloadavg()
    lines = [
        "# The 20-point full-car design study from the command line (bench/bench_fullcar.py --cli-only)",
        "",
        f"`.venv/bin/python bench/bench_fullcar.py --cli-only --repeat {repeat}`; each run a fresh process with 2 "
        f"workers (start-up, imports, kernel loading, the full model's and the ROM's sweeps at each point, the "
        f"netCDF); runs alternated; load average {load0[0]:.2f} at the start, {load1[0]:.2f} at the end "
        f"(1 min; {platform.machine()}, {os.cpu_count()} cores, Python {platform.python_version()}).",
        "",
        "| variant | command | wall time [s], best (all) | exit | summary |",
        "|---|---|---|---|---|",
    ]
    for v, rs in runs.items():
        best = min(r["wall_s"] for r in rs)
        summary = " ".join(rs[0]["stdout"].split())
        walls = ", ".join(f"{r['wall_s']:.1f}" for r in rs)
        lines.append(
            f"| {v} | `{rs[0]['command']}` | {best:.1f} ({walls}) | "
            f"{', '.join(str(r['returncode']) for r in rs)} | {summary} |"
        )
    text = "\n".join(lines) + "\n"
    print(text)
    res = HERE / "results"
    (res / "fullcar_cli.md").write_text(text)
    (res / "fullcar_cli.json").write_text(
        json.dumps({"runs": runs, "load": {"start": load0, "end": load1}}, indent=1, default=str)
    )


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="coarse grids, one ε, no command-line run")
    ap.add_argument(
        "--cli-only",
        action="store_true",
        help="only the 20-point study from the command line, with the critical and the default (auto) ROM, "
        "best of --repeat, alternated (writes results/fullcar_cli.md); issue 21 asks ≤ 60 s for auto",
    )
    ap.add_argument("--repeat", type=int, default=2, help="--cli-only: runs of each variant (default 2)")
    args = ap.parse_args()
    if args.cli_only:
        cli_only(args.repeat)
        return
    grid = QUICK["grid"] if args.quick else GRID
    out: dict = {"grid": grid, "load": {"start": os.getloadavg()}}
    with single_blas():
        out["rows"], out["frcs"] = frc_run(QUICK["eps"] if args.quick else EPS, grid)
    out["study"] = study_run(QUICK["study_omega"] if args.quick else STUDY_OMEGA)
    if not args.quick:
        out["cli"] = cli_run(STUDY_OMEGA)
    out["load"]["end"] = os.getloadavg()
    write(out, args.quick)


if __name__ == "__main__":
    main()
