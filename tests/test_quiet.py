"""Quiet surfaces (engine/_quiet.py): crossings that change only the lift are not stopped at while
a run logs and watches nothing, and what the run computes is the same to round-off."""

from __future__ import annotations

import warnings

import numpy as np
import pytest

from pwlreduce import models
from pwlreduce.engine._quiet import quiet_watched
from pwlreduce.engine.exact import _kernel_data
from pwlreduce.engine.strategies import Exact
from pwlreduce.errors import ParameterError
from pwlreduce.frc import SweepOptions, parse_grid, sweep
from pwlreduce.periodic import PeriodMap
from pwlreduce.reduction import build_model
from pwlreduce.runtime import PWAModel

ON, OFF = Exact(), Exact(skip_quiet=False)


def _rom(factory: str, variant: str):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return build_model(getattr(models, factory)(eps=0.01), variant)


def _quiet(rt):
    return quiet_watched(rt, _kernel_data(rt, ON, False)[0])


def test_stiffness_min_rom_has_the_y1_piece_difference_quiet():
    # the slow field of the stiffness model does not read y1: the regions on the two sides of
    # h_y1+ - h_y1- have the same M and N, and that surface is watched nowhere in the quiet phase
    rt = _rom("bilinear_stiffness", "min").runtime(1.0)
    act_q = _quiet(rt)
    assert act_q is not None
    j = rt.surface_names.index("h_s_y1+ - h_s_y1-")
    assert not act_q[:, j].any()
    others = [k for k in range(rt.n_surfaces) if k != j]
    assert act_q[:, others].all()
    for r in range(rt.n_regions):  # its two sides: the same propagation
        flipped = rt.region_of_pattern(
            [p ^ (1 << j) for p in range(1 << rt.n_surfaces) if rt.region_of_pattern(p) == r]
        )
        for q in np.atleast_1d(flipped):
            assert np.array_equal(rt.M[r], rt.M[q]) and np.array_equal(rt.N[r], rt.N[q])


@pytest.mark.parametrize(
    "factory, variant",
    [("bilinear_damping", "min"), ("bilinear_damping", "max"), ("bilinear_stiffness", "full")],
)
def test_no_quiet_surface_where_every_crossing_changes_the_flow(factory, variant):
    rt = _rom(factory, variant).runtime(1.0)
    assert _quiet(rt) is None


def test_a_lift_only_surface_of_a_hand_made_model():
    # two surfaces: s0 = z0 switches the stiffness, s1 = z1 - 0.3 only the output's gain
    k = {0: 1.0, 1: 2.0}
    M = np.array([[[0.0, 1.0], [-k[p & 1], -0.1]] for p in range(4)])
    N = np.zeros((4, 2, 3))
    N[:, 1, 1] = 1.0  # cos Ωt on the velocity
    L = np.array([[[1.0, 0.0]] if p < 2 else [[3.0, 0.0]] for p in range(4)])
    rt = PWAModel(
        M=M, N=N, S_z=np.array([[1.0, 0.0], [0.0, 1.0]]), S_phi=np.array([[0.0, 0.0, 0.0], [-0.3, 0.0, 0.0]]),
        omega=1.1, n_harmonics=1, region_of_signs=np.arange(4), L=L, K=np.zeros((4, 1, 3)),
        jumps=np.zeros(2, bool), state_names=("q", "v"), output_names=("o",),
    )  # fmt: skip
    act_q = _quiet(rt)
    assert act_q is not None and act_q[:, 0].all() and not act_q[:, 1].any()
    z0 = np.array([0.2, 0.0])
    a = PeriodMap(rt, OFF).run(z0, 40, record=4, log_events=0)
    b = PeriodMap(rt, ON).run(z0, 40, record=4, log_events=0)
    assert b.run.n_events < a.run.n_events  # s1's crossings of the first 36 periods are gone
    assert np.allclose(b.z_end, a.z_end, rtol=1e-12, atol=1e-13)
    assert np.allclose(b.z_periods, a.z_periods, rtol=1e-12, atol=1e-13)
    # the output's extrema over the last 4 periods need s1's crossings again (its gain jumps there)
    assert np.allclose(b.maxima, a.maxima, rtol=1e-12, atol=1e-13)
    assert np.allclose(b.minima, a.minima, rtol=1e-12, atol=1e-13)


@pytest.mark.parametrize("variant", ["min", "max", "auto"])
def test_sweep_with_quiet_crossings_skipped_matches_every_crossing(variant):
    # min, max: the engine finds the quiet surface; auto (bridged, keyed): its builder's lift_only
    m = _rom("bilinear_stiffness", variant)
    grid = parse_grid("0.6:1.6:0.05")
    opt = SweepOptions(periods=40, record=4)
    a = sweep(m, grid, opt, method=OFF, progress=False)
    b = sweep(_rom("bilinear_stiffness", variant), grid, opt, method=ON, progress=False)
    scale = np.max(np.abs(a.maxima), axis=1, keepdims=True)
    assert np.max(np.abs(b.maxima - a.maxima) / scale) < 1e-12
    assert np.max(np.abs(b.minima - a.minima) / scale) < 1e-12
    assert np.max(np.abs(b.z_end - a.z_end) / np.max(np.abs(a.z_end), axis=1, keepdims=True)) < 1e-12
    assert np.array_equal(a.period, b.period)


