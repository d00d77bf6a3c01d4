"""The exact simulator against the scipy backend (solve_ivp, rtol 1e-12): paper models and random
stable CPWL systems (hypothesis)."""

import warnings

import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st
from test_simulate_support import random_stable_cpwl

from pwlreduce.engine import Scipy, simulate
from pwlreduce.errors import SlowFastWarning

TIGHT = Scipy(method="DOP853", rtol=1e-12, atol=1e-14)


def _agree(tr, sc, tol=1e-8):
    scale = max(1.0, float(np.max(np.abs(tr.z))))
    assert tr.status == sc.status
    assert tr.t_end == pytest.approx(sc.t_end, abs=1e-9)
    assert tr.z.shape == sc.z.shape
    assert np.max(np.abs(tr.z - sc.z)) < tol * scale
    assert np.max(np.abs(tr.y_full - sc.y_full)) < tol * max(1.0, float(np.max(np.abs(tr.y_full))))
    kinds = [e.kind for e in tr.events]
    assert kinds == [e.kind for e in sc.events]
    np.testing.assert_allclose([e.t for e in tr.events], [e.t for e in sc.events], atol=1e-8)


def _models():
    from pwlreduce.models import bilinear_damping, bilinear_stiffness
    from pwlreduce.reduction import full_model, reduce

    with warnings.catch_warnings():
        warnings.simplefilter("ignore", SlowFastWarning)
        stiff = bilinear_stiffness(eps=0.01)
        damp = bilinear_damping(eps=0.1)
    out = []
    for name, system in (("stiffness", stiff), ("damping", damp)):
        out.append((f"{name}-full", full_model(system)))
        for variant in ("critical", "min", "max", "discontinuous"):
            out.append((f"{name}-{variant}", reduce(system, variant)))
    return out


MODELS = _models()


@pytest.mark.parametrize("name, model", MODELS, ids=[m[0] for m in MODELS])
@pytest.mark.parametrize("omega", [0.94, 2.31])
def test_paper_models_agree_with_scipy(name, model, omega):
    rt = model.runtime(omega)
    z0 = 0.1 * np.ones(rt.n_states)
    tr = simulate(model, (0, 25), z0, omega=omega, n_samples=300, sliding="stop")
    sc = simulate(model, (0, 25), z0, omega=omega, n_samples=300, method=TIGHT, sliding="stop")
    _agree(tr, sc)
    assert tr.n_events > 0


def test_discontinuous_rom_stops_at_sliding_onset():
    from pwlreduce.models import bilinear_damping
    from pwlreduce.reduction import reduce

    rom = reduce(bilinear_damping(eps=0.01, c_plus=1.8, c_minus=0.01), "discontinuous")
    tr = simulate(rom, (0, 40), omega=0.94, n_samples=400, sliding="stop")
    sc = simulate(rom, (0, 40), omega=0.94, n_samples=400, method=TIGHT, sliding="stop")
    assert tr.status == 1
    assert "sliding onset" in tr.message and "Filippov" in tr.message
    assert tr.events[-1].kind == "sliding-start" and tr.events[-1].region_after == -1
    assert tr.t_end < 40 and tr.t[-1] <= tr.t_end
    _agree(tr, sc)
    # at the onset the two fields point towards each other across the surface
    rt = rom.runtime(0.94)
    e = tr.events[-1]
    j = e.surface
    ph = rt.phi(e.t)
    d = [rt.S_z[j] @ rt.field_in(r, e.t, e.z) + rt.S_phi[j] @ (rt.Lambda @ ph) for r in range(rt.n_regions)]
    assert d[0] * d[1] < 0
    assert abs(rt.switching_values(e.z, e.t)[j]) < 1e-10


def test_lsoda_default_backend_agrees_on_the_full_model():
    from pwlreduce.models import bilinear_stiffness
    from pwlreduce.reduction import full_model

    fm = full_model(bilinear_stiffness(eps=0.01))
    tr = simulate(fm, (0, 15), omega=1.0, n_samples=100)
    sc = simulate(fm, (0, 15), omega=1.0, n_samples=100, method="scipy", rtol=1e-12, atol=1e-14)
    _agree(tr, sc, tol=1e-8)


@settings(max_examples=40, deadline=None)
@given(
    seed=st.integers(0, 2**32 - 1),
    n=st.integers(1, 4),
    m=st.integers(1, 3),
    nh=st.integers(1, 2),
    omega=st.floats(0.3, 3.0),
)
def test_random_stable_cpwl_agree_with_scipy(seed, n, m, nh, omega):
    rng = np.random.default_rng(seed)
    rt = random_stable_cpwl(rng, n, m, nh, omega)
    assume(rt is not None)
    z0 = rng.normal(size=n)
    tr = simulate(rt, (0, 12), z0, n_samples=120)
    # every event lies on its surface
    for e in tr.events:
        s = rt.switching_values(e.z, e.t)[e.surface]
        assert abs(s) < 1e-10 * max(1.0, float(np.max(np.abs(e.z))))

    # scipy cannot see a tangential double crossing inside one of its steps: leave those out
    def ph_dot(e):
        return rt.S_z[e.surface] @ rt.field_in(e.region_before, e.t, e.z) + rt.S_phi[e.surface] @ (
            rt.Lambda @ rt.phi(e.t)
        )

    slopes = [abs(ph_dot(e)) / max(1.0, np.linalg.norm(e.z)) for e in tr.events if e.kind == "crossing"]
    assume(all(s > 1e-3 for s in slopes))
    assume(not any(e.kind == "grazing" for e in tr.events))
    # nor a pair of crossings inside one of its steps: its steps must be shorter than their gaps
    times = {j: np.array([e.t for e in tr.events if e.surface == j]) for j in range(m)}
    gaps = np.concatenate([np.diff(v) for v in times.values()] + [np.array([np.inf])])
    max_step = min(0.05, float(np.min(gaps)) / 5)
    assume(max_step > 1e-4)
    sc = simulate(rt, (0, 12), z0, n_samples=120, method=Scipy("DOP853", rtol=1e-12, atol=1e-14, max_step=max_step))
    _agree(tr, sc)
