"""Stability charts (pwlreduce.charts): two-parameter continuation of period-doubling and grazing points.

The period-doubling curve of the paper's bilinear-stiffness oscillator (Sect. 5) through
Ω = 2.1255 is traced in k⁻ both ways from 2; at points of it a one-parameter continuation in Ω at
that k⁻ must put its period doubling at the curve's Ω (to 1e-6).  The ROMs' curves are compared
with the full model's at three ε (their distance is O(ε)).  The clearance's grazing curve in
(Ω, gap) is checked against the orbit (its maximum of x1 is the gap) and one-parameter
continuations.
"""

from __future__ import annotations

import csv
from importlib.resources import files
from pathlib import Path

import numpy as np
import pytest

from pwlreduce.branches import ContinuationOptions, continuation
from pwlreduce.charts import ChartOptions, chart, special_point_sensitivity
from pwlreduce.cli import main
from pwlreduce.errors import DiscontinuousSensitivityError, ParameterError
from pwlreduce.models.catalog import system_builder
from pwlreduce.periodic import PeriodMap
from pwlreduce.reduction import build_model

pytestmark = pytest.mark.filterwarnings("ignore::UserWarning")

SPAN = (1.5, 3.0)
#: system files written for these tests
DATA = Path(__file__).parent / "data"


@pytest.fixture(scope="module")
def pd_full():
    return chart("bilinear-stiffness", ("pd", 2.1255), "k_minus", SPAN, variant="full")


def _model(name, variant="full", eps=None, **values):
    e, build = system_builder(name)
    return build_model(build(e if eps is None else eps, values), variant)


def test_pd_curve_is_traced_both_ways_from_two(pd_full):
    c = pd_full
    assert c.kind == "pd" and c.param == "k_minus"
    assert c.value[c.start] == 2.0
    assert abs(c.omega[c.start] - 2.1255) < 1e-4  # the paper's period doubling
    # both ways: towards smaller and larger k⁻, each direction ending at the span or a codim-2 point
    assert c.value.min() < 2.0 < c.value.max()
    assert np.all(np.diff(c.value) > 0)  # the curve is a graph over k⁻ here
    lo_end, hi_end = c.special_points
    assert lo_end.info["direction"] == -1 and hi_end.info["direction"] == 1
    for end in (lo_end, hi_end):
        assert end.kind in ("span-end", "fold-flip", "grazing-pd"), end
    if lo_end.kind == "span-end":
        assert c.value[0] == SPAN[0]
    if hi_end.kind == "span-end":
        assert c.value[-1] == SPAN[1]
    assert len(c) >= 10
    # every point: a periodic orbit with a Floquet multiplier −1
    for i in range(0, len(c), 4):
        pm = PeriodMap(_model("bilinear-stiffness", k_minus=float(c.value[i])).runtime(float(c.omega[i])))
        res = pm.run(c.z0[i], 1, jacobian=True)
        assert np.abs(res.z_end - c.z0[i]).max() <= 1e-10 * max(1.0, np.abs(c.z0[i]).max())
        mu = np.linalg.eigvals(res.Phi)
        assert np.min(np.abs(mu + 1.0)) < 1e-8
    assert set(c.stable_side) <= {"below", "above", "both", "none"}


def _agrees(c, kind, model_at, n_points, rows=None, **values):
    """At ``n_points`` points spread along the chart ``c`` (over ``rows``, default all), a one-parameter
    continuation in Ω at that parameter value puts its point of ``kind`` at the curve's Ω, to 1e-6."""
    rows = np.arange(len(c)) if rows is None else np.asarray(rows)
    idx = rows[np.unique(np.linspace(0, rows.size - 1, n_points).round().astype(int))]
    assert idx.size == n_points
    for i in idx:
        p, om = float(c.value[i]), float(c.omega[i])
        res = continuation(model_at(**{**values, c.param: p}), (om - 0.05, om + 0.05), progress=False)
        found = [sp.omega for sp in res.special_points if sp.kind == kind and sp.n_periods == 1]
        assert found, f"no {kind} point at {c.param} = {p}"
        assert min(abs(w - om) for w in found) <= 1e-6, (p, om, found)


def test_pd_curve_agrees_with_one_parameter_continuations(pd_full):
    _agrees(pd_full, "pd", lambda **v: _model("bilinear-stiffness", **v), 5)


def test_stable_side_of_the_period_doubling(pd_full):
    # the period-1 orbit at k⁻ = 2: stable just below the curve's Ω, unstable just above
    c = pd_full
    om = float(c.omega[c.start])
    m = _model("bilinear-stiffness")
    for d, stable in ((-0.01, True), (0.01, False)):
        res = continuation(m, (om + d, om + d + 1e-3), progress=False, z0=c.z0[c.start])
        assert bool(res.stable[0]) is stable
    assert c.stable_side[c.start] == "below"


