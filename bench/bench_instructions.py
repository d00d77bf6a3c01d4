"""What a reduced model's sweep or continuation costs against its full model's, in instructions.

    OPENBLAS_NUM_THREADS=1 PYTHONPATH=src .venv/bin/python bench/bench_instructions.py \\
        [--job continuation|sweep] [--cases bilinear_stiffness:full,bilinear_stiffness:auto,...] [--repeat 2]

Each case (``FACTORY:VARIANT`` of :mod:`pwlreduce.models`, ε = 0.01) runs in a child process
under valgrind's callgrind with its instrumentation off (the imports, the model's build and one
warm-up job run at native speed), switched on by ``callgrind_control`` around ``--repeat`` more
jobs on fresh models (Ω-independent set-up done: the ``build`` of ``bench/bench_rom_cost.py``).
It prints the user-space instructions per job, Python and kernel together, and each one's
ratio to its full model's; with ``--kernel`` also those inside the compiled kernel's
``propagate`` (a second run of the case, collecting there only) and the rest (Python, numpy and
the other compiled helpers).  The job is ``bench/bench_rom_cost.py``'s: the continuation over
[0.4, 2.6] with the exact solves at the 221 frequencies of Ω = 0.4:2.6:0.01, or the sweep-up
on that grid (60 + 4 periods).

Instruction counts do not move with the machine's load, where this shared machine's timings
move by ±15 % and more (in stop 42 the least CPU time of four continuations of the
bilinear-stiffness model was 0.24 s in one process and 0.53 s in another): compare two versions with it (PYTHONPATH at each one's src), then time
the result with ``bench/bench_rom_cost.py``, since fewer instructions are not always less time.
Needs valgrind (``apt-get install valgrind``); a case takes 20–60 s.
"""

from __future__ import annotations

import argparse
import os
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

HERE = Path(__file__).resolve().parent
DEFAULT_CASES = ",".join(
    f"{f}:{v}" for f in ("bilinear_stiffness", "bilinear_damping") for v in ("full", "critical", "discontinuous",
                                                                             "min", "max", "auto")
)  # fmt: skip

_CHILD = """
import os, subprocess, sys, time, warnings
sys.path.insert(0, {bench!r})
warnings.simplefilter("ignore")
from bench_rom_cost import GRID, OPT, build
from pwlreduce.frc import parse_grid, sweep
from pwlreduce.branches import continuation
grid = parse_grid(GRID)
factory, variant = {case!r}.split(":")
def job():
    if {job!r} == "sweep":
        sweep(build(factory, variant), grid, OPT, progress=False)
    else:
        continuation(build(factory, variant), (0.4, 2.6), grid=grid, progress=False)
job()
def toggle(state):
    subprocess.run(["callgrind_control", "-i", state, str(os.getpid())], capture_output=True, check=True)
    time.sleep(0.5)  # (the request is taken at the next basic block; sleeping costs no instructions)
toggle("on")
for _ in range({repeat}):
    job()
toggle("off")
"""


def instructions(case: str, job: str, repeat: int, kernel: bool = False) -> float:
    """User-space instructions per job of one case (``kernel``: only those inside the compiled
    kernel's ``propagate`` and what it calls)."""
    with tempfile.TemporaryDirectory(prefix="pwlreduce_ci_") as tmp:
        out = Path(tmp) / "callgrind.out"
        child = Path(tmp) / "child.py"
        child.write_text(_CHILD.format(bench=str(HERE), case=case, job=job, repeat=repeat))
        only = ["--collect-atstart=no", "--toggle-collect=*9propagate*"] if kernel else []
        cmd = ["valgrind", "--tool=callgrind", "--instr-atstart=no", *only, f"--callgrind-out-file={out}",
               sys.executable, str(child)]  # fmt: skip
        proc = subprocess.run(cmd, capture_output=True, text=True, env={**os.environ, "OPENBLAS_NUM_THREADS": "1"})
        if proc.returncode != 0 or not out.exists():
            raise SystemExit(f"{case}: callgrind failed:\n{proc.stderr[-2000:]}")
        for line in out.read_text().splitlines():
            if line.startswith("totals:"):
                return int(line.split()[1]) / repeat
    raise SystemExit(f"{case}: no totals in callgrind's output")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--job", choices=("continuation", "sweep"), default="continuation")
    ap.add_argument("--cases", default=DEFAULT_CASES, help="FACTORY:VARIANT,... (pwlreduce.models)")
    ap.add_argument("--repeat", type=int, default=2)
    ap.add_argument("--kernel", action="store_true", help="also count the kernel's part (a second run per case)")
    args = ap.parse_args()
    for tool in ("valgrind", "callgrind_control"):
        if shutil.which(tool) is None:
            raise SystemExit(f"bench_instructions: {tool} not found (apt-get install valgrind)")
    if args.repeat < 1:
        raise SystemExit("bench_instructions: --repeat must be at least 1")
    got: dict[str, float] = {}
    print(f"{args.job}, instructions per job (Python and kernel), and / the full model's:")
    for case in args.cases.split(","):
        got[case] = instructions(case, args.job, args.repeat)
        full = got.get(case.split(":")[0] + ":full")
        ratio = f"{got[case] / full:.3f}" if full else "—"
        part = ""
        if args.kernel:
            k = instructions(case, args.job, args.repeat, kernel=True)
            part = f"   kernel {k / 1e6:9.1f} M ({100 * k / got[case]:.0f} %), the rest {(got[case] - k) / 1e6:9.1f} M"
        print(f"  {case:36s} {got[case] / 1e6:9.1f} M   {ratio}{part}", flush=True)


if __name__ == "__main__":
    main()
