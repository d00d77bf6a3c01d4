"""Tests of pwlreduce.models.vehicles (half car, full car, clearance), the chain's n_elements and their registry entries."""

import numpy as np
import pytest

from pwlreduce.errors import ModelSizeError, ParameterError
from pwlreduce.models import MODELS, bilinear_damping, bilinear_stiffness, catalog
from pwlreduce.models.chain import chain, chain_physical
from pwlreduce.models.vehicles import (
    CLEARANCE_DEFAULTS,
    FULL_CAR_DEFAULTS,
    HALF_CAR_DEFAULTS,
    clearance,
    full_car,
    half_car,
)
from pwlreduce.periodic import PeriodMap
from pwlreduce.reduction import full_model, reduce
from pwlreduce.system import CPWLSystem
from pwlreduce.system.hinge import HingeSystem


def _time_unit(M, K0):
    return np.sqrt(M / K0)


# -- structure and defaults -------------------------------------------------------------------------
def test_half_car_structure():
    s = half_car()
    assert isinstance(s, HingeSystem) and s.name == "half-car" and s.eps == 0.1
    assert (s.n_states, s.n_slow, s.n_elements) == (8, 4, 2)
    assert s.element_names == ("damper1", "damper2")
    assert [s.label(p) for p in s.patterns] == ["--", "+-", "-+", "++"]
    # each damper switches on its wheel's relative velocity y2, y4
    assert np.array_equal(s.elements[0].normal, np.eye(8)[5]) and np.array_equal(s.elements[1].normal, np.eye(8)[7])
    assert all(e.offset == 0.0 for e in s.elements)
    assert s.attracting()
    assert dict(s.params) == dict(HALF_CAR_DEFAULTS)


def test_full_car_structure():
    s = full_car(0.05)
    assert (s.n_states, s.n_slow, s.n_elements, len(s.patterns)) == (14, 6, 4, 16)
    assert s.element_names == ("damper1", "damper2", "damper3", "damper4")
    assert [int(np.argmax(e.normal)) for e in s.elements] == [7, 9, 11, 13]
    assert s.attracting() and s.eps == 0.05
    assert dict(s.params) == dict(FULL_CAR_DEFAULTS)


def test_clearance_structure_and_regions():
    s = clearance()
    gap = CLEARANCE_DEFAULTS["gap"]
    assert (s.n_states, s.n_slow, s.eps) == (4, 2, 0.01)
    assert [s.label(p) for p in s.patterns] == ["--", "+-", "-+"]  # both sides of the gap at once cannot occur
    assert s.parallel_classes() == ((0, 1),)
    assert [e.offset for e in s.elements] == [-gap, -gap]
    # inside the gap the stiffness is k⁺ of Eq. (46), outside k⁻ = 2k (defaults 59), plus the offset's constant
    ref = bilinear_stiffness()
    assert np.array_equal(s.region_K(s.pattern("--")).coef, ref.K_plus.coef)
    for label, sign in (("+-", 1.0), ("-+", -1.0)):
        assert np.array_equal(s.region_K(s.pattern(label)).coef, ref.K_minus.coef)
        const = s.region_forcing(s.pattern(label)).matrix(s.eps, 1.3)[:, 0]
        assert np.allclose(const, sign * gap * np.array([0.0, 1.0, 0.0, -1.0]), rtol=0, atol=1e-15)
    # the field is continuous across both surfaces x1 = ±gap
    for x1 in (gap, -gap):
        z = np.array([x1, 0.3, -0.2, 0.4])
        a, b = (s.pattern("--"), s.pattern("+-" if x1 > 0 else "-+"))
        Fa = s.region_K(a)(s.eps) @ z + s.region_forcing(a).matrix(s.eps, 1.0)[:, 0]
        Fb = s.region_K(b)(s.eps) @ z + s.region_forcing(b).matrix(s.eps, 1.0)[:, 0]
        assert np.allclose(Fa, Fb, rtol=0, atol=1e-14)


