"""``pwlreduce check`` of the several-element models, end to end (issue 21 item 4): fresh-process wall time.

Each command runs ``--repeat`` times (default 3) as ``python -m pwlreduce check …`` in a fresh
interpreter and a fresh working directory, after one untimed run; the table gives the median and
the smallest wall time and the median CPU time (user + system of the process, less sensitive to
other work on the machine).  The issue's budget: the default ``check`` of a several-element system
within 10 s.  ``--baseline COMMIT`` times the same commands with the ``src`` of an earlier commit in
the same run, each of its runs just before the current one (so a change of the machine's load
falls on both), and checks that both print the same ``--json`` report (but the keys added since).
Results: ``bench/results/check.md`` and ``check.json``.

    .venv/bin/python bench/bench_check.py [--repeat 3] [--baseline 6f8f00a] [--only full-car]
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _timing import REPO, version_src  # noqa: E402

RESULTS = Path(__file__).resolve().parent / "results"

#: (key, pwlreduce arguments)
COMMANDS = [
    ("half-car", ["check", "half-car"]),
    ("clearance", ["check", "clearance"]),
    ("chain-2", ["check", "chain", "--set", "n_elements=2"]),
    ("full-car", ["check", "full-car"]),
]
#: issue 21 item 4: the default check of a several-element system, seconds
BUDGET = 10.0
#: report keys added since the baseline (left out of the comparison of the two reports)
NEW_KEYS = {"regions_are", "ran", "skipped", "not_checked"}


def _cpu() -> float:
    ru = resource.getrusage(resource.RUSAGE_CHILDREN)
    return ru.ru_utime + ru.ru_stime


def _run(argv: list[str], src: Path, out=subprocess.DEVNULL) -> tuple[float, float]:
    """(wall, CPU) seconds of ``python -m pwlreduce argv`` with ``src`` first on the path, in a
    fresh process and a fresh working directory."""
    env = dict(os.environ, PYTHONPATH=str(src), OPENBLAS_NUM_THREADS="1")
    with tempfile.TemporaryDirectory() as cwd:
        c0, t0 = _cpu(), time.perf_counter()
        subprocess.run([sys.executable, "-m", "pwlreduce", *argv], cwd=cwd, env=env, stdout=out,
                       stderr=subprocess.DEVNULL, check=True)  # fmt: skip
        return time.perf_counter() - t0, _cpu() - c0


def _report(argv: list[str], src: Path) -> dict:
    """The ``--json`` report, without :data:`NEW_KEYS`."""
    with tempfile.TemporaryFile("w+") as f:
        _run([*argv, "--json"], src, out=f)
        f.seek(0)
        return _strip(json.load(f))


def _strip(x):
    if isinstance(x, dict):
        return {k: _strip(v) for k, v in x.items() if k not in NEW_KEYS}
    if isinstance(x, list):
        return [_strip(v) for v in x]
    return x


def _stats(runs: list[tuple[float, float]]) -> dict:
    return {
        "median": statistics.median(w for w, _ in runs),
        "min": min(w for w, _ in runs),
        "cpu": statistics.median(c for _, c in runs),
        "runs": [w for w, _ in runs],
    }


def main(argv: list[str] | None = None) -> int:
    """Time the commands, print the table and write ``bench/results/check.md`` and ``check.json``."""
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--baseline", help="an earlier commit, timed in the same run")
    ap.add_argument("--only", help="comma-separated keys of COMMANDS")
    args = ap.parse_args(argv)
    src = REPO / "src"
    base = version_src(args.baseline) if args.baseline else None
    keys = set(args.only.split(",")) if args.only else None
    rows = []
    for key, cmd in COMMANDS:
        if keys is not None and key not in keys:
            continue
        _run(cmd, src)  # untimed: the file-system cache
        now, before = [], []
        for _ in range(args.repeat):
            if base is not None:
                before.append(_run(cmd, base))
            now.append(_run(cmd, src))
        row = {"key": key, "command": "pwlreduce " + " ".join(cmd), "now": _stats(now)}
        if base is not None:
            row["before"] = _stats(before)
            row["same_report"] = _report(cmd, base) == _report(cmd, src)
        rows.append(row)
        b = f"  before {row['before']['median']:.2f} s" if base is not None else ""
        print(f"{row['command']:<45} {row['now']['median']:6.2f} s (min {row['now']['min']:.2f}, "
              f"CPU {row['now']['cpu']:.2f}){b}", flush=True)  # fmt: skip
    load = os.getloadavg()[0]
    info = {
        "machine": f"{platform.machine()}, {os.cpu_count()} cores, Python {platform.python_version()}",
        "load_average_end": load,
        "repeat": args.repeat,
        "baseline": args.baseline,
        "budget_s": BUDGET,
        "rows": rows,
    }
    RESULTS.mkdir(exist_ok=True)
    (RESULTS / "check.json").write_text(json.dumps(info, indent=1) + "\n")
    head = "| command | now (median) | min | CPU |" + (" before (median) | CPU before | same report |" if base else "")
    lines = [
        "# `pwlreduce check` of the several-element models, end to end",
        "",
        f"`.venv/bin/python bench/bench_check.py --repeat {args.repeat}"
        + (f" --baseline {args.baseline}`" if base else "`")
        + f" — each command in a fresh process and a fresh working directory, median of {args.repeat} runs",
        f"after one untimed run; {info['machine']}, OpenBLAS on one thread, load average {load:.2f} at the",
        f"end (the machine is shared: read CPU as well as wall time). Budget (issue 21 item 4): ≤ {BUDGET:g} s.",
        "",
        head,
        "|---|---:|---:|---:|" + ("---:|---:|---|" if base else ""),
    ]
    for r in rows:
        n = r["now"]
        line = f"| `{r['command']}` | {n['median']:.2f} s | {n['min']:.2f} s | {n['cpu']:.2f} s |"
        if base:
            b = r["before"]
            line += f" {b['median']:.2f} s | {b['cpu']:.2f} s | {'yes' if r['same_report'] else 'NO'} |"
        lines.append(line)
    (RESULTS / "check.md").write_text("\n".join(lines) + "\n")
    print(f"wrote {RESULTS / 'check.md'}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
