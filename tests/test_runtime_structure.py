"""A model's Ω-independent part as one object (issue 22, item 4; issue 26): the runtime forms of a
model at every Ω share one :class:`~pwlreduce.runtime.RuntimeStructure`, and a new Ω computes
only what depends on Ω (the V of the manifolds from their Ω-coefficients)."""

import re

import numpy as np
import pytest

from pwlreduce.engine import _regions, simulate
from pwlreduce.errors import DimensionError
from pwlreduce.models import bilinear_damping, bilinear_stiffness
from pwlreduce.models.vehicles import clearance, half_car
from pwlreduce.periodic import PeriodMap
from pwlreduce.reduction import build_model, reduce
from pwlreduce.reduction import rom as hinge_reduce
from pwlreduce.reduction.manifolds import manifold_family, region_manifold
from pwlreduce.runtime import PWAModel, RuntimeStructure
from pwlreduce.system.forcing import OmegaPolynomial

MODELS = {
    "stiffness-full": (bilinear_stiffness, "full", 1),
    "stiffness-critical": (bilinear_stiffness, "critical", 1),
    "stiffness-discontinuous": (bilinear_stiffness, "discontinuous", 1),
    "stiffness-max": (bilinear_stiffness, "max", 1),
    "stiffness-max-exact": (bilinear_stiffness, "max", "exact"),
    "damping-full": (bilinear_damping, "full", 1),
    "damping-min": (bilinear_damping, "min", 1),
    "damping-discontinuous": (bilinear_damping, "discontinuous", 1),
    "damping-min-order2": (bilinear_damping, "min", 2),
    "clearance-full": (clearance, "full", 1),
    "clearance-critical": (clearance, "critical", 1),
    "clearance-discontinuous": (clearance, "discontinuous", 1),
    "clearance-far-field": (clearance, "far-field", 1),
    "clearance-far-field-exact": (clearance, "far-field", "exact"),
    "half-car-full": (half_car, "full", 1),
    "half-car-min": (half_car, "min", 1),
    "half-car-discontinuous": (half_car, "discontinuous", 1),
}


def _model(name):
    factory, variant, order = MODELS[name]
    return build_model(factory(), variant, order)


@pytest.mark.parametrize("name", MODELS)
def test_runtime_forms_at_two_frequencies_share_one_structure(name):
    model = _model(name)
    a, b = model.runtime(0.9), model.runtime(1.3)
    assert isinstance(a.structure, RuntimeStructure) and a.structure is b.structure
    for field in ("M", "S_z", "L", "jumps", "selector", "watched", "region_labels", "surface_names"):
        assert getattr(a, field) is getattr(b, field), field
    assert a.omega == 0.9 and b.omega == 1.3
    # the engine's Ω-independent data: one family for both (eigen-decompositions, norms, program)
    z0 = np.zeros(a.n_states)
    for rt in (a, b):
        PeriodMap(rt).run(z0, 2, record=1)
    assert _regions._family(a) is _regions._family(b)


@pytest.mark.parametrize(
    "name",
    [
        "stiffness-max",
        "stiffness-max-exact",
        "damping-discontinuous",
        "clearance-far-field",
        "half-car-min",  # 1024 regions, prepared on first entry (and up front at a later Ω)
        "half-car-discontinuous",
    ],
)
def test_results_at_a_frequency_do_not_depend_on_the_frequencies_before(name):
    """The runtime form and the period map at Ω = 1 of a new model equal, to the bit, those of a
    model that computed other frequencies first (its structure, families and the regions it
    entered there are shared)."""

    def run(model, omega):
        rt = model.runtime(omega)
        return rt, PeriodMap(rt).run(np.zeros(rt.n_states), 12, record=3, jacobian=True)

    rt_a, a = run(_model(name), 1.0)
    other = _model(name)
    for omega in (0.9, 1.1, 0.95):
        run(other, omega)
    rt_b, b = run(other, 1.0)
    for field in ("M", "N", "S_z", "S_phi", "L", "K"):
        np.testing.assert_array_equal(getattr(rt_b, field), getattr(rt_a, field))
    for field in ("z_end", "Phi", "maxima", "minima", "z_periods", "event_times", "event_surfaces"):
        np.testing.assert_array_equal(getattr(b, field), getattr(a, field))
    if name == "half-car-min":  # the regions entered at the other frequencies were prepared up front
        d = b.run.data
        assert np.count_nonzero(d.mode != -1) >= np.count_nonzero(a.run.data.mode != -1) > 0


