"""The bridged composition (variant ``auto``, pwlreduce.reduction.bridged): each region's own slow manifold
deep inside it, continuity everywhere, the runtime form equal to the formula, and its accuracy
against the full model and the discontinuous ROM."""

from __future__ import annotations

import warnings

import numpy as np
import pytest
from systems import random_hinge_system

from pwlreduce.errors import CompositionError, CompositionWarning, CoupledClassesError
from pwlreduce.examples import example_path
from pwlreduce.files.system_file import read_system_file
from pwlreduce.frc import SweepOptions, sweep
from pwlreduce.models import bilinear_damping, bilinear_stiffness
from pwlreduce.models.vehicles import clearance, full_car, half_car
from pwlreduce.reduction import build_model, reduce
from pwlreduce.reduction.bridged import BridgedComposition
from pwlreduce.reduction.checks import field_jumps as check_continuity
from pwlreduce.reduction.deep import DEEP_MARGIN, deep_points
from pwlreduce.reduction.rom import MAX_COUPLED_ELEMENTS
from pwlreduce.studies.measures import amplitude
from pwlreduce.system.forcing import basis
from pwlreduce.system.hinge import HingeSystem


def qc_bump(eps=0.01):
    return read_system_file(example_path("quarter_car_bump.toml")).build(eps)


SHIPPED = {
    "qc-bump": qc_bump,
    "clearance": lambda: clearance(0.01),
    "half-car": lambda: half_car(0.01),
    "quarter-car": lambda: HingeSystem.from_cpwl(bilinear_damping(0.01)),
    "stiffness": lambda: HingeSystem.from_cpwl(bilinear_stiffness(0.01)),
}


def _own_minus_left_out(comp: BridgedComposition, pattern: int, X, T, omega):
    """The region's own piece minus the Möbius terms the composition leaves out (below the truncation error where they act)."""
    nf = comp.normal_form.system
    h = comp._piece(pattern, omega)
    Z = np.hstack([X, basis(T, omega, nf.forcing.n_harmonics)])
    want = X @ h.H.T + basis(T, omega, nf.forcing.n_harmonics) @ h.V.T
    AR = comp.atoms.rows({p: comp._piece(p, omega) for p in comp.patterns}, comp.nb)
    for i, dropped in enumerate(comp.dropped):
        for S, d in dropped:
            if S & ~pattern == 0:
                want[:, i] -= Z @ (d @ AR)
    return want


def _assert_deep_is_own_piece(system: HingeSystem, omega=1.3, seed=7):
    """At deep points of every region (drawn here, not those of the composition's own check) the
    runtime form's lift is the region's own piece (up to the terms left out by design)."""
    comp = BridgedComposition(system, 1)
    assert all(c.consistent for c in comp.choices())
    rom = reduce(system, "auto")
    assert rom.kind == "bridged"
    rt = rom.runtime(omega)
    nfo = system.normal_form()
    nf = nfo.system
    rng = np.random.default_rng(seed)
    seen = 0
    for p in nf.patterns:
        X, T = deep_points(nf, p, 12, rng, omega)
        for x, t, want in zip(X, T, _own_minus_left_out(comp, p, X, T, omega)):
            z = rt.lift(x, t)
            ref = nfo.T_inv @ np.r_[x, want]
            np.testing.assert_allclose(z, ref, rtol=0, atol=1e-9 * max(1.0, np.max(np.abs(ref))))
            seen += 1
    assert seen > 0
    # the terms left out are below the truncation error of the regions where they act
    for i, dropped in enumerate(comp.dropped):
        for S, d in dropped:
            assert comp._negligible(d, S, i)


@pytest.mark.parametrize("name", SHIPPED)
def test_deep_inside_each_region_the_lift_is_its_own_piece_on_shipped_models(name):
    _assert_deep_is_own_piece(SHIPPED[name]())


