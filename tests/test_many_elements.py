"""Issue 25, item 6: every command on a system of 12 elements (the documented maximum) finishes
within a minute or is refused at once with an estimate that names ``--force``.

The refusals run through subprocesses (as tests/test_hostile.py); the estimates, the budget and
the indexed helpers behind them are tested in-process on small systems.
"""

from __future__ import annotations

import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from pwlreduce.errors import WorkLimitError
from pwlreduce.reduction.cost import check_work, format_seconds, rom_estimate, time_budget, work_budget

SRC = Path(__file__).resolve().parents[1] / "src"
#: a refusal is "at once": building the 4096 regions of 12 elements takes a few seconds
REFUSAL_S = 40


def elements_toml(m: int) -> str:
    """A system file of m decoupled slow–fast pairs, element j switching on y_j (2^m regions)."""

    def diag(v):
        return "[" + ", ".join("[" + ", ".join(str(v if i == j else 0) for j in range(m)) + "]" for i in range(m)) + "]"

    lines = [
        f'name = "elements{m}"', "eps = 0.1", "[parameters]", "g = 0.5", "[blocks]",
        "slow = [" + ", ".join(f'"x{i + 1}"' for i in range(m)) + "]",
        "fast = [" + ", ".join(f'"y{i + 1}"' for i in range(m)) + "]",
        f"A = {diag(-1)}", f"B = {diag(0.5)}", f"C = {diag(0.5)}", f"D = {diag(-1)}",
    ]  # fmt: skip
    for i in range(m):
        lines += ["[[element]]", f'name = "e{i + 1}"', f"normal = {{ y{i + 1} = 1 }}", "offset = 0",
                  f'gain = {{ y{i + 1} = "-g" }}']  # fmt: skip
    lines += ["[[forcing]]", 'state = "y1"', 'kind = "cos"', "amplitude = 1"]
    return "\n".join(lines) + "\n"


def run(*argv, timeout=REFUSAL_S + 30):
    env = dict(os.environ, PYTHONPATH=str(SRC), OPENBLAS_NUM_THREADS="1")
    t0 = time.perf_counter()
    proc = subprocess.run(
        [sys.executable, "-m", "pwlreduce", *argv], capture_output=True, text=True, env=env, timeout=timeout
    )
    return proc, time.perf_counter() - t0


CHAIN12 = ("chain", "--set", "n_elements=12,n_fast=12,n_slow=12")


def assert_refused(proc, seconds):
    assert proc.returncode == 2, proc.stderr
    errors = [ln for ln in proc.stderr.splitlines() if ln.startswith("pwlreduce: error:")]
    assert len(errors) == 1 and "Traceback" not in proc.stderr, proc.stderr
    assert "is estimated at about" in errors[0] and "--force" in errors[0], errors[0]
    assert seconds < REFUSAL_S, seconds


@pytest.mark.parametrize(
    "argv",
    [
        ("simulate", *CHAIN12, "--variant", "min", "--omega", "1", "--t-end", "5", "--out", "{d}/t.csv"),
        ("simulate", *CHAIN12, "--variant", "critical", "--omega", "1", "--t-end", "5", "--out", "{d}/t.csv"),
        ("frc", *CHAIN12, "--variant", "far-field", "--omega", "0.5:1.5:0.5", "--out", "{d}/f.csv"),
        ("frc", *CHAIN12, "--variant", "auto", "--omega", "0.5:1.5:0.5", "--out", "{d}/f.csv"),
        ("derive", *CHAIN12),
        (
            "study",
            *CHAIN12,
            "--grid",
            "c_minus=0.2:1:2",
            "--omega",
            "0.5:1.5:0.5",
            "--variant",
            "max",
            "--workers",
            "1",
            "--out",
            "{d}/s.nc",
        ),
    ],
    ids=["simulate-min", "simulate-critical", "frc-far-field", "frc-auto", "derive", "study"],
)
def test_twelve_element_chain_is_refused_at_once(tmp_path, argv):
    proc, seconds = run(*(a.format(d=tmp_path) for a in argv))
    assert_refused(proc, seconds)
    assert not any(tmp_path.iterdir())  # refused before any output


def test_twelve_element_system_file_is_refused_with_the_estimate(tmp_path):
    path = tmp_path / "twelve.toml"
    path.write_text(elements_toml(12))
    proc, seconds = run("simulate", "--system", str(path), "--variant", "max", "--omega", "1", "--t-end", "5",
                        "--out", str(tmp_path / "t.csv"))  # fmt: skip
    assert_refused(proc, seconds)
    assert "4096 regions" in proc.stderr


