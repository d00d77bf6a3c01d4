"""``pwlreduce study`` robustness (issue 15), through the command line in a subprocess: bad input
fails up front (exit 2, one line, no file), a study of failed points exits 1, an existing file that
is not a study is left alone, an unreachable Dask scheduler fails without a file, and a study killed
with SIGTERM or SIGKILL takes its workers with it and resumes to the same result."""

import importlib.util
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from pwlreduce.studies import StudySpec, open_study, parse_grid, parse_range, run_study

SRC = Path(__file__).resolve().parents[1] / "src"
FAST = ["--omega", "1", "--periods", "2", "--record", "1", "--no-progress", "--workers", "1"]


def study(tmp_path, *argv, wait=True):
    env = dict(os.environ, PYTHONPATH=str(SRC) + os.pathsep + os.environ.get("PYTHONPATH", ""))
    cmd = [sys.executable, "-m", "pwlreduce", "study", *argv]
    if not wait:
        return subprocess.Popen(cmd, cwd=tmp_path, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    return subprocess.run(cmd, cwd=tmp_path, env=env, capture_output=True, text=True, timeout=300)


def one_error_line(proc) -> str:
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("pwlreduce: error: "), proc.stderr
    return lines[0]


@pytest.mark.parametrize(
    "args, message",
    [
        (["--grid", "eps=0.05", "--variant", "bogus"], "unknown variant 'bogus'"),
        (["--grid", "eps=0.05", "--variant", "min/max/min"], "variant 'min/max/min' gives 3 rules"),
        (["--grid", "eps=-0.1,0.1", "--variant", "min"], "axis 'eps' must have values > 0"),
        (["--grid", "eps=0:0.1:3", "--variant", "min"], "axis 'eps' must have values > 0"),
        (["--grid", "mass=1,2", "--eps", "0.05", "--variant", "min"], "'mass' is not a parameter of the model"),
        (["--grid", "eps=0.01:0.1:1e12", "--variant", "min"], "at most 100000 values per axis"),
        (
            ["--grid", "eps=0.05", "--variant", "min", "--checkpoint", "nan"],
            "--checkpoint: must be a number of seconds ≥ 0",
        ),
        (
            ["--grid", "eps=0.05", "--variant", "min", "--checkpoint", "-1"],
            "--checkpoint: must be a number of seconds ≥ 0",
        ),
    ],
)
def test_bad_input_fails_up_front(tmp_path, args, message):
    proc = study(tmp_path, "bilinear-damping", *args, *FAST, "--out", "s.nc")
    assert proc.returncode == 2 and message in one_error_line(proc)
    assert list(tmp_path.iterdir()) == []  # nothing written


@pytest.mark.parametrize(
    "out, message",
    [("s.csv", "written as netCDF (.nc) or zarr (.zarr), not .csv"), ("/proc/x.nc", "cannot be written")],
)
def test_unusable_output_fails_before_computing(tmp_path, out, message):
    proc = study(tmp_path, "bilinear-damping", "--grid", "eps=0.05", "--variant", "min", *FAST, "--out", out)
    assert proc.returncode == 2 and message in one_error_line(proc)
    assert proc.stdout == "" and list(tmp_path.iterdir()) == []


@pytest.mark.skipif(importlib.util.find_spec("zarr") is not None, reason="zarr is installed here")
def test_zarr_output_without_zarr_fails_before_computing(tmp_path):
    proc = study(tmp_path, "bilinear-damping", "--grid", "eps=0.05", "--variant", "min", *FAST, "--checkpoint", "inf",
                 "--out", "s.zarr")  # fmt: skip
    assert proc.returncode == 2 and "zarr output needs the 'zarr' package" in one_error_line(proc)
    assert proc.stdout == "" and list(tmp_path.iterdir()) == []


def test_a_second_study_on_the_same_output_is_refused_at_once(tmp_path):
    first = study(tmp_path, "bilinear-damping", "--grid", "eps=0.02:0.1:40", "--variant", "min", "--omega", "1",
                  "--periods", "40", "--no-progress", "--workers", "1", "--out", "s.nc", wait=False)  # fmt: skip
    try:
        deadline = time.time() + 60
        while not (tmp_path / ".s.nc.lock").exists() and first.poll() is None and time.time() < deadline:
            time.sleep(0.05)
        assert first.poll() is None, first.communicate()
        t0 = time.perf_counter()
        second = study(tmp_path, "bilinear-damping", "--grid", "eps=0.05", "--variant", "max", *FAST, "--out", "s.nc")
        assert second.returncode == 2
        assert f"is being written by another run (process {first.pid})" in one_error_line(second)
        assert time.perf_counter() - t0 < 30  # at once, not after the first one's work
    finally:
        out, err = first.communicate(timeout=300)
    assert first.returncode == 0, err
    assert open_study(tmp_path / "s.nc").sizes["eps"] == 40  # the first study's points are all there
    assert sorted(p.name for p in tmp_path.iterdir()) == ["s.nc"]  # the lock is gone with it


@pytest.mark.parametrize("restart", [False, True])
def test_an_existing_file_that_is_no_study_is_left_alone(tmp_path, restart):
    (tmp_path / "data.nc").write_bytes(b"my measurements\n")
    proc = study(tmp_path, "bilinear-damping", "--grid", "eps=0.05", "--variant", "min", *FAST, "--out", "data.nc",
                 *(["--restart"] if restart else []))  # fmt: skip
    assert proc.returncode == 2
    assert "data.nc exists and is not a pwlreduce study" in one_error_line(proc)
    assert (tmp_path / "data.nc").read_bytes() == b"my measurements\n"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["data.nc"]


def test_a_study_whose_every_point_failed_exits_1(tmp_path):
    proc = study(tmp_path, "chain", "--set", "n_slow=2,n_fast=1", "--grid", "m=-1,0", "--eps", "0.05", "--variant", "min",
                 *FAST, "--out", "s.nc")  # fmt: skip
    assert proc.returncode == 1, proc.stderr
    line = one_error_line(proc)
    assert "every grid point of the study failed (2 of 2" in line and "'m' must be > 0" in line
    ds = open_study(tmp_path / "s.nc")  # the failures are recorded, with the model's message
    assert list(ds["status"].values) == ["failed", "failed"]
    assert all("system: ParameterError" in e and "'m' must be > 0" in e for e in ds["error"].values)


def test_an_unreachable_dask_scheduler_fails_without_a_file(tmp_path):
    assert FAST[-2:] == ["--workers", "1"]  # (--workers and --dask do not combine)
    proc = study(tmp_path, "bilinear-damping", "--grid", "eps=0.05", "--variant", "min", *FAST[:-2], "--out", "s.nc",
                 "--dask", "tcp://127.0.0.1:1")  # fmt: skip
    assert proc.returncode == 2
    assert "cannot connect to the Dask scheduler at tcp://127.0.0.1:1" in one_error_line(proc)
    assert list(tmp_path.iterdir()) == []


# -- killed studies ----------------------------------------------------------------------------------------------
KILL_GRID = ("eps=0.02:0.08:4", "c_minus=0.2:1.0:6")
KILL_ARGS = ["bilinear-damping", "--grid", KILL_GRID[0], "--grid", KILL_GRID[1], "--omega", "0.8:1.2:0.1",
             "--variant", "max", "--periods", "40", "--record", "2", "--no-progress"]  # fmt: skip


def _children(pid: int) -> list[int]:
    out = []
    for task in Path(f"/proc/{pid}/task").iterdir():
        out += [int(c) for c in (task / "children").read_text().split()]
    return out


def _saved_points(path: Path) -> int:
    """The points of a study file saved with status ok (0 while the file is being replaced)."""
    try:
        with open_study(path) as ds:
            return int((ds["status"].values == "ok").sum())
    except (OSError, ValueError, KeyError):
        return 0


def _running(pid: int) -> bool:
    try:
        state = [ln for ln in Path(f"/proc/{pid}/status").read_text().splitlines() if ln.startswith("State:")]
    except OSError:
        return False
    return bool(state) and "Z" not in state[0].split()[1]  # a zombie has ended


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc")
@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGKILL])
def test_a_killed_study_takes_its_workers_along_and_resumes(tmp_path, sig):
    out = tmp_path / "k.nc"
    proc = study(tmp_path, *KILL_ARGS, "--workers", "2", "--checkpoint", "0", "--out", "k.nc", wait=False)
    for _ in range(1200):  # the first checkpoint with a point done (the workers busy with others)
        if proc.poll() is not None or (out.exists() and _saved_points(out) > 0):
            break
        time.sleep(0.1)
    workers = _children(proc.pid)
    proc.send_signal(sig)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == (143 if sig == signal.SIGTERM else -signal.SIGKILL), err
    if sig == signal.SIGTERM:
        assert "terminated (SIGTERM)" in err and "Traceback" not in err
        assert not list(tmp_path.glob(".k.nc.*"))  # no temporary left behind
    assert len(workers) == 2
    for _ in range(300):  # the workers end with their parent (not after their queued points)
        if not any(_running(w) for w in workers):
            break
        time.sleep(0.1)
    assert not any(_running(w) for w in workers)

    partial = open_study(out)
    saved = partial["status"].values == "ok"
    assert 0 < saved.sum() < saved.size
    stale = tmp_path / ".k.nc.tmp-999999999"  # as a run killed while writing leaves it (pid gone)
    stale.write_bytes(b"partial")
    resumed = study(tmp_path, *KILL_ARGS, "--workers", "2", "--out", "k.nc")
    assert resumed.returncode == 0, resumed.stderr
    assert not stale.exists()
    ds = open_study(out)
    assert (ds["status"].values == "ok").all()
    # points saved before the kill were not recomputed: their recorded timings are the same
    np.testing.assert_array_equal(ds["time_full"].values[saved], partial["time_full"].values[saved])
    spec = StudySpec(grid=tuple(parse_grid(g) for g in KILL_GRID), omega=tuple(parse_range("0.8:1.2:0.1")), variants=("max",),
                     model="bilinear-damping", sweep={"periods": 40, "record": 2})  # fmt: skip
    ref = run_study(spec, None, workers=1, progress=False)
    for name in ("u_full", "u_rom", "E", "period_full", "period_rom"):
        np.testing.assert_array_equal(ds[name].values, ref[name].values, err_msg=name)


