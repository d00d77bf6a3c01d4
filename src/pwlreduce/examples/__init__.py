"""The example system files shipped with pwlreduce (package data), usable from any directory.

``mixed_switch.toml`` is the system of the tutorial (``[regions]`` format, switching on a mix of a
slow and a fast state), ``quarter_car.toml`` the quarter car of the paper's Sect. 2 (``[blocks]``
format), ``clearance.toml`` the oscillator of Sect. 5 with a symmetric clearance: two
piecewise-linear elements with offsets ±δ (``[[element]]`` tables on ``[blocks]`` of the linear
part), ``quarter_car_bump.toml`` a quarter car with a bilinear damper and a bump stop (a user's
system of issue 21: a fast and a slow element).  In a source checkout, ``examples/*.toml`` are links to these files.

From Python::

    from pwlreduce.examples import example_path
    from pwlreduce.files.system_file import read_system_file

    sf = read_system_file(example_path("mixed_switch.toml"))

From a shell, ``python -m pwlreduce.examples`` lists the files and ``python -m pwlreduce.examples
NAME... [--to DIR]`` copies them into the current directory (or DIR), to be used as
``pwlreduce derive --system NAME`` (the command: :mod:`pwlreduce.cli.examples`).
"""

from __future__ import annotations

import shutil
from importlib import resources
from pathlib import Path

from ..errors import ParameterError

__all__ = ["example_names", "example_path", "copy_examples"]


def example_names() -> list[str]:
    """The names of the shipped example files, sorted (e.g. ``["mixed_switch.toml", ...]``)."""
    return sorted(p.name for p in resources.files(__name__).iterdir() if p.name.endswith(".toml"))


def example_path(name: str) -> Path:
    """The file-system path of the shipped example file ``name``.

    Parameters
    ----------
    name : str
        A file name from :func:`example_names`, e.g. ``"mixed_switch.toml"``.

    Returns
    -------
    pathlib.Path
        Its path inside the installed package (a regular file: pwlreduce is never imported from
        a zip archive).

    Raises
    ------
    ParameterError
        If ``name`` is not one of the shipped example files.
    """
    names = example_names()
    if name not in names:
        raise ParameterError(f"example_path: name must be one of {', '.join(names)}; got {name!r}")
    return Path(str(resources.files(__name__) / name))


def copy_examples(names: list[str], to: str | Path = ".") -> list[Path]:
    """Copy shipped example files into the directory ``to``; returns the new paths.

    Raises
    ------
    ParameterError
        If a name is not one of the shipped example files.
    OSError
        If ``to`` is not a writable directory.
    """
    sources = [example_path(n) for n in names]
    return [Path(shutil.copyfile(src, Path(to) / src.name)) for src in sources]
