"""flow(): end state, exact Jacobian with saltation; the fallback path for defective or resonant
regions; sliding onsets on jump surfaces."""

import math

import numpy as np
import pytest
import scipy.linalg
from scipy.optimize import brentq
from test_simulate_support import bilinear_stiffness_full, continuous_cpwl, linear_solution, pwa

from pwlreduce.engine import Exact, FlowResult, Scipy, flow, saltation_matrix, simulate
from pwlreduce.engine._regions import region_data
from pwlreduce.errors import ParameterError

TIGHT = Scipy(method="DOP853", rtol=1e-12, atol=1e-14)


def fd_jacobian(rt, z0, t0, t1, h=1e-6, method=None):
    n = len(z0)
    J = np.zeros((n, n))
    for i in range(n):
        dz = np.zeros(n)
        dz[i] = h * max(1.0, abs(z0[i]))
        zp = flow(rt, z0 + dz, t0, t1, method=method).z1
        zm = flow(rt, z0 - dz, t0, t1, method=method).z1
        J[:, i] = (zp - zm) / (2 * dz[i])
    return J


# -- flow -------------------------------------------------------------------------------------------
def test_flow_matches_simulate_and_returns_events():
    rt = bilinear_stiffness_full()
    z0 = np.array([0.3, -0.2, 0.1, 0.0])
    T = rt.period
    fr = flow(rt, z0, 0.0, 5 * T)
    tr = simulate(rt, (0.0, 5 * T), z0, n_samples=3)
    assert isinstance(fr, FlowResult) and fr.Phi is None and fr.status == 0
    np.testing.assert_array_equal(fr.z1, tr.z_end)
    assert [e.t for e in fr.events] == [e.t for e in tr.events]
    # flow over [t0, t1] then [t1, t2] is flow over [t0, t2] (to round-off)
    a = flow(rt, z0, 0.0, 2.0)
    b = flow(rt, a.z1, 2.0, 5 * T)
    np.testing.assert_allclose(b.z1, fr.z1, atol=1e-12)


def test_flow_jacobian_continuous_full_model():
    rt = bilinear_stiffness_full()
    z0 = np.array([0.5, 0.1, 0.3, -0.2])
    T = rt.period
    fr = flow(rt, z0, 0.0, T, jacobian=True)
    assert len([e for e in fr.events if e.kind == "crossing"]) >= 2
    J = fd_jacobian(rt, z0, 0.0, T)
    np.testing.assert_allclose(fr.Phi, J, atol=1e-7 * np.max(np.abs(J)))
    # a continuous field: the saltation matrices are the identity, so Phi is the product of the
    # region propagators between the events
    ev = [e for e in fr.events if e.kind == "crossing"]
    times = [0.0] + [e.t for e in ev] + [T]
    regions = [ev[0].region_before] + [e.region_after for e in ev]
    P = np.eye(4)
    for (ta, tb), r in zip(zip(times[:-1], times[1:]), regions):
        P = scipy.linalg.expm(rt.M[r] * (tb - ta)) @ P
    np.testing.assert_allclose(fr.Phi, P, atol=1e-10 * np.max(np.abs(P)))


def _jump_model():
    # dry friction: ẋ = v, v̇ = −x − 0.2 v − 0.8 sign(v) + 0.5 cos t; the field jumps by 1.6 across
    # v = 0; where |x − 0.5 cos t| > 0.8 both sides push the same way (crossing), else towards
    # each other (sliding)
    M = np.array([[0, 1.0], [-1.0, -0.2]])
    Np = np.array([[0, 0, 0], [-0.8, 0.5, 0]])
    Nm = np.array([[0, 0, 0], [0.8, 0.5, 0]])
    return pwa(np.stack([M, M]), np.stack([Np, Nm]), [[0.0, 1.0]], ros=[1, 0], jumps=[True])


def test_flow_jacobian_with_saltation_on_a_jump_surface():
    rt = _jump_model()
    z0 = np.array([3.0, 0.0 + 0.4])
    fr = flow(rt, z0, 0.0, 2.5, jacobian=True)
    assert fr.status == 0
    cross = [e for e in fr.events if e.kind == "crossing"]
    assert len(cross) == 1
    J = fd_jacobian(rt, z0, 0.0, 2.5)
    np.testing.assert_allclose(fr.Phi, J, atol=1e-7 * np.max(np.abs(J)))
    # Phi = e^{M_after (t1 − te)} S e^{M_before te}; without S the product would be wrong
    e = cross[0]
    S = saltation_matrix(rt, e.surface, e.t, e.z, e.region_before, e.region_after)
    P = scipy.linalg.expm(rt.M[e.region_after] * (2.5 - e.t)) @ scipy.linalg.expm(rt.M[e.region_before] * e.t)
    np.testing.assert_allclose(
        scipy.linalg.expm(rt.M[e.region_after] * (2.5 - e.t)) @ S @ scipy.linalg.expm(rt.M[e.region_before] * e.t),
        fr.Phi,
        atol=1e-10,
    )
    assert np.max(np.abs(P - J)) > 1e-2
    # on a continuous model the saltation matrix is the identity
    rt_c = bilinear_stiffness_full()
    ec = flow(rt_c, np.array([0.5, 0.1, 0.3, -0.2]), 0.0, 3.0).events[0]
    Sc = saltation_matrix(rt_c, ec.surface, ec.t, ec.z, ec.region_before, ec.region_after)
    np.testing.assert_allclose(Sc, np.eye(4), atol=1e-12)


