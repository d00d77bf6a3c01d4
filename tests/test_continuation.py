"""Continuation of periodic orbits in Ω: branches, stability, special points, agreement with sweeps."""

import numpy as np
import pytest
import scipy.linalg as sla
from systems import quarter_car_blocks
from test_periodic import linear_system

from pwlreduce import CPWLSystem, Forcing, ParameterError
from pwlreduce.branches import ContinuationOptions, ContinuationResult, continuation
from pwlreduce.frc import SweepOptions, parse_grid, sweep, write_frc
from pwlreduce.models import bilinear_stiffness
from pwlreduce.periodic import shoot
from pwlreduce.reduction import build_model


@pytest.fixture(scope="module")
def stiffness_full():
    """Fig. 11 model (ε = 0.01, Eq. 59), continued over the paper's range and a little beyond."""
    model = build_model(bilinear_stiffness(), "full")
    grid = parse_grid("0.4:2.65:0.01")
    return model, grid, continuation(model, (0.4, 2.65), grid=grid, progress=False)


def grid_row(res, omega, branch=0):
    rows = [i for i in res.rows(branch=branch, on_grid=True) if abs(res.omega[i] - omega) < 1e-12]
    assert len(rows) == 1, (omega, rows)
    return rows[0]


def test_linear_branch_is_the_frequency_response():
    model = build_model(linear_system(1), "full")
    grid = parse_grid("0.5:2:0.25")
    res = continuation(model, (0.5, 2.0), grid=grid, progress=False)
    assert res.special_points == [] and np.all(res.stable) and np.all(res.period == 1)
    assert set(res.omega[res.on_grid].round(12)) == set(grid)
    for i in range(len(res)):
        rt = model.runtime(res.omega[i])
        V = sla.solve_sylvester(rt.M[0], -rt.Lambda, -rt.N[0])  # periodic particular solution
        amp = np.hypot(V[:, 1], V[:, 2])
        np.testing.assert_allclose(res.maxima[i], V[:, 0] + amp, rtol=1e-9, atol=1e-12)
        np.testing.assert_allclose(res.z0[i], V @ rt.phi(0.0), rtol=1e-9, atol=1e-12)


def test_continuation_agrees_with_converged_sweeps(stiffness_full):
    """Stable period-1 branch vs sweeps long enough to converge (|μ|^periods below 1e-12).

    With the paper's 60 periods the sweep is converged only to about max|μ|^60 (up to 1e-4 at
    Ω ≈ 2, where |μ| ≈ 0.86): the comparison is made with sweeps that are converged.
    """
    model, _, res = stiffness_full
    om = np.array([0.5, 0.9, 1.3, 1.8])
    sw = sweep(model, om, SweepOptions(periods=250, record=2), progress=False)
    for j, w in enumerate(om):
        i = grid_row(res, w)
        assert res.stable[i] and res.period[i] == 1 == sw.period[j]
        np.testing.assert_allclose(res.maxima[i], sw.maxima[j], rtol=1e-8)
        np.testing.assert_allclose(res.minima[i], sw.minima[j], rtol=1e-8)


def test_period_doubling_and_the_subharmonic_branch(stiffness_full):
    """Sect. 5: a period-2 subharmonic resonance near Ω = 2.31, whose onset the paper's ROMs put near 2.11."""
    model, _, res = stiffness_full
    pds = res.special("pd", branch=0)
    assert len(pds) == 2
    onset, end = sorted(p.omega for p in pds)
    assert abs(onset - 2.11) < 0.05 and 2.5 < end < 2.65
    for p in pds:  # a multiplier at −1 there
        assert np.min(np.abs(p.multipliers + 1)) < 1e-6
    child = [b for b in res.branches if b.parent == 0]
    assert len(child) == 1 and child[0].n_periods == 2  # both doublings bound one period-2 branch
    rows = res.rows(branch=child[0].id)
    assert np.all(res.period[rows[1:-1]] == 2) and np.all(res.stable[rows[1:-1]])
    peak = res.omega[rows][np.argmax(res.maxima[rows, 0])]
    assert abs(peak - 2.31) < 0.05
    bp = res.special("bp", branch=child[0].id)
    assert len(bp) == 1 and abs(bp[0].omega - end) < 1e-6  # it ends at the second doubling
    # the period-1 orbit between the doublings is unstable, outside stable
    b0 = res.rows(branch=0)
    w = res.omega[b0]
    inside = (w > onset + 1e-6) & (w < end - 1e-6)
    outside = (w < onset - 1e-6) | (w > end + 1e-6)
    assert not np.any(res.stable[b0][inside]) and np.all(res.stable[b0][outside])


