"""Where the engine reached each output's extrema (the kernel's ``ext`` array) and the sensitivities'
use of it (``_orbit.orbit_extrema``): the same extrema, times and regions as the grid of
``_orbit._Orbit``, a fall-back to that grid for every output the engine does not settle (a tie, a
kink or a jump of a lift at a crossing), and a kernel whose results do not change with the band."""

from __future__ import annotations

import warnings

import numpy as np
import pytest
from systems import random_hinge_builder

import pwlreduce.sensitivity._orbit as orbit_mod
from pwlreduce.engine import _kernels as K
from pwlreduce.engine.exact import dense_states, run_exact
from pwlreduce.models.catalog import system_builder
from pwlreduce.periodic import ShootingOptions, shoot
from pwlreduce.reduction.build import build_model

OPTS = ShootingOptions(tol=1e-12)


def _example(name):
    """(ε, build) of a shipped example system file."""
    from pwlreduce.examples import example_path

    return orbit_mod._builder(None, str(example_path(name)))


def _orbit(model, omega, variant="full", k=1):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        eps, build = system_builder(model) if isinstance(model, str) else model
        built = build_model(build(eps, {}), variant, 1)
        rt = built.runtime(omega)
        orbit = shoot(built, omega, None, n_periods=k, options=OPTS)
    T = k * rt.period
    run = orbit_mod.base_run(rt, T, orbit.z0, OPTS, k, "test")
    return rt, orbit, run, T


def _both(rt, orbit, run, T, k=1):
    eng = orbit_mod.orbit_extrema(rt, run, T, k, orbit.z0, OPTS.method, 1000 * k, "test")
    grid = orbit_mod._extrema_values(rt, orbit_mod._Orbit(rt, run, T, k), run)
    return eng, grid


CASES = [
    ("bilinear-damping", 0.9, "full"),
    ("bilinear-stiffness", 1.0, "full"),
    ("half-car", 8.0, "full"),
    ("clearance", 1.0, "full"),
    ("bilinear-damping", 0.9, "auto"),
    ("half-car", 8.0, "auto"),  # (two lifted fast states have their minima at kinks: the grid decides)
    (random_hinge_builder(3, n_elements=3), 1.2, "full"),
    # (the deflection x1's extrema are at the damper's crossings, where ẋ1 = x2 − y2 is the switching
    # function itself: smooth extrema at a crossing; the auto ROM's y2 has a corner at one)
    (_example("quarter_car_bump.toml"), 0.9, "full"),
    (_example("quarter_car_bump.toml"), 0.9, "auto"),
]


@pytest.mark.parametrize("model, omega, variant", CASES)
def test_engine_places_match_the_grid(model, omega, variant):
    rt, orbit, run, T = _orbit(model, omega, variant)
    (v_eng, f_eng), (v_grid, f_grid) = _both(rt, orbit, run, T)
    assert list(v_eng) == list(v_grid) and list(f_eng) == list(f_grid)
    for key, value in v_grid.items():
        if "_t_" in key:
            assert abs(v_eng[key] - value) <= 1e-12 * T, key
        else:
            assert v_eng[key] == value, key  # (both: the engine's value)
    for key, found in f_grid.items():
        assert len(f_eng[key]) == len(found) == 1
        a, b = f_eng[key][0], found[0]
        assert (a.region, a.kink, a.jump) == (b.region, b.kink, b.jump)
        assert abs(a.value - b.value) <= 1e-12 * max(1.0, abs(b.value))
        np.testing.assert_allclose(a.z, b.z, rtol=0, atol=1e-11 * max(1.0, float(np.max(np.abs(b.z)))))


@pytest.mark.parametrize("model, omega, variant", [c for c in CASES if c[2] == "full"])
def test_the_engine_settles_every_extremum_of_a_full_model(model, omega, variant):
    """A full model's outputs are its states: no kinks, so every extremum is a root of ȯ (on these
    orbits none is reached twice), and the grid is not needed."""
    rt, orbit, run, T = _orbit(model, omega, variant)
    q = len(rt.output_names)
    values, found, left = orbit_mod._engine_extrema(rt, run, T, orbit.z0, OPTS.method, 1000, "test", range(q))
    assert left == [] and len(found) == 2 * q


