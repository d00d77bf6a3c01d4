"""Helpers shared by the benchmarks: timing, and the ``src`` of an earlier version."""

from __future__ import annotations

import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parent.parent


def best_of(fn, repeat: int, warmup: bool = True, setup=None) -> float:
    """The shortest wall time of ``repeat`` calls of ``fn`` (after one untimed call if ``warmup``),
    each after an untimed ``setup()`` if given (e.g. clearing a cache the calls would share)."""
    if warmup:
        fn()  # numba cache, per-model set-up
    best = np.inf
    for _ in range(repeat):
        if setup is not None:
            setup()
        t0 = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t0)
    return best


def version_src(commit: str) -> Path | None:
    """The ``src`` of ``commit``: the /tmp/pwlreduce-baseline worktree when it is at that commit,
    else extracted once with ``git archive`` (None, with the reason printed, when that fails)."""
    wt = Path("/tmp/pwlreduce-baseline")
    repo = REPO
    try:
        full = subprocess.run(
            ["git", "-C", str(repo), "rev-parse", commit], check=True, capture_output=True, text=True
        ).stdout.strip()
        if (wt / "src").is_dir():
            head = subprocess.run(["git", "-C", str(wt), "rev-parse", "HEAD"], capture_output=True, text=True).stdout
            if head.strip() == full:
                return wt / "src"
        dest = Path(f"/tmp/pwlreduce-frc-{commit}")
        if not (dest / "src" / "pwlreduce").is_dir():
            dest.mkdir(parents=True, exist_ok=True)
            arch = subprocess.run(["git", "-C", str(repo), "archive", full, "src"], check=True, capture_output=True)
            subprocess.run(["tar", "-x", "-C", str(dest)], input=arch.stdout, check=True)
        src = dest / "src"
        kernels = src / "pwlreduce" / "simulate"
        if (kernels / "_aot.py").exists() and not any(kernels.glob("_kernels_aot_*")):
            # a version with the ahead-of-time kernel: built once, as the current checkout's is
            print(f"  version {commit}: building its ahead-of-time kernel (pwlreduce warmup)", flush=True)
            subprocess.run(
                [sys.executable, "-m", "pwlreduce", "warmup"],
                env=dict(os.environ, PYTHONPATH=str(src)),
                cwd=str(dest),
                capture_output=True,
                check=False,
            )
        return src
    except (OSError, subprocess.CalledProcessError) as exc:
        print(f"  version {commit} skipped: {getattr(exc, 'stderr', '') or exc}", flush=True)
        return None
