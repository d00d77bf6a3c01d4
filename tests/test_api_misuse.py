"""Misuse of the Python API (issue 25, item 16): every call below raises a PwlReduceError subclass whose
message names the argument, instead of a raw AttributeError, TypeError or ValueError from inside numpy,
or instead of being accepted silently."""

from __future__ import annotations

import math
import warnings

import numpy as np
import pytest

import pwlreduce as pr
from pwlreduce.errors import DimensionError, ElementError, NonFiniteError, ParameterError, PwlReduceError
from pwlreduce.reduction.manifolds import AffineManifold


@pytest.fixture(scope="module")
def objects():
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        system = pr.bilinear_damping(eps=0.01)
        rom = pr.reduce(system, "auto")
    return {"system": system, "rom": rom, "manifold": pr.slow_manifold(system, "plus", omega=1.0)}


#: {case: (call on the objects, error class, text the message must contain)}
CASES = {
    # raw errors from inside numpy or Python before
    "reduce-None": (lambda o: pr.reduce(None), ParameterError, "argument 'system'"),
    "reduce-variant-3": (lambda o: pr.reduce(o["system"], 3), ParameterError, "argument 'variant'"),
    "reduce-variant-None": (lambda o: pr.reduce(o["system"], None), ParameterError, "argument 'variant'"),
    "build_model-variant-3": (lambda o: pr.build_model(o["system"], 3), ParameterError, "argument 'variant'"),
    "slow_manifold-omega-nan": (
        lambda o: pr.slow_manifold(o["system"], "plus", omega=math.nan),
        ParameterError,
        "argument 'omega' must be a finite number > 0",
    ),
    "slow_manifold-omega-inf": (
        lambda o: pr.slow_manifold(o["system"], "plus", omega=math.inf),
        ParameterError,
        "argument 'omega'",
    ),
    "slow_manifold-omega-text": (
        lambda o: pr.slow_manifold(o["system"], "plus", omega="fast"),
        ParameterError,
        "argument 'omega' must be a positive number",
    ),
    "slow_manifold-omega-None": (
        lambda o: pr.slow_manifold(o["system"], "plus", omega=None),
        ParameterError,
        "argument 'omega'",
    ),
    "manifold-x-wrong-length": (
        lambda o: o["manifold"](np.zeros(5), 0.0),
        DimensionError,
        "argument 'x' must be a slow state of 2 numbers",
    ),
    "manifold-x-rows-wrong-length": (
        lambda o: o["manifold"](np.zeros((3, 5)), 0.0),
        DimensionError,
        "argument 'x'",
    ),
    "manifold-x-None": (lambda o: o["manifold"](None, 0.0), DimensionError, "argument 'x'"),
    "manifold-x-text": (lambda o: o["manifold"]("ab", 0.0), DimensionError, "argument 'x'"),
    "manifold-t-text": (lambda o: o["manifold"](np.zeros(2), "noon"), DimensionError, "argument 't'"),
    "manifold-t-wrong-length": (
        lambda o: o["manifold"](np.zeros((3, 2)), np.zeros(4)),
        DimensionError,
        "argument 't' must be a time or a vector of the times of the 3 rows of x",
    ),
    "manifold-x-nan": (lambda o: o["manifold"]([math.nan, 0.0], 0.0), NonFiniteError, "argument 'x'"),
    "AffineManifold-V-rows": (
        lambda o: AffineManifold(np.zeros((2, 2)), np.zeros((3, 3)), 1.0, "+", 1),
        DimensionError,
        "argument 'V'",
    ),
    "compute_frc-of-a-system": (
        lambda o: pr.compute_frc(o["system"], [1.0]),
        ParameterError,
        "argument 'model' must be a FullModel or a ReducedModel, got CPWLSystem (a system: pass "
        "pwlreduce.full_model(system)",
    ),
    "compute_frc-None": (lambda o: pr.compute_frc(None, [1.0]), ParameterError, "argument 'model'"),
    "sweep-of-a-system": (lambda o: pr.sweep(o["system"], [1.0]), ParameterError, "sweep: argument 'model'"),
    "sweep-2d-grid": (lambda o: pr.sweep(o["rom"], [[1.0, 2.0]]), ParameterError, "frequency grid"),
    "HingeSystem-K-text": (
        lambda o: pr.HingeSystem(1, "ab", (), pr.Forcing.zero(2), 0.01),
        DimensionError,
        "argument 'K'",
    ),
    "clearance_elements-gap-text": (
        lambda o: pr.clearance_elements("c", [1, 0], [0, 1], "wide"),
        ParameterError,
        "'gap' must be a positive number",
    ),
    "frc_error-None": (lambda o: pr.frc_error(None, None), ParameterError, "argument 'ref' must be an FRC"),
    "lattice_choices-None": (lambda o: pr.lattice_choices(None), ParameterError, "argument 'system'"),
    "read_system_file-None": (lambda o: pr.read_system_file(None), ParameterError, "argument 'path'"),
    "read_system_file-3": (lambda o: pr.read_system_file(3), ParameterError, "argument 'path'"),
    # accepted silently before
    "slow_manifold-omega-0": (
        lambda o: pr.slow_manifold(o["system"], "plus", omega=0),
        ParameterError,
        "argument 'omega' must be a finite number > 0, got 0",
    ),
    "slow_manifold-omega-negative": (
        lambda o: pr.slow_manifold(o["system"], "plus", omega=-1),
        ParameterError,
        "argument 'omega'",
    ),
    "slow_manifold-omega-True": (
        lambda o: pr.slow_manifold(o["system"], "plus", omega=True),
        ParameterError,
        "argument 'omega' must be a positive number, got True",
    ),
    "critical_manifold-omega-0": (
        lambda o: pr.critical_manifold(o["system"], "plus", omega=0),
        ParameterError,
        "argument 'omega'",
    ),
    "simulate-omega-True": (
        lambda o: pr.simulate(o["rom"], (0.0, 1.0), omega=True),
        ParameterError,
        "argument 'omega' must be a positive number, got True",
    ),
    "shoot-omega-True": (lambda o: pr.shoot(o["rom"], True), ParameterError, "argument 'omega'"),
    "bilinear_damping-c_plus-negative": (
        lambda o: pr.bilinear_damping(c_plus=-1),
        ParameterError,
        "parameter 'c_plus' of model 'bilinear-damping' is a damping: it must be ≥ 0, got -1",
    ),
    "bilinear_stiffness-k_minus-negative": (
        lambda o: pr.bilinear_stiffness(k_minus=-2),
        ParameterError,
        "parameter 'k_minus'",
    ),
    "bilinear_damping-eps-1e-320": (
        lambda o: pr.bilinear_damping(eps=1e-320),
        ParameterError,
        "'eps' = 9.99989e-321 is below 1e-12",
    ),
    "bilinear_damping-eps-True": (lambda o: pr.bilinear_damping(eps=True), ParameterError, "'eps'"),
    "with_eps-1e-300": (lambda o: o["system"].with_eps(1e-300), ParameterError, "'eps' = 1e-300 is below 1e-12"),
    "clearance-eps-1e-320": (lambda o: pr.clearance(eps=1e-320), ParameterError, "'eps'"),
    "Element-named-like-a-region": (
        lambda o: pr.Element("+-", [1, 0], [0, 1]),
        ElementError,
        "element name '+-' looks like a region label",
    ),
    "run_study-workers-and-dask": (
        lambda o: pr.run_study(
            pr.studies.StudySpec(model="bilinear-damping", grid=("c_plus=0.1",), omega=("1",), variants=("auto",)),
            workers=2,
            dask="tcp://127.0.0.1:1",
        ),  # fmt: skip
        ParameterError,
        "give either 'workers' (a local pool) or 'dask'",
    ),
}


@pytest.mark.parametrize("case", sorted(CASES))
def test_misuse_raises_a_named_pwlreduce_error(case, objects):
    call, error, text = CASES[case]
    assert issubclass(error, PwlReduceError)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        with pytest.raises(error) as info:
            call(objects)
    assert text in str(info.value), str(info.value)
    assert "\n" not in str(info.value)


def test_the_right_calls_still_work(objects):
    h = objects["manifold"]
    y = h(np.zeros(2), 0.0)
    assert y.shape == (2,)
    assert h(np.zeros((3, 2)), np.zeros(3)).shape == (3, 2)
    assert h(np.zeros(2), np.linspace(0, 1, 4)).shape == (4, 2)
    assert pr.bilinear_damping(c_plus=0.0).params["c_plus"] == 0.0  # undamped: allowed
    assert pr.bilinear_damping(eps=1e-12).eps == 1e-12
