"""The ``pwlreduce warmup`` sub-command: every kernel entry point reached, and its report."""

import json

from pwlreduce.cli import main
from pwlreduce.cli.warmup import ENTRY_POINTS
from pwlreduce.simulate import _kernels as K


def run(capsys, *argv):
    code = main([str(a) for a in argv])
    out, err = capsys.readouterr()
    return code, out, err


def test_entry_points_are_the_dispatchers_python_calls():
    # every numba dispatcher of the kernel that the Python layer calls is warmed up
    assert set(ENTRY_POINTS) == {"propagate", "dense_modal"}
    for name in ENTRY_POINTS:
        assert hasattr(getattr(K, name), "signatures"), name


def test_warmup_json_reaches_every_entry_point(capsys):
    code, out, err = run(capsys, "warmup", "--json")
    assert code == 0, err
    doc = json.loads(out)
    steps = {row["step"].split(" (")[0]: row for row in doc["steps"]}
    assert list(steps) == ["flow with Jacobian", "period map with watches", "Filippov run with sliding",
                           "dense output"]
    assert int(steps["Filippov run with sliding"]["result"].split()[0]) > 0  # it slid
    assert int(steps["dense output"]["result"].split()[0]) == 20
    assert float(steps["period map with watches"]["result"].split("= ")[1]) > 0.0
    for name in ENTRY_POINTS:
        ep = doc["entry_points"][name]
        assert ep["signatures"] >= 1, (name, ep)
        assert ep["loaded"] + ep["compiled"] >= 1, (name, ep)  # this process compiled or loaded it
    assert isinstance(doc["cache"], str) and doc["cache"]
    assert doc["total_seconds"] >= max(row["seconds"] for row in doc["steps"])


def test_warmup_table(capsys):
    code, out, err = run(capsys, "warmup")
    assert code == 0, err
    lines = out.splitlines()
    assert lines[0].startswith("warmup: numba kernels of pwlreduce.simulate._kernels (cache: ")
    assert any(line.strip().startswith("Filippov run with sliding") for line in lines)
    assert "propagate: " in lines[-2] and "dense_modal: " in lines[-2]
    assert lines[-1].strip().startswith("total ") and lines[-1].endswith(" s")


def test_warmup_in_help(capsys):
    code, out, _ = run(capsys, "--help")
    assert code == 0
    assert "warmup" in out
