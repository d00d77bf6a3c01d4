"""``pwlreduce warmup``: compile (or load from numba's cache) every kernel entry point once.

The compiled kernel (:mod:`pwlreduce.simulate._kernels`) is called from Python through two entry
points, ``propagate`` (every exact computation) and ``dense_modal`` (sampled output).  Each is
reached here through a tiny real computation — a flow, a period map with output watches, a
Filippov run with sliding, a sampled simulation — so that numba compiles it into its on-disk cache
(about a minute on a 2-core machine) or, when the cache is current, only loads it.  It also
byte-compiles the package's modules (``compileall``; Python reads the ``.pyc`` files even where
``PYTHONDONTWRITEBYTECODE`` keeps it from writing them, and an editable install writes none).
``make`` runs this once after installing, so that a user's first command compiles nothing.
"""

from __future__ import annotations

import time

from ._common import _PARSER_KW, _print_json

#: the entry points of the kernel that Python calls (see the module docstring)
ENTRY_POINTS = ("propagate", "dense_modal")


def _add_warmup(subparsers) -> None:
    p = subparsers.add_parser(
        "warmup",
        help="compile the numba kernels into their cache (run once after installing)",
        description=(
            "Compile, or load from numba's on-disk cache, every entry point of the exact kernel by\n"
            "running a tiny real computation through each (a flow, a period map with output watches,\n"
            "a Filippov run with sliding, a sampled simulation), byte-compile the package's modules,\n"
            "and print what was compiled or loaded and how long it took.  Run once after installing\n"
            "(make does), so that the first real command compiles nothing (compiling the kernel takes\n"
            "about a minute; loading it well under a second)."
        ),
        **_PARSER_KW,
    )
    p.add_argument("--json", action="store_true", help="print one JSON object instead of the table")
    p.set_defaults(func=_cmd_warmup)


def _steps():
    """(label, function) of the warm-up computations, in order; each returns a short result text."""
    import numpy as np

    from ..catalog import load
    from ..periodic import PeriodMap
    from ..reduce import build_model
    from ..simulate import flow, simulate

    full = build_model(load("bilinear-stiffness", symbolic=False).system, "full", 1)
    rt = full.runtime(1.0)
    z0 = np.zeros(rt.n_states)
    # the discontinuous ROM of the README's sliding example: Filippov sliding within 50 time units
    damp = load("bilinear-damping", values={"c_plus": 0.01, "c_minus": 1.8}, eps=0.01, symbolic=False).system
    disc = build_model(damp, "discontinuous", 1)

    def _flow():
        res = flow(rt, z0, 0.0, 2 * rt.period, jacobian=True)
        return f"{len(res.events)} events"

    def _period_map():
        res = PeriodMap(rt).run(z0, 3, jacobian=True, record=1)
        return f"max x1 = {res.maxima[0]:.4g}"

    def _filippov():
        tr = simulate(disc, (0.0, 50.0), omega=0.94, n_samples=50)
        return f"{len(tr.sliding_intervals)} sliding intervals"

    def _dense():
        tr = simulate(full, (0.0, 5.0), omega=1.0, n_samples=20)
        return f"{len(tr.t)} samples"

    return [
        ("flow with Jacobian (full bilinear-stiffness, 2 periods)", _flow),
        ("period map with watches (3 periods, Jacobian)", _period_map),
        ("Filippov run with sliding (discontinuous ROM)", _filippov),
        ("dense output (simulate, 20 samples)", _dense),
    ]


def _byte_compile() -> tuple[float, bool]:
    """Byte-compile the pwlreduce package in place: (seconds, every module compiled)."""
    import compileall
    from pathlib import Path

    from .. import __file__ as package_init

    t0 = time.perf_counter()
    ok = bool(compileall.compile_dir(Path(package_init).parent, quiet=2, workers=1))
    return time.perf_counter() - t0, ok


def _dispatchers():
    from ..simulate import _kernels as K

    return {name: getattr(K, name) for name in ENTRY_POINTS}


def _counts(disp) -> tuple[int, int]:
    """(signatures loaded from the cache, signatures compiled) so far."""
    st = disp.stats
    return sum(st.cache_hits.values()), sum(st.cache_misses.values())


def _cmd_warmup(args) -> int:
    t_start = time.perf_counter()
    t_bytes, bytes_ok = _byte_compile()
    steps = _steps()
    disps = _dispatchers()
    t_setup = time.perf_counter() - t_start - t_bytes
    rows = []
    for label, fn in steps:
        before = {n: _counts(d) for n, d in disps.items()}
        t0 = time.perf_counter()
        result = fn()
        dt = time.perf_counter() - t0
        did = []
        for name, disp in disps.items():
            (h0, m0), (h1, m1) = before[name], _counts(disp)
            if m1 > m0:
                did.append(f"{name} compiled")
            elif h1 > h0:
                did.append(f"{name} loaded from the cache")
        rows.append({"step": label, "seconds": dt, "kernel": did, "result": result})
    total = time.perf_counter() - t_start
    cache = next(iter(disps.values())).stats.cache_path
    summary = {
        name: {"signatures": len(d.signatures), "loaded": _counts(d)[0], "compiled": _counts(d)[1]}
        for name, d in disps.items()
    }
    if args.json:
        _print_json({"cache": cache, "byte_compiled": bytes_ok, "byte_compile_seconds": t_bytes,
                     "setup_seconds": t_setup, "steps": rows, "entry_points": summary,
                     "total_seconds": total})
        return 0
    print(f"warmup: numba kernels of pwlreduce.simulate._kernels (cache: {cache})")
    note = "" if bytes_ok else "  (some modules could not be written: read-only install?)"
    print(f"  {'byte-compile the pwlreduce modules':<58} {t_bytes:7.2f} s{note}")
    print(f"  {'imports and model set-up':<58} {t_setup:7.2f} s")
    for row in rows:
        note = ", ".join(row["kernel"]) or "kernels already loaded"
        print(f"  {row['step']:<58} {row['seconds']:7.2f} s  {note}; {row['result']}")
    parts = [f"{name}: {s['signatures']} signature(s), {s['loaded']} loaded, {s['compiled']} compiled"
             for name, s in summary.items()]
    print(f"  entry points: {'; '.join(parts)}")
    print(f"  total {total:.2f} s")
    return 0


add = _add_warmup
