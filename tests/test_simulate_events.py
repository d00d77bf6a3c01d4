"""No missed crossings: the five hard cases of event location, each against a reference."""

import math

import numpy as np
import pytest
from scipy.optimize import brentq
from test_simulate_support import bilinear_stiffness_full, continuous_cpwl, linear_solution, pwa

from pwlreduce.engine import Scipy, simulate

TWO_PI = 2 * np.pi


def oscillator(level, *, t_phase=0.0):
    """x = cos(t − t_phase) (undamped, unforced) with the surface x = level; no region change."""
    rt = pwa([[0, 1.0], [-1.0, 0]], np.zeros((2, 3)), [[1.0, 0]], [[-level, 0, 0]], ros=[0, 0])
    z0 = [math.cos(-t_phase), -math.sin(-t_phase)]
    return rt, z0


# -- 1. two sign changes inside one step ------------------------------------------------------------
@pytest.mark.parametrize("delta", [1e-3, 1e-6, 1e-9])
def test_two_sign_changes_close_together(delta):
    # x = cos(t − 1) dips above 1 − δ for a time 2 arccos(1 − δ) ≈ 2√(2δ) around t = 1 + 2πk
    rt, z0 = oscillator(1.0 - delta, t_phase=1.0)
    tr = simulate(rt, (0, 6 * TWO_PI), z0, n_samples=7)
    a = math.acos(1.0 - delta)
    k = np.arange(6)
    ref = np.sort(np.concatenate([1.0 + TWO_PI * k - a, 1.0 + TWO_PI * k + a]))
    got = tr.crossings()
    assert got.shape == ref.shape, (got, ref)
    # the root of cos is conditioned by 1/|sin a| ≈ 1/√(2δ)
    assert np.max(np.abs(got - ref)) < 1e-14 / math.sin(a) + 1e-12
    assert [e.kind for e in tr.events] == ["crossing"] * 12


def test_two_crossings_of_a_continuous_switching_model_in_one_step():
    # a two-region model whose trajectory dips through a surface for a time of 2e-4, on a long run:
    # the look-ahead certifies whole periods where it can, and still finds both crossings
    rt0, z0 = oscillator(0.0, t_phase=1.0)
    level = 1.0 - 5e-9
    U = [[0.0, -0.05]]
    rt = continuous_cpwl(np.array([[0, 1.0], [-1.0, 0]]), np.zeros((2, 3)), U, [[1.0, 0]], [[-level, 0, 0]])
    tr = simulate(rt, (0, 3.0), z0, n_samples=3)
    assert len(tr.crossings()) == 2
    t_a, t_b = tr.crossings()
    assert 0 < t_b - t_a < 3e-4
    # the dip is in region 1 (x ≥ level): the state matches region 0's closed form before it
    ref0 = linear_solution(rt, 0, z0, 0.0, [t_a])[0]
    np.testing.assert_allclose(tr.events[0].z, ref0, atol=1e-12)


# -- 2. grazing -------------------------------------------------------------------------------------
def test_exact_grazing_is_reported_and_does_not_switch():
    # x = cos(t − 1) touches x = 1 at t = 1 + 2πk and never exceeds it
    rt, z0 = oscillator(1.0, t_phase=1.0)
    tr = simulate(rt, (0, 5 * TWO_PI), z0, n_samples=11)
    assert tr.crossings().size == 0
    graz = [e for e in tr.events if e.kind == "grazing"]
    assert len(graz) == 5
    for k, e in enumerate(graz):
        assert abs(e.t - (1.0 + TWO_PI * k)) < 1e-6
        assert e.region_before == e.region_after == 0
        assert abs(rt.switching_values(e.z, e.t)[0]) < 1e-12
    np.testing.assert_allclose(tr.z[:, 0], np.cos(tr.t - 1.0), atol=1e-13)


def test_near_grazing_from_outside_has_no_event():
    rt, z0 = oscillator(1.0 + 1e-9, t_phase=1.0)
    tr = simulate(rt, (0, 5 * TWO_PI), z0, n_samples=11)
    assert tr.n_events == 0


