"""Hostile input through the command line: every case exits 2 with one line ``pwlreduce: error: …``.

Each case runs ``python -m pwlreduce`` in a subprocess with a timeout (a hang is a failure, not a
stuck suite); the cases run a few at a time in one module fixture so the file stays short.  The
second half tests the helpers behind them (atomic writes, output checks, budgets, the deadline,
the last-resort handler) in-process.
"""

from __future__ import annotations

import os
import subprocess
import sys
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import pytest

from pwlreduce import _util
from pwlreduce.cli import main
from pwlreduce.errors import ParameterError, WorkLimitError

SRC = Path(__file__).resolve().parents[1] / "src"
EXAMPLES = Path(__file__).resolve().parents[1] / "examples"
TIMEOUT = 60

BASE_TOML = """\
name = "tiny"
eps = 0.05
[parameters]
a = 1.0
[blocks]
A = [[0, 1], [-1, -0.1]]
B = [[0], [B10]]
C_plus = [[1, 0]]
C_minus = [[2, 0]]
D = -1
[switching]
normal = [1, 0, 0]
[[forcing]]
state = "x2"
kind = "cos"
amplitude = 1
"""


def toml(d: Path, name: str, b10: str = "1", extra: str = "", a: str = "1.0", a00: str = "0") -> str:
    text = BASE_TOML.replace("B10", b10).replace("a = 1.0", f"a = {a}").replace("[[0, 1]", f"[[{a00}, 1]") + extra
    path = d / f"{name}.toml"
    path.write_text(text)
    return str(path)


CLEARANCE_TOML = (SRC / "pwlreduce" / "examples" / "clearance.toml").read_text()


def edited_toml(d: Path, name: str, old: str, new: str, base: str = CLEARANCE_TOML) -> str:
    """A system file: ``base`` (the shipped clearance file, two elements) with ``old`` replaced by ``new``."""
    assert old in base, old
    path = d / f"{name}.toml"
    path.write_text(base.replace(old, new, 1))
    return str(path)


def frc_csv(d: Path, name: str, omegas) -> str:
    path = d / name
    rows = ["omega,period,x1_max,x1_min"] + [f"{w},1,{1 + w},{-1 - w}" for w in omegas]
    path.write_text("\n".join(rows) + "\n")
    return str(path)


SIM = ["simulate", "bilinear-damping", "--variant", "full", "--omega", "1", "--t-end", "2"]
FRC = ["frc", "bilinear-damping", "--omega", "1:1.1:0.1"]


