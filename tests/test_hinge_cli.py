"""The command line on systems with several elements: simulate, frc, check, derive, study on a small
[[element]] file, --variant rules (auto, region labels), one-line errors, subsystem tables."""

import csv
import json
from pathlib import Path

import numpy as np
import pytest
import sympy
from test_systemfile_hinge import DAMPER_ONLY, DAMPER_SWITCHING, HINGE

from pwlreduce.cli import main
from pwlreduce.files.system_file import read_system_file, read_system_text
from pwlreduce.models import bilinear_damping
from pwlreduce.reduction import reduce
from pwlreduce.reduction.manifolds import slow_manifold
from pwlreduce.system.forcing import basis
from pwlreduce.system.hinge import HingeSystem

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"
CLEARANCE = str(EXAMPLES / "clearance.toml")


@pytest.fixture
def hinge_file(tmp_path):
    p = tmp_path / "two.toml"
    p.write_text(HINGE)
    return str(p)


def run(capsys, *argv):
    code = main([str(a) for a in argv])
    out, err = capsys.readouterr()
    return code, out, err


def rows_of(path):
    with open(path) as fh:
        return list(csv.reader(fh))


# -- simulate and frc -----------------------------------------------------------------------------
@pytest.mark.parametrize("variant", ["full", "auto", "min", "discontinuous", "--variant=-+,+-"])
def test_simulate_clearance(capsys, tmp_path, variant):
    out = tmp_path / "t.csv"
    flag = [variant] if variant.startswith("--") else ["--variant", variant]
    code, text, err = run(
        capsys, "simulate", "--system", CLEARANCE, *flag, "--omega", 1.0, "--t-end", 30, "--samples", 50, "--out", out
    )
    assert code == 0, err
    rows = rows_of(out)
    assert rows[0] == ["t", "x1", "x2", "y1", "y2"] and len(rows) == 51
    assert all(np.isfinite(float(v)) for v in rows[-1])
    if variant in ("auto", "--variant=-+,+-"):
        assert "composition per fast variable" in text and "y1 = " in text


def test_simulate_rom_follows_the_full_model(capsys, tmp_path):
    """The auto ROM's x1 stays within a few ε of the full model's (ε = 0.01, a short run)."""
    paths = {}
    for v in ("full", "auto"):
        paths[v] = tmp_path / f"{v}.csv"
        code, _, err = run(
            capsys, "simulate", "--system", CLEARANCE, "--variant", v, "--omega", 1.2, "--t-end", 40,
            "--samples", 200, "--out", paths[v],
        )  # fmt: skip
        assert code == 0, err
    full = np.array(rows_of(paths["full"])[1:], dtype=float)
    rom = np.array(rows_of(paths["auto"])[1:], dtype=float)
    assert np.max(np.abs(full[:, 1] - rom[:, 1])) < 0.05 * np.max(np.abs(full[:, 1]))


@pytest.mark.parametrize("method", ["sweep-up", "continuation"])
def test_frc_on_a_hinge_file(capsys, tmp_path, hinge_file, method):
    out = tmp_path / "f.csv"
    code, text, err = run(
        capsys, "frc", "--system", hinge_file, "--variant", "auto", "--omega", "0.8:1.2:0.2", "--method", method,
        "--periods", 20, "--out", out,
    )  # fmt: skip
    assert code == 0, err
    rows = rows_of(out)
    assert rows[0][:4] == ["omega", "period", "x1_max", "x1_min"]
    assert len(rows) >= 4 and float(rows[1][0]) == pytest.approx(0.8)
    assert f"{method} of the auto model of two-hinges" in text


# -- check ----------------------------------------------------------------------------------------
def test_check_json_per_region_and_element(capsys):
    code, out, err = run(capsys, "check", "--system", CLEARANCE, "--json")
    assert code == 0, err
    doc = json.loads(out)
    assert doc["continuous"] is True and doc["attracting"] is True
    assert set(doc["convergent"]) == {"feasible", "margin"}
    assert doc["regions"] == ["--", "+-", "-+"] and doc["elements"] == ["gap+", "gap-"]
    assert set(doc["eigenvalues"]) == {"--", "+-", "-+"}
    assert set(doc["critical_manifold_gaps"]) == {"gap+", "gap-"} and doc["critical_manifold_gap"] < 1e-12
    # order 1: residuals O(ε²) relative to entries of size one
    assert all(0 < r < 1e-3 for r in doc["invariance_residuals"].values())
    for v in ("critical", "min", "max", "auto"):
        assert doc["roms"][v]["continuous"] is True, v
        assert doc["roms"][v]["max_lift_jump"] < 1e-9, v
    assert doc["roms"]["discontinuous"]["continuous"] is False
    assert [c["fast"] for c in doc["auto_choices"]] == ["y1", "y2"]


def test_check_text_and_exact_order(capsys, hinge_file):
    code, out, err = run(capsys, "check", "--system", hinge_file, "--order", "exact")
    assert code == 0, err
    assert "eigenvalues of D[+-] at ε = 0" in out and "stop: gap" in out and "ROM auto" in out
    code, out, err = run(capsys, "check", "--system", hinge_file, "--order", "exact", "--json")
    assert all(r < 1e-10 for r in json.loads(out)["invariance_residuals"].values())


