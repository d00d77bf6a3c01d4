"""--variant auto / per-fast-variable rules on the command line, check's auto rules, derive --json tables."""

import json

import pytest

from pwlreduce.cli import main
from pwlreduce.models import bilinear_stiffness
from pwlreduce.reduction import RULES, a_priori_rules, reduce


def run(capsys, *argv):
    code = main(list(argv))
    out, err = capsys.readouterr()
    return code, out, err


def test_cli_rules_are_the_library_rules():
    from pwlreduce.cli._common import _RULES

    assert _RULES == RULES


def test_simulate_far_field_prints_its_choice_per_fast_variable(capsys, tmp_path):
    code, out, err = run(
        capsys,
        "simulate",
        "bilinear-stiffness",
        "--variant",
        "far-field",
        "--omega",
        "1",
        "--t-end",
        "2",
        "--samples",
        "10",
        "--out",
        str(tmp_path / "t.csv"),
    )
    assert code == 0, err
    rules = [c.rule for c in a_priori_rules(bilinear_stiffness())]
    assert f"y1 → {rules[0]}, y2 → {rules[1]}" in out and "a_priori_rules" in out


def test_frc_accepts_one_rule_per_fast_variable(capsys, tmp_path):
    code, out, err = run(
        capsys,
        "frc",
        "bilinear-stiffness",
        "--variant",
        "max,min",
        "--omega",
        "1:1.1:0.1",
        "--periods",
        "2",
        "--record",
        "1",
        "--out",
        str(tmp_path / "f.csv"),
    )
    assert code == 0, err
    assert "max/min model" in out and "rules per fast variable: y1 → max, y2 → min" in out
    assert (tmp_path / "f.csv").read_text().startswith("omega,period,x1_max")


@pytest.mark.parametrize(
    "variant, needle",
    [
        ("max,max,min", "must hold 2 rules, one per fast variable (y1, y2)"),
        ("max,sideways", "comma-separated rules from min, max, plus, minus"),
    ],
)
def test_bad_rule_lists_are_one_line_errors(capsys, tmp_path, variant, needle):
    code, out, err = run(
        capsys,
        "simulate",
        "bilinear-stiffness",
        "--variant",
        variant,
        "--omega",
        "1",
        "--t-end",
        "1",
        "--out",
        str(tmp_path / "t.csv"),
    )
    assert code == 2 and len(err.strip().splitlines()) == 1 and err.startswith("pwlreduce: error:")
    assert needle in err and not (tmp_path / "t.csv").exists()


def test_check_lists_the_auto_rules(capsys):
    rules = [c.rule for c in a_priori_rules(bilinear_stiffness())]
    code, out, _ = run(capsys, "check", "bilinear-stiffness")
    assert code == 0 and f"chooses per fast variable: y1 → {rules[0]}, y2 → {rules[1]}" in out
    code, out, _ = run(capsys, "check", "bilinear-stiffness", "--json")
    doc = json.loads(out)
    assert [r["rule"] for r in doc["far_field_rules"]] == rules and [r["fast"] for r in doc["far_field_rules"]] == [
        "y1",
        "y2",
    ]


def test_derive_json_has_the_subsystem_tables_and_tidy_expressions(capsys):
    code, out, err = run(capsys, "derive", "bilinear-stiffness", "--json")
    assert code == 0, err
    doc = json.loads(out)
    for v in ("min", "max"):
        table = reduce(bilinear_stiffness(), v, 1).subsystem_table()
        assert doc["subsystems"][v]["fast"] == list(table.fast_names)
        assert doc["subsystems"][v]["rows"] == [dict(r) for r in table.rows]
    # collected and factored: each harmonic and each slow state appears once per entry
    for e in doc["h_1_plus"]:
        assert e.count("cos(Omega*t)") <= 1 and e.count("sin(Omega*t)") <= 1 and e.count("x2") <= 1
    # (their values against the paper's Eqs. 47, 50, 51: tests/test_cli.py)