def test_period_two_branch_agrees_with_a_converged_sweep(stiffness_full):
    model, _, res = stiffness_full
    z = sweep(model, [2.2, 2.3], SweepOptions(periods=300, record=4), progress=False)
    assert z.period.tolist() == [2, 2]
    for j, w in enumerate([2.2, 2.3]):
        i = grid_row(res, w, branch=1)
        np.testing.assert_allclose(res.maxima[i], z.maxima[j], rtol=1e-8)


def test_grazing_points_change_the_switching_sequence(stiffness_full):
    model, _, res = stiffness_full
    graz = res.special("grazing", branch=0)
    assert len(graz) >= 2  # near the superharmonic resonance the orbit grazes x1 = 0
    for g in graz:
        sig = []
        for d in (-2e-4, 2e-4):
            o = shoot(model, g.omega + d, g.z0)
            sig.append(o.crossings.sum())
        assert sig[0] != sig[1]


def test_folds_and_hysteresis_of_a_preloaded_oscillator():
    """A constant load breaks the homogeneity of the bilinear oscillator: a softening resonance with folds."""
    base = bilinear_stiffness(c=0.03)
    coef = np.array(base.forcing.coef)
    coef[0, 0, 1, 0] -= 6.0
    sysm = CPWLSystem(base.n_slow, base.K_plus, base.K_minus, Forcing(coef), base.normal, base.eps, base.state_names)
    model = build_model(sysm, "max")
    res = continuation(model, (1.1, 1.35), progress=False)
    folds = res.special("fold")
    assert len(folds) == 2
    for f in folds:  # a multiplier through +1 at a fold
        assert np.min(np.abs(f.multipliers - 1)) < 1e-4
    lo, hi = sorted(f.omega for f in folds)
    i_lo, i_hi = sorted(f.index for f in folds)
    mid = np.arange(i_lo + 1, i_hi)
    assert mid.size and not np.any(res.stable[mid])  # the middle branch is unstable
    assert np.all(res.stable[:i_lo]) and np.all(res.stable[i_hi + 1 :])
    assert np.all((res.omega[mid] > lo - 1e-9) & (res.omega[mid] < hi + 1e-9))


def test_result_is_columns_dataset_and_seed(stiffness_full, tmp_path):
    model, grid, res = stiffness_full
    assert isinstance(res, ContinuationResult)
    P = len(res)
    assert res.maxima.shape == (P, 4) and res.multipliers.shape == (P, 4) and res.branch.shape == (P,)
    ds = res.to_dataset()
    assert ds["maxima"].dims == ("omega", "output") and ds["stable"].dtype == bool
    assert ds["z0"].dims == ("omega", "state") and list(ds["state"].values) == list(res.state_names)
    assert list(ds["output"].values) == list(res.output_names) and "component" not in ds.dims
    assert str(ds["variant"].values) == "full" and "variant" not in ds.attrs
    assert list(ds["special_kind"].values).count("pd") == 2
    write_frc(res, tmp_path / "c.nc")
    assert (tmp_path / "c.nc").stat().st_size > 0
    # seed a new run from a row of this one
    i = grid_row(res, 1.5)
    again = continuation(model, (1.5, 1.6), **res.seed(int(i)), progress=False)
    np.testing.assert_allclose(again.z0[0], res.z0[i], rtol=1e-9, atol=1e-12)