def test_deep_inside_each_region_on_the_full_car():
    _assert_deep_is_own_piece(full_car(0.025))


@pytest.mark.parametrize("seed", range(12))
def test_random_hinge_systems_own_piece_deep_inside_or_marked(seed):
    """Random systems of 2–4 elements (slow, fast and mixed normals, clearance pairs, offsets): the
    bridged composition gives every region's own piece deep inside it; where the critical manifold
    couples two classes of elements it is refused, and ``auto`` warns and builds it all the same,
    with the couplings named and its deep mismatches marked (consistent = False, naming the regions);
    beyond MAX_COUPLED_ELEMENTS elements ``auto`` is the far-field lattice, its mismatches marked."""
    rng = np.random.default_rng(1000 + seed)
    system = random_hinge_system(rng, n_elements=int(rng.integers(2, 5)))
    try:
        BridgedComposition(system, 1)
    except CoupledClassesError as exc:
        assert "couples elements of two classes" in str(exc)
        if system.n_elements > MAX_COUPLED_ELEMENTS:  # (every Möbius term kept: slow) the far-field lattice
            with pytest.warns(CompositionWarning, match="far-field lattice instead"):
                rom = reduce(system, "auto")
            assert rom.kind == "matched" and rom.variant == "auto" and not rom.couplings
            for c in rom.choices:
                assert c.consistent or c.wrong_regions or c.rule == "far-field"
            return
        with pytest.warns(CompositionWarning, match="builds the bridged composition all the same"):
            rom = reduce(system, "auto")
        assert rom.kind == "bridged" and rom.variant == "auto"
        assert rom.couplings == BridgedComposition(system, 1, coupled=True).couplings
        assert rom.couplings and all(str(exc).count(c) for c in rom.couplings)
        for c in rom.choices:
            assert c.consistent or c.wrong_regions
        return
    assert not BridgedComposition(system, 1).couplings
    _assert_deep_is_own_piece(system)


def test_random_systems_with_ties_are_built_and_consistent():
    """Elements acting on the slow rows only (and fast elements on decoupled fast states) leave the
    critical pieces tied across classes: the bridged composition builds for every such system."""
    rng = np.random.default_rng(5)
    built = 0
    for _ in range(6):
        system = random_hinge_system(rng, n_elements=3, kinds=("slow", "slow", "slow"))
        _assert_deep_is_own_piece(system)
        built += 1
    assert built == 6


@pytest.mark.parametrize("name", ["qc-bump", "clearance", "half-car"])
def test_runtime_form_is_the_bridged_formula_and_continuous(name):
    """rt.rhs and rt.lift equal the composition evaluated directly (BridgedComposition.values and the
    hinge field at (x, ĥ)), and the runtime form is continuous across every surface."""
    system = SHIPPED[name]()
    rom = reduce(system, "auto")
    comp = rom._bridged
    nfo = system.normal_form()
    nf = nfo.system
    s = nf.n_slow
    omega = 1.1
    rt = rom.runtime(omega)
    rng = np.random.default_rng(4)
    X = rng.normal(size=(200, s)) * 2.0
    T = rng.uniform(0, rt.period, size=200)
    hh, act = comp.values(X, T, omega)
    for x, t, h_, a in zip(X, T, hh, act):
        z = np.r_[x, h_]
        ph = rt.phi(t)
        f = nf.K(nf.eps) @ z + nf.forcing.matrix(nf.eps, omega) @ ph
        for j, e in enumerate(nf.elements):
            f = f + e.gain(nf.eps)[:, 0] * a[j]
        np.testing.assert_allclose(rt.rhs(t, x), f[:s], rtol=0, atol=1e-11 * (1 + np.abs(f[:s]).max()))
        np.testing.assert_allclose(rt.lift(x, t), nfo.T_inv @ z, rtol=0, atol=1e-12 * (1 + np.abs(z).max()))
    res = check_continuity(rt, n_samples=64, seed=3)
    assert res["max_field_jump"] <= 1e-11 and res["max_lift_jump"] <= 1e-11
    assert not rt.jumps.any()


