"""The convergence property: a common quadratic Lyapunov function (CQLF) by an LMI.

Pavlov et al. (the paper's ref. [37]) show that a continuous piecewise-affine system with a
time-dependent input is (quadratically) convergent — every solution tends to one bounded steady
state, period-1 under periodic forcing, so there are no coexisting periodic solutions and no sub- or
superharmonic resonances — when its linear subsystems share a quadratic Lyapunov function,

    P = Pᵀ ≻ 0,        Aᵢᵀ P + P Aᵢ ≺ 0    for every region i,

and the paper (Sect. 4.2) quotes the converse: a CQLF exists if and only if the system is
*quadratically* convergent.  The forcing (the affine part N φ(t) of each region) plays no role; only
the distinct linear parts ``M[r]`` of the runtime form (:class:`~pwlreduce.runtime.PWAModel`) enter.
For two regions whose matrices differ by a rank-one term (one switching hyperplane, as in every
CPWL full model here) there is a closed-form test (Shorten & Narendra, IEEE TAC 2003, for companion
forms; Shorten, Mason, O'Cairbre & Curran, Int. J. Control 2004, for any rank-one difference): a
CQLF of Hurwitz A₁, A₂ exists iff A₁A₂ has no negative real eigenvalue.  The "only if" half holds
for any pair and is used here as a certificate (:func:`pair_certificate`); the tests use both.

Regions of a reduced model that no trajectory can visit still enter the test, which makes it
sufficient but possibly conservative.  For a *discontinuous* model (the discontinuous ROM, Eq. 20)
a CQLF of the linear parts does not imply convergence: Pavlov et al.'s result needs a continuous
right-hand side (a Filippov system needs further conditions on the jump); the result says so.

Package layout
--------------
* :mod:`~pwlreduce.reduction.convergence.lmi` — :func:`common_lyapunov` (the search for the largest common
  rate and the infeasibility certificates, with what ``margin`` means and the numerical
  safeguards), :func:`model_matrices` and :func:`check_convergence`;
* :mod:`~pwlreduce.reduction.convergence.certificates` — the numpy checks that need no SDP solver
  (:func:`lyapunov_decay_rate`, :func:`dual_value`, :func:`pair_certificate`) and the input matrices;
* :mod:`~pwlreduce.reduction.convergence.sdp` — the primal and dual semidefinite programs (cvxpy);
* :mod:`~pwlreduce.reduction.convergence.result` — :class:`ConvergenceResult`.
"""

from . import certificates as _certificates
from . import lmi as _lmi
from . import result as _result
from . import sdp as _sdp
from .certificates import *  # noqa: F403
from .certificates import DISTINCT_RTOL as DISTINCT_RTOL  # not in __all__, importable as before
from .lmi import *  # noqa: F403
from .result import *  # noqa: F403
from .sdp import *  # noqa: F403

#: the public names: those of the submodules' ``__all__`` (tests/test_api.py)
__all__ = [*_result.__all__, *_lmi.__all__, *_certificates.__all__, *_sdp.__all__]