def test_convergent_system_has_one_stable_branch():
    # bilinear damping, Sect. 4.2: a common Lyapunov function, so no bifurcation at all
    model = build_model(quarter_car_blocks(eps=0.1), "full")
    res = continuation(model, (0.5, 1.5), grid=parse_grid("0.5:1.5:0.1"), progress=False)
    assert len(res.branches) == 1 and np.all(res.stable)
    assert not [s for s in res.special_points if s.kind != "grazing"]
    sw = sweep(model, [0.9, 1.1], SweepOptions(periods=300, record=2), progress=False)
    for j, w in enumerate([0.9, 1.1]):
        np.testing.assert_allclose(res.maxima[grid_row(res, w)], sw.maxima[j], rtol=1e-8)


def test_options_and_arguments_are_validated():
    for kw in (
        dict(ds=0.0),
        dict(ds=1.0, ds_max=0.5),
        dict(theta=1.0),
        dict(max_steps=0),
        dict(tol=0.1),
        dict(max_period=0),
    ):
        with pytest.raises(ParameterError):
            ContinuationOptions(**kw)
    model = build_model(bilinear_stiffness(), "max")
    with pytest.raises(ParameterError, match="omega_span"):
        continuation(model, (2.0, 1.0), progress=False)


def _fake_point(mu_pair, tangent_omega=1.0, crossings=((1, 1),)):
    """A continuation point whose monodromy has the multipliers ``mu_pair`` (and 0.1)."""
    from pwlreduce.branches import _Point
    from pwlreduce.periodic import PeriodicOrbit

    a, b = mu_pair
    if isinstance(a, complex):  # rotation-scaling block with eigenvalues a, conj(a)
        blk = np.array([[a.real, -a.imag], [a.imag, a.real]])
    else:
        blk = np.diag([a, b])
    Phi = sla.block_diag(blk, [[0.1]])
    mu = np.linalg.eigvals(Phi)
    orb = PeriodicOrbit(
        1.0,
        1,
        np.zeros(3),
        Phi,
        mu,
        bool(np.all(np.abs(mu) < 1)),
        0.0,
        0,
        np.zeros(3),
        np.zeros(3),
        1,
        np.array(crossings),
        np.zeros((2, 3)),
    )
    t = np.array([0.0, 0.0, 0.0, tangent_omega])
    return _Point(np.zeros(3), 1.0, orb, t, 0.0, False)


def test_test_functions_classify_the_bifurcations():
    from pwlreduce._util import ProgressBar
    from pwlreduce.branches import _Continuer

    c = _Continuer(None, 0.5, 2.0, None, ContinuationOptions(), ProgressBar(None, "", enabled=False))
    r = 0.95
    cases = [
        ((r * np.exp(0.7j), 0), (1.05 * np.exp(0.7j), 0), {}, "ns"),
        ((-0.9, 0.5), (-1.1, 0.5), {}, "pd"),
        ((0.9, 0.5), (1.1, 0.5), dict(tangent_omega=-1.0), "fold"),
        ((0.9, 0.5), (1.1, 0.5), {}, "bp"),
        ((0.5, 0.2), (0.5, 0.2), dict(crossings=((2, 2),)), "grazing"),
        ((0.5, 0.2), (0.5, 0.2), {}, None),
        ((0.9, 0.99), (complex(0.9, 0.1), 0), {}, None),  # real pair → complex pair inside: nothing
    ]
    for mu_a, mu_b, kw_b, expected in cases:
        a, b = _fake_point(mu_a), _fake_point(mu_b, **kw_b)
        kinds, _ = c.changes(a, b)
        assert kinds == ([expected] if expected else []), (mu_a, mu_b, kinds)


def _omega_fd(model, z, om, k, h=1e-4):
    """4th-order central difference of z(kT) in Ω at fixed z."""
    from pwlreduce.periodic import PeriodMap

    def end(o):
        return PeriodMap(model.runtime(o)).run(z, k).z_end

    return (8 * (end(om + h) - end(om - h)) - (end(om + 2 * h) - end(om - 2 * h))) / (12 * h)


