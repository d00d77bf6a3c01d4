"""Regions built on first entry (issue 13, the full car's continuous ROM): lattice factors of the
region selector, keyed selectors whose regions grow, and models with more than 62 surfaces."""

import numpy as np
import pytest

from pwlreduce.engine import Scipy, simulate
from pwlreduce.engine._kernels import _MEMO_SIZE, _region_memo, region_of
from pwlreduce.models.chain import chain
from pwlreduce.models.vehicles import clearance, full_car, half_car
from pwlreduce.periodic import PeriodMap
from pwlreduce.reduction import reduce
from pwlreduce.reduction import rom as hinge_reduce
from pwlreduce.reduction.checks import field_jumps

TIGHT = Scipy(method="DOP853", rtol=1e-12, atol=1e-14)


def _one_call_runs(monkeypatch) -> list:
    """For each engine run from now on (in this test), whether it was one kernel call: the result
    of ``engine.exact._run_once`` (None: the run went to the resumable driver)."""
    from pwlreduce.engine import exact

    calls: list = []
    original = exact._run_once

    def spy(*args):
        got = original(*args)
        calls.append(got is not None)
        return got

    monkeypatch.setattr(exact, "_run_once", spy)
    return calls


def _both(monkeypatch, system, variant, omega):
    """The runtime form of a ROM with its factor tables, and the same ROM with lattice factors
    and regions built on first entry (forced by a factor limit of 0 surfaces)."""
    table = reduce(system, variant).runtime(omega)
    with monkeypatch.context() as mp:
        mp.setattr(hinge_reduce, "MAX_FACTOR_BITS", 0)
        keyed = reduce(system, variant).runtime(omega)
    assert keyed.selector.keyed and not table.selector.keyed
    return table, keyed


@pytest.mark.parametrize(
    "make, variant",
    [
        (half_car, "far-field"),
        (half_car, "min"),
        (half_car, "max"),
        (clearance, "far-field"),
        (lambda e: chain(e, n_elements=2), "far-field"),
    ],
    ids=["half-car-auto", "half-car-min", "half-car-max", "clearance-auto", "chain2-auto"],
)
def test_lattice_factors_equal_the_tables_on_random_sides(monkeypatch, make, variant):
    table, keyed = _both(monkeypatch, make(0.01), variant, 0.9)
    np.testing.assert_array_equal(keyed.S_z, table.S_z)
    np.testing.assert_array_equal(keyed.S_phi, table.S_phi)
    assert keyed.surface_names == table.surface_names
    m = table.n_surfaces
    rng = np.random.default_rng(3)
    sides = rng.random((3000, m)) < 0.5
    want_v = table.selector.factor_values(sides)
    np.testing.assert_array_equal(keyed.selector.factor_values(sides), want_v)
    one_by_one = np.array([keyed.selector.factor_values(row[None])[0] for row in sides[:300]])  # (the scalar path)
    np.testing.assert_array_equal(one_by_one, want_v[:300])
    # the regions: the same element pattern and pieces (labels), however numbered
    pats = sides.astype(np.int64) @ (1 << np.arange(m))
    want = [table.region_labels[r] for r in table.region_of_pattern(pats)]
    got = keyed.region_of_sides(sides)
    assert [keyed.region_labels[r] for r in got] == want
    # one row at a time (remembered per side pattern after the first look-up): the same regions
    for _ in range(2):
        assert [keyed.region_of_sides(row) for row in sides[:300]] == got[:300].tolist()
    # the kernel reads the same program: every combination met gives its region, others their key
    prog = keyed.selector.program()
    scratch = np.empty(64, dtype=np.int64)  # (the lattice factors' group minima)
    for row, r in zip(sides[:400], got[:400]):
        side = np.where(row, 1, -1).astype(np.int64)
        assert region_of(prog, side, scratch) == r
        # a scratch too short for the groups' minima: each one taken again where compared, the same region
        assert region_of(prog, side, scratch[:0]) == r
    # the kernel's table of the regions a run has looked up (by side pattern): the same regions,
    # in a table small enough to fill up and to collide (then the program answers)
    for size in (_MEMO_SIZE, 7):
        memo_key, memo_region = np.empty(size, np.int64), np.full(size, -2, np.int64)
        for _ in range(2):
            for row, r in zip(sides[:400], got[:400]):
                assert _region_memo(prog, np.where(row, 1, -1).astype(np.int64), scratch, memo_key, memo_region) == r
        assert (memo_region >= 0).sum() == min(size, len(set(pats[:400].tolist())))
    fresh = reduce(make(0.01), variant)
    with monkeypatch.context() as mp:
        mp.setattr(hinge_reduce, "MAX_FACTOR_BITS", 0)
        sel = fresh.runtime(0.9).selector
    prog = sel.program()
    memo_key, memo_region = np.empty(_MEMO_SIZE, np.int64), np.full(_MEMO_SIZE, -2, np.int64)
    met = set()
    for row, pat in zip(sides[:200], pats[:200]):
        side = np.where(row, 1, -1).astype(np.int64)
        r = region_of(prog, side, scratch)
        key = int(sel.keys(row[None])[0])
        assert r == -2 - key or r == int(sel.regions.find([key])[0])
        # a combination not met yet is not kept: the kernel stops for it, and the driver builds it
        assert _region_memo(prog, side, scratch, memo_key, memo_region) == r
        if r >= 0:
            met.add(int(pat))
    assert (memo_region >= 0).sum() == len(met)


