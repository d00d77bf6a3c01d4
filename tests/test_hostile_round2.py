"""Round two of hostile input (issue 25), mostly where results reach disk: devices, FIFOs,
symbolic links, outputs that are an input, the temporaries a killed write leaves, a full disk,
system files that are not files, and the event budget's option.

The command-line cases run ``python -m pwlreduce`` in a subprocess, as tests/test_hostile.py does.
"""

from __future__ import annotations

import os
import stat
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest
from test_hostile import SIM, SRC, TIMEOUT, toml

from pwlreduce import _util

FRC = ["frc", "--variant", "full", "--omega", "1:1.1:0.1"]


def _run(argv: list[str]) -> subprocess.CompletedProcess:
    env = dict(os.environ, PYTHONPATH=str(SRC), COLUMNS="200")
    return subprocess.run(
        [sys.executable, "-m", "pwlreduce", *argv], capture_output=True, text=True, timeout=TIMEOUT, env=env
    )


def _one_error(p: subprocess.CompletedProcess, needle: str) -> None:
    assert p.returncode == 2, p.stderr
    lines = p.stderr.splitlines()
    assert len(lines) == 1 and lines[0].startswith("pwlreduce: error: "), p.stderr
    assert needle in lines[0], lines[0]


# -- an output that is an input ------------------------------------------------------------------
@pytest.mark.parametrize("flag", ["--out", "--plot"])
def test_simulate_refuses_to_write_over_its_system_file(tmp_path, flag):
    system = toml(tmp_path, "sys")
    before = Path(system).read_text()
    out = ["--out", str(tmp_path / "t.csv")] if flag == "--plot" else []
    p = _run(["simulate", "--system", system, *SIM[2:], *out, flag, system])
    _one_error(p, f"{flag} {system!r} is the input --system")
    assert Path(system).read_text() == before


def test_frc_refuses_to_write_over_its_system_file(tmp_path):
    system = toml(tmp_path, "sys")
    as_csv = tmp_path / "sys.csv"  # (a system file of any name is read)
    as_csv.write_text(Path(system).read_text())
    _one_error(_run([*FRC, "--system", str(as_csv), "--out", str(as_csv)]), "is the input --system")
    assert as_csv.read_text() == Path(system).read_text()
    before = Path(system).read_text()
    p = _run([*FRC, "--system", system, "--out", str(tmp_path / "f.csv"), "--plot", system])
    _one_error(p, "is the input --system")
    assert Path(system).read_text() == before
    assert not (tmp_path / "f.csv").exists()  # refused before any work


# -- devices, FIFOs and symbolic links -------------------------------------------------------------
def test_a_character_device_is_written_through_not_replaced(tmp_path):
    dev = tmp_path / "null"
    try:
        os.mknod(dev, stat.S_IFCHR | 0o666, os.makedev(1, 3))  # a /dev/null of our own
    except (PermissionError, OSError) as exc:
        pytest.skip(f"cannot make a device node here: {exc}")
    p = _run([*SIM, "--out", str(dev)])
    assert p.returncode == 0, p.stderr
    assert "overwriting" not in p.stderr
    assert stat.S_ISCHR(os.lstat(dev).st_mode)
    _util.atomic_write(dev, lambda tmp: Path(tmp).write_text("x"))  # a writer that makes its own file
    assert stat.S_ISCHR(os.lstat(dev).st_mode)


def test_a_fifo_is_written_through_to_its_reader(tmp_path):
    fifo = tmp_path / "pipe.csv"
    os.mkfifo(fifo)
    got: list[str] = []
    reader = threading.Thread(target=lambda: got.append(fifo.read_text()))
    reader.start()
    time.sleep(0.1)  # (the reader opens first; a writer before it would be refused, see below)
    p = _run([*SIM, "--out", str(fifo)])
    reader.join(timeout=TIMEOUT)
    assert p.returncode == 0, p.stderr
    assert got and got[0].splitlines()[0].startswith("t,")
    assert stat.S_ISFIFO(os.lstat(fifo).st_mode)