# -- derive ---------------------------------------------------------------------------------------
def _value(expr_text, names, x, t, omega, params):
    syms = {n: sympy.Symbol(n, real=True) for n in names}
    e = sympy.sympify(expr_text, locals={**syms, "t": sympy.Symbol("t", real=True), "Omega": sympy.Symbol("Omega")})
    subs = {sympy.Symbol(n, real=True): v for n, v in zip(names, x)}
    subs.update({s: params[s.name] for s in e.free_symbols if s.name in params})
    subs.update({s: t for s in e.free_symbols if s.name == "t"})
    subs.update({s: omega for s in e.free_symbols if s.name == "Omega"})
    return float(e.xreplace(subs))


def test_derive_json_keys_per_region_and_values(capsys):
    code, out, err = run(capsys, "derive", "--system", CLEARANCE, "--json", "--order", 2)
    assert code == 0, err
    doc = json.loads(out)
    assert doc["symbolic"] is True and doc["regions"] == ["--", "+-", "-+"]
    for lb in doc["regions"]:
        for tag in ("c", "1", "2"):
            assert len(doc[f"h_{tag}[{lb}]"]) == 2
    assert "h_c_plus" not in doc  # the one-element keys only for one element
    assert set(doc["subsystems"]) == {"far-field", "min", "max"}
    assert all(set(r) == {"conditions", "fast", "region"} for r in doc["subsystems"]["min"]["rows"])
    # the closed form at the defaults is the numeric manifold: h_c + ε h_1 + ε² h_2 at a point
    system = read_system_file(CLEARANCE).build()
    x, t, om = (0.35, -0.2), 0.7, 1.3
    for lb in doc["regions"]:
        h = slow_manifold(system, lb, 2, om)
        for i in range(2):
            got = sum(
                system.eps**j * _value(doc[f"h_{tag}[{lb}]"][i], ["x1", "x2"], x, t, om, dict(system.params))
                for j, tag in enumerate(("c", "1", "2"))
            )
            want = h.H[i] @ x + h.V[i] @ basis(t, om, system.forcing.n_harmonics)
            assert got == pytest.approx(want, rel=1e-12, abs=1e-13)


def test_derive_one_element_file_has_the_switching_keys_and_formulas(capsys, tmp_path):
    """One [[element]] gives the keys of a [switching] file too, with the same closed forms."""
    docs = {}
    for name, text in (("one", DAMPER_ONLY.replace("g = 0.3\n", "")), ("switching", DAMPER_SWITCHING)):
        p = tmp_path / f"{name}.toml"
        p.write_text(text)
        code, out, err = run(capsys, "derive", "--system", p, "--json")
        assert code == 0, err
        docs[name] = json.loads(out)
    one, sw = docs["one"], docs["switching"]
    assert one["regions"] == ["-", "+"]
    for key in ("h_c_plus", "h_c_minus", "h_1_plus", "h_1_minus"):
        assert one[key] == one[f"h_{key[2]}[{'+' if key.endswith('plus') else '-'}]"]
        for a, b in zip(one[key], sw[key]):
            assert sympy.simplify(sympy.sympify(a) - sympy.sympify(b)) == 0, key


def test_derive_numeric_beyond_the_symbolic_limit(capsys, monkeypatch, hinge_file):
    from pwlreduce.cli import derive_tables

    code, out, _ = run(capsys, "derive", "--system", hinge_file, "--json")
    symbolic = json.loads(out)
    monkeypatch.setattr(derive_tables, "MAX_SYMBOLIC_ELEMENTS", 1)
    code, out, err = run(capsys, "derive", "--system", hinge_file, "--json", "--omega", 1.0)
    assert code == 0, err
    doc = json.loads(out)
    assert doc["symbolic"] is False and "beyond the symbolic limit" in doc["note"]
    params = dict(read_system_text(HINGE).build().params)
    for lb in doc["regions"]:
        for tag in ("c", "1"):
            a = _value(doc[f"h_{tag}[{lb}]"][0], ["x1", "x2"], (0.4, 0.1), 0.3, 1.0, params)
            b = _value(symbolic[f"h_{tag}[{lb}]"][0], ["x1", "x2"], (0.4, 0.1), 0.3, 1.0, params)
            assert a == pytest.approx(b, rel=1e-12, abs=1e-14)
    code, out, _ = run(capsys, "derive", "--system", hinge_file)
    assert "note: 2 elements and 3 states are beyond the symbolic limit" in out


def test_derive_text_and_latex(capsys, hinge_file):
    code, out, err = run(capsys, "derive", "--system", hinge_file, "--set", "g=0.5")
    assert code == 0, err
    assert "stop: active where -g + x1 >= 0" in out and "regions: --, +-, -+, ++" in out
    assert "g = 0.5 (substituted)" in out and "h_c[++]" in out
    assert "subsystems of the far-field reduced model" in out
    code, out, err = run(capsys, "derive", "--system", hinge_file, "--latex")
    assert code == 0 and out.startswith("% two-hinges") and "h_{c,1}^{[+-]}" in out