REGION_SYSTEMS = [
    (bilinear_stiffness, "plus"),
    (bilinear_stiffness, "minus"),
    (bilinear_damping, "plus"),
    (bilinear_damping, "minus"),
    (clearance, 0),  # offsets in the forcing
    (clearance, 2),
    (half_car, 0),  # delayed forcing (the rear axle)
    (half_car, 3),
]


@pytest.mark.parametrize("order", [0, 1, 2, 3, "exact"])
@pytest.mark.parametrize("system, region", REGION_SYSTEMS)
def test_V_from_omega_coefficients_equals_the_solves_per_frequency(system, region, order):
    reg = system().normal_form().system.region(region)
    fam = manifold_family(reg, order)
    for omega in (0.4, 0.83, 1.0, 1.7, 2.6):
        ref = region_manifold(reg, order, omega)
        np.testing.assert_array_equal(fam.H, ref.H)  # H: the same value
        V = fam.V(omega)
        np.testing.assert_allclose(V, ref.V, rtol=0, atol=1e-12 * max(np.max(np.abs(ref.V)), 1e-300))
    assert (fam.V_poly is None) == (order == "exact")


def _one_element_reference(model, omega):
    """S_phi, N and K of a one-element ROM built at Ω from its manifolds (region_manifold) as the
    runtime form was built before it shared a structure (in the hinge normal form: patterns 1 and
    0 are the regions + and −)."""
    nf = model.normal_form
    sysn = nf.system
    s, f = sysn.n_slow, sysn.n_fast
    h = model.manifolds(omega)  # by region label, "+" and "-"
    eps_f = 0.0 if model.kind == "critical" else sysn.eps
    pattern = {"+": 1, "-": 0}
    rt = model.runtime(omega)
    N, K = [], []
    for label in rt.region_labels:
        side = re.match(r"region ([+-])", label).group(1)
        chosen = re.findall(r":([+-])", label)
        Vc = np.array([h[c].V[i] for i, c in enumerate(chosen)])
        B = sysn.region_K(pattern[side])(eps_f)[:s, s:]
        R = sysn.region_forcing(pattern[side]).matrix(eps_f, omega)
        N.append(R[:s] + B @ Vc)
        K.append(nf.T_inv @ np.vstack([np.zeros((s, Vc.shape[1])), Vc]))
    el = sysn.elements[0]
    c, p = nf.scales[0], nf.pivots[0]
    S_phi = []
    for name in rt.surface_names:
        pieces = re.findall(r"h_[cs]_([A-Za-z0-9]+)([+-])", name)
        if name == "h(x, h_c(x, t))":  # the switching condition on the critical manifold
            ny = np.zeros(f) if p is None else c * np.eye(f)[p]
            S_phi.append(ny @ region_manifold(sysn.region(1), 0, omega).V)
        elif name == "h(x)":
            S_phi.append(np.zeros(rt.n_basis))
        elif len(pieces) == 2:  # h⁺_i − h⁻_i
            i = sysn.fast_names.index(pieces[0][0])
            S_phi.append(h["+"].V[i] - h["-"].V[i])
        else:  # the element's switching value on one piece of the matched switching state
            i = sysn.fast_names.index(pieces[0][0])
            S_phi.append(c * h[pieces[0][1]].V[i])
        if len(pieces) != 2:  # (the element's offset b in its switching value; 0 for these systems)
            S_phi[-1] = S_phi[-1] + el.offset * np.eye(rt.n_basis)[0]
    assert f == len(sysn.fast_names)
    return np.array(S_phi), np.array(N), np.array(K)


@pytest.mark.parametrize("system", [bilinear_stiffness, bilinear_damping])
@pytest.mark.parametrize(
    "variant, order", [("critical", 1), ("discontinuous", 1), ("min", 1), ("max", 2), ("max", "exact")]
)
def test_rom_forcing_columns_equal_the_construction_per_frequency(system, variant, order):
    """A one-element ROM's S_phi, N and K (from Ω-coefficients) equal those built at Ω from its
    manifolds to 1e-12 (relative to each array's largest entry)."""
    model = reduce(system(), variant, order)
    for omega in (0.4, 1.0, 2.3):
        rt = model.runtime(omega)
        for got, want in zip((rt.S_phi, rt.N, rt.K), _one_element_reference(model, omega)):
            np.testing.assert_allclose(got, want, rtol=0, atol=1e-12 * max(np.max(np.abs(want)), 1e-300))


