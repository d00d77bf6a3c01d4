"""Filippov simulation (pwlreduce.engine.filippov): closed forms of sliding motions and exits,
repulsive sliding, pure crossing, the general (non-affine) fallback, the Jacobian, the paper's
Fig. 2 case against the scipy reference."""

import math

import numpy as np
import pytest
from scipy.optimize import brentq
from test_simulate_support import pwa

from pwlreduce.engine import Scipy, filippov_flow, simulate
from pwlreduce.engine.filippov import sliding_model
from pwlreduce.errors import ParameterError, TooManyEventsError
from pwlreduce.models import bilinear_damping
from pwlreduce.reduction import build_model, reduce

TIGHT = Scipy(method="DOP853", rtol=1e-12, atol=1e-14)
W = 0.94
FIG2 = {"caption": dict(c_plus=0.01, c_minus=1.8), "text": dict(c_plus=1.8, c_minus=0.01)}


def N3(*rows):
    """Forcing matrix (n, 3) with only the constant column."""
    out = np.zeros((len(rows), 3))
    out[:, 0] = rows
    return out


def fd_jacobian(rt, z0, t0, t1, h=1e-6):
    n = len(z0)
    J = np.zeros((n, n))
    for i in range(n):
        dz = np.zeros(n)
        dz[i] = h
        J[:, i] = (filippov_flow(rt, z0 + dz, t0, t1).z1 - filippov_flow(rt, z0 - dz, t0, t1).z1) / (2 * h)
    return J


# -- a planar relay with a moving sliding motion --------------------------------------------------------
#   ẋ = −x/2 + 1 (both sides),  v̇ = −x − μ sign(v) + e,  μ = 1, e = 0.3 ;  surface v = 0.
#   Sliding (σ⁻ = −x + 1.3 > 0 > σ⁺ = −x − 0.7) while −0.7 < x < 1.3, with x(t) = 2 − 2 e^{−t/2}:
#   the − field becomes tangent at x = 1.3, t_e = −2 ln 0.35, and the motion leaves to v < 0.
def relay():
    M = np.array([[-0.5, 0.0], [-1.0, 0.0]])
    return pwa(
        np.stack([M, M]),
        np.stack([N3(1.0, -0.7), N3(1.0, 1.3)]),
        [[0.0, 1.0]],
        ros=[1, 0],
        jumps=[True],
        names=("x", "v"),
    )


def relay_v(t, v0=0.5):
    """v(t) in region + from (x, v) = (0, v0) at t = 0."""
    return v0 - 2.7 * t + 4.0 * (1.0 - math.exp(-t / 2))


T_EXIT = -2.0 * math.log(0.35)


def test_relay_sliding_motion_and_exit_closed_form():
    rt = relay()
    t_in = brentq(relay_v, 0.3, 1.0, xtol=1e-16, rtol=1e-15)
    t = np.linspace(0.0, 4.0, 401)
    tr = simulate(rt, (0.0, 4.0), [0.0, 0.5], t_eval=t)
    assert tr.status == 0 and tr.t_end == 4.0
    assert [e.kind for e in tr.events] == ["sliding-start", "sliding-end"]
    start, end = tr.events
    assert abs(start.t - t_in) < 1e-12
    assert (start.region_before, start.region_after) == (0, -1)
    assert (end.region_before, end.region_after) == (-1, 1)
    # sliding time and exit point to 1e-10
    assert abs(end.t - T_EXIT) < 1e-10
    np.testing.assert_allclose(end.z, [1.3, 0.0], rtol=0, atol=1e-12)
    assert len(tr.sliding_intervals) == 1
    a, b, j = tr.sliding_intervals[0]
    assert j == 0 and abs(a - t_in) < 1e-12 and abs((b - a) - (T_EXIT - t_in)) < 1e-10
    assert tr.sliding_time() == pytest.approx(T_EXIT - t_in, abs=1e-10)
    # the whole motion in closed form: x(t) in every phase, v = 0 while sliding, then region −
    np.testing.assert_allclose(tr.z[:, 0], 2 - 2 * np.exp(-t / 2), rtol=0, atol=1e-13)
    on = (t > t_in) & (t < T_EXIT)
    np.testing.assert_array_equal(tr.region[on], -1)
    assert np.max(np.abs(tr.z[on, 1])) < 1e-15
    after = t > T_EXIT
    v_after = -0.7 * (t[after] - T_EXIT) - 4 * (np.exp(-t[after] / 2) - 0.35)
    np.testing.assert_allclose(tr.z[after, 1], v_after, rtol=0, atol=1e-13)
    np.testing.assert_array_equal(tr.region[after], 1)
    before = t < t_in
    np.testing.assert_allclose(tr.z[before, 1], [relay_v(s) for s in t[before]], rtol=0, atol=1e-13)