def test_a_tie_is_left_to_the_grid():
    """Over two periods of a period-1 orbit every extremum is reached twice: the runner-up is
    within the band, so the engine settles none, and the grid's candidates give both times."""
    rt, orbit, run, T = _orbit("bilinear-damping", 0.9, "full", k=2)
    q = len(rt.output_names)
    _, _, left = orbit_mod._engine_extrema(rt, run, T, orbit.z0, OPTS.method, 2000, "test", range(q))
    assert left == list(range(q))
    (v_eng, f_eng), (v_grid, f_grid) = _both(rt, orbit, run, T, k=2)
    assert v_eng == v_grid
    assert all(len(f) == 2 for f in f_eng.values())


def test_extrema_at_crossings_are_the_grids():
    """The example quarter car with a bump stop: x1's extrema where the damper switches (ȯ = 0 on
    both sides: not kinks) and, on the auto ROM, y2's maximum at a corner of its lift (a kink), all
    settled by the engine with the grid's kind, region and time."""
    for variant, kinks, at_crossing in (("full", set(), {"x1_max", "x1_min"}), ("auto", {"y2_max"}, {"y2_max"})):
        rt, orbit, run, T = _orbit(_example("quarter_car_bump.toml"), 0.9, variant)
        q = len(rt.output_names)
        _, found, left = orbit_mod._engine_extrema(rt, run, T, orbit.z0, OPTS.method, 1000, "test", range(q))
        assert left == []
        assert {f"{key[1]}_{key[2]}" for key, c in found.items() if c[0].kink} == kinks
        grid = orbit_mod._extrema_values(rt, orbit_mod._Orbit(rt, run, T, 1), run)[1]
        on_crossing = {key for key, c in found.items() if np.any(run.seg_t == c[0].t)}
        assert {f"{key[1]}_{key[2]}" for key in on_crossing} == at_crossing
        for key in on_crossing:
            assert (found[key][0].kink, found[key][0].region, found[key][0].t) == (
                grid[key][0].kink, grid[key][0].region, grid[key][0].t,
            )  # fmt: skip


def test_corners_of_the_lifts_are_kinks_as_on_the_grid():
    """The half car's auto ROM: y1's and y3's minima are at crossings where their lifts have a
    corner: kinks, at the crossing, in the region entered, as the grid's candidates."""
    rt, orbit, run, T = _orbit("half-car", 8.0, "auto")
    q = len(rt.output_names)
    _, found, left = orbit_mod._engine_extrema(rt, run, T, orbit.z0, OPTS.method, 1000, "test", range(q))
    assert left == []
    kinks = {key: c[0] for key, c in found.items() if c[0].kink}
    assert {key[1] for key in kinks} == {"y1", "y3"}
    grid = orbit_mod._extrema_values(rt, orbit_mod._Orbit(rt, run, T, 1), run)[1]
    for key, c in kinks.items():
        assert grid[key][0].kink and (grid[key][0].t, grid[key][0].region) == (c.t, c.region)


@pytest.mark.parametrize("model, omega", [("bilinear-damping", 0.9), ("half-car", 8.0)])
def test_kernel_places_and_runner_ups(model, omega):
    """The kernel's ``ext``: the times where the running extrema were reached are where the dense
    output's outputs reach them, the runner-ups are the best values elsewhere, and neither the
    extrema nor the events change with the band (it only resolves more candidates)."""
    rt, orbit, run, T = _orbit(model, omega)
    q = len(rt.output_names)
    scale = np.maximum(np.abs(run.maxima), np.abs(run.minima))
    runs = {}
    for band in (0.0, 1e-9, 1e-3):
        runs[band] = run_exact(
            rt, 0.0, T, orbit.z0, OPTS.method, 1000, False, True, "test", extrema_from=0.0, ext_band=band * scale
        )
    for band, r in runs.items():
        np.testing.assert_array_equal(r.maxima, run.maxima)
        np.testing.assert_array_equal(r.minima, run.minima)
        np.testing.assert_array_equal(r.raw_events[0], run.raw_events[0])
    ext = runs[1e-9].extrema_at
    tt = np.linspace(0.0, T, 4001)
    _, z, reg = dense_states(rt, run, tt)
    o = np.einsum("kij,kj->ki", rt.L[reg], z) + np.einsum("kij,kj->ki", rt.K[reg], rt.phi(tt))
    for i in range(q):
        for col_t, col_k, col_2, best, sign in (
            (K.EXT_T_MAX, K.EXT_K_MAX, K.EXT_2ND_MAX, run.maxima[i], 1.0),
            (K.EXT_T_MIN, K.EXT_K_MIN, K.EXT_2ND_MIN, run.minima[i], -1.0),
        ):
            t_ext = ext[i, col_t]
            assert ext[i, col_k] == K.EXT_KIND_ROOT
            # (the dense grid's best is next to the kernel's time, and no better than its value)
            k_best = int(np.argmax(sign * o[:, i]))
            assert abs(tt[k_best] - t_ext) <= T / 4000
            assert sign * o[k_best, i] <= sign * best + 1e-12 * scale[i]
            # (the runner-up is below the record, and with a wide band the next local extremum
            # of the same kind counts: for these one-hump outputs, at most the band below)
            assert sign * ext[i, col_2] < sign * best - 1e-9 * scale[i]
    # (with the band 0 the runner-up is at most what the wide band finds: fewer candidates resolved)
    wide, none = runs[1e-3].extrema_at, runs[0.0].extrema_at
    assert np.all(wide[:, K.EXT_2ND_MAX] >= none[:, K.EXT_2ND_MAX])
    assert np.all(wide[:, K.EXT_2ND_MIN] <= none[:, K.EXT_2ND_MIN])


