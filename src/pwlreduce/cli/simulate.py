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


def _listed_events(tr):
    """The events of ``tr`` that --events lists (:data:`_SIM_EVENT_KINDS`), lazily."""
    return (e for e in tr.events if e.kind in _SIM_EVENT_KINDS)


def _events_csv(tr):
    """A writer of the --events CSV (t,surface,kind,element) for :meth:`_Outputs.write`: the rows are
    formatted and written :data:`EVENT_CHUNK` at a time, so the text of all the events is never held
    in memory at once (the file is the same as one ``writerows`` of every row)."""
    import csv

    def save(path):
        with open(path, "w", newline="") as fh:
            w = csv.writer(fh)
            w.writerow(["t", "surface", "kind", "element"])
            chunk: list[tuple[str, str, str, str]] = []
            for e in _listed_events(tr):
                chunk.append((repr(float(e.t)), e.surface_name, e.kind, tr.element_of(e) or ""))
                if len(chunk) >= EVENT_CHUNK:
                    w.writerows(chunk)
                    chunk.clear()
            w.writerows(chunk)

    return save


def _cmd_simulate(args) -> int:
    from ..engine import simulate
    from ..reduction.build import build_model

    outputs = _Outputs(
        ("--out", args.out), ("--events", args.events), ("--plot", args.plot), inputs=[("--system", args.system)]
    )
    system = _load_system(args)
    model = build_model(system, resolve_variant(system, args.variant, args.order, [args.omega]), args.order)
    warn_composition(model)
    z0 = _sim_initial_state(args.x0, model, system)
    # samples of t, the model state and the lifted full state (and one working copy of each)
    check_memory(
        2 * 8 * args.samples * (1 + model.n_states + system.n_states),
        f"--samples {args.samples}",
        "give fewer --samples (or --force)",
        args.force,
    )
    tr = simulate(model, (0.0, args.t_end), z0, omega=args.omega, n_samples=args.samples, max_events=args.max_events)
    outputs.write(
        args.out,
        _sim_csv(
            ["t", *tr.output_names], ([repr(float(t)), *(repr(float(v)) for v in y)] for t, y in zip(tr.t, tr.y_full))
        ),
    )
    if args.events:
        outputs.write(args.events, _events_csv(tr))
    by_element: dict[str, int] = {}
    n_internal = 0
    for e in _listed_events(tr):  # (one pass, nothing kept: a long run has 1e5 events)
        if e.kind == "crossing":
            element = tr.element_of(e)
            if element is None:
                n_internal += 1
            else:
                by_element[element] = by_element.get(element, 0) + 1
    n_cross = n_internal + sum(by_element.values())
    print(
        f"simulate: {model.variant} model of {system.name}, Ω = {args.omega:g}, ε = {system.eps:g}, t = 0 … {args.t_end:g}"
    )
    for line in _variant_lines(model):
        print(line)
    print(f"  {len(tr.t)} samples of {', '.join(tr.output_names)} -> {args.out}")
    print(
        f"  {n_cross} crossings, {len(tr.sliding_intervals)} sliding intervals (total sliding time {tr.sliding_time():.6g})"
        + (f" -> {args.events}" if args.events else "")
    )
    if by_element or n_internal:
        parts = [f"{name} {k}" for name, k in by_element.items()]
        if n_internal:
            parts.append(f"{n_internal} of the ROM's internal surfaces (no switching of the system)")
        print("  crossings by element: " + ", ".join(parts))
    if args.plot:
        _sim_plot(tr, args, model, outputs, system)
        print(f"  plot: {args.plot}")
    return 0


def _sim_plot(tr, args, model, outputs, system) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    names = tr.output_names
    fig, axes = plt.subplots(len(names), 1, figsize=(8, 1.7 * len(names) + 0.6), sharex=True, squeeze=False)
    for i, (ax, name) in enumerate(zip(axes[:, 0], names)):
        ax.plot(tr.t, tr.y_full[:, i], lw=1.0)
        for a, b, _ in tr.sliding_intervals:
            ax.axvspan(a, b, color="tab:red", alpha=0.3, lw=0.8)
        ax.set_ylabel(name)
    axes[-1, 0].set_xlabel("t (the model's time unit: pwlreduce models MODEL)")
    title = f"{system.name}: {model.variant} model, ε = {system.eps:g}, Ω = {args.omega:g}"
    if tr.sliding_intervals:
        title += f" (sliding shaded: {len(tr.sliding_intervals)} intervals)"
    axes[0, 0].set_title(title)
    fig.tight_layout()
    try:
        outputs.write(args.plot, lambda path: fig.savefig(path, dpi=120))
    finally:
        plt.close(fig)