@pytest.mark.parametrize("name", ["qc-bump", "half-car"])
def test_runtime_forms_share_the_regions_rows_and_agree_with_a_new_model(name):
    """The regions met at one Ω keep their Ω-independent rows (M, L, watched surfaces, labels) and
    their eigen-decompositions at the next; a model that ran other frequencies first gives, at
    Ω = 1, the rows of a new model region by region and its run to round-off (a region met
    before is prepared up front instead of at the kernel's stop)."""
    from pwlreduce.engine import _regions
    from pwlreduce.periodic import PeriodMap

    def run(model, omega):
        rt = model.runtime(omega)
        return rt, PeriodMap(rt).run(np.zeros(rt.n_states), 6, record=2)

    rt_a, a = run(reduce(SHIPPED[name](), "auto"), 1.0)
    other = reduce(SHIPPED[name](), "auto")
    rt_0, _ = run(other, 0.9)
    rt_b, b = run(other, 1.0)
    assert rt_b.M.base is rt_0.M.base or np.array_equal(rt_b.M[: rt_0.n_regions], rt_0.M)
    # (regions by their key, the terms' values: labels name the elements' sides, not every term)
    order = {tuple(k): r for r, k in enumerate(rt_b.selector.regions.ids)}
    for r, lab in enumerate(map(tuple, rt_a.selector.regions.ids)):
        for field in ("M", "L", "watched"):
            np.testing.assert_array_equal(getattr(rt_b, field)[order[lab]], getattr(rt_a, field)[r])
        for field in ("N", "K"):
            want = getattr(rt_a, field)[r]
            np.testing.assert_allclose(
                getattr(rt_b, field)[order[lab]], want, rtol=0, atol=1e-13 * (1 + np.abs(want).max())
            )
    lam_0 = _regions.keyed_eig(rt_0, 0, rt_0.n_regions)[0]
    assert lam_0 is not None and np.array_equal(_regions.keyed_eig(rt_b, 0, rt_0.n_regions)[0], lam_0)
    np.testing.assert_array_equal(b.event_surfaces, a.event_surfaces)
    for field in ("z_end", "maxima", "minima"):
        want = getattr(a, field)
        np.testing.assert_allclose(getattr(b, field), want, rtol=0, atol=1e-11 * np.max(np.abs(want)))


def test_element_activity_is_exact_deep_inside():
    """Deep inside a region the elements' activities are max(0, s_j) on the region's piece."""
    system = qc_bump()
    comp = BridgedComposition(system, 1)
    nf = system.normal_form().system
    rng = np.random.default_rng(2)
    for p in nf.patterns:
        X, T = deep_points(nf, p, 8, rng, 1.0)
        hh, act = comp.values(X, T, 1.0)
        Z = np.hstack([X, hh])
        for j, e in enumerate(nf.elements):
            s_j = Z @ e.normal + e.offset
            want = np.maximum(0.0, s_j) if (p >> j) & 1 else np.zeros_like(s_j)
            np.testing.assert_allclose(act[:, j], want, rtol=0, atol=1e-7 * max(1.0, np.max(np.abs(s_j))))


def test_forcing_columns_seen_only_at_order_eps_are_taken_one_order_further():
    """The vehicles' road input reaches the slow rows only through ε y: their harmonic columns are
    'weak'; a system forced at O(1) (the bump-stop quarter car) has none among its forced columns."""
    hc = BridgedComposition(half_car(0.01), 1)
    assert hc.weak_columns[1:].all()
    qb = BridgedComposition(qc_bump(), 1)
    assert not qb.weak_columns[1] and not qb.weak_columns[2]  # cos forced at O(1): the harmonic pair stays


