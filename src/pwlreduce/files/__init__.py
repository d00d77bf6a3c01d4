"""Files: system files (TOML, one reader for every system) and FRC files (CSV/netCDF).

* :mod:`~pwlreduce.files.system_file` — :func:`read_system_file`, the symbolic and numeric
  system of a ``.toml`` file (blocks, regions, ``[[element]]`` tables);
* :mod:`~pwlreduce.files.element_tables` — the ``[[element]]`` tables of a system file;
* :mod:`~pwlreduce.files.frc_file` — writing and reading FRCs, and the error metrics between two
  of them (Eq. 60, ``--measure amplitude``).
"""

from .._util import lazy_exports

_EXPORTS = {
    "system_file": "read_system_file read_system_text load_system load_system_text SystemFile",
    "frc_file": "write_frc read_frc frc_error to_dataset stack_frcs",
}
__getattr__, __dir__, __all__ = lazy_exports(__name__, _EXPORTS)