@pytest.mark.slow
def test_losing_the_dask_scheduler_mid_study_exits_nonzero_and_resumes(tmp_path):
    pytest.importorskip("distributed")
    import socket

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    address = f"tcp://127.0.0.1:{port}"
    env = dict(os.environ, PYTHONPATH=str(SRC) + os.pathsep + os.environ.get("PYTHONPATH", ""))
    dask = [sys.executable, "-m", "distributed.cli"]
    scheduler = subprocess.Popen([*dask[:2], "distributed.cli.dask_scheduler", "--host", "127.0.0.1", "--port",
                                  str(port), "--no-dashboard"], cwd=tmp_path, env=env, stdout=subprocess.DEVNULL,
                                 stderr=subprocess.DEVNULL)  # fmt: skip
    worker = subprocess.Popen([*dask[:2], "distributed.cli.dask_worker", address, "--nworkers", "1", "--nthreads", "1",
                               "--no-dashboard"], cwd=tmp_path, env=env, stdout=subprocess.DEVNULL,
                              stderr=subprocess.DEVNULL)  # fmt: skip
    try:
        deadline = time.time() + 60
        while time.time() < deadline:  # (the scheduler up before the study connects)
            with socket.socket() as probe:
                if probe.connect_ex(("127.0.0.1", port)) == 0:
                    break
            time.sleep(0.2)
        args = ["bilinear-damping", "--grid", "eps=0.02:0.1:30", "--variant", "min", "--omega", "0.8:1.2:0.05",
                "--periods", "40", "--no-progress", "--checkpoint", "0", "--out", "s.nc"]  # fmt: skip
        run = study(tmp_path, *args, "--dask", address, wait=False)
        deadline = time.time() + 120
        while not (tmp_path / "s.nc").exists() and run.poll() is None and time.time() < deadline:
            time.sleep(0.1)  # (the first checkpoint: some points are done)
        scheduler.kill()
        out, err = run.communicate(timeout=180)
        assert run.returncode not in (0, None), err
        line = one_error_line(subprocess.CompletedProcess(run.args, run.returncode, out, err))
        assert "lost the Dask scheduler" in line and "run the same command to resume" in line
        assert "Traceback" not in err
        ds = open_study(tmp_path / "s.nc")
        assert int((ds["status"] == "failed").sum()) == 0  # lost points are not model failures
        n_done = int((ds["status"] == "ok").sum())
        assert 0 < n_done < 30
        again = study(tmp_path, *args, "--workers", "1")
        assert again.returncode == 0, again.stderr
        assert f"resumed: {n_done} of 30 points were already done" in again.stdout
        assert (open_study(tmp_path / "s.nc")["status"] == "ok").all()
    finally:
        for p in (worker, scheduler):
            p.kill()
            p.wait(timeout=30)


