"""Tests of the command line (pwlreduce.cli): derive, one-line errors, the extension hook."""

import json
import subprocess
import sys
from pathlib import Path

import pytest
import sympy

from pwlreduce import cli
from pwlreduce.cli import main
from pwlreduce.errors import ParameterError

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"

# plain symbols, as sympy.sympify creates them from the printed JSON strings
x1, x2, t, Om, R, k, m, c, cp, cm, kp, km = sympy.symbols("x1 x2 t Omega R k m c c_plus c_minus k_plus k_minus")


def eq9(cs):
    return [x1 + cs / k * x2 + R * sympy.sin(Om * t), x2]


def eq17(cs):
    return [
        (cs**2 / (k * m) - 1) * x1
        - cs / k * (2 - cs**2 / (k * m)) * x2
        - cs * R * Om / k * sympy.cos(Om * t)
        - R * sympy.sin(Om * t),
        cs / m * x1 + (cs**2 / (k * m) - 1) * x2 - R * Om * sympy.cos(Om * t),
    ]


def eq47(ks):
    return [ks / k * x1 + c / k * x2 - c * R * Om / k * sympy.cos(Om * t), R * Om * sympy.cos(Om * t)]


def eq50_51(ks):
    return [
        c**2 * ks / (m * k**2) * x1
        - c / k * (ks / k - c**2 / (m * k)) * x2
        - c * R * Om / k * (c**2 / (m * k) - ks / k) * sympy.cos(Om * t)
        + R * Om**2 * (m / k - c**2 / k**2) * sympy.sin(Om * t),
        -c * ks / (m * k) * x1
        + (ks / k - c**2 / (k * m)) * x2
        + R * Om * (c**2 / (m * k) - ks / k) * sympy.cos(Om * t)
        + c * R * Om**2 / k * sympy.sin(Om * t),
    ]


def run(capsys, *argv):
    code = main(list(argv))
    out, err = capsys.readouterr()
    return code, out, err


def derive_json(capsys, *argv):
    code, out, err = run(capsys, "derive", *argv, "--json")
    assert code == 0, err
    assert err == ""
    doc = json.loads(out)
    return {key: ([sympy.sympify(e) for e in val] if key.startswith("h_") else val) for key, val in doc.items()}


def same(got, expected):
    assert len(got) == len(expected)
    for a, b in zip(got, expected):
        assert sympy.simplify(a - b) == 0, (a, b)


# -- derive --------------------------------------------------------------------------------
def test_derive_json_bilinear_damping_eq9_eq17(capsys):
    doc = derive_json(capsys, "bilinear-damping")
    assert set(doc) == {"states", "h_c_plus", "h_c_minus", "h_1_plus", "h_1_minus", "subsystems"}
    assert doc["states"] == ["x1", "x2", "y1", "y2"]
    same(doc["h_c_plus"], eq9(cp))
    same(doc["h_c_minus"], eq9(cm))
    same(doc["h_1_plus"], eq17(cp))
    same(doc["h_1_minus"], eq17(cm))


def test_derive_json_bilinear_stiffness_eq47_eq50_eq51(capsys):
    doc = derive_json(capsys, "bilinear-stiffness")
    same(doc["h_c_plus"], eq47(kp))
    same(doc["h_c_minus"], eq47(km))
    same(doc["h_1_plus"], eq50_51(kp))
    same(doc["h_1_minus"], eq50_51(km))


def test_derive_set_substitutes(capsys):
    doc = derive_json(capsys, "bilinear-damping", "--set", "c_plus=0.2")
    for key in ("h_c_plus", "h_1_plus"):
        assert all(cp not in e.free_symbols for e in doc[key])
    same(doc["h_1_plus"], eq17(sympy.Rational(1, 5)))
    same(doc["h_1_minus"], eq17(cm))  # c_minus stays symbolic
    # comma-separated and repeated forms; the later value wins
    doc = derive_json(capsys, "bilinear-damping", "--set", "c_plus=0.2,c_minus=1.8", "--set", "k=2", "--set", "k=1")
    ref = [e.subs({cm: sympy.Rational(9, 5), k: 1}) for e in eq17(cm)]
    same(doc["h_1_minus"], ref)
    assert all(k not in e.free_symbols for e in doc["h_1_plus"])


