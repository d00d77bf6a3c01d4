"""Systems with several piecewise-linear elements (issue 13): the hinge form and its reduced models."""

from __future__ import annotations

import re
import warnings

import numpy as np
import pytest

from pwlreduce.engine import simulate
from pwlreduce.errors import DimensionError, ElementError, ModelSizeError, ParameterError, SingularFastBlockError
from pwlreduce.models import bilinear_damping, bilinear_stiffness
from pwlreduce.periodic import PeriodMap
from pwlreduce.reduction import build_model, full_model, reduce
from pwlreduce.reduction.checks import field_jumps as check_continuity
from pwlreduce.reduction.lattice import lattice_choices
from pwlreduce.reduction.rom import reduce_hinge
from pwlreduce.runtime import PWAModel, RegionSelector
from pwlreduce.system.forcing import Forcing
from pwlreduce.system.hinge import Element, HingeSystem, clearance_elements


def clearance(eps=0.01, gap=0.2):
    """The bilinear-stiffness oscillator (Eq. 45) with a clearance spring on x1 instead of the unilateral one."""
    base = bilinear_stiffness(eps)
    K = base.K_plus.coef.copy()
    K[0, 1, 0] = K[0, 3, 0] = 0.0  # no suspension spring in the linear part
    u = np.array([0.0, -1.0, 0.0, 1.0])  # a spring of stiffness 1 on x1 outside the gap
    return HingeSystem(2, K, clearance_elements("gap", [1, 0, 0, 0], u, gap), base.forcing, eps, base.state_names)


def two_dampers(eps=0.02, kc=0.3, **dampers):
    """Two quarter cars (the paper's Eq. 6, one bilinear damper each) whose bodies are coupled by a
    spring kc, the second one with c⁻ = 0.8: the slow dynamics of every region couples both dampers.

    z = (x1a, x2a, x1b, x2b | y1a, y2a, y1b, y2b); the second car's road input lags by a quarter period.
    """
    qa = HingeSystem.from_cpwl(bilinear_damping(eps, **dampers))
    qb = HingeSystem.from_cpwl(bilinear_damping(eps, **{"c_minus": 0.8, **dampers}))
    ia, ib = [0, 1, 4, 5], [2, 3, 6, 7]  # each car's (x1, x2, y1, y2) in the combined state
    deg = max(qa.K.degree, qb.K.degree)
    K = np.zeros((deg + 1, 8, 8))
    for q, idx in ((qa, ia), (qb, ib)):
        K[: q.K.degree + 1][np.ix_(range(q.K.degree + 1), idx, idx)] = q.K.coef
    K[0, 1, 0] -= kc  # body springs: ẋ2a = … − kc (x1a − x1b), likewise for b
    K[0, 1, 2] += kc
    K[0, 3, 2] -= kc
    K[0, 3, 0] += kc
    elements = []
    for q, idx, name in ((qa, ia, "damper_a"), (qb, ib, "damper_b")):
        e = q.elements[0]
        normal, gain = np.zeros(8), np.zeros((e.gain.degree + 1, 8))
        normal[idx] = e.normal
        gain[:, idx] = e.gain.coef[:, :, 0]
        elements.append(Element(name, normal, gain))
    coef = np.zeros((1, 1, 8, 3))
    coef[:, :, ia] = qa.forcing.coef[:1, :1]
    fb = qb.forcing.coef[:1, :1].copy()
    coef[:, :, ib, 1] = -fb[..., 2]  # sin Ωt → −cos Ωt: a quarter period later
    names = ("x1a", "x2a", "x1b", "x2b", "y1a", "y2a", "y1b", "y2b")
    return HingeSystem(4, K, tuple(elements), Forcing(coef), eps, names)


def _lattice(groups, values):
    return max(min(values[p] for p in g) for g in groups)


# -- the system ----------------------------------------------------------------------------------------
def test_from_cpwl_regions_equal_the_cpwl_regions():
    for sysm in (bilinear_stiffness(0.01), bilinear_damping(0.05)):
        hs = HingeSystem.from_cpwl(sysm)
        assert hs.patterns == (0, 1)
        for side, lab in (("plus", "+"), ("minus", "-")):
            np.testing.assert_allclose(hs.region(lab).K.coef, sysm.K(side).coef, rtol=0, atol=1e-15)


