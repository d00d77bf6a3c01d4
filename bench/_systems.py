"""The systems the engine benchmarks take by name (``NAME:VARIANT`` lists): a catalogue model, an
example system file or a held-out system of ``bench/holdout/`` (without its ``.toml``), at ε = 0.01,
and the frequency of their one-frequency runs."""

from __future__ import annotations

from pathlib import Path

HERE = Path(__file__).resolve().parent

#: the frequency of a model's one-frequency runs (near its main resonance; 1.1 otherwise)
OMEGA = {"half-car": 0.95, "clearance": 1.375, "quarter_car_bump": 1.38, "full-car": 1.0}


def system(name: str, eps: float = 0.01):
    """The system called ``name`` at ``eps``: a held-out file, an example file or a catalogue model."""
    from pwlreduce.examples import example_path
    from pwlreduce.files.system_file import read_system_file
    from pwlreduce.models.catalog import system_builder

    held_out = HERE / "holdout" / f"{name}.toml"
    if held_out.exists():
        return read_system_file(held_out).build(eps)
    try:
        return read_system_file(example_path(f"{name}.toml")).build(eps)
    except Exception:  # not an example file: a catalogue model
        _, build = system_builder(name)
        return build(eps, {})
