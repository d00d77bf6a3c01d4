"""Checks of a slow–fast CPWL system and its reduced models (``pwlreduce check``).

:func:`check_system` takes any system (one element or several, a CPWLSystem in its hinge form) and
gathers, in one JSON-serialisable dict:

* **continuity** of the full model and of each reduced model (:data:`ROM_VARIANTS`), *measured*:
  the field and lift jumps across every switching surface of the runtime form at random points of
  the surface (:func:`field_jumps`).  The systems reject a discontinuous system at construction;
  the measurement checks the runtime form that simulations actually use.  The discontinuous ROM
  (Eq. 20) is expected to jump (order ε).  Proposition 1 (the critical manifold meets each
  element's surface continuously) is measured per element (:func:`critical_gaps`).
* **attractivity** of the critical manifold: the eigenvalues of every region's fast block at ε = 0
  (all real parts < 0; D± of the paper for one element), and the invariance residual of every
  region's slow manifold.
* **convergence**: the common-quadratic-Lyapunov-function LMI
  (:func:`~pwlreduce.reduction.convergence.check_convergence`) for the full model and each ROM.
* the composition ``auto`` takes per fast variable and, for one element, the paper's far-field
  choice of min or max.

Top-level keys read by users' scripts (keep them): ``continuous`` (bool, the full model),
``attracting`` (bool) and ``convergent`` (``{"feasible": bool, "margin": float}``, the full model;
``margin`` is the certified common convergence rate in 1/time, > 0 ⇔ convergent, see
:mod:`pwlreduce.reduction.convergence`).  The other keys are details.
"""

from __future__ import annotations

import warnings
from collections.abc import Sequence
from typing import Any

import numpy as np

from .._util import integer
from ..errors import NonFiniteError, ParameterError, PwlReduceError, WorkLimitError
from ..system.hinge import HingeSystem

__all__ = [
    "check_system",
    "check_report",
    "check_model",
    "critical_gaps",
    "field_jumps",
    "format_report",
    "ROM_VARIANTS",
    "REGION_KINDS",
    "regions_are",
    "JUMP_RTOL",
    "LMI_POLICIES",
    "LMI_AUTO_MAX",
]

#: the reduced models checked by default
ROM_VARIANTS = ("critical", "discontinuous", "min", "max", "far-field", "auto")

#: a relative field jump above this counts as a discontinuity (round-off is ~1e-15)
JUMP_RTOL = 1e-9


