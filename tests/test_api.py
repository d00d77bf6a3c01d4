"""The public API: one entry per job, every name of ``pwlreduce.__all__`` importable, one vocabulary."""

import dataclasses
import inspect

import pytest

import pwlreduce as pr


def test_every_public_name_resolves():
    for name in pr.__all__:
        assert getattr(pr, name) is not None
    assert set(pr.__all__) <= set(dir(pr))


def _parameters(obj) -> set[str]:
    if dataclasses.is_dataclass(obj):
        return {f.name for f in dataclasses.fields(obj)}
    return set(inspect.signature(obj).parameters)


@pytest.mark.parametrize("name", ["simulate", "sweep", "PeriodMap", "ShootingOptions", "ContinuationOptions"])
def test_the_integrator_is_called_method_everywhere(name):
    params = _parameters(getattr(pr, name))
    assert "method" in params
    assert not params & {"engine", "stepping", "integrator", "solver"}


def test_the_frc_algorithm_is_not_called_method():
    assert "algorithm" in _parameters(pr.compute_frc)
    assert "method" not in _parameters(pr.compute_frc)