def test_small_systems_run_under_the_budget(tmp_path):
    """The fast path: three elements (8 regions) are far inside the budget, nothing is refused."""
    path = tmp_path / "three.toml"
    path.write_text(elements_toml(3))
    proc, _ = run("simulate", "--system", str(path), "--variant", "min", "--omega", "1", "--t-end", "5",
                  "--out", str(tmp_path / "t.csv"))  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    assert (tmp_path / "t.csv").read_text().startswith("t,x1,x2,x3,y1,y2,y3")


def test_force_is_offered_by_every_model_command():
    from pwlreduce.cli import build_parser

    parser = build_parser()
    subs = next(a for a in parser._actions if a.__class__.__name__ == "_SubParsersAction").choices
    for name, sub in subs.items():
        if "--system" in sub._option_string_actions:
            assert "--force" in sub._option_string_actions, name
            assert "time budget" in sub._option_string_actions["--force"].help, name


# -- in-process: the budget and the estimates -----------------------------------------------
def test_check_work_refuses_only_under_a_budget():
    check_work(1e9, "anything")  # no budget: the Python API runs everything
    assert time_budget() is None
    with work_budget(60):
        assert time_budget() == 60
        check_work(59, "a step")
        with pytest.raises(WorkLimitError, match=r"a step is estimated at about 2 h, .*budget of 1 min: --force"):
            check_work(7200, "a step")
        with work_budget(None):
            check_work(1e9, "forced")
    assert time_budget() is None


def test_format_seconds():
    assert format_seconds(5) == "5 s"
    assert format_seconds(90) == "1.5 min"
    assert format_seconds(5400) == "1.5 h"
    assert format_seconds(4e6) == "46 days"


def test_rom_estimate_grows_with_the_elements():
    from pwlreduce.models.chain.numeric import chain

    est = [rom_estimate(chain(n_elements=m, n_fast=m, n_slow=m), "critical")[0] for m in (2, 3, 4)]
    assert est[0] < est[1] < est[2] < 60
    seconds, detail = rom_estimate(chain(n_elements=4, n_fast=4, n_slow=4), "far-field")
    assert "linear programs" in detail and seconds > rom_estimate(chain(n_elements=4, n_fast=4, n_slow=4), "min")[0]


def test_check_under_a_tiny_budget_skips_the_lmi_and_reports_the_roms():
    """check finishes: the LMIs beyond the budget are listed as skipped with their estimate, the
    ROMs beyond it as errors (one line each), and the report still prints."""
    from pwlreduce.models.chain.numeric import chain
    from pwlreduce.reduction.checks import check_report, format_report

    with work_budget(1e-9):
        report = check_report(chain(n_elements=2, n_fast=2, n_slow=2), lmi="all")
    assert report["full"]["convergence"]["status"] == "skipped"
    assert "is estimated at about" in report["full"]["convergence"]["message"]
    assert report["convergent"] == {"feasible": False, "margin": None}
    assert all("estimated at about" in r["error"] for r in report["roms"].values())
    text = format_report(report)
    assert "convergence not checked" in text


def test_distinct_matrices_matches_the_pairwise_scan():
    from pwlreduce.reduction.convergence.certificates import DISTINCT_RTOL, distinct_matrices

    rng = np.random.default_rng(1)
    base = rng.normal(size=(40, 5, 5))
    stack = np.concatenate([base, base[rng.integers(0, 40, 200)] + 1e-14 * rng.normal(size=(200, 5, 5))])
    stack = stack[rng.permutation(len(stack))]
    got = distinct_matrices(stack)
    kept = []  # the former linear scan: the first of each group, in order
    tol = DISTINCT_RTOL * np.max(np.abs(stack))
    for M in stack:
        if not any(np.max(np.abs(K - M)) <= tol for K in kept):
            kept.append(M)
    assert np.array_equal(got, np.array(kept))
    assert len(got) == 40


def test_nearest_pattern_table_matches_the_scan():
    import random

    from pwlreduce.reduction.rom import _nearest_indices, _nearest_pattern

    rng = random.Random(1)
    for m in (1, 2, 3, 5, 7):
        for _ in range(4):
            pats = tuple(rng.sample(range(1 << m), rng.randint(1, 1 << m)))  # any order (one element: +, -)
            want = [pats.index(_nearest_pattern(p, pats)) for p in range(1 << m)]
            assert _nearest_indices(m, pats).tolist() == want
