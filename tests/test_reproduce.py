"""``pwlreduce reproduce --quick``: every file is written and every claim has a measured value.

One quick reproduction is run once for the module through the command line (about 15 s with a
warm numba cache, about 35 s when the kernels compile first); the tests marked ``slow`` read its
output (they still run in CI: ``make test`` deselects nothing).
"""

import csv
import json
import math
import re
from pathlib import Path

import numpy as np
import pytest

from pwlreduce import cli
from pwlreduce.models import bilinear_damping, bilinear_stiffness
from pwlreduce.reproduce import (
    EXTRA_FIGURES,
    FIGURES,
    STEPS,
    VERDICTS,
    Claim,
    Settings,
    step_names,
    verdict_at_least,
    verdict_at_most,
    verdict_close,
    verdict_count,
    verdict_equal,
    verdict_shift,
)
from pwlreduce.reproduce._common import non_feedback_rules
from pwlreduce.reproduce.runner import _plan

STEP_NAMES = tuple(s.name for s in STEPS)

ROOT = Path(__file__).resolve().parents[1]

#: claims the issue asks for explicitly (by id)
REQUIRED_CLAIMS = (
    "eq09",
    "eq17",
    "eq47",
    "eq50",
    "eq51",
    "eq37",
    "eq55",
    "fig02-sliding-caption",
    "fig02-sliding-text",
    "fig02-no-sliding",
    "fig07-peaks",
    "fig09-fast",
    "fig07-no-nonlinear-resonance",
    "fig11-super",
    "fig11-main",
    "fig11-sub",
    "fig11-onset",
    "fig11-error-peak",
    "fig11-error-size",
    "fig11-critical",
)


@pytest.fixture(scope="module")
def quick_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("reproduce") / "out"
    code = cli.main(["reproduce", "--out", str(out), "--quick", "--no-progress"])
    assert code == 0
    return out


# -- the files ------------------------------------------------------------------------------------
@pytest.mark.slow
def test_every_figure_is_written_as_png_and_pdf(quick_run):
    for key in FIGURES:
        png = quick_run / "figures" / f"{key}.png"
        pdf = quick_run / "figures" / f"{key}.pdf"
        assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n", key
        assert pdf.read_bytes()[:5] == b"%PDF-", key
        assert png.stat().st_size > 10_000 and pdf.stat().st_size > 5_000, key


@pytest.mark.slow
def test_every_figure_has_its_data(quick_run):
    data = quick_run / "data"
    for key in FIGURES:
        files = sorted(data.glob(f"{key}*.csv")) + sorted(data.glob(f"{key}*.nc"))
        assert files, f"no data file for {key}"
        for f in files:
            lines = f.read_text().splitlines()
            assert len(lines) >= 2, f
            header = lines[0].split(",")
            assert all(len(line.split(",")) == len(header) for line in lines[1:]), f


@pytest.mark.slow
def test_report_files_exist(quick_run):
    for name in ("report.md", "report.html", "claims.json", "claims.csv"):
        assert (quick_run / name).stat().st_size > 1000, name


# -- the claims -----------------------------------------------------------------------------------
def _claims(out):
    return json.loads((out / "claims.json").read_text())


@pytest.mark.slow
def test_every_claim_has_a_measured_value_and_an_allowed_verdict(quick_run):
    claims = _claims(quick_run)
    assert len(claims) >= len(REQUIRED_CLAIMS)
    for c in claims:
        for key in ("paper", "measured", "how", "criterion"):
            assert c[key].strip(), (c["id"], key)
        assert re.search(r"\d|True|False", c["measured"]), c["id"]
        assert c["verdict"] in VERDICTS, c["id"]
        if c["value"] is not None:
            assert math.isfinite(c["value"]), c["id"]
    ids = [c["id"] for c in claims]
    assert len(ids) == len(set(ids))
    for required in REQUIRED_CLAIMS:
        assert required in ids, required


@pytest.mark.slow
def test_the_known_sign_typos_are_flagged(quick_run):
    claims = {c["id"]: c for c in _claims(quick_run)}
    for key in ("eq37", "eq55"):
        assert claims[key]["verdict"] == "disagrees"
        assert "corrected" in claims[key]["measured"] and "True" in claims[key]["measured"]
    for key in ("eq09", "eq17", "eq47", "eq50", "eq51"):
        assert claims[key]["verdict"] == "agrees", key