def test_derive_order_adds_terms_and_keeps_five_keys(capsys):
    doc = derive_json(capsys, "bilinear-stiffness", "--order", "2")
    assert {"h_2_plus", "h_2_minus"} <= set(doc)
    assert len(doc["h_2_plus"]) == 2
    doc = derive_json(capsys, "bilinear-stiffness", "--order", "0")
    assert set(doc) == {"states", "h_c_plus", "h_c_minus", "h_1_plus", "h_1_minus", "subsystems"}


def test_derive_system_file_matches_model(capsys):
    mine = derive_json(capsys, "--system", str(EXAMPLES / "quarter_car.toml"))
    ref = derive_json(capsys, "bilinear-damping")
    assert mine["states"] == ref["states"]
    for key in ("h_c_plus", "h_c_minus", "h_1_plus", "h_1_minus"):
        same(mine[key], ref[key])
    mine = derive_json(capsys, "--system", str(EXAMPLES / "quarter_car.toml"), "--set", "c_plus=0.2")
    same(mine["h_1_plus"], eq17(sympy.Rational(1, 5)))


def test_derive_text_prints_manifolds_and_tables(capsys):
    code, out, err = run(capsys, "derive", "bilinear-damping")
    assert code == 0 and err == ""
    assert "h_c+" in out and "h_1-" in out
    assert "min-matched" in out and "max-matched" in out
    assert out.count("| region") == 2
    assert "R*sin(Omega*t) + c_plus*x2/k + x1" in out


def test_derive_mixed_switch_example(capsys):
    code, out, err = run(capsys, "derive", "--system", str(EXAMPLES / "mixed_switch.toml"))
    assert code == 0, err
    assert "region + where -q + x >= 0" in out
    assert "min-matched" in out and "max-matched" in out
    doc = derive_json(capsys, "--system", str(EXAMPLES / "mixed_switch.toml"))
    assert doc["states"] == ["x", "v", "q"]
    kg, x = sympy.symbols("k_g x")
    same(doc["h_c_plus"], [kp * x / (kp + kg)])


def test_derive_latex(capsys):
    code, out, err = run(capsys, "derive", "bilinear-damping", "--latex")
    assert code == 0, err
    assert "h_{c,1}^{+} =" in out and "h_{1,2}^{-} =" in out
    assert r"\frac{c^{+} x_{2}}{k}" in out
    code, out, err = run(capsys, "derive", "bilinear-damping", "--latex", "--json")
    assert code == 2 and len(err.splitlines()) == 1


def test_help_states_eps_defaults(capsys):
    for argv in (["derive", "--help"], ["--help"]):
        code, out, err = run(capsys, *argv)
        assert code == 0
        assert "0.1 for bilinear-damping, 0.01 for bilinear-stiffness" in out
    code, out, _ = run(capsys, "--version")
    assert code == 0 and "pwlreduce" in out


def test_large_eps_warning_is_one_line(capsys):
    code, out, err = run(capsys, "derive", "bilinear-damping", "--eps", "0.3", "--json")
    assert code == 0
    json.loads(out)
    lines = err.splitlines()
    assert len(lines) == 1 and lines[0].startswith("pwlreduce: warning: ") and "eps = 0.3" in lines[0]


# -- one-line errors -----------------------------------------------------------------------
def bad_toml(tmp_path):
    p = tmp_path / "bad.toml"
    p.write_text("name = \n")
    return str(p)


def bad_key(tmp_path):
    p = tmp_path / "badkey.toml"
    p.write_text((EXAMPLES / "quarter_car.toml").read_text().replace('kind = "sin"', 'kind = "square"'))
    return str(p)


def no_eps(tmp_path):
    p = tmp_path / "noeps.toml"
    p.write_text((EXAMPLES / "quarter_car.toml").read_text().replace("eps = 0.1", ""))
    return str(p)