def field_jumps(rt, n_samples: int = 64, seed: int = 0, scale: float = 1.0) -> dict[str, Any]:
    """Measured jumps of a runtime model's vector field (and lift) across each switching surface.

    For each surface j, random (z, t) are projected onto s_j(z, t) = 0; the regions on the two sides
    are those of the sign pattern at the point with bit j set and cleared, and the jump is

        ‖f_{r1}(z, t) − f_{r0}(z, t)‖ / (max_r ‖M_r‖ ‖z‖ + ‖N_r‖ ‖φ(t)‖),

    a relative size of the field (0 up to round-off for a continuous model).  The same is measured
    for the lift z ↦ L_r z + K_r φ (the reconstructed full state).

    Parameters
    ----------
    rt : PWAModel
    n_samples : int
        Points per surface.
    seed : int
    scale : float
        Standard deviation of the random states before projection.

    Returns
    -------
    dict
        ``max_field_jump``, ``max_lift_jump`` (float) and ``surfaces`` ({surface name: {"field_jump",
        "lift_jump", "declared_jump"}}); surfaces that do not involve the state are skipped.
    """
    integer(None, "n_samples", n_samples, 1)
    rng = np.random.default_rng(seed)
    out: dict[str, Any] = {"max_field_jump": 0.0, "max_lift_jump": 0.0, "surfaces": {}}
    # the points first (the same random sequence, surface by surface), then the regions on the two
    # sides of every point in two lookups: a keyed model builds the regions it meets in one go
    rows: list[tuple[int, float, np.ndarray]] = []
    for j in range(rt.n_surfaces):
        sz = rt.S_z[j]
        if not np.any(sz):
            continue
        for _ in range(n_samples):
            t = rng.uniform(0.0, rt.period)
            ph = rt.phi(t)
            z = rng.normal(size=rt.n_states) * scale
            rows.append((j, t, z - (sz @ z + rt.S_phi[j] @ ph) / (sz @ sz) * sz))
    worst: dict[int, list[float]] = {j: [0.0, 0.0] for j, _, _ in rows}
    if rows:
        js = np.array([j for j, _, _ in rows], dtype=np.int64)
        ts = np.array([t for _, t, _ in rows])
        zs = np.array([z for _, _, z in rows]).reshape(len(rows), rt.n_states)
        phs = rt.phi(ts).reshape(len(rows), rt.n_basis)
        sides = (zs @ rt.S_z.T + phs @ rt.S_phi.T) >= 0
        at = np.arange(len(rows))
        sides[at, js] = True
        r1s = np.atleast_1d(rt.region_of_sides(sides)).astype(np.int64)
        sides[at, js] = False
        r0s = np.atleast_1d(rt.region_of_sides(sides)).astype(np.int64)
        # ‖M_r‖, ‖N_r‖, ‖L_r‖, ‖K_r‖ (spectral) of every region, one batched SVD each; then every
        # point's jump at once (a model of several elements has thousands of points)
        Mn, Nn, Ln, Kn = (np.linalg.norm(A, 2, axis=(1, 2)) for A in (rt.M, rt.N, rt.L, rt.K))
        k = r1s != r0s
        j_, z_, ph_, r1, r0 = js[k], zs[k], phs[k], r1s[k], r0s[k]
        nz, nph = np.linalg.norm(z_, axis=1), np.linalg.norm(ph_, axis=1)

        def rel(A, B, An, Bn):
            d = np.einsum("kij,kj->ki", A[r1] - A[r0], z_) + np.einsum("kij,kj->ki", B[r1] - B[r0], ph_)
            size = np.maximum(An[r1], An[r0]) * nz + np.maximum(Bn[r1], Bn[r0]) * nph
            out = np.zeros(len(size))
            np.divide(np.linalg.norm(d, axis=1), size, out=out, where=size > 0)
            return out

        for col, ratio in enumerate((rel(rt.M, rt.N, Mn, Nn), rel(rt.L, rt.K, Ln, Kn))):
            best = np.zeros(rt.n_surfaces)
            np.maximum.at(best, j_, ratio)
            for j in worst:
                worst[j][col] = max(worst[j][col], float(best[j]))
    for j, (worst_f, worst_l) in worst.items():
        out["surfaces"][rt.surface_names[j]] = {
            "field_jump": worst_f,
            "lift_jump": worst_l,
            "declared_jump": bool(rt.jumps[j]),
        }
        out["max_field_jump"] = max(out["max_field_jump"], worst_f)
        out["max_lift_jump"] = max(out["max_lift_jump"], worst_l)
    return out