@pytest.mark.parametrize("make, variant", [(half_car, "min"), (clearance, "far-field"), (clearance, "discontinuous")])
def test_hinge_rom_forcing_columns_equal_the_construction_per_frequency(make, variant):
    """A hinge ROM's S_phi, N and K equal those built at Ω from region_manifold (the surfaces'
    rows by hinge_reduce._term_row, N = R1 + B V_c, K = T⁻¹ [0; V_c]) to 1e-12."""
    model = reduce(make(), variant)
    nfo = model.normal_form
    nf = nfo.system
    s, nb = nf.n_slow, nf.forcing.n_basis
    e0 = np.eye(nb)[0]
    pat = {nf.label(p): p for p in nf.patterns}
    eps_f = 0.0 if model.kind == "critical" else nf.eps
    for omega in (0.5, 1.3):
        rt = model.runtime(omega)
        h = {p: region_manifold(nf.region(p), model.order, omega) for p in nf.patterns}
        sel = h if model.kind != "discontinuous" else {p: region_manifold(nf.region(p), 0, omega) for p in nf.patterns}
        st = model._structure
        rows = np.array([hinge_reduce._term_row(t, sel, nf, nfo.scales, e0) for t in st.first])
        np.testing.assert_array_equal(rt.S_z, rows[:, :s])
        np.testing.assert_allclose(rt.S_phi, rows[:, s:], rtol=0, atol=1e-12 * np.max(np.abs(rows[:, s:])))
        N, K = [], []
        for label in rt.region_labels:
            p = pat[re.match(r"region ([+-]+);", label).group(1)]
            chosen = [pat[c] for c in re.findall(r":([+-]+)", label)]
            Vc = np.array([h[c].V[i] for i, c in enumerate(chosen)])
            B = nf.region_K(p)(eps_f)[:s, s:]
            N.append(nf.region_forcing(p).matrix(eps_f, omega)[:s] + B @ Vc)
            K.append(nfo.T_inv @ np.vstack([np.zeros((s, nb)), Vc]))
        np.testing.assert_allclose(rt.N, N, rtol=0, atol=1e-12 * np.max(np.abs(N)))
        np.testing.assert_allclose(rt.K, K, rtol=0, atol=1e-12 * np.max(np.abs(K)))


def test_hinge_full_model_forcing_from_omega_coefficients_with_a_delay():
    model = build_model(half_car(), "full")
    sys = model.system
    assert sys.forcing.delayed
    for omega in (0.4, 1.0, 2.6):
        rt = model.runtime(omega)
        want = np.array([sys.first_order_matrices(p, omega)[1] for p in sys.patterns])
        np.testing.assert_allclose(rt.N, want, rtol=0, atol=1e-13 * np.max(np.abs(want)))


def test_omega_polynomial_combines_parts_by_delay():
    a = OmegaPolynomial(((0.0, np.array([[[1.0, 2.0, 3.0]], [[0.5, 0.0, 1.0]]])),))
    b = OmegaPolynomial(((0.0, np.array([[[1.0, 0.0, 0.0]]])), (0.7, np.array([[[0.0, 1.0, 0.0]]]))))
    c = OmegaPolynomial.combine([a, b], lambda x, y: np.concatenate([x, 2 * y]))
    for omega in (0.3, 1.9):
        np.testing.assert_allclose(c(omega), np.concatenate([a(omega), 2 * b(omega)]), rtol=1e-15)
    D = np.array([[1, 0, 0], [0, np.cos(1.33), np.sin(1.33)], [0, -np.sin(1.33), np.cos(1.33)]])
    np.testing.assert_allclose(b(1.9), np.array([[1.0, 0.0, 0.0]]) + np.array([[0.0, 1.0, 0.0]]) @ D, rtol=1e-15)


def _arrays():
    n, nb = 2, 3
    M = np.array([[[0.0, 1.0], [-1.0, -0.1]], [[0.0, 1.0], [-4.0, -0.1]]])
    N = np.zeros((2, n, nb))
    N[:, 1, 1] = 1.0
    return dict(
        omega=1.0,
        n_harmonics=1,
        M=M,
        N=N,
        S_z=np.array([[1.0, 0.0]]),
        S_phi=np.zeros((1, nb)),
        region_of_signs=np.array([1, 0]),
        L=np.stack([np.eye(n)] * 2),
        K=np.zeros((2, n, nb)),
        jumps=np.array([False]),
        state_names=("x", "v"),
        output_names=("x", "v"),
    )