BAD_ARGS = {
    "unknown-model": (lambda p: ["derive", "quarter-bus"], "unknown model 'quarter-bus'"),
    "toml-as-model": (lambda p: ["derive", "ex.toml"], "--system ex.toml"),
    "unknown-parameter": (
        lambda p: ["derive", "bilinear-damping", "--set", "c_pluss=0.2"],
        "unknown parameter 'c_pluss'",
    ),
    "unknown-file-parameter": (
        lambda p: ["derive", "--system", str(EXAMPLES / "mixed_switch.toml"), "--set", "c_plus=1"],
        "unknown parameter 'c_plus'",
    ),
    "set-no-equals": (lambda p: ["derive", "bilinear-damping", "--set", "c_plus"], "NAME=VALUE"),
    "set-not-number": (lambda p: ["derive", "bilinear-damping", "--set", "c_plus=fast"], "must be a number"),
    "set-empty-value": (lambda p: ["derive", "bilinear-damping", "--set", "c_plus="], "NAME=VALUE"),
    "set-bad-comma": (lambda p: ["derive", "bilinear-damping", "--set", "c_plus=1,2"], "NAME=VALUE"),
    "set-eps": (lambda p: ["derive", "bilinear-damping", "--set", "epsilon=0.2"], "--eps"),
    "missing-file": (lambda p: ["derive", "--system", str(p / "missing.toml")], "missing.toml"),
    "invalid-toml": (lambda p: ["derive", "--system", bad_toml(p)], "invalid TOML"),
    "bad-key": (lambda p: ["derive", "--system", bad_key(p)], "forcing[0].kind"),
    "no-model": (lambda p: ["derive"], "MODEL"),
    "model-and-file": (
        lambda p: ["derive", "bilinear-damping", "--system", str(EXAMPLES / "quarter_car.toml")],
        "not both",
    ),
    "bad-eps": (lambda p: ["derive", "bilinear-damping", "--eps", "-1"], "--eps"),
    "bad-order": (lambda p: ["derive", "bilinear-damping", "--order", "two"], "--order"),
    "no-command": (lambda p: [], "COMMAND"),
    "unknown-command": (lambda p: ["simulat"], "simulat"),
    "unknown-option": (lambda p: ["derive", "bilinear-damping", "--jsn"], "--jsn"),
}


@pytest.mark.parametrize("case", sorted(BAD_ARGS))
def test_bad_input_exits_2_with_one_line(case, capsys, tmp_path):
    make_argv, needle = BAD_ARGS[case]
    code, out, err = run(capsys, *make_argv(tmp_path))
    assert code == 2
    assert out == ""
    lines = err.splitlines()
    assert len(lines) == 1, err
    assert lines[0].startswith("pwlreduce: error: ")
    assert needle in lines[0]
    assert "Traceback" not in err


def test_system_file_without_eps(capsys, tmp_path):
    path = no_eps(tmp_path)
    # derive does not need ε ...
    doc = derive_json(capsys, "--system", path)
    same(doc["h_1_plus"], eq17(cp))
    # ... but a command that needs it reports a missing ε
    import argparse

    args = argparse.Namespace(model=None, system=path, set=[], eps=None)
    with pytest.raises(ParameterError, match="--eps"):
        cli._load_model_system(args)
    args.eps = 0.02
    sym, system = cli._load_model_system(args)
    assert system.eps == 0.02 and sym.name == "quarter-car"


def test_load_model_system_defaults_and_overrides():
    import argparse

    args = argparse.Namespace(model="bilinear-stiffness", system=None, set=[[("c", 0.3)]], eps=None)
    sym, system = cli._load_model_system(args)
    assert system.eps == 0.01 and system.params["c"] == 0.3 and sym.name == "bilinear-stiffness"
    args = argparse.Namespace(model="bilinear-damping", system=None, set=[], eps=0.05)
    assert cli._load_model_system(args).system.eps == 0.05
    # the numeric loader: the same system, no symbolic form built
    numeric = cli._load_system(args)
    assert numeric.eps == 0.05 and numeric.n_states == cli._load_model_system(args).system.n_states


def test_model_arguments_are_read_in_the_cli_only():
    """The catalog takes plain arguments; the parsed command line is read by pwlreduce.cli._common."""
    import argparse

    from pwlreduce.models import catalog

    for name in ("model_choice", "set_values", "load_model_system", "load_numeric"):
        assert not hasattr(catalog, name), name
    args = argparse.Namespace(
        model=None, model_option="chain", system=None, set=[[("a", 1.0)], [("a", 2.0), ("b", 3.0)]]
    )
    assert cli._model_choice(args) == ("chain", None)
    assert cli._set_values(args) == {"a": 2.0, "b": 3.0}
    assert cli._set_values(argparse.Namespace()) == {}
    with pytest.raises(ParameterError, match="give the model once: MODEL is clearance but --model is chain"):
        cli._model_choice(argparse.Namespace(model="clearance", model_option="chain", system=None))
    with pytest.raises(ParameterError, match=r"give either MODEL \(chain\) or --system FILE \(x.toml\), not both"):
        cli._model_choice(argparse.Namespace(model="chain", system="x.toml"))
    with pytest.raises(ParameterError, match=r"give a MODEL \(bilinear-damping, .*\) or --system FILE"):
        cli._model_choice(argparse.Namespace())
    with pytest.raises(ParameterError, match=r"--set eps=\.\.\.: ε is not a model parameter; give it with --eps E"):
        cli._load_system(argparse.Namespace(model="bilinear-damping", set=[[("eps", 0.1)]]))


