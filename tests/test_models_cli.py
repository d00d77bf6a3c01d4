"""``pwlreduce models``: every built-in model's parameters are listed with their defaults, and
each has its meaning and unit (issue 25: what a new user trips over, item 2)."""

from __future__ import annotations

import json

import pytest

from pwlreduce.cli import main
from pwlreduce.models.paper import MODELS
from pwlreduce.models.parameters import PARAMETER_DOCS, TIME_UNITS


@pytest.mark.parametrize("name", list(MODELS))
def test_every_parameter_of_every_model_is_documented(name):
    params = set(MODELS[name].build().params)
    assert params <= set(PARAMETER_DOCS[name]), sorted(params - set(PARAMETER_DOCS[name]))
    assert all(PARAMETER_DOCS[name][k].strip() for k in params)
    assert TIME_UNITS[name]


def test_models_lists_them_all(capsys):
    assert main(["models", "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert list(doc) == list(MODELS) and all(doc[n]["eps"] == MODELS[n].eps for n in doc)


def test_models_half_car_gives_defaults_meanings_and_units(capsys):
    assert main(["models", "half-car", "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    p = doc["parameters"]
    assert p["v"]["default"] == 20.0 and "m/s" in p["v"]["meaning"]
    assert "κ" in p["kappa_f"]["meaning"] and "ε μ ρ M" in p["mu_f"]["meaning"]
    assert "seconds" in doc["time_unit"]
    assert main(["models", "bilinear-damping"]) == 0
    out = capsys.readouterr().out
    assert "c_plus" in out and "rebound" in out and "dimensionless" in out


def test_models_of_an_unknown_model_is_one_error_line(capsys):
    assert main(["models", "quarter-bus"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "unknown model 'quarter-bus'" in err[0]