@pytest.mark.slow
@pytest.mark.parametrize("variant", ["auto", "min"])
def test_rom_charts_are_within_order_eps(variant):
    """At the start k⁻ = 2 and the span's ends (points of both curves at the same k⁻), the ROM's Ω of
    the period doubling differs from the full model's by at most ε and the difference falls at
    least linearly in ε (ε = 0.02, 0.01, 0.005)."""
    opt = ChartOptions(ds=0.05, ds_max=0.1)
    span = (1.6, 2.6)
    errs = []
    epss = (0.02, 0.01, 0.005)
    for eps in epss:
        f = chart("bilinear-stiffness", ("pd", 2.1255), "k_minus", span, variant="full", eps=eps, options=opt)
        r = chart("bilinear-stiffness", ("pd", 2.1255), "k_minus", span, variant=variant, eps=eps, options=opt)
        err = 0.0
        for p in (span[0], 2.0, span[1]):
            i, j = np.flatnonzero(f.value == p), np.flatnonzero(r.value == p)
            assert i.size == 1 and j.size == 1, (p, f.special_points, r.special_points)
            err = max(err, abs(float(f.omega[i[0]] - r.omega[j[0]])))
        errs.append(err)
        assert err <= eps, (variant, eps, err)
    for a, b in zip(errs, errs[1:]):
        assert np.log2(a / b) >= 0.9, (variant, errs)  # at least first order in ε


@pytest.fixture(scope="module")
def graze():
    return chart(
        "clearance", ("grazing", 0.707), "gap", (0.6, 1.6), variant="full", options=ChartOptions(omega_window=0.2)
    )


