"""The one engine: output extrema (watches), period marks and crossing directions of the kernel,
checked against dense exact samples and against the representation-independent results."""

import numpy as np
import pytest

from pwlreduce.engine import Exact, simulate
from pwlreduce.engine import _kernels as K
from pwlreduce.engine._regions import RegionData, WatchData
from pwlreduce.engine.exact import run_exact
from pwlreduce.models import bilinear_damping, bilinear_stiffness
from pwlreduce.periodic import PeriodMap, shoot
from pwlreduce.reduction import build_model


def _dense_extrema(rt, z0, t0, t1, n=200_001):
    """Extrema of the lifted outputs from exact dense samples, each refined by resampling the
    two sample intervals around the extreme sample 20 000 times finer."""
    te = np.linspace(t0, t1, n)
    tr = simulate(rt, (t0, t1), z0, t_eval=te)
    y, z = np.asarray(tr.y_full), np.asarray(tr.z)
    out = []
    for sign in (1.0, -1.0):
        best = np.empty(y.shape[1])
        for i in range(y.shape[1]):
            k = int(np.argmax(sign * y[:, i]))
            a, b = max(k - 1, 0), min(k + 1, n - 1)
            fine = simulate(rt, (te[a], te[b]), z[a], t_eval=np.linspace(te[a], te[b], 40_001))
            best[i] = sign * np.max(sign * np.asarray(fine.y_full)[:, i])
        out.append(best)
    return out[0], out[1]


@pytest.mark.parametrize(
    "system, variant, omega",
    [
        (bilinear_stiffness(eps=0.01), "full", 1.0),
        (bilinear_stiffness(eps=0.01), "max", 2.31),
        (bilinear_stiffness(eps=0.01), "min", 0.58),
        (bilinear_damping(eps=0.1), "full", 0.94),
        (bilinear_damping(eps=0.01, c_plus=0.01, c_minus=1.8), "discontinuous", 0.94),
    ],
)
def test_period_map_extrema_equal_dense_samples(system, variant, omega):
    # the exact extrema over the recorded periods bound every dense sample and agree with the
    # refined best sample to its sampling error (h² |ö| / 8 with h = T / 2e9: round-off)
    rt = build_model(system, variant).runtime(omega)
    T = rt.period
    z0 = np.zeros(rt.n_states)
    res = PeriodMap(rt).run(z0, 12, record=2)
    z10 = simulate(rt, (0.0, 10 * T), z0, t_eval=[10 * T]).z_end
    mx, mn = _dense_extrema(rt, z10, 10 * T, 12 * T)
    scale = np.maximum(np.abs(mx), np.abs(mn))
    assert np.all(res.maxima >= mx - 1e-12 * scale) and np.all(res.minima <= mn + 1e-12 * scale)
    np.testing.assert_allclose(res.maxima, mx, rtol=0, atol=1e-11 * scale.max())
    np.testing.assert_allclose(res.minima, mn, rtol=0, atol=1e-11 * scale.max())
    # the marks are the states at the period boundaries
    np.testing.assert_allclose(res.z_periods[0], z10, rtol=0, atol=1e-12 * max(1.0, np.abs(z10).max()))


@pytest.mark.parametrize("omega", [0.5, 1.0, 2.0])
def test_orbit_extrema_with_fast_modes_equal_dense_samples(omega):
    # the continuation's evaluation: one period from a point of the periodic orbit, whose start is
    # inside the fast transient of the last crossing (lightly damped fast modes, λ ≈ −5 ± 100i)
    model = build_model(bilinear_stiffness(eps=0.01), "full")
    rt = model.runtime(omega)
    orb = shoot(model, omega)
    res = PeriodMap(rt).run(orb.z0, 1, jacobian=True, record=1)
    mx, mn = _dense_extrema(rt, orb.z0, 0.0, rt.period)
    scale = np.maximum(np.abs(mx), np.abs(mn)).max()
    np.testing.assert_allclose(res.maxima, mx, rtol=0, atol=1e-11 * scale)
    np.testing.assert_allclose(res.minima, mn, rtol=0, atol=1e-11 * scale)
    # the watches of the fast outputs no longer resolve the fast modes step by step: far fewer
    # look-ahead tests than the 146–199 per period of the plain Taylor certificate
    assert res.run.stats[K.STAT_STEPS] < 130