@pytest.mark.slow
def test_sliding_only_in_the_discontinuous_rom(quick_run):
    claims = {c["id"]: c for c in _claims(quick_run)}
    assert claims["fig02-sliding-caption"]["value"] > 0
    assert claims["fig02-sliding-text"]["value"] > 0
    assert claims["fig02-no-sliding"]["value"] == 0
    assert claims["fig02-no-sliding"]["verdict"] == "agrees"


@pytest.mark.slow
def test_report_md_table_has_every_claim_with_a_measured_value(quick_run):
    claims = _claims(quick_run)
    text = (quick_run / "report.md").read_text()
    table = text.split("## Claims", 1)[1].split("\n## ", 1)[0]
    rows = [line for line in table.splitlines() if re.match(r"^\| \d+ \|", line)]
    assert len(rows) == len(claims)
    for line in rows:
        cells = [c.strip() for c in re.split(r"(?<!\\)\|", line.strip())[1:-1]]
        assert len(cells) == 7, line[:80]
        assert cells[3], line[:80]  # measured
        assert cells[6].strip("*") in VERDICTS, cells[6]
    for key in FIGURES:
        assert f"figures/{key}.png" in text


@pytest.mark.slow
def test_report_html_is_self_contained(quick_run):
    html = (quick_run / "report.html").read_text()
    assert html.count("data:image/png;base64,") == len(FIGURES) + len(EXTRA_FIGURES)
    assert not re.search(r"""(src|href)=["']https?:""", html)
    assert "<link" not in html and "<script" not in html
    assert html.count('class="verdict"') == len(_claims(quick_run))


# -- units ----------------------------------------------------------------------------------------
def test_verdict_rules():
    assert verdict_close(1.17, 1.09, 0.02, 0.05) == "disagrees"
    assert verdict_close(2.14, 2.11, 0.02, 0.05) == "partly"
    assert verdict_close(0.58, 0.58, 0.02, 0.05) == "agrees"
    assert verdict_close(float("nan"), 1, 1, 1) == "disagrees"
    assert verdict_at_most(0.005, 0.01, 0.03) == "agrees"
    assert verdict_at_most(0.02, 0.01, 0.03) == "partly"
    assert verdict_at_most(0.5, 0.01, 0.03) == "disagrees"
    assert verdict_at_least(16.0, 3.16, 1.0) == "agrees"
    assert verdict_at_least(2.0, 3.16, 1.0) == "partly"
    assert verdict_at_least(0.5, 3.16, 1.0) == "disagrees"
    assert verdict_shift(-0.004, 0.02, 0.05) == "agrees"
    assert verdict_shift(0.0, 0.02, 0.05) == "disagrees"
    assert verdict_shift(0.04, 0.02, 0.05) == "partly"
    assert verdict_count(2, 2) == "agrees"
    assert verdict_count(1, 2) == "partly"
    assert verdict_count(0, 2) == "disagrees"
    assert verdict_count(0, 0) == "disagrees"
    assert verdict_equal(True) == "agrees" and verdict_equal(False) == "disagrees"


def test_claim_rejects_bad_verdicts_and_empty_measurements():
    kw = dict(id="x", source="s", paper="p", how="h", criterion="c")
    with pytest.raises(ValueError):
        Claim(measured="1", verdict="maybe", **kw)
    with pytest.raises(ValueError):
        Claim(measured="  ", verdict="agrees", **kw)


def test_quick_settings_are_coarser():
    full, quick = Settings.full(), Settings.quick()
    assert full.periods == 60 and full.record == 4
    assert full.damping_grid.endswith(":0.01") and full.stiffness_grid.endswith(":0.01")
    assert quick.periods < full.periods
    assert float(quick.stiffness_grid.split(":")[2]) > float(full.stiffness_grid.split(":")[2])


def testnon_feedback_rules():
    # bilinear stiffness: y1 does not enter the slow equations (Eq. 57), y2 does
    assert non_feedback_rules(bilinear_stiffness(0.01), "min") == ("plus", "min")
    assert non_feedback_rules(bilinear_stiffness(0.01), "max") == ("plus", "max")
    assert non_feedback_rules(bilinear_damping(0.1), "min") is None
    assert non_feedback_rules(bilinear_stiffness(0.01), "critical") is None