def test_parallel_elements_exclude_a_pattern_and_offsets_are_constants():
    cl = clearance(gap=0.2)
    assert [cl.label(p) for p in cl.patterns] == ["--", "+-", "-+"]
    with pytest.raises(ParameterError, match="does not occur"):
        cl.region("++")
    # the + region: spring force −(x1 − δ) in row v̇: constant +δ on φ_0
    R = cl.region("+-").forcing.matrix(cl.eps, 1.0)
    assert R[1, 0] == pytest.approx(0.2)
    # continuity: the two regions' fields agree on the surface x1 = δ
    z = np.array([0.2, 0.3, -0.1, 0.4])
    fa = cl.region("+-").K(cl.eps) @ z + cl.region("+-").forcing.matrix(cl.eps, 1.0)[:, 0]
    fb = cl.region("--").K(cl.eps) @ z + cl.region("--").forcing.matrix(cl.eps, 1.0)[:, 0]
    np.testing.assert_allclose(fa, fb, atol=1e-15)


def _rescaled(system: HingeSystem, c: float, which: int = 0) -> HingeSystem:
    """``system`` with element ``which`` written as c·n, c·b and u/c: the same function u max(0, nᵀz + b)."""
    elements = list(system.elements)
    e = elements[which]
    elements[which] = Element(e.name, c * e.normal_coef, e.gain.coef[:, :, 0] / c, c * e.offset)
    return HingeSystem(system.n_slow, system.K, tuple(elements), system.forcing, system.eps, system.state_names)


@pytest.mark.parametrize("c", [1e10, 1e-10, 2.0**40])
def test_a_rescaled_element_gives_the_same_regions_and_the_same_run(c):
    # the region search and the event location see normalised normals: the scale of a file is not a model
    base = clearance(gap=0.2)
    for which in (0, 1):
        scaled = _rescaled(base, c, which)
        assert scaled.patterns == base.patterns
        e = scaled.elements[which]
        assert 1.0 <= np.max(np.abs(e.normal)) < 2.0  # normalised by a power of two: exactly
        a = simulate(full_model(base), (0.0, 30.0), omega=1.3, n_samples=300)
        b = simulate(full_model(scaled), (0.0, 30.0), omega=1.3, n_samples=300)
        assert a.n_events == b.n_events > 0
        np.testing.assert_allclose(b.z, a.z, rtol=0, atol=1e-9 * np.abs(a.z).max())
    # a power of two is exact: the element is the given one, bit for bit
    e, f = base.elements[0], _rescaled(base, 2.0**40).elements[0]
    assert np.array_equal(e.normal, f.normal) and e.offset == f.offset and np.array_equal(e.gain.coef, f.gain.coef)


def test_unit_and_moderate_normals_are_kept_as_given():
    e = Element("e", [0.5, -3.0, 0, 0], [0, 1.0, 0, 0], -0.25)
    assert np.array_equal(e.normal, [0.5, -3.0, 0, 0]) and e.offset == -0.25
    big = Element("e", [1e300, 0, 0, 0], [0, 1e-250, 0, 0], -1e300)
    assert big.normal[0] == pytest.approx(1e300 / 2.0**996) and big.offset == -big.normal[0]
    with pytest.raises(ElementError, match="'offset' must be finite and at most 1e\\+100 times the normal's"):
        Element("e", [1e-200, 0, 0, 0], [0, 1.0, 0, 0], 1.0)
    with pytest.raises(ElementError, match="'gain' entries times the normal's largest entry"):
        Element("e", [1e60, 0, 0, 0], [0, 1e60, 0, 0])


def test_large_offsets_keep_their_regions():
    # the clearance of gap 1e9: the cells are 1e9 wide, and the LP works in units of the offsets
    for gap in (1e9, 1e50, 1e99):
        assert [clearance(gap=gap).label(p) for p in clearance(gap=gap).patterns] == ["--", "+-", "-+"]


def test_no_region_is_an_error_that_says_why(monkeypatch):
    import scipy.optimize

    class Infeasible:
        status, fun = 2, 0.0

    monkeypatch.setattr(scipy.optimize, "linprog", lambda *a, **k: Infeasible())
    with pytest.raises(ElementError, match="no region found.*gap\\+, gap-.*give offsets of a moderate size"):
        clearance(gap=0.2)


@pytest.mark.parametrize("name", ["+-", "-+", "+", "--"])
def test_element_names_like_region_labels_are_refused(name):
    with pytest.raises(ElementError, match=f"element name '{re.escape(name)}' looks like a region label"):
        Element(name, [1, 0, 0, 0], [0, 1, 0, 0])