def test_modal_and_ladder_give_the_same_extrema_and_marks():
    rt = build_model(bilinear_stiffness(eps=0.01), "full").runtime(1.3)
    z0 = np.zeros(rt.n_states)
    a = PeriodMap(rt, Exact()).run(z0, 8, record=3)
    b = PeriodMap(rt, Exact(fallback="always")).run(z0, 8, record=3)
    np.testing.assert_allclose(a.maxima, b.maxima, rtol=1e-10, atol=1e-13)
    np.testing.assert_allclose(a.minima, b.minima, rtol=1e-10, atol=1e-13)
    np.testing.assert_allclose(a.z_periods, b.z_periods, rtol=1e-10, atol=1e-13)
    np.testing.assert_array_equal(a.crossings, b.crossings)


@pytest.mark.parametrize("factory", [bilinear_stiffness, bilinear_damping])
@pytest.mark.parametrize("variant", ["min", "max", "full"])
def test_watches_switched_on_at_a_mark_match_watches_on_from_the_start(factory, variant):
    # the sweep's window: the kernel makes the watches' modal coefficients only once they are on
    # (at the mark 60 T, inside a segment); a run started at 60 T has them from its first segment
    model = build_model(factory(eps=0.01), variant)
    z = np.zeros(model.runtime(0.6).n_states)
    for omega in (0.6, 1.0, 1.7, 2.4):
        rt = model.runtime(omega)
        T = rt.period
        res = PeriodMap(rt).run(z, 64, record=4, log_events=0)
        z60 = res.z_periods[0]
        marks = np.arange(60, 65) * T
        ref = run_exact(rt, 60 * T, 64 * T, z60, Exact(), 10**5, False, False, marks=marks, extrema_from=60 * T)
        scale = max(np.abs(ref.maxima).max(), np.abs(ref.minima).max())
        np.testing.assert_allclose(res.maxima, ref.maxima, rtol=0, atol=1e-12 * scale)
        np.testing.assert_allclose(res.minima, ref.minima, rtol=0, atol=1e-12 * scale)
        np.testing.assert_allclose(res.z_periods[1:-1], ref.mark_z[1:-1], rtol=0, atol=1e-12 * scale)
        z = res.z_end


def test_marks_inside_segments_and_logging_window():
    rt = build_model(bilinear_damping(eps=0.1), "max").runtime(0.9)
    T = rt.period
    z0 = np.zeros(rt.n_states)
    marks = np.linspace(0.0, 5 * T, 23)
    run = run_exact(rt, 0.0, 5 * T, z0, Exact(), 10**5, False, False, marks=marks, log_from=2 * T)
    ref = simulate(rt, (0.0, 5 * T), z0, t_eval=marks)
    np.testing.assert_allclose(run.mark_z, ref.z, rtol=0, atol=1e-12)
    full = run_exact(rt, 0.0, 5 * T, z0, Exact(), 10**5, False, False)
    t_all = full.raw_events[0]
    np.testing.assert_allclose(run.raw_events[0], t_all[t_all >= 2 * T], rtol=1e-13, atol=0)
    assert run.n_events == full.n_events
    # the side entered: + where the switching function becomes ≥ 0
    for t, zz, j, side in zip(run.raw_events[0], run.raw_events[1], run.raw_events[2], run.raw_events[4]):
        s_after = rt.switching_values(simulate(rt, (0.0, t + 1e-6), z0, t_eval=[t + 1e-6]).z_end, t + 1e-6)[j]
        assert np.sign(s_after) == side