# -- the modal exponentials of the sensitivity systems (sensitivity/_modal.py) ----------------------
def _van_loan(M, N, Lam, B, tau):
    """exp of the block-triangular [[M, B], [0, G]] (G = [[M, N], [0, Lam]]) by scipy."""
    import scipy.linalg

    n, nb, P = M.shape[0], Lam.shape[0], B.shape[0]
    m = n + nb
    H = np.zeros((P * n + m,) * 2)
    for q in range(P):
        H[q * n : (q + 1) * n, q * n : (q + 1) * n] = M
        H[q * n : (q + 1) * n, P * n :] = B[q]
    H[P * n : P * n + n, P * n : P * n + n] = M
    H[P * n : P * n + n, P * n + n :] = N
    H[P * n + n :, P * n + n :] = Lam
    Y = scipy.linalg.expm(H * tau)
    return Y[:n, :n], np.stack([Y[q * n : (q + 1) * n, P * n :] for q in range(P)]), Y[P * n : P * n + n, P * n :]


def _one_region(M, N, omega):
    """The runtime form of one region ż = M z + N φ (one harmonic at Ω), no surface crossed."""
    from pwlreduce.runtime.form import PWAModel

    n, nb = N.shape
    return PWAModel(
        omega=omega, n_harmonics=1, M=M[None], N=N[None], S_z=np.zeros((1, n)),
        S_phi=np.ones((1, nb)), region_of_signs=np.array([0, 0]), L=np.eye(n)[None], K=np.zeros((1, n, nb)),
        jumps=np.array([False]), state_names=tuple(f"z{i}" for i in range(n)),
        output_names=tuple(f"z{i}" for i in range(n)),
    )  # fmt: skip


def _modal_exponentials(M, N, omega, B, taus):
    """_modal.exponentials of one region ż = M z + N φ (one harmonic at Ω) from the engine's
    region data, at the times taus; None where it has no modal form."""
    from pwlreduce.engine._regions import region_data
    from pwlreduce.sensitivity import _modal

    rt = _one_region(M, N, omega)
    J = len(taus)
    Bs = np.broadcast_to(B, (J, *B.shape))
    data = region_data(rt, 1e7, 1e-6, "auto")
    return _modal.exponentials(data, *_modal.forcing_modes(omega, 1), np.zeros(J, np.int64), Bs, np.asarray(taus))


def test_forcing_modes_diagonalise_the_basis_generator():
    from pwlreduce.sensitivity import _modal
    from pwlreduce.system.forcing import derivative_matrix

    nu, U = _modal.forcing_modes(1.7, 3)
    np.testing.assert_allclose(U @ np.diag(nu) @ U.conj().T, 1.7 * derivative_matrix(3), atol=1e-15)
    np.testing.assert_allclose(U.conj().T @ U, np.eye(7), atol=1e-15)


