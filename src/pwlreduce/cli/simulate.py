"""``pwlreduce simulate``: time histories with the exact event-driven simulator (pwlreduce.engine)."""

from __future__ import annotations

import argparse

from .._util import check_memory
from ..errors import ParameterError
from ._common import (
    VARIANT_HELP,
    _add_command,
    _integer,
    _load_system,
    _Outputs,
    _positive_float,
    _variant_lines,
    add_omega,
    add_out,
    add_plot,
    add_variant,
    resolve_variant,
    warn_composition,
)

HELP = "time history of the full model or a reduced model (Filippov sliding for 'discontinuous')"
DESCRIPTION = (
    "Simulate a model under its harmonic forcing with the exact event-driven simulator, from\n"
    "t = 0 (forcing phase 0) to --t-end, and write the time history of all full-model states\n"
    "(for a ROM: its slow states and the lifted fast states) to --out as CSV with the header\n"
    "t,x1,x2,...,y1,y2,...  The discontinuous ROM (Eq. 20) is a Filippov system: its sliding\n"
    "motions are followed (and lifted with the Filippov weight α); --events lists the crossings\n"
    "and sliding intervals as rows t,surface,kind,element with kind crossing, sliding-start or\n"
    "sliding-end (surface: the switching function's name; element: the system element whose\n"
    "switching it is, empty for a reduced model's internal surface, where the ROM changes the\n"
    "piece it takes, such as h+ - h- of a min/max matching; grazings and departures from a\n"
    "repulsive sliding set are not listed).\n\n"
    "  pwlreduce simulate bilinear-damping --variant discontinuous --eps 0.01 \\\n"
    "      --set c_plus=0.01,c_minus=1.8 --omega 0.94 --t-end 200 --out traj.csv --events events.csv"
)

# -- simulate (pwlreduce.engine; Filippov sliding for the discontinuous ROM) ------------------
#: event kinds written to --events (grazings and repulsive departures are left out)
_SIM_EVENT_KINDS = ("crossing", "sliding-start", "sliding-end")


def _sim_vector(text: str) -> list[float]:
    try:
        values = [float(v) for v in text.split(",") if v.strip()]
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected comma-separated numbers v1,v2,..., got {text!r}") from None
    if not values or any(v != v or v in (float("inf"), float("-inf")) for v in values):
        raise argparse.ArgumentTypeError(f"expected finite comma-separated numbers v1,v2,..., got {text!r}")
    return values


def add(subparsers) -> None:
    """Add ``pwlreduce simulate`` to ``subparsers``."""
    p = _add_command(subparsers, "simulate", _cmd_simulate, HELP, DESCRIPTION, model_args=True)
    g = p.add_argument_group("simulation")
    add_variant(g, f"the model: {VARIANT_HELP}", required=True)
    add_omega(g)
    g.add_argument(
        "--t-end",
        metavar="T",
        type=_positive_float,
        required=True,
        help="end time, in the model's time units (the run starts at t = 0)",
    )
    g.add_argument(
        "--x0",
        metavar="v1,v2,...",
        type=_sim_vector,
        default=None,
        help="initial model state (default: rest), e.g. --x0 -0.17,0 (or --x0=-0.17,0); for a ROM its slow states "
        "(a full state is accepted: "
        "its slow components are used); states in the model's order, slow states first, then fast "
        "(a --system file's [regions] order is not kept: x,q,v with q fast gives x,v,q)",
    )
    g.add_argument(
        "--samples", metavar="N", type=_integer(2), default=2000, help="equally spaced samples (default 2000)"
    )
    g.add_argument(
        "--max-events",
        metavar="N",
        type=_integer(1),
        default=100_000,
        help="the event budget: the run stops with an error after N switching events (default 100000; a long "
        "run with a normal switching rate may need more, a chattering one is caught by it)",
    )
    out = p.add_argument_group("output")
    add_out(out, "time history (CSV)")
    out.add_argument(
        "--events",
        metavar="FILE",
        default=None,
        help="events and sliding intervals (CSV t,surface,kind,element; element empty: a surface internal to the ROM)",
    )
    add_plot(out, "draw the time histories (PNG), sliding shaded")
    p.add_argument(
        "--force",
        action="store_true",
        help="run even when the time history is estimated beyond the memory budget (half the RAM)",
    )