def test_restart_overwrites_a_truncated_study_file_after_saying_so(tmp_path):
    args = ["bilinear-damping", "--grid", "eps=0.05", "--variant", "min", *FAST, "--out", "s.nc"]
    assert study(tmp_path, *args).returncode == 0
    data = (tmp_path / "s.nc").read_bytes()
    (tmp_path / "s.nc").write_bytes(data[: len(data) // 3])  # killed while written by another tool
    refused = study(tmp_path, *args)
    assert refused.returncode == 2 and "is not a pwlreduce study" in one_error_line(refused)
    proc = study(tmp_path, *args, "--restart")
    assert proc.returncode == 0, proc.stderr
    assert (
        "cannot be read (a truncated or damaged netCDF file" in proc.stderr and "--restart overwrites it" in proc.stderr
    )
    assert (open_study(tmp_path / "s.nc")["status"] == "ok").all()


def test_a_resume_refuses_points_whose_checksum_fails(tmp_path):
    import xarray as xr

    args = ["bilinear-damping", "--grid", "eps=0.04,0.05,0.06", "--variant", "min", *FAST, "--out", "s.nc"]
    assert study(tmp_path, *args).returncode == 0
    ds = open_study(tmp_path / "s.nc")
    assert (ds["checksum"] >= 0).all()
    damaged = ds.copy(deep=True)
    u = damaged["u_full"].values.copy()
    u[1, 0] = 1.37e306  # a flipped value, still "ok"
    damaged["u_full"] = (damaged["u_full"].dims, u, damaged["u_full"].attrs)
    damaged.to_netcdf(tmp_path / "s.nc")
    xr.backends.file_manager.FILE_CACHE.clear()
    proc = study(tmp_path, *args)
    assert proc.returncode == 2
    line = one_error_line(proc)
    assert "s.nc is damaged: 1 point(s) fail their checksum (eps=0.05)" in line and "--restart" in line
    assert open_study(tmp_path / "s.nc")["u_full"].values[1, 0] == 1.37e306  # the file is left as it is