@pytest.mark.parametrize("seed", range(6))
def test_modal_blocks_match_the_exponential(seed):
    """e^{Mτ}, the Van Loan blocks X_p(τ) and e^{Gτ}'s z rows from the modal form against scipy's expm
    of the whole block matrix, for stable random regions with a stiff mode, at short and long τ
    (the divided differences' series and closed branches both)."""
    from pwlreduce.system.forcing import derivative_matrix

    rng = np.random.default_rng(seed)
    n, P = 4, 2
    M = rng.standard_normal((n, n)) - 1.5 * np.eye(n)
    M[0, 0] -= 50.0  # (a fast mode)
    N = rng.standard_normal((n, 3))
    B = rng.standard_normal((P, n, n + 3))
    taus = np.array([1e-9, 1e-4, 0.05, 0.7, 4.0])
    got = _modal_exponentials(M, N, 1.3, B, taus)
    assert got is not None
    E, X, Gz = got
    for j, tau in enumerate(taus):
        E0, X0, Gz0 = _van_loan(M, N, 1.3 * derivative_matrix(1), B, tau)
        np.testing.assert_allclose(E[j], E0, rtol=0, atol=1e-12 * max(1.0, np.abs(E0).max()))
        np.testing.assert_allclose(X[j], X0, rtol=0, atol=1e-12 * max(tau, np.abs(X0).max()))
        np.testing.assert_allclose(Gz[j], Gz0, rtol=0, atol=1e-12 * max(1.0, np.abs(Gz0).max()))


@pytest.mark.parametrize("seed", range(4))
def test_modal_adjoint_weights_match_the_exponential(seed):
    """The adjoint's weights ∫₀^τ e^{G(τ−u)} Z λᵀ e^{Mu} du and e^{Mτ} from the modal form against
    the upper-right block of scipy's expm of [[G, Z λᵀ], [0, M]] τ, for stable random regions with
    a stiff mode, at short and long τ."""
    import scipy.linalg

    from pwlreduce.engine._regions import region_data
    from pwlreduce.sensitivity import _modal
    from pwlreduce.system.forcing import derivative_matrix

    rng = np.random.default_rng(100 + seed)
    n, omega = 4, 1.1
    M = rng.standard_normal((n, n)) - 1.5 * np.eye(n)
    M[1, 1] -= 80.0  # (a fast mode)
    N = rng.standard_normal((n, 3))
    taus = np.array([1e-9, 1e-3, 0.3, 2.5])
    J = taus.size
    Z, lam = rng.standard_normal((J, n + 3)), rng.standard_normal((J, n))
    rt = _one_region(M, N, omega)
    data = region_data(rt, 1e7, 1e-6, "auto")
    regions = np.zeros(J, np.int64)
    got = _modal.adjoint_integrals(data, *_modal.forcing_modes(omega, 1), regions, taus, Z, lam)
    E = _modal.state_exponentials(data, regions, taus)
    assert got is not None and E is not None
    G = np.block([[M, N], [np.zeros((3, n)), omega * derivative_matrix(1)]])
    for j, tau in enumerate(taus):
        C = np.zeros((n + 3 + n,) * 2)
        C[: n + 3, : n + 3], C[: n + 3, n + 3 :], C[n + 3 :, n + 3 :] = G, np.outer(Z[j], lam[j]), M
        X = scipy.linalg.expm(C * tau)
        np.testing.assert_allclose(got[j], X[: n + 3, n + 3 :], rtol=0, atol=1e-12 * max(tau, np.abs(X).max()))
        np.testing.assert_allclose(E[j], X[n + 3 :, n + 3 :], rtol=0, atol=1e-12)


def _with_and_without_modal(function: str, compute, monkeypatch) -> dict:
    """``compute()`` with the regions' modal form ("modal") and with none allowed (cond(V) ≤ 0:
    0.0), checking that ``_modal.<function>`` served the first and not the second."""
    from pwlreduce.sensitivity import _modal

    got, calls = {}, {}
    original = getattr(_modal, function)

    def counted(*args):
        got_ = original(*args)
        if got_ is not None:
            calls[cond] = calls.get(cond, 0) + 1
        return got_

    monkeypatch.setattr(_modal, function, counted)
    for cond in ("modal", 0.0):
        if cond == 0.0:
            monkeypatch.setattr(_modal, "COND_MAX", cond)
        orbit_mod._BUILT.clear()
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            got[cond] = compute()
    assert calls.get("modal", 0) > 0 and calls.get(0.0, 0) == 0
    return got