def test_registry_entries_build_the_models_without_a_symbolic_form():
    for name, builder, values in (
        ("half-car", half_car, {"v": 30.0}),
        ("full-car", full_car, {"lr_phase": 0.0}),
        ("clearance", clearance, {"gap": 0.5}),
    ):
        spec = MODELS[name]
        assert spec.symbolic is None
        got = spec.build(0.02, values)
        want = builder(0.02, **values)
        assert isinstance(got, HingeSystem) and np.array_equal(got.K.coef, want.K.coef)
        assert np.array_equal(got.forcing.coef, want.forcing.coef) and dict(got.params) == dict(want.params)
        loaded = catalog.load(name, values=values)
        assert loaded.symbolic is None and loaded.system.eps == spec.eps
        with pytest.raises(ParameterError, match="no symbolic form"):
            catalog.load(name, symbolic=True)


# -- parameters ---------------------------------------------------------------------------------------
@pytest.mark.parametrize(
    "builder, kwargs, match",
    [
        (half_car, {"wheelbase": 2.0}, "unknown parameter 'wheelbase' for model 'half-car'.*valid parameters: J, M"),
        (half_car, {"M": 0.0}, "parameter 'M' of model 'half-car' is a mass"),
        (half_car, {"v": -1.0}, "parameter 'v' of model 'half-car' is a speed"),
        (half_car, {"zeta_f_plus": float("nan")}, "'zeta_f_plus' of model 'half-car' must be a finite number"),
        (full_car, {"J_roll": -5.0}, "'J_roll' of model 'full-car' is a moment of inertia"),
        (full_car, {"epsilon": 0.1}, "ε is not a model parameter"),
        (clearance, {"gap": 0.0}, "'gap' of model 'clearance' is a clearance"),
        (clearance, {"k_plus": 1.0}, "valid parameters: R, c, gap, k, k_c, k_s, m"),
    ],
)
def test_invalid_parameters_name_the_argument(builder, kwargs, match):
    with pytest.raises(ParameterError, match=match):
        builder(**kwargs)


# -- the physics --------------------------------------------------------------------------------------
def test_half_car_at_dynamic_index_one_is_two_quarter_cars():
    # with J = M a b the axles decouple: in the coordinates X_f = X + a θ, X_r = X − b θ each axle is
    # the paper's quarter car (Eq. 6) with m = ρ_i, k = s_i, c± = d_i± (μ = κ = 1), block for block
    eps = 0.05
    p = dict(HALF_CAR_DEFAULTS)
    M, a, b = p["M"], p["a"], p["b"]
    s = half_car(eps, J=M * a * b)
    L, K0 = a + b, p["k_f"] + p["k_r"]
    T = np.eye(8)
    T[0], T[1], T[2], T[3] = (
        [1, 0, a, 0, 0, 0, 0, 0],
        [0, 1, 0, a, 0, 0, 0, 0],
        [1, 0, -b, 0, 0, 0, 0, 0],
        [0, 1, 0, -b, 0, 0, 0, 0],
    )
    Ti = np.linalg.inv(T)
    perm = [0, 1, 4, 5, 2, 3, 6, 7]
    quarter = []
    for rho, k, axle in ((b / L, p["k_f"], "f"), (a / L, p["k_r"], "r")):
        si = k / K0
        d = {side: 2 * p[f"zeta_{axle}_{side}"] * np.sqrt(si * rho) for side in ("plus", "minus")}
        quarter.append(bilinear_damping(eps, m=rho, k=si, c_plus=d["plus"], c_minus=d["minus"], R=p["R"]))
    for pat in s.patterns:
        Kf = quarter[0].K_plus if pat & 1 else quarter[0].K_minus
        Kr = quarter[1].K_plus if pat & 2 else quarter[1].K_minus
        Kh = s.region_K(pat)
        for d in range(3):
            got = (T @ Kh.term(d) @ Ti)[np.ix_(perm, perm)]
            want = np.zeros((8, 8))
            want[:4, :4], want[4:, 4:] = Kf.term(d), Kr.term(d)
            assert np.allclose(got, want, rtol=0, atol=1e-14)
    # the front road input is the quarter car's
    assert np.allclose(s.forcing.matrix(eps, 1.3)[5], quarter[0].forcing.matrix(eps, 1.3)[3], rtol=0, atol=1e-15)