def test_clearance_grazing_curve(graze):
    c = graze
    assert c.kind == "grazing" and c.attrs["surface"] == "gap+"
    assert c.value.min() < 1.0 < c.value.max()
    assert len(c) >= 5
    for i in range(0, len(c), max(1, len(c) // 6)):
        gap, om = float(c.value[i]), float(c.omega[i])
        pm = PeriodMap(_model("clearance", gap=gap).runtime(om))
        res = pm.run(c.z0[i], 1, record=1)
        assert np.abs(res.z_end - c.z0[i]).max() <= 1e-10 * max(1.0, np.abs(c.z0[i]).max())
        x1 = list(pm.rt.output_names).index("x1")
        assert abs(res.maxima[x1] - gap) <= 1e-9 * max(1.0, gap)  # the orbit touches x1 = gap


def test_clearance_grazing_agrees_with_one_parameter_continuations(graze):
    _agrees(graze, "grazing", lambda **v: _model("clearance", **v), 3)


QC_BUMP = files("pwlreduce.examples") / "quarter_car_bump.toml"


def _qc_bump(**values):
    eps, build = system_builder(None, str(QC_BUMP))
    return build_model(build(eps, values), "full")


def test_quarter_car_bump_stop_grazing_curve():
    """The bump stop's grazing in (Ω, δ): the orbit's largest −x1 − δ is 0 along the curve."""
    c = chart(None, ("grazing", 0.5577), "delta", (0.3, 0.8), system_file=QC_BUMP, options=ChartOptions(ds_max=0.05))
    assert c.attrs["surface"] == "bump"
    assert [sp.kind for sp in c.special_points] == ["span-end", "span-end"]
    assert c.value[0] == 0.3 and c.value[-1] == 0.8
    for i in range(0, len(c), max(1, len(c) // 5)):
        pm = PeriodMap(_qc_bump(delta=float(c.value[i])).runtime(float(c.omega[i])))
        res = pm.run(c.z0[i], 1, record=1)
        x1 = list(pm.rt.output_names).index("x1")
        assert abs(-res.minima[x1] - c.value[i]) <= 1e-9
    _agrees(c, "grazing", _qc_bump, 3)


def test_quarter_car_bump_stop_fold_curve():
    """With a stiff bump stop (k_b = 20) the resonance folds; its fold point continued in k_b."""
    opt = ChartOptions(ds_max=0.5, omega_window=0.01)
    c = chart(None, ("fold", 0.55823), "k_b", (15.0, 30.0), system_file=QC_BUMP, values={"k_b": 20.0}, options=opt)
    assert c.kind == "fold" and c.value[c.start] == 20.0
    assert c.value.min() < 20.0 < c.value.max()
    for i in range(0, len(c), max(1, len(c) // 5)):
        mu = c.multipliers[i]
        assert np.min(np.abs(mu - 1.0)) < 1e-8
    # towards smaller k_b the two folds of the resonance merge (a cusp near k_b = 16.4, where a
    # one-parameter continuation at k_b = 16.41 finds none and at 16.5 two 1e-6 apart): the curve ends
    # there; away from it the points are the folds of one-parameter continuations
    lo_end, hi_end = c.special_points
    assert lo_end.kind == "curve-end" and 16.0 < lo_end.value < 16.5
    assert hi_end.kind == "span-end" and c.value[-1] == 30.0
    _agrees(c, "fold", _qc_bump, 3, rows=np.flatnonzero(c.value >= 16.5))


def _nearest(res, kind, omega, element=None):
    """The special point of ``kind`` (of ``element``) of a continuation nearest ``omega``."""
    sps = [
        sp for sp in res.special_points if sp.kind == kind and (element is None or sp.info.get("element") == element)
    ]
    assert sps, (kind, element, res.special_points)
    return min(sps, key=lambda sp: abs(sp.omega - omega))


def test_fold_curve_meets_a_grazing_fold_point():
    """The lower fold of the stiff bump stop's resonance (k_b = 20, Ω ≈ 0.55808), continued in k_b,
    meets a grazing of the damper's surface at k_b ≈ 43.05 (a grazing–fold point): there a
    one-parameter continuation has the fold and the damper's grazing at the located Ω (1e-6), and on
    either side (k_b ± 0.01) they come in opposite orders along the branch (the grazing passes
    through the fold from one of its two orbits to the other)."""
    opt = ChartOptions(ds_max=0.5, omega_window=1e-4)
    c = chart(None, ("fold", 0.55808), "k_b", (19.0, 60.0), system_file=QC_BUMP, values={"k_b": 20.0}, options=opt)
    lo_end, hi_end = c.special_points
    for end in (lo_end, hi_end):
        assert end.kind == "grazing-fold" and end.info["surfaces"] == [0]  # the damper's surface
    assert 40.0 < hi_end.value < 46.0
    # the curve's last point is the located codim-2 point
    assert c.value[-1] == hi_end.value and c.omega[-1] == hi_end.omega
    om, kb = hi_end.omega, hi_end.value
    order = []
    for d in (-0.01, 0.0, 0.01):
        res = continuation(_qc_bump(k_b=kb + d), (om - 0.01, om + 0.01), progress=False)
        fold, graze = _nearest(res, "fold", om), _nearest(res, "grazing", om, "damper")
        if d == 0.0:
            assert abs(fold.omega - om) <= 1e-6 and abs(graze.omega - om) <= 1e-6, (fold, graze, om)
        else:
            order.append(np.sign(fold.index - graze.index))  # rows along the branch
    assert order[0] * order[1] < 0, order


def test_errors():
    with pytest.raises(ParameterError, match="kind"):
        chart("bilinear-stiffness", ("hopf", 2.1), "k_minus", SPAN)
    with pytest.raises(ParameterError, match="unknown parameter"):
        chart("bilinear-stiffness", ("pd", 2.1255), "k_nope", SPAN)
    with pytest.raises(ParameterError, match="contain the base value"):
        chart("bilinear-stiffness", ("pd", 2.1255), "k_minus", (2.5, 3.0))
    with pytest.raises(ParameterError, match="no fold point"):
        chart("bilinear-stiffness", ("fold", 2.1255), "k_minus", SPAN, options=ChartOptions(omega_window=0.02))
    with pytest.raises(ParameterError, match="ds_min"):
        ChartOptions(ds=1.0, ds_max=0.1)
    with pytest.raises(ParameterError, match="near-field"):
        chart("bilinear-stiffness", ("pd", 2.1255), "k_minus", SPAN, variant="near-field")
    # a period-2 continuation's point on the period-1 orbit: where the period-2 branch closes on it
    # (its second period doubling) and a period-1 grazing
    with pytest.raises(ParameterError, match="orbit of period 1; chart its period doubling: pd@2.6001"):
        chart("bilinear-stiffness", ("fold", 2.6), "k_minus", SPAN, n_periods=2)
    with pytest.raises(ParameterError, match="orbit of period 1; chart grazing@0.567"):
        chart("bilinear-stiffness", ("grazing", 0.567), "k_minus", SPAN, n_periods=2)
    with pytest.raises(DiscontinuousSensitivityError, match="jump surfaces"):
        special_point_sensitivity("bilinear-stiffness", ("pd", 2.1255), ["k_minus"], "discontinuous")


def test_discontinuous_rom_chart_agrees_with_one_parameter_continuations():
    """The discontinuous ROM (jump surfaces: ∂F/∂p by differences of its exact period maps) has its
    period-doubling curve too, and a one-parameter continuation of that ROM puts the period doubling
    at the curve's Ω to 1e-6."""
    c = chart("bilinear-stiffness", ("pd", 2.1255), "k_minus", (1.8, 2.2), variant="discontinuous")
    assert len(c) >= 5 and c.value.min() <= 1.8 + 1e-9 and c.value.max() >= 2.2 - 1e-9
    _agrees(c, "pd", lambda **v: _model("bilinear-stiffness", "discontinuous", **v), 3)
    full = chart("bilinear-stiffness", ("pd", 2.1255), "k_minus", (1.8, 2.2), variant="full")
    assert np.max(np.abs(np.interp(c.value, full.value, full.omega) - c.omega)) <= 0.01  # within ε of the full model


def test_cli_chart(tmp_path, capsys):
    out = tmp_path / "chart.csv"
    png = tmp_path / "chart.png"
    argv = ["chart", "bilinear-stiffness", "--point", "pd@2.1255", "--param", "k_minus=1.8:2.2"]
    assert main([*argv, "--variant", "auto", "--out", str(out), "--plot", str(png)]) == 0
    rows = list(csv.DictReader(out.open()))
    assert list(rows[0]) == ["curve", "kind", "k_minus", "omega", "stable_side"]
    assert {r["curve"] for r in rows} == {"full", "auto"}
    assert {r["kind"] for r in rows} == {"pd"}
    full = [r for r in rows if r["curve"] == "full"]
    assert float(full[0]["k_minus"]) == 1.8 and float(full[-1]["k_minus"]) == 2.2
    special = list(csv.DictReader((tmp_path / "chart.special.csv").open()))
    assert [r["kind"] for r in special] == ["span-end"] * 4
    assert png.stat().st_size > 0
    capsys.readouterr()
    # errors: one line, non-zero exit
    for bad in (["--point", "pd2.1"], ["--param", "k_minus=3:1"]):
        args = [*argv, "--out", str(out), *bad]
        assert main(args) == 2
        err = capsys.readouterr().err.strip()
        assert err.count("\n") <= 1 and "error" in err
    assert (
        main(["chart", "bilinear-stiffness", "--point", "pd@2.1255", "--param", "k_nope=1:3", "--out", str(out)]) == 2
    )
    err = capsys.readouterr().err.strip()
    assert "\n" not in err and "unknown parameter" in err


@pytest.fixture(scope="module")
def switched():
    """The lower fold of the stiff bump stop's resonance started at k_b = 40 and continued in k_b up to
    its grazing–fold point (k_b ≈ 43.05), where the damper's grazing curve is switched to."""
    opt = ChartOptions(ds_max=0.5, omega_window=2e-3)
    return chart(None, ("fold", 0.55662), "k_b", (38.0, 46.0), system_file=QC_BUMP, values={"k_b": 40.0},
                 options=opt, switch=True)  # fmt: skip


def test_switch_to_the_grazing_curve_at_a_grazing_fold_point(switched):
    """The switched grazing curve passes through the grazing–fold point (its start is the point, its
    rows lie on both sides of it in k_b) and at 3 values of k_b a one-parameter continuation puts the
    damper's grazing at its Ω to 1e-6."""
    c = switched
    lo_end, hi_end = c.special_points
    assert lo_end.kind == "span-end" and hi_end.kind == "grazing-fold" and 43.0 < hi_end.value < 43.1
    assert hi_end.info["switched_to"] == "full.1"
    assert len(c.switched) == 1
    g = c.switched[0]
    assert g.kind == "grazing" and g.attrs["surface"] == "damper" and g.curve_id == "full.1"
    assert g.attrs["link"] == {"curve": "full", "kind": "grazing-fold", "omega": hi_end.omega, "value": hi_end.value}
    # through the codim-2 point
    assert g.value[g.start] == hi_end.value and abs(g.omega[g.start] - hi_end.omega) <= 1e-8
    assert g.value.min() < hi_end.value < g.value.max()
    assert np.all(np.diff(g.value) > 0)
    # every point: a periodic orbit
    for i in range(0, len(g), 5):
        pm = PeriodMap(_qc_bump(k_b=float(g.value[i])).runtime(float(g.omega[i])))
        res = pm.run(g.z0[i], 1)
        assert np.abs(res.z_end - g.z0[i]).max() <= 1e-10 * max(1.0, np.abs(g.z0[i]).max())
    # one-parameter continuations: below the point (the fold's stable side), near it, above it
    for kb in (39.0, 42.5, 45.0):
        i = int(np.argmin(np.abs(g.value - kb)))
        p, om = float(g.value[i]), float(g.omega[i])
        res = continuation(_qc_bump(k_b=p), (om - 0.01, om + 0.01), progress=False)
        assert abs(_nearest(res, "grazing", om, "damper").omega - om) <= 1e-6, (p, om)
    # the switched curves' rows in the CSV: their own curve ids
    assert {r["curve"] for r in g.rows()} == {"full.1"}
    assert [x.curve_id for x in c.curves()] == ["full", "full.1"]
    # the plot: the switched curve dashed, the codim-2 point marked
    import matplotlib

    matplotlib.use("Agg")
    from pwlreduce.plot import plot_chart

    ax = plot_chart(c)
    lines = {ln.get_label(): ln.get_linestyle() for ln in ax.get_lines()}
    assert lines["full: fold"] == "-" and lines["full.1: grazing"] == "--" and "grazing–fold" in lines


def test_cli_chart_switches_at_codim_two_points(tmp_path, capsys):
    """The CLI starts the curve that meets at a codim-2 point by default (curve id full.1, linked in
    the special file) and not with --no-switch; the CSV columns stay those of one curve."""
    out = tmp_path / "sw.csv"
    argv = ["chart", "--system", str(QC_BUMP), "--set", "k_b=40", "--point", "fold@0.55662", "--param", "k_b=38:46",
            "--out", str(out)]  # fmt: skip
    assert main(argv) == 0
    rows = list(csv.DictReader(out.open()))
    assert list(rows[0]) == ["curve", "kind", "k_b", "omega", "stable_side"]
    assert {(r["curve"], r["kind"]) for r in rows} == {("full", "fold"), ("full.1", "grazing")}
    special = list(csv.DictReader((tmp_path / "sw.special.csv").open()))
    assert [(r["curve"], r["kind"]) for r in special] == [
        ("full", "span-end"), ("full", "grazing-fold"), ("full.1", "grazing-fold"), ("full.1", "span-end"),
        ("full.1", "span-end"),
    ]  # fmt: skip
    assert special[1]["k_b"] == special[2]["k_b"] and special[1]["omega"] == special[2]["omega"]  # the link
    assert "full.1 starts here" in special[1]["reason"] and "switched from full" in special[2]["reason"]
    assert "full.1: grazing" in capsys.readouterr().out
    assert main([*argv, "--no-switch"]) == 0
    assert {r["curve"] for r in csv.DictReader(out.open())} == {"full"}


def test_switch_from_a_grazing_curve_to_the_fold_curve(switched):
    """The other way round: the damper's grazing at k_b = 40 (a local minimum of its relative
    velocity, found by a one-parameter continuation) continued in k_b meets the same grazing–fold
    point (the fold test changes sign), where the fold curve is started: it is the fold curve of
    the fixture below the point (the same Ω at k_b = 38, 1e-8) and continues beyond it, where a
    one-parameter continuation at k_b = 45 has its fold (1e-6)."""
    opt = ChartOptions(ds_max=0.5, omega_window=2e-3)
    g = chart(None, ("grazing", 0.55699), "k_b", (38.0, 46.0), system_file=QC_BUMP, values={"k_b": 40.0},
              options=opt, switch=True)  # fmt: skip
    assert g.kind == "grazing" and g.attrs["surface"] == "damper"
    lo_end, hi_end = g.special_points
    assert lo_end.kind == "span-end" and hi_end.kind == "grazing-fold"
    ref = switched.special_points[1]  # the point located from the fold curve
    assert abs(hi_end.value - ref.value) <= 1e-6 and abs(hi_end.omega - ref.omega) <= 1e-8
    (f,) = g.switched
    assert f.kind == "fold" and f.curve_id == "full.1" and f.attrs["link"]["kind"] == "grazing-fold"
    assert f.value[0] == 38.0 and f.value[-1] == 46.0
    assert abs(f.omega[0] - switched.omega[0]) <= 1e-8  # (switched: the fold curve from k_b = 40)
    i = int(np.argmin(np.abs(f.value - 45.0)))
    p, om = float(f.value[i]), float(f.omega[i])
    res = continuation(_qc_bump(k_b=p), (om - 0.01, om + 0.01), progress=False)
    assert abs(_nearest(res, "fold", om).omega - om) <= 1e-6, (p, om)


@pytest.fixture(scope="module")
def clearance_fold():
    """The clearance's primary resonance folds at a small road amplitude (R = 0.2: the response is a
    few gaps wide, where the clearance's hardening bends the resonance most); its lower fold
    (Ω ≈ 1.0956, the jump up) continued in R."""
    opt = ChartOptions(omega_window=0.2)
    return chart("clearance", ("fold", 1.0956), "R", (0.15, 0.3), values={"R": 0.2}, options=opt)


def test_clearance_fold_curve(clearance_fold):
    c = clearance_fold
    assert c.kind == "fold" and c.value[c.start] == 0.2 and abs(c.omega[c.start] - 1.0956) < 1e-4
    assert [sp.kind for sp in c.special_points] == ["span-end", "span-end"]
    assert c.value[0] == 0.15 and c.value[-1] == 0.3
    assert np.all(np.diff(c.omega) > 0)  # the fold moves up in Ω with the amplitude (hardening)
    for i in range(len(c)):
        assert np.min(np.abs(c.multipliers[i] - 1.0)) < 1e-8
    assert set(c.stable_side) == {"above"}  # the jump up: the small orbit exists below, the large above
    # at 3 points of the curve a one-parameter continuation from Ω = 0.9 (one orbit there: the large
    # one, followed up to the upper fold, back along the middle one to this fold) has its fold
    for i in (0, c.start, len(c) - 1):
        p, om = float(c.value[i]), float(c.omega[i])
        res = continuation(_model("clearance", R=p), (0.9, 1.45), progress=False)
        assert abs(_nearest(res, "fold", om).omega - om) <= 1e-6, (p, om)


@pytest.mark.slow
def test_clearance_fold_curves_meet_at_a_cusp():
    """Towards smaller R the clearance's two folds merge (a cusp near R = 0.1063, Ω = 1.0152): both
    fold curves end there, at the same point (1e-4)."""
    opt = ChartOptions(omega_window=0.2)
    ends = []
    for om in (1.0956, 1.22295):
        c = chart("clearance", ("fold", om), "R", (0.1, 0.25), values={"R": 0.2}, options=opt)
        lo_end = c.special_points[0]
        assert lo_end.kind == "curve-end" and 0.105 < lo_end.value < 0.108, lo_end
        ends.append((lo_end.value, lo_end.omega))
    assert abs(ends[0][0] - ends[1][0]) < 1e-4 and abs(ends[0][1] - ends[1][1]) < 1e-4, ends


def test_chart_from_a_period_two_branch(tmp_path):
    """The second period doubling (period 2 → 4): with k⁻ = 20 the paper's oscillator's period-2 branch
    doubles again at Ω ≈ 4.2521; its pd curve in k⁻ (n_periods = 2) is made of genuine period-2
    orbits with a multiplier −1 of the 2-period map, and one-parameter continuations of the
    period-2 branch put the period doubling at the curve's Ω (1e-6); the CLI's --periods 2 draws it."""
    c = chart("bilinear-stiffness", ("pd", 4.2521), "k_minus", (18.0, 22.0), values={"k_minus": 20.0}, n_periods=2,
              options=ChartOptions(ds_max=0.2))  # fmt: skip
    assert c.attrs["n_periods"] == 2 and [sp.kind for sp in c.special_points] == ["span-end", "span-end"]
    assert c.value[0] == 18.0 and c.value[-1] == 22.0 and abs(c.omega[c.start] - 4.2521) < 1e-3
    for i in range(0, len(c), 4):
        pm = PeriodMap(_model("bilinear-stiffness", k_minus=float(c.value[i])).runtime(float(c.omega[i])))
        assert np.abs(pm.run(c.z0[i], 1).z_end - c.z0[i]).max() > 0.1  # not a period-1 orbit
        res = pm.run(c.z0[i], 2, jacobian=True)
        assert np.abs(res.z_end - c.z0[i]).max() <= 1e-10 * max(1.0, np.abs(c.z0[i]).max())
        assert np.min(np.abs(np.linalg.eigvals(res.Phi) + 1.0)) < 1e-8
    for i in (0, c.start, len(c) - 1):
        p, om = float(c.value[i]), float(c.omega[i])
        res = continuation(_model("bilinear-stiffness", k_minus=p), (om - 0.05, om + 0.05), n_periods=2, progress=False)
        found = [sp.omega for sp in res.special_points if sp.kind == "pd" and sp.n_periods == 2]
        assert found and min(abs(w - om) for w in found) <= 1e-6, (p, om, found)
    out = tmp_path / "p2.csv"
    argv = ["chart", "bilinear-stiffness", "--set", "k_minus=20", "--point", "pd@4.2521", "--param", "k_minus=19:21",
            "--periods", "2", "--out", str(out)]  # fmt: skip
    assert main(argv) == 0
    rows = list(csv.DictReader(out.open()))
    assert float(rows[0]["k_minus"]) == 19.0 and float(rows[-1]["k_minus"]) == 21.0


def test_a_step_that_would_leave_the_span_lands_on_its_end():
    """The clearance's upper fold (R = 0.3) continued in the damping c down to c = 0.01: a step
    whose prediction leaves the span is solved at the span's end, so the model is never built at a
    damping ≤ 0, where it does not exist (its fast block is singular there)."""
    c = chart(
        "clearance", ("fold", 1.2967), "c", (0.01, 0.12), values={"R": 0.3}, options=ChartOptions(omega_window=0.4)
    )
    assert [s.kind for s in c.special_points] == ["span-end", "span-end"]
    assert float(c.value.min()) == 0.01 and float(c.value.max()) == 0.12


#: written for the grazing–period-doubling tests: the file's comment says what it is
STOP_OSCILLATOR = DATA / "stiffness_stop.toml"


@pytest.fixture(scope="module")
def stop_file():
    return str(STOP_OSCILLATOR)


def _stop(path, **values):
    eps, build = system_builder(None, path)
    return build_model(build(eps, values), "full")


def _free_pd(path, omega):
    """The stop-free oscillator's (g = 10) period doubling nearest ``omega``, located to 1e-10 on the
    augmented system (the start point of a chart)."""
    c = chart(None, ("pd", omega), "g", (9.99, 10.0), system_file=path, values={"g": 10.0})
    return float(c.omega[c.start])


@pytest.fixture(scope="module")
def corner(stop_file):
    """The period doubling at Ω ≈ 2.1255 (g = 2) continued in g, with switching."""
    return chart(None, ("pd", 2.1255), "g", (1.4, 2.2), system_file=stop_file, switch=True)


def test_pd_curve_meets_a_grazing_pd_point(corner, stop_file):
    """Towards smaller g the pd curve stays at the stop-free period doubling until the orbit grazes
    the stop: there the curve turns a corner (the corrector cannot follow it, Φ gains a √depth term)
    and the grazing–pd point is located where the orbit's largest x1 − g reaches zero.  Checked in
    closed form: its Ω is the stop-free model's period doubling (g = 10) and its g the largest x1 of
    that orbit (1e-8); a one-parameter continuation at that g has the pd and the stop's grazing there
    (1e-6)."""
    c = corner
    lo_end, hi_end = c.special_points
    assert lo_end.kind == "grazing-pd" and lo_end.info["surfaces"] == [1] and "grazes stop" in lo_end.info["reason"]
    assert hi_end.kind == "span-end" and c.value[-1] == 2.2
    assert np.ptp(c.omega) <= 1e-9  # (the stop is not touched: Ω does not depend on g)
    free = _free_pd(stop_file, 2.1255)
    assert abs(lo_end.omega - free) <= 1e-8
    pm = PeriodMap(_stop(stop_file, g=10.0).runtime(free))
    res = pm.run(lo_end.z0, 1, record=1)
    assert abs(res.maxima[list(pm.rt.output_names).index("x1")] - lo_end.value) <= 1e-8
    here = continuation(_stop(stop_file, g=lo_end.value), (lo_end.omega - 0.01, lo_end.omega + 0.01), progress=False)
    assert abs(_nearest(here, "pd", lo_end.omega).omega - lo_end.omega) <= 1e-6
    assert abs(_nearest(here, "grazing", lo_end.omega, "stop").omega - lo_end.omega) <= 1e-6


def test_switch_to_the_grazing_curve_at_a_grazing_pd_point(corner, stop_file):
    """The stop's grazing curve started at the corner passes through it and, at 3 values of g, a
    one-parameter continuation puts the stop's grazing at its Ω (1e-6).  Towards smaller g it meets
    the second period doubling of the stop-free oscillator (Ω ≈ 2.6001, where its period-2 branch
    closes) at another grazing–pd point, located from that pd curve's stop-free side: its Ω is the
    stop-free period doubling (1e-8)."""
    c = corner
    g = c.switched[0]
    sp = c.special_points[0]
    assert g.kind == "grazing" and g.attrs["surface"] == "stop" and g.attrs["link"]["kind"] == "grazing-pd"
    assert g.value[g.start] == sp.value and g.omega[g.start] == sp.omega
    assert g.value.min() < sp.value < g.value.max()
    for gv in (1.5, 1.6, 1.9):
        i = int(np.argmin(np.abs(g.value - gv)))
        p, om = float(g.value[i]), float(g.omega[i])
        res = continuation(_stop(stop_file, g=p), (om - 0.01, om + 0.01), progress=False)
        assert abs(_nearest(res, "grazing", om, "stop").omega - om) <= 1e-6, (p, om)
    lo_end, hi_end = g.special_points
    assert lo_end.kind == "grazing-pd" and hi_end.kind == "span-end"
    assert abs(lo_end.omega - _free_pd(stop_file, 2.6001)) <= 1e-8


def test_switch_to_the_pd_curve_beyond_the_corner(corner, stop_file):
    """Beyond the corner the pd curve's orbit crosses the stop; that piece leaves the corner tangent
    to the grazing curve and is started a little way along it (by a continuation in Ω there).  It
    runs from the corner to the second grazing–pd point (the same two points to 1e-8), every
    orbit on it crosses the stop, and one-parameter continuations at g = 1.55 and 1.65 put a pd
    at its Ω (1e-6)."""
    c = corner
    sp = c.special_points[0]
    assert sp.info["corner"] and "full.2" in sp.info["beyond"]
    b = c.switched[1]
    assert b.kind == "pd" and b.curve_id == "full.2" and b.attrs["link"]["kind"] == "grazing-pd"
    ends = sorted(b.special_points, key=lambda e: e.value)
    other = c.switched[0].special_points[0]  # the grazing curve's second grazing–pd point
    assert [e.kind for e in ends] == ["grazing-pd", "grazing-pd"]
    assert abs(ends[0].value - other.value) <= 1e-8 and abs(ends[0].omega - other.omega) <= 1e-8
    assert abs(ends[1].value - sp.value) <= 1e-8 and abs(ends[1].omega - sp.omega) <= 1e-8
    for gv in (1.55, 1.65):
        i = int(np.argmin(np.abs(b.value - gv)))
        p, om = float(b.value[i]), float(b.omega[i])
        res = continuation(_stop(stop_file, g=p), (om - 0.01, om + 0.01), progress=False)
        assert abs(_nearest(res, "pd", om).omega - om) <= 1e-6, (p, om)
        pm = PeriodMap(_stop(stop_file, g=p).runtime(om))
        hi = pm.run(b.z0[i], 1, record=1).maxima[list(pm.rt.output_names).index("x1")]
        assert hi > p  # (the orbit crosses the stop)


def test_grazing_curve_meets_the_grazing_pd_point(corner, stop_file):
    """The other way round: the stop's grazing at g = 1.7 continued in g meets the same grazing–pd
    point (the pd test changes sign along it; located from the pd curve's stop-free side, since on
    the grazing curve Φ is known only to about √tol), where the pd curve is started: at g above the
    point it is the stop-free period doubling."""
    g = chart(None, ("grazing", 2.12), "g", (1.6, 1.8), system_file=stop_file, values={"g": 1.7}, switch=True)
    ends = {sp.kind: sp for sp in g.special_points}
    ref = corner.special_points[0]
    assert abs(ends["grazing-pd"].value - ref.value) <= 1e-8 and abs(ends["grazing-pd"].omega - ref.omega) <= 1e-8
    (pd,) = g.switched
    assert pd.kind == "pd" and pd.value.max() == 1.8
    assert np.abs(pd.omega[pd.value > ref.value] - ref.omega).max() <= 1e-8


#: written for the fold–flip tests: the file's comment says what it is
TWO_OSCILLATORS = DATA / "two_oscillators.toml"


@pytest.fixture(scope="module")
def two_file():
    return str(TWO_OSCILLATORS)


@pytest.fixture(scope="module")
def flip(two_file):
    """The first oscillator's period doubling on the upper sheet of the second one's resonance
    (Ω ≈ 2.18025 at k⁻ = 1.9) continued in k⁻, with switching."""
    return chart(None, ("pd", 2.180251), "k_minus", (1.8, 2.1), system_file=two_file, options=ChartOptions(omega_window=0.3), switch=True)  # fmt: skip


def _upper_sheet(path, k_minus, omega):
    """The special points of a one-parameter continuation from Ω = 1.9 (one orbit there) up the
    resonance's upper sheet and past its fold, with steps small enough to separate the pd and the
    fold that lie 1e-4 apart near the fold–flip point."""
    opts = ContinuationOptions(switch_period_doubling=False, ds=1e-3, ds_max=2e-3)
    return continuation(_stop(path, k_minus=k_minus), (1.9, omega + 0.005), options=opts, progress=False)


def test_pd_curve_meets_a_fold_flip_point(flip, two_file):
    """Towards larger k⁻ the period doubling reaches the upper fold of the second oscillator's
    resonance: a fold–flip point (multipliers −1 and +1).  A one-parameter continuation at its k⁻
    has the pd and the fold at its Ω (1e-6)."""
    c = flip
    lo_end, hi_end = c.special_points
    assert lo_end.kind == "span-end" and hi_end.kind == "fold-flip" and 1.95 < hi_end.value < 1.97
    mu = hi_end.multipliers
    assert np.min(np.abs(mu + 1.0)) <= 1e-8 and np.min(np.abs(mu - 1.0)) <= 1e-4
    res = _upper_sheet(two_file, hi_end.value, hi_end.omega)
    assert abs(_nearest(res, "pd", hi_end.omega).omega - hi_end.omega) <= 1e-6
    assert abs(_nearest(res, "fold", hi_end.omega).omega - hi_end.omega) <= 1e-6


def test_switch_to_the_fold_curve_at_a_fold_flip_point(flip, two_file):
    """The fold curve started at the fold–flip point passes through it, a multiplier within 1e-8 of
    +1 along it, and one-parameter continuations at k⁻ = 1.85 and 2.05 put the fold at its Ω (1e-6)."""
    c = flip
    sp = c.special_points[1]
    (f,) = c.switched
    assert f.kind == "fold" and f.attrs["link"]["kind"] == "fold-flip" and sp.info["switched_to"] == "full.1"
    assert f.value[f.start] == sp.value and abs(f.omega[f.start] - sp.omega) <= 1e-8
    assert f.value[0] == 1.8 and f.value[-1] == 2.1
    assert max(np.min(np.abs(mu - 1.0)) for mu in f.multipliers) <= 1e-8
    for kv in (1.85, 2.05):
        i = int(np.argmin(np.abs(f.value - kv)))
        p, om = float(f.value[i]), float(f.omega[i])
        res = _upper_sheet(two_file, p, om)
        assert abs(_nearest(res, "fold", om).omega - om) <= 1e-6, (p, om)


@pytest.mark.slow
def test_fold_curve_meets_the_fold_flip_point(flip, two_file):
    """The other way round: the upper fold at k⁻ = 1.9 continued in k⁻ meets the same fold–flip
    point (the pd test changes sign along it, 1e-6) and switches to the pd curve, which is the pd
    curve of the fixture below it (the same Ω at k⁻ = 1.8, 1e-8)."""
    g = chart(None, ("fold", 2.182839), "k_minus", (1.8, 2.1), system_file=two_file, options=ChartOptions(omega_window=0.3), switch=True)  # fmt: skip
    ends = {sp.kind: sp for sp in g.special_points}
    ref = flip.special_points[1]
    assert abs(ends["fold-flip"].value - ref.value) <= 1e-6 and abs(ends["fold-flip"].omega - ref.omega) <= 1e-6
    (pd,) = g.switched
    assert pd.kind == "pd" and pd.value[0] == 1.8 and abs(pd.omega[0] - flip.omega[0]) <= 1e-8


def test_period_two_grazing_curve_ends_where_its_local_extremum_vanishes():
    """The paper oscillator's period-2 orbit grazes its surface at Ω ≈ 2.18616 (a local extremum of
    x1 over the two periods).  Continued in c, the grazing curve turns in c near 0.177 and ends at
    c ≈ 0.1629 where that local extremum merges with its neighbour (a one-parameter continuation at
    c = 0.165 has two grazings there, 3e-4 apart).  It used to stop with the ConvergenceError of a
    forward difference whose extremum reached its window's edge; such a step is now shortened."""
    c = chart("bilinear-stiffness", ("grazing", 2.186155), "c", (0.05, 0.2), n_periods=2,
              options=ChartOptions(omega_window=0.05))  # fmt: skip
    lo_end, hi_end = c.special_points
    assert lo_end.kind == "span-end" and c.value[0] == 0.05
    assert hi_end.kind == "curve-end" and 0.162 < hi_end.value < 0.164 and "local extremum" in hi_end.info["reason"]
    assert c.value.max() > 0.175  # (the turn)
    for cv, part in ((0.12, c.omega < 2.25), (0.165, c.omega > 2.25)):
        i = np.flatnonzero(part)[np.argmin(np.abs(c.value[part] - cv))]
        p, om = float(c.value[i]), float(c.omega[i])
        res = continuation(_model("bilinear-stiffness", c=p), (om - 0.02, om + 0.02), n_periods=2, progress=False)
        found = [sp.omega for sp in res.special_points if sp.kind == "grazing" and sp.n_periods == 2]
        assert found and min(abs(w - om) for w in found) <= 1e-6, (p, om, found)


@pytest.mark.parametrize("variant", ["auto", "min"])
def test_rom_pd_curve_meets_the_grazing_pd_point(corner, stop_file, variant):
    """The ROMs' pd curves turn the same corner: their grazing–pd point lies within O(ε) of the full
    model's (ε = 0.01; `auto` within 1.1e-3 in g, `min` 0.019)."""
    c = chart(None, ("pd", 2.1255), "g", (1.4, 2.2), system_file=stop_file, variant=variant)
    lo_end = c.special_points[0]
    ref = corner.special_points[0]
    assert lo_end.kind == "grazing-pd" and "grazes stop" in lo_end.info["reason"]
    assert abs(lo_end.value - ref.value) <= 3 * 0.01 and abs(lo_end.omega - ref.omega) <= 3 * 0.01
