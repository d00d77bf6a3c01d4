"""The entry point :func:`continuation`: the first orbit, the queue of branches (period-2k branches
started at period doublings) and the assembly of the
:class:`~pwlreduce.branches.ContinuationResult`."""

from __future__ import annotations

import warnings

import numpy as np

from .._util import interval, progress_bar, single_blas
from ..errors import ConvergenceError
from ..files.frc_file import model_attrs
from ..periodic import PeriodMap, ShootingOptions, shoot
from ._continuer import _Continuer, _Point
from .options import ContinuationOptions
from .result import BranchInfo, ContinuationResult, SpecialPoint

__all__ = ["continuation"]


def _initial_orbit(model, omega0, z0, k, options: ContinuationOptions):
    so = ShootingOptions(
        tol=options.tol,
        max_iter=max(options.max_newton, 30),
        warmup_periods=options.warmup_periods,
        method=options.method,
    )
    try:
        return shoot(model, omega0, z0, n_periods=k, options=so)
    except ConvergenceError:
        if z0 is not None:
            raise
        # a longer transient from rest
        pm = PeriodMap(model.runtime(omega0), options.method)
        z = pm.run(np.zeros(pm.n_states), 10 * max(options.warmup_periods, 10)).z_end
        return shoot(model, omega0, z, n_periods=k, options=so)


def continuation(
    model,
    omega_span,
    *,
    z0=None,
    omega0: float | None = None,
    n_periods: int = 1,
    grid=None,
    options: ContinuationOptions | None = None,
    progress: bool = True,
) -> ContinuationResult:
    """Continue periodic orbits of ``model`` in Ω over ``omega_span`` (pseudo-arclength).

    Parameters
    ----------
    model : FullModel or ReducedModel
        Anything with ``runtime(omega) -> PWAModel``.
    omega_span : (float, float)
        (Ω_lo, Ω_hi): branches are followed while Ω stays in this range.
    z0 : array_like, shape (n,), optional
        Initial guess of the first orbit's state at t = 0 (default: after
        ``options.warmup_periods`` periods from rest).
    omega0 : float, optional
        Where to start (default Ω_lo); the first branch is continued towards increasing Ω.
    n_periods : int
        k of the first branch.
    grid : array_like, optional
        Frequencies at which every branch is also solved exactly (``on_grid`` rows).
    options : ContinuationOptions, optional
    progress : bool
        Progress bar (only on a terminal).

    Returns
    -------
    ContinuationResult
        Branch 0 is the one started at ``omega0``; branches from period doublings follow.
    """
    options = options or ContinuationOptions()
    lo, hi = interval("continuation", "omega_span", omega_span)
    omega0 = lo if omega0 is None else float(omega0)
    k = int(n_periods)
    if grid is not None:
        grid = np.asarray(grid, dtype=float)
        grid = grid[(grid >= lo * (1 - 1e-12)) & (grid <= hi * (1 + 1e-12))]

    with single_blas(), progress_bar(hi - lo, "continuation", progress) as bar:
        cont = _Continuer(model, lo, hi, grid, options, bar)
        orb0 = _initial_orbit(model, omega0, z0, k, options)
        n = orb0.z0.size
        t_prev = np.zeros(n + 1)
        t_prev[-1] = 1.0
        first = cont.make_point(orb0.z0, omega0, k, t_prev, 0.0)
        branches = []  # (bid, k, parent, points, specials, reason)
        # work items: ("start", point, k, parent, half_ref, origin) or ("pd", special point, k, parent)
        queue: list[tuple] = [("start", first, k, None, None, None)]
        done_pd: list[float] = []  # Ω of period doublings whose period-2k branch is known
        bid = 0
        while queue:
            item = queue.pop(0)
            if item[0] == "pd":
                _, sp, kb, parent = item
                if any(abs(om - sp.omega) <= 1e-6 * max(1.0, sp.omega) for om in done_pd):
                    sp.info_end = True  # the period-2k branch from another period doubling ended here
                    continue
                child, v = cont.switch_pd(sp, kb)
                if child is None:
                    warnings.warn(
                        f"continuation: branch switching at the period doubling Ω = {sp.omega:.6g} failed",
                        RuntimeWarning,
                        stacklevel=2,
                    )
                    continue
                sp.child = bid
                done_pd.append(sp.omega)
                queue.insert(0, ("start", child, 2 * kb, parent, v, sp))
                continue
            _, start, kb, parent, half_ref, origin = item
            pts, sps, reason = cont.run_branch(start, kb, bid, options.max_steps, half_ref)
            if origin is not None:
                # the branch starts at the period doubling itself
                pts.insert(0, _Point(origin.z, origin.omega, origin.orbit, origin.tangent, 0.0, False, False))
            branches.append((bid, kb, parent, pts, sps, reason))
            if half_ref is not None and pts and pts[-1].special == "bp":
                done_pd.append(pts[-1].omega)
            if options.switch_period_doubling and 2 * kb <= options.max_period:
                queue.extend(("pd", sp, kb, bid) for sp in sps if sp.special == "pd")
            bid += 1

    return _assemble(branches, orb0, model, options, (lo, hi), cont)