def test_equivalent_rules_fallback_reruns_and_notes_once():
    from pwlreduce.errors import TooManyEventsError
    from pwlreduce.reproduce._common import with_equivalent_rules

    calls = []

    def chatter_once(model):
        calls.append(model)
        if len(calls) == 1:
            raise TooManyEventsError("chatter")
        return "done"

    def always_chatter(model):
        raise TooManyEventsError("again")

    notes = ["earlier"]
    res, used = with_equivalent_rules(notes, bilinear_stiffness(0.01), "min", chatter_once, lambda e, a: f"{e}: {a}")
    assert (res, used) == ("done", "plus/min") and len(calls) == 2 and calls[0] is not calls[1]
    assert notes == ["earlier", "chatter: ('plus', 'min')"]
    assert with_equivalent_rules(notes, bilinear_stiffness(0.01), "max", lambda m: 1, str) == (1, "max")
    # no equivalent rules (bilinear damping): the error propagates, no note
    with pytest.raises(TooManyEventsError):
        with_equivalent_rules(notes, bilinear_damping(0.1), "min", always_chatter, str)
    assert len(notes) == 2


def test_step_helpers():
    from pwlreduce.reproduce import closed_forms, fig07, orders
    from pwlreduce.reproduce._common import peak_change
    from pwlreduce.reproduce._step import Claims, of_order_eps

    # a paper step is its module's functions, named as the module
    assert fig07.STEP.name == "fig07" and fig07.STEP.compute is fig07.compute
    assert fig07.STEP.claims is fig07.claims and fig07.STEP.write_data is fig07.write_data
    assert [f.key for f in fig07.STEP.figures] == ["fig07a", "fig07b"] and not fig07.STEP.beyond
    assert closed_forms.STEP.write_data(None, Path(".")) == {}  # no write_data: no file
    # a step beyond the paper: no claim, one figure
    assert orders.STEP.beyond and orders.STEP.claims(None) == [] and len(orders.STEP.figures) == 1
    rule = of_order_eps(0.02, 0.01)
    assert rule["verdict"] == "partly" and rule["value"] == 0.02 and "√10 ε" in rule["criterion"]
    assert of_order_eps(0.01, 0.01)["verdict"] == "agrees" and of_order_eps(0.04, 0.01)["verdict"] == "disagrees"
    dw, du = peak_change({("full", "a"): (1.0, 2.0), ("min", "a"): (1.25, 2.5)}, "min", "a")
    assert (dw, du) == (0.25, 0.25)
    out = Claims()
    out.add(id="x", source="s", paper="p", measured="1", how="h", criterion="c", verdict="agrees", value=1.0)
    assert isinstance(out[0], Claim) and out[0].id == "x"
    with pytest.raises(ValueError):
        out.add(id="y", source="s", paper="p", measured="1", how="h", criterion="c", verdict="maybe")


def test_make_demo_runs_reproduce():
    text = (ROOT / "Makefile").read_text()
    line = next(line for line in text.splitlines() if line.startswith("DEMO_CMD"))
    assert "pwlreduce reproduce --out demo-output" in line


def test_order_study_is_in_the_report(quick_run):
    text = (quick_run / "report.md").read_text()
    assert "Beyond the paper: the order of the slow half-manifolds" in text
    assert (quick_run / "figures" / "orders.png").exists() and (quick_run / "data" / "orders.csv").exists()
    rows = (quick_run / "data" / "orders.csv").read_text().splitlines()
    assert rows[0].startswith("case,order,residual") and len(rows) == 1 + 3 * 5


def test_chart_step_draws_the_stability_chart(tmp_path):
    """``--only chart``: the period-doubling curves of the full model and the continuous ROMs in
    (Ω, k⁻), their CSV and a section of the report; each ROM's curve within 2ε of the full model's."""
    from pwlreduce.reproduce import Settings
    from pwlreduce.reproduce import chart as chart_step

    out = tmp_path / "chart"
    assert cli.main(["reproduce", "--out", str(out), "--quick", "--no-progress", "--only", "chart"]) == 0
    assert _files(out) == ["claims.csv", "claims.json", "data/chart.csv", "figures/chart.pdf", "figures/chart.png",
                           "report.html", "report.md"]  # fmt: skip
    text = (out / "report.md").read_text()
    assert "Beyond the paper: a stability chart" in text and "max |Ω_ROM − Ω_full| along k⁻" in text
    rows = (out / "data" / "chart.csv").read_text().splitlines()
    assert rows[0] == "curve,kind,k_minus,omega,stable_side"
    assert {r.split(",")[0] for r in rows[1:]} == set(chart_step.VARIANTS)
    assert chart_step.STEP.beyond and chart_step.STEP.claims(None) == []
    data = chart_step.compute(Settings.quick())
    for v in chart_step.VARIANTS[1:]:
        assert np.abs(chart_step.deviation(data, v)[1]).max() <= 2 * chart_step.EPS, v