def test_element_and_system_errors_name_the_element():
    with pytest.raises(ElementError, match="'d1'.*zero"):
        Element("d1", np.zeros(4), np.ones(4))
    with pytest.raises(ElementError, match="'d1'.*'gain' is zero"):
        Element("d1", np.ones(4), np.zeros(4))
    base = bilinear_stiffness(0.01)
    with pytest.raises(ElementError, match="'e2': 'normal' must have 4 entries"):
        HingeSystem(
            2,
            base.K_plus,
            (Element("e1", np.ones(4), np.ones(4)), Element("e2", np.ones(3), np.ones(3))),
            base.forcing,
            0.01,
        )
    with pytest.raises(ElementError, match="unique; repeated: e"):
        HingeSystem(
            2,
            base.K_plus,
            (Element("e", [1, 0, 0, 0], np.ones(4)), Element("e", [0, 1, 0, 0], np.ones(4))),
            base.forcing,
            0.01,
        )
    with pytest.raises(ElementError, match="empty"):
        HingeSystem(2, base.K_plus, (), base.forcing, 0.01)
    many = tuple(Element(f"e{j}", np.eye(4)[j % 4] * (1 + j), np.ones(4) * 1e-3) for j in range(13))
    with pytest.raises(ModelSizeError, match="at most 12"):
        HingeSystem(2, base.K_plus, many, base.forcing, 0.01)
    # a gain that makes the fast block singular in the region where the element is active
    K = base.K_plus(0.0)
    gain = np.zeros(4)
    gain[3] = K[3, 2]  # cancels −k/m in row y2 when y1 ≥ 0 ... with normal e_y1
    with pytest.raises(SingularFastBlockError, match=r"region \+ \(active elements: kill\)"):
        HingeSystem(2, K, (Element("kill", [0, 0, 1, 0], -gain),), base.forcing, 0.01)


# -- one element: the hinge ROMs are today's ROMs ---------------------------------------------------------
@pytest.mark.parametrize(
    "make", [lambda: bilinear_stiffness(0.01), lambda: bilinear_damping(0.05)], ids=["stiffness", "damping"]
)
@pytest.mark.parametrize("variant", ["full", "min", "max", "auto", "critical", "discontinuous"])
def test_one_element_hinge_models_equal_the_cpwl_models(make, variant):
    sysm = make()
    hs = HingeSystem.from_cpwl(sysm)
    for omega in (0.9, 1.7):
        ra, rb = build_model(sysm, variant).runtime(omega), build_model(hs, variant).runtime(omega)
        z0 = np.zeros(ra.n_states)
        pa, pb = PeriodMap(ra).run(z0, 20, record=2), PeriodMap(rb).run(z0, 20, record=2)
        scale = max(1.0, float(np.max(np.abs(pa.maxima))))
        np.testing.assert_allclose(pb.z_end, pa.z_end, rtol=0, atol=1e-11 * scale)
        np.testing.assert_allclose(pb.maxima, pa.maxima, rtol=0, atol=1e-11 * scale)
        np.testing.assert_allclose(pb.minima, pa.minima, rtol=0, atol=1e-11 * scale)


def test_one_element_auto_is_the_papers_far_field_choice():
    from pwlreduce.reduction import a_priori_rules

    for sysm in (bilinear_stiffness(0.01), bilinear_damping(0.05)):
        hs = HingeSystem.from_cpwl(sysm)
        rules = [c.rule for c in a_priori_rules(sysm)]
        for rule, choice in zip(rules, lattice_choices(hs, 1)):
            expect = {"min": (("-", "+"),), "max": (("-",), ("+",))}[rule]
            assert choice.groups == expect


# -- several elements: the lattice ROMs ---------------------------------------------------------------------
SYSTEMS = {"clearance": clearance, "two-dampers": two_dampers}


@pytest.mark.parametrize("name", SYSTEMS)
@pytest.mark.parametrize("variant", ["far-field", "min", "max", "critical"])
def test_runtime_form_is_the_lattice_formula(name, variant):
    """rt.rhs and rt.lift equal the max–min composition and the hinge field evaluated directly."""
    sys = SYSTEMS[name]()
    rom = reduce(sys, variant)
    nfo = sys.normal_form()
    nf = nfo.system
    s = nf.n_slow
    omega = 1.3
    rt = rom.runtime(omega)
    h = rom.manifolds(omega)
    eps_f = 0.0 if variant == "critical" else nf.eps
    rng = np.random.default_rng(1)
    for _ in range(300):
        x = rng.normal(size=s) * 0.5
        t = rng.uniform(0, rt.period)
        ph = rt.phi(t)
        yhat = np.array(
            [_lattice(c.groups, {lb: h[lb].H[i] @ x + h[lb].V[i] @ ph for lb in h}) for i, c in enumerate(rom.choices)]
        )
        z = np.r_[x, yhat]
        K0 = nf.K(eps_f) @ z + nf.forcing.matrix(eps_f, omega) @ ph
        for e in nf.elements:
            K0 = K0 + e.gain(eps_f)[:, 0] * max(0.0, e.normal @ z + e.offset)
        np.testing.assert_allclose(rt.rhs(t, x), K0[:s], rtol=0, atol=1e-12 * (1 + np.abs(K0[:s]).max()))
        np.testing.assert_allclose(rt.lift(x, t), nfo.T_inv @ z, rtol=0, atol=1e-12 * (1 + np.abs(z).max()))