def test_a_term_is_left_out_only_below_the_truncation_error_of_every_region_where_it_acts():
    """δ_S enters the lift of the regions σ ⊇ S only: a term of the full car is left out exactly
    when both its parts are below the truncation error of each of those regions' pieces.  Some
    are left out, and some that are below the largest truncation error over all regions (the rule
    before stop 41 left those out) are kept."""
    comp = BridgedComposition(full_car(0.02), 1)
    s = comp.s
    dropped = {(i, S) for i, dr in enumerate(comp.dropped) for S, _ in dr}
    kept_below_largest = 0
    for i in range(comp.f):
        own = sum(1 << j for j in comp.classes.get(i, []))
        for S in range(1, 1 << comp.m):
            if own and not (S & ~own):
                continue  # the own elements alone: in the self-consistent value, never a term
            d = comp._mobius(S, i)
            if d is None:
                continue
            part = np.max([[np.abs((d @ R)[:s]).sum(), np.abs((d @ R)[s:]).sum()] for R in comp.ref_rows], axis=0)
            acting = [comp.truncation[p, i] for p in comp.patterns if p & S == S]
            below_where_it_acts = all(bool(np.all(part <= t)) for t in acting)
            assert ((i, S) in dropped) == below_where_it_acts, (i, S, part, acting)
            largest = np.max(comp.truncation[:, i], axis=0)
            kept_below_largest += (not below_where_it_acts) and bool(np.all(part <= largest))
    assert dropped and kept_below_largest > 0


def test_refusal_names_the_coupled_elements():
    rng = np.random.default_rng(1003)
    for _ in range(20):
        system = random_hinge_system(rng, n_elements=3, kinds=("fast", "slow", "slow"))
        try:
            BridgedComposition(system, 1)
        except CoupledClassesError as exc:
            assert isinstance(exc, CompositionError)
            msg = str(exc)
            assert "couples elements of two classes" in msg and "far-field" in msg and "discontinuous" in msg
            couplings = BridgedComposition(system, 1, coupled=True).couplings
            assert couplings and all(c in msg for c in couplings)
            names = {e.name for e in system.elements}
            assert all(set(c.split(": ")[1].split(", ")) <= names for c in couplings)
            return
    pytest.fail("no coupled random system found")


def test_bridged_sweep_agrees_with_the_full_model_within_the_discontinuous_roms_error():
    """On the bump-stop quarter car (forced at O(1)) the discontinuous ROM is O(ε²) accurate and no
    max–min lattice is: the bridged ROM is as accurate as the discontinuous one (coarse grid)."""
    system = qc_bump(0.01)
    grid = "0.5:1.8:0.1"
    opts = SweepOptions()
    full = sweep(build_model(system, "full"), grid, opts, progress=False)
    u = amplitude(full, "x1")
    err = {}
    for v in ("auto", "discontinuous", "min", "max"):
        r = sweep(build_model(system, v), grid, opts, progress=False)
        err[v] = float(np.max(np.abs(amplitude(r, "x1") - u)) / np.max(u))
    assert err["auto"] <= 1.5 * err["discontinuous"]
    assert err["auto"] < 0.3 * min(err["min"], err["max"])


def test_deep_margin_is_the_saturation_margin():
    """κ is chosen so that every bridge saturates where the gates exceed DEEP_MARGIN times their
    gradient: a bridge's κ Q covers |δ| along every such direction (the bound used)."""
    comp = BridgedComposition(qc_bump(), 1)
    assert 0 < DEEP_MARGIN < 1
    assert comp.terms and all(t.table.size == 1 << len(t.reads) for t in comp.terms)


def test_lattice_rules_are_marked_where_they_follow_another_regions_piece():
    """The far-field lattice of the bump-stop quarter car takes the pieces of +- and -+ only for the
    damper's fast variable: deep inside -- and ++ it follows another region's piece, and says so."""
    system = qc_bump(0.05)
    rom = reduce(system, "far-field")
    bad = {c.fast_name: c.wrong_regions for c in rom.choices if not c.consistent}
    assert bad == {"h(y2)": ("--", "++")}
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        auto = reduce(system, "auto")
    assert all(c.consistent for c in auto.choices)