def test_relay_scipy_reference_agrees():
    rt = relay()
    tr = simulate(rt, (0.0, 4.0), [0.0, 0.5], n_samples=101)
    sc = simulate(rt, (0.0, 4.0), [0.0, 0.5], n_samples=101, method=TIGHT)
    assert [e.kind for e in sc.events] == ["sliding-start", "sliding-end"]
    np.testing.assert_allclose(np.array(sc.sliding_intervals), np.array(tr.sliding_intervals), rtol=0, atol=1e-9)
    np.testing.assert_allclose(sc.z, tr.z, rtol=0, atol=1e-9)
    np.testing.assert_array_equal(sc.region, tr.region)


def test_relay_start_on_the_sliding_set():
    rt = relay()
    tr = simulate(rt, (0.0, 3.0), [0.0, 0.0], n_samples=11)
    assert [e.kind for e in tr.events] == ["sliding-start", "sliding-end"]
    assert tr.events[0].t == 0.0 and tr.sliding_intervals[0][0] == 0.0
    assert abs(tr.events[1].t - T_EXIT) < 1e-10


def test_relay_jacobian_matches_finite_differences():
    rt = relay()
    z0 = np.array([0.0, 0.5])
    fr = filippov_flow(rt, z0, 0.0, 4.0, jacobian=True)
    assert fr.status == 0 and len(fr.sliding_intervals) == 1
    J = fd_jacobian(rt, z0, 0.0, 4.0)
    np.testing.assert_allclose(fr.Phi, J, rtol=0, atol=1e-7 * np.max(np.abs(J)))
    # x does not feel v, and the sliding forgets the arrival: ∂v(T)/∂v0 = 0
    assert abs(fr.Phi[0, 1]) < 1e-14 and abs(fr.Phi[1, 1]) < 1e-12
    assert fr.Phi[0, 0] == pytest.approx(math.exp(-2.0), rel=1e-12)


# -- dry friction under harmonic forcing: stick phases with a closed-form exit -----------------------------
#   ẋ = v, v̇ = −x − 0.2 v − μ sign(v) + A cos t (μ = 0.8, A = 1.0): sticking at x = x_a while
#   |A cos t − x_a| < μ; it ends where A cos t = x_a + μ (to v > 0) or x_a − μ (to v < 0).
MU, AMP = 0.8, 1.0


def dry_friction():
    M = np.array([[0, 1.0], [-1.0, -0.2]])
    Np = np.array([[0, 0, 0], [-MU, AMP, 0]])
    Nm = np.array([[0, 0, 0], [MU, AMP, 0]])
    return pwa(np.stack([M, M]), np.stack([Np, Nm]), [[0.0, 1.0]], ros=[1, 0], jumps=[True])