def test_sensitivity_step_checks_the_exact_derivatives_and_draws_the_design(tmp_path):
    """``--only sensitivity``: the quarter car's resonance peak with its exact derivatives in c⁻, c⁺
    for the full model and the auto ROM, the full model's within 1e-8 of a Richardson difference of
    recomputed peaks (quick mode; the full mode checks both and runs the damper design); its CSV and
    a section of the report."""
    from pwlreduce.reproduce import sensitivity as sens_step

    out = tmp_path / "sens"
    assert cli.main(["reproduce", "--out", str(out), "--quick", "--no-progress", "--only", "sensitivity"]) == 0
    assert _files(out) == ["claims.csv", "claims.json", "data/sensitivity.csv", "figures/sensitivity.pdf",
                           "figures/sensitivity.png", "report.html", "report.md"]  # fmt: skip
    text = (out / "report.md").read_text()
    assert "Beyond the paper: exact sensitivities and damper design" in text
    rows = list(csv.DictReader((out / "data" / "sensitivity.csv").open()))
    assert {r["variant"] for r in rows} == set(sens_step.VARIANTS)
    peaks = [r for r in rows if r["quantity"] == "x1_peak"]
    assert len(peaks) == len(sens_step.VARIANTS)
    checked = [r for r in peaks if r["richardson_d_c_minus"]]
    assert [r["variant"] for r in checked] == ["full"]  # (quick mode: the full model's check only)
    for r in checked:
        for name in sens_step.PARAMS:
            exact, ref = float(r[f"d_{name}"]), float(r[f"richardson_d_{name}"])
            assert exact < 0 and abs(exact - ref) <= 1e-8 * abs(ref), (r["variant"], name, exact, ref)
    assert "The damper design runs in the full mode only" in text  # (quick mode; test_design.py tests it)
    assert sens_step.STEP.beyond and sens_step.STEP.claims(None) == []


# -- --only and --skip-beyond ---------------------------------------------------------------------
def _files(out):
    return sorted(str(p.relative_to(out)) for p in out.rglob("*") if p.is_file())


def test_only_writes_one_step_with_the_claims_of_the_full_run(quick_run, tmp_path):
    out = tmp_path / "only"
    assert cli.main(["reproduce", "--out", str(out), "--quick", "--no-progress", "--only", "fig08_09"]) == 0
    assert _files(out) == [
        "claims.csv",
        "claims.json",
        "data/fig08.csv",
        "data/fig09.csv",
        "figures/fig08.pdf",
        "figures/fig08.png",
        "figures/fig09.pdf",
        "figures/fig09.png",
        "report.html",
        "report.md",
    ]
    full = {c["id"]: c for c in _claims(quick_run)}
    only = _claims(out)
    assert [c["id"] for c in only] == ["fig08-slow", "fig09-fast"]
    for c in only:
        assert c == full[c["id"]]
    for name in ("fig08.csv", "fig09.csv"):
        assert (out / "data" / name).read_text() == (quick_run / "data" / name).read_text()
    report = (out / "report.md").read_text()
    assert "figures/fig08.png" in report and "figures/fig09.png" in report
    assert "figures/fig02.png" not in report and "**missing**" not in report


def test_skip_beyond_and_figure_names(tmp_path):
    out = tmp_path / "skip"
    argv = ["reproduce", "--out", str(out), "--quick", "--no-progress", "--only", "fig08,orders", "--skip-beyond"]
    assert cli.main(argv) == 0
    assert (out / "figures" / "fig09.png").exists()  # fig08 names its step, which draws Figs. 8 and 9
    assert not (out / "figures" / "orders.png").exists() and not (out / "data" / "orders.csv").exists()
    assert "Beyond the paper" not in (out / "report.md").read_text()