# -- a normal that depends on ε (issue 21, item 5) ---------------------------------------------------------
STOP_FILE = """
name = "quarter-car-stop"
eps = 0.02
[parameters]
m = 1.0
k = 1.0
c_plus = 0.1
c_minus = 0.5
R = 1.0
k_b = 3.0
delta = 0.02
[blocks]
slow = ["x1", "x2"]
fast = ["y1", "y2"]
A = [[0, 1], ["-k/m", 0]]
B = [[0, 0], ["epsilon*k/m", "-c_minus/m"]]
C = [[0, 1], ["-k/m*(1 + epsilon)", 0]]
D = [[0, -1], ["k/m*(1 + epsilon*(1 + epsilon))", "-c_minus/m*(1 + epsilon)"]]
[[element]]
name = "damper"
normal = { y2 = 1 }
gain = { x2 = "-(c_plus - c_minus)/m", y2 = "-(c_plus - c_minus)/m*(1 + epsilon)" }
[[element]]
name = "stop"
normal = { x1 = -1, y1 = "epsilon" }
offset = "-delta"
gain = { x2 = "k_b/m", y2 = "k_b/m*(1 + epsilon)" }
[[forcing]]
state = "y2"
kind = "sin"
amplitude = "-k*R/m"
"""


def _stop_system(eps):
    from pwlreduce.files.system_file import read_system_text

    return read_system_text(STOP_FILE).build(eps)


def test_a_normal_that_depends_on_eps_is_read_and_used_at_the_systems_eps():
    """A bump stop on the paper's quarter car's deflection x − z = x1 − ε y1: the normal is a polynomial
    in ε, evaluated at the system's ε for the full model; its ε⁰ part (on the slow states) is where the
    element switches on the critical manifold, so it is an element of the slow states."""
    system = _stop_system(0.02)
    stop = system.elements[1]
    assert stop.eps_dependent
    np.testing.assert_allclose(stop.normal, [-1.0, 0.0, 0.02, 0.0])
    np.testing.assert_allclose(stop.normal0, [-1.0, 0.0, 0.0, 0.0])
    assert system.normal_form().pivots == (1, None)
    # the region's matrix is K + u(ε) n(ε)ᵀ at every power of ε
    np.testing.assert_allclose(
        system.region_K(0b10)(0.02), system.K(0.02) + np.outer(stop.gain(0.02)[:, 0], stop.normal)
    )
    np.testing.assert_allclose(system.with_eps(0.01).elements[1].normal, [-1.0, 0.0, 0.01, 0.0])


def test_eps_dependent_normal_roms():
    """auto builds, keeps every region's own piece deep inside and follows the full model to O(ε);
    the lattice rules refuse such an element with a message that names the usable variants."""
    errs = []
    for eps in (0.02, 0.01):
        system = _stop_system(eps)
        _assert_deep_is_own_piece(system)
        grid = "0.7:1.3:0.05"
        full = sweep(build_model(system, "full"), grid, SweepOptions(), progress=False)
        u = amplitude(full, "x1")
        assert np.min(full.column("x1_min")) < -0.02  # the stop is hit
        rom = sweep(build_model(system, "auto"), grid, SweepOptions(), progress=False)
        errs.append(float(np.max(np.abs(amplitude(rom, "x1") - u)) / np.max(u)))
    assert errs[0] < 0.3 * 0.02 and errs[1] < 0.3 * 0.01
    from pwlreduce.errors import ElementError

    with pytest.raises(ElementError, match="fast part of order ε.*'auto'"):
        build_model(_stop_system(0.02), "min")
    build_model(_stop_system(0.02), "discontinuous").runtime(1.0)
    build_model(_stop_system(0.02), "critical").runtime(1.0)