def stick_end(ta, xa):
    """First t > ta with A cos t = x_a ± μ, and the side the motion leaves to."""
    best = (np.inf, 0)
    for c, side in ((xa + MU, 1), (xa - MU, -1)):
        if abs(c / AMP) <= 1:
            a = math.acos(c / AMP)
            for base in (a, -a):
                k = math.ceil((ta - base) / (2 * math.pi))
                for kk in (k, k + 1):
                    tt = base + 2 * math.pi * kk
                    if tt > ta + 1e-12 and tt < best[0]:
                        best = (tt, side)
    return best


def test_dry_friction_stick_phases_closed_form():
    rt = dry_friction()
    tr = simulate(rt, (0.0, 40.0), [2.0, 0.0], n_samples=2001)
    ev = tr.events
    starts = [i for i, e in enumerate(ev) if e.kind == "sliding-start"]
    assert len(starts) >= 3
    for i in starts:
        e = ev[i]
        if i + 1 == len(ev):
            break
        nxt = ev[i + 1]
        assert nxt.kind == "sliding-end"
        t_ref, side = stick_end(e.t, e.z[0])
        assert abs(nxt.t - t_ref) < 1e-10
        assert abs(nxt.z[0] - e.z[0]) < 1e-14 and abs(nxt.z[1]) < 1e-15
        assert nxt.region_after == (0 if side > 0 else 1)
    # every sliding sample sticks: v = 0 and x at its entry value
    for a, b, _ in tr.sliding_intervals:
        on = (tr.t > a) & (tr.t < b)
        assert np.all(tr.region[on] == -1) and np.all(np.abs(tr.z[on, 1]) < 1e-15)
    sc = simulate(rt, (0.0, 40.0), [2.0, 0.0], n_samples=2001, method=TIGHT)
    np.testing.assert_allclose(np.array(sc.sliding_intervals), np.array(tr.sliding_intervals), rtol=0, atol=1e-8)


def test_dry_friction_start_sticking_exit_time():
    rt = dry_friction()
    t0 = math.pi / 2  # σ⁻ = 0.7 > 0 > σ⁺ = −0.9 at x = 0.1
    tr = simulate(rt, (t0, 4.0), [0.1, 0.0], n_samples=50)
    assert [e.kind for e in tr.events[:2]] == ["sliding-start", "sliding-end"]
    assert abs(tr.events[1].t - math.acos(-0.7 / AMP)) < 1e-12
    assert tr.events[1].region_after == 1  # left to the − side


def test_dry_friction_jacobian_matches_finite_differences():
    rt = dry_friction()
    z0 = np.array([2.0, 0.1])  # off the surface: on it the flow map is only one-sidedly differentiable
    fr = filippov_flow(rt, z0, 0.0, 20.0, jacobian=True)
    assert len(fr.sliding_intervals) == 3
    J = fd_jacobian(rt, z0, 0.0, 20.0, h=1e-5)
    np.testing.assert_allclose(fr.Phi, J, rtol=0, atol=1e-8 * np.max(np.abs(J)))


# -- repulsive sliding: the larger normal component decides -----------------------------------------------
def anti_friction():
    # v̇ = −x + μ sign(v): both fields point away from v = 0 where |x| < μ
    M = np.array([[0, 1.0], [-1.0, 0.0]])
    return pwa(np.stack([M, M]), np.stack([N3(0.0, 0.8), N3(0.0, -0.8)]), [[0.0, 1.0]], ros=[1, 0], jumps=[True])


@pytest.mark.parametrize("x0, side_region", [(0.1, 1), (-0.1, 0)])
def test_repulsive_start_leaves_to_the_larger_normal_component(x0, side_region):
    # x0 = 0.1: σ⁺ = 0.7, σ⁻ = −0.9 → the − side (region 1); x0 = −0.1: the + side (region 0)
    rt = anti_friction()
    tr = simulate(rt, (0.0, 0.5), [x0, 0.0], n_samples=11)
    e = tr.events[0]
    assert e.kind == "repulsive" and e.t == 0.0 and e.region_after == side_region
    assert not tr.sliding_intervals
    assert np.all(tr.region[1:] == side_region)
    assert (tr.z[-1, 1] < 0) == (side_region == 1)