@pytest.mark.parametrize("model, omega, params, variant, objective", [
    ("bilinear-damping", 0.9, ["c_plus", "eps", "c_minus"], "full", "x1_max"),
    ("half-car", 8.0, ["zeta_f_plus", "M", "eps"], "full", "x2_min"),
    ("clearance", 1.0, ["gap", "eps"], "min", "x1_max"),
])  # fmt: skip
def test_adjoint_the_same_with_and_without_the_modal_form(model, omega, params, variant, objective, monkeypatch):
    """The adjoint's gradient from the regions' modal form and, with no region allowed one
    (cond(V) ≤ 0), from scipy's exponentials of the pieces' block matrices."""
    from pwlreduce.sensitivity import orbit_gradient

    got = _with_and_without_modal(
        "adjoint_integrals", lambda: orbit_gradient(model, omega, objective, params, variant), monkeypatch
    )
    a, b = got["modal"], got[0.0]
    assert a.value == b.value and a.t == b.t
    scale = max(abs(v) for v in b.gradient.values())
    for p in params:
        assert abs(a.gradient[p] - b.gradient[p]) <= 1e-9 * scale, p


def test_near_coincident_eigenvalues_take_the_series():
    """A lightly split pair (λ₁ − λ₂ = 1e-7): the divided differences F_12 near coincidence."""
    from pwlreduce.system.forcing import derivative_matrix

    M = np.array([[-1.0, 0.3, 0.0], [0.0, -1.0 - 1e-7, 0.2], [0.1, 0.0, -3.0]])
    N = np.arange(9.0).reshape(3, 3) / 10
    B = np.ones((1, 3, 6))
    got = _modal_exponentials(M, N, 0.8, B, [0.5, 2.0])
    if got is None:  # (the engine may find it too close to defective: nothing to test then)
        pytest.skip("no modal form for this region")
    for j, tau in enumerate((0.5, 2.0)):
        E0, X0, _ = _van_loan(M, N, 0.8 * derivative_matrix(1), B, tau)
        np.testing.assert_allclose(got[1][j], X0, rtol=0, atol=1e-6 * np.abs(X0).max())


def test_no_modal_form_where_it_would_be_inaccurate():
    """A defective M (a Jordan block) and a mode at a forcing frequency have no modal form (the
    engine runs them on its ladder): the sensitivities then take the exponential."""
    N, B = np.ones((2, 3)), np.ones((1, 2, 5))
    jordan = np.array([[-1.0, 1.0], [0.0, -1.0]])
    resonant = np.array([[-1e-9, 2.0], [-2.0, -1e-9]])  # (eigenvalues ≈ ±2i: the forcing's)
    assert _modal_exponentials(jordan, N, 2.0, B, [1.0]) is None
    assert _modal_exponentials(resonant, N, 2.0, B, [1.0]) is None
    assert _modal_exponentials(np.array([[-1.0, 0.5], [0.0, -2.0]]), N, 2.0, B, [1.0]) is not None


@pytest.mark.parametrize("model, omega, params, variant", [
    ("bilinear-damping", 0.9, ["c_plus", "eps"], "full"),
    ("half-car", 8.0, ["zeta_f_plus", "M"], "full"),
    ("bilinear-stiffness", 1.0, ["k_minus"], "auto"),
])  # fmt: skip
def test_sensitivities_the_same_with_and_without_the_modal_form(model, omega, params, variant, monkeypatch):
    """Every derivative of ``orbit_sensitivity`` from the regions' modal form and, with no region
    allowed one (cond(V) ≤ 0), from scipy's exponential of the block matrices."""
    from pwlreduce.sensitivity import orbit_sensitivity

    got = _with_and_without_modal("exponentials", lambda: orbit_sensitivity(model, omega, params, variant), monkeypatch)
    a, b = got["modal"], got[0.0]
    assert a.not_differentiable == b.not_differentiable
    for p in params:
        scale = max(abs(v) for v in b.derivatives[p].values())
        for key, value in b.derivatives[p].items():
            assert abs(a.derivatives[p][key] - value) <= 1e-9 * scale, (p, key)
        np.testing.assert_allclose(a.orbit_derivative[p], b.orbit_derivative[p], rtol=0,
                                   atol=1e-11 * np.abs(b.orbit_derivative[p]).max())  # fmt: skip
