"""Helpers shared by the simulation backends: argument guards, the side of each surface at the
start, and the conversion of raw event buffers into :class:`~.result.Event` objects."""

from __future__ import annotations

import math

import numpy as np

from ..errors import InitialStateError, ParameterError, TimeSpanError
from ..runtime.form import PWAModel
from ..system.forcing import basis_at as phi_at  # φ(t) at one time
from ._regions import compiled, sides_at_0
from .result import EVENT_KINDS, Event

_EPS = np.finfo(float).eps
_PLUS, _MINUS = np.ones(1, np.int64), -np.ones(1, np.int64)


def resolve_model(model, omega) -> PWAModel:
    """The runtime form of ``model`` (a PWAModel, or anything with ``runtime(omega)``)."""
    if isinstance(model, PWAModel):
        if omega is not None and not math.isclose(float(omega), model.omega, rel_tol=1e-15, abs_tol=0.0):
            raise ParameterError(
                f"simulate: 'omega' = {omega!r} differs from the PWAModel's omega = {model.omega!r}; "
                "leave omega out for a PWAModel, or build the runtime model at the frequency you want"
            )
        return model
    if not hasattr(model, "runtime"):
        raise ParameterError(
            f"simulate: 'model' must be a PWAModel or have a method runtime(omega), got {type(model).__name__}"
        )
    if omega is None:
        raise ParameterError(
            f"simulate: 'omega' is required for a {type(model).__name__} (it builds its runtime form at one "
            "forcing frequency): pass omega=…"
        )
    rt = model.runtime(omega)
    if not isinstance(rt, PWAModel):
        raise ParameterError(f"simulate: {type(model).__name__}.runtime(omega) must return a PWAModel")
    return rt


def check_t_span(t_span, who: str = "simulate") -> tuple[float, float]:
    """(t0, t1) with t0 < t1 finite; raises TimeSpanError otherwise."""
    try:
        t0, t1 = (float(v) for v in t_span)
    except (TypeError, ValueError):
        raise TimeSpanError(f"{who}: 't_span' must be a pair (t0, t1) of numbers, got {t_span!r}") from None
    if not (math.isfinite(t0) and math.isfinite(t1)):
        raise TimeSpanError(f"{who}: 't_span' must be finite, got ({t0!r}, {t1!r})")
    if t1 < t0:
        raise TimeSpanError(
            f"{who}: 't_span' = ({t0!r}, {t1!r}) is reversed: give t_span = (t0, t1) with t1 > t0 "
            "(the simulators integrate forward in time)"
        )
    if t1 == t0:
        raise TimeSpanError(f"{who}: 't_span' = ({t0!r}, {t1!r}) is empty: give t_span = (t0, t1) with t1 > t0")
    return t0, t1


def check_z0(z0, n: int, state_names=(), who: str = "simulate") -> np.ndarray:
    """Initial state as a new float array of shape (n,); zeros for None."""
    if z0 is None:
        return np.zeros(n)
    try:
        z = np.array(z0, dtype=float)
    except (TypeError, ValueError):
        raise InitialStateError(f"{who}: 'z0' must be an array of {n} numbers, got {z0!r}") from None
    if z.shape != (n,):
        names = f" ({', '.join(state_names)})" if state_names else ""
        raise InitialStateError(
            f"{who}: 'z0' must have shape ({n},), one entry per model state{names}, got shape {z.shape}"
        )
    if not np.all(np.isfinite(z)):
        bad = [str(state_names[i]) if i < len(state_names) else str(i) for i in np.flatnonzero(~np.isfinite(z))]
        raise InitialStateError(f"{who}: 'z0' has NaN or infinite entries ({', '.join(bad)}); give finite values")
    return z


def check_t_eval(t_eval, t0: float, t1: float, n_samples: int) -> np.ndarray:
    """The sample grid: t_eval (sorted, inside t_span) or n_samples points from t0 to t1."""
    if t_eval is None:
        if not isinstance(n_samples, (int, np.integer)) or n_samples < 2:
            raise ParameterError(f"simulate: 'n_samples' must be an integer ≥ 2, got {n_samples!r}")
        te = np.linspace(t0, t1, int(n_samples))
        te[-1] = t1
        return te
    try:
        te = np.array(t_eval, dtype=float).reshape(-1)
    except (TypeError, ValueError):
        raise TimeSpanError(f"simulate: 't_eval' must be an array of times, got {t_eval!r}") from None
    if not np.all(np.isfinite(te)):
        raise TimeSpanError("simulate: 't_eval' has NaN or infinite entries")
    if te.size and (np.any(np.diff(te) < 0)):
        raise TimeSpanError("simulate: 't_eval' must be sorted in increasing order")
    if te.size and (te[0] < t0 or te[-1] > t1):
        raise TimeSpanError(
            f"simulate: 't_eval' must lie inside t_span = ({t0!r}, {t1!r}), got [{te[0]!r}, {te[-1]!r}]"
        )
    return te