def _sim_initial_state(x0, model, system):
    if x0 is None:
        return None
    n = model.n_states
    if len(x0) == n:
        return x0
    if model.n_states != system.n_states and len(x0) == system.n_states:
        by_name = dict(zip(system.state_names, x0))
        return [by_name[name] for name in model.state_names]
    raise ParameterError(
        f"--x0 must have {n} values (the states {', '.join(model.state_names)} of the {model.variant} model)"
        + (f" or {system.n_states} (a full state)" if n != system.n_states else "")
        + f", got {len(x0)}"
    )


def _sim_csv(header, rows):
    """A writer of the CSV rows into an open text file (for :meth:`_Outputs.write`)."""
    import csv

    def save(path):
        with open(path, "w", newline="") as fh:
            w = csv.writer(fh)
            w.writerow(header)
            w.writerows(rows)

    return save


#: rows of --events formatted and written at a time
EVENT_CHUNK = 4096
#: a long run is simulated in windows of this many forcing periods, each from the state the last
#: one ended in (the flow is exact, so the windows join to round-off): its events go to --events
#: window by window and are not all held in memory
WINDOW_PERIODS = 2000


class _Run:
    """What ``simulate`` reports of a run made in windows: the samples (t, lifted state), the
    sliding intervals (joined across the windows' boundaries) and the crossings by element."""

    def __init__(self, model, system, args):
        import numpy as np

        self.model, self.system, self.args = model, system, args
        self.z0 = _sim_initial_state(args.x0, model, system)  # (checked before any work)
        self.t_eval = np.linspace(0.0, args.t_end, args.samples)
        T = 2 * np.pi / args.omega
        n = max(1, int(np.ceil(args.t_end / (WINDOW_PERIODS * T))))
        self.edges = np.linspace(0.0, args.t_end, n + 1)
        self.t: list = []
        self.y: list = []
        self.sliding: list[tuple[float, float, int]] = []
        self.by_element: dict[str, int] = {}
        self.n_internal = 0
        self.output_names: tuple[str, ...] = ()

    def run(self, write_rows=None) -> None:
        """Simulate window by window; ``write_rows(rows)`` gets each window's --events rows
        (t,surface,kind,element) :data:`EVENT_CHUNK` at a time."""
        import numpy as np

        from ..engine import simulate

        z = self.z0
        budget = self.args.max_events  # (for the whole run, as one simulate call has it)
        last = len(self.edges) - 2
        for w, (ta, tb) in enumerate(zip(self.edges[:-1], self.edges[1:])):
            inside = (self.t_eval >= ta) & ((self.t_eval < tb) if w < last else (self.t_eval <= tb))
            t_eval = self.t_eval[inside] if inside.any() else np.array([tb])
            tr = simulate(self.model, (ta, tb), z, omega=self.args.omega, t_eval=t_eval, max_events=max(budget, 1))
            budget -= tr.n_events
            self.output_names = tr.output_names
            if inside.any():
                self.t.append(tr.t)
                self.y.append(tr.y_full)
            joined = self._join_sliding(tr, ta, w)
            chunk: list[tuple[str, str, str, str]] = []
            for e in tr.events:
                if e.kind not in _SIM_EVENT_KINDS or (joined and e.kind == "sliding-start" and e.t == ta):
                    continue  # (a sliding motion that went on across the windows' boundary)
                if e.kind == "crossing":
                    element = tr.element_of(e)
                    if element is None:
                        self.n_internal += 1
                    else:
                        self.by_element[element] = self.by_element.get(element, 0) + 1
                if write_rows is not None:
                    chunk.append((repr(float(e.t)), e.surface_name, e.kind, tr.element_of(e) or ""))
                    if len(chunk) >= EVENT_CHUNK:
                        write_rows(chunk)
                        chunk = []
            if write_rows is not None and chunk:
                write_rows(chunk)
            z = tr.z_end

    def _join_sliding(self, tr, ta: float, w: int) -> bool:
        """Add the window's sliding intervals; True if its first one continues the last window's."""
        intervals = list(tr.sliding_intervals)
        joined = bool(
            w and intervals and self.sliding and self.sliding[-1][1] == ta and intervals[0][0] == ta
            and intervals[0][2] == self.sliding[-1][2]
        )  # fmt: skip
        if joined:
            a, _, j = self.sliding.pop()
            intervals[0] = (a, intervals[0][1], j)
        self.sliding.extend(intervals)
        return joined

    @property
    def samples(self):
        """(t (n_t,), lifted state (n_t, n_out)) of every window."""
        import numpy as np

        return np.concatenate(self.t), np.concatenate(self.y)

    def sliding_time(self) -> float:
        return float(sum(b - a for a, b, _ in self.sliding))