def cases(d: Path) -> dict[str, tuple[list[str], str]]:
    """{case: (argv, text the error line must contain)}."""
    out = str(d / "t.csv")
    A, B = frc_csv(d, "A.csv", [0.9, 1.0, 1.1]), frc_csv(d, "B.csv", [1.0, 1.2])
    return {
        # arithmetic failures that were tracebacks
        "set-m-zero": (["check", "bilinear-damping", "--set", "m=0"], "is a mass: it must be > 0, got 0.0"),
        "toml-1/a-with-a-zero": (
            ["check", "--system", toml(d, "div0", '"1/a"', a="0.0")],
            "1/a, cannot be evaluated at a = 0",
        ),
        "toml-1e400": (["check", "--system", toml(d, "ovf", '"1e400"')], "'blocks.B[1][0]' is too large"),
        # overflow reported as overflow, at construction, with the entry
        "set-k-1e308": (["check", "bilinear-damping", "--set", "k=1e308"], "entry A+[1,0] of K_plus is -1e+308"),
        "set-m-1e-300": (["check", "bilinear-damping", "--set", "m=1e-300"], "at most 1e+100 in magnitude"),
        "toml-A-1e308-check": (
            ["check", "--system", toml(d, "huge", a00="1e308")],
            "entry A+[0,0] of K_plus is 1e+308",
        ),
        "toml-A-1e308-simulate": (
            [*SIM[:1], "--system", toml(d, "huge2", a00="1e308"), *SIM[2:], "--out", out],
            "entry A+[0,0]",
        ),
        # outputs checked before any work
        "plot-unwritable": (
            [*SIM, "--out", str(d / "never.csv"), "--plot", "/proc/x.png"],
            "cannot write --plot file /proc/x.png",
        ),
        "out-in-missing-dir": ([*SIM, "--out", str(d / "no" / "t.csv")], "no such directory"),
        "out-is-events": ([*SIM, "--out", out, "--events", out], "--out and --events name the same file"),
        "frc-out-is-plot": ([*FRC, "--out", str(d / "f.csv"), "--plot", str(d / "f.csv")], "the same file"),
        "error-out-is-input": (["error", A, A, "--out", A], "is the input REF"),
        # refused arguments
        "derive-negative-omega": (["derive", "bilinear-damping", "--omega", "-1"], "argument --omega"),
        "error-different-grids": (["error", A, B, "--out", str(d / "E.csv")], "1 of the 3 frequencies of REF"),
        # runaway work and memory, refused up front with the figure and the override
        "frc-1e8-periods": ([*FRC, "--periods", "100000000", "--out", str(d / "f.csv")], "or --force to run it anyway"),
        "frc-record-1e8": ([*FRC, "--record", "100000000", "--out", str(d / "f.csv")], "needs about 5.96 GiB"),
        "frc-grid-1e9-points": (
            ["frc", "bilinear-damping", "--omega", "1:2:1e-9", "--out", str(d / "f.csv")],
            "more than the limit of 1000000",
        ),
        "simulate-1e9-samples": ([*SIM, "--samples", "1000000000", "--out", out], "more than half the physical memory"),
        "simulate-3e7-samples": (
            [*SIM, "--samples", "30000000", "--out", out],
            "--samples 30000000 needs about 4.02 GiB",
        ),
        "chain-100000-bodies": (["check", "chain", "--set", "n_slow=100000"], "(200004 states) needs about"),
        # bounded symbolic work, pointing to the numeric path
        "derive-order-30": (["derive", "bilinear-damping", "--order", "30", "--json"], "beyond the limit of order 8"),
        "derive-chain-40-40": (["derive", "chain", "--set", "n_slow=40,n_fast=40", "--json"], "for 160 states"),
        "derive-deadline": (["derive", "bilinear-stiffness", "--order", "7", "--time-limit", "1"], "--time-limit 1 s"),
        # hostile system files
        "toml-9**9**9": (["check", "--system", toml(d, "pow", '"9**9**9"')], "exponent above 64"),
        "toml-long-expression": (
            ["check", "--system", toml(d, "long", '"' + "+".join(["a"] * 600) + '"')],
            "at most 1000 are allowed",
        ),
        "toml-harmonic-1000": (["check", "--system", toml(d, "h3", extra="harmonic = 1000\n")], "integer in 1..64"),
        "toml-harmonic-1e6": (["check", "--system", toml(d, "h6", extra="harmonic = 1000000\n")], "integer in 1..64"),
        # the earlier bad-input set (tests/test_cli*.py), now also through a real process
        "unknown-model": (["derive", "quarter-bus"], "unknown model 'quarter-bus'"),
        "set-not-number": (["check", "bilinear-damping", "--set", "c_plus=fast"], "must be a number"),
        "missing-file": (["check", "--system", str(d / "missing.toml")], "missing.toml"),
        "bad-eps": (["check", "bilinear-damping", "--eps", "-1"], "--eps"),
        "simulate-bad-x0": ([*SIM, "--x0", "1,2,3", "--out", out], "--x0"),
        # round two (issue 25): extreme numbers in elements, element names, ε, options that do not combine
        "toml-normal-literal-1e308": (
            ["check", "--system", edited_toml(d, "n308", "normal = { x1 = 1 }", "normal = { x1 = 1e308 }")],
            "key 'element[0].normal.x1' is too large: 1e+308 is a number of magnitude above 1e100",
        ),
        "toml-switching-normal-1e308": (
            [
                "check",
                "--system",
                edited_toml(d, "s308", "normal = [1, 0, 0]", "normal = [1e308, 0, 0]", BASE_TOML.replace("B10", "1")),
            ],
            "key 'switching.normal[0]' is too large",
        ),
        "toml-gain-literal-1e200": (
            [
                "check",
                "--system",
                edited_toml(d, "g200", 'gain = { x2 = "-k_c/m"', 'gain = { x2 = -1e200, y1 = "-k_c/m"'),
            ],
            "key 'element[0].gain.x2' is too large",
        ),
        "toml-offset-literal-1e200": (
            ["check", "--system", edited_toml(d, "o200", 'offset = "-gap"', "offset = -1e200")],
            "key 'element[0].offset' is too large",
        ),
        "toml-element-named-like-a-region": (
            ["check", "--system", edited_toml(d, "pm", 'name = "gap+"', 'name = "+-"')],
            "key 'element[0].name' is '+-', which looks like a region label",
        ),
        "toml-eps-1e-300": (
            ["check", "--system", edited_toml(d, "e300", "eps = 0.01", "eps = 1e-300")],
            "key 'eps' must be at least 1e-12",
        ),
        "eps-1e-300": (["check", "bilinear-damping", "--eps", "1e-300"], "argument --eps: must be at least 1e-12"),
        "set-negative-damping": (["check", "bilinear-damping", "--set", "c_plus=-1"], "is a damping: it must be ≥ 0"),
        "study-workers-and-dask": (
            [
                "study",
                "bilinear-damping",
                "--grid",
                "c_plus=0.1:0.2:2",
                "--omega",
                "1:1.1:0.1",
                "--variant",
                "auto",
                "--workers",
                "2",
                "--dask",
                "tcp://127.0.0.1:1",
                "--out",
                str(d / "s.nc"),
            ],  # fmt: skip
            "--workers and --dask cannot be combined",
        ),
        "simulate-stiff-stop-stalls": (
            [
                "simulate",
                "clearance",
                "--set",
                "k_c=1e14",
                "--variant",
                "full",
                "--omega",
                "1",
                "--t-end",
                "20",
                "--out",
                out,
            ],  # fmt: skip
            "perturb the initial state (--x0), or make the model less stiff (in the system file or with --set)",
        ),
    }