def test_library_errors_become_one_line(monkeypatch, capsys):
    """Any PwlReduceError / ValueError / OSError raised by a command is reported as one line."""

    errors = {
        "lib": ParameterError("bad\nthing"),
        "value": ValueError("v"),
        "os": FileNotFoundError(2, "No such file or directory", "f.toml"),
    }

    def boom(args):
        raise errors[args.kind]

    def add(subparsers):
        p = subparsers.add_parser("boom")
        p.add_argument("kind")
        p.set_defaults(func=boom)

    def ok(subparsers):
        p = subparsers.add_parser("ok")
        p.set_defaults(func=lambda args: 0)

    monkeypatch.setattr(cli, "_SUBCOMMANDS", cli._SUBCOMMANDS + [add, ok])
    for kind, needle in (("lib", "bad thing"), ("value", "v"), ("os", "cannot read f.toml: No such file or directory")):
        code, out, err = run(capsys, "boom", kind)
        assert code == 2 and err == f"pwlreduce: error: {needle}\n"
    assert run(capsys, "ok")[0] == 0
    with pytest.raises(ParameterError):
        main(["--debug", "boom", "lib"])


# -- python -m pwlreduce -------------------------------------------------------------------
def test_python_dash_m(tmp_path):
    cmd = [sys.executable, "-m", "pwlreduce"]
    bad = subprocess.run(cmd + ["derive", "no-such-model"], capture_output=True, text=True, timeout=120)
    assert bad.returncode == 2
    assert bad.stdout == ""
    assert len(bad.stderr.splitlines()) == 1 and bad.stderr.startswith("pwlreduce: error: ")
    assert "Traceback" not in bad.stderr
    missing = subprocess.run(
        cmd + ["derive", "--system", str(tmp_path / "x.toml")], capture_output=True, text=True, timeout=120
    )
    assert missing.returncode == 2 and len(missing.stderr.splitlines()) == 1
    good = subprocess.run(cmd + ["derive", "bilinear-damping", "--json"], capture_output=True, text=True, timeout=120)
    assert good.returncode == 0, good.stderr
    doc = json.loads(good.stdout)
    same([sympy.sympify(e) for e in doc["h_1_plus"]], eq17(cp))


def test_derive_order_exact_prints_the_numeric_exact_manifold(capsys):
    import json

    import numpy as np
    import sympy

    from pwlreduce.models import bilinear_stiffness
    from pwlreduce.reduction.manifolds import slow_manifold

    assert main(["derive", "bilinear-stiffness", "--order", "exact", "--omega", "1.3", "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert {"states", "h_c_plus", "h_c_minus", "h_1_plus", "h_1_minus", "h_exact_plus", "h_exact_minus"} <= set(doc)
    h = slow_manifold(bilinear_stiffness(eps=0.01), "minus", "exact", 1.3)
    x1, x2, t = sympy.symbols("x1 x2 t")
    point = {x1: 0.3, x2: -0.7, t: 0.9}
    got = [float(sympy.sympify(e).subs(point)) for e in doc["h_exact_minus"]]
    np.testing.assert_allclose(got, h(np.array([0.3, -0.7]), 0.9), rtol=1e-12)


def test_model_option_is_an_alias_of_the_positional_model(tmp_path, capsys):
    out = tmp_path / "traj.csv"
    argv = [
        "simulate",
        "--model",
        "chain",
        "--set",
        "n_slow=2,n_fast=1",
        "--variant",
        "min",
        "--omega",
        "1",
        "--t-end",
        "3",
        "--samples",
        "5",
        "--out",
        str(out),
    ]
    assert main(argv) == 0
    assert out.read_text().splitlines()[0] == "t,x1,x2,x3,x4,y1,y2"
    assert main(["derive", "bilinear-damping", "--model", "bilinear-stiffness"]) == 2
    assert "give the model once" in capsys.readouterr().err