def test_a_fifo_without_a_reader_is_refused_at_once(tmp_path):
    fifo = tmp_path / "pipe.csv"
    os.mkfifo(fifo)
    t0 = time.perf_counter()
    with pytest.raises(OSError, match="FIFO that no process reads"):
        _util.atomic_write(fifo, "x\n")
    assert time.perf_counter() - t0 < TIMEOUT
    assert stat.S_ISFIFO(os.lstat(fifo).st_mode)


def test_a_symbolic_link_is_followed_and_its_target_replaced(tmp_path):
    (tmp_path / "data").mkdir()
    target = tmp_path / "data" / "t.csv"
    target.write_text("old\n")
    link = tmp_path / "t.csv"
    link.symlink_to(target)
    p = _run([*SIM, "--out", str(link)])
    assert p.returncode == 0, p.stderr
    assert link.is_symlink() and link.resolve() == target.resolve()
    assert target.read_text().splitlines()[0].startswith("t,")
    assert not [e for e in tmp_path.iterdir() if e.name.startswith(".")]  # the temporary went beside the target


def test_a_dangling_link_writes_its_target(tmp_path):
    link = tmp_path / "t.txt"
    link.symlink_to(tmp_path / "new.txt")
    _util.atomic_write(link, "x\n")
    assert link.is_symlink() and (tmp_path / "new.txt").read_text() == "x\n"


# -- temporaries left by a killed write --------------------------------------------------------------
def _dead_pid() -> int:
    p = subprocess.Popen([sys.executable, "-c", "pass"])
    p.wait()
    return p.pid


def test_stale_temporaries_of_an_output_are_removed_by_the_next_write(tmp_path):
    out = tmp_path / "t.csv"
    dead = tmp_path / f".t.csv.part-{_dead_pid()}-k3j2.csv"
    old_style = tmp_path / ".t.csv.ab12cd34.part.csv"  # (the unstamped name of earlier versions)
    fresh_old_style = tmp_path / ".t.csv.ef56gh78.part.csv"
    alive = tmp_path / f".t.csv.part-{os.getpid()}-zz.csv"  # a write in progress (this process)
    other = tmp_path / f".u.csv.part-{_dead_pid()}-k3j2.csv"  # another output's
    for f in (dead, old_style, fresh_old_style, alive, other):
        f.write_text("partial")
    hour_ago = time.time() - 2 * 3600
    os.utime(old_style, (hour_ago, hour_ago))
    p = _run([*SIM, "--out", str(out)])
    assert p.returncode == 0, p.stderr
    assert not dead.exists() and not old_style.exists()
    assert fresh_old_style.exists() and alive.exists() and other.exists()
    assert out.read_text().startswith("t,")


def test_a_killed_write_leaves_a_temporary_the_next_run_removes(tmp_path):
    out = tmp_path / "big.csv"
    code = (
        "import os, signal, sys\n"
        "from pwlreduce import _util\n"
        "with _util.atomic_open(sys.argv[1]) as fh:\n"
        "    fh.write('x' * 1000)\n"
        "    fh.flush()\n"
        "    os.kill(os.getpid(), signal.SIGKILL)\n"
    )
    env = dict(os.environ, PYTHONPATH=str(SRC))
    p = subprocess.run([sys.executable, "-c", code, str(out)], env=env, timeout=TIMEOUT)
    assert p.returncode == -9
    left = [e for e in tmp_path.iterdir() if e.name.startswith(".big.csv.part-")]
    assert len(left) == 1 and not out.exists()
    _util.atomic_write(out, "done\n")
    assert out.read_text() == "done\n"
    assert not [e for e in tmp_path.iterdir() if e.name.startswith(".big.csv.")]


# -- system files that are not files ------------------------------------------------------------------
def test_a_system_file_from_a_device_or_fifo_is_refused_at_once(tmp_path):
    fifo = tmp_path / "sys.toml"
    os.mkfifo(fifo)
    for path in ("/dev/zero", str(fifo), str(tmp_path)):
        _one_error(_run(["check", "--system", path]), "not a regular file")


def test_a_huge_system_file_is_refused(tmp_path):
    big = Path(toml(tmp_path, "big"))
    big.write_text(big.read_text() + "#" * (2**20 + 10) + "\n")
    _one_error(_run(["check", "--system", str(big)]), "larger than 1 MiB")