# -- pure crossing ---------------------------------------------------------------------------------------------
def test_pure_crossing_gives_no_sliding_event():
    # an oscillator of amplitude ~1 with a small relay (μ = 0.05): at every v = 0 both fields point
    # the same way (|x| > μ), so the Filippov run is the plain event-driven run
    M = np.array([[0, 1.0], [-1.0, 0.0]])
    rt = pwa(np.stack([M, M]), np.stack([N3(0.0, -0.05), N3(0.0, 0.05)]), [[0.0, 1.0]], ros=[1, 0], jumps=[True])
    tr = simulate(rt, (0.0, 30.0), [1.0, 0.0], n_samples=500)
    stop = simulate(rt, (0.0, 30.0), [1.0, 0.0], n_samples=500, sliding="stop")
    assert tr.n_events >= 8 and all(e.kind == "crossing" for e in tr.events)
    assert tr.sliding_intervals == () and stop.status == 0
    np.testing.assert_array_equal(tr.z, stop.z)
    assert [e.t for e in tr.events] == [e.t for e in stop.events]


@pytest.mark.parametrize("variant", ["full", "critical", "min", "max"])
def test_full_and_continuous_models_never_report_sliding(variant):
    model = build_model(bilinear_damping(eps=0.01, **FIG2["caption"]), variant)
    rt = model.runtime(W)
    assert rt.continuous
    z0 = np.full(rt.n_states, 0.01)  # the critical ROM is unforced (Sect. 2): not from rest
    tr = simulate(model, (0, 150), z0, omega=W, n_samples=300)
    assert tr.sliding_intervals == () and tr.status == 0 and tr.n_events > 10
    assert not any(e.kind in ("sliding-start", "sliding-end", "repulsive") for e in tr.events)
    fr = filippov_flow(rt, z0, 0.0, 150.0)
    assert fr.sliding_intervals == ()


# -- a second (continuous) surface crossed while sliding -------------------------------------------------
def relay_with_kink():
    # the relay above plus a kink of ẋ at x = 1: ẋ = −x/2 + 1 − 0.3 (x − 1)₊ ; surfaces (v, x − 1)
    Ms, Ns = [], []
    for r in range(4):
        v_pos, x_pos = r & 1, (r >> 1) & 1
        M = np.array([[-0.5 - 0.3 * x_pos, 0.0], [-1.0, 0.0]])
        N = N3(1.0 + 0.3 * x_pos, -0.7 if v_pos else 1.3)
        Ms.append(M)
        Ns.append(N)
    return pwa(
        np.stack(Ms),
        np.stack(Ns),
        [[0.0, 1.0], [1.0, 0.0]],
        [[0, 0, 0], [-1.0, 0, 0]],
        ros=np.arange(4),
        jumps=[True, False],
    )


def test_other_surface_crossed_while_sliding():
    rt = relay_with_kink()
    t1 = 2 * math.log(2)  # x = 1
    t_exit = t1 - math.log(0.325 / 0.625) / 0.8  # x' = −0.8 x + 1.3 → x = 1.3
    tr = simulate(rt, (0.0, 5.0), [0.0, 0.5], n_samples=201)
    kinds = [(e.kind, e.surface) for e in tr.events]
    assert kinds == [("sliding-start", 0), ("crossing", 1), ("sliding-end", 0)]
    assert abs(tr.events[1].t - t1) < 1e-12
    assert (tr.events[1].region_before, tr.events[1].region_after) == (-1, -1)
    assert abs(tr.events[2].t - t_exit) < 1e-10
    np.testing.assert_allclose(tr.events[2].z, [1.3, 0.0], atol=1e-12)
    sc = simulate(rt, (0.0, 5.0), [0.0, 0.5], n_samples=201, method=TIGHT)
    assert [(e.kind, e.surface) for e in sc.events] == kinds
    np.testing.assert_allclose(sc.z, tr.z, atol=1e-9)
    fr = filippov_flow(rt, np.array([0.0, 0.5]), 0.0, 5.0, jacobian=True)
    J = fd_jacobian(rt, np.array([0.0, 0.5]), 0.0, 5.0)
    np.testing.assert_allclose(fr.Phi, J, rtol=0, atol=1e-7 * np.max(np.abs(J)))


