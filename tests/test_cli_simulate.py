"""The ``pwlreduce simulate`` sub-command: CSV outputs, sliding intervals, options, one-line errors."""

import csv
from pathlib import Path

import numpy as np
import pytest

from pwlreduce.cli import main
from pwlreduce.engine import simulate
from pwlreduce.models import bilinear_damping
from pwlreduce.reduction import build_model

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"
FIG2 = ["bilinear-damping", "--eps", "0.01", "--set", "c_plus=0.01,c_minus=1.8", "--omega", "0.94"]


def run(capsys, *argv):
    code = main([str(a) for a in argv])
    out, err = capsys.readouterr()
    return code, out, err


def read_csv(path):
    with open(path, newline="") as fh:
        rows = list(csv.reader(fh))
    return rows[0], rows[1:]


def test_discontinuous_rom_lists_the_sliding_intervals(capsys, tmp_path):
    traj, events = tmp_path / "traj.csv", tmp_path / "events.csv"
    code, out, err = run(
        capsys, "simulate", *FIG2, "--variant", "discontinuous", "--t-end", 60, "--out", traj, "--events", events
    )
    assert code == 0, err
    assert err == ""
    head, rows = read_csv(traj)
    assert head == ["t", "x1", "x2", "y1", "y2"]
    data = np.array(rows, float)
    assert data.shape == (2000, 5)  # default N = 2000, all full-model states
    assert data[0, 0] == 0.0 and data[-1, 0] == 60.0
    np.testing.assert_allclose(data[0, 1:3], 0.0, atol=1e-15)  # from rest
    head, rows = read_csv(events)
    assert head == ["t", "surface", "kind", "element"]
    assert {r[3] for r in rows} == {"h"}  # the one element's switching function (Eq. 5)
    kinds = [r[2] for r in rows]
    assert set(kinds) <= {"crossing", "sliding-start", "sliding-end"}
    starts = [float(r[0]) for r in rows if r[2] == "sliding-start"]
    ends = [float(r[0]) for r in rows if r[2] == "sliding-end"]
    # the same run through the library
    rom = build_model(bilinear_damping(eps=0.01, c_plus=0.01, c_minus=1.8), "discontinuous")
    tr = simulate(rom, (0, 60), omega=0.94)
    assert len(starts) == len(ends) == len(tr.sliding_intervals) >= 5
    np.testing.assert_array_equal(starts, [a for a, _, _ in tr.sliding_intervals])
    np.testing.assert_array_equal(ends, [b for _, b, _ in tr.sliding_intervals])
    np.testing.assert_array_equal(data[:, 1:], tr.y_full)
    assert all(r[1] == tr.surface_names[0] for r in rows)
    assert f"{len(tr.sliding_intervals)} sliding intervals" in out


@pytest.mark.parametrize("variant", ["full", "critical", "min", "max", "auto"])
def test_continuous_models_have_no_sliding_rows(variant, capsys, tmp_path):
    traj, events = tmp_path / "traj.csv", tmp_path / "events.csv"
    code, out, err = run(
        capsys,
        "simulate",
        *FIG2,
        "--variant",
        variant,
        "--t-end",
        30,
        "--samples",
        301,
        "--x0",
        "0.01,0,0,0" if variant == "full" else "0.01,0",
        "--out",
        traj,
        "--events",
        events,
    )
    assert code == 0, err
    head, rows = read_csv(traj)
    assert head == ["t", "x1", "x2", "y1", "y2"] and len(rows) == 301
    _, ev = read_csv(events)
    assert ev and all(r[2] == "crossing" for r in ev)
    assert "0 sliding intervals" in out


def test_full_model_matches_the_library(capsys, tmp_path):
    traj = tmp_path / "traj.csv"
    code, _, err = run(
        capsys,
        "simulate",
        *FIG2,
        "--variant",
        "full",
        "--t-end",
        20,
        "--samples",
        50,
        "--x0",
        "0.1,0,0,0",
        "--out",
        traj,
    )
    assert code == 0, err
    _, rows = read_csv(traj)
    model = build_model(bilinear_damping(eps=0.01, c_plus=0.01, c_minus=1.8), "full")
    tr = simulate(model, (0, 20), [0.1, 0, 0, 0], omega=0.94, n_samples=50)
    np.testing.assert_array_equal(np.array(rows, float)[:, 1:], tr.y_full)


def test_rom_accepts_a_full_initial_state_and_order(capsys, tmp_path):
    a, b, c = tmp_path / "a.csv", tmp_path / "b.csv", tmp_path / "c.csv"
    assert run(capsys, "simulate", *FIG2, "--variant", "min", "--t-end", 10, "--x0", "0.1,0.2", "--out", a)[0] == 0
    assert run(capsys, "simulate", *FIG2, "--variant", "min", "--t-end", 10, "--x0", "0.1,0.2,5,6", "--out", b)[0] == 0
    assert a.read_text() == b.read_text()
    code, _, err = run(
        capsys, "simulate", *FIG2, "--variant", "discontinuous", "--order", "exact", "--t-end", 10, "--out", c
    )
    assert code == 0, err


def test_system_file_and_plot(capsys, tmp_path):
    traj, png = tmp_path / "traj.csv", tmp_path / "th.png"
    code, out, err = run(
        capsys,
        "simulate",
        "--system",
        EXAMPLES / "quarter_car.toml",
        "--eps",
        "0.01",
        "--set",
        "c_plus=1.8,c_minus=0.01",
        "--variant",
        "discontinuous",
        "--omega",
        "0.94",
        "--t-end",
        40,
        "--samples",
        400,
        "--out",
        traj,
        "--plot",
        png,
    )
    assert code == 0, err
    assert png.stat().st_size > 1000 and png.read_bytes()[:4] == b"\x89PNG"
    head, rows = read_csv(traj)
    assert len(head) == 5 and len(rows) == 400


@pytest.mark.parametrize(
    "argv, needle",
    [
        (["--variant", "discontinuous", "--t-end", "10"], "--omega"),  # missing --omega (FIG2 gives it)
        (["--variant", "bogus", "--t-end", "10"], "--variant"),
        (["--variant", "min", "--t-end", "-1"], "--t-end"),
        (["--variant", "min", "--t-end", "10", "--samples", "1"], "--samples"),
        (["--variant", "min", "--t-end", "10", "--x0", "1,2,3"], "--x0"),
        (["--variant", "min", "--t-end", "10", "--x0", "a,b"], "--x0"),
        (["--variant", "min", "--t-end", "10", "--set", "nope=1"], "nope"),
        (["--variant", "min", "--t-end", "10", "--order", "-2"], "--order"),
    ],
)
def test_bad_input_exits_2_with_one_line(argv, needle, capsys, tmp_path):
    base = FIG2 if needle != "--omega" else FIG2[:-2]
    code, out, err = run(capsys, "simulate", *base, *argv, "--out", tmp_path / "t.csv")
    assert code == 2
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("pwlreduce: error:") and needle in lines[0]
    assert "Traceback" not in err


def test_unwritable_output_is_one_line(capsys, tmp_path):
    code, _, err = run(capsys, "simulate", *FIG2, "--variant", "min", "--t-end", 5, "--out", tmp_path / "no" / "t.csv")
    assert code == 2 and err.startswith("pwlreduce: error: cannot write") and len(err.strip().splitlines()) == 1
