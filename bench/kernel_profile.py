"""Where the compiled kernel's work goes, in instructions: a noise-free profile of ``propagate``.

    OPENBLAS_NUM_THREADS=1 PYTHONPATH=src .venv/bin/python bench/kernel_profile.py half-car:auto \\
        [bilinear-damping:min ...] [--runs 5] [--top 12]

For each model (``NAME:VARIANT`` as in ``bench/kernel_ab.py``; ε = 0.01, the model's frequency
of ``bench/_systems.OMEGA``) it runs the sweep's job at one frequency (``PeriodMap.run`` over 64
periods from rest with the extrema of the last 4), ``--runs`` + 1 times, in a child process under
valgrind's callgrind that counts only inside the ahead-of-time kernel's ``propagate``
(``--toggle-collect``; the first run is counted too).  It prints the instructions per forcing
period and each helper's share (inclusive: a helper with the functions it calls; libm's ``sincos``,
``exp`` and ``hypot`` are named as such).

Instruction counts do not depend on the machine's load, where the timings of this shared machine
move by ±10 %: use it to see what a kernel change removes (run it at two versions with
``PYTHONPATH`` at each one's ``src``); time the change with ``bench/kernel_ab.py``, since fewer
instructions are not always less time.  Needs the ahead-of-time module (``make warmup``) and
valgrind (``apt-get install valgrind``); a run takes 1–3 minutes.
"""

from __future__ import annotations

import argparse
import os
import re
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

HERE = Path(__file__).resolve().parent
PERIODS = 64

_CHILD = """
import sys, warnings
import numpy as np
sys.path.insert(0, {bench!r})
warnings.simplefilter("ignore")
from _systems import OMEGA, system
from pwlreduce.periodic import PeriodMap
from pwlreduce.reduction import build_model
name, variant = {spec!r}.split(":")
rt = build_model(system(name), variant).runtime(OMEGA.get(name, 1.1))
pm = PeriodMap(rt)
z0 = np.zeros(rt.n_states)
for _ in range({runs} + 1):
    pm.run(z0, {periods}, record=4)
"""


def _short(name: str) -> str:
    """A callgrind function name without its file, signature and ABI tags."""
    name = name.split(":", 1)[1] if name.startswith(("./", "???:", "/")) else name
    name = re.sub(r"\[.*$", "", name).strip()
    name = re.sub(r"pwlreduce::engine::_kernels::", "", name)
    if name.startswith("_ZN9pwlreduce6engine8_kernels9propagate"):
        return "propagate"
    name = re.sub(r"\s.*$", "", name)  # (the argument types)
    return name.split("@")[0]


def profile(spec: str, runs: int) -> tuple[float, dict[str, int]]:
    """(instructions per period, {function: inclusive instructions}) of one model's runs."""
    with tempfile.TemporaryDirectory(prefix="pwlreduce_cg_") as tmp:
        out = Path(tmp) / "callgrind.out"
        child = Path(tmp) / "child.py"
        child.write_text(_CHILD.format(bench=str(HERE), spec=spec, runs=runs, periods=PERIODS))
        cmd = [
            "valgrind", "--tool=callgrind", "--collect-atstart=no", "--toggle-collect=*9propagate*",
            f"--callgrind-out-file={out}", sys.executable, str(child),
        ]  # fmt: skip
        proc = subprocess.run(cmd, capture_output=True, text=True, env={**os.environ, "OPENBLAS_NUM_THREADS": "1"})
        if proc.returncode != 0 or not out.exists():
            raise SystemExit(f"{spec}: callgrind failed:\n{proc.stderr[-2000:]}")
        ann = subprocess.run(["callgrind_annotate", "--inclusive=yes", str(out)], capture_output=True, text=True).stdout
    rows: dict[str, int] = {}
    for line in ann.splitlines():
        m = re.match(r"\s*([\d,]+)\s+\([\s\d.]+%\)\s+(.*)$", line)
        if m is None:
            continue
        count, name = int(m.group(1).replace(",", "")), _short(m.group(2))
        if name:
            rows[name] = max(rows.get(name, 0), count)  # (a helper compiled twice: its larger entry)
    total = rows.get("propagate", 0)
    return total / ((runs + 1) * PERIODS), rows


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("models", nargs="+", help="NAME:VARIANT, e.g. half-car:auto")
    ap.add_argument("--runs", type=int, default=5)
    ap.add_argument("--top", type=int, default=12)
    args = ap.parse_args()
    for tool in ("valgrind", "callgrind_annotate"):
        if shutil.which(tool) is None:
            raise SystemExit(f"kernel_profile: {tool} not found (apt-get install valgrind)")
    for spec in args.models:
        per_period, rows = profile(spec, args.runs)
        total = rows.get("propagate", 1)
        print(f"\n{spec}: {per_period:,.0f} instructions per period in propagate (inclusive shares)")
        helpers = sorted(((c, n) for n, c in rows.items() if c < total), reverse=True)  # (not its callers)
        for count, name in helpers[: args.top]:
            print(f"  {name:32s} {100.0 * count / total:5.1f} %")


if __name__ == "__main__":
    main()