# -- a moving surface -------------------------------------------------------------------------------------------
def test_time_dependent_surface_stays_on_the_surface_and_matches_scipy():
    # dry friction relative to a moving belt: s = v − 0.6 sin(1.3 t), forcing 1.5 cos(1.3 t)
    rt0 = dry_friction()
    N = rt0.N.copy()
    N[:, 1, 1] = 1.5
    rt = pwa(rt0.M, N, [[0.0, 1.0]], [[0.0, 0.0, -0.6]], omega=1.3, ros=[1, 0], jumps=[True])
    tr = simulate(rt, (0.0, 30.0), [1.0, 0.0], n_samples=1501)
    assert len(tr.sliding_intervals) >= 2
    for a, b, _ in tr.sliding_intervals:
        on = (tr.t > a) & (tr.t < b)
        s = rt.switching_values(tr.z[on], tr.t[on])[:, 0]
        assert np.max(np.abs(s), initial=0) < 1e-14
    assert all(abs(rt.switching_values(e.z, e.t)[0]) < 1e-13 for e in tr.events)
    sc = simulate(rt, (0.0, 30.0), [1.0, 0.0], n_samples=1501, method=TIGHT)
    np.testing.assert_allclose(np.array(sc.sliding_intervals), np.array(tr.sliding_intervals), rtol=0, atol=1e-8)
    np.testing.assert_allclose(sc.z, tr.z, atol=1e-8)
    z0 = np.array([1.0, 0.1])
    fr = filippov_flow(rt, z0, 0.0, 12.0, jacobian=True)
    assert len(fr.sliding_intervals) >= 2
    J = fd_jacobian(rt, z0, 0.0, 12.0, h=1e-5)
    np.testing.assert_allclose(fr.Phi, J, rtol=0, atol=1e-7 * np.max(np.abs(J)))


# -- the general fallback: a jump without constant direction ----------------------------------------------------
#   f⁻ = (1, 1), f⁺ = (x1, x1 − 2) on x2 = 0: α = 1/(3 − x1), sliding ẋ1 = 2/(3 − x1), so
#   x1 = 3 − sqrt(9 − 4t) from (0, 0), and σ⁺ = x1 − 2 vanishes at t = 2: exit to x2 > 0.
def nonconstant_jump():
    Mp = np.array([[1.0, 0.0], [1.0, 0.0]])
    return pwa(
        np.stack([Mp, np.zeros((2, 2))]),
        np.stack([N3(0.0, -2.0), N3(1.0, 1.0)]),
        [[0.0, 1.0]],
        ros=[1, 0],
        jumps=[True],
    )


def test_general_fallback_closed_form():
    rt = nonconstant_jump()
    sm = sliding_model(rt, 0, 0)
    assert not sm.affine and "rank 2" in sm.reason
    t = np.linspace(0.0, 3.0, 301)
    tr = simulate(rt, (0.0, 3.0), [0.0, 0.0], t_eval=t)
    assert [e.kind for e in tr.events] == ["sliding-start", "sliding-end"]
    end = tr.events[1]
    assert abs(end.t - 2.0) < 1e-10 and end.region_after == 0
    np.testing.assert_allclose(end.z, [2.0, 0.0], atol=1e-10)
    on = t < 2.0
    np.testing.assert_allclose(tr.z[on, 0], 3 - np.sqrt(9 - 4 * t[on]), atol=1e-10)
    assert np.max(np.abs(tr.z[on, 1])) < 1e-15
    np.testing.assert_allclose(tr.z_end, [2 * math.e, 2 * (math.e - 2)], rtol=1e-9)
    fr = filippov_flow(rt, np.array([0.0, 0.1]), 0.0, 3.0, jacobian=True)
    J = fd_jacobian(rt, np.array([0.0, 0.1]), 0.0, 3.0)
    np.testing.assert_allclose(fr.Phi, J, rtol=0, atol=1e-6 * np.max(np.abs(J)))