def test_a_model_made_from_arrays_gets_a_structure_of_its_own():
    a, b = PWAModel(**_arrays()), PWAModel(**_arrays())
    assert a.structure is not b.structure
    assert a.structure.M is a.M and a.structure.selector is a.selector
    assert a.surface_names == ("s0",) and a.region_labels == ("r0", "r1")
    st = a.structure
    c = st.at(2.0, a.N * 2, a.S_phi, a.K)
    assert c.structure is st and c.M is a.M and c.omega == 2.0
    np.testing.assert_array_equal(c.N, 2 * a.N)
    assert not c.N.flags.writeable
    z0 = np.array([0.1, 0.0])
    np.testing.assert_array_equal(
        simulate(c, (0.0, 5.0), z0).z, simulate(PWAModel(**{**_arrays(), "N": 2 * a.N, "omega": 2.0}), (0.0, 5.0), z0).z
    )
    with pytest.raises(DimensionError, match="'N' must have shape"):
        st.at(2.0, a.N[:1], a.S_phi, a.K)
    with pytest.raises(AttributeError, match="read-only"):
        st.M = a.M  # type: ignore[misc]


def test_keyed_region_data_does_not_depend_on_when_its_family_was_made(monkeypatch):
    """A keyed model whose engine family was made before its runtime form grew (here by hand, before
    the first run) runs as one whose family was made with its region data."""
    monkeypatch.setattr(hinge_reduce, "MAX_FACTOR_BITS", 0)
    runs = []
    for early in (False, True):
        rt = reduce(half_car(0.01), "far-field").runtime(1.1)
        assert rt.selector.keyed
        if early:
            _regions._family(rt)
        runs.append(simulate(rt, (0.0, 4 * rt.period), np.zeros(rt.n_states), n_samples=50))
    np.testing.assert_array_equal([e.t for e in runs[1].events], [e.t for e in runs[0].events])
    np.testing.assert_array_equal(runs[1].z, runs[0].z)


def test_a_keyed_structure_shares_its_regions_rows_across_frequencies(monkeypatch):
    """Regions built on first entry: the rows a structure's regions were given at one Ω (M, L,
    watched surfaces, labels) serve the next Ω; its rows equal those of a new model region by
    region (numbered in the order they were met) and so does its run, to round-off (a region met
    before is entered without the kernel's stop for a new one: the engine's order of operations
    differs by an ulp there, as before the rows were shared)."""
    monkeypatch.setattr(hinge_reduce, "MAX_FACTOR_BITS", 0)

    def run(model, omega):
        rt = model.runtime(omega)
        assert rt.selector.keyed
        return rt, PeriodMap(rt).run(np.zeros(rt.n_states), 6, record=2)

    rt_a, a = run(reduce(half_car(0.01), "far-field"), 1.0)
    other = reduce(half_car(0.01), "far-field")
    rt_0, _ = run(other, 0.9)
    rt_b, b = run(other, 1.0)
    np.testing.assert_array_equal(b.event_surfaces, a.event_surfaces)
    for field in ("z_end", "maxima", "minima", "z_periods", "event_times"):
        want = getattr(a, field)
        np.testing.assert_allclose(getattr(b, field), want, rtol=0, atol=1e-12 * np.max(np.abs(want)))
    # the same region (by label) has the same rows; M and L those built at 0.9
    order = {lab: r for r, lab in enumerate(rt_b.region_labels)}
    for r, lab in enumerate(rt_a.region_labels):
        for field in ("M", "N", "L", "K"):
            np.testing.assert_array_equal(getattr(rt_b, field)[order[lab]], getattr(rt_a, field)[r])
    shared = [lab for lab in rt_0.region_labels if lab in order]
    assert shared and all(np.array_equal(rt_0.M[rt_0.region_labels.index(lab)], rt_b.M[order[lab]]) for lab in shared)


def test_a_keyed_form_at_a_new_frequency_is_what_the_constructor_makes():
    """The bridged ROM's form at a new Ω on its shared structure (GrowingPWAModel.on_shared: every
    region met has its rows) has the arrays the constructor's first sync gives, and grows as it does."""
    from pwlreduce.runtime.form import GrowingPWAModel

    model = reduce(half_car(0.01), "auto")
    rt0 = model.runtime(1.0)
    PeriodMap(rt0).run(np.zeros(rt0.n_states), 8)
    rt = model.runtime(1.05)
    assert rt.n_regions == rt0.n_regions > 1 and rt.structure is rt0.structure
    nb, s = rt.n_basis, rt.n_states
    ref = GrowingPWAModel(
        structure=rt.structure, omega=1.05, N=np.zeros((0, s, nb)), S_phi=rt.S_phi,
        K=np.zeros((0, len(rt.output_names), nb)), grow=rt.grow,
    )  # fmt: skip
    for field in ("N", "K", "S_phi", "M", "L", "watched"):
        np.testing.assert_array_equal(getattr(rt, field), getattr(ref, field))
    assert not rt.S_phi.flags.writeable and not rt.N.flags.writeable
    z = 2.0 * np.ones(s)  # (a start far from rest meets regions the first runs did not)
    runs = [PeriodMap(form).run(z, 3, record=3) for form in (rt, ref)]
    assert rt.n_regions == ref.n_regions
    np.testing.assert_array_equal(runs[0].z_periods, runs[1].z_periods)