def test_crossing_count_matches_fine_sampling_of_the_full_model():
    rt = bilinear_stiffness_full()
    t = np.linspace(0, 40, 40001)
    tr = simulate(rt, (0, 40), [0.3, 0.0, 0.0, 0.0], t_eval=t)
    assert tr.n_events == int(np.sum(np.diff(np.sign(tr.z[:, 0])) != 0)) > 10


# -- 3. a switching function oscillating at the fast frequency --------------------------------------
def _fast_transient_model(region_change: float):
    # slow x (forced), fast oscillator y (λ ≈ −2 ± 60 i); s = y1 + 0.05 x oscillates fast and
    # crosses zero many times during the transient, then settles on the slow forced motion
    M0 = np.array([[-0.3, 0.0, 0.0], [0.0, -2.0, 60.0], [0.0, -60.0, -2.0]])
    N0 = np.zeros((3, 3))
    N0[0, 1] = 1.0
    S_z = [[0.05, 1.0, 0.0]]
    U = [[0.0, 0.0, region_change]]
    return continuous_cpwl(M0, N0, U, S_z, [[0.0, 0.0, 0.0]])


def test_fast_oscillating_switching_function_identical_fields():
    rt = _fast_transient_model(0.0)  # both regions have the same field: the solution is linear
    z0 = [0.0, 1.0, 0.0]
    tr = simulate(rt, (0, 6), z0, n_samples=3)
    # reference roots: fine grid of the closed form + brentq on the exact solution
    t = np.linspace(0, 6, 60001)
    Z = linear_solution(rt, 0, z0, 0.0, t)
    s = Z @ rt.S_z[0]
    idx = np.flatnonzero(np.sign(s[:-1]) * np.sign(s[1:]) < 0)

    def f(tt):
        return float(linear_solution(rt, 0, z0, 0.0, [tt])[0] @ rt.S_z[0])

    ref = np.array([brentq(f, t[i], t[i + 1], xtol=1e-15) for i in idx])
    got = tr.crossings()
    assert len(ref) > 30
    assert got.shape == ref.shape
    assert np.max(np.abs(got - ref)) < 1e-11


def test_fast_oscillating_switching_function_with_switching_field():
    rt = _fast_transient_model(8.0)
    z0 = [0.0, 1.0, 0.0]
    tr = simulate(rt, (0, 6), z0, n_samples=601)
    sc = simulate(rt, (0, 6), z0, n_samples=601, method=Scipy(method="DOP853", rtol=1e-12, atol=1e-14, max_step=2e-3))
    assert tr.n_events > 25
    assert tr.n_events == sc.n_events
    assert np.max(np.abs(tr.crossings() - sc.crossings())) < 1e-9
    np.testing.assert_allclose(tr.z, sc.z, atol=1e-9)


# -- 4. two surfaces crossed at almost the same time ------------------------------------------------
@pytest.mark.parametrize("delta", [1e-5, 1e-11, 0.0])
def test_two_surfaces_almost_simultaneous(delta):
    # ż = −0.1 z + b with equal components: x and y reach c together; surfaces x = c and y = c + δ
    M0 = -0.1 * np.eye(2)
    N0 = np.array([[1.0, 0, 0], [1.0, 0, 0]])
    c = 2.0
    U = [[0.02, -0.01], [-0.01, 0.03]]
    rt = continuous_cpwl(M0, N0, U, [[1.0, 0.0], [0.0, 1.0]], [[-c, 0, 0], [-(c + delta), 0, 0]])
    tr = simulate(rt, (0, 10), [-1.0, -1.0], n_samples=11)
    kinds = [e.kind for e in tr.events]
    assert kinds == ["crossing", "crossing"]
    e0, e1 = tr.events
    assert {e0.surface, e1.surface} == {0, 1}
    assert e0.t <= e1.t
    assert e0.region_after == e1.region_before
    assert (e0.region_before, e1.region_after) == (0, 3)
    # before the first crossing: region 0's closed form; the first time from it exactly
    t_ref = -10.0 * math.log((10.0 - c) / 11.0)
    assert abs(e0.t - t_ref) < 1e-12
    if delta > 0:
        assert e0.surface == 0
        assert e1.t - e0.t > 0
    for e in tr.events:
        assert abs(rt.switching_values(e.z, e.t)[e.surface]) < 1e-10
    sc = simulate(rt, (0, 10), [-1.0, -1.0], n_samples=11, method="scipy", rtol=1e-12, atol=1e-14)
    np.testing.assert_allclose(tr.z, sc.z, atol=1e-9)


