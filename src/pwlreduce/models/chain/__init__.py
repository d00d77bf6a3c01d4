"""n-DOF slow–fast CPWL chains: the quarter car of Sect. 2 generalised.

The mechanical model
--------------------
``n_slow`` heavy bodies i = 1..N_s (mass m, displacement X_i) in series, neighbours connected by
a spring k and a damper c (link i joins bodies i and i+1).  The chain is *free*: body 1 is not
attached to a frame, so the bodies are carried by the wheels only (this is what makes the
quarter car the case N_s = N_f = 1).  A frame appears only as the anchor of a nonlinear spring
with ``at=0`` (below).

``n_fast ≤ n_slow`` light wheels j = 1..N_f (mass εm, displacement z_j), wheel j under body
b(j) = 1 + ⌊(j − 1) N_s / N_f⌋ (evenly spread, wheel 1 under body 1, at most one wheel per
body), each with a suspension spring k and damper c to its body and a stiff tire spring k/ε to
the ground ε r(t), r(t) = R sin Ωt (all wheels in phase; the ground displacement is ε r as in
Eq. 2, so that the tire force is −(k/ε) z_j + k r).

Equations of motion (Eqs. 1–2 for one body and one wheel)::

    m Ẍ_i     = − Σ_links [k_l (X_i − X_l) + c (Ẋ_i − Ẋ_l)] − Σ_{j: b(j)=i} [k (X_i − z_j) + c_j (Ẋ_i − ż_j)]
    ε m z̈_j   = k (X_b − z_j) + c_j (Ẋ_b − ż_j) − (k/ε)(z_j − ε r(t))

One element is piecewise linear (``nonlinearity``):

* ``"damper"``: the suspension damper of wheel ``at`` (1..N_f, default 1) is bilinear, c⁺ for
  Ẋ_b − ż_at ≥ 0 and c⁻ otherwise (Eq. 3); the switching is on a fast state.
* ``"spring"``: link ``at`` is a bilinear spring, k⁺ where its elongation d ≥ 0 and k⁻ where
  d < 0 (Sect. 5's unilateral spring: k⁺ = k, k⁻ = 2k).  ``at = i`` in 1..N_s−1 is the link
  between bodies i and i+1 with d = X_i − X_{i+1} (replacing its linear spring k);  ``at = 0`` is a
  spring between the frame and body 1 with d = X_1 (a stop; k⁺ = 0 makes it unilateral).  Default
  ``at = 1`` (``at = 0`` when N_s = 1).  The switching is on slow states.

``n_elements`` = k > 1 puts k such elements at the places ``at``, ``at + 1``, …, ``at + k − 1``
(wheels for the damper, links for the spring); the chain is then a
:class:`~pwlreduce.system.hinge.HingeSystem` (2^k regions).  k = 1 is the chain above, unchanged.

Scaled coordinates (Eq. 4, per body and per wheel), in this order::

    x_{2i−1} = X_i,  x_{2i} = Ẋ_i                     (slow, 2 N_s states)
    ε y_{2j−1} = z_j,  y_{2j} = Ẋ_{b(j)} − ż_j          (fast, 2 N_f states)

so that ``x1`` is the displacement of body 1 and the state names are the defaults ``x1..``,
``y1..`` of :class:`~pwlreduce.system.CPWLSystem`.  With N_s = N_f = 1 and the damper on wheel 1
the system equals :func:`pwlreduce.models.bilinear_damping` block for block, ε-polynomial terms
included.  Note the naming: the chain's ``n_slow``/``n_fast`` count *degrees of freedom*; the
system has ``2 n_slow`` slow and ``2 n_fast`` fast states.

The blocks are assembled directly as ε-polynomials (:meth:`CPWLSystem.from_blocks`), so a chain
of 200 states builds in milliseconds; :func:`chain_symbolic` assembles the same blocks with sympy
entries (for ``derive`` and closed forms on small chains) and :func:`chain_toml` writes them as a
system file in the ``[blocks]`` format.

Modules: :mod:`~pwlreduce.models.chain.numeric` (parameters, layout, the numeric system and the
physical matrices) and :mod:`~pwlreduce.models.chain.symbolic` (the sympy system and the system file).
"""

from . import numeric as _numeric
from . import symbolic as _symbolic
from .numeric import *  # noqa: F403
from .numeric import CHAIN_EPS as CHAIN_EPS  # not in __all__; imported by pwlreduce.models
from .symbolic import *  # noqa: F403

#: the public names: those of ``numeric.__all__`` and ``symbolic.__all__`` (tests/test_api.py)
__all__ = [*_numeric.__all__, *_symbolic.__all__]