# -- the paper's discontinuous ROM (Fig. 2) ---------------------------------------------------------------------
def test_rom_sliding_model_is_affine():
    rom = reduce(bilinear_damping(eps=0.01, **FIG2["caption"]), "discontinuous")
    rt = rom.runtime(W)
    assert not rt.continuous
    sm = sliding_model(rt, 0, 0)
    assert sm.affine and sm.rt.n_states == 1
    # the jump is in ẋ2 only
    assert abs(abs(sm.direction[1]) - 1.0) < 1e-14 and abs(sm.direction[0]) < 1e-14


@pytest.mark.parametrize("which", ["caption", "text"])
def test_fig2_rom_slides_and_matches_the_scipy_reference(which):
    rom = reduce(bilinear_damping(eps=0.01, **FIG2[which]), "discontinuous")
    T = 2 * math.pi / W
    tr = simulate(rom, (0.0, 40 * T), omega=W, n_samples=4000)
    sc = simulate(rom, (0.0, 40 * T), omega=W, n_samples=4000, method=TIGHT)
    assert tr.status == 0 and len(tr.sliding_intervals) >= 30
    a, b = np.array(tr.sliding_intervals), np.array(sc.sliding_intervals)
    assert a.shape == b.shape
    np.testing.assert_allclose(a, b, rtol=0, atol=1e-8)
    np.testing.assert_allclose(tr.z, sc.z, rtol=0, atol=1e-9)
    # the lifted state on a sliding sample is the Filippov-weighted lift, between the two lifts
    rt = rom.runtime(W)
    on = np.flatnonzero(tr.region == -1)
    assert on.size
    for q in on[:20]:
        yl = [rt.L[r] @ tr.z[q] + rt.K[r] @ rt.phi(tr.t[q]) for r in range(2)]
        lo, hi = np.minimum(*yl), np.maximum(*yl)
        assert np.all(tr.y_full[q] >= lo - 1e-14) and np.all(tr.y_full[q] <= hi + 1e-14)
    # every sliding sample is on x2 = 0
    assert np.max(np.abs(tr.z[on, 1])) < 1e-15


def test_fig2_parameter_sets_are_mirror_images_in_steady_state():
    # (c⁺, c⁻, r) ↦ (c⁻, c⁺, −r) with z ↦ −z: the steady states slide equally long
    T = 2 * math.pi / W
    out = {}
    for which in FIG2:
        rom = reduce(bilinear_damping(eps=0.01, **FIG2[which]), "discontinuous")
        tr = simulate(rom, (0.0, 120 * T), omega=W, n_samples=10)
        out[which] = (sum(1 for a, _, _ in tr.sliding_intervals if a >= 100 * T), tr.sliding_time(100 * T, 120 * T))
    assert out["caption"][0] == out["text"][0] >= 19
    assert out["caption"][1] == pytest.approx(out["text"][1], abs=1e-9)


def test_fig2_rom_jacobian_over_two_periods():
    rom = reduce(bilinear_damping(eps=0.01, **FIG2["caption"]), "discontinuous")
    rt = rom.runtime(W)
    T = rt.period
    z0 = simulate(rt, (0.0, 60 * T), n_samples=2).z_end
    fr = filippov_flow(rt, z0, 60 * T, 62 * T, jacobian=True)
    assert len(fr.sliding_intervals) == 2
    J = fd_jacobian(rt, z0, 60 * T, 62 * T, h=1e-7)
    np.testing.assert_allclose(fr.Phi, J, rtol=0, atol=1e-6 * np.max(np.abs(J)))