@pytest.mark.parametrize("variant", ["full", "critical", "discontinuous", "min", "max", "far-field", ("min", "max")])
def test_closed_form_omega_derivative_matches_a_central_difference(variant):
    """∂z(kT)/∂Ω from the period map's run against a 4th-order central difference: the full
    models and the paper's ROMs (their M_r do not depend on Ω; N_r(Ω) is polynomial; the
    discontinuous ROM's crossings of its jump surface take the saltation)."""
    from pwlreduce.branches._sensitivity import omega_family, period_map_omega_derivative
    from pwlreduce.models import bilinear_damping
    from pwlreduce.periodic import PeriodMap

    for system in (bilinear_stiffness(), bilinear_damping()):
        model = build_model(system, variant)
        derivs = omega_family(model)
        assert derivs is not None
        for om, k in ((0.6, 1), (1.3, 1), (2.3, 2)):
            rt = model.runtime(om)
            z = shoot(model, om).z0 + 0.01
            run = PeriodMap(rt).run(z, k).run
            assert np.any(run.raw_events[5] != run.raw_events[6])  # (it crosses)
            w = period_map_omega_derivative(rt, run, derivs(om))
            fd = _omega_fd(model, z, om, k)
            np.testing.assert_allclose(w, fd, rtol=0, atol=1e-8 * np.max(np.abs(fd)))


def test_closed_form_omega_derivative_at_jump_surfaces_that_move_with_omega():
    """The discontinuous ROM of the quarter car with a bump stop (issue 21's file): its jump
    surfaces lie on forced slow manifolds, so S_phi depends on Ω and the crossings' time
    derivatives take ∂S_phi/∂Ω φ + t S_phi Λ φ; without that term the derivative is off by 1e-4
    to 1e-3 relative (checked here, so that the comparison can tell)."""
    from pwlreduce.branches._sensitivity import omega_family, period_map_omega_derivative
    from pwlreduce.examples import example_path
    from pwlreduce.models.catalog import load
    from pwlreduce.periodic import PeriodMap

    model = build_model(load(system_file=example_path("quarter_car_bump.toml"), symbolic=False).system, "discontinuous")
    derivs = omega_family(model)
    assert derivs is not None
    for om in (0.7, 1.2):
        rt = model.runtime(om)
        z = shoot(model, om).z0 + 0.01
        run = PeriodMap(rt).run(z, 1).run
        dN, dS_phi = derivs(om)
        s_ev, rb, ra = run.raw_events[2], run.raw_events[5], run.raw_events[6]
        crossed = set(s_ev[rb != ra].tolist())
        assert any(rt.jumps[j] and np.abs(dS_phi[j]).max() > 0 for j in crossed)
        fd = _omega_fd(model, z, om, 1)
        w = period_map_omega_derivative(rt, run, (dN, dS_phi))
        np.testing.assert_allclose(w, fd, rtol=0, atol=1e-8 * np.max(np.abs(fd)))
        without = period_map_omega_derivative(rt, run, (dN, np.zeros_like(dS_phi)))
        assert np.max(np.abs(without - fd)) > 1e-5 * np.max(np.abs(fd))


@pytest.mark.parametrize(
    ("factory", "variant", "order"),
    [("clearance", "min", 2), ("clearance", "auto", 1), ("half_car", "auto", 1), ("full_car", "min", 1)],
)
def test_closed_form_omega_derivative_of_roms_of_several_elements(factory, variant, order):
    """A tabled lattice ROM of two elements (the clearance, order 2), the bridged ROMs (``auto``:
    regions built on first entry) and a keyed lattice (the full car's ``min``, 4 elements) have the
    closed form too: each region's N(Ω) = G_r Y(Ω) with G_r shared by every Ω, so ∂N/∂Ω = G_r
    Y'(Ω) for every region met so far."""
    from pwlreduce import models
    from pwlreduce.branches._sensitivity import omega_family, period_map_omega_derivative
    from pwlreduce.periodic import PeriodMap

    model = build_model(getattr(models, factory)(), variant, order)
    derivs = omega_family(model)
    assert derivs is not None
    for om in (1.1, 3.0):
        rt = model.runtime(om)
        z = shoot(model, om).z0 + 0.01
        w = period_map_omega_derivative(rt, PeriodMap(rt).run(z, 1).run, derivs(om))
        fd = _omega_fd(model, z, om, 1)
        assert w is not None
        np.testing.assert_allclose(w, fd, rtol=0, atol=1e-8 * np.max(np.abs(fd)))