def check_model(
    model,
    omega: float = 1.0,
    n_samples: int = 64,
    seed: int = 0,
    *,
    lmi_limit: int | None = None,
    lmi_cache: dict | None = None,
    **lmi_options,
) -> dict[str, Any]:
    """Continuity (measured) and the convergence LMI of one model (full or reduced).

    Parameters
    ----------
    model : FullModel or ReducedModel
    omega : float
    n_samples, seed
        Random points per switching surface for the continuity measurement.
    lmi_limit : int, optional
        Run the LMI only if the model has at most this many distinct linear subsystems (None: always);
        otherwise the ``convergence`` entry has the status ``"skipped"`` and says why.
    lmi_cache : dict, optional
        Results by set of linear subsystems, shared between the calls of one report: a model with
        the same linear subsystems as one checked before (a lattice ROM's min, max and auto
        compositions often have the same pieces) takes its result instead of solving again.
    **lmi_options
        Passed to :func:`~pwlreduce.reduction.convergence.common_lyapunov`.

    Returns
    -------
    dict
        ``continuous`` (bool: measured jump ≤ ``JUMP_RTOL``), ``declared_continuous`` (the model's own
        flag), ``max_field_jump``, ``max_lift_jump``, ``surfaces``, ``n_runtime_regions`` (the regions
        of the runtime form: the combinations of pieces and element activity its selector tells
        apart), ``n_subsystems`` (its distinct linear parts, what the LMI takes; None when the
        regions are built on first entry), ``n_regions`` (the former name of ``n_subsystems``; the
        regions built so far for a keyed model), ``convergent`` ({"feasible", "margin"}),
        ``convergence`` (the full :meth:`~pwlreduce.reduction.convergence.ConvergenceResult.to_dict`, or
        {"status": "skipped" | "not checked", "message", ...}), ``cqlf_implies_convergence``
        (False for a discontinuous model).
    """
    if lmi_limit is not None:
        integer(None, "lmi_limit", lmi_limit, 0)
    rt = model.runtime(omega)
    enumerated = False
    if rt.selector.keyed:
        if rt.n_surfaces > KEYED_ENUMERATE_SURFACES:
            return _check_keyed(rt, n_samples, seed)
        # every sign pattern's region built now (some may be empty sets: a CQLF of more linear parts
        # than occur still certifies the ROM)
        m = rt.n_surfaces
        rt.region_of_sides(((np.arange(1 << m)[:, None] >> np.arange(m)) & 1).astype(bool))
        enumerated = True
    jumps = field_jumps(rt, n_samples=n_samples, seed=seed)
    continuous = jumps["max_field_jump"] <= JUMP_RTOL
    from .convergence.lmi import _convergence_of, model_matrices  # scipy and cvxpy: only when checking

    A, info = model_matrices(model, omega)
    n_sub = int(len(A))
    if lmi_limit is not None and n_sub > lmi_limit:
        if lmi_limit == 0:
            why = f"skipped: the LMI of the full model only was asked (--lmi full); {n_sub} distinct linear subsystems"
        else:
            why = (
                f"skipped: {n_sub} distinct linear subsystems, more than {lmi_limit} (--lmi auto); "
                "--lmi all (lmi='all') runs it"
            )
        conv = {"feasible": False, "margin": None, "status": "skipped", "solver": None, "message": why,
                "n_regions": n_sub}  # fmt: skip
        return _model_report(rt, jumps, n_sub, {"feasible": False, "margin": None}, False, conv, enumerated)
    key = None
    if lmi_cache is not None:
        flat = A.reshape(n_sub, -1)
        order = np.lexsort(flat.T[::-1])
        key = (A.shape, flat[order].tobytes(), info.get("continuous"), info.get("omega_independent"),
               tuple(sorted((k, repr(v)) for k, v in lmi_options.items())))  # fmt: skip
    res = lmi_cache.get(key) if lmi_cache is not None else None
    if res is None:
        from .cost import check_work, lmi_estimate

        try:
            check_work(
                lmi_estimate(n_sub, A.shape[-1]),
                f"the convergence LMI of {n_sub} linear subsystems of {A.shape[-1]} states",
            )
        except WorkLimitError as exc:
            conv = {"feasible": False, "margin": None, "status": "skipped", "solver": None,
                    "message": f"skipped: {exc}", "n_regions": n_sub}  # fmt: skip
            return _model_report(rt, jumps, n_sub, {"feasible": False, "margin": None}, False, conv, enumerated)
        res = _convergence_of(A, info, omega, **lmi_options)
        if lmi_cache is not None:
            lmi_cache[key] = res
    return _model_report(rt, jumps, n_sub, res.summary(), bool(continuous), res.to_dict(), enumerated)


def _model_report(
    rt, jumps: dict, n_regions: int, convergent: dict, cqlf_implies: bool, convergence: dict, enumerated=False
) -> dict:
    """The dict :func:`check_model` returns, from the field jumps and the convergence result
    (``enumerated``: a keyed model's regions all built for the check)."""
    keyed = bool(rt.selector.keyed) and not enumerated
    return {
        "continuous": bool(jumps["max_field_jump"] <= JUMP_RTOL),
        "declared_continuous": bool(rt.continuous),
        "max_field_jump": float(jumps["max_field_jump"]),
        "max_lift_jump": float(jumps["max_lift_jump"]),
        "surfaces": jumps["surfaces"],
        "n_runtime_regions": int(rt.n_regions),
        "n_subsystems": None if keyed else n_regions,
        "n_regions": n_regions,
        "convergent": convergent,
        "cqlf_implies_convergence": cqlf_implies,
        "convergence": convergence,
    }


#: a model whose regions are built on first entry (the bridged ROM, a keyed lattice) with at most this
#: many surfaces has every sign pattern's region built for the LMI (2**12 patterns: milliseconds)
KEYED_ENUMERATE_SURFACES = 12
#: points in all (over its surfaces) at which the continuity of a keyed model is measured
KEYED_CHECK_POINTS = 2048