@pytest.mark.parametrize("name", SYSTEMS)
@pytest.mark.parametrize("variant", ["auto", "min", "max", "critical", "full"])
def test_continuous_models_are_continuous_across_every_surface(name, variant):
    rt = build_model(SYSTEMS[name](), variant).runtime(1.1)
    res = check_continuity(rt, n_samples=64, seed=3)
    assert res["max_field_jump"] <= 1e-12
    assert res["max_lift_jump"] <= 1e-12
    assert not rt.jumps.any()


@pytest.mark.parametrize("name", SYSTEMS)
def test_discontinuous_model_jumps_only_on_element_surfaces(name):
    rt = reduce(SYSTEMS[name](), "discontinuous").runtime(1.1)
    res = check_continuity(rt, n_samples=64, seed=3)
    assert res["max_field_jump"] > 1e-6  # the O(ε) jump of Eq. (20)
    for nm, r in res["surfaces"].items():
        if r["field_jump"] > 1e-12:
            assert r["declared_jump"], nm


def test_far_field_follows_each_region_along_its_deep_direction():
    """Along each critical cell's deepest direction the far-field lattice picks that region's slow piece."""
    sys = two_dampers()
    rom = reduce(sys, "far-field")
    nf = sys.normal_form().system
    h = rom.manifolds(1.0)
    from pwlreduce.reduction.lattice import _critical_cells, _deep_direction
    from pwlreduce.reduction.manifolds import region_manifold

    hc = {p: region_manifold(nf.region(p), 0, 1.0) for p in nf.patterns}
    cells = _critical_cells(nf, hc)
    for pat, (A_ub, b_ub, inside) in cells.items():
        v, _ = _deep_direction(A_ub, b_ub)
        x = inside + 50.0 * v
        lab = nf.label(pat)
        for i, c in enumerate(rom.choices):
            vals = {lb: h[lb].H[i] @ x + h[lb].V[i, 0] for lb in h}
            assert _lattice(c.groups, vals) == pytest.approx(vals[lab], abs=1e-12 * max(1, abs(vals[lab])))


def test_rom_agrees_with_full_model_to_order_eps():
    for make in SYSTEMS.values():
        errs = []
        for eps in (0.02, 0.01):
            sys = make(eps=eps)
            pf = PeriodMap(full_model(sys).runtime(0.8)).run(np.zeros(sys.n_states), 64, record=4)
            pr = PeriodMap(reduce(sys, "auto").runtime(0.8)).run(np.zeros(sys.n_slow), 64, record=4)
            errs.append(float(np.max(np.abs(pf.maxima - pr.maxima)) / np.max(np.abs(pf.maxima))))
        assert errs[1] < 3 * 0.01  # a few ε
        assert errs[1] < 0.75 * errs[0]  # falls with ε


# -- the engine with several surfaces -------------------------------------------------------------------------
def test_two_crossings_inside_one_step_are_both_located():
    """x1 = x1(0) + v t exactly (the elements act on the fast rows only): the clearance's two
    surfaces x1 = ±δ and an oblique one, 1e-7 apart in time, are crossed in order at the
    closed-form times."""
    delta, v, x0 = 1e-7, 1.0, -0.5
    K = np.zeros((4, 4))
    K[0, 1] = 1.0  # ẋ1 = x2, ẋ2 = 0
    K[2, 2] = K[3, 3] = -1.0
    K[2, 0] = 0.3
    gain = np.array([0.0, 0.0, 1.0, 0.5])
    sys = HingeSystem(2, K, clearance_elements("gap", [1, 0, 0, 0], gain, delta), Forcing.zero(4), 0.05)
    # and a third, oblique element crossed between them: x1 + 1e-3 (x2 − v) = 0 at x1 = 0
    sys = HingeSystem(
        2,
        K,
        sys.elements + (Element("oblique", [1, 1e-3, 0, 0], np.array([0, 0, 0.2, 0.1]), -1e-3 * v),),
        Forcing.zero(4),
        0.05,
    )
    rt = full_model(sys).runtime(1.0)
    z0 = np.array([x0, v, 0.0, 0.0])
    tr = simulate(rt, (0.0, 1.0), z0, n_samples=3)
    crossings = [(e.t, rt.surface_names[e.surface]) for e in tr.events if e.kind == "crossing"]
    want = [(-delta - x0) / v, -x0 / v, (delta - x0) / v]
    assert [nm for _, nm in crossings] == ["gap-", "oblique", "gap+"]
    np.testing.assert_allclose([t for t, _ in crossings], want, rtol=0, atol=1e-13)
    assert tr.z[-1, 0] == pytest.approx(x0 + v, abs=1e-13)


