"""The ``pwlreduce warmup`` sub-command and the ahead-of-time kernel it builds.

The kernel in this process is numba's JIT or, once ``pwlreduce warmup`` has built it, the
ahead-of-time module (:mod:`pwlreduce.engine._jit`); the tests hold for both, and one compares
the two on a real command.
"""

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np

from pwlreduce.cli import main
from pwlreduce.cli.warmup import ENTRY_POINTS
from pwlreduce.engine import _aot, _jit
from pwlreduce.engine import _kernels as K

SRC = Path(__file__).resolve().parents[1] / "src"


def run(capsys, *argv):
    code = main([str(a) for a in argv])
    out, err = capsys.readouterr()
    return code, out, err


def test_entry_points_are_the_kernel_functions_python_calls():
    expected = {"propagate", "dense_modal", "modal_prepare", "omega_sensitivity"}
    assert set(ENTRY_POINTS) == set(_aot.ENTRY_POINTS) == expected
    for name in ENTRY_POINTS:
        fn = getattr(K, name)
        if _jit.AOT is None:
            assert hasattr(fn, "signatures"), name  # a numba dispatcher
        else:
            assert fn is getattr(_jit.AOT, name)  # the ahead-of-time function


def test_aot_module_name_follows_the_sources():
    name = _jit.aot_module_name()
    assert name.startswith(_jit.PREFIX) and len(name) == len(_jit.PREFIX) + 16
    assert name == _jit.aot_module_name()  # deterministic
    assert _aot.module_path().name.startswith(name + ".")


def test_warmup_json_reaches_every_entry_point(capsys):
    code, out, err = run(capsys, "warmup", "--json", "--no-aot")
    assert code == 0, err
    doc = json.loads(out)
    steps = {row["step"].split(" (")[0]: row for row in doc["steps"]}
    assert list(steps) == ["flow with Jacobian", "period map with watches", "Filippov run with sliding", "dense output"]
    assert int(steps["Filippov run with sliding"]["result"].split()[0]) > 0  # it slid
    assert int(steps["dense output"]["result"].split()[0]) == 20
    assert float(steps["period map with watches"]["result"].split("= ")[1]) > 0.0
    if _jit.AOT is None:
        assert doc["aot"]["status"] == "skipped"
        for name in ENTRY_POINTS:
            ep = doc["entry_points"][name]
            assert ep["signatures"] == 1, (name, ep)  # one specialisation serves every path
            assert ep["loaded"] + ep["compiled"] >= 1, (name, ep)
    else:
        assert doc["aot"]["status"] == "loaded"
        assert doc["numba_cache"] is None
    assert doc["total_seconds"] >= max(row["seconds"] for row in doc["steps"])


def test_warmup_table(capsys):
    code, out, err = run(capsys, "warmup", "--no-aot")
    assert code == 0, err
    lines = out.splitlines()
    assert lines[0].startswith("warmup: the kernels of pwlreduce.engine._kernels (")
    assert any(line.strip().startswith("Filippov run with sliding") for line in lines)
    assert lines[-2].strip().startswith("ahead-of-time module: ")
    assert lines[-1].strip().startswith("total ") and lines[-1].endswith(" s")


def test_warmup_in_help(capsys):
    code, out, _ = run(capsys, "--help")
    assert code == 0
    assert "warmup" in out


def _simulate_csv(tmp_path, name, env):
    argv = [
        sys.executable,
        "-m",
        "pwlreduce",
        "simulate",
        "bilinear-damping",
        "--eps",
        "0.01",
        "--set",
        "c_plus=0.01,c_minus=1.8",
        "--omega",
        "0.94",
        "--variant",
        "discontinuous",
        "--t-end",
        "40",
        "--samples",
        "400",
        "--out",
        name,
        "--events",
        name + ".events",
    ]
    proc = subprocess.run(argv, cwd=tmp_path, env=env, capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr
    return (tmp_path / name).read_text(), (tmp_path / (name + ".events")).read_text()


def test_jit_and_the_current_kernel_write_identical_files(tmp_path):
    # a Filippov simulation (sliding, dense output) through numba's JIT and through whatever this
    # installation uses (the ahead-of-time module after `pwlreduce warmup`): the same bytes
    env = dict(os.environ, PYTHONPATH=str(SRC) + os.pathsep + os.environ.get("PYTHONPATH", ""))
    env.pop("PWLREDUCE_NO_AOT", None)
    current = _simulate_csv(tmp_path, "current.csv", env)
    jit = _simulate_csv(tmp_path, "jit.csv", dict(env, PWLREDUCE_NO_AOT="1"))
    assert current == jit
    rows = np.array([line.split(",") for line in current[0].splitlines()[1:]], float)
    assert rows.shape == (400, 5)
    assert "sliding-start" in current[1]