def test_regions_built_on_first_entry_give_the_run_of_regions_built_up_front(monkeypatch):
    omega = 1.1
    table, keyed = _both(monkeypatch, half_car(0.01), "far-field", omega)
    n0 = keyed.n_regions
    T = 2 * np.pi / omega
    runs = [simulate(rt, (0.0, 6 * T), np.zeros(rt.n_states), n_samples=200) for rt in (keyed, keyed, table)]
    assert keyed.n_regions > n0  # the first run built the regions it entered
    first, again, ref = runs
    # the second run finds every region built: the same run, to the bit
    np.testing.assert_array_equal([e.t for e in first.events], [e.t for e in again.events])
    np.testing.assert_array_equal(first.z, again.z)
    # and the regions built up front: the same events in the same regions (by label), to round-off
    assert len(first.events) == len(ref.events) > 20
    assert [e.surface for e in first.events] == [e.surface for e in ref.events]
    assert [keyed.region_labels[e.region_after] for e in first.events] == [
        table.region_labels[e.region_after] for e in ref.events
    ]
    np.testing.assert_allclose([e.t for e in first.events], [e.t for e in ref.events], rtol=0, atol=1e-12)
    np.testing.assert_allclose(first.z, ref.z, rtol=0, atol=1e-13 * np.max(np.abs(ref.z)))
    # a later frequency builds the regions met so far up front
    assert reduce is not None and keyed.selector.regions.n_regions == keyed.n_regions


@pytest.fixture(scope="module")
def car_auto():
    return reduce(full_car(), "far-field")


def test_full_car_continuous_rom_builds_with_regions_on_first_entry(car_auto):
    rt = car_auto.runtime(0.9)
    assert rt.selector.keyed and rt.n_surfaces > 62 and not rt.jumps.any()
    assert rt.n_regions >= 1 and rt.region_of_sides(np.ones(rt.n_surfaces, bool)) >= 0
    n = rt.n_regions
    pr = PeriodMap(rt).run(np.zeros(rt.n_states), 4, record=4)
    assert rt.n_regions > n and np.all(np.isfinite(pr.maxima))
    # every region's rows: as many as regions, watched rows included
    assert rt.M.shape[0] == rt.N.shape[0] == rt.L.shape[0] == rt.watched.shape[0] == len(rt.region_labels)
    # a new frequency has the regions met so far from the start
    assert car_auto.runtime(0.95).n_regions == rt.n_regions


def test_full_car_continuous_rom_is_continuous_across_its_surfaces(car_auto):
    rt = car_auto.runtime(1.1)
    res = field_jumps(rt, n_samples=4, seed=5, scale=0.05)
    assert len(res["surfaces"]) == rt.n_surfaces
    assert res["max_field_jump"] <= 1e-12
    assert res["max_lift_jump"] <= 1e-12


def test_full_car_rom_with_more_than_62_surfaces_matches_the_scipy_reference(car_auto):
    rt = car_auto.runtime(0.9)
    T = rt.period
    ex = simulate(rt, (0.0, T), np.zeros(rt.n_states), n_samples=20)
    ref = simulate(rt, (0.0, T), np.zeros(rt.n_states), n_samples=20, method=TIGHT)
    assert len(ex.events) == len(ref.events) > 50
    assert [e.surface for e in ex.events] == [e.surface for e in ref.events]
    np.testing.assert_allclose([e.t for e in ex.events], [e.t for e in ref.events], rtol=0, atol=1e-9)
    np.testing.assert_allclose(ex.z, ref.z, rtol=0, atol=1e-10 * np.max(np.abs(ex.z)))


