"""``pwlreduce warmup``: compile every kernel entry point once, ahead of the first real command.

The compiled kernel (:mod:`pwlreduce.engine._kernels`) is called from Python through four entry
points, ``propagate`` (every exact computation), ``dense_modal`` (sampled output),
``modal_prepare`` (the per-Ω data of a model's regions) and ``omega_sensitivity`` (the
continuation's ∂/∂Ω of a period map).  Each is
reached here through a tiny real computation — a flow, a period map with output watches and its
Ω-derivative, a Filippov run with sliding, a sampled simulation — so that numba compiles it into its on-disk cache
(about a minute on a 2-core machine) or, when the cache is current, only loads it.  Then the two
are compiled ahead of time into an extension module (:mod:`pwlreduce.engine._aot`), the same
computations are repeated through it and must give bit-identical results; from then on commands
load that module and never import numba (:mod:`pwlreduce.engine._jit`).  It also byte-compiles
the package (``compileall``: Python reads ``.pyc`` files even where ``PYTHONDONTWRITEBYTECODE``
keeps it from writing them).  ``make`` runs this once after installing.
"""

from __future__ import annotations

import time

from ._common import _add_command, _print_json, add_json

HELP = "compile the kernels ahead of the first command (run once after installing)"
DESCRIPTION = (
    "Compile, or load from numba's on-disk cache, every entry point of the exact kernel by\n"
    "running a tiny real computation through each (a flow, a period map with output watches and\n"
    "its Ω-derivative, a Filippov run with sliding, a sampled simulation); compile them ahead of\n"
    "time into an extension module (checked bit for bit against the JIT on the same\n"
    "computations), so that later commands do not import numba; byte-compile the package's\n"
    "modules; print what was done and how long it took.  Run once after installing (make does).\n"
    "PWLREDUCE_NO_AOT=1 makes every command use numba's JIT instead of the ahead-of-time module."
)

#: the entry points of the kernel that Python calls (see the module docstring)
ENTRY_POINTS = ("propagate", "dense_modal", "modal_prepare", "omega_sensitivity")


def add(subparsers) -> None:
    """Add ``pwlreduce warmup`` to ``subparsers``."""
    p = _add_command(subparsers, "warmup", _cmd_warmup, HELP, DESCRIPTION)
    p.add_argument("--no-aot", action="store_true", help="do not build the ahead-of-time module")
    add_json(p, "instead of the table")