def _run(argv: list[str]) -> tuple[int | None, str, str]:
    env = dict(os.environ, PYTHONPATH=str(SRC), COLUMNS="200")
    try:
        p = subprocess.run(
            [sys.executable, "-m", "pwlreduce", *argv], capture_output=True, text=True, timeout=TIMEOUT, env=env
        )
    except subprocess.TimeoutExpired:
        return None, "", f"timed out after {TIMEOUT} s"
    return p.returncode, p.stdout, p.stderr


@pytest.fixture(scope="module")
def results(tmp_path_factory):
    d = tmp_path_factory.mktemp("hostile")
    table = cases(d)
    with ThreadPoolExecutor(max_workers=3) as pool:
        done = dict(zip(table, pool.map(_run, (argv for argv, _ in table.values()))))
    return d, table, done


def _names() -> list[str]:
    import tempfile

    with tempfile.TemporaryDirectory() as d:
        return sorted(cases(Path(d)))


@pytest.mark.parametrize("case", _names())
def test_hostile_input_is_one_error_line(case, results):
    d, table, done = results
    code, out, err = done[case]
    needle = table[case][1]
    assert code == 2, f"exit {code}: {err[-2000:]}"
    lines = err.splitlines()
    assert len(lines) == 1, err
    assert lines[0].startswith("pwlreduce: error: "), err
    assert needle in lines[0], lines[0]
    assert "Traceback" not in err


def test_no_output_written_before_a_refused_plot(results):
    d, _, _ = results
    assert not (d / "never.csv").exists()  # the --plot path is checked before the CSV is computed


def test_a_clearance_of_gap_1e9_keeps_its_regions(tmp_path):
    # the region search's LP works in units of the offsets: the three regions of the clearance stay
    out = tmp_path / "g.csv"
    code, stdout, err = _run(
        [
            "simulate",
            "clearance",
            "--set",
            "gap=1e9",
            "--variant",
            "auto",
            "--omega",
            "1",
            "--t-end",
            "5",
            "--out",
            str(out),
        ]  # fmt: skip
    )
    assert code == 0, err
    assert "empty sequence" not in err and out.read_text().startswith("t,x1,")


def test_x0_may_start_with_a_negative_number(tmp_path, capsys):
    out = tmp_path / "x.csv"
    assert main([*SIM, "--samples", "5", "--x0", "-0.17,0,0,0", "--out", str(out)]) == 0
    first = [float(v) for v in out.read_text().splitlines()[1].split(",")]
    assert first[0] == 0.0 and first[1] == pytest.approx(-0.17, abs=1e-15)
    capsys.readouterr()
    assert "--x0 -0.17,0 (or --x0=-0.17,0)" in " ".join(_help(["simulate", "--help"]).split())


def _help(argv: list[str]) -> str:
    import contextlib
    import io

    buf = io.StringIO()
    with contextlib.redirect_stdout(buf):
        main(argv)
    return buf.getvalue()