def test_engine_data_of_several_strategies_follow_the_regions_built(monkeypatch):
    """Region data made before regions were added (another strategy, watches or none) catch up with
    them: every run on the same model gives the same result."""
    from pwlreduce.engine import Exact

    _, rt = _both(monkeypatch, half_car(0.01), "far-field", 0.8)
    z0 = np.zeros(rt.n_states)
    a = simulate(rt, (0.0, 0.5), z0, n_samples=5, method=Exact(cond_max=1e6))  # data made with few regions
    pm = PeriodMap(rt).run(z0, 8, record=4)  # watches; builds regions
    n = rt.n_regions
    b = simulate(rt, (0.0, 8 * rt.period), z0, n_samples=50, method=Exact(cond_max=1e6))  # the old data, grown
    c = simulate(rt, (0.0, 8 * rt.period), z0, n_samples=50)
    assert rt.n_regions == n and len(a.events) < len(b.events)
    np.testing.assert_allclose(b.z, c.z, rtol=0, atol=1e-13 * np.max(np.abs(c.z)))
    np.testing.assert_allclose(b.z[-1], pm.z_end, rtol=0, atol=1e-12 * np.max(np.abs(c.z)))


def test_check_of_a_keyed_model_measures_continuity_and_skips_the_lmi(monkeypatch):
    from pwlreduce.reduction.checks import check_model

    _, rt = _both(monkeypatch, half_car(0.01), "far-field", 1.0)

    class _Model:  # (check_model takes a model with runtime(Ω))
        def runtime(self, omega):
            return rt

    out = check_model(_Model(), omega=1.0, n_samples=8)
    assert out["continuous"] and out["max_field_jump"] <= 1e-12
    assert out["convergence"]["status"] == "not checked" and out["convergent"]["margin"] is None
    assert out["n_regions"] == rt.n_regions > 1


@pytest.mark.slow
def test_full_car_continuous_rom_is_within_its_measured_error_of_the_full_model():
    """A coarse sweep-up at ε = 0.1: the auto ROM's peak-normalised amplitude errors of heave,
    pitch and roll away from bifurcations within the largest bench_fullcar measures on its
    271-frequency sweep (0.045, 0.044, 0.059, near the heave resonance), and the mean offset of the
    heave, which the discontinuous ROM misses by 6.4 % of the peak, within 1.5 % (the bench: 1.0 %)."""
    from pwlreduce.files.frc_file import result_column
    from pwlreduce.frc import SweepOptions, sweep
    from pwlreduce.reduction import build_model
    from pwlreduce.studies.measures import amplitude, peak_errors

    eps = 0.1
    car = full_car(eps)
    opts = SweepOptions(periods=60, record=4, direction="up")
    res = {v: sweep(build_model(car, v), "0.3:3.0:0.15", opts, progress=False) for v in ("full", "far-field")}
    for st in ("x1", "x3", "x5"):
        E, ok = peak_errors(
            amplitude(res["full"], st), [amplitude(res["far-field"], st)], res["full"].period, [res["far-field"].period]
        )
        assert ok.sum() >= 8 and np.max(E[0][ok]) < 0.06
    mean = {v: 0.5 * (result_column(r, "x1_max") + result_column(r, "x1_min")) for v, r in res.items()}
    assert np.max(np.abs(mean["far-field"] - mean["full"])) < 0.015 * np.max(amplitude(res["full"], "x1"))


_INTERLEAVED = """
import numpy as np, warnings
warnings.simplefilter("ignore")
from pwlreduce.engine import flow, simulate
from pwlreduce.models import half_car
from pwlreduce.periodic import PeriodMap
from pwlreduce.reduction import reduce

def run(first):
    model = reduce(half_car(eps=0.1), "auto")
    rt = model.runtime(1.0)
    z0 = np.zeros(rt.n_states)
    if first:
        flow(rt, z0, 0.0, 8 * rt.period, jacobian=True)  # no watches: the region data made with few rows
        PeriodMap(rt).run(z0 + 0.01, 12, jacobian=True, record=4)  # watches: the data grows under them
    tr = simulate(model, (0.0, 6 * rt.period), np.full(rt.n_states, 0.01), omega=1.0, n_samples=200)
    return tr

a, b = run(True), run(False)
assert len(a.events) == len(b.events) > 0, (len(a.events), len(b.events))
assert np.array_equal(a.z, b.z) and np.array_equal(a.t, b.t)
print("ok", len(a.events))
"""