# -- options and guards -----------------------------------------------------------------------------------------
def test_sliding_stop_keeps_the_onset_behaviour():
    rom = reduce(bilinear_damping(eps=0.01, **FIG2["text"]), "discontinuous")
    tr = simulate(rom, (0, 40), omega=W, n_samples=100, sliding="stop")
    assert tr.status == 1 and tr.events[-1].kind == "sliding-start" and tr.sliding_intervals == ()
    with pytest.raises(ParameterError, match="sliding"):
        simulate(rom, (0, 40), omega=W, sliding="slide")


def test_chattering_guard():
    rt = dry_friction()
    with pytest.raises(TooManyEventsError, match="max_events=3"):
        simulate(rt, (0.0, 40.0), [2.0, 0.0], max_events=3)
    with pytest.raises(TooManyEventsError):
        simulate(rt, (0.0, 40.0), [2.0, 0.0], max_events=3, method=TIGHT)
    with pytest.raises(TooManyEventsError):
        filippov_flow(rt, [2.0, 0.0], 0.0, 40.0, max_events=3)


def test_filippov_flow_guards_and_consistency():
    rt = dry_friction()
    with pytest.raises(ParameterError, match="PWAModel"):
        filippov_flow(object(), [0.0, 0.0], 0.0, 1.0)
    z0 = np.array([2.0, 0.0])
    fr = filippov_flow(rt, z0, 0.0, 20.0)
    tr = simulate(rt, (0.0, 20.0), z0, n_samples=3)
    np.testing.assert_allclose(fr.z1, tr.z_end, atol=1e-15)
    assert fr.sliding_intervals == tr.sliding_intervals and fr.Phi is None
    assert [e.t for e in fr.events] == [e.t for e in tr.events]


# -- random Filippov systems: exact vs the scipy reference, Jacobian vs finite differences ----------------------
def random_filippov(rng, n, nh, omega, m_extra):
    """A stable affine field with a relay-like jump of constant direction d on surface 0 (moving:
    S_phi ≠ 0) and m_extra continuous kinks on further moving surfaces; region = sign pattern."""
    nb = 1 + 2 * nh
    A = rng.normal(size=(n, n))
    M0 = A - (np.max(np.linalg.eigvals(A).real) + rng.uniform(0.2, 1.0)) * np.eye(n)
    N0 = rng.normal(size=(n, nb))
    m = 1 + m_extra
    S_z, S_phi = rng.normal(size=(m, n)), 0.3 * rng.normal(size=(m, nb))
    d, cz, cphi = rng.normal(size=n), 0.3 * rng.normal(size=n), rng.normal(size=nb)
    cphi[0] = -abs(cphi[0]) - 3.0
    U = 0.5 * rng.normal(size=(m_extra, n))
    Ms, Ns = [], []
    for r in range(2**m):
        Mr, Nr = M0.copy(), N0.copy()
        if r & 1:
            Mr, Nr = Mr + np.outer(d, cz), Nr + np.outer(d, cphi)
        for k in range(m_extra):
            if (r >> (k + 1)) & 1:
                Mr, Nr = Mr + np.outer(U[k], S_z[k + 1]), Nr + np.outer(U[k], S_phi[k + 1])
        Ms.append(Mr)
        Ns.append(Nr)
    return pwa(
        np.stack(Ms), np.stack(Ns), S_z, S_phi, omega=omega, ros=np.arange(2**m), jumps=[True] + [False] * m_extra
    )