def check_max_events(max_events) -> int:
    if not isinstance(max_events, (int, np.integer)) or isinstance(max_events, bool) or max_events < 1:
        raise ParameterError(f"simulate: 'max_events' must be an integer ≥ 1, got {max_events!r}")
    return int(max_events)


def pattern_of(sigma: np.ndarray) -> int:
    return int(sum(1 << j for j, s in enumerate(sigma) if s > 0))


def _departure_sign(rt: PWAModel, r: int, j: int, Z0: np.ndarray) -> int:
    """Sign of the first non-vanishing time derivative of s_j at Z0 = (z, φ) under region r."""
    V, AV = compiled(rt, ("departure", int(r), int(j)), lambda: _derivative_rows(rt, int(r), int(j)))
    aZ0 = np.abs(Z0)
    for k in range(V.shape[0]):
        d = float(V[k] @ Z0)
        if abs(d) > 64 * _EPS * float(AV[k] @ aZ0):
            return 1 if d > 0 else -1
    return 0


def _derivative_rows(rt: PWAModel, r: int, j: int) -> tuple[np.ndarray, np.ndarray]:
    """The rows v_k = (S_z,j, S_phi,j) G_r^k, k = 1..n + nb, of the time derivatives of s_j under
    region r's autonomous form G_r (:meth:`PWAModel.augmented`), and their moduli."""
    G = compiled(rt, ("augmented", r), lambda: rt.augmented(r))
    v = np.concatenate([rt.S_z[j], rt.S_phi[j]])
    rows = []
    for _ in range(G.shape[0]):
        v = v @ G
        rows.append(v)
    V = np.array(rows)
    return V, np.abs(V)


#: starts from rest whose sides are kept per model (a start from rest is the common case)
_MAX_REST_SIDES = 8


def initial_sides(rt: PWAModel, t0: float, z0: np.ndarray, noise_rtol: float):
    """Side σ_j ∈ {+1, −1} of every surface at the start, and a jump surface with sliding there.

    A surface the start lies on (within the round-off band) gets the side the trajectory moves
    into: the sign of the first non-vanishing derivative of s_j (under the field of the region
    that side selects).  On a jump surface whose two fields point towards each other the motion
    is a sliding one from the start: its index is returned (else None).  The answer for a start
    from rest (z0 = 0) is cached per model, t0 and ``noise_rtol``.
    """
    if np.count_nonzero(z0):  # (not at rest; count_nonzero: the cheapest any on small arrays)
        return _initial_sides(rt, t0, z0, noise_rtol)
    rest: dict = compiled(rt, ("sides-at-rest",), dict)
    key = (float(t0), float(noise_rtol))
    got = rest.get(key)
    if got is None:
        if len(rest) >= _MAX_REST_SIDES:
            rest.clear()
        got = rest[key] = _initial_sides(rt, t0, z0, noise_rtol)
    return got[0].copy(), got[1]


def _surface_terms(rt: PWAModel, t0: float) -> tuple:
    """(|S_z|, φ(t0), S_phi φ(t0), |S_phi| |φ(t0)|) of the surfaces at time t0."""
    phi = phi_at(t0, rt.omega, rt.n_harmonics)
    return np.abs(rt.S_z), phi, rt.S_phi @ phi, np.abs(rt.S_phi) @ np.abs(phi)