def test_kernel_interface_tuples_follow_the_field_lists():
    """propagate takes its arguments in a few tuples: the kernel unpacks ``region`` and ``watch``
    in the order of REGION_FIELDS and WATCH_FIELDS, the fields of RegionData and WatchData that
    their ``arrays`` give it."""
    import ast
    import dataclasses
    from pathlib import Path

    tree = ast.parse(Path(K.__file__).read_text())
    fn = next(n for n in tree.body if isinstance(n, ast.FunctionDef) and n.name == "propagate")
    assert len(fn.args.args) <= 20
    unpacked = {
        st.value.id: tuple(e.id for e in st.targets[0].elts)
        for st in fn.body
        if isinstance(st, ast.Assign) and isinstance(st.value, ast.Name) and isinstance(st.targets[0], ast.Tuple)
    }
    assert unpacked["region"] == K.REGION_FIELDS
    assert unpacked["watch"] == K.WATCH_FIELDS
    assert set(K.REGION_FIELDS) <= {f.name for f in dataclasses.fields(RegionData)}
    assert set(K.WATCH_FIELDS) <= {f.name for f in dataclasses.fields(WatchData)}
    rt = build_model(bilinear_stiffness(eps=0.01), "max").runtime(1.0)
    run = run_exact(rt, 0.0, rt.period, np.zeros(rt.n_states), record=False, extrema_from=0.0)
    assert run.n_events == len(run.raw_events[0]) > 0 and run.stats[K.STAT_STEPS] > 0


def _lazy_oscillator_with_a_defective_region():
    """A forced oscillator whose region x1 ≥ 0.3 has a defective M (a Jordan block: the ladder)."""
    from pwlreduce.runtime import PWAModel

    M = np.array([[[0.0, 1.0], [-1.0, -0.2]], [[-1.0, 1.0], [0.0, -1.0]]])
    N = np.zeros((2, 2, 3))
    N[:, 1, 1] = 1.0
    return PWAModel(
        omega=1.0, n_harmonics=1, M=M, N=N, S_z=np.array([[1.0, 0.0]]), S_phi=np.array([[-0.3, 0.0, 0.0]]),
        region_of_signs=np.array([0, 1]), L=np.broadcast_to(np.eye(2), (2, 2, 2)).copy(), K=np.zeros((2, 2, 3)),
        jumps=np.zeros(1, bool), state_names=("x1", "x2"), output_names=("x1", "x2"),
    )  # fmt: skip


@pytest.mark.parametrize("first_watched", [False, True])
def test_runs_with_and_without_watches_share_a_lazily_prepared_ladder_region(monkeypatch, first_watched):
    # a lazily prepared model's region data is shared by its runs with and without output watches,
    # each with its kernel tuples; the first ladder region a run prepares makes new ladder arrays,
    # which the other runs' tuples must take up (at 7550dc0 the unwatched run after a watched one
    # kept the old ones: its end state was 0)
    from pwlreduce.engine import _regions

    monkeypatch.setattr(_regions, "LAZY_REGIONS", 0)
    rt, ref_rt = _lazy_oscillator_with_a_defective_region(), _lazy_oscillator_with_a_defective_region()
    z0 = np.zeros(2)

    def run(model, watched):
        return PeriodMap(model).run(z0, 20, record=2) if watched else PeriodMap(model).run(z0, 20)

    # both kinds of run made (their tuples packed) while the region is still pending: a short run
    # that stays in region 0, with and without watches
    run_exact(rt, 0.0, 0.1, z0, record=False)
    run_exact(rt, 0.0, 0.1, z0, record=False, extrema_from=0.0)
    assert _regions.region_data(rt).mode[1] == K.MODE_PENDING
    first = run(rt, first_watched)  # enters region 1: its ladder built
    assert _regions.region_data(rt).mode[1] == K.MODE_LADDER
    second = run(rt, not first_watched)
    np.testing.assert_array_equal(second.z_end, run(ref_rt, not first_watched).z_end)
    np.testing.assert_allclose(first.z_end, second.z_end, rtol=1e-12)
    if first_watched:
        assert np.isfinite(first.maxima).all()
    else:
        assert np.isfinite(second.maxima).all()