def test_quiet_period_map_jacobian_and_events():
    rt = _rom("bilinear_stiffness", "min").runtime(1.2)
    z0 = np.array([0.1, -0.2])
    a = PeriodMap(rt, OFF).run(z0, 3, jacobian=True, log_events=0)
    b = PeriodMap(rt, ON).run(z0, 3, jacobian=True, log_events=0)
    assert b.run.n_events < a.run.n_events
    assert np.allclose(b.z_end, a.z_end, rtol=1e-12, atol=1e-14)
    assert np.allclose(b.Phi, a.Phi, rtol=1e-12, atol=1e-14)
    # logging events turns the quiet phase off: every crossing, bit for bit the same run
    c = PeriodMap(rt, ON).run(z0, 3, jacobian=True)
    d = PeriodMap(rt, OFF).run(z0, 3, jacobian=True)
    assert np.array_equal(c.z_end, d.z_end) and np.array_equal(c.event_times, d.event_times)
    assert c.event_times.size == d.run.n_events


def test_skip_quiet_must_be_a_bool():
    with pytest.raises(ParameterError, match="skip_quiet"):
        Exact(skip_quiet="yes")


def test_bridged_rom_declares_the_bands_of_a_fast_variable_the_slow_field_does_not_read():
    # the stiffness model's slow rows do not read y1: its bands are lift-only, y2's and the gate are not
    rt = _rom("bilinear_stiffness", "auto").runtime(1.0)
    assert rt.selector.keyed
    names = [rt.surface_names[j] for j in np.flatnonzero(rt.lift_only)]
    assert names == ["band h on y1 h+", "band h on y1 h−"]
    assert not _rom("bilinear_damping", "auto").runtime(1.0).lift_only.any()


def _free_fast_system(seed: int):
    """A random hinge system (tests/systems.py) whose slow rows do not read its last fast state,
    on which no element acts: that state's pieces only lift."""
    from systems import random_hinge_system

    from pwlreduce.system.hinge import HingeSystem

    rng = np.random.default_rng(seed)
    base = random_hinge_system(rng, n_elements=2, n_slow=2, n_fast=2, kinds=["slow", "fast"])
    K = np.array(base.K(base.eps), dtype=float)
    K[:2, 3] = 0.0
    return HingeSystem(2, K, base.elements, base.forcing, base.eps, name=f"free-fast-{seed}")


@pytest.mark.parametrize("variant", ["far-field", "auto"])
@pytest.mark.parametrize("seed", [3, 11, 13])
def test_random_systems_with_a_lift_only_fast_variable(seed, variant):
    """The far-field lattice and ``auto`` (on these systems, whose critical manifold couples their
    two classes of elements, the bridged composition built all the same) skip the crossings that
    change only the lift, with the same orbits; the lattice's declaration is checked on every sign
    pattern (the bridged one's regions are built on first entry)."""
    system = _free_fast_system(seed)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        m = build_model(system, variant)
    rt = m.runtime(0.9)
    assert rt.lift_only is not None and rt.lift_only.any()
    z0 = np.zeros(rt.n_states)
    a = PeriodMap(rt, OFF).run(z0, 30, record=3, log_events=0)
    b = PeriodMap(rt, ON).run(z0, 30, record=3, log_events=0)
    assert np.max(np.abs(a.z_end)) < 10.0  # (a bounded response: these seeds' ROMs are stable)
    assert b.run.n_events < a.run.n_events
    scale = max(1.0, float(np.max(np.abs(a.z_periods))))
    assert np.max(np.abs(b.z_periods - a.z_periods)) < 1e-11 * scale
    assert np.allclose(b.maxima, a.maxima, rtol=1e-11, atol=1e-12 * scale)
    if variant == "auto":
        assert m.kind == "bridged" and m.couplings and rt.selector.keyed
        return
    # the declaration, checked on every sign pattern: flipping a lift-only surface keeps M and N
    assert not rt.selector.keyed
    pats = np.arange(1 << rt.n_surfaces, dtype=np.int64)
    reg = np.asarray(rt.region_of_pattern(pats))
    for j in np.flatnonzero(rt.lift_only).tolist():
        other = np.asarray(rt.region_of_pattern(pats ^ (1 << j)))
        assert np.array_equal(rt.M[reg], rt.M[other]) and np.array_equal(rt.N[reg], rt.N[other])


def test_lift_only_is_validated():
    from pwlreduce.errors import DimensionError

    rt = _rom("bilinear_damping", "discontinuous").runtime(1.0)  # (its surface is a jump)
    fields = {f: getattr(rt, f) for f in rt.__dataclass_fields__ if f not in ("selector", "lift_only")}
    with pytest.raises(DimensionError, match="lift_only.*jumps"):
        PWAModel(**fields, lift_only=np.ones(rt.n_surfaces, bool))
    with pytest.raises(DimensionError, match="'lift_only' must have shape"):
        PWAModel(**fields, lift_only=np.zeros(rt.n_surfaces + 1, bool))