def test_a_keyed_models_kernel_tuples_follow_its_regions_across_watched_and_plain_runs():
    """The runs with and without output watches share a keyed model's region data; a run of one
    kind that meets new regions (the data's arrays grow: the bump-stop quarter car from rest meets
    6 regions, from a large deflection 19) leaves the other kind's kernel tuples to be packed
    again: each run equals the same run on a fresh model."""
    from pwlreduce.examples import example_path
    from pwlreduce.files.system_file import read_system_file

    system = read_system_file(example_path("quarter_car_bump.toml")).build(0.01)
    starts = [np.zeros(2), np.array([-3.0, 0.0]), np.array([3.0, 2.0]), np.array([-4.0, -3.0])]
    rt = reduce(system, "auto").runtime(0.3)
    pm = PeriodMap(rt)
    met = []
    for k, z in enumerate(starts):
        got = pm.run(z, 1, record=1, extrema=k % 2 == 0)
        met.append(rt.n_regions)
        fresh = reduce(system, "auto").runtime(0.3)
        want = PeriodMap(fresh).run(z, 1, record=1, extrema=k % 2 == 0)
        np.testing.assert_allclose(got.z_periods, want.z_periods, rtol=0, atol=1e-12 * np.abs(want.z_periods).max())
        if k % 2 == 0:
            np.testing.assert_allclose(got.maxima, want.maxima, rtol=0, atol=1e-12 * np.abs(want.maxima).max())
    assert met[0] < met[1]  # (the plain run met regions after the watched one had packed its tuples)


def _lattice_table_reference(n_bits, groups, n_u, mine, pair_bit, elem_bit):
    """The lattice rule pattern by pattern (the loop that _lattice_table replaced)."""
    table = np.zeros(1 << n_bits, dtype=np.int64)
    for sub in range(1 << n_bits):

        def bit(pos_sign, sub=sub):
            pos, sg = pos_sign
            v = (sub >> pos) & 1
            return v if sg > 0 else 1 - v

        def ge(a, b):
            if a == b:
                return True
            return bool(bit(pair_bit[(a, b)])) if a < b else not bit(pair_bit[(b, a)])

        mins = [next((a for a in g if all(ge(b, a) for b in g)), g[0]) for g in groups]
        top = next((a for a in mins if all(ge(a, b) for b in mins)), mins[0])
        ebits = 0
        for q, j in enumerate(mine):
            ebits |= bit(elem_bit[(j, top)]) << q
        table[sub] = top + n_u * ebits
    return table


@pytest.mark.parametrize("seed", range(6))
def test_lattice_table_is_the_max_min_rule_for_every_side_pattern(seed):
    """The vectorised factor table of a lattice ROM's fast variable equals the pattern-by-pattern
    rule, over random groups, surface orders, signs and chunk sizes (a discontinuous ROM of three
    elements read 17 surfaces: 2^17 patterns took 1.6 s pattern by pattern, 40 ms now)."""
    rng = np.random.default_rng(seed)
    n_u = int(rng.integers(2, 6))
    live = sorted(rng.choice(n_u, size=int(rng.integers(2, n_u + 1)), replace=False).tolist())
    groups = [sorted(rng.choice(live, size=int(rng.integers(1, len(live) + 1)), replace=False).tolist())
              for _ in range(int(rng.integers(1, 4)))]  # fmt: skip
    live = sorted({a for g in groups for a in g})
    mine = list(range(int(rng.integers(0, 3))))
    keys = [("pair", a, b) for a in live for b in live if a < b] + [("elem", j, u) for j in mine for u in live]
    order = rng.permutation(len(keys))
    signs = rng.choice([-1.0, 1.0], size=len(keys))
    pair_bit, elem_bit = {}, {}
    for pos, key in zip(order.tolist(), keys):
        (pair_bit if key[0] == "pair" else elem_bit)[key[1:]] = (pos, signs[pos])
    want = _lattice_table_reference(len(keys), groups, n_u, mine, pair_bit, elem_bit)
    for chunk in (7, 1 << 15):
        got = hinge_reduce._lattice_table(len(keys), groups, n_u, mine, pair_bit, elem_bit, chunk=chunk)
        np.testing.assert_array_equal(got, want)
