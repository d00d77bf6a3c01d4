"""The one entry point :func:`simulate`."""

from __future__ import annotations

import dataclasses

import numpy as np

from ..errors import ParameterError
from ._common import check_max_events, check_t_eval, check_t_span, check_z0, resolve_model
from .exact import ExactRun, dense_states, run_exact
from .filippov import filippov_trajectory
from .reference import ReferenceRun, run_reference
from .result import Trajectory
from .strategies import METHODS, Exact, Scipy

__all__ = ["simulate"]


def _strategy(method, options) -> Exact | Scipy:
    if isinstance(method, str):
        cls = METHODS.get(method.lower())
        if cls is None:
            raise ParameterError(
                f"simulate: 'method' must be one of {', '.join(METHODS)} or a strategy object, got {method!r}"
            )
        try:
            return cls(**options)
        except TypeError as exc:
            fields = ", ".join(f.name for f in dataclasses.fields(cls))
            raise ParameterError(
                f"simulate: bad option for method={method!r} ({exc}); its options are: {fields}"
            ) from None
    if isinstance(method, (Exact, Scipy)):
        if options:
            try:
                return dataclasses.replace(method, **options)
            except TypeError as exc:
                raise ParameterError(f"simulate: bad option for {type(method).__name__} ({exc})") from None
        return method
    raise ParameterError(
        f"simulate: 'method' must be 'exact', 'scipy', Exact(...) or Scipy(...), got {type(method).__name__}"
    )


def simulate(
    model,
    t_span,
    z0=None,
    *,
    omega: float | None = None,
    t_eval=None,
    n_samples: int = 2000,
    method="exact",
    max_events: int = 100_000,
    sliding: str = "filippov",
    **options,
) -> Trajectory:
    """Simulate a full or reduced model under its periodic forcing.

    Parameters
    ----------
    model : PWAModel or object with ``runtime(omega) -> PWAModel``
        The full model, a reduced model (critical, min/max-matched, or discontinuous: Filippov
        sliding, see ``sliding``), or its runtime form.
    t_span : (float, float)
        (t0, t1) with t1 > t0; t is absolute time in φ(t) (forcing phase 0 at t = 0).
    z0 : array_like, shape (n,), optional
        Initial model state; zeros (rest) by default.
    omega : float, optional
        Forcing frequency Ω; required unless ``model`` is a PWAModel.
    t_eval : array_like, shape (n_t,), optional
        Sorted sample times inside ``t_span``; by default ``n_samples`` equally spaced points
        including both ends.
    n_samples : int
    method : {"exact", "scipy"} or Exact or Scipy
        ``"exact"``: closed-form propagation with certified event location (:class:`Exact`);
        ``"scipy"``: solve_ivp with events, for cross-checks (:class:`Scipy`).
    max_events : int
        Raise :class:`~pwlreduce.errors.TooManyEventsError` beyond this many events (chattering).
    sliding : {"filippov", "stop"}
        For a model with jump surfaces (``PWAModel.jumps``, the discontinuous ROM): ``"filippov"``
        follows sliding motions (:mod:`pwlreduce.engine.filippov`; the result carries
        ``sliding_intervals``); ``"stop"`` stops at the first sliding onset with status 1.
        Ignored for continuous models.
    **options
        Options of the method's strategy, e.g. ``method="scipy", rtol=1e-12``.

    Returns
    -------
    Trajectory

    Raises
    ------
    TimeSpanError
        Reversed, empty or non-finite ``t_span``; ``t_eval`` outside it or unsorted.
    InitialStateError
        ``z0`` of the wrong shape or with non-finite entries.
    TooManyEventsError
        More than ``max_events`` events.
    """
    strategy = _strategy(method, options)
    rt = resolve_model(model, omega)
    t0, t1 = check_t_span(t_span)
    z = check_z0(z0, rt.n_states, rt.state_names)
    te = check_t_eval(t_eval, t0, t1, n_samples)
    max_events = check_max_events(max_events)
    if sliding not in ("filippov", "stop"):
        raise ParameterError(f"simulate: 'sliding' must be 'filippov' or 'stop', got {sliding!r}")
    if isinstance(strategy, Scipy) and not strategy.restart_at_events:
        raise ParameterError(
            "simulate: Scipy(restart_at_events=False) locates no events (it is for sweeps); use restart_at_events=True"
        )
    if sliding == "filippov" and not rt.continuous:
        return filippov_trajectory(rt, t0, t1, z, te, strategy, max_events)
    run: ExactRun | ReferenceRun
    if isinstance(strategy, Exact):
        run = run_exact(rt, t0, t1, z, strategy, max_events, want_jac=False, record=True)
        ts, zs, rs = dense_states(rt, run, te)
    else:
        run = run_reference(rt, t0, t1, z, strategy, t_eval=te, max_events=max_events, who="simulate (scipy backend)")
        assert run.t is not None and run.z is not None and run.region is not None  # t_eval given: sampled
        ts, zs, rs = run.t, run.z, run.region
    ph = rt.phi(ts).reshape(len(ts), rt.n_basis)
    if len(ts):
        y = rt.lift_in(rs, zs, ph)
    else:
        y = np.zeros((0, len(rt.output_names)))
    return Trajectory.from_run(rt, run, (ts, zs, rs, y), strategy.name)