def test_random_filippov_systems_agree_with_the_scipy_reference():
    # small steps for the reference: solve_ivp misses a crossing and its return inside one step
    ref = Scipy(method="DOP853", rtol=1e-12, atol=1e-14, max_step=0.02)
    rng = np.random.default_rng(3)
    n_sliding = 0
    for _ in range(12):
        n, m_extra = int(rng.integers(2, 5)), int(rng.integers(0, 3))
        rt = random_filippov(rng, n, int(rng.integers(1, 3)), rng.uniform(0.5, 2.0), m_extra)
        assert sliding_model(rt, 0, 0).affine
        z0 = rng.normal(size=n)
        tr = simulate(rt, (0.0, 20.0), z0, n_samples=200)
        sc = simulate(rt, (0.0, 20.0), z0, n_samples=200, method=ref)
        assert [(e.kind, e.surface) for e in tr.events] == [(e.kind, e.surface) for e in sc.events]
        a, b = np.array(tr.sliding_intervals), np.array(sc.sliding_intervals)
        assert a.shape == b.shape
        if a.size:
            np.testing.assert_allclose(a, b, rtol=0, atol=1e-8)
        np.testing.assert_allclose(tr.z, sc.z, rtol=0, atol=1e-8 * np.max(np.abs(tr.z)))
        n_sliding += len(a)
        # events lie on their surfaces; sliding samples too
        assert all(
            abs(rt.switching_values(e.z, e.t)[e.surface]) < 1e-12 * max(1, np.max(np.abs(e.z))) for e in tr.events
        )
        on = tr.region == -1
        if on.any():
            assert np.max(np.abs(rt.switching_values(tr.z[on], tr.t[on])[:, 0])) < 1e-13 * np.max(np.abs(tr.z))
    assert n_sliding >= 10


def test_random_filippov_jacobians():
    rng = np.random.default_rng(11)
    n_sliding = 0
    for _ in range(16):
        n, m_extra = int(rng.integers(2, 4)), int(rng.integers(0, 2))
        rt = random_filippov(rng, n, 1, 1.0, m_extra)
        z0 = rng.normal(size=n)
        fr = filippov_flow(rt, z0, 0.0, 12.0, jacobian=True)
        n_sliding += len(fr.sliding_intervals)
        J = fd_jacobian(rt, z0, 0.0, 12.0)
        np.testing.assert_allclose(fr.Phi, J, rtol=0, atol=1e-6 * max(1.0, np.max(np.abs(J))))
    assert n_sliding >= 5


@pytest.mark.parametrize("params", [{}, {"c_plus": 0.01, "c_minus": 1.8}])
def test_period_map_of_a_discontinuous_rom_equals_the_filippov_layer(params):
    """A discontinuous ROM's period map runs the one engine call while nothing slides (the kernel
    crosses its jump surface with the saltation) and the Filippov layer from a sliding onset on:
    the same numbers as the Filippov layer throughout, with and without sliding."""
    from pwlreduce.engine.filippov import run_filippov
    from pwlreduce.periodic import PeriodMap

    model = build_model(bilinear_damping(eps=0.01, **params), "discontinuous")
    slid = []
    for om in (0.5, 0.94, 1.6, 2.4):
        rt = model.runtime(om)
        z0 = np.full(rt.n_states, 0.1)
        pm = PeriodMap(rt)
        res = pm.run(z0, 3, jacobian=True, record=2)
        T = rt.period
        ref = run_filippov(
            rt, 0.0, 3 * T, z0, pm.method, 3 * pm.max_events_per_period, True, False, "test",
            marks=pm._marks(3, 2), extrema_from=T, log_from=0.0,
        )  # fmt: skip
        slid.append(res.sliding)
        assert res.sliding == bool(ref.intervals)
        np.testing.assert_array_equal(res.z_end, ref.z_end)
        np.testing.assert_array_equal(res.Phi, ref.Phi)
        np.testing.assert_array_equal(res.maxima, ref.maxima)
        np.testing.assert_array_equal(res.z_periods[:-1], ref.mark_z[:-1])
        np.testing.assert_array_equal(res.crossings, ref.counts)
    assert any(slid) == bool(params)  # the Fig. 2 parameters slide, the defaults do not
