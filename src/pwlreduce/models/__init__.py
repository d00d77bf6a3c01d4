"""The shipped models: the paper's two systems, the vehicles and oscillators with several elements,
and the chain of n_elements dampers (each also a command-line model name).

* :mod:`~pwlreduce.models.paper` — the quarter car with bilinear damping (Sect. 2) and the
  oscillator with bilinear stiffness (Sect. 5), numeric and symbolic, and the registry of every
  model (:func:`get_model`, ``MODELS``);
* :mod:`~pwlreduce.models.vehicles` — the half car, the full car and the clearance oscillator;
* :mod:`~pwlreduce.models.chain` — a chain of masses with bilinear dampers (any size);
* :mod:`~pwlreduce.models.catalog` — building a model by name or from a system file.
"""

from .._util import lazy_exports

_EXPORTS = {
    "paper": "bilinear_damping bilinear_damping_symbolic bilinear_stiffness bilinear_stiffness_symbolic ModelSpec MODELS get_model",
    "vehicles": "half_car full_car clearance VEHICLE_EPS CLEARANCE_EPS",
    "chain": "chain_symbolic chain_from_values",
}
__getattr__, __dir__, __all__ = lazy_exports(__name__, _EXPORTS)