def _grazing_info(model, p: _Point) -> dict:
    """``info`` of a located grazing (of an element's surface, or internal to a reduced model): the
    crossings per surface there, the surfaces whose number of crossings changes and their elements
    (``PWAModel.surface_elements``; None for an internal surface)."""
    rt = model.runtime(p.omega)
    grazed = [j for j in p.grazed if 0 <= j < rt.n_surfaces]
    elements = [rt.surface_elements[j] for j in grazed]
    return {
        "crossings": p.orbit.crossings.tolist(),
        "surfaces": [rt.surface_names[j] for j in grazed],
        "surface_indices": grazed,
        "elements": elements,
        # what a report names: the element(s) grazed (the surface names of an internal grazing)
        "element": "; ".join(dict.fromkeys(e for e in elements if e is not None)) or None,
    }


def _assemble(branches, orb0, model, options, span, cont) -> ContinuationResult:
    rows: list[tuple[int, _Point]] = []
    specials = []
    internal = []
    infos = []
    for bid, kb, parent, pts, sps, reason in branches:
        infos.append(BranchInfo(bid, kb, parent, reason, len(pts)))
        for p in pts:
            idx = len(rows)
            rows.append((bid, p))
            if p.special == "internal":  # a reduced model's internal surface: not a grazing of the system
                internal.append(
                    SpecialPoint("internal", p.omega, idx, bid, kb, p.z.copy(), p.orbit.multipliers.copy(),
                                 _grazing_info(model, p))
                )  # fmt: skip
                continue
            if p.special:
                info = {}
                if p.special == "grazing":
                    info = _grazing_info(model, p)
                if p.special == "pd":
                    if getattr(p, "child", None) is not None:
                        info["child"] = p.child  # the period-2k branch started here
                    if getattr(p, "info_end", False):
                        info["child_ends_here"] = True  # a period-2k branch from another doubling ends here
                specials.append(
                    SpecialPoint(p.special, p.omega, idx, bid, kb, p.z.copy(), p.orbit.multipliers.copy(), info)
                )
    no = len(orb0.output_names)
    n = orb0.z0.size
    P = len(rows)
    res = ContinuationResult(
        omega=np.array([p.omega for _, p in rows]),
        z0=np.array([p.z for _, p in rows]).reshape(P, n),
        maxima=np.array([p.orbit.maxima for _, p in rows]).reshape(P, no),
        minima=np.array([p.orbit.minima for _, p in rows]).reshape(P, no),
        period=np.array([p.orbit.least_period for _, p in rows], dtype=np.int64),
        stable=np.array([p.orbit.stable for _, p in rows], dtype=bool),
        multipliers=np.array([p.orbit.multipliers for _, p in rows]).reshape(P, n),
        branch=np.array([b for b, _ in rows], dtype=np.int64),
        on_grid=np.array([p.on_grid for _, p in rows], dtype=bool),
        arclength=np.array([p.s for _, p in rows]),
        special_points=specials,
        branches=infos,
        internal_points=internal,
        output_names=tuple(orb0.output_names),
        state_names=tuple(orb0.state_names),
        attrs={
            **model_attrs(model),
            "method": "continuation",
            "omega_lo": span[0],
            "omega_hi": span[1],
            "tol": options.tol,
            "n_flows": cont.prob.n_flows,
        },
    )
    return res