@pytest.mark.parametrize("omega", [0.1, 1.0, 3.7, 10.0])
def test_rear_input_is_the_front_input_delayed_by_wheelbase_over_speed(omega):
    p = dict(HALF_CAR_DEFAULTS)
    s = half_car(0.1, v=15.0)
    tau = ((p["a"] + p["b"]) / 15.0) / _time_unit(p["M"], p["k_f"] + p["k_r"])
    F = s.forcing.matrix(0.1, omega)  # rows y2 (front), y4 (rear); columns 1, cos, sin
    g_f, g_r = -F[5, 2], -s.forcing.matrix(0.1, 0.0)[7, 2]
    assert F[5, 0] == 0 and F[5, 1] == 0 and g_f > 0
    assert np.isclose(g_r / g_f, (p["k_r"] / p["a"]) / (p["k_f"] / p["b"]), rtol=1e-14)  # κ s / (μ ρ) per axle
    # rear: −g R sin(Ω(t − τ)) = −g R (cos Ωτ sin Ωt − sin Ωτ cos Ωt), exactly
    tol = 1e-15 * g_r
    assert abs(F[7, 2] + g_r * np.cos(omega * tau)) < tol
    assert abs(F[7, 1] - g_r * np.sin(omega * tau)) < tol


def test_full_car_on_a_symmetric_road_is_the_half_car():
    # no left/right difference: roll stays zero and heave and pitch are those of the half car with axle values
    eps, omega = 0.05, 0.7
    fc = full_car(eps, lr_phase=0.0, lr_ratio=1.0)
    p = dict(FULL_CAR_DEFAULTS)
    hc = half_car(
        eps, M=p["M"], J=p["J_pitch"], a=p["a"], b=p["b"], k_f=2 * p["k_f"], k_r=2 * p["k_r"], R=p["R"], v=p["v"]
    )
    rf = PeriodMap(full_model(fc).runtime(omega)).run(np.zeros(14), 20, record=2)
    rh = PeriodMap(full_model(hc).runtime(omega)).run(np.zeros(8), 20, record=2)
    assert np.allclose(rf.maxima[:4], rh.maxima[:4], rtol=1e-9, atol=1e-12)
    assert np.max(np.abs(rf.maxima[4:6])) < 1e-12 * np.max(np.abs(rf.maxima[:4]))
    assert rf.crossings.sum() > 0  # the dampers switch


# -- the chain with several elements ------------------------------------------------------------------
@pytest.mark.parametrize(
    "structure", [{}, dict(n_slow=1, n_fast=1), dict(nonlinearity="spring"), dict(n_slow=3, n_fast=2, at=2)]
)
def test_chain_with_one_element_is_unchanged(structure):
    a, b = chain(0.1, **structure), chain(0.1, n_elements=1, **structure)
    assert isinstance(b, CPWLSystem)
    for x, y in ((a.K_plus, b.K_plus), (a.K_minus, b.K_minus)):
        assert np.array_equal(x.coef, y.coef)
    assert np.array_equal(a.forcing.coef, b.forcing.coef) and np.array_equal(a.normal, b.normal)
    assert dict(a.params) == dict(b.params) and "n_elements" not in b.params
    q = chain(0.1, n_slow=1, n_fast=1, n_elements=1)
    assert np.array_equal(q.K_plus.coef, bilinear_damping(0.1).K_plus.coef)