def _events_csv(run: _Run):
    """A writer of the --events CSV (t,surface,kind,element) for :meth:`_Outputs.write` that runs
    the simulation: each window's rows are written as the window ends, :data:`EVENT_CHUNK` at a
    time, so neither the events nor their text are held for the whole run."""
    import csv

    def save(path):
        with open(path, "w", newline="") as fh:
            w = csv.writer(fh)
            w.writerow(["t", "surface", "kind", "element"])
            run.run(w.writerows)

    return save


def _cmd_simulate(args) -> int:
    from ..reduction.build import build_model

    outputs = _Outputs(
        ("--out", args.out), ("--events", args.events), ("--plot", args.plot), inputs=[("--system", args.system)]
    )
    system = _load_system(args)
    model = build_model(system, resolve_variant(system, args.variant, args.order, [args.omega]), args.order)
    warn_composition(model)
    # samples of t, the model state and the lifted full state (and one working copy of each)
    check_memory(
        2 * 8 * args.samples * (1 + model.n_states + system.n_states),
        f"--samples {args.samples}",
        "give fewer --samples (or --force)",
        args.force,
    )
    run = _Run(model, system, args)
    if args.events:
        outputs.write(args.events, _events_csv(run))
    else:
        run.run()
    t, y = run.samples
    outputs.write(
        args.out,
        _sim_csv(["t", *run.output_names], ([repr(float(ti)), *(repr(float(v)) for v in yi)] for ti, yi in zip(t, y))),
    )
    n_cross = run.n_internal + sum(run.by_element.values())
    print(
        f"simulate: {model.variant} model of {system.name}, Ω = {args.omega:g}, ε = {system.eps:g}, t = 0 … {args.t_end:g}"
    )
    for line in _variant_lines(model):
        print(line)
    print(f"  {len(t)} samples of {', '.join(run.output_names)} -> {args.out}")
    print(
        f"  {n_cross} crossings, {len(run.sliding)} sliding intervals (total sliding time {run.sliding_time():.6g})"
        + (f" -> {args.events}" if args.events else "")
    )
    if run.by_element or run.n_internal:
        parts = [f"{name} {k}" for name, k in run.by_element.items()]
        if run.n_internal:
            parts.append(f"{run.n_internal} of the ROM's internal surfaces (no switching of the system)")
        print("  crossings by element: " + ", ".join(parts))
    if args.plot:
        _sim_plot(run, args, model, outputs, system)
        print(f"  plot: {args.plot}")
    return 0


def _sim_plot(run: _Run, args, model, outputs, system) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    names = run.output_names
    t, y = run.samples
    fig, axes = plt.subplots(len(names), 1, figsize=(8, 1.7 * len(names) + 0.6), sharex=True, squeeze=False)
    for i, (ax, name) in enumerate(zip(axes[:, 0], names)):
        ax.plot(t, y[:, i], lw=1.0)
        for a, b, _ in run.sliding:
            ax.axvspan(a, b, color="tab:red", alpha=0.3, lw=0.8)
        ax.set_ylabel(name)
    axes[-1, 0].set_xlabel("t (the model's time unit: pwlreduce models MODEL)")
    title = f"{system.name}: {model.variant} model, ε = {system.eps:g}, Ω = {args.omega:g}"
    if run.sliding:
        title += f" (sliding shaded: {len(run.sliding)} intervals)"
    axes[0, 0].set_title(title)
    fig.tight_layout()
    try:
        outputs.write(args.plot, lambda path: fig.savefig(path, dpi=120))
    finally:
        plt.close(fig)