# -- the region selector ----------------------------------------------------------------------------------
def test_factored_selector_matches_its_program():
    from pwlreduce.engine._kernels import region_of

    rng = np.random.default_rng(0)
    bits = (np.array([0, 3]), np.array([1, 2, 4]))
    tables = (rng.integers(0, 3, 4), rng.integers(0, 5, 8))
    index = rng.integers(0, 7, 15)
    sel = RegionSelector(bits, tables, (3, 5), index)
    prog = sel.program()
    for pat in range(32):
        want = index[
            tables[0][((pat >> 0) & 1) | ((pat >> 3) & 1) << 1]
            + 3 * tables[1][((pat >> 1) & 1) | ((pat >> 2) & 1) << 1 | ((pat >> 4) & 1) << 2]
        ]
        assert sel(pat) == want
        assert region_of(prog, _sides(pat, 5), np.empty(64, dtype=np.int64)) == want
    dense = RegionSelector.dense(np.array([1, 0, 1, 1]))
    assert [region_of(dense.program(), _sides(p, 2), np.empty(0, dtype=np.int64)) for p in range(4)] == [1, 0, 1, 1]


def _sides(pat: int, m: int) -> np.ndarray:
    """The kernel's sides (±1) of a sign pattern (bit j set: s_j ≥ 0)."""
    return np.array([1 if (pat >> j) & 1 else -1 for j in range(m)], dtype=np.int64)


def test_selector_relevance_is_the_brute_force_flip_test():
    """RegionSelector.relevance[r, j]: some pattern of region r changes region when bit j flips."""
    rng = np.random.default_rng(1)
    bits = (np.array([0, 3]), np.array([1, 2, 4]))
    for _ in range(5):
        sel = RegionSelector(bits, (rng.integers(0, 3, 4), rng.integers(0, 5, 8)), (3, 5), rng.integers(0, 6, 15))
        want = np.zeros((6, 5), bool)
        for pat in range(32):
            for j in range(5):
                if sel(pat) != sel(pat ^ (1 << j)):
                    want[sel(pat), j] = True
        np.testing.assert_array_equal(sel.relevance(6, 5), want)
    # a surface read by two factors: relevant everywhere, and the flip test still holds
    sel = RegionSelector((np.array([0, 1]), np.array([1, 2])), (rng.integers(0, 3, 4), rng.integers(0, 2, 4)), (3, 2),
                         np.arange(6))  # fmt: skip
    rel = sel.relevance(6, 3)
    assert rel[:, 1].all()
    for pat in range(8):
        for j in range(3):
            assert sel(pat) == sel(pat ^ (1 << j)) or rel[sel(pat), j]
    dense = RegionSelector.dense(np.array([0, 1, 2, 2]))  # region 2: bit 0 does not matter
    np.testing.assert_array_equal(dense.relevance(3, 2), [[True, True], [True, True], [False, True]])


def test_a_dense_table_beyond_16_surfaces_is_refused():
    m = 17
    with pytest.raises(ModelSizeError, match="factored RegionSelector"):
        PWAModel(
            1.0,
            1,
            np.zeros((1, 1, 1)),
            np.zeros((1, 1, 3)),
            np.ones((m, 1)),
            np.zeros((m, 3)),
            np.zeros(2**m, int),
            np.zeros((1, 1, 1)),
            np.zeros((1, 1, 3)),
            np.zeros(m, bool),
            ("x",),
            ("x",),
        )


def test_variant_errors():
    sys = clearance()
    with pytest.raises(ParameterError, match="'variant'"):
        reduce_hinge(sys, "bogus")
    with pytest.raises(ParameterError, match="rule 'x'"):
        reduce_hinge(sys, ["far-field", "x"])
    with pytest.raises(ParameterError, match="2 rules"):
        reduce_hinge(sys, ["far-field"])
    rom = reduce_hinge(sys, ["+-", "far-field"])
    assert rom.choices[0].groups == (("+-",),)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        rom.runtime(1.0)


@pytest.mark.parametrize("name", SYSTEMS)
def test_lazily_prepared_regions_give_the_same_runs(monkeypatch, name):
    """A model with more than LAZY_REGIONS regions prepares each region when first entered: the
    runs (end state, extrema, Jacobian, dense output) equal the eagerly prepared ones (the
    clearance's ROM has ladder regions: resonant with its constant forcing)."""
    from pwlreduce.engine import _regions

    rom = reduce(SYSTEMS[name](), "far-field")
    runs = []
    for lazy in (False, True):
        monkeypatch.setattr(_regions, "LAZY_REGIONS", 0 if lazy else 10**9)
        src = rom.runtime(0.9)  # a fresh copy of it (and so a fresh engine cache entry) for each setting
        rt = PWAModel(
            **{f: getattr(src, f) for f in src.__dataclass_fields__ if f not in ("region_of_signs", "selector")},
            region_of_signs=src.selector,
        )
        data = _regions.region_data(rt)
        assert data.lazy == lazy
        pm = PeriodMap(rt).run(np.zeros(rt.n_states), 16, record=2, jacobian=True)
        tr = simulate(rt, (0.0, 3 * rt.period), np.zeros(rt.n_states), n_samples=200)
        runs.append((pm, tr, data))
    (pa, ta, da), (pb, tb, db) = runs
    assert db.lazy and 0 < np.sum(db.mode >= 0) < rt.n_regions  # only the visited regions were prepared
    np.testing.assert_array_equal(pb.z_end, pa.z_end)
    np.testing.assert_array_equal(pb.maxima, pa.maxima)
    np.testing.assert_array_equal(pb.Phi, pa.Phi)
    np.testing.assert_array_equal(tb.z, ta.z)


