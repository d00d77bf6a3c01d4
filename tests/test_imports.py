"""Start-up imports of the command line: which heavy packages a command loads (deterministic).

Each case runs the CLI in a fresh interpreter and lists the modules in ``sys.modules`` at exit:
``--help`` and argument errors must load none of the heavy packages; an FRC sweep or a simulation
written as CSV needs numba (the compiled kernels) but not sympy, cvxpy, dask, matplotlib or xarray,
nor scipy.integrate/scipy.optimize (the scipy reference driver) or rich (no terminal here);
``check`` needs cvxpy (the LMI) but not numba, sympy, dask, matplotlib or xarray; ``derive`` needs
sympy but not numba, cvxpy, dask, matplotlib or xarray; the order study of ``reproduce`` needs
no xarray, dask or pandas.
"""

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

SRC = Path(__file__).resolve().parents[1] / "src"

HEAVY = ("numba", "sympy", "cvxpy", "dask", "xarray", "matplotlib")

_PROBE = """
import json, sys
from pwlreduce.cli import main
code = main(sys.argv[1:])
print(json.dumps({"code": code, "modules": sorted(sys.modules)}))
"""

#: scipy subpackages that only the scipy reference driver needs
SCIPY_REFERENCE = {"scipy.integrate", "scipy.optimize"}


def loaded(tmp_path, *argv, full=False):
    """(exit code, top-level packages imported, stderr) of ``pwlreduce ARGV`` in a fresh interpreter
    (``full``: every module name instead of the top-level packages)."""
    env = dict(os.environ, PYTHONPATH=str(SRC) + os.pathsep + os.environ.get("PYTHONPATH", ""))
    env.pop("FORCE_COLOR", None)
    env.pop("TTY_COMPATIBLE", None)
    proc = subprocess.run(
        [sys.executable, "-c", _PROBE, *argv], capture_output=True, text=True, cwd=tmp_path, env=env, timeout=600
    )
    doc = json.loads(proc.stdout.strip().splitlines()[-1])
    names = set(doc["modules"])
    return doc["code"], names if full else {m.split(".")[0] for m in names}, proc.stderr


@pytest.mark.parametrize("argv", [("--help",), ("frc", "--help"), ("frc", "bogus-model"), ("simulate", "--omega", "x")])
def test_help_and_argument_errors_import_nothing_heavy(tmp_path, argv):
    code, modules, err = loaded(tmp_path, *argv)
    assert code in (0, 2), err
    assert modules.isdisjoint(HEAVY), sorted(modules & set(HEAVY))


def top(names):
    return {m.split(".")[0] for m in names}


def test_frc_sweep_to_csv_needs_no_sympy_xarray_or_plotting(tmp_path):
    code, names, err = loaded(
        tmp_path,
        "frc",
        "bilinear-stiffness",
        "--omega",
        "1:1.01:0.01",
        "--periods",
        "4",
        "--record",
        "1",
        "--out",
        "x.csv",
        full=True,
    )
    assert code == 0, err
    assert (tmp_path / "x.csv").read_text().startswith("omega,period,x1_max,x1_min")
    modules = top(names)
    assert modules.isdisjoint({"sympy", "cvxpy", "dask", "matplotlib", "xarray", "rich"}), modules & set(HEAVY)
    assert names.isdisjoint(SCIPY_REFERENCE), sorted(names & SCIPY_REFERENCE)
    # the sweep ran the compiled kernel: numba's JIT, or the ahead-of-time module without numba
    assert "numba" in modules or any(m.startswith("pwlreduce.engine._kernels_aot_") for m in names), modules


def test_simulate_to_csv_needs_no_sympy_xarray_or_plotting(tmp_path):
    code, names, err = loaded(
        tmp_path,
        "simulate",
        "bilinear-damping",
        "--variant",
        "min",
        "--omega",
        "0.9",
        "--t-end",
        "5",
        "--samples",
        "20",
        "--out",
        "t.csv",
        full=True,
    )
    assert code == 0, err
    assert len((tmp_path / "t.csv").read_text().splitlines()) == 21
    modules = top(names)
    assert modules.isdisjoint({"sympy", "cvxpy", "dask", "matplotlib", "xarray", "rich"}), modules & set(HEAVY)
    assert names.isdisjoint(SCIPY_REFERENCE), sorted(names & SCIPY_REFERENCE)


def test_check_needs_no_numba_sympy_dask_xarray_or_plotting(tmp_path):
    code, modules, err = loaded(tmp_path, "check", "bilinear-stiffness", "--json")
    assert code == 0, err
    assert "cvxpy" in modules  # the convergence LMI was solved
    assert modules.isdisjoint({"numba", "sympy", "dask", "matplotlib", "xarray"}), modules & set(HEAVY)


def test_derive_needs_no_numba_cvxpy_dask_xarray_or_plotting(tmp_path):
    code, modules, err = loaded(tmp_path, "derive", "bilinear-stiffness", "--json")
    assert code == 0, err
    assert "sympy" in modules  # the derivation is symbolic
    assert modules.isdisjoint({"numba", "cvxpy", "dask", "matplotlib", "xarray"}), modules & set(HEAVY)


def test_warmup_loads_the_kernels_and_nothing_else_heavy(tmp_path):
    code, modules, err = loaded(tmp_path, "warmup", "--json", "--no-aot")
    assert code == 0, err
    assert modules.isdisjoint({"sympy", "cvxpy", "dask", "matplotlib", "xarray"}), modules & set(HEAVY)


def test_error_of_two_csv_files_needs_no_xarray(tmp_path):
    (tmp_path / "a.csv").write_text("omega,period,x1_max,x1_min\n1.0,1,2.0,-2.0\n1.1,1,4.0,-4.0\n")
    (tmp_path / "b.csv").write_text("omega,period,x1_max,x1_min\n1.0,1,1.0,-1.0\n1.1,1,3.0,-3.0\n")
    code, modules, err = loaded(tmp_path, "error", "a.csv", "b.csv", "--out", "E.csv")
    assert code == 0, err
    assert (tmp_path / "E.csv").read_text() == "omega,E\n1.0,0.5\n1.1,0.25\n"
    assert modules.isdisjoint(HEAVY), sorted(modules & set(HEAVY))


def test_the_order_study_of_reproduce_needs_no_xarray(tmp_path):
    # E(Ω) of sweeps is computed from the results (frc_error_table), not through datasets
    code, modules, err = loaded(tmp_path, "reproduce", "--out", "o", "--quick", "--no-progress", "--only", "orders")
    assert code == 0, err
    assert modules.isdisjoint({"xarray", "dask", "pandas"}), sorted(modules & {"xarray", "dask", "pandas"})
    assert (tmp_path / "o" / "data" / "orders.csv").exists()


def test_package_import_is_light(tmp_path):
    env = dict(os.environ, PYTHONPATH=str(SRC))
    probe = "import sys, pwlreduce; print(sorted({m.split('.')[0] for m in sys.modules}))"
    out = subprocess.run(
        [sys.executable, "-c", probe], capture_output=True, text=True, env=env, cwd=tmp_path, timeout=120
    ).stdout
    assert "numpy" not in out and "sympy" not in out
    env_code = "import pwlreduce; print(pwlreduce.CPWLSystem.__name__, pwlreduce.Forcing.__name__)"
    out = subprocess.run(
        [sys.executable, "-c", env_code], capture_output=True, text=True, env=env, cwd=tmp_path, timeout=120
    ).stdout
    assert out.split() == ["CPWLSystem", "Forcing"]