def test_only_rejects_unknown_names(tmp_path, capsys):
    out = tmp_path / "bad"
    assert cli.main(["reproduce", "--out", str(out), "--only", "fig02,fig99", "--no-progress"]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "'fig99'" in err
    for name in STEP_NAMES:
        assert name in err
    assert not out.exists()


def test_dependencies_are_computed_but_not_written():
    assert step_names("fig12") == ("fig12",)
    assert [s.name for s in _plan(step_names("fig12"))] == ["fig11", "fig12"]
    assert "orders" not in step_names(None, skip_beyond=True)
    assert step_names(None) == STEP_NAMES


def test_steps_that_share_data_run_in_one_process():
    from pwlreduce.reproduce.runner import _groups

    groups = _groups(_plan(step_names(None)))
    assert sorted(n for g in groups for n in g) == sorted(STEP_NAMES)
    assert ["fig11", "fig12"] in groups and all(len(g) == 1 for g in groups if "fig11" not in g)
    assert _groups(_plan(step_names("fig12"))) == [["fig11", "fig12"]]


def test_worker_processes_give_the_same_files_and_claims(tmp_path):
    import sys

    from pwlreduce.reproduce import reproduce

    runs = {}
    for workers in (1, 2):
        out = tmp_path / f"w{workers}"
        rep = reproduce(out, quick=True, progress=False, only="fig07,fig08_09", workers=workers)
        runs[workers] = (rep, out)
    (one, out1), (two, out2) = runs[1], runs[2]
    assert one.processes == 1
    if sys.platform.startswith("linux"):
        assert two.processes == 2
    assert [c.to_dict() for c in one.claims] == [c.to_dict() for c in two.claims]
    assert list(one.figures) == list(two.figures) == ["fig07a", "fig07b", "fig08", "fig09"]
    assert list(one.timings) == list(two.timings)
    assert _files(out1) == _files(out2)
    for name in ("fig07a.csv", "fig07b.csv", "fig08.csv", "fig09.csv", "frc_damping_full.csv"):
        assert (out1 / "data" / name).read_bytes() == (out2 / "data" / name).read_bytes(), name


def test_workers_must_be_a_positive_integer(tmp_path):
    from pwlreduce.errors import ParameterError
    from pwlreduce.reproduce import reproduce

    for bad in (0, -1, 1.5, True):
        with pytest.raises(ParameterError, match=r"reproduce: 'workers' must be an integer ≥ 1"):
            reproduce(tmp_path / "out", quick=True, progress=False, workers=bad)
    assert not (tmp_path / "out").exists()


def test_an_error_in_a_worker_process_reaches_the_caller(tmp_path, monkeypatch):
    import dataclasses

    from pwlreduce.errors import ParameterError
    from pwlreduce.reproduce import runner

    def fail(settings):
        raise ParameterError("omega: expected a positive frequency, got -1")

    steps = tuple(dataclasses.replace(s, compute=fail) if s.name == "fig08_09" else s for s in runner.STEPS)
    monkeypatch.setattr(runner, "STEPS", steps)  # the forked workers see it too
    with pytest.raises(ParameterError, match="expected a positive frequency"):
        runner.reproduce(tmp_path / "out", quick=True, progress=False, only="fig07,fig08_09", workers=2)


@pytest.mark.slow
def test_fig11_band_and_onset_from_the_run(quick_run):

    from pwlreduce.reproduce.fig11 import period2_band

    rows = [line.split(",") for line in (quick_run / "data" / "fig11a.csv").read_text().splitlines()]
    head, body = rows[0], np.array(rows[1:], dtype=float)
    om, period = body[:, head.index("omega")], body[:, head.index("full_period")].astype(int)
    pd_rows = (quick_run / "data" / "fig11a_period_doubling.csv").read_text().splitlines()[1:]
    pd = {r.split(",")[0]: float(r.split(",")[1]) for r in pd_rows}
    assert all(math.isfinite(pd[v]) for v in ("full", "critical", "min", "max"))
    lo, hi = period2_band(om, period, pd["full"])
    assert lo == pd["full"] and hi > lo
    # no sweep frequency below the full model's period doubling is inside the band
    assert not np.any((om < pd["full"]) & (om >= lo))
    onset = next(c for c in _claims(quick_run) if c["id"] == "fig11-onset")
    assert "ROM onsets against the full model's, in grid steps" in onset["measured"]
    size = next(c for c in _claims(quick_run) if c["id"] == "fig11-error-size")
    assert "critical: max |E|" in size["measured"]


def test_the_help_lists_every_step_and_what_skip_beyond_leaves_out():
    from pwlreduce.cli import reproduce as cli
    from pwlreduce.reproduce.runner import FIGURE_STEPS, STEPS

    assert cli.STEP_NAMES == tuple(s.name for s in STEPS)
    assert set(cli.FIGURE_KEYS) == {k for k, v in FIGURE_STEPS.items() if k != v}
    assert cli.BEYOND_STEPS == tuple(s.name for s in STEPS if s.beyond)
