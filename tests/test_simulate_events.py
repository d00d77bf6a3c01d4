"""Issue 25, item 11: ``simulate --events`` writes its rows a chunk at a time, the same file as before."""

from __future__ import annotations

import csv

from pwlreduce.cli import main
from pwlreduce.cli import simulate as simulate_cli


def expected_rows(t_end: float):
    """The rows as the former writer formed them: every listed event of the API's trajectory."""
    from pwlreduce.engine import simulate
    from pwlreduce.models import bilinear_damping
    from pwlreduce.reduction.build import build_model

    system = bilinear_damping(eps=0.01, c_plus=0.01, c_minus=1.8)
    tr = simulate(build_model(system, "discontinuous", 1), (0.0, t_end), omega=0.94, n_samples=200)
    return [
        [repr(float(e.t)), e.surface_name, e.kind, tr.element_of(e) or ""]
        for e in tr.events
        if e.kind in ("crossing", "sliding-start", "sliding-end")
    ]


def test_events_file_is_unchanged_and_written_in_chunks(tmp_path, monkeypatch, capsys):
    monkeypatch.setattr(simulate_cli, "EVENT_CHUNK", 7)  # many chunks, and a partial last one
    out, events = tmp_path / "t.csv", tmp_path / "e.csv"
    argv = ["simulate", "bilinear-damping", "--variant", "discontinuous", "--eps", "0.01", "--set",
            "c_plus=0.01,c_minus=1.8", "--omega", "0.94", "--t-end", "200", "--samples", "200",
            "--out", str(out), "--events", str(events)]  # fmt: skip
    assert main(argv) == 0
    with open(events, newline="") as fh:
        rows = list(csv.reader(fh))
    assert rows[0] == ["t", "surface", "kind", "element"]
    want = expected_rows(200.0)
    assert rows[1:] == want
    assert len(want) > 7 and len(want) % 7 and {"crossing", "sliding-start", "sliding-end"} <= {r[2] for r in want}
    n_cross = sum(r[2] == "crossing" for r in want)
    assert f"{n_cross} crossings" in capsys.readouterr().out


def test_a_trajectory_keeps_its_events_in_compact_arrays():
    """The exact engine's trajectory holds its events as an EventLog (arrays; each Event made when
    read): the same events as the run's Event objects, as a read-only sequence."""
    import pickle

    import numpy as np
    import pytest

    from pwlreduce.engine import simulate
    from pwlreduce.engine.result import EventLog
    from pwlreduce.models import bilinear_stiffness
    from pwlreduce.reduction.build import build_model

    model = build_model(bilinear_stiffness(), "full")
    tr = simulate(model, (0.0, 40.0), omega=1.0, n_samples=50)
    log = tr.events
    assert isinstance(log, EventLog) and len(log) > 4
    from pwlreduce.engine.exact import run_exact

    rt = model.runtime(1.0)
    run = run_exact(rt, 0.0, 40.0, np.zeros(rt.n_states), record=True)
    objects = tuple(run.events)
    assert log == objects and tuple(log) == objects and list(log) == list(objects)
    assert log[-1] == objects[-1] and log[1:3] == objects[1:3] and log[0].surface_name == objects[0].surface_name
    with pytest.raises(IndexError):
        log[len(log)]
    assert not log[0].z.flags.writeable
    assert pickle.loads(pickle.dumps(log)) == log
    assert tr.n_events == len(objects) and tr.crossings().size == sum(e.kind == "crossing" for e in objects)


def _cli_run(tmp_path, name, t_end, monkeypatch=None, window_periods=None):
    if window_periods is not None:
        monkeypatch.setattr(simulate_cli, "WINDOW_PERIODS", window_periods)
    out, events = tmp_path / f"{name}.csv", tmp_path / f"{name}.events.csv"
    argv = ["simulate", "bilinear-damping", "--variant", "discontinuous", "--eps", "0.01", "--set",
            "c_plus=0.01,c_minus=1.8", "--omega", "0.94", "--t-end", repr(t_end), "--samples", "401",
            "--out", str(out), "--events", str(events)]  # fmt: skip
    assert main(argv) == 0
    with open(out, newline="") as fh:
        samples = [[float(v) for v in r] for r in list(csv.reader(fh))[1:]]
    with open(events, newline="") as fh:
        rows = list(csv.reader(fh))[1:]
    return samples, rows


def test_a_long_run_is_simulated_in_windows_that_join_to_round_off(tmp_path, monkeypatch, capsys):
    """``simulate`` runs a long span in windows (each from the last one's end state) and streams
    each window's events to --events: with the boundary inside a sliding motion, the samples and
    events equal one window's to round-off, and the sliding motion is one interval, not two."""
    import math

    import numpy as np

    from pwlreduce.engine import simulate
    from pwlreduce.models import bilinear_damping
    from pwlreduce.reduction.build import build_model

    model = build_model(bilinear_damping(eps=0.01, c_plus=0.01, c_minus=1.8), "discontinuous", 1)
    a, b, _ = simulate(model, (0.0, 60.0), omega=0.94, n_samples=10).sliding_intervals[-1]
    mid = 0.5 * (a + b)
    T = 2 * math.pi / 0.94
    one, one_rows = _cli_run(tmp_path, "one", 2 * mid, monkeypatch, 1e9)
    one_text = capsys.readouterr().out
    two, two_rows = _cli_run(tmp_path, "two", 2 * mid, monkeypatch, mid / T)  # the boundary at mid
    two_text = capsys.readouterr().out
    assert [r[1:] for r in two_rows] == [r[1:] for r in one_rows]
    np.testing.assert_allclose([float(r[0]) for r in two_rows], [float(r[0]) for r in one_rows], rtol=0, atol=1e-9)
    np.testing.assert_allclose(np.array(two), np.array(one), rtol=0, atol=1e-9)
    assert not any(abs(float(r[0]) - mid) < 1e-12 for r in two_rows)  # no sliding-start at the boundary
    line = [s for s in one_text.splitlines() if "sliding intervals" in s][0]
    assert line.split("->")[0] == [s for s in two_text.splitlines() if "sliding intervals" in s][0].split("->")[0]
