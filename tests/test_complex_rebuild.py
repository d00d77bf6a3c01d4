"""The complex-step rebuilds of the sensitivities: several parameters' runtime arrays in one
stacked pass (:func:`pwlreduce.reduction.rom.full_arrays`), and a reduced model's rebuild taking
the structural decisions of the real build of the same real parts
(:class:`pwlreduce.system.hinge.RealPartDecisions`)."""

from __future__ import annotations

import warnings

import numpy as np
import pytest

import pwlreduce.reduction.lattice as lattice_mod
import pwlreduce.reduction.rom as rom_mod
import pwlreduce.sensitivity._orbit as orbit_mod
import pwlreduce.system.hinge as hinge_mod
from pwlreduce.models.catalog import system_builder
from pwlreduce.sensitivity import orbit_gradient, orbit_sensitivity


def _problem(model, omega, names, variant="full"):
    orbit_mod._BUILT.clear()
    return orbit_mod._problem(model, omega, names, variant, None, None, None, 1, 1, 1e-3, "test")


@pytest.mark.parametrize(("model", "omega"), [("half-car", 8.0), ("clearance", 1.0), ("bilinear-damping", 0.9)])
def test_stacked_arrays_are_those_of_each_model_alone(model, omega):
    """full_arrays of all the parameters' complex-step models at once gives each one's arrays, as
    its own pass does (M, N to round-off, S_z and S_phi exactly; real and imaginary parts)."""
    eps, build = system_builder(model)
    names = ["eps", *sorted(build(eps, {}).params)][:10]
    pb = _problem(model, omega, names)
    models = [orbit_mod._complex_model(pb.make, pb.eps, pb.values, n, pb.p0[n]) for n in names]
    with orbit_mod._complex_context():
        stacked, N = rom_mod.full_arrays(models, omega)
        alone = [rom_mod.full_arrays([m], omega)[0][0] for m in models]
    assert N(omega).shape == (len(models), *stacked[0].N.shape)
    for a, b, name in zip(stacked, alone, names):
        for attr in ("M", "N"):
            x, y = getattr(a, attr), getattr(b, attr)
            scale = np.abs(y).max()
            assert np.abs(x.real - y.real).max() <= 1e-15 * scale, (name, attr)
            assert np.abs(x.imag - y.imag).max() <= 1e-15 * max(np.abs(y.imag).max(), 1e-300), (name, attr)
        for attr in ("S_z", "S_phi", "L", "K"):
            assert np.array_equal(getattr(a, attr), getattr(b, attr)), (name, attr)
        assert a.region_labels == b.region_labels


def test_structures_differ_refused():
    """Models of other structures are not stacked."""
    from pwlreduce.errors import ParameterError
    from pwlreduce.reduction.build import build_model

    a = build_model(system_builder("half-car")[1](0.1, {}), "full", 1)
    b = build_model(system_builder("clearance")[1](0.1, {}), "full", 1)
    with pytest.raises(ParameterError, match="one structure"):
        rom_mod.full_arrays([a, b], 1.0)


@pytest.mark.parametrize(("model", "omega", "params", "variant"), [
    ("half-car", 8.0, ["zeta_f_plus", "eps"], "min"),
    ("clearance", 1.0, ["gap", "k_c"], "max"),
    ("half-car", 8.0, ["M"], "far-field"),
])  # fmt: skip
def test_rom_rebuild_takes_the_real_builds_decisions(model, omega, params, variant, monkeypatch):
    """A ROM's complex-step rebuild finds the real build's decisions: no lattice linear program or
    structure table is computed again, and every derivative is the one of a rebuild that decides
    for itself (no decisions kept)."""
    calls = {"geometry": 0, "structure": 0}
    geometry, build_structure = lattice_mod._geometry, rom_mod._build_structure

    def counted_geometry(*args):
        calls["geometry"] += 1
        return geometry(*args)

    def counted_structure(*args):
        calls["structure"] += 1
        return build_structure(*args)

    got = {}
    for how in ("twin", "alone"):
        if how == "alone":
            _forget(monkeypatch)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            pb = _problem(model, omega, params, variant)
            monkeypatch.setattr(lattice_mod, "_geometry", counted_geometry)
            monkeypatch.setattr(rom_mod, "_build_structure", counted_structure)
            calls.update(geometry=0, structure=0)
            derivs = orbit_mod.array_derivatives(pb, params, pb.rt, 1e-3)
            if how == "twin":
                assert calls == {"geometry": 0, "structure": 0}
            else:
                assert calls["structure"] == len(params)
            monkeypatch.setattr(lattice_mod, "_geometry", geometry)
            monkeypatch.setattr(rom_mod, "_build_structure", build_structure)
            assert all(isinstance(d, orbit_mod.ComplexStepDerivative) for d in derivs)
            got[how] = [d.rows(0, pb.rt.n_regions) for d in derivs]
    for a, b in zip(got["twin"], got["alone"]):
        for key in ("M", "N", "L", "K"):
            assert np.array_equal(a[key], b[key]), key


def _forget(monkeypatch):
    """No decisions kept for the rebuilds (every one decides for itself)."""
    for mod, name in ((lattice_mod, "_CHOICES"), (rom_mod, "_STRUCTURES")):
        monkeypatch.setattr(mod, name, hinge_mod.RealPartDecisions(0))


@pytest.mark.parametrize("param", ["M", "a", "zeta_f_plus", "v", "k_r", "eps"])
def test_decisions_found_by_the_real_parts_only(param):
    """A complex step's system (any parameter: the geometry, a delay, ε) finds the decision a real
    build of the same real parts stored; one whose real parts differ in one number (another
    parameter value) finds none; a real build never looks one up."""
    from pwlreduce._util import complex_step_build

    eps, build = system_builder("half-car")
    real = build(eps, {})
    store = hinge_mod.RealPartDecisions(4)
    store.put(real, "what", "decided")
    assert store.get(real, "what") is None
    p0 = eps if param == "eps" else real.params[param]

    def at(p):
        return build(p, {}) if param == "eps" else build(eps, {param: p})

    with complex_step_build():
        same, other = at(complex(p0, 1e-30)), at(complex(p0 * (1 + 1e-15), 1e-30))
        assert store.get(same, "what") == "decided"
        assert store.get(same.normal_form().system, "what") is None  # (another system: its normal form)
        assert store.get(other, "what") is None
        store.put(same, "what", "not kept")
    assert store.get(real, "what") is None


def test_decisions_kept_are_bounded():
    store = hinge_mod.RealPartDecisions(2)
    systems = [system_builder("half-car")[1](0.1, {"M": 1000.0 + k}) for k in range(3)]
    for k, sy in enumerate(systems):
        store.put(sy, "what", k)
    assert len(store._got) == 2


def test_sensitivities_of_a_rom_with_and_without_twins(monkeypatch):
    """orbit_sensitivity and orbit_gradient of a lattice ROM, with the rebuilds' decisions from
    the real build and decided alone: the same numbers."""
    args = ("half-car", 8.0)
    params = ["zeta_r_minus", "kappa_f", "eps"]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        orbit_mod._BUILT.clear()
        a = orbit_sensitivity(*args, params, "min")
        ga = orbit_gradient(*args, "x1_max", params, "min")
        _forget(monkeypatch)
        orbit_mod._BUILT.clear()
        b = orbit_sensitivity(*args, params, "min")
        gb = orbit_gradient(*args, "x1_max", params, "min")
    assert a.not_differentiable == b.not_differentiable
    for p in params:
        assert a.derivatives[p] == b.derivatives[p]
        assert ga.gradient[p] == gb.gradient[p]
