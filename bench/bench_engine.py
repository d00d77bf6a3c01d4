"""Benchmark of the one exact engine (issue 11): the new code against today's two kernels and LSODA.

    .venv/bin/python bench/bench_engine.py [--baseline e398a61] [--lsoda-frequencies 2]

Acceptance of the issue: for each of the full stiffness model, the max ROM, the min ROM and the
full damping model (ε = 0.01), the 64-period run from rest at Ω = 1 and the 221-frequency sweep
(Ω = 0.4:2.6:0.01, 60 + 4 periods) are at least as fast as the faster of the baseline's two
kernels (``PeriodMap(rt).run`` and ``flow``; for the sweep, the baseline sweep).

Each side is timed by ``bench/_engine_probe.py`` in a fresh interpreter with its own ``src`` on
``PYTHONPATH`` (best of 5 for the 64-period runs, best of 3 for the sweeps, numba warmed up).  The
baseline's ``src`` is extracted with ``git archive`` (``_timing.version_src``; skipped, with a
message, when git is unavailable or fails).  A second table puts every reduced model beside its
full model (issue 26): the sweep, its ratio to the full model's in the same version, and the
engine's work per forcing period (events: crossings and grazings; steps: the kernel's look-ahead
tests) of the 64-period run and of the sweep.  LSODA
(``solve_ivp(method="LSODA", rtol=1e-10, atol=1e-12)`` with the analytic Jacobian, by the scipy
reference driver) is timed on the current checkout: the 64-period run once, the sweep estimated
from a few grid frequencies as in ``bench_frc.py``.  The "new" figure of the 64-period run is
``PeriodMap(rt).run(z0, 64, record=4)`` of the current checkout (its ``flow`` is in the JSON).

Writes ``bench/results/engine.md`` and ``bench/results/engine.json``.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import subprocess
import sys
from pathlib import Path

from _timing import version_src

HERE = Path(__file__).resolve().parent
REPO = HERE.parent


def ensure_baseline(commit: str) -> Path | None:
    """The baseline's ``src`` (:func:`_timing.version_src`: extracted with ``git archive``, its
    ahead-of-time kernel built), or None with the reason printed."""
    return version_src(commit)


def probe(src: Path, lsoda: int = 0) -> dict | None:
    env = dict(os.environ, PYTHONPATH=str(src))
    cmd = [sys.executable, str(HERE / "_engine_probe.py")] + (["--lsoda", str(lsoda)] if lsoda else [])
    proc = subprocess.run(cmd, env=env, capture_output=True, text=True, cwd=str(HERE))
    for line in proc.stderr.splitlines():
        if not line.startswith("[probe]") or "done" not in line:
            print(f"  {line}")
    if proc.returncode != 0:
        print(f"  probe against {src} failed (exit {proc.returncode})")
        return None
    return json.loads(proc.stdout.strip().splitlines()[-1])


def _fmt_s(v) -> str:
    if v is None:
        return "—"
    return f"{1e3 * v:.1f} ms" if v < 1 else f"{v:.2f} s"


def _ratio(a, b, fmt="{:.2f}") -> str:
    return fmt.format(a / b) if (a is not None and b) else "—"


def _min(*vals):
    vals = [v for v in vals if v is not None]
    return min(vals) if vals else None


#: the jobs compared: (name, the new code's figure, the baseline's candidates)
CASES = (
    # the end state of 64 periods: either kernel of the baseline could do it, the faster counts
    ("64 periods, end state", ("flow", "period_map_end"), ("flow", "period_map_end")),
    # the same run with the exact extrema of the last 4 periods (a period map with recording):
    # only the baseline's PeriodMap could do it
    ("64 periods + extrema of the last 4", ("period_map",), ("period_map",)),
    ("221-frequency sweep", ("sweep",), ("sweep",)),
)


def rows(new: dict, base: dict | None) -> list[dict]:
    out = []
    for name, nm in new["models"].items():
        bm = (base or {}).get("models", {}).get(name) or {}
        nm = nm or {}
        for case, new_keys, base_keys in CASES:
            t_new = _min(*(nm.get(k) for k in new_keys))
            faster = _min(*(bm.get(k) for k in base_keys))
            t_lsoda = nm.get("lsoda_sweep_estimate") if case.startswith("221") else nm.get("lsoda_64")
            out.append(
                dict(
                    model=name,
                    case=case,
                    new=t_new,
                    baseline_period_map=bm.get("period_map")
                    if "extrema" in case
                    else (bm.get("period_map_end") if "end" in case else bm.get("sweep")),
                    baseline_flow=bm.get("flow") if "end" in case else None,
                    faster_baseline=faster,
                    ratio_new_to_faster_baseline=(t_new / faster if (t_new is not None and faster) else None),
                    lsoda=t_lsoda,
                    speedup_vs_lsoda=(t_lsoda / t_new if (t_new and t_lsoda is not None) else None),
                )
            )
    return out


def merge_min(a: dict | None, b: dict | None) -> dict | None:
    """Per figure, the smaller of two probes of the same code (interleaved runs: less noise)."""
    if a is None or b is None:
        return a or b
    out = {"models": {}}
    for name, am in a["models"].items():
        bm = b["models"].get(name) or {}
        am = am or {}
        out["models"][name] = {
            k: _min(v, bm.get(k)) if isinstance(v, (int, float)) or v is None else v for k, v in am.items()
        }
    for k, v in a.items():
        if k != "models":
            out[k] = v
    return out


def table(rs: list[dict]) -> str:
    head = (
        "| model | job | new | baseline PeriodMap / sweep | baseline flow | faster baseline | "
        "new / faster baseline | LSODA | speed-up vs LSODA |"
    )
    lines = [head, "|" + "---|" * 9]
    for r in rs:
        lines.append(
            f"| {r['model']} | {r['case']} | {_fmt_s(r['new'])} | "
            f"{_fmt_s(r['baseline_period_map'])} | {_fmt_s(r['baseline_flow'])} | {_fmt_s(r['faster_baseline'])} | "
            f"{_ratio(r['new'], r['faster_baseline'])} | {_fmt_s(r['lsoda'])} | "
            f"{_ratio(r['lsoda'], r['new'], '{:.0f}×')} |"
        )
    return "\n".join(lines)


def _num(v, fmt: str) -> str:
    return "—" if v is None else fmt.format(v)


def rom_table(new: dict, base: dict | None, baseline: str) -> str:
    """Every reduced model beside its full model: sweeps, their ratio to the full model's in the
    same version, and the engine's work per period."""
    head = (
        "| model | 64 periods, end state | 221-frequency sweep | / full model | events / period (64 periods; sweep) "
        f"| steps / period (64 periods; sweep) | {baseline}: sweep | {baseline}: / full model | new / {baseline} |"
    )
    lines = [head, "|" + "---|" * 9]
    for name, nm in new["models"].items():
        nm = nm or {}
        full = (new["models"].get(name.split("-")[0] + "-full") or {}).get("sweep")
        bm = ((base or {}).get("models", {}).get(name)) or {}
        bfull = (((base or {}).get("models", {}).get(name.split("-")[0] + "-full")) or {}).get("sweep")
        t_end = _min(nm.get("flow"), nm.get("period_map_end"))
        lines.append(
            f"| {name} | {_fmt_s(t_end)} | {_fmt_s(nm.get('sweep'))} | {_ratio(nm.get('sweep'), full)} | "
            f"{_num(nm.get('run_events_per_period'), '{:.2f}')}; {_num(nm.get('sweep_events_per_period'), '{:.2f}')} | "
            f"{_num(nm.get('run_steps_per_period'), '{:.1f}')}; {_num(nm.get('sweep_steps_per_period'), '{:.1f}')} | "
            f"{_fmt_s(bm.get('sweep'))} | {_ratio(bm.get('sweep'), bfull)} | {_ratio(nm.get('sweep'), bm.get('sweep'))} |"
        )
    return "\n".join(lines)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--baseline", default="e398a61", help="baseline commit (default: the one before issue 11)")
    ap.add_argument("--lsoda-frequencies", type=int, default=2, help="grid frequencies the LSODA sweep is timed on")
    args = ap.parse_args()
    base_dir = ensure_baseline(args.baseline)
    base = None
    # interleaved: baseline, new (with LSODA), baseline, new; per figure the best of the two runs
    if base_dir is not None:
        print(f"baseline {args.baseline} ({base_dir})", flush=True)
        base = probe(base_dir)
    print(f"current checkout ({REPO / 'src'}), with LSODA", flush=True)
    new = probe(REPO / "src", lsoda=args.lsoda_frequencies)
    if base_dir is not None:
        print("baseline again", flush=True)
        base = merge_min(base, probe(base_dir))
    print("current checkout again", flush=True)
    new = merge_min(new, probe(REPO / "src"))
    if new is None:
        raise SystemExit("the probe of the current checkout failed")
    rs = rows(new, base)
    md = table(rs)
    print(md)
    md_roms = rom_table(new, base, args.baseline)
    print()
    print(md_roms)
    res_dir = HERE / "results"
    res_dir.mkdir(exist_ok=True)
    note = (
        f"\n\n64 periods from rest at Ω = 1 (best of 5 in each of two interleaved runs): the end state "
        f"(`flow` or `PeriodMap.run(z0, 64)`, the faster of each version), and with the exact extrema of the "
        f"last 4 periods (`PeriodMap(rt).run(z0, 64, record=4)`; the baseline's `flow` cannot record them); "
        f"PeriodMap construction excluded (with it: engine.json); the 221-frequency sweep "
        f"0.4:2.6:0.01, 60 + 4 periods (best of 3); baseline {args.baseline}"
        f"{'' if base is not None else ' (not available: skipped)'}; LSODA rtol 1e-10, atol 1e-12, analytic "
        f"Jacobian (sweep: estimated from {args.lsoda_frequencies} frequencies). "
        f"{platform.processor() or platform.machine()}, Python {platform.python_version()}.\n"
    )
    (res_dir / "engine.md").write_text(md + note + "\n" + md_roms + "\n")
    (res_dir / "engine.json").write_text(
        json.dumps({"baseline_commit": args.baseline, "baseline": base, "new": new, "rows": rs}, indent=2)
    )
    print(f"wrote {res_dir / 'engine.md'} and {res_dir / 'engine.json'}")


if __name__ == "__main__":
    main()