def test_delayed_forcing_is_exact():
    """r(t) = a sin Ωt + b cos(2Ω(t − τ)): the delayed part is rotated exactly at every Ω,
    and coordinate changes, extra harmonics and constants keep it."""
    from pwlreduce.system.forcing import basis

    n, tau = 3, 0.37
    base = np.zeros((1, 1, n, 5))
    base[0, 0, 0, 2] = 1.5  # 1.5 sin Ωt in row 0
    delayed = np.zeros((1, 2, n, 5))
    delayed[0, 1, 2, 3] = 0.8  # 0.8 Ω cos 2Ω(t − τ) in row 2
    F = Forcing(base, ((tau, delayed),))
    rng = np.random.default_rng(4)
    S = rng.normal(size=(n, n))
    for omega in (0.3, 1.7, 25.0):
        for t in rng.uniform(0, 10, 5):
            want = np.array([1.5 * np.sin(omega * t), 0.0, 0.8 * omega * np.cos(2 * omega * (t - tau))])
            np.testing.assert_allclose(F.matrix(0.1, omega) @ basis(t, omega, 2), want, atol=1e-14)
            np.testing.assert_allclose(F.eps_coefficient(0, omega) @ basis(t, omega, 2), want, atol=1e-14)
            np.testing.assert_allclose(F.transformed([S]).matrix(0.1, omega) @ basis(t, omega, 2), S @ want, atol=1e-13)
            np.testing.assert_allclose(F.with_harmonics(3).matrix(0.1, omega) @ basis(t, omega, 3), want, atol=1e-14)
            got = F.with_constant(np.array([[0.0, 2.0, 0.0]])).matrix(0.1, omega) @ basis(t, omega, 2)
            np.testing.assert_allclose(got, want + [0.0, 2.0, 0.0], atol=1e-14)
    with pytest.raises(ValueError, match="delayed\\[0\\]"):
        Forcing(base, ((tau, np.zeros((1, 1, n + 1, 5))),))


def test_one_element_auto_in_oblique_slow_coordinates():
    """Under a change of the slow coordinates the switching direction g is oblique: the far-field
    choice still follows g itself (the paper's argument), as the one-element a priori rules do."""
    from pwlreduce.reduction import a_priori_rules
    from pwlreduce.system import CPWLSystem

    rng = np.random.default_rng(7)
    for k in range(12):
        base = bilinear_damping(0.05, c_plus=rng.uniform(0.05, 1.0), c_minus=rng.uniform(0.05, 1.0))
        T = np.eye(4)
        T[:2, :2] = rng.normal(size=(2, 2)) + 2 * np.eye(2)
        Ti = np.linalg.inv(T)
        sysm = CPWLSystem(
            2,
            base.K_plus.premultiply([T]).postmultiply(Ti),
            base.K_minus.premultiply([T]).postmultiply(Ti),
            base.forcing.transformed([T]),
            Ti.T @ base.normal,
            base.eps,
        )
        rules = [c.rule for c in a_priori_rules(sysm)]
        groups = [c.groups for c in lattice_choices(HingeSystem.from_cpwl(sysm), 1)]
        assert groups == [{"min": (("-", "+"),), "max": (("-",), ("+",))}[r] for r in rules], k


def test_discontinuous_model_slides_on_either_surface_as_the_scipy_reference():
    """Fig. 2's dampers (c⁺ = 0.01, c⁻ = 1.8) on two coupled quarter cars: the discontinuous ROM
    slides on both damper surfaces; the exact Filippov run matches the scipy reference."""
    rom = reduce(two_dampers(0.01, c_plus=0.01, c_minus=1.8), "discontinuous")
    T = 2 * np.pi
    tr = simulate(rom, (0.0, 20 * T), None, omega=1.0, n_samples=400)
    assert {j for *_, j in tr.sliding_intervals} == {0, 1}
    ref = simulate(rom, (0.0, 20 * T), None, omega=1.0, n_samples=400, method="scipy", rtol=1e-11, atol=1e-13)
    np.testing.assert_allclose(tr.z, ref.z, rtol=0, atol=1e-9 * np.max(np.abs(ref.z)))