def _check_keyed(rt, n_samples: int, seed: int) -> dict[str, Any]:
    """:func:`check_model` of a runtime form whose regions are built on first entry (a keyed
    selector): continuity at ``KEYED_CHECK_POINTS`` points over its surfaces (at most ``n_samples``
    a surface); no convergence LMI (its linear parts are those of the regions met so far)."""
    per = max(1, min(n_samples, KEYED_CHECK_POINTS // max(1, rt.n_surfaces)))
    jumps = field_jumps(rt, n_samples=per, seed=seed)
    why = (
        f"not checked: the regions are built as trajectories enter them ({rt.n_surfaces} surfaces; continuity "
        f"measured at {per} points a surface)"
    )
    conv = {"feasible": False, "margin": None, "status": "not checked", "solver": None, "message": why,
            "n_regions": int(rt.n_regions)}  # fmt: skip
    return _model_report(rt, jumps, int(rt.n_regions), {"feasible": False, "margin": None}, False, conv)


#: which models the convergence LMI runs on (:func:`check_system`, ``pwlreduce check --lmi``)
LMI_POLICIES = ("auto", "full", "all")
#: ``lmi="auto"``: the LMI of a reduced model with more distinct linear subsystems than this is
#: skipped (the half car's lattice ROMs have 1024: about 15 s for the one solve their three compositions share;
#: the two-element chain's 64: under a second)
LMI_AUTO_MAX = 64


def _lmi_limits(lmi) -> tuple[int | None, int | None]:
    """(limit of the full model, limit of the ROMs) of an ``lmi`` policy (:func:`check_model`'s lmi_limit)."""
    if lmi not in LMI_POLICIES:
        raise ParameterError(f"argument 'lmi' (--lmi) must be one of {', '.join(LMI_POLICIES)}, got {lmi!r}")
    return None, {"auto": LMI_AUTO_MAX, "full": 0, "all": None}[lmi]


def _lmi_note(lmi) -> dict[str, Any]:
    return {"policy": lmi, "max_subsystems": LMI_AUTO_MAX if lmi == "auto" else (0 if lmi == "full" else None)}


def _lmi_ran(full: dict, roms: dict) -> dict[str, list[str]]:
    """Which models the LMI ran on (``ran``), was skipped for (``skipped``: the policy or the work
    budget) or could not take (``not_checked``: regions built on entry), as report names
    (``"full"``, ``"ROM min"``)."""
    out: dict[str, list[str]] = {"ran": [], "skipped": [], "not_checked": []}
    for name, c in [("full", full)] + [(f"ROM {v}", c) for v, c in roms.items()]:
        if "convergence" not in c:  # (a ROM that could not be built)
            continue
        status = c["convergence"]["status"]
        out["skipped" if status == "skipped" else "not_checked" if status == "not checked" else "ran"].append(name)
    return out


def _eigen_json(ev: np.ndarray) -> dict[str, list[float]]:
    ev = np.asarray(ev, dtype=complex)
    order = np.lexsort((ev.imag, ev.real))
    return {"real": [float(v) for v in ev.real[order]], "imag": [float(v) for v in ev.imag[order]]}


def _checked_roms(
    system, variants, order, omega, n_samples, seed, lmi_limit, cache, models=None, **lmi_options
) -> dict[str, Any]:
    """{variant: check_model dict or {"error": message}}; the models built go into ``models``."""
    from .build import build_model

    roms: dict[str, Any] = {}
    for variant in variants:
        try:
            model = build_model(system, variant, order)
            if models is not None:
                models[str(variant)] = model
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", RuntimeWarning)  # Ω-dependence is reported in the dict
                roms[str(variant)] = check_model(
                    model, omega=omega, n_samples=n_samples, seed=seed, lmi_limit=lmi_limit, lmi_cache=cache,
                    **lmi_options,
                )  # fmt: skip
            roms[str(variant)]["regions_are"] = regions_are(model, roms[str(variant)])
        except ParameterError:
            raise
        except (PwlReduceError, ValueError, np.linalg.LinAlgError) as exc:
            roms[str(variant)] = {"error": " ".join(str(exc).split())}
    return roms


#: what the regions of a model's runtime form are, by :func:`regions_are`'s kind (``pwlreduce check``)
REGION_KINDS = {
    "elements": "one per occurring pattern σ of the elements' states (active or not)",
    "lattice": (
        "an element pattern σ and, per fast variable, the region τ whose piece its max–min takes ('region σ; "
        "y1:τ, …'), bounded by the elements' surfaces and those where two pieces are equal (h_c_y1[τ] - "
        "h_c_y1[τ'] for the critical pieces, h_s_… at order N); every combination is in its table, some empty, "
        "so the subsystems may over-count those a trajectory meets"
    ),
    "lattice, built on entry": (
        "lattice cells (an element pattern and, per fast variable, the region whose piece its max–min takes), "
        "too many surfaces to tabulate: each is built when a trajectory, here a sample point of the check, "
        "first enters it; the count is of those met so far"
    ),
    "bridged": (
        "an element pattern and the band of each bridge and clip of the bridged composition (one factor each), "
        f"each built when a trajectory first enters it; for the check all of them with at most "
        f"{KEYED_ENUMERATE_SURFACES} surfaces, else those its sample points meet"
    ),
}


def regions_are(model, checked: dict) -> str:
    """The kind of a model's runtime regions, a key of :data:`REGION_KINDS`.

    Parameters
    ----------
    model : FullModel or ReducedModel
    checked : dict
        Its :func:`check_model` dict.

    Returns
    -------
    str
        ``"elements"`` (the full model, the discontinuous ROM and every ROM of one element),
        ``"lattice"`` (the critical and the matched ROMs of several elements: min, max,
        far-field, lists), ``"lattice, built on entry"`` (those whose regions are not all built
        for the check: more than :data:`KEYED_ENUMERATE_SURFACES` surfaces) or ``"bridged"``
        (variant ``auto``).
    """
    kind = getattr(model, "kind", "full")
    if kind in ("full", "discontinuous") or model.system.n_elements == 1:
        return "elements"
    if kind == "bridged":
        return "bridged"
    return "lattice, built on entry" if checked["convergence"]["status"] == "not checked" else "lattice"


#: points in all (over the pairs of neighbouring regions) at which :func:`critical_gaps` measures
#: Proposition 1: ``n_samples`` a pair up to 256 pairs (8 elements), fewer beyond
GAP_CHECK_POINTS = 16384


def critical_gaps(system: HingeSystem, omega: float = 1.0, n_samples: int = 64, seed: int = 0) -> dict[str, float]:
    """Proposition 1 per element: max |h_c,σ − h_c,σ'| over random points where the critical manifold
    of σ meets element j's surface, σ' = σ with bit j flipped (both occurring), relative to the size
    of h_c there; {element name: gap} (0 up to round-off).  ``n_samples`` points a pair of regions, fewer
    when there are more than 256 pairs (:data:`GAP_CHECK_POINTS` in all)."""
    from ..system.forcing import basis
    from .manifolds import region_manifold

    rng = np.random.default_rng(seed)
    s = system.n_slow
    hc = {p: region_manifold(system.region(p), 0, omega) for p in system.patterns}
    out: dict[str, float] = {}
    # at most GAP_CHECK_POINTS points in all (12 elements: 24576 pairs of regions), n_samples a pair below
    pairs = sum(1 for j in range(system.n_elements) for p in hc if (p ^ (1 << j)) in hc and p < (p ^ (1 << j)))
    per = max(1, min(n_samples, GAP_CHECK_POINTS // max(1, pairs)))
    for j, e in enumerate(system.elements):
        worst = 0.0
        for p in system.patterns:
            q = p ^ (1 << j)
            if q not in hc or p > q:
                continue
            hp, hq = hc[p], hc[q]
            n0 = e.normal0  # s_j on the critical manifold (ε = 0): a·x + b(t) = 0
            a = n0[:s] + n0[s:] @ hp.H
            for _ in range(per):
                t = rng.uniform(0, 2 * np.pi / omega)
                ph = basis(t, omega, system.forcing.n_harmonics)
                b = float(n0[s:] @ hp.V @ ph) + e.offset
                x = rng.normal(size=s) * (1.0 + abs(e.offset))
                if a @ a > 0:
                    x = x - (a @ x + b) / (a @ a) * a
                elif abs(b) > 1e-12:
                    continue
                yp, yq = hp(x, t), hq(x, t)
                worst = max(worst, float(np.max(np.abs(yp - yq)) / max(1.0, np.max(np.abs(yp)))))
        out[e.name] = worst
    return out


def check_system(
    system,
    order=1,
    *,
    omega: float = 1.0,
    variants: Sequence[str] | None = None,
    n_samples: int = 64,
    seed: int = 0,
    lmi: str = "auto",
    **lmi_options,
) -> dict[str, Any]:
    """Continuity, attractivity and the convergence LMI of a system's full model and its ROMs.

    Parameters
    ----------
    system : CPWLSystem or HingeSystem
        Any system (one element or several; a CPWLSystem is checked in its hinge form).
    order : int or "exact"
        Order of the slow manifolds of the ROMs (the critical ROM is order 0 by definition).
    omega : float
        Forcing frequency of the runtime forms (continuity is checked at it; the linear parts, hence
        the LMI, do not depend on it).
    variants : sequence of str, optional
        Reduced models to check (default :data:`ROM_VARIANTS`).
    n_samples, seed
        Random points per switching surface for the continuity measurement.
    lmi : {"auto", "full", "all"}
        Which models the convergence LMI runs on (:data:`LMI_POLICIES`): ``"auto"`` (default) the
        full model and every ROM with at most :data:`LMI_AUTO_MAX` distinct linear subsystems (the
        others are reported with the status ``"skipped"`` and why); ``"full"`` the full model only;
        ``"all"`` every model.  ROMs with the same set of linear subsystems share one solve.
    **lmi_options
        Passed to :func:`~pwlreduce.reduction.convergence.common_lyapunov` (``kappa``, ``rtol``, ``solver``, …).

    Returns
    -------
    dict (JSON-serialisable)
        ``continuous`` (bool), ``attracting`` (bool), ``convergent`` ({"feasible": bool,
        "margin": float}) — for the full model — and the details ``model``, ``eps``, ``order``,
        ``omega``, ``params``, ``lmi`` ({"policy", "max_subsystems", and the report names of the models
        the LMI ``ran`` on, ``skipped`` and ``not_checked``}), ``full``, ``roms`` ({variant:
        :func:`check_model` dict with ``regions_are`` (:func:`regions_are`), or {"error": message}}), ``elements``, ``regions`` (labels,
        character j for element j), ``eigenvalues`` (of each region's fast block at ε = 0,
        {"real", "imag"}, by region label; for one element by the paper's ``plus``/``minus``),
        ``critical_manifold_gap`` (the largest of) ``critical_manifold_gaps`` ({element: gap},
        Proposition 1, :func:`critical_gaps`), ``invariance_residuals`` ({region label: Frobenius
        norm of the residual of the invariance equation of its order-``order`` slow manifold}),
        ``thresholds``, ``auto_choices`` (the composition of ``variant="auto"`` per fast variable:
        {"fast", "expression", "rule", "consistent", "wrong_regions"}, or {"error": message}) and,
        for one element, ``far_field_rules`` (the paper's far-field choice of min or max,
        :func:`~pwlreduce.reduction.matching.a_priori_rules`: a list of {"fast", "rule", "slope",
        "consistent"}).

    Raises
    ------
    ParameterError
        For a non-system argument or an unknown variant.
    """
    from ..system.hinge import as_hinge
    from .build import build_model
    from .convergence import MARGIN_RTOL
    from .manifolds import invariance_residual, parse_order, slow_manifold
    from .matching import a_priori_rules
    from .rom import reduce_hinge

    hs = as_hinge(system, "system")
    one = hs.n_elements == 1
    order = parse_order(order)
    full_limit, rom_limit = _lmi_limits(lmi)
    variants = ROM_VARIANTS if variants is None else ((variants,) if isinstance(variants, str) else tuple(variants))
    cache: dict = {}
    full_check = check_model(
        build_model(system, "full"), omega=omega, n_samples=n_samples, seed=seed, lmi_limit=full_limit,
        lmi_cache=cache, **lmi_options,
    )  # fmt: skip
    full_check["regions_are"] = "elements"
    models: dict[str, Any] = {}
    roms = _checked_roms(system, variants, order, omega, n_samples, seed, rom_limit, cache, models, **lmi_options)
    s = hs.n_slow
    labels = [hs.label(p) for p in hs.patterns]
    side = {"+": "plus", "-": "minus"} if one else {}
    eig = {
        side.get(hs.label(p), hs.label(p)): _eigen_json(np.linalg.eigvals(hs.region_K(p).term(0)[s:, s:]))
        for p in sorted(hs.patterns, reverse=one)
    }
    residuals = {lb: float(invariance_residual(hs, slow_manifold(hs, lb, order, omega))) for lb in labels}
    try:
        auto_model = models.get("auto")
        if auto_model is None:
            auto_model = reduce_hinge(system, "auto", order)
        choices: Any = [
            {"fast": c.fast_name, "expression": c.expression("h"), "rule": c.rule, "consistent": bool(c.consistent),
             "wrong_regions": list(getattr(c, "wrong_regions", ()))}
            | ({"groups": [list(g) for g in c.groups]} if hasattr(c, "groups") else {})
            for c in auto_model.choices
        ]  # fmt: skip
    except (PwlReduceError, ValueError, np.linalg.LinAlgError) as exc:
        choices = {"error": " ".join(str(exc).split())}
    gaps = critical_gaps(hs, omega, n_samples=n_samples, seed=seed)
    out = {
        "model": hs.name,
        "eps": float(hs.eps),
        "order": order,
        "omega": float(omega),
        "params": {str(k): float(v) for k, v in hs.params.items()},
        "lmi": _lmi_note(lmi) | _lmi_ran(full_check, roms),
        "elements": list(hs.element_names),
        "regions": labels,
        "continuous": bool(full_check["continuous"]),
        "attracting": bool(hs.attracting()),
        "convergent": dict(full_check["convergent"]),
        "full": full_check,
        "roms": roms,
        "eigenvalues": eig,
        "critical_manifold_gap": max(gaps.values(), default=0.0),
        "critical_manifold_gaps": gaps,
        "invariance_residuals": residuals,
        "thresholds": {"jump_rtol": JUMP_RTOL, "margin_rtol": lmi_options.get("margin_rtol", MARGIN_RTOL)},
        "auto_choices": choices,
    }
    if one:
        try:
            out["far_field_rules"] = [
                {"fast": c.fast_name, "rule": c.rule, "slope": float(c.slope), "consistent": bool(c.consistent)}
                for c in a_priori_rules(hs, order, omega)
            ]
        except (PwlReduceError, ValueError, np.linalg.LinAlgError) as exc:
            out["far_field_rules"] = {"error": " ".join(str(exc).split())}
    return out


def _yes(flag: bool) -> str:
    return "yes" if flag else "no"


def format_report(report: dict[str, Any]) -> str:
    """A human-readable summary of :func:`check_system`'s dict."""
    lines = [f"model: {report['model']}  (ε = {report['eps']:g}, ROM order {report['order']})"]
    if report["params"]:
        lines.append("parameters: " + ", ".join(f"{k} = {v:g}" for k, v in report["params"].items()))
    lines.append("")
    lines.append(f"critical half-manifolds attracting: {_yes(report['attracting'])}")
    for side, ev in report["eigenvalues"].items():
        sign = {"plus": "+", "minus": "-"}.get(side, f"[{side}]")  # (the paper's D± for one element)
        vals = ", ".join(f"{re:.4g}{im:+.4g}j" if im else f"{re:.4g}" for re, im in zip(ev["real"], ev["imag"]))
        lines.append(f"  eigenvalues of D{sign} at ε = 0: {vals}")
    gaps = report.get("critical_manifold_gaps")
    if gaps is None:
        lines.append(f"critical manifold continuous on Σ (Prop. 1): gap {report['critical_manifold_gap']:.2e}")
    else:
        lines.append("critical manifold continuous across each element's surface (Prop. 1):")
        lines.extend(f"  {name}: gap {g:.2e}" for name, g in gaps.items())
    res = report.get("invariance_residuals")
    if res:
        lines.append(f"invariance residual of each region's slow manifold (order {report['order']}):")
        lines.append("  " + ", ".join(f"[{lb}] {v:.2e}" for lb, v in res.items()))
    lines.append("")
    head = (
        f"{'model':<18} {'continuous':>10} {'max jump':>10} {'regions':>7} {'subsystems':>10} {'CQLF':>5} "
        f"{'margin (1/time)':>16}  status"
    )
    lines.append(head)
    lines.append("-" * len(head))

    def row(name, c):
        if "error" in c:
            return f"{name:<18} error: {c['error']}"
        conv = c["convergence"]
        n_sub = c.get("n_subsystems", c["n_regions"])
        lead = (
            f"{name:<18} {_yes(c['continuous']):>10} {c['max_field_jump']:>10.2e} "
            f"{c.get('n_runtime_regions', c['n_regions']):>7} {'—' if n_sub is None else n_sub:>10}"
        )
        if conv["status"] in ("not checked", "skipped"):  # (regions built on first entry; a large LMI)
            return f"{lead} {'—':>5} {'—':>16}  {conv['message']}"
        status = conv["status"] + ("" if c["cqlf_implies_convergence"] else " (jumps: no convergence claim)")
        return f"{lead} {_yes(conv['feasible']):>5} {conv['margin']:>16.6g}  {status}"

    lines.append(row("full", report["full"]))
    for name, c in report["roms"].items():
        lines.append(row(f"ROM {name}", c))
    lines.append(
        "(regions: those of the model's runtime form, one per combination of the pieces and element states it "
        "tells apart; subsystems: its distinct linear parts, which the convergence LMI takes)"
    )
    lines.extend(_regions_note(report))
    lines.extend(_lmi_lines(report))
    auto = report.get("far_field_rules")
    choices = report.get("auto_choices")
    if isinstance(choices, dict):
        lines.append(f"ROM auto: error: {choices['error']}")
    elif choices:
        lines.append("ROM auto (--variant auto) composes per fast variable:")
        lines.extend(
            f"  {c['fast']} = {c['expression']}"
            + ("" if c["consistent"] else f" (not the own piece deep inside {', '.join(c['wrong_regions']) or '?'})")
            for c in choices
        )
    if isinstance(auto, dict):
        lines.append(f"ROM far-field: error: {auto['error']}")
    elif auto:
        lines.append(
            "ROM far-field (--variant far-field, the paper's Sect. 4.1) chooses per fast variable: "
            + ", ".join(
                f"{r['fast']} → {r['rule']}" + ("" if r["consistent"] else " (far field undecided)") for r in auto
            )
        )
    lines.append("")
    conv = report["convergent"]
    verdict = "convergent" if conv["feasible"] else "no common quadratic Lyapunov function found"
    if conv["margin"] is None:  # the LMI was not run (skipped: the message says why)
        verdict = "convergence not checked"
    margin = "" if conv["margin"] is None else f" (margin {conv['margin']:.6g})"
    lines.append(f"full model: continuous {_yes(report['continuous'])}, {verdict}{margin}")
    lines.append("  " + report["full"]["convergence"]["message"])
    return "\n".join(lines)


def _regions_note(report: dict[str, Any]) -> list[str]:
    """What the regions of the table's models are, one line per kind (:data:`REGION_KINDS`) but the
    element patterns; none for a system of one element."""
    if len(report.get("elements", ())) < 2:
        return []
    kinds: dict[str, list[str]] = {}
    for name, c in report["roms"].items():
        kind = c.get("regions_are")
        if kind in REGION_KINDS and kind != "elements":
            kinds.setdefault(kind, []).append(name)
    return [f"regions of ROM {', '.join(names)} ({kind}): {REGION_KINDS[kind]}" for kind, names in kinds.items()]


def _lmi_lines(report: dict[str, Any]) -> list[str]:
    """Which models the LMI ran on, under which ``--lmi`` policy, and what ``--lmi all`` adds."""
    note = report.get("lmi") or {}
    if "ran" not in note:
        return []
    policy = note.get("policy", "auto")
    what = {
        "auto": f"the full model and every ROM with at most {note.get('max_subsystems')} distinct linear subsystems",
        "full": "the full model only",
        "all": "every model with a complete list of linear subsystems",
    }.get(policy, policy)
    out = [f"convergence LMI (--lmi {policy}: {what}) run on: {', '.join(note['ran']) or 'none'}"]
    if note["skipped"]:
        them = "them" if len(note["skipped"]) > 1 else "it"
        out.append(f"  skipped: {', '.join(note['skipped'])}" + (f"; --lmi all runs {them}" if policy != "all" else ""))
    if note["not_checked"]:
        out.append(
            f"  not checked: {', '.join(note['not_checked'])} (regions built on entry: no complete list of "
            "subsystems, under any --lmi)"
        )
    return out


def check_report(system, order=1, lmi: str = "auto") -> dict[str, Any]:
    """:func:`check_system` with numpy's overflow and invalid-value warnings raised, and the
    report's full-model part checked finite (the command line's ``check``).

    Raises
    ------
    NonFiniteError
        Non-finite intermediate results or a non-finite value in the full model's part.
    """
    with warnings.catch_warnings():
        # numpy's overflow/invalid warnings: non-finite intermediate results, an error here
        warnings.filterwarnings("error", r"(overflow|invalid value|divide by zero) encountered", RuntimeWarning)
        try:
            report = check_system(system, order=order, lmi=lmi)
        except RuntimeWarning as exc:
            raise NonFiniteError(f"check: non-finite intermediate results ({exc}): {_BADLY_SCALED}") from None
    bad = _non_finite(report)
    if bad:
        raise NonFiniteError(f"check: non-finite result {bad[0]}: {_BADLY_SCALED}")
    return report


_BADLY_SCALED = "the system's entries are too large or too badly scaled for the checks (rescale the model)"


def _non_finite(report) -> list[str]:
    """The keys of non-finite floats in the full model's part of a report (e.g. ``convergent.margin = nan``)."""
    out = []
    for key in ("convergent", "critical_manifold_gap", "full"):
        out += _walk(report.get(key), key)
    return out


def _walk(value, where: str) -> list[str]:
    if isinstance(value, float):
        return [] if np.isfinite(value) else [f"{where} = {value}"]
    if isinstance(value, dict):
        return [b for k, v in value.items() for b in _walk(v, f"{where}.{k}")]
    return []