def _steps():
    """(label, function) of the warm-up computations; each returns (short text, result array)."""
    import numpy as np

    from ..branches._sensitivity import omega_family, period_map_omega_derivative
    from ..engine import flow, simulate
    from ..models.catalog import load
    from ..periodic import PeriodMap
    from ..reduction.build import build_model

    full = build_model(load("bilinear-stiffness", symbolic=False).system, "full", 1)
    rt = full.runtime(1.0)
    z0 = np.zeros(rt.n_states)
    # the discontinuous ROM of the README's sliding example: Filippov sliding within 50 time units
    damp = load("bilinear-damping", values={"c_plus": 0.01, "c_minus": 1.8}, eps=0.01, symbolic=False).system
    disc = build_model(damp, "discontinuous", 1)

    def _flow():
        res = flow(rt, z0, 0.0, 2 * rt.period, jacobian=True)
        return f"{len(res.events)} events", np.concatenate([res.z1, res.Phi.ravel(), [e.t for e in res.events]])

    def _period_map():
        res = PeriodMap(rt).run(z0, 3, jacobian=True, record=1)
        # and its Ω-derivative, as the continuation takes it (omega_sensitivity)
        dz = period_map_omega_derivative(rt, res.run, omega_family(full)(rt.omega))
        values = np.concatenate([res.z_end, res.Phi.ravel(), res.maxima, res.minima, dz])
        return f"max x1 = {res.maxima[0]:.4g}", values

    def _filippov():
        tr = simulate(disc, (0.0, 50.0), omega=0.94, n_samples=50)
        edges = [x for a, b, _ in tr.sliding_intervals for x in (a, b)]
        return f"{len(tr.sliding_intervals)} sliding intervals", np.concatenate([tr.y_full.ravel(), edges])

    def _dense():
        tr = simulate(full, (0.0, 5.0), omega=1.0, n_samples=20)
        return f"{len(tr.t)} samples", tr.y_full.ravel()

    return [
        ("flow with Jacobian (full bilinear-stiffness, 2 periods)", _flow),
        ("period map with watches (3 periods, Jacobian, dz/dΩ)", _period_map),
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


def _counts(fn) -> tuple[int, int]:
    """(signatures loaded from numba's cache, signatures compiled) of a dispatcher so far."""
    st = getattr(fn, "stats", None)
    if st is None:
        return 0, 0
    return sum(st.cache_hits.values()), sum(st.cache_misses.values())


def _run_steps(steps, K) -> list[dict]:
    rows = []
    for label, fn in steps:
        before = {n: _counts(getattr(K, n)) for n in ENTRY_POINTS}
        t0 = time.perf_counter()
        text, values = fn()
        dt = time.perf_counter() - t0
        did = []
        for name in ENTRY_POINTS:
            (h0, m0), (h1, m1) = before[name], _counts(getattr(K, name))
            if m1 > m0:
                did.append(f"{name} compiled")
            elif h1 > h0:
                did.append(f"{name} loaded from the cache")
        rows.append({"step": label, "seconds": dt, "kernel": did, "result": text, "values": values})
    return rows


def _build_aot(steps, K, rows) -> dict:
    """Build the ahead-of-time module, repeat the steps through it, keep it only if bit-identical."""
    import importlib

    import numpy as np

    from ..engine import _aot, _jit

    t0 = time.perf_counter()
    try:
        path = _aot.build()
        mod = importlib.import_module(f"pwlreduce.engine.{_jit.aot_module_name()}")
    except (RuntimeError, ImportError, OSError) as exc:
        return {"status": "not built", "message": str(exc), "seconds": time.perf_counter() - t0}
    saved = {n: getattr(K, n) for n in ENTRY_POINTS}
    try:
        for name in ENTRY_POINTS:
            setattr(K, name, getattr(mod, name))
        same = all(np.array_equal(fn()[1], row["values"], equal_nan=True) for (_, fn), row in zip(steps, rows))
    finally:
        for name, fn in saved.items():
            setattr(K, name, fn)
    if not same:
        path.unlink(missing_ok=True)
        return {
            "status": "removed",
            "message": "its results differ from the JIT's",
            "seconds": time.perf_counter() - t0,
        }
    _aot.remove_stale()
    return {"status": "built", "path": str(path), "seconds": time.perf_counter() - t0}


def _cmd_warmup(args) -> int:
    t_start = time.perf_counter()
    t_bytes, bytes_ok = _byte_compile()
    steps = _steps()
    from ..engine import _jit
    from ..engine import _kernels as K

    t_setup = time.perf_counter() - t_start - t_bytes
    rows = _run_steps(steps, K)
    if _jit.AOT is not None:
        aot = {"status": "loaded", "path": _jit.AOT.__file__, "seconds": 0.0}
    elif args.no_aot:
        aot = {"status": "skipped", "message": "--no-aot", "seconds": 0.0}
    else:
        aot = _build_aot(steps, K, rows)
    total = time.perf_counter() - t_start
    cache = getattr(getattr(K.propagate, "stats", None), "cache_path", None)
    summary = {}
    for name in ENTRY_POINTS:
        fn = getattr(K, name)
        loaded, compiled = _counts(fn)
        summary[name] = {"signatures": len(getattr(fn, "signatures", ())), "loaded": loaded, "compiled": compiled}
    for row in rows:
        del row["values"]
    if args.json:
        _print_json(
            {
                "numba_cache": cache,
                "byte_compiled": bytes_ok,
                "byte_compile_seconds": t_bytes,
                "setup_seconds": t_setup,
                "steps": rows,
                "entry_points": summary,
                "aot": aot,
                "total_seconds": total,
            }
        )
        return 0
    where = f"numba JIT, cache {cache}" if cache else "ahead-of-time module, numba not imported"
    print(f"warmup: the kernels of pwlreduce.engine._kernels ({where})")
    note = "" if bytes_ok else "  (some modules could not be written: read-only install?)"
    print(f"  {'byte-compile the pwlreduce modules':<58} {t_bytes:7.2f} s{note}")
    print(f"  {'imports and model set-up':<58} {t_setup:7.2f} s")
    for row in rows:
        done = ", ".join(row["kernel"]) or ("ahead-of-time kernel" if not cache else "kernels already loaded")
        print(f"  {row['step']:<58} {row['seconds']:7.2f} s  {done}; {row['result']}")
    if cache:
        parts = [
            f"{name}: {s['signatures']} signature(s), {s['loaded']} loaded, {s['compiled']} compiled"
            for name, s in summary.items()
        ]
        print(f"  numba entry points: {'; '.join(parts)}")
    detail = aot.get("path") or aot.get("message", "")
    print(f"  {'ahead-of-time module: ' + aot['status']:<58} {aot['seconds']:7.2f} s  {detail}")
    print(f"  total {total:.2f} s")
    return 0