# -- a full disk --------------------------------------------------------------------------------------
@pytest.fixture
def small_disk(tmp_path):
    """A 4 MiB tmpfs (root only: skipped elsewhere), filled by the test as it needs."""
    mnt = tmp_path / "disk"
    mnt.mkdir()
    try:
        p = subprocess.run(
            ["mount", "-t", "tmpfs", "-o", "size=4m", "tmpfs", str(mnt)], capture_output=True, timeout=30
        )
    except (OSError, subprocess.TimeoutExpired) as exc:
        pytest.skip(f"cannot mount a tmpfs: {exc}")
    if p.returncode != 0:
        pytest.skip(f"cannot mount a tmpfs: {p.stderr.decode().strip()}")
    try:
        yield mnt
    finally:
        subprocess.run(["umount", "-l", str(mnt)], capture_output=True, timeout=30)


def _fill(disk: Path, leave: int) -> None:
    free = os.statvfs(disk).f_bavail * os.statvfs(disk).f_frsize
    with open(disk / "filler", "ab") as fh:
        fh.write(b"\0" * max(free - leave, 0))


def test_a_full_disk_is_one_clean_error_that_names_the_path(small_disk):
    _fill(small_disk, leave=0)
    for out in ("f.csv", "f.nc"):
        path = small_disk / out
        p = _run([*FRC, "bilinear-damping", "--out", str(path)])
        _one_error(p, f"cannot write {path}: No space left on device")
        assert not path.exists()
        assert not [e for e in small_disk.iterdir() if e.name.startswith(".")]


def test_a_study_on_a_full_disk_keeps_its_last_checkpoint(small_disk):
    out = small_disk / "s.nc"
    study = ["study", "bilinear-damping", "--grid", "eps=0.05", "--variant", "min", "--omega", "1", "--periods", "2",
             "--record", "1", "--no-progress", "--workers", "1", "--out", str(out)]  # fmt: skip
    assert _run(study).returncode == 0
    before = out.read_bytes()
    _fill(small_disk, leave=64 * 1024)
    p = _run(study)  # (a resume with nothing left to compute writes the file again)
    assert p.returncode != 0 and p.returncode > 0, p.stderr  # no crash (a signal is a negative code)
    assert "No space left on device" in p.stderr and str(out) in p.stderr and "Traceback" not in p.stderr
    assert out.read_bytes() == before


def test_write_dataset_refuses_a_disk_without_room_before_writing(tmp_path, monkeypatch):
    xr = pytest.importorskip("xarray")
    import numpy as np

    from pwlreduce.studies.store import write_dataset

    path = tmp_path / "s.nc"
    ds = xr.Dataset({"a": ("x", np.arange(1000.0))})
    write_dataset(ds, path)
    before = path.read_bytes()
    import shutil

    monkeypatch.setattr(shutil, "disk_usage", lambda p: shutil._ntuple_diskusage(10**9, 10**9 - 1000, 1000))
    with pytest.raises(OSError, match=r"cannot write .*s\.nc: No space left on device \(it needs about"):
        write_dataset(ds * 2, path)
    assert path.read_bytes() == before


# -- the event budget ----------------------------------------------------------------------------------
def test_the_event_budget_is_an_option_the_message_names(tmp_path):
    out = str(tmp_path / "t.csv")
    p = _run(["simulate", "bilinear-damping", "--variant", "full", "--omega", "1", "--t-end", "200", "--max-events",
              "10", "--out", out])  # fmt: skip
    _one_error(p, "more than max_events=10 switching events")
    assert "--max-events N" in p.stderr and not Path(out).exists()
    p = _run(["simulate", "bilinear-damping", "--variant", "full", "--omega", "1", "--t-end", "200", "--max-events",
              "1000", "--out", out])  # fmt: skip
    assert p.returncode == 0, p.stderr
    _one_error(_run([*SIM, "--max-events", "0", "--out", out]), "--max-events")