def test_closed_form_omega_derivative_where_there_is_none():
    """The ROMs on the exact manifolds (not polynomial in Ω) keep the finite difference, and so
    does a sliding run of a discontinuous ROM (the README's sliding example: its period map's run
    is the Filippov driver's); a run whose events include a sliding onset is refused by the
    closed form itself."""
    from pwlreduce.branches._sensitivity import omega_family
    from pwlreduce.engine import _kernels as K
    from pwlreduce.engine._regions import omega_sensitivity
    from pwlreduce.models import bilinear_damping
    from pwlreduce.models.catalog import load
    from pwlreduce.periodic import PeriodMap

    assert omega_family(build_model(bilinear_stiffness(), "max", "exact")) is None
    damp = load("bilinear-damping", values={"c_plus": 0.01, "c_minus": 1.8}, eps=0.01, symbolic=False).system
    disc = build_model(damp, "discontinuous", 1)
    assert omega_family(disc) is not None
    rt = disc.runtime(0.94)
    run = PeriodMap(rt).run(np.zeros(2), 30).run
    assert not hasattr(run, "raw_events")  # (a Filippov run: the continuation differences)
    disc = build_model(bilinear_damping(), "discontinuous")
    derivs = omega_family(disc)
    rt = disc.runtime(1.3)
    run = PeriodMap(rt).run(shoot(disc, 1.3).z0, 1).run
    assert omega_sensitivity(rt, run.data, run, *derivs(1.3)) is not None
    kinds = np.full(len(run.raw_events[0]), K.KIND_SLIDING)
    fake = type(run)(**{**run.__dict__, "raw_events": (*run.raw_events[:3], kinds, *run.raw_events[4:])})
    assert omega_sensitivity(rt, fake.data, fake, *derivs(1.3)) is None


@pytest.mark.parametrize(
    ("factory", "variant", "span", "step"),
    [("bilinear_stiffness", "discontinuous", (0.5, 2.0), 0.05), ("clearance", "auto", (0.6, 1.6), 0.05)],
)
def test_continuation_with_the_closed_form_is_that_of_the_finite_difference(monkeypatch, factory, variant, span, step):
    """The closed-form ∂F/∂Ω of a discontinuous ROM (saltations at its jump surface) and of a
    bridged ROM of two elements changes the continuation's work, not its results: the branch's
    solutions at the grid frequencies equal those of the forward-difference continuation
    (omega_family disabled) to the Newton tolerance, with fewer period-map evaluations."""
    from pwlreduce import models
    from pwlreduce.branches import _continuer

    model = build_model(getattr(models, factory)(), variant)
    grid = parse_grid(f"{span[0]}:{span[1]}:{step}")
    closed = continuation(model, span, grid=grid, progress=False)
    monkeypatch.setattr(_continuer, "omega_family", lambda model: None)
    fd = continuation(build_model(getattr(models, factory)(), variant), span, grid=grid, progress=False)
    a, b = closed.rows(branch=0, on_grid=True), fd.rows(branch=0, on_grid=True)
    assert len(a) == len(b) == len(grid)
    np.testing.assert_allclose(closed.omega[a], fd.omega[b], rtol=0, atol=1e-12)
    za, zb = np.asarray(closed.z0)[a], np.asarray(fd.z0)[b]
    np.testing.assert_allclose(za, zb, rtol=0, atol=1e-9 * np.abs(zb).max())
    assert [p.kind for p in closed.special_points] == [p.kind for p in fd.special_points]
    assert closed.attrs["n_flows"] < fd.attrs["n_flows"]