def _initial_sides(rt: PWAModel, t0: float, z0: np.ndarray, noise_rtol: float):
    m = rt.n_surfaces
    if m == 0:
        return np.ones(0, dtype=np.int64), None
    # |S_z|, and the forcing's terms S_phi φ(t0), |S_phi| |φ(t0)| (kept for t0 = 0, the start of
    # every period map: φ(0) does not depend on Ω)
    if t0 == 0.0:
        abs_Sz, phi, s_phi, b_phi = sides_at_0(rt, lambda: _surface_terms(rt, 0.0))
    else:
        abs_Sz, phi, s_phi, b_phi = _surface_terms(rt, t0)
    if m == 1:  # (one surface off its band: the common case, in scalars)
        s1 = float(rt.S_z[0] @ z0) + float(s_phi[0])
        if abs(s1) > noise_rtol * (float(abs_Sz[0] @ np.abs(z0)) + float(b_phi[0])):
            return (_MINUS if s1 < 0 else _PLUS).copy(), None
    s = rt.S_z @ z0 + s_phi
    sigma = np.where(s < 0, -1, 1).astype(np.int64, copy=False)
    on = np.abs(s) <= noise_rtol * (abs_Sz @ np.abs(z0) + b_phi)
    if not np.count_nonzero(on):
        return sigma, None
    on_surfaces: list[int] = np.flatnonzero(on).tolist()
    Z0 = np.concatenate([z0, phi])

    def ros(pattern: int) -> int:  # the region of one sign pattern
        return int(rt.region_of_pattern(pattern))

    for _ in range(3):
        changed = False
        for j in on_surfaces:
            if rt.jumps[j]:
                pat = pattern_of(sigma)
                d_plus = _departure_sign(rt, ros(pat | (1 << j)), j, Z0)
                d_minus = _departure_sign(rt, ros(pat & ~(1 << j)), j, Z0)
                if d_plus < 0 and d_minus > 0:
                    return sigma, int(j)
                new = -1 if (d_plus < 0 or (d_plus == 0 and d_minus < 0)) else 1
            else:
                d = _departure_sign(rt, ros(pattern_of(sigma)), j, Z0)
                new = d if d != 0 else 1
            if new != sigma[j]:
                sigma[j] = new
                changed = True
        if not changed:
            break
    return sigma, None


def make_events(rt: PWAModel, t, z, surf, kind, rb, ra) -> list[Event]:
    """Event objects from the kernel's buffers (``z`` rows become read-only views)."""
    names = rt.surface_names
    z = np.array(z)
    z.setflags(write=False)
    return [
        Event(ti, zi, si, names[si], EVENT_KINDS[ki], b, a)
        for ti, zi, si, ki, b, a in zip(t.tolist(), z, surf.tolist(), kind.tolist(), rb.tolist(), ra.tolist())
    ]


def sliding_message(t: float, rt: PWAModel, j: int) -> str:
    return (
        f"sliding onset at t={t:.12g} on surface {rt.surface_names[j]!r} (index {j}): the field on the other "
        "side points back into the surface; use the Filippov simulator"
    )


#: above this many switching events per forcing period (at the end of a run) the event budget is
#: taken as spent on chattering or a Zeno point, below it on a long run
CHATTER_EVENTS_PER_PERIOD = 1000.0


def too_many_events_message(who: str, max_events: int, t: float, omega: float, times, surface: str | None) -> str:
    """The message of a run stopped by its event budget.

    ``times`` (array-like, sorted) are the times of the events logged last (any number, possibly
    none) and ``surface`` the surface of the last one.  Their rate per forcing period 2π/Ω tells a
    long run with a normal switching rate from chattering or a Zeno point.
    """
    times = np.asarray(times, dtype=float)[-int(max(2, min(max_events, 1000))) :]
    where = (
        f" (the last on surface {surface!r} at t={float(times[-1]):.12g})" if surface is not None and len(times) else ""
    )
    head = f"{who}: more than max_events={max_events} switching events before t={t:.12g}{where}: "
    span = float(times[-1] - times[0]) if len(times) > 1 else 0.0
    rate = (len(times) - 1) / (span * omega / (2.0 * math.pi)) if span > 0.0 else math.inf
    if rate <= CHATTER_EVENTS_PER_PERIOD:
        return head + (
            f"the run is long for its event budget (the last {len(times)} events came at {rate:.3g} per forcing "
            "period, a normal switching rate); raise 'max_events' (command line: --max-events N) or shorten 't_span' "
            "(--t-end)"
        )
    return head + (
        "the trajectory chatters between regions or sliding motions (Zeno); raise 'max_events' (command line: "
        "--max-events N), shorten 't_span' (--t-end), "
        "or check the model near that surface"
    )