@pytest.mark.parametrize("nonlinearity, at, n_slow, n_fast", [("damper", 1, 3, 3), ("spring", 1, 4, 2)])
def test_chain_with_several_elements_has_each_element_where_its_one_element_chain_has_it(
    nonlinearity, at, n_slow, n_fast
):
    k = 3
    base = dict(
        n_slow=n_slow, n_fast=n_fast, nonlinearity=nonlinearity, c_plus=0.2, c_minus=0.7, k_plus=0.5, k_minus=2.5
    )
    s = chain(0.1, n_elements=k, at=at, **base)
    assert isinstance(s, HingeSystem) and s.n_elements == k and len(s.patterns) == 2**k
    assert s.element_names == tuple(f"{nonlinearity}{at + j}" for j in range(k))
    assert s.params["n_elements"] == k and s.attracting()
    # the one-element chain whose linear elements equal the − branch (c = c⁻, or k = k⁻): the region
    # with element j alone on + is its + region, the region with none its − region
    other = {"c": 0.7} if nonlinearity == "damper" else {"k": 2.5}
    s = chain(0.1, n_elements=k, at=at, **base, **other)
    for j in range(k):
        one = chain(0.1, at=at + j, **base, **other)
        for pat, K in ((1 << j, one.K_plus), (0, one.K_minus)):
            got = s.region_K(pat).coef
            assert np.allclose(got[: K.coef.shape[0]], K.coef, rtol=0, atol=1e-15)
            assert not np.any(got[K.coef.shape[0] :])
        assert np.array_equal(s.elements[j].normal, one.normal)


def test_chain_springs_from_the_frame_link():
    # three bilinear springs: frame–body 1, link 1 (bodies 1–2), link 2 (bodies 2–3); wheels under bodies 1, 2
    s = chain(0.1, n_slow=3, n_fast=2, nonlinearity="spring", at=0, n_elements=3, k_plus=0.5, k_minus=2.5)
    for pat, kk in ((7, 0.5), (0, 2.5)):
        K = s.region_K(pat).term(0)
        # rows x2, x4, x6: the velocities of bodies 1, 2, 3; columns x1, x3, x5 their displacements (k = 1 wheel springs)
        assert np.allclose(
            K[np.ix_([1, 3, 5], [0, 2, 4])], [[-(2 * kk + 1), kk, 0], [kk, -(2 * kk + 1), kk], [0, kk, -kk]]
        )
    assert [int(np.flatnonzero(e.normal)[0]) for e in s.elements] == [0, 0, 2]


def test_chain_physical_matrices_have_every_element():
    ph = chain_physical(n_slow=3, n_fast=3, n_elements=2, at=2, c=0.1, c_plus=0.2, c_minus=0.7)
    # wheels 2 and 3 (dofs 4, 5) under bodies 2 and 3 (dofs 1, 2) carry the bilinear dampers, wheel 1 the linear one
    assert [ph["C_plus"][3 + j, 3 + j] for j in range(3)] == [0.1, 0.2, 0.2]
    assert [ph["C_minus"][3 + j, 3 + j] for j in range(3)] == [0.1, 0.7, 0.7]


def test_chain_n_elements_errors():
    with pytest.raises(
        ParameterError, match="'n_elements' = 3 bilinear dampers from at = 1 would need wheels 1..3 of 2"
    ):
        chain(0.1, n_elements=3)
    with pytest.raises(ParameterError, match="'n_elements' must be an integer ≥ 1"):
        chain(0.1, n_elements=0)
    with pytest.raises(ModelSizeError):
        chain(0.1, n_slow=13, n_fast=13, n_elements=13)
    from pwlreduce.models.chain import chain_symbolic

    with pytest.raises(ParameterError, match="'n_elements' must be 1"):
        chain_symbolic(n_elements=2)


# -- full model against its reduced model -------------------------------------------------------------
@pytest.mark.parametrize(
    "builder, omega",
    [(half_car, 0.5), (clearance, 0.8)],  # away from the resonances; the clearance orbit leaves the gap
)
def test_auto_rom_agrees_with_the_full_model_to_a_few_eps(builder, omega):
    eps = 0.01
    s = builder(eps)
    full = full_model(s).runtime(omega)
    rom = reduce(s, "auto").runtime(omega)
    rf = PeriodMap(full).run(np.zeros(full.n_states), 64, record=4)
    rr = PeriodMap(rom).run(np.zeros(rom.n_states), 64, record=4)
    assert rf.crossings.sum() > 0 and rr.crossings.sum() > 0  # the orbits switch
    slow = slice(0, s.n_slow)
    scale = np.max(np.abs(rf.maxima[slow]))
    err = np.max(np.abs(rr.maxima[slow] - rf.maxima[slow])) / scale
    assert err < 2 * eps
    assert rr.maxima.shape == rf.maxima.shape  # the ROM lifts to the full state
