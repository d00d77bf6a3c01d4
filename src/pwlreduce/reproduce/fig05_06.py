"""Figs. 5 and 6 — convergence to the PWL slow manifolds (bilinear damping, ε = 0.01, Ω = 0.94).

Fig. 5: a full trajectory from a random point, the instantaneous PWL slow manifolds at its last
time t* and the periodic orbit of the min-matched ROM, projected on (x1, x2, y1).  Fig. 6: the fast
coordinates along the full trajectory converging to the ROMs' reconstruction.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ._common import COLORS, OMEGA_DAMPING, STATE_NAMES, figure_axes, orbit_history, plot_line, write_csv
from ._step import Claim, Claims, FigureSpec, Settings, StepData, fmt_g, of_order_eps, paper_step, verdict_at_least

EPS = 0.01


@dataclass
class Fig05Data(StepData):
    """The trajectories, orbits and manifolds of Figs. 5 and 6.

    Attributes
    ----------
    settings : Settings
    z0 : ndarray, shape (4,)
        The random initial point.
    trajectory : Trajectory
        The full model from ``z0`` over ``fig5_periods`` forcing periods.
    t_star : float
        Its last time.
    orbits : dict variant → PeriodicOrbit
        Steady states of the full model and the min and max ROMs (exact shooting).
    history : dict variant → Trajectory
        One period of each orbit.
    X1, X2 : ndarray, shape (31, 31)
        Grid over the range of the trajectory's slow states.
    Y1 : dict variant → ndarray, shape (31, 31)
        y1 = matched h_s,1(x, t*) of the min and max manifolds on the grid.
    kink : ndarray, shape (n, 3) or None
        Points (x1, x2, y1) of the kink h_s,1⁺ = h_s,1⁻ of the min manifold at t*.
    dist : dict variant → float
        max |y − h_s(x, t)| / max |y| over the full periodic orbit, for the min and max manifolds.
    t6 : ndarray, shape (3001,)
        Sample times of Fig. 6.
    full6 : Trajectory
        The full model from ``z0`` on ``t6``.
    rom6 : dict variant → Trajectory
        The min and max ROMs from the slow part of ``z0`` on ``t6``.
    d_manifold : ndarray, shape (3001,)
        |y − h_s(x, t)| along ``full6`` (min manifold).
    d_rom : dict variant → ndarray, shape (3001,)
        |y_full − y_ROM| along ``t6``.
    sigma_slow : float
        Slowest decay rate of the min ROM's slow dynamics, min over its regions of −max Re λ(M_r).
    """

    settings: Settings
    z0: np.ndarray
    trajectory: Any
    t_star: float
    orbits: dict[str, Any]
    history: dict[str, Any]
    X1: np.ndarray
    X2: np.ndarray
    Y1: dict[str, np.ndarray]
    kink: np.ndarray | None
    dist: dict[str, float]
    t6: np.ndarray
    full6: Any
    rom6: dict[str, Any]
    d_manifold: np.ndarray
    d_rom: dict[str, np.ndarray]
    sigma_slow: float


def kink_line(rom, omega: float, t: float, x1r: np.ndarray, x2r: np.ndarray):
    """Points (x1, x2, y1), shape (n, 3), of the kink h_s,1⁺ = h_s,1⁻ of a matched ROM at time t in x1r × x2r."""
    rt = rom.runtime(omega)
    js = [j for j, name in enumerate(rt.surface_names) if name.startswith("h_s_y1+")]
    if not js:
        return None
    a, b = rt.S_z[js[0]]
    c0 = float(rt.S_phi[js[0]] @ rt.phi(t))
    if abs(b) >= abs(a):  # x2 = −(a x1 + c0)/b
        x1 = np.linspace(x1r.min(), x1r.max(), 200)
        x2 = -(a * x1 + c0) / b
    else:
        x2 = np.linspace(x2r.min(), x2r.max(), 200)
        x1 = -(b * x2 + c0) / a
    ok = (x1 >= x1r.min()) & (x1 <= x1r.max()) & (x2 >= x2r.min()) & (x2 <= x2r.max())
    if not np.any(ok):
        return None
    pts = np.column_stack([x1[ok], x2[ok]])
    y1 = rom.lift(pts, np.full(pts.shape[0], t), omega)[:, 2]
    return np.column_stack([pts, y1])


def compute(settings: Settings) -> Fig05Data:
    from ..engine import simulate
    from ..models.paper import bilinear_damping
    from ..periodic import shoot
    from ..reduction.build import build_model

    st = settings
    eps, om = EPS, OMEGA_DAMPING
    T = 2 * np.pi / om
    sysm = bilinear_damping(eps)
    models = {v: build_model(sysm, v) for v in ("full", "min", "max")}
    rng = np.random.default_rng(st.seed)
    z0 = rng.uniform(-1.0, 1.0, 4)
    t_end = st.fig5_periods * T
    te = np.linspace(0.0, t_end, st.fig5_periods * st.n_samples + 1)
    tr = simulate(models["full"], (0.0, t_end), z0, omega=om, t_eval=te)
    t_star = float(te[-1])
    orbits = {v: shoot(m_, om) for v, m_ in models.items()}
    hist = {v: orbit_history(models[v], orbits[v], om, 1, st.n_samples) for v in models}

    # the manifolds at t*: y1 = matched h_s,1(x, t*) over the range of the trajectory
    x1r = np.linspace(tr.y_full[:, 0].min(), tr.y_full[:, 0].max(), 31)
    x2r = np.linspace(tr.y_full[:, 1].min(), tr.y_full[:, 1].max(), 31)
    X1, X2 = np.meshgrid(x1r, x2r)
    pts = np.column_stack([X1.ravel(), X2.ravel()])
    tt = np.full(pts.shape[0], t_star)
    Y1 = {v: models[v].lift(pts, tt, om)[:, 2].reshape(X1.shape) for v in ("min", "max")}

    # vicinity of the steady state to the manifolds
    yf = hist["full"].y_full
    dist = {
        v: float(
            np.max(np.abs(yf[:, 2:] - models[v].lift(yf[:, :2], hist["full"].t, om)[:, 2:])) / np.max(np.abs(yf[:, 2:]))
        )
        for v in ("min", "max")
    }

    # Fig. 6: fast convergence of y toward the ROMs' reconstruction
    t6 = np.linspace(0.0, st.fig6_t_end, 3001)
    tr6 = simulate(models["full"], (0.0, st.fig6_t_end), z0, omega=om, t_eval=t6)
    rom6 = {v: simulate(models[v], (0.0, st.fig6_t_end), z0[:2], omega=om, t_eval=t6) for v in ("min", "max")}
    d_man = np.linalg.norm(tr6.y_full[:, 2:] - models["min"].lift(tr6.y_full[:, :2], t6, om)[:, 2:], axis=1)
    d_rom = {v: np.linalg.norm(tr6.y_full[:, 2:] - rom6[v].y_full[:, 2:], axis=1) for v in rom6}
    rtm = models["min"].runtime(om)
    sigma_s = float(min(-np.max(np.linalg.eigvals(M).real) for M in rtm.M))
    return Fig05Data(
        settings=st,
        z0=z0,
        trajectory=tr,
        t_star=t_star,
        orbits=orbits,
        history=hist,
        X1=X1,
        X2=X2,
        Y1=Y1,
        kink=kink_line(models["min"], om, t_star, x1r, x2r),
        dist=dist,
        t6=t6,
        full6=tr6,
        rom6=rom6,
        d_manifold=d_man,
        d_rom=d_rom,
        sigma_slow=sigma_s,
    )


def claims(data: Fig05Data) -> list[Claim]:
    """fig05-vicinity, fig05-rom-orbit, fig05-min-max, fig06-fast."""
    eps = EPS
    out = Claims()
    dist, hist, orbits = data.dist, data.history, data.orbits
    worst = max(dist.values())
    out.add(
        id="fig05-vicinity",
        measured="max over one period of |y − h_s(x, t)| / max |y| on the full periodic orbit: "
        + ", ".join(f"{v} manifold {fmt_g(dist[v], 3)}" for v in dist)
        + f" (ε = {eps:g})",
        **of_order_eps(worst, eps),
    )

    amp = np.max(np.abs(hist["full"].y_full[:, :2]), axis=0)

    def gap(a: str, b: str) -> float:
        """max over one period of |x_a − x_b| / max |x_full| (the larger of x1 and x2)."""
        return float(np.max(np.max(np.abs(hist[a].y_full[:, :2] - hist[b].y_full[:, :2]), axis=0) / amp))

    err = {v: gap(v, "full") for v in ("min", "max")}
    out.add(
        id="fig05-rom-orbit",
        measured="max over one period of |x_ROM − x_full| / max |x_full| (x1, x2): "
        + ", ".join(f"{v} {fmt_g(err[v], 3)}" for v in err),
        how="periodic orbits of the full model and the ROMs by exact shooting (Floquet-stable: "
        + ", ".join(f"{v} |μ|max = {fmt_g(orbits[v].spectral_radius, 3)}" for v in orbits)
        + "), compared on one period",
        **of_order_eps(max(err.values()), eps),
    )

    dmm = gap("min", "max")
    out.add(
        id="fig05-min-max",
        measured=f"max over one period of |x_min − x_max| / max |x_full|: {fmt_g(dmm, 3)}",
        **of_order_eps(dmm, eps),
    )

    # the rate of the fast convergence: time for |y − h_s(x, t)| to fall by 100×
    t6, d_man, sigma_s, z0 = data.t6, data.d_manifold, data.sigma_slow, data.z0
    level = d_man[0] * 1e-2
    above = np.nonzero(d_man > level)[0]
    t100 = float(t6[min(above[-1] + 1, t6.size - 1)]) if above.size else float(t6[1])
    sigma_f = math.log(100.0) / t100
    ratio = sigma_f / sigma_s
    out.add(
        id="fig06-fast",
        measured=f"distance |y − h_s(x, t)| falls by 100× within t = {fmt_g(t100, 3)} (from {fmt_g(d_man[0], 3)}): rate "
        f"{fmt_g(sigma_f, 3)} 1/time, against the slowest decay rate of the ROM's slow dynamics {fmt_g(sigma_s, 3)} "
        f"1/time: ratio {fmt_g(ratio, 3)} (1/ε = {1 / eps:g})",
        how="exact simulation of the full model from the random initial point z0 = ("
        + ", ".join(fmt_g(v, 3) for v in z0)
        + "); h_s = min-matched manifold (ReducedModel.lift); slow rate = "
        "min over the ROM's regions of −max Re λ(M_r)",
        verdict=verdict_at_least(ratio, 10.0, 1.0),
        value=ratio,
    )
    return out


def write_data(data: Fig05Data, data_dir: Path) -> dict[str, list[Path]]:
    """``fig05_trajectory.csv``, ``fig05_manifolds.csv``, ``fig05_orbits.csv`` and ``fig06.csv``."""
    tr, X1, X2, Y1, hist = data.trajectory, data.X1, data.X2, data.Y1, data.history
    t6, tr6, rom6, d_man, d_rom = data.t6, data.full6, data.rom6, data.d_manifold, data.d_rom
    files5 = [
        write_csv(
            data_dir / "fig05_trajectory.csv",
            {"t": tr.t, **{n: tr.y_full[:, i] for i, n in enumerate(tr.output_names)}},
        ),
        write_csv(
            data_dir / "fig05_manifolds.csv",
            {
                "x1": X1.ravel(),
                "x2": X2.ravel(),
                "y1_min": Y1["min"].ravel(),
                "y1_max": Y1["max"].ravel(),
                "t_star": np.full(X1.size, data.t_star),
            },
        ),
        write_csv(
            data_dir / "fig05_orbits.csv",
            {
                "t": hist["full"].t,
                **{f"{v}_{n}": hist[v].y_full[:, i] for v in hist for i, n in enumerate(STATE_NAMES)},
            },
        ),
    ]
    files6 = [
        write_csv(
            data_dir / "fig06.csv",
            {
                "t": t6,
                "full_y1": tr6.y_full[:, 2],
                "full_y2": tr6.y_full[:, 3],
                "min_y1": rom6["min"].y_full[:, 2],
                "min_y2": rom6["min"].y_full[:, 3],
                "max_y1": rom6["max"].y_full[:, 2],
                "max_y2": rom6["max"].y_full[:, 3],
                "dist_manifold_min": d_man,
                "dist_rom_min": d_rom["min"],
                "dist_rom_max": d_rom["max"],
            },
        )
    ]
    return {"fig05": files5, "fig06": files6}


def plot_fig05(data: Fig05Data, ax=None):
    """Fig. 5 (3-D); ``ax``: a 3-D matplotlib axes, or None for a new figure."""
    from matplotlib.figure import Figure
    from matplotlib.lines import Line2D
    from matplotlib.patches import Patch

    eps, om = EPS, OMEGA_DAMPING
    tr, X1, X2, Y1, t_star = data.trajectory, data.X1, data.X2, data.Y1, data.t_star
    if ax is None:
        fig = Figure(figsize=(8.6, 7.0), layout="constrained")
        ax = fig.add_subplot(projection="3d")
    else:
        fig = ax.figure
    ax.plot_surface(X1, X2, Y1["max"], color="hotpink", alpha=0.35, lw=0, antialiased=True)
    ax.plot_surface(X1, X2, Y1["min"], color="deepskyblue", alpha=0.35, lw=0, antialiased=True)
    ax.plot(tr.y_full[:, 0], tr.y_full[:, 1], tr.y_full[:, 2], "k--", lw=0.7)
    yo = data.history["min"].y_full
    ax.plot(yo[:, 0], yo[:, 1], yo[:, 2], color="red", lw=2.2)
    ax.scatter([tr.y_full[-1, 0]], [tr.y_full[-1, 1]], [tr.y_full[-1, 2]], color="k", s=40, depthshade=False)
    if data.kink is not None:
        ax.plot(*data.kink.T, color="purple", lw=2.0)
    ax.set_xlabel("x1")
    ax.set_ylabel("x2")
    ax.set_zlabel("y1")
    ax.view_init(elev=18, azim=-40)
    handles = [
        Line2D([], [], color="k", ls="--", lw=0.8),
        Line2D([], [], color="k", marker="o", ls="none"),
        Line2D([], [], color="red", lw=2.2),
        Patch(color="deepskyblue", alpha=0.5),
        Patch(color="hotpink", alpha=0.5),
        Line2D([], [], color="purple", lw=2.0),
    ]
    labels = [
        "full trajectory from a random point",
        f"full state at t* = {t_star:.4g}",
        "periodic orbit of the CPWL ROM (min)",
        "PWL slow manifold at t*, min",
        "PWL slow manifold at t*, max",
        "kink: h_s,1⁺ = h_s,1⁻ at t*",
    ]
    fig.legend(handles, labels, loc="outside lower center", ncol=2, fontsize=9)
    fig.suptitle(f"Fig. 5 — projection on (x1, x2, y1), ε = {eps:g}, Ω = {om}", fontsize=11)
    return fig


def plot_fig06(data: Fig05Data, axes=None):
    """Fig. 6; ``axes``: 3 matplotlib axes (y1, y2, distances), or None for a new figure."""
    eps, om = EPS, OMEGA_DAMPING
    t6, tr6, rom6, d_man, d_rom = data.t6, data.full6, data.rom6, data.d_manifold, data.d_rom
    fig, axes = figure_axes(axes, 9.5, 7.2, 3, 1, sharex=True)
    for i, state in enumerate(("y1", "y2")):
        ax = axes[i, 0]
        plot_line(ax, t6, tr6.y_full[:, 2 + i], "full")
        plot_line(ax, t6, rom6["min"].y_full[:, 2 + i], "min", label="reconstruction by the CPWL ROM (min)")
        plot_line(ax, t6, rom6["max"].y_full[:, 2 + i], "max", label="reconstruction by the CPWL ROM (max)")
        ax.set_ylabel(state)
        ax.grid(alpha=0.3)
    axes[0, 0].legend(fontsize=9, loc="lower right")  # (the y1 curves run along the top)
    ax = axes[2, 0]
    ax.semilogy(t6, d_man, color="k", lw=1.5, label="|y − h_s(x, t)| along the full trajectory (min manifold)")
    ax.semilogy(t6, d_rom["min"], color=COLORS["min"], ls="--", lw=1.2, label="|y_full − y_ROM,min|")
    ax.semilogy(t6, d_rom["max"], color=COLORS["max"], ls="-.", lw=1.2, label="|y_full − y_ROM,max|")
    ax.set_ylabel("distance")
    ax.set_xlabel("t")
    ax.grid(alpha=0.3, which="both")
    ax.legend(fontsize=8, loc="upper right")
    fig.suptitle(f"Fig. 6 — fast convergence of y1, y2, ε = {eps:g}, Ω = {om}", fontsize=11)
    return fig


def _caption05(data: Fig05Data) -> str:
    eps, om = EPS, OMEGA_DAMPING
    return (
        f"Full trajectory (dashed) from the random initial point z0 = ({', '.join(fmt_g(v, 3) for v in data.z0)}) over "
        f"{data.settings.fig5_periods} forcing periods, its state at t* (black dot), the instantaneous PWL slow manifolds "
        "y1 = min/max(h_s,1⁺, h_s,1⁻)(x, t*) (sky blue: min, pink: max) and the periodic orbit of the min-matched "
        f"CPWL ROM (red), parameters (42), ε = {eps:g}, Ω = {om}."
    )


def _caption06(data: Fig05Data) -> str:
    return (
        "y1 and y2 along the full trajectory of Fig. 5 (black) and as reconstructed by the CPWL ROMs started from "
        "the same slow state (blue: min, orange: max); bottom: the distances on a log scale."
    )


STEP = paper_step(
    __name__,
    "Figs. 5–6: convergence to the slow manifolds (ε = 0.01)",
    FigureSpec(
        "fig05",
        "Fig. 5 — trajectory and the PWL slow manifolds",
        _caption05,
        "Instantaneous projection of the four-dimensional dynamics in the three-dimensional space (x1, x2, y1) of "
        "the computed PWL time-dependent manifolds (here depicted for t = t*) for ε = 0.01 and Ω = 0.94.",
        plot_fig05,
    ),
    FigureSpec(
        "fig06",
        "Fig. 6 — fast convergence of the fast variables",
        _caption06,
        "Fast convergence of the fast coordinates y1 and y2 along the full trajectory toward the same coordinates "
        "along the continuous PWL reduced systems with ε = 0.01, Ω = 0.94.",
        plot_fig06,
    ),
)