def test_usable_frequencies_leave_out_jumps_and_subharmonics():
    from pwlreduce.studies.measures import log_slope, usable_frequencies

    u = np.array([1.0, 1.1, 1.2, 5.0, 5.1, 1.0, 0.9, 0.8, 0.7])  # a jump up at 2→3 and down at 4→5
    p = np.array([1, 1, 1, 1, 1, 1, 2, 1, 1])  # a 2-periodic response at index 6
    ok = usable_frequencies([u, u * 1.01], [p, np.ones(9, int)])
    assert ok.tolist() == [True, False, False, False, False, False, False, True, True]
    assert log_slope([0.005, 0.01, 0.02], [2e-3, 4e-3, 8e-3]) == pytest.approx(1.0)


def test_accuracy_study_measures_every_eps_on_the_same_frequencies():
    """The frequencies left out near bifurcations are those of every FRC of the study together
    (so the error's slope in ε compares like with like); the error is O(ε) there."""
    from pwlreduce.studies.measures import amplitude, hinge_accuracy_study, usable_frequencies

    pair = ("chosen", lambda system: "min")  # an a priori choice made at each ε
    rows, frcs = hinge_accuracy_study(clearance, "clearance", (0.01, 0.02), "0.5:2.0:0.1", ("min", pair))
    ok = usable_frequencies([amplitude(r, "x1") for r in frcs.values()], [r.period for r in frcs.values()])
    assert 0 < ok.sum() < len(ok)
    assert [r["n_used"] for r in rows] == [int(ok.sum())] * 4
    chosen = [r for r in rows if r["variant"] == "chosen"]
    assert [r["rules"] for r in chosen] == ["min", "min"] and all(r["choice_seconds"] >= 0 for r in chosen)
    assert [r["max_E"] for r in chosen] == [r["max_E"] for r in rows if r["variant"] == "min"]
    rows = [r for r in rows if r["variant"] == "min"]
    for r in rows:
        u, v = (amplitude(frcs[(r["eps"], k)], "x1") for k in ("full", "min"))
        assert r["max_E"] == pytest.approx(np.max(np.abs(u - v)[ok]) / np.max(u))
        assert r["max_E_over_eps"] < 2.0


def test_sliding_onto_the_intersection_of_two_jump_surfaces_is_refused():
    """ż = (−sign x, −sign y) (four constant fields, both axes jump surfaces): the motion reaches
    x = 0, slides down it and meets y = 0 where both sliding fields point into it: a clear error."""
    from pwlreduce.engine import SlidingIntersectionError

    N = np.zeros((4, 2, 3))
    for pat in range(4):
        sx, sy = (1.0 if pat & 1 else -1.0), (1.0 if pat & 2 else -1.0)
        N[pat, :, 0] = [-sx, -sy]
    rt = PWAModel(
        1.0, 1, np.zeros((4, 2, 2)), N, np.eye(2), np.zeros((2, 3)), np.arange(4),
        np.stack([np.eye(2)] * 4), np.zeros((4, 2, 3)), np.array([True, True]), ("x", "y"), ("x", "y"),
        surface_names=("x = 0", "y = 0"),
    )  # fmt: skip
    with pytest.raises(SlidingIntersectionError, match="intersection of two jump surfaces"):
        simulate(rt, (0.0, 3.0), np.array([0.5, 1.0]))


def _watching_all(src: PWAModel) -> PWAModel:
    """The same runtime model with every surface watched in every region (a fresh engine cache entry)."""
    keep = [f for f in src.__dataclass_fields__ if f not in ("region_of_signs", "selector", "watched")]
    every = np.ones((src.n_regions, src.n_surfaces), bool)
    return PWAModel(**{f: getattr(src, f) for f in keep}, region_of_signs=src.selector, watched=every)


WATCH_SYSTEMS = {**SYSTEMS, "quarter-car": bilinear_damping, "oscillator": bilinear_stiffness}