# -- in-process: the helpers ----------------------------------------------------------------------
def test_atomic_write_keeps_the_old_file_when_writing_fails(tmp_path):
    path = tmp_path / "traj.csv"
    path.write_text("old\n")

    def half_then_die(tmp):
        Path(tmp).write_text("half a fi")
        raise KeyboardInterrupt  # a run killed mid-write

    with pytest.raises(KeyboardInterrupt):
        _util.atomic_write(path, half_then_die)
    assert path.read_text() == "old\n"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["traj.csv"]  # no temporary left behind
    with pytest.raises(RuntimeError):
        with _util.atomic_open(path) as fh:
            fh.write("new")
            raise RuntimeError("disk full")
    assert path.read_text() == "old\n"
    _util.atomic_write(path, "new\n")
    assert path.read_text() == "new\n"
    _util.atomic_write(path, b"\x89PNG")
    assert path.read_bytes() == b"\x89PNG"
    mask = os.umask(0)
    os.umask(mask)
    assert path.stat().st_mode & 0o777 == 0o666 & ~mask  # not mkstemp's 0600


def test_atomic_write_names_the_path_on_failure(tmp_path):
    with pytest.raises(OSError, match=r"cannot write .*nodir.*x\.csv"):
        _util.atomic_write(tmp_path / "nodir" / "x.csv", "a")


def test_check_writable(tmp_path):
    assert _util.check_writable(tmp_path / "new.csv", "--out file") is False
    (tmp_path / "old.csv").write_text("x")
    assert _util.check_writable(tmp_path / "old.csv", "--out file") is True
    with pytest.raises(OSError, match="is a directory"):
        _util.check_writable(tmp_path, "--out file")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["old.csv"]


def test_overwriting_an_output_is_said_once_on_stderr(tmp_path, capsys):
    out = tmp_path / "t.csv"
    argv = [*SIM, "--samples", "50", "--out", str(out)]
    assert main(argv) == 0
    assert "overwriting" not in capsys.readouterr().err
    first = out.read_text()
    assert main(argv) == 0
    err = capsys.readouterr().err
    assert err.splitlines() == [f"pwlreduce: overwriting {out}"]
    assert out.read_text() == first


def test_grid_parsers_refuse_huge_grids():
    with pytest.raises(ParameterError, match="1e\\+09 points"):
        _util.step_range("1:2:1e-9")
    with pytest.raises(ParameterError, match="COUNT '1e9' is more than the limit"):
        _util.count_range("0.01:0.1:1e9", "study grid")
    assert _util.count_range("0.01:0.1:10", "study grid").size == 10


def test_memory_budget(monkeypatch):
    monkeypatch.setattr(_util, "physical_memory", lambda: 16 * 1024**3)
    _util.check_memory(1024, "a small result")
    with pytest.raises(WorkLimitError, match=r"needs about 3 GiB, more than the budget of 2 GiB; use --force"):
        _util.check_memory(3 * 1024**3, "it", "use --force")
    _util.check_memory(3 * 1024**3, "it", "use --force", force=True)  # forced: within half of 16 GiB
    with pytest.raises(WorkLimitError, match=r"9 GiB, more than half the physical memory \(8 GiB\)"):
        _util.check_memory(9 * 1024**3, "it", force=True)


def test_deadline_interrupts_pure_python_work():
    t0 = time.monotonic()
    with pytest.raises(WorkLimitError, match="too slow"):
        with _util.deadline(0.2, "too slow"):
            while True:
                pass
    assert time.monotonic() - t0 < 30  # interrupted, not run to completion
    with _util.deadline(5, "unused"):  # a finished block leaves no timer behind
        pass
    import signal

    assert signal.getitimer(signal.ITIMER_REAL) == (0.0, 0.0)


def test_unexpected_exceptions_are_one_line_and_interrupts_exit_130(monkeypatch, capsys):
    from pwlreduce.cli import derive

    def boom(args):
        raise TypeError("something internal")

    monkeypatch.setattr(derive, "_cmd_derive", boom)
    assert main(["derive", "bilinear-damping"]) == 2
    err = capsys.readouterr().err.splitlines()
    assert len(err) == 1 and err[0].startswith("pwlreduce: error: unexpected TypeError: something internal")

    def memory(args):
        raise MemoryError("Unable to allocate 29 TiB")

    monkeypatch.setattr(derive, "_cmd_derive", memory)
    assert main(["derive", "bilinear-damping"]) == 2
    err = capsys.readouterr().err.splitlines()
    assert err == [
        "pwlreduce: error: out of memory (unable to allocate 29 TiB): reduce the problem size "
        "(grid, samples, periods, states)"
    ]

    def interrupted(args):
        raise KeyboardInterrupt

    monkeypatch.setattr(derive, "_cmd_derive", interrupted)
    assert main(["derive", "bilinear-damping"]) == 130
    assert capsys.readouterr().err == "pwlreduce: interrupted\n"
