"""Exact period maps, monodromy matrices, shooting and Floquet multipliers (pwlreduce.periodic)."""

import numpy as np
import pytest
import scipy.linalg as sla
from scipy.integrate import solve_ivp
from systems import random_continuous_system

from pwlreduce import CPWLSystem, InitialStateError, ParameterError
from pwlreduce.engine import Exact
from pwlreduce.models import bilinear_damping, bilinear_stiffness
from pwlreduce.periodic import (
    PeriodMap,
    ShootingOptions,
    floquet_multipliers,
    period_map,
    shoot,
)
from pwlreduce.reduction import build_model


def linear_system(seed=0, eps=0.05, n_slow=2, n_fast=2, n_harmonics=1):
    """A stable CPWL system whose two regions are identical: linear, with a (dummy) switching plane."""
    rng = np.random.default_rng(seed)
    sysm = random_continuous_system(rng, n_slow=n_slow, n_fast=n_fast, eps=eps, scale_u=0.0, n_harmonics=n_harmonics)
    K = sysm.K_plus(eps).copy()
    E = np.diag([1.0] * n_slow + [eps] * n_fast)
    for _ in range(50):  # shift the slow block until ż = E⁻¹K z is stable
        lam = np.max(np.linalg.eigvals(np.linalg.solve(E, K)).real)
        if lam < -0.05:
            break
        K[:n_slow, :n_slow] -= (lam + 0.2) * np.eye(n_slow)
    sysm = CPWLSystem(n_slow, K, K, sysm.forcing, sysm.normal, eps)
    assert np.allclose(sysm.K_plus.coef, sysm.K_minus.coef)
    return sysm


def sylvester_orbit(rt):
    """The periodic particular solution z(t) = V φ(t) of ż = M z + N φ: M V − V ΩΛ = −N."""
    V = sla.solve_sylvester(rt.M[0], -rt.Lambda, -rt.N[0])
    return V


@pytest.mark.parametrize("omega", [0.3, 1.0, 2.7])
def test_linear_orbit_is_the_sylvester_solution(omega):
    model = build_model(linear_system(), "full")
    rt = model.runtime(omega)
    V = sylvester_orbit(rt)
    orb = shoot(model, omega, np.zeros(4))  # the period map is affine: Newton is exact in one step
    assert orb.n_iter == 1
    np.testing.assert_allclose(orb.z0, V @ rt.phi(0.0), rtol=1e-10, atol=1e-12)
    # the extrema over the orbit: a + |(b, c)| for z_i = a + b cos Ωt + c sin Ωt
    amp = np.hypot(V[:, 1], V[:, 2])
    np.testing.assert_allclose(orb.maxima, V[:, 0] + amp, rtol=1e-11, atol=1e-13)
    np.testing.assert_allclose(orb.minima, V[:, 0] - amp, rtol=1e-11, atol=1e-13)
    # Floquet multipliers of a linear system: eig(expm(M T))
    mu = np.linalg.eigvals(sla.expm(rt.M[0] * rt.period))
    np.testing.assert_allclose(np.sort_complex(orb.multipliers), np.sort_complex(mu), rtol=1e-9, atol=1e-12)
    assert orb.stable
    assert orb.residual < 1e-10 and orb.least_period == 1


def test_linear_with_two_harmonics_extrema_exact():
    model = build_model(linear_system(3, n_fast=1, n_harmonics=2), "full")
    om = 0.8
    rt = model.runtime(om)
    V = sla.solve_sylvester(rt.M[0], -rt.Lambda, -rt.N[0])
    orb = shoot(model, om, np.zeros(3))
    t = np.linspace(0, rt.period, 200001)
    z = rt.phi(t) @ V.T
    # a dense grid is accurate to ~(h ω)^2 ~ 1e-9 relative; the exact extrema must not be below it
    assert np.all(orb.maxima >= z.max(axis=0) - 1e-14)
    np.testing.assert_allclose(orb.maxima, z.max(axis=0), rtol=1e-8)
    np.testing.assert_allclose(orb.minima, z.min(axis=0), rtol=1e-8)


@pytest.mark.parametrize(
    "factory,variant,omega",
    [
        (bilinear_stiffness, "full", 1.0),
        (bilinear_stiffness, "max", 2.3),
        (bilinear_damping, "full", 0.94),
        (bilinear_damping, "min", 0.94),
    ],
)
def test_period_map_matches_solve_ivp(factory, variant, omega):
    model = build_model(factory(), variant)
    rt = model.runtime(omega)
    z0 = np.linspace(0.1, 0.4, rt.n_states)
    res = PeriodMap.of(rt).run(z0, 3)
    sol = solve_ivp(rt.rhs, (0, 3 * rt.period), z0, method="DOP853", rtol=1e-12, atol=1e-13, max_step=rt.period / 50)
    np.testing.assert_allclose(res.z_end, sol.y[:, -1], rtol=1e-8, atol=1e-9)