def test_sliding_onset_stops_with_status_1():
    rt = _jump_model()
    z0 = np.array([0.3, 0.5])
    tr = simulate(rt, (0, 10), z0, n_samples=200, sliding="stop")
    assert tr.status == 1 and not tr.success
    assert "sliding onset at t=" in tr.message and "Filippov" in tr.message
    e = tr.events[-1]
    assert e.kind == "sliding-start" and e.region_after == -1
    assert abs(e.z[1]) < 1e-12 and abs(e.z[0] - 0.5 * math.cos(e.t)) < 0.8
    assert tr.t_end == e.t and tr.t[-1] <= e.t
    sc = simulate(rt, (0, 10), z0, n_samples=200, method=TIGHT, sliding="stop")
    assert sc.status == 1 and sc.t_end == pytest.approx(tr.t_end, abs=1e-9)
    fr = flow(rt, z0, 0.0, 10.0)
    assert fr.status == 1 and fr.t_end == tr.t_end


def test_start_in_a_sliding_set():
    rt = _jump_model()
    tr = simulate(rt, (0, 1), [0.0, 0.0], n_samples=5, sliding="stop")
    assert tr.status == 1 and tr.t_end == 0.0
    assert tr.events[0].kind == "sliding-start"


# -- fallback ---------------------------------------------------------------------------------------
def test_defective_region_uses_the_fallback_and_is_exact():
    M0 = np.array([[-1.0, 1.0], [0.0, -1.0]])  # Jordan block: V is singular
    N0 = np.array([[0.2, 1.0, 0.0], [0.0, 0.0, 1.0]])
    rt = continuous_cpwl(M0, N0, [[0.0, 0.6]], [[1.0, 0.0]], [[-0.3, 0.0, 0.0]], omega=1.3)
    data = region_data(rt)
    assert data.mode[0] == 1 and "cond(V)" in data.reasons[0]
    assert data.mode[1] == 0
    tr = simulate(rt, (0, 20), [0.0, 0.0], n_samples=201)
    sc = simulate(rt, (0, 20), [0.0, 0.0], n_samples=201, method=TIGHT)
    assert tr.n_events == sc.n_events > 2
    np.testing.assert_allclose(tr.crossings(), sc.crossings(), atol=1e-9)
    np.testing.assert_allclose(tr.z, sc.z, atol=1e-9)
    for e in tr.events:
        assert abs(rt.switching_values(e.z, e.t)[0]) < 1e-10
    # region 0 before the first crossing: the closed form
    t1 = tr.events[0].t
    early = tr.t < t1
    np.testing.assert_allclose(tr.z[early], linear_solution(rt, tr.region[0], [0.0, 0.0], 0.0, tr.t[early]), atol=1e-12)
    # Jacobian through fallback and modal segments
    fr = flow(rt, np.array([0.1, 0.2]), 0.0, 8.0, jacobian=True)
    J = fd_jacobian(rt, np.array([0.1, 0.2]), 0.0, 8.0)
    np.testing.assert_allclose(fr.Phi, J, atol=1e-7 * np.max(np.abs(J)))


def test_resonant_forcing_uses_the_fallback():
    # ẍ + x = cos t from rest: x = t sin t / 2 (secular growth; the Sylvester equation is singular)
    rt = pwa([[0, 1.0], [-1.0, 0]], [[0, 0, 0], [0, 1.0, 0]], [[1.0, 0]], [[-1.0, 0, 0]], ros=[0, 0])
    data = region_data(rt)
    assert data.mode[0] == 1 and "resonant" in data.reasons[0]
    t = np.linspace(0, 15, 151)
    tr = simulate(rt, (0, 15), None, t_eval=t)
    np.testing.assert_allclose(tr.z[:, 0], t * np.sin(t) / 2, atol=1e-11)
    np.testing.assert_allclose(tr.z[:, 1], (np.sin(t) + t * np.cos(t)) / 2, atol=1e-11)

    def f(tt):
        return tt * np.sin(tt) / 2 - 1.0

    grid = np.linspace(0.01, 15, 3000)
    fg = f(grid)
    idx = np.flatnonzero(np.sign(fg[:-1]) != np.sign(fg[1:]))
    ref = np.array([brentq(f, grid[i], grid[i + 1], xtol=1e-15) for i in idx])
    assert tr.crossings().shape == ref.shape
    assert np.max(np.abs(tr.crossings() - ref)) < 1e-11


def test_forced_fallback_agrees_with_modal_path():
    rt = bilinear_stiffness_full()
    z0 = np.array([0.2, 0.0, 0.1, -0.3])
    a = simulate(rt, (0, 15), z0, n_samples=151)
    b = simulate(rt, (0, 15), z0, n_samples=151, method=Exact(fallback="always"))
    assert a.n_events == b.n_events > 3
    np.testing.assert_allclose(a.crossings(), b.crossings(), atol=1e-11)
    np.testing.assert_allclose(a.z, b.z, atol=1e-10 * np.max(np.abs(a.z)))
    fa = flow(rt, z0, 0.0, 7.0, jacobian=True)
    fb = flow(rt, z0, 0.0, 7.0, jacobian=True, method=Exact(fallback="always"))
    np.testing.assert_allclose(fb.Phi, fa.Phi, atol=1e-9 * np.max(np.abs(fa.Phi)))


def test_fallback_never_raises_where_it_is_needed():
    rt = pwa([[-1.0, 1.0], [0.0, -1.0]], np.zeros((2, 3)), [[1.0, 0.0]])
    with pytest.raises(ParameterError, match="fallback"):
        simulate(rt, (0, 1), [1.0, 1.0], method=Exact(fallback="never"))
