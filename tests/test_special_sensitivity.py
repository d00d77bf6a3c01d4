"""Sensitivities of the location of special points (pwlreduce.charts.special_point_sensitivity).

dΩ*/dp from the implicit function theorem on the minimally augmented system is compared with a
Richardson-extrapolated central difference of the special point recomputed at p ± h, p ± h/2,
p ± h/4 (h = 1e-2 |p|, else 1e-3 |p|), to 1e-8 relative: the paper's bilinear-stiffness
oscillator's period doubling at Ω ≈ 2.1255 in k⁻ (full model and auto ROM), the clearance's
grazing of gap+ at Ω ≈ 0.707 in the gap, and the stiff bump stop's fold of the quarter car in k_b.
"""

from __future__ import annotations

import warnings
from importlib.resources import files

import numpy as np
import pytest

from pwlreduce._util import richardson as _richardson
from pwlreduce.charts import ChartOptions, special_point_sensitivity
from pwlreduce.errors import ParameterError

pytestmark = pytest.mark.filterwarnings("ignore::UserWarning")

QC_BUMP = files("pwlreduce.examples") / "quarter_car_bump.toml"


def _check(model, point, param, variant="full", window=0.1, values=None, **kw):
    values = dict(values or {})
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        res = special_point_sensitivity(
            model, point, [param], variant, values=values, options=ChartOptions(omega_window=window), **kw
        )
        assert res.residual <= 1e-12
        p0 = res.parameter_values[param]
        errs = []
        for h_rel in (1e-2, 1e-3):
            h = h_rel * abs(p0)
            d = []
            for hh in (h, h / 2, h / 4):
                w = [
                    special_point_sensitivity(
                        model, (res.kind, res.omega), [param], variant, values={**values, param: p0 + sg * hh},
                        options=ChartOptions(omega_window=min(window, 0.02)), **kw,
                    ).omega
                    for sg in (1, -1)
                ]  # fmt: skip
                d.append(np.array((w[0] - w[1]) / (2 * hh)))
            ref = float(_richardson(d))
            errs.append(abs(res.derivatives[param] - ref) / abs(ref))
            if errs[-1] <= 1e-8:
                break
    assert min(errs) <= 1e-8, (errs, res.derivatives)
    return res


def test_period_doubling_bilinear_stiffness():
    res = _check("bilinear-stiffness", ("pd", 2.1255), "k_minus")
    assert res.kind == "pd" and abs(res.omega - 2.1255) < 1e-3
    assert res.state_derivatives["k_minus"].shape == res.z0.shape
    _check("bilinear-stiffness", ("pd", 2.1255), "k_minus", "auto")


def test_grazing_clearance_gap():
    res = _check("clearance", ("grazing", 0.707), "gap", window=0.2)
    assert res.surface == "gap+" and res.derivatives["gap"] > 0


def test_fold_bump_stop():
    _check(None, ("fold", 0.55823), "k_b", window=0.01, values={"k_b": 20.0}, system_file=QC_BUMP)


def test_refuses():
    with pytest.raises(ParameterError, match="coordinate"):
        special_point_sensitivity("bilinear-stiffness", ("pd", 2.1255), ["omega"])
    with pytest.raises(ParameterError, match="kind"):
        special_point_sensitivity("bilinear-stiffness", ("hopf", 2.1255), ["k_minus"])
    with pytest.raises(ParameterError, match="unknown parameter"):
        special_point_sensitivity("bilinear-stiffness", ("pd", 2.1255), ["k_minus", "k_nope"])