@pytest.mark.parametrize("variant", ["full", "min", "discontinuous"])
def test_monodromy_is_the_jacobian_of_the_period_map(variant):
    # the discontinuous ROM jumps across x1 = 0 but crosses transversally: saltation matrices
    model = build_model(bilinear_stiffness(), variant)
    rt = model.runtime(1.1)
    pm = PeriodMap.of(rt)
    z0 = shoot(model, 1.1).z0 + 0.01
    Phi = pm.run(z0, 1, jacobian=True).Phi
    J = np.empty_like(Phi)
    for i in range(z0.size):
        d = np.zeros(z0.size)
        d[i] = 1e-6 * max(1.0, abs(z0[i]))
        J[:, i] = (pm.run(z0 + d, 1).z_end - pm.run(z0 - d, 1).z_end) / (2 * d[i])
    np.testing.assert_allclose(Phi, J, rtol=1e-5, atol=1e-7 * np.max(np.abs(Phi)))


def test_results_do_not_depend_on_the_representation():
    # both region representations of the engine are exact: the modal formula and the dyadic
    # expm ladder (forced everywhere) must give the same orbit, extrema and signature
    model = build_model(bilinear_stiffness(), "max")
    modal = ShootingOptions(method=Exact())
    ladder = ShootingOptions(method=Exact(fallback="always"))
    a, b = shoot(model, 1.16, options=modal), shoot(model, 1.16, options=ladder)
    np.testing.assert_allclose(a.z0, b.z0, rtol=1e-10, atol=1e-12)
    np.testing.assert_allclose(a.maxima, b.maxima, rtol=1e-10, atol=1e-12)
    np.testing.assert_array_equal(a.crossings, b.crossings)


def test_agrees_with_the_simulator_flow():
    sim = pytest.importorskip("pwlreduce.engine")
    model = build_model(bilinear_stiffness(), "full")
    rt = model.runtime(1.0)
    z0 = np.array([0.3, -0.2, 0.1, 0.4])
    mine = PeriodMap.of(rt).run(z0, 2, jacobian=True)
    theirs = sim.flow(rt, z0, 0.0, 2 * rt.period, jacobian=True)
    np.testing.assert_allclose(mine.z_end, theirs.z1, rtol=1e-10, atol=1e-11)
    np.testing.assert_allclose(mine.Phi, theirs.Phi, rtol=1e-8, atol=1e-10)


def test_period_two_orbit_of_the_subharmonic_resonance():
    # Sect. 5: the period-2 response near Ω = 2.31; the period-1 orbit there is unstable
    model = build_model(bilinear_stiffness(), "full")
    om = 2.3
    p1 = shoot(model, om, np.zeros(4))
    assert p1.least_period == 1 and not p1.stable
    mu_min = p1.multipliers[np.argmin(p1.multipliers.real)]
    assert mu_min.real < -1 and abs(mu_min.imag) < 1e-9  # a real multiplier beyond −1: period doubling
    z = PeriodMap.of(model.runtime(om)).run(np.zeros(4), 200).z_end  # the attractor
    p2 = shoot(model, om, z, n_periods=2)
    assert p2.least_period == 2 and p2.stable and p2.residual < 1e-9
    assert p2.maxima[0] > 2 * p1.maxima[0]  # the subharmonic resonance peak is large
    np.testing.assert_allclose(p2.z_periods[2], p2.z0, atol=1e-9)


def test_floquet_multipliers_sorted_by_modulus():
    mu = floquet_multipliers(np.diag([0.1, -0.9, 0.5]))
    np.testing.assert_allclose(mu, [-0.9, 0.5, 0.1])


def test_argument_errors():
    model = build_model(bilinear_stiffness(), "full")
    with pytest.raises(InitialStateError, match="z0"):
        shoot(model, 1.0, np.zeros(3))
    with pytest.raises(ParameterError, match="n_periods"):
        shoot(model, 1.0, n_periods=0)
    with pytest.raises(ParameterError, match="method"):
        ShootingOptions(method="exact")
    with pytest.raises(ParameterError, match="tol"):
        ShootingOptions(tol=1.0)
    with pytest.raises(ParameterError, match="omega"):
        period_map(model, None, np.zeros(4))
    rt = model.runtime(1.0)
    with pytest.raises(ParameterError, match="PWAModel"):
        period_map(rt, 2.0, np.zeros(4))


def test_shooting_a_sliding_filippov_orbit():
    """Fig. 2 case: the discontinuous ROM's periodic orbit slides once per period; shooting uses the
    Filippov flow map with its exact Jacobian and converges to the orbit a long simulation reaches."""
    from pwlreduce.engine import simulate
    from pwlreduce.models import bilinear_damping
    from pwlreduce.periodic import shoot
    from pwlreduce.reduction import reduce

    rom = reduce(bilinear_damping(eps=0.01, c_plus=0.01, c_minus=1.8), "discontinuous")
    om = 0.94
    orbit = shoot(rom, om)
    assert orbit.residual < 1e-10
    rt = rom.runtime(om)
    T = rt.period
    long_run = simulate(rt, (0.0, 400 * T), np.zeros(2), t_eval=np.array([400 * T]))
    np.testing.assert_allclose(orbit.z0, long_run.z_end, atol=1e-9)
    one = simulate(rt, (0.0, T), orbit.z0, n_samples=10)
    assert len(one.sliding_intervals) == 1
    assert orbit.stable and np.max(np.abs(orbit.multipliers)) < 1