# -- small items (17) ---------------------------------------------------------------------------------
@pytest.mark.parametrize("command", ["simulate", "frc", "study"])
def test_a_plot_format_matplotlib_cannot_write_is_refused_before_any_work(tmp_path, command):
    out = tmp_path / ("s.nc" if command == "study" else "t.csv")
    argv = {
        "simulate": [*SIM, "--out", str(out)],
        "frc": [*FRC, "bilinear-damping", "--out", str(out)],
        "study": [
            "study",
            "bilinear-damping",
            "--grid",
            "eps=0.05",
            "--grid",
            "c_plus=0.1,0.2",
            "--variant",
            "min",
            "--omega",
            "1",
            "--no-progress",
            "--out",
            str(out),
        ],  # fmt: skip
    }[command]
    t0 = time.perf_counter()
    _one_error(_run([*argv, "--plot", str(tmp_path / "x.xyz")]), ".xyz is not an image format matplotlib writes")
    assert not out.exists() and time.perf_counter() - t0 < TIMEOUT


def test_reproduce_into_a_read_only_folder_says_it_cannot_write(tmp_path):
    mnt = tmp_path / "ro"
    mnt.mkdir()
    try:
        p = subprocess.run(["mount", "-t", "tmpfs", "-o", "size=1m,ro", "tmpfs", str(mnt)], capture_output=True,
                           timeout=30)  # fmt: skip
    except (OSError, subprocess.TimeoutExpired) as exc:
        pytest.skip(f"cannot mount a read-only tmpfs: {exc}")
    if p.returncode != 0:
        pytest.skip(f"cannot mount a read-only tmpfs: {p.stderr.decode().strip()}")
    try:
        r = _run(["reproduce", "--quick", "--out", str(mnt / "rep")])
        _one_error(r, "cannot write the report's folder")
        assert "Read-only file system" in r.stderr and "cannot read" not in r.stderr
    finally:
        subprocess.run(["umount", "-l", str(mnt)], capture_output=True, timeout=30)


def test_a_sweep_that_never_settles_says_so(tmp_path):
    p = _run(["frc", "bilinear-damping", "--omega", "10000:10002:1", "--out", str(tmp_path / "f.csv")])
    assert p.returncode == 0, p.stderr
    assert "no periodic response detected at 3 of 3 frequencies" in p.stdout and "raise --periods" in p.stdout
    assert "periods: 0:" not in p.stdout


# -- a saddle fast block (9) ------------------------------------------------------------------------
SADDLE = """\
name = "saddle"
eps = 0.05
[parameters]
k = 1.0
[blocks]
slow = ["x1", "x2"]
fast = ["y1", "y2"]
A = [[0, 1], [-1, -0.1]]
B = [[0, -1], [0, 0.1]]
C = [[0, 0], [1, 0.1]]
D = [[0, 1], ["-k", -0.1]]
[[element]]                   # softening: the fast block is a saddle where y1 >= 0
name = "soft"
normal = { y1 = 1 }
gain = { y2 = "2*k" }
[[forcing]]
state = "y1"
kind = "cos"
amplitude = "-Omega"
"""


def test_no_rom_of_a_system_with_a_saddle_fast_block(tmp_path):
    from pwlreduce import errors
    from pwlreduce.files.system_file import read_system_file
    from pwlreduce.reduction import build_model

    path = tmp_path / "saddle.toml"
    path.write_text(SADDLE)
    with pytest.warns(errors.RepellingManifoldWarning):
        system = read_system_file(path).build()
    assert list(system.repelling_regions()) == ["+"]
    for variant in ("auto", "min", "max", "far-field", "critical", "discontinuous"):
        with pytest.raises(errors.RepellingManifoldError, match=r"region\(s\) \+ does not attract"):
            build_model(system, variant)
    build_model(system, "full")  # the full model is what there is
    for variant in ("min", "auto"):
        p = _run(["frc", "--system", str(path), "--variant", variant, "--omega", "0.8:1:0.1", "--out",
                  str(tmp_path / "f.csv")])  # fmt: skip
        assert p.returncode == 2 and "no reduced model of saddle" in p.stderr and "use the full model" in p.stderr
    p = _run(["check", "--system", str(path)])
    assert "feasible" not in "\n".join(line for line in p.stdout.splitlines() if line.startswith("ROM"))


