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


def test_no_public_name_is_shadowed_by_a_submodule():
    import pwlreduce.branches  # noqa: F401
    import pwlreduce.engine  # noqa: F401  (binds the submodules on the package)

    for name in pr.__all__:
        assert not inspect.ismodule(getattr(pr, name)), name


@pytest.mark.parametrize("name", ["simulate.simulate", "sweep", "PeriodMap", "ShootingOptions", "ContinuationOptions"])
def test_the_integrator_is_called_method_everywhere(name):
    import importlib

    if "." in name:
        mod, attr = name.split(".")
        obj = getattr(importlib.import_module(f"pwlreduce.{mod}"), attr)
    else:
        obj = getattr(pr, name)
    params = _parameters(obj)
    assert "method" in params
    assert not params & {"engine", "stepping", "integrator", "solver"}


def test_the_frc_algorithm_is_not_called_method():
    assert "algorithm" in _parameters(pr.compute_frc)
    assert "method" not in _parameters(pr.compute_frc)


@pytest.mark.parametrize(
    "package, parts",
    [
        ("pwlreduce.models.chain", ("numeric", "symbolic")),
        ("pwlreduce.reduction.convergence", ("result", "lmi", "certificates", "sdp")),
        ("pwlreduce.symbolic", ("symbols", "system", "manifolds")),
    ],
)
def test_a_split_package_exports_exactly_its_submodules_names(package, parts):
    # the package lists its names literally (so that linters and type checkers can read them);
    # the list must stay the union of the submodules' own lists, each name bound on the package
    import importlib

    pkg = importlib.import_module(package)
    modules = [importlib.import_module(f"{package}.{part}") for part in parts]
    names = [(name, mod) for mod in modules for name in mod.__all__]
    assert sorted(pkg.__all__) == sorted(name for name, _ in names)
    for name, mod in names:
        assert getattr(pkg, name) is getattr(mod, name), name