def test_corner_crossing_through_two_surfaces_at_once():
    # the trajectory passes exactly through x = y = 0 (symmetric): two events at the same time
    M0 = -0.2 * np.eye(2)
    N0 = np.array([[0.5, 0, 0], [0.5, 0, 0]])
    rt = continuous_cpwl(M0, N0, [[0.1, 0.0], [0.0, -0.1]], [[1.0, 0.0], [0.0, 1.0]], np.zeros((2, 3)))
    tr = simulate(rt, (0, 10), [-1.0, -1.0])
    assert [e.kind for e in tr.events] == ["crossing", "crossing"]
    t_ref = -5.0 * math.log(2.5 / 3.5)
    assert all(abs(e.t - t_ref) < 1e-12 for e in tr.events)
    assert tr.events[-1].region_after == 3
    assert tr.region[-1] == 3


# -- 5. a start exactly on a surface ----------------------------------------------------------------
def test_start_on_surface_moving_up_or_down():
    # ż = 1 − z (both regions; continuous) from z0 = 0.5 on the surface z = 0.5: moves up
    up = pwa([[[-1.0]], [[-1.0]]], [[[1.0, 0, 0]], [[1.0, 0, 0]]], [[1.0]], [[-0.5, 0, 0]], ros=[1, 0])
    tr = simulate(up, (0, 2), [0.5], n_samples=5)
    assert tr.n_events == 0 and tr.region[0] == 0 and tr.region[-1] == 0
    down = pwa([[[-1.0]], [[-1.0]]], [[[0.0, 0, 0]], [[0.0, 0, 0]]], [[1.0]], [[-0.5, 0, 0]], ros=[1, 0])
    tr = simulate(down, (0, 2), [0.5], n_samples=5)
    assert tr.n_events == 0 and tr.region[0] == 1 and tr.region[-1] == 1


def test_start_on_surface_with_high_order_contact_full_model_from_rest():
    # the bilinear-stiffness model from rest starts on x1 = 0 with ẋ1 = ẍ1 = 0; the third
    # derivative −kRΩ/ε² (< 0) sends it into region −
    rt = bilinear_stiffness_full()
    tr = simulate(rt, (0, 10), None, n_samples=101)
    assert tr.region[0] == 1
    assert tr.events[0].t > 0.1 and tr.events[0].region_before == 1
    t1 = tr.events[0].t
    early = tr.t < t1
    ref = linear_solution(rt, 1, np.zeros(4), 0.0, tr.t[early])
    np.testing.assert_allclose(tr.z[early], ref, atol=1e-12)
    sc = simulate(rt, (0, 10), None, n_samples=101, method="scipy", rtol=1e-12, atol=1e-14)
    np.testing.assert_allclose(tr.z, sc.z, atol=1e-8)


def test_start_on_a_crossing_surface_crosses_without_an_event():
    # start on x = 0.3 with velocity: the first crossing event is the next one
    rt, _ = oscillator(0.3)
    a = math.acos(0.3)
    z0 = [0.3, -math.sin(a)]  # x = cos(t + a)
    tr = simulate(rt, (0, 7), z0, n_samples=3)
    got = tr.crossings()
    ref = np.array([2 * np.pi - 2 * a, 2 * np.pi])
    assert got.shape == (2,)
    assert np.max(np.abs(got - ref)) < 1e-12