def test_a_variant_that_starts_with_a_region_label_needs_no_equals_sign(tmp_path):
    p = _run(
        ["frc", "bilinear-damping", "--variant", "-,max", "--omega", "1:1.1:0.1", "--out", str(tmp_path / "f.csv")]
    )
    assert p.returncode == 0, p.stderr
    assert (tmp_path / "f.csv").read_text().startswith("omega")


def test_continuation_spells_out_the_special_points(tmp_path):
    p = _run(["frc", "bilinear-stiffness", "--variant", "full", "--method", "continuation", "--omega", "1.9:2.3:0.05",
              "--out", str(tmp_path / "c.csv")])  # fmt: skip
    assert p.returncode == 0, p.stderr
    assert "period doubling at Ω = 2.1255" in p.stdout and " pd at" not in p.stdout and " bp at" not in p.stdout


def test_error_names_the_frequencies_it_leaves_out(tmp_path):
    ref, other = tmp_path / "ref.csv", tmp_path / "rom.csv"
    ref.write_text("omega,period,x1_max,x1_min\n0.9,1,1.9,-1.9\n1,1,0,0\n1.1,1,2.1,-2.1\n")
    other.write_text("omega,period,x1_max,x1_min\n0.9,1,1.8,-1.8\n1,1,0.1,-0.1\n1.1,1,2.0,-2.0\n")
    p = _run(["error", str(ref), str(other), "--out", str(tmp_path / "E.csv")])
    assert p.returncode == 0, p.stderr
    assert "E(Ω) is not a number at 1 of 3 frequencies" in p.stderr and "Ω = 1" in p.stderr


def test_frc_plot_output_is_chosen_and_checked_before_the_work(tmp_path):
    out, png = tmp_path / "f.csv", tmp_path / "f.png"
    _one_error(_run([*FRC, "bilinear-damping", "--out", str(out), "--plot", str(png), "--plot-output", "q"]),
               "--plot-output 'q' is not an output of the model; expected one of x1, x2, y1, y2")  # fmt: skip
    assert not out.exists()
    p = _run([*FRC, "bilinear-damping", "--out", str(out), "--plot", str(png), "--plot-output", "x2"])
    assert p.returncode == 0, p.stderr
    assert png.read_bytes()[:4] == b"\x89PNG"


# -- item 11: --events of a long run is streamed ---------------------------------------------------
def _peak_kb(tmp_path: Path, t_end: str) -> int:
    """Peak resident memory (kB) of a ``pwlreduce simulate … --events`` subprocess."""
    code = (
        "import resource, sys\n"
        "from pwlreduce.cli import main\n"
        "rc = main(sys.argv[1:])\n"
        "print('PEAK', resource.getrusage(resource.RUSAGE_SELF).ru_maxrss)\n"
        "sys.exit(rc)\n"
    )
    argv = ["simulate", "bilinear-stiffness", "--variant", "full", "--omega", "1", "--t-end", t_end,
            "--samples", "500", "--out", str(tmp_path / f"{t_end}.csv"), "--events", str(tmp_path / f"{t_end}.e.csv")]  # fmt: skip
    env = dict(os.environ, PYTHONPATH=str(SRC), OPENBLAS_NUM_THREADS="1")
    p = subprocess.run([sys.executable, "-c", code, *argv], capture_output=True, text=True, timeout=TIMEOUT, env=env)
    assert p.returncode == 0, p.stderr
    return int(next(ln.split()[1] for ln in p.stdout.splitlines() if ln.startswith("PEAK")))


def test_events_of_a_long_run_do_not_grow_its_memory(tmp_path):
    """95 thousand events (300 000 time units) peak within 12 MB of a 30-unit run: the events go to
    --events window by window (holding them all took 41 MB more before, the Event objects 220 MB)."""
    short, long = _peak_kb(tmp_path, "30"), _peak_kb(tmp_path, "300000")
    n_events = sum(1 for _ in open(tmp_path / "300000.e.csv")) - 1
    assert n_events > 90_000
    assert long - short < 12_000, (short, long)