# -- study ----------------------------------------------------------------------------------------
def test_study_on_the_clearance(capsys, tmp_path):
    xr = pytest.importorskip("xarray")
    out = tmp_path / "s.nc"
    code, text, err = run(
        capsys, "study", "--system", CLEARANCE, "--grid", "gap=0.5,1.0", "--omega", "0.9:1.1:0.2",
        "--variant", "auto", "--variant=-+/+-", "--out", out, "--workers", 1, "--no-progress",
        "--periods", 10, "--record", 2,
    )  # fmt: skip
    assert code == 0, err
    assert "2 of 2 grid points ok" in text
    ds = xr.open_dataset(out)
    assert list(ds["variant"].values) == ["auto", "-+/+-"]
    assert np.all(np.isfinite(ds["max_abs_E"].values))
    ds.close()


# -- errors ---------------------------------------------------------------------------------------
@pytest.mark.parametrize(
    "edit, argv, message",
    [
        (lambda t: t + "\n[switching]\nnormal = [1, 0, 0]\n", ["check"], "give either [switching]"),
        (lambda t: t.replace("normal = { y1 = 1 }", "normal = { q = 1 }"), ["derive"], "unknown state 'q'"),
        (lambda t: t, ["frc", "--variant", "+-,max", "--omega", "1:2:0.5", "--out", "o.csv"], "must hold 1 rules"),
        (
            lambda t: t,
            ["simulate", "--variant", "++-", "--omega", "1", "--t-end", "1", "--out", "o.csv"],
            "rule '++-' for fast variable y1",
        ),
        (
            lambda t: t,
            ["simulate", "--variant", "x,y", "--omega", "1", "--t-end", "1", "--out", "o.csv"],
            "argument --variant",
        ),
    ],
)
def test_errors_are_one_line_exit_2(capsys, tmp_path, monkeypatch, edit, argv, message):
    monkeypatch.chdir(tmp_path)
    p = tmp_path / "bad.toml"
    p.write_text(edit(HINGE))
    code, out, err = run(capsys, argv[0], "--system", p, *argv[1:])
    assert code == 2
    assert err.startswith("pwlreduce: error: ") and err.count("\n") == 1 and "Traceback" not in err
    assert message in err


def test_a_region_label_is_a_rule(capsys, tmp_path, hinge_file):
    code, text, err = run(
        capsys, "simulate", "--system", hinge_file, "--variant", "+-", "--omega", 1, "--t-end", 5, "--samples", 10,
        "--out", tmp_path / "o.csv",
    )  # fmt: skip
    assert code == 0, err
    assert "y1 = h[+-]" in text


# -- subsystem tables -----------------------------------------------------------------------------
def test_one_element_tables_are_the_paper_tables():
    """One element, as a CPWLSystem or in its hinge form: the rows of Tables 1–2 (one model class)."""
    cpwl = bilinear_damping(0.1)
    hinge = HingeSystem.from_cpwl(cpwl)
    for v in ("min", "max", "discontinuous"):
        want = reduce(cpwl, v, 1).subsystem_table()
        got = reduce(hinge, v, 1).subsystem_table(1.0)
        assert got.rows == want.rows, v
        assert {r["region"] for r in got.rows} == {"+", "-"}
        assert all(r["fast"]["y1"][-1] in "+-" and r["fast"]["y1"].startswith("h_s1") for r in got.rows)


def test_clearance_table_with_region_rules():
    h = read_system_file(CLEARANCE).build()
    t = reduce(h, ("-+", "+-"), 1).subsystem_table(1.0)
    assert [r["region"] for r in t.rows] == ["--", "+-", "-+"]
    assert all(r["fast"] == {"y1": "h_s,y1[-+]", "y2": "h_s,y2[+-]"} for r in t.rows)
    assert t.rows[1]["conditions"] == ["x1 - 1 >= 0", "-x1 - 1 < 0"]
    text = str(t)
    assert text.splitlines()[0].split("|")[0].strip() == "conditions" and "h_s,y1[-+]" in text
    auto = reduce(h, "far-field", 1).subsystem_table(1.0)
    # every row of the auto table: its conditions name the pieces it takes
    for r in auto.rows:
        for f, piece in r["fast"].items():
            assert piece.startswith(f"h_s,{f}[")


def test_derive_of_the_built_in_clearance_is_symbolic(capsys):
    """The built-in clearance has a shipped example file of the same model: derive is closed-form,
    and with a parameter set the closed form is taken at that value; the half car stays numeric."""
    code, out, err = run(capsys, "derive", "clearance", "--json")
    assert code == 0, err
    doc = json.loads(out)
    assert doc["symbolic"] is True and "k_c" in doc["h_c[+-]"][0]
    code, out, err = run(capsys, "derive", "half-car", "--eps", 0.01, "--json")
    assert code == 0, err
    assert json.loads(out)["symbolic"] is False
