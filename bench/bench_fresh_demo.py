"""What the first ``make demo`` on a fresh machine costs: a clean clone, its own virtual
environment, the dependencies, the compiled kernel, then the reproduction (issue 25, new-user 3).

    .venv/bin/python bench/bench_fresh_demo.py [--keep DIR] [--pip-cache]

Clones this checkout (its committed HEAD) into a temporary directory and times, one after the
other, the three stages ``make demo`` goes through there: ``make venv`` (``python -m venv`` and
``pip install -e '.[test]'``, with pip's cache off unless ``--pip-cache``, as on a machine that
never downloaded them), ``make warmup`` (numba's compilation and the ahead-of-time module) and the
demo itself (``pwlreduce reproduce --out demo-output``).  The install stage depends on the network
and the package index's mirrors; the other two on the machine (2 cores here).
"""

from __future__ import annotations

import argparse
import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def _stage(label: str, argv: list[str], cwd: Path, env: dict) -> float:
    t0 = time.perf_counter()
    done = subprocess.run(argv, cwd=cwd, env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    dt = time.perf_counter() - t0
    if done.returncode != 0:
        sys.stdout.write(done.stdout[-4000:])
        raise SystemExit(f"{label} failed (exit {done.returncode})")
    print(f"  {label:<44s} {dt:7.1f} s", flush=True)
    return dt


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--keep", metavar="DIR", default=None, help="clone into DIR and keep it (default: a temporary one)")
    ap.add_argument("--pip-cache", action="store_true", help="let pip use its download cache")
    args = ap.parse_args()
    tmp = Path(args.keep) if args.keep else Path(tempfile.mkdtemp(prefix="pwlreduce-fresh-"))
    env = {k: v for k, v in os.environ.items() if not k.startswith(("PYTHONPATH", "VIRTUAL_ENV"))}
    if not args.pip_cache:
        env["PIP_NO_CACHE_DIR"] = "1"
    try:
        clone = tmp / "pwlreduce"
        subprocess.run(["git", "clone", "-q", str(ROOT), str(clone)], check=True)
        head = subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=clone, capture_output=True, text=True)
        print(f"fresh clone of {head.stdout.strip()} in {clone} (pip cache {'on' if args.pip_cache else 'off'})")
        total = _stage("make venv (venv, pip install -e '.[test]')", ["make", "venv"], clone, env)
        total += _stage("make warmup (numba, ahead-of-time kernel)", ["make", "warmup"], clone, env)
        total += _stage("make demo (pwlreduce reproduce)", ["make", "demo"], clone, env)
        print(f"  {'first make demo, all stages':<44s} {total:7.1f} s")
    finally:
        if not args.keep:
            shutil.rmtree(tmp, ignore_errors=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