def test_a_keyed_model_runs_with_and_without_watches_in_turn(tmp_path):
    # a keyed model's region data is shared by its runs with and without watches; when one of them
    # grows it, the other's watch rows and packed kernel arguments must follow (they once went
    # stale: an endless loop of region entries, or a shape error). In a subprocess with a memory
    # limit and a timeout, so that a regression fails instead of hanging the suite.
    import resource
    import subprocess
    import sys

    def limit():
        resource.setrlimit(resource.RLIMIT_AS, (3 << 30, 3 << 30))

    script = tmp_path / "interleaved.py"
    script.write_text(_INTERLEAVED)
    proc = subprocess.run([sys.executable, str(script)], capture_output=True, text=True, timeout=300, preexec_fn=limit)
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert proc.stdout.startswith("ok")


def test_keyed_model_shares_its_engine_family_across_frequencies_and_takes_the_one_call_path(monkeypatch):
    # the Ω-independent engine data of a keyed model (M, eigen-decompositions, watched rows, the
    # selector's program) is kept per RegionIndex while it meets no new region; a run whose regions
    # are all met and prepared is one kernel call (engine.exact._run_once), not the resumable driver
    import warnings

    from pwlreduce import models
    from pwlreduce.engine._regions import _family
    from pwlreduce.periodic import PeriodMap
    from pwlreduce.reduction import build_model

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        m = build_model(models.bilinear_stiffness(eps=0.01), "auto")
    rt1 = m.runtime(1.0)
    PeriodMap(rt1).run(np.zeros(2), 40)  # every region of the orbit met
    rt2, rt3 = m.runtime(1.0001), m.runtime(1.0002)
    assert rt2.selector.keyed and rt2.n_regions == rt3.n_regions
    assert _family(rt2) is _family(rt3)
    assert rt2.selector.program() is rt3.selector.program()
    calls = _one_call_runs(monkeypatch)
    PeriodMap(rt2).run(np.zeros(2), 4, log_events=0)
    PeriodMap(rt2).run(np.zeros(2), 4, log_events=0)
    assert calls[-1]


def test_keyed_forms_share_one_structure_and_each_reads_the_regions_it_has_synced():
    # growing_form keeps one RuntimeStructure per RegionIndex: a form made before another form
    # met more regions reads only its own rows until it syncs, and then runs as a form made after
    import warnings

    from pwlreduce.engine._regions import region_data
    from pwlreduce.periodic import PeriodMap
    from pwlreduce.reduction import build_model

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        m = build_model(half_car(0.01), "auto")
    old = m.runtime(1.0)
    n_old = old.n_regions
    new = m.runtime(1.3)
    assert new.structure is old.structure
    z0 = np.zeros(new.n_states)
    PeriodMap(new).run(z0, 30)  # meets the orbit's regions
    assert new.n_regions > n_old
    # the old form: its own rows only (M, L, watched and labels sliced to its N and K)
    assert old.n_regions == n_old == old.N.shape[0] == old.K.shape[0] == old.L.shape[0]
    assert old.watched is None or old.watched.shape[0] == n_old
    assert len(old.region_labels) == n_old
    np.testing.assert_array_equal(old.M, new.M[:n_old])
    assert old.sync_regions()
    fresh = m.runtime(1.0)
    assert fresh.structure is old.structure and fresh.n_regions == old.n_regions == new.n_regions
    for name in ("M", "N", "L", "K"):
        np.testing.assert_array_equal(getattr(old, name), getattr(fresh, name))
    assert old.region_labels == fresh.region_labels
    a = PeriodMap(old).run(z0, 12, record=2)
    b = PeriodMap(fresh).run(z0, 12, record=2)
    np.testing.assert_array_equal(a.z_end, b.z_end)
    # every region met was entered: the data of a new Ω is prepared up front, on the shared arrays
    d = region_data(m.runtime(1.31))
    assert d.family is not None and d.grown is not None and not d.lazy


