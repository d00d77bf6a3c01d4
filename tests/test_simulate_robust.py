"""The engine on states that grow, vanish or start huge, and as ε → 0 (issue: hostile input)."""

import warnings

import numpy as np
import pytest

from pwlreduce.engine import Scipy, simulate
from pwlreduce.engine._regions import region_data
from pwlreduce.errors import SlowFastWarning, StateRangeError
from pwlreduce.models import bilinear_damping, bilinear_damping_symbolic
from pwlreduce.periodic import PeriodMap
from pwlreduce.reduction import build_model
from pwlreduce.symbolic import to_numeric


@pytest.mark.parametrize("scale", [1e-100, 1e100])
def test_an_unforced_run_is_scale_invariant_over_hundreds_of_decades(scale):
    # without forcing the model is homogeneous: z(t; c z0) = c z(t; z0), with the same events,
    # also where c z(t) falls to 1e-265 or starts at 1e100 (every certificate is normalised)
    rt = build_model(bilinear_damping(R=0.0), "full").runtime(1.0)
    z0 = np.array([1.0, 0.2, 0.0, 0.0])
    a = simulate(rt, (0.0, 3000.0), z0, n_samples=50)
    b = simulate(rt, (0.0, 3000.0), scale * z0, n_samples=50)
    assert a.n_events == b.n_events > 100
    np.testing.assert_allclose([e.t for e in b.events], [e.t for e in a.events], rtol=1e-12, atol=1e-9)
    # every sample agrees to 1e-8 of its own size (the states fall by 165 decades)
    row = np.abs(a.z).max(axis=1, keepdims=True)
    assert np.all(np.abs(b.z / scale - a.z) <= 1e-8 * row)
    assert np.abs(a.z_end).max() < 1e-150  # the run decays through the range that used to stall


def test_a_state_decaying_below_the_normal_range_stops_with_a_named_error():
    rt = build_model(bilinear_damping(R=0.0), "full").runtime(1.0)
    with pytest.raises(StateRangeError, match="decayed below 1e-290"):
        simulate(rt, (0.0, 3000.0), [1e-150, 0.2e-150, 0.0, 0.0], n_samples=5)


def test_an_unstable_model_stops_with_a_named_error():
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", SlowFastWarning)
        # (bilinear_damping refuses a negative damping; the symbolic form builds the unstable model)
        model = build_model(to_numeric(bilinear_damping_symbolic(), {"c_minus": -5.0}, 0.1), "full")
    with pytest.raises(StateRangeError, match=r"grew without bound.*region 1 \(-\) is unstable.*eigenvalue 53\.0"):
        simulate(model, (0.0, 30.0), omega=1.0)
    with pytest.raises(StateRangeError, match="PeriodMap.run"):
        PeriodMap(model.runtime(1.0)).run(np.zeros(4), 10, record=2)


def test_a_huge_initial_state_is_propagated_exactly():
    rt = build_model(bilinear_damping(), "full").runtime(1.0)
    z0 = np.array([1e160, 0.0, 0.0, 0.0])
    a = simulate(rt, (0.0, 10.0), z0, n_samples=20)
    b = simulate(rt, (0.0, 10.0), z0 / 1e160, n_samples=20)
    # the forcing is negligible next to 1e160: the run is the unforced one, scaled
    unforced = simulate(
        build_model(bilinear_damping(R=0.0), "full").runtime(1.0), (0.0, 10.0), z0 / 1e160, n_samples=20
    )
    np.testing.assert_allclose(a.z / 1e160, unforced.z, rtol=1e-9, atol=1e-12)
    assert a.n_events == unforced.n_events and b.n_events >= 1


@pytest.mark.parametrize("eps", [1e-2, 1e-4, 1e-6, 1e-8])
def test_small_eps_stays_modal_and_agrees_with_radau(eps):
    # the fast modes (|λ| ~ 1/ε) must not make the slow ones look resonant: every region stays on
    # the modal formula, whose cost does not depend on ε
    rt = build_model(bilinear_damping(eps=eps), "full").runtime(0.5)
    data = region_data(rt)
    assert list(data.mode) == [0, 0], data.reasons
    if eps < 1e-6:
        return  # Radau at rtol 1e-10 needs minutes here; the ε = 1e-6 case checks the agreement
    a = simulate(rt, (0.0, 30.0), None, n_samples=31)
    b = simulate(rt, (0.0, 30.0), None, n_samples=31, method=Scipy(method="Radau", rtol=1e-11, atol=1e-14))
    slow = slice(0, 2)
    scale = np.abs(a.z[:, slow]).max()
    assert np.abs(a.z[:, slow] - b.z[:, slow]).max() < 1e-7 * scale
    # Radau chatters across the surface for ~1e-5 after each crossing (its error control on the
    # stiff fast state); the exact engine crosses once: compare the clusters of Radau's events
    tb = np.array([e.t for e in b.events])
    first = tb[np.concatenate([[True], np.diff(tb) > 1e-3])]
    np.testing.assert_allclose([e.t for e in a.events], first, rtol=0, atol=1e-6)


def test_discontinuous_rom_at_omega_20_exact_and_scipy_filippov_agree():
    # the case "exact: 3 crossings, DOP853: 80, end states 87 % apart": the motion slides from
    # t = 0.566 on (Filippov); a plain event-based integrator chatters across the jump surface
    # there, and a run that stops at the sliding onset sees only the first crossings.  Followed as a
    # Filippov motion by both the exact engine and the scipy reference, they agree.
    rt = build_model(bilinear_damping(eps=0.1), "discontinuous").runtime(20.0)
    T = rt.period
    a = simulate(rt, (0.0, 4 * T), None, n_samples=5)
    b = simulate(rt, (0.0, 4 * T), None, n_samples=5, method=Scipy(method="DOP853", rtol=1e-13, atol=1e-15))
    assert [e.kind for e in a.events] == [e.kind for e in b.events]
    assert [e.kind for e in a.events].count("sliding-start") == 3
    np.testing.assert_allclose([e.t for e in a.events], [e.t for e in b.events], rtol=0, atol=1e-9)
    np.testing.assert_allclose(a.z_end, b.z_end, rtol=1e-8, atol=1e-12)
    stop = simulate(rt, (0.0, 4 * T), None, n_samples=5, sliding="stop")
    assert stop.status == 1 and stop.t_end == pytest.approx(a.sliding_intervals[0][0], abs=1e-12)


def test_lift_by_region_needs_no_copy_of_the_lift_per_sample():
    # y = L_r z + K_r φ row by row, grouped by region (a 400-state chain with 2000 samples used to
    # copy a 400×400 lift per sample: 2.8 GB); equal to the per-row product
    rt = build_model(bilinear_damping(eps=0.1), "max").runtime(0.9)
    rng = np.random.default_rng(1)
    z = rng.normal(size=(50, rt.n_states))
    t = rng.uniform(0, 10, size=50)
    regions = rng.integers(0, rt.n_regions, size=50)
    ph = rt.phi(t)
    want = np.array([rt.L[r] @ zz + rt.K[r] @ pp for r, zz, pp in zip(regions, z, ph)])
    np.testing.assert_allclose(rt.lift_in(regions, z, ph), want, rtol=1e-14, atol=1e-14)
