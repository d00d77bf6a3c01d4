"""Structure, a priori rules and convergence: Prop. 1, Sect. 2's critical ROM, Tables 1–2, the LMI.

No figure: :func:`compute` measures the continuity gap of the critical manifold, the critical ROM of
the bilinear-damping model, the subsystem counts of its CPWL ROMs, the automated far-field matching
rules of both models and the convergence LMI; :func:`claims` turns them into the claims prop1,
sect2-critical, tables12, apriori-damping, apriori-stiffness, lmi-damping and lmi-stiffness.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..errors import UnforcedCriticalWarning
from ._common import OMEGA_DAMPING, OMEGA_SUBHARMONIC
from ._step import Claim, Claims, Settings, StepData, fmt_g, paper_step, verdict_at_most, verdict_count


@dataclass
class StructureData(StepData):
    """The measured numbers of the structural claims.

    Attributes
    ----------
    gaps : dict model name → float
        Largest relative |h_c⁺ − h_c⁻| on Σ ∩ M_c (Prop. 1).
    n_forcing : float
        Largest forcing coefficient of the critical ROM's slow field (bilinear damping, ε = 0.1).
    amp_critical, amp_full : float
        Steady-state max |x1| of the critical ROM and of the full model at Ω = 0.94.
    n_rows, n_regions : dict variant → int
        Linear subsystems (Tables 1–2) and runtime regions of the min and max ROMs.
    rules_damping, rules_stiffness : dict fast state → str
        The a priori matching rules.
    lmi_values : tuple of float
        The values of c± combined for the LMI.
    lmi : list of (c⁺, c⁻, feasible, margin)
        The convergence LMI of each combination.
    lmi_stiffness : ConvergenceResult
        The LMI of the bilinear-stiffness model (59).
    """

    gaps: dict[str, float]
    n_forcing: float
    amp_critical: float
    amp_full: float
    n_rows: dict[str, int]
    n_regions: dict[str, int]
    rules_damping: dict[str, str]
    rules_stiffness: dict[str, str]
    lmi_values: tuple[float, ...]
    lmi: list[tuple[float, float, bool, float]]
    lmi_stiffness: Any


def compute(settings: Settings) -> StructureData:
    from ..models.paper import bilinear_damping, bilinear_stiffness
    from ..periodic import shoot
    from ..reduction.build import a_priori_rules, build_model, reduce
    from ..reduction.convergence import check_convergence
    from ..reduction.manifolds import critical_continuity_gap

    sd, ss = bilinear_damping(0.1), bilinear_stiffness(0.01)
    gaps = {
        name: critical_continuity_gap(sysm, omega)
        for name, sysm, omega in (
            ("bilinear damping", sd, OMEGA_DAMPING),
            ("bilinear stiffness", ss, OMEGA_SUBHARMONIC),
        )
    }

    with warnings.catch_warnings():  # unforced at ε = 0 (Sect. 2): what this claim measures
        warnings.simplefilter("ignore", UnforcedCriticalWarning)
        crit = build_model(sd, "critical")
    rt = crit.runtime(OMEGA_DAMPING)
    n_forcing = float(np.max(np.abs(rt.N)))
    orb = shoot(crit, OMEGA_DAMPING)
    full_orb = shoot(build_model(sd, "full"), OMEGA_DAMPING)
    amp_c = float(np.max(np.abs([orb.maxima[0], orb.minima[0]])))
    amp_f = float(np.max(np.abs([full_orb.maxima[0], full_orb.minima[0]])))

    n_rows = {v: len(reduce(sd, v).subsystem_table(OMEGA_DAMPING).rows) for v in ("min", "max")}
    n_reg = {v: reduce(sd, v).runtime(OMEGA_DAMPING).n_regions for v in ("min", "max")}
    rules_d = {c_.fast_name: c_.rule for c_ in a_priori_rules(sd)}
    rules_s = {c_.fast_name: c_.rule for c_ in a_priori_rules(ss)}

    # convergence LMI over positive damping coefficients
    vals = settings.lmi_values
    results = []
    for cp in vals:
        for cm in vals:
            res = check_convergence(bilinear_damping(0.1, c_plus=cp, c_minus=cm))
            results.append((cp, cm, res.feasible, res.margin))
    return StructureData(
        gaps=gaps,
        n_forcing=n_forcing,
        amp_critical=amp_c,
        amp_full=amp_f,
        n_rows=n_rows,
        n_regions=n_reg,
        rules_damping=rules_d,
        rules_stiffness=rules_s,
        lmi_values=tuple(vals),
        lmi=results,
        lmi_stiffness=check_convergence(ss),
    )


def claims(data: StructureData) -> list[Claim]:
    out = Claims()
    gaps = data.gaps
    worst = max(gaps.values())
    out.add(
        id="prop1",
        measured="max |h_c⁺ − h_c⁻| on Σ ∩ M_c, relative: " + ", ".join(f"{n} {fmt_g(v)}" for n, v in gaps.items()),
        verdict=verdict_at_most(worst, 1e-12, 1e-6),
        value=worst,
    )

    n_forcing, amp_c, amp_f = data.n_forcing, data.amp_critical, data.amp_full
    out.add(
        id="sect2-critical",
        measured=f"largest forcing coefficient of the critical ROM's slow field: {fmt_g(n_forcing)}; its steady-state "
        f"max |x1| at Ω = {OMEGA_DAMPING}, ε = 0.1: {fmt_g(amp_c)} against {fmt_g(amp_f)} for the full model",
        verdict=verdict_count(int(n_forcing <= 1e-14) + int(amp_c <= 0.01 * amp_f), 2),
        value=n_forcing,
    )

    n_rows, n_reg = data.n_rows, data.n_regions
    out.add(
        id="tables12",
        measured=f"linear subsystems: min {n_rows['min']}, max {n_rows['max']} (runtime regions {n_reg['min']}, {n_reg['max']})",
        verdict=verdict_count(sum(int(n == 8) for n in n_rows.values()), 2),
        value=float(n_rows["min"]),
    )

    # the a priori matching rules against the paper's far-field arguments
    for id_, rules, expect in (
        ("apriori-damping", data.rules_damping, {"y1": "min", "y2": "min"}),
        ("apriori-stiffness", data.rules_stiffness, {"y1": "min", "y2": "max"}),
    ):
        out.add(
            id_,
            measured="pwlreduce.reduction.a_priori_rules: " + ", ".join(f"{k_}: {v}" for k_, v in rules.items()),
            verdict=verdict_count(sum(rules.get(k_) == v for k_, v in expect.items()), 2),
        )

    vals, results = data.lmi_values, data.lmi
    n_ok = sum(1 for r_ in results if r_[2])
    worst_margin = min(r_[3] for r_ in results)
    out.add(
        id="lmi-damping",
        measured=f"CQLF found for {n_ok} of {len(results)} combinations (c⁺, c⁻) ∈ {{{', '.join(fmt_g(v) for v in vals)}}}², "
        f"ε = 0.1, m = k = R = 1; smallest certified convergence rate {fmt_g(worst_margin)} 1/time",
        verdict=verdict_count(n_ok, len(results)),
        value=float(n_ok),
    )

    res_s = data.lmi_stiffness
    out.add(
        id="lmi-stiffness",
        measured=f"LMI status at (59), ε = 0.01: {res_s.status} (best rate {fmt_g(res_s.margin)} 1/time; {res_s.message.split(';')[0]})",
        verdict={"infeasible": "agrees", "inconclusive": "partly"}.get(res_s.status, "disagrees"),
        value=float(res_s.margin),
    )
    return out


STEP = paper_step(
    __name__,
    "Prop. 1, subsystems, a priori rules, convergence LMI",
)