def test_a_form_on_a_shared_structure_refuses_rows_and_structure_fields():
    import warnings

    from pwlreduce.errors import DimensionError
    from pwlreduce.reduction import build_model
    from pwlreduce.runtime.form import GrowingPWAModel

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        m = build_model(half_car(0.01), "auto")
    rt = m.runtime(1.0)
    s, nb, q = rt.n_states, rt.n_basis, len(rt.output_names)
    common = dict(structure=rt.structure, omega=1.1, S_phi=rt.S_phi, grow=rt.grow)
    with pytest.raises(TypeError, match="M"):
        GrowingPWAModel(**common, N=np.zeros((0, s, nb)), K=np.zeros((0, q, nb)), M=np.zeros((0, s, s)))
    with pytest.raises(DimensionError, match="0 rows"):
        GrowingPWAModel(**common, N=np.zeros((1, s, nb)), K=np.zeros((1, q, nb)))


def test_a_ladder_bound_region_is_prepared_when_a_run_enters_it_and_the_run_goes_on(monkeypatch):
    # the bump-stop quarter car's `auto` ROM has a region whose M is defective (no eigenbasis: the
    # ladder at every Ω).  A new Ω's data leaves it pending even once entered at other frequencies;
    # a run that enters it stops, the region is prepared, and the same kernel run goes on
    import warnings

    from pwlreduce.engine import exact
    from pwlreduce.engine._regions import ladder_bound, region_data
    from pwlreduce.examples import example_path
    from pwlreduce.files.system_file import read_system_file
    from pwlreduce.frc import SweepOptions, parse_grid, sweep
    from pwlreduce.periodic import PeriodMap
    from pwlreduce.reduction import build_model

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        m = build_model(read_system_file(example_path("quarter_car_bump.toml")).build(0.01), "auto")
    sweep(m, parse_grid("0.30:0.34:0.02"), SweepOptions(periods=30, record=2), progress=False)
    rt = m.runtime(0.31)
    d = region_data(rt)
    bound = ladder_bound(d)[: d.n_met]
    assert bound.any()
    assert np.all(d.mode[: d.n_met][bound] == -1)  # pending: not prepared up front
    assert np.all(d.mode[: d.n_met][~bound] != -1)
    calls = _one_call_runs(monkeypatch)
    z0 = np.zeros(rt.n_states)
    first = PeriodMap(rt).run(z0, 30, record=2)  # enters it from rest: prepared on the way
    second = PeriodMap(rt).run(z0, 30, record=2)  # prepared already: no stop
    assert calls == [True, True]  # (one kernel run each, none started again on the resumable path)
    assert np.all(d.mode[: d.n_met][bound] == 1)  # on the ladder now
    np.testing.assert_array_equal(first.z_end, second.z_end)
    np.testing.assert_array_equal(first.maxima, second.maxima)
    # and as the resumable driver (every crossing, segments recorded) runs it
    ref = exact.run_exact(rt, 0.0, 30 * 2 * np.pi / 0.31, z0, exact.Exact(skip_quiet=False), record=True)
    np.testing.assert_allclose(first.z_end, ref.z_end, rtol=1e-12, atol=1e-12 * np.abs(ref.z_end).max())


def test_a_form_with_a_structure_of_its_own_checks_its_rows_against_it():
    import warnings

    from pwlreduce.errors import DimensionError
    from pwlreduce.reduction import build_model
    from pwlreduce.runtime.form import _STRUCTURE_FIELDS, GrowingPWAModel

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        rt = build_model(half_car(0.01), "auto").runtime(1.0)
    s, nb, q, m = rt.n_states, rt.n_basis, len(rt.output_names), rt.n_surfaces
    fields = {k: getattr(rt, k) for k in _STRUCTURE_FIELDS if k not in ("M", "L", "watched", "region_labels")}
    fields.update(region_of_signs=rt.selector, M=np.zeros((0, s, s)), L=np.zeros((0, q, s)))
    fields.update(watched=np.zeros((0, m), bool), region_labels=(), omega=1.0, S_phi=rt.S_phi, grow=rt.grow)
    with pytest.raises(DimensionError, match="'N' must have shape"):
        GrowingPWAModel(**fields, N=np.zeros((1, s, nb)), K=np.zeros((1, q, nb)))  # (its structure has 0 regions)
    assert GrowingPWAModel(**fields, N=np.zeros((0, s, nb)), K=np.zeros((0, q, nb))).n_regions == rt.n_regions