@pytest.mark.parametrize("name", WATCH_SYSTEMS)
@pytest.mark.parametrize("variant", ["auto", "min", "max", "critical"])
def test_regions_watch_only_the_surfaces_that_can_change_them(name, variant):
    """A lattice ROM's region watches the surfaces of its own pieces only: the runs equal those that
    watch every surface (state, extrema, Jacobian, samples), with no more events, every logged
    crossing of a min or max composition changes the region, and the sides the engine hands back
    are the surfaces' signs at the end state."""
    from pwlreduce.engine import Exact
    from pwlreduce.engine._common import initial_sides
    from pwlreduce.engine._kernels import STATUS_DONE
    from pwlreduce.engine.exact import Propagation

    rom = reduce(WATCH_SYSTEMS[name](), variant)
    rt = rom.runtime(0.9)
    assert rt.watched is not None and rt.watched.shape == (rt.n_regions, rt.n_surfaces)
    ref = _watching_all(rt)
    z0 = np.zeros(rt.n_states)
    pa = PeriodMap(ref).run(z0, 16, record=2, jacobian=True)
    pb = PeriodMap(rt).run(z0, 16, record=2, jacobian=True)
    scale = np.max(np.abs(pa.maxima))
    np.testing.assert_allclose(pb.z_end, pa.z_end, rtol=0, atol=1e-12 * scale)
    np.testing.assert_allclose(pb.maxima, pa.maxima, rtol=0, atol=1e-12 * scale)
    np.testing.assert_allclose(pb.minima, pa.minima, rtol=0, atol=1e-12 * scale)
    np.testing.assert_allclose(pb.Phi, pa.Phi, rtol=0, atol=1e-9 * np.max(np.abs(pa.Phi)))
    ta = simulate(ref, (0.0, 6 * rt.period), z0, n_samples=300)
    tb = simulate(rt, (0.0, 6 * rt.period), z0, n_samples=300)
    np.testing.assert_allclose(tb.z, ta.z, rtol=0, atol=1e-12 * scale)
    np.testing.assert_array_equal(tb.region, ta.region)
    assert len(tb.events) <= len(ta.events)
    changes = [
        [(e.t, e.surface, e.region_after) for e in tr.events if e.region_before != e.region_after] for tr in (ta, tb)
    ]
    assert [c[1:] for c in changes[0]] == [c[1:] for c in changes[1]]
    np.testing.assert_allclose([c[0] for c in changes[1]], [c[0] for c in changes[0]], rtol=1e-12)
    if variant in ("min", "max"):  # a crossing of the top piece's surfaces always changes the top
        if not rt.watched.all():  # pairs of the other pieces swap unwatched
            assert len(tb.events) < len(ta.events)
        assert all(e.region_before != e.region_after for e in tb.events if e.kind == "crossing")
    # the sides the engine hands back (to resume from) are the signs of the switching functions there
    st = Exact()
    t1 = 5.3 * rt.period
    prop = Propagation(rt, st, z0, 0.0, initial_sides(rt, 0.0, z0, st.noise_rtol)[0])
    status, _, _ = prop.run(t1)
    assert status == STATUS_DONE and prop.t == t1
    np.testing.assert_array_equal(prop.sigma, np.where(rt.switching_values(prop.z, t1) >= 0, 1, -1))


def test_watched_surfaces_are_validated():
    """PWAModel.watched: shape (n_regions, n_surfaces), and a jump surface is watched everywhere;
    by default a dense table's regions watch the surfaces whose flip can change them."""
    rt = reduce(two_dampers(), "discontinuous").runtime(1.0)
    keep = [f for f in rt.__dataclass_fields__ if f not in ("region_of_signs", "selector", "watched")]
    base = {f: getattr(rt, f) for f in keep}
    with pytest.raises(DimensionError, match="'watched' must have shape"):
        PWAModel(**base, region_of_signs=rt.selector, watched=np.ones((rt.n_regions, rt.n_surfaces + 1), bool))
    w = np.zeros((rt.n_regions, rt.n_surfaces), bool)
    assert rt.jumps.any()
    np.testing.assert_array_equal(PWAModel(**base, region_of_signs=rt.selector, watched=w).watched[:, rt.jumps], True)
    # the paper's damper ROM (one element): a region choosing h_s2+ never watches the element on h_s2-
    rom = reduce(bilinear_damping(), "max").runtime(1.0)
    names = rom.surface_names
    for r, label in enumerate(rom.region_labels):
        chosen = label.split("y2:")[1][0]
        other = {"+": "h_s_y2-", "-": "h_s_y2+"}[chosen]
        assert not rom.watched[r, names.index(other)] and rom.watched[r, names.index(f"h_s_y2{chosen}")]


def test_occurring_patterns_remembered_per_normals_and_offsets():
    """The LP search for the occurring sign patterns is remembered by the real normals and
    offsets: a complex step's rebuild with the same ones (a complex stiffness) reuses it, a new
    offset does not."""
    import pwlreduce.system.hinge as hinge
    from pwlreduce.models.catalog import system_builder

    eps, build = system_builder("clearance")
    a = build(eps, {})
    n0 = len(hinge._PATTERN_CACHE)
    b = build(eps, {"k": complex(float(a.params["k"]), 1e-30)})
    assert len(hinge._PATTERN_CACHE) == n0 and b.patterns == a.patterns
    c = build(eps, {"gap": 1.5 * float(a.params["gap"])})
    assert c.patterns == a.patterns
    hinge._PATTERN_CACHE.clear()
    assert build(eps, {"gap": 1.5 * float(a.params["gap"])}).patterns == c.patterns
