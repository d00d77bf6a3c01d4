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
