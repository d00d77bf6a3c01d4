"""Tests of pwlreduce.files.system_file: the TOML system format, its errors and the shipped examples."""

from pathlib import Path

import numpy as np
import pytest
import sympy

from pwlreduce import CPWLSystem, Forcing
from pwlreduce import symbolic as S
from pwlreduce.errors import ContinuityError, ParameterError, SingularFastBlockError, SystemFileError
from pwlreduce.files.system_file import SystemFile, load_system, load_system_text, read_system_file, read_system_text
from pwlreduce.models import bilinear_damping, bilinear_damping_symbolic
from pwlreduce.reduction import build_model

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"

# a small valid system: 2 slow, 1 fast, switching on x1, cos forcing on the fast row
BASE = """
name = "small"
eps = 0.05

[parameters]
k = 2.0
c_plus = 0.5
c_minus = 1.5

[blocks]
A = [[0, 1], ["-k", "-c_plus"]]
B = [[0], [1]]
C_plus = [["c_plus", 0]]
C_minus = [["c_minus", 0]]
D = [[-1]]

[switching]
normal = [1, 0, 0]

[[forcing]]
state = "y1"
kind = "cos"
harmonic = 1
amplitude = "Omega"
"""


def variant(replace=None, append="", base=BASE):
    """BASE with text replacements and appended lines."""
    text = base
    for old, new in (replace or {}).items():
        assert old in text, old
        text = text.replace(old, new)
    return text + append


REGIONS = """
eps = 0.01
[parameters]
a = 2.0
[regions]
names = ["p", "z", "v"]
slow = [0, 2]
fast = [1]
K_plus  = [[0, 0, 1], ["a", "-a - 1", 0], [-1, 1, 0]]
K_minus = [[0, 0, 1], [1, -2, 0], [-1, 1, 0]]
[switching]
normal = [1, -1, 0]
"""


# -- valid files ---------------------------------------------------------------------------
def test_base_loads_and_converts():
    sf = read_system_text(BASE, source="base.toml")
    assert isinstance(sf, SystemFile)
    assert sf.eps == 0.05 and sf.name == "small"
    sym = sf.system
    assert [s.name for s in sym.states] == ["x1", "x2", "y1"]
    assert sym.switching == sym.slow[0]
    system = sf.build()
    assert isinstance(system, CPWLSystem)
    assert system.eps == 0.05 and system.n_slow == 2 and system.n_fast == 1
    np.testing.assert_allclose(system.K_plus(0.05), [[0, 1, 0], [-2, -0.5, 1], [0.5, 0, -1]])
    np.testing.assert_allclose(system.K_minus(0.05)[2], [1.5, 0, -1])
    # Ω cos Ωt on the fast row (the row of ε ẏ): coefficient of Ω^1, column cos
    np.testing.assert_allclose(system.forcing.matrix(0.05, 3.0)[:, 1], [0, 0, 3.0])
    assert system.with_eps(0.2 - 1e-9).eps < 0.2
    assert sf.build(eps=0.02).eps == 0.02
    assert sf.build(values={"k": 4.0}).K_plus(0)[1, 0] == -4.0


def test_load_system_returns_symbolic(tmp_path):
    p = tmp_path / "s.toml"
    p.write_text(BASE)
    sym = load_system(p)
    assert isinstance(sym, S.SymbolicSystem)
    assert load_system_text(BASE).name == "small"
    # canonical paper symbols for paper parameter names, so formulas compare with models.py
    assert S.k in sym.params and S.c_plus in sym.params


def test_default_name_is_file_stem(tmp_path):
    p = tmp_path / "my_system.toml"
    p.write_text(BASE.replace('name = "small"\n', ""))
    assert load_system(p).name == "my_system"


def test_exact_decimals_and_eps_alias():
    sf = read_system_text(variant({'A = [[0, 1], ["-k", "-c_plus"]]': 'A = [[0, 1], [-0.1, "-c_plus*(1 + eps)"]]'}))
    f = sf.system.f_plus
    x1, x2 = sf.system.slow
    assert f[1].coeff(x1) == sympy.Rational(-1, 10)
    assert sympy.simplify(f[1].coeff(x2) + S.c_plus * (1 + S.epsilon)) == 0
    system = sf.build()
    assert system.K_plus.degree == 1


def test_scalar_one_by_one_block_and_index_state():
    text = variant(
        {"D = [[-1]]": 'D = "-1 - epsilon"', 'state = "y1"': "state = 2", 'kind = "cos"': 'kind = "sin"'},
        append='\n[[forcing]]\nstate = "x2"\nkind = "const"\namplitude = 0.25\n',
    )
    system = read_system_text(text).build()
    np.testing.assert_allclose(system.blocks("plus", 1)[3], [[-1]])
    R = system.forcing.matrix(0.05, 2.0)
    np.testing.assert_allclose(R[:, 0], [0, 0.25, 0])  # constant on x2
    np.testing.assert_allclose(R[:, 2], [0, 0, 2.0])  # Ω sin Ωt on y1


def test_harmonic_two():
    system = read_system_text(variant({"harmonic = 1": "harmonic = 2"})).build()
    assert system.forcing.n_harmonics == 2
    np.testing.assert_allclose(system.forcing.matrix(0.05, 1.5)[:, 3], [0, 0, 1.5])


def test_regions_format_reorders_to_slow_fast():
    sf = read_system_text(REGIONS)
    assert [s.name for s in sf.system.slow] == ["p", "v"]
    assert [s.name for s in sf.system.fast] == ["z"]
    system = sf.build()
    Kp = np.array([[0, 0, 1], [2, -3, 0], [-1, 1, 0]], float)
    Km = np.array([[0, 0, 1], [1, -2, 0], [-1, 1, 0]], float)
    ref = CPWLSystem.from_regions(Kp, Km, [0, 2], [1], [1, -1, 0], 0.01, state_names=("p", "z", "v"))
    assert system.state_names == ref.state_names == ("p", "v", "z")
    np.testing.assert_allclose(system.K_plus(0.01), ref.K_plus(0.01))
    np.testing.assert_allclose(system.K_minus(0.01), ref.K_minus(0.01))
    np.testing.assert_allclose(system.normal, ref.normal)


def test_regions_default_names():
    sf = read_system_text(REGIONS.replace('names = ["p", "z", "v"]\n', ""))
    assert [s.name for s in sf.system.states] == ["x1", "x2", "y1"]


def test_continuity_error_keeps_its_class():
    text = variant({'C_minus = [["c_minus", 0]]': 'C_minus = [["c_minus", 1]]'})
    with pytest.raises(ContinuityError, match="system file bad.toml"):
        read_system_text(text, source="bad.toml")


def test_singular_fast_block_on_conversion():
    sf = read_system_text(variant({"D = [[-1]]": 'D = [["epsilon"]]'}))
    with pytest.raises(SingularFastBlockError):
        sf.build()


def test_build_without_eps():
    sf = read_system_text(BASE.replace("eps = 0.05\n", ""), source="noeps.toml")
    assert sf.eps is None
    with pytest.raises(ParameterError, match="noeps.toml.*eps"):
        sf.build()
    assert sf.build(eps=0.01).eps == 0.01


def test_missing_file_is_oserror(tmp_path):
    with pytest.raises(FileNotFoundError):
        read_system_file(tmp_path / "nope.toml")


def test_non_utf8_file(tmp_path):
    p = tmp_path / "latin.toml"
    p.write_bytes(b'name = "caf\xe9"\n')
    with pytest.raises(SystemFileError, match="UTF-8"):
        read_system_file(p)


# -- every SystemFileError names its key ---------------------------------------------------
BAD = {
    "toml-syntax": (variant({"eps = 0.05": "eps = = 0.05"}), "invalid TOML"),
    "unknown-top-key": (variant(append="\n[paramters]\nm = 1\n"), "'paramters'"),
    "eps-negative": (variant({"eps = 0.05": "eps = -1"}), "'eps'"),
    "eps-string": (variant({"eps = 0.05": 'eps = "small"'}), "'eps'"),
    "name-not-string": (variant({'name = "small"': "name = 3"}), "'name'"),
    "param-not-number": (variant({"k = 2.0": 'k = "two"'}), "'parameters.k'"),
    "param-reserved": (variant({"k = 2.0": "k = 2.0\nt = 1.0"}), "'parameters.t'"),
    "param-function-name": (variant({"k = 2.0": "k = 2.0\nsqrt = 1.0"}), "'parameters.sqrt'"),
    "parameters-not-table": (
        variant({"[parameters]\nk = 2.0\nc_plus = 0.5\nc_minus = 1.5\n": "parameters = 3\n"}),
        "'parameters'",
    ),
    "neither": (BASE[: BASE.index("[blocks]")] + BASE[BASE.index("[switching]") :], "[blocks] or a [regions]"),
    "both": (
        variant(append=REGIONS.split("[regions]")[1].join(["\n[regions]", ""]).split("[switching]")[0]),
        "not both",
    ),
    "missing-block": (variant({'C_plus = [["c_plus", 0]]\nC_minus = [["c_minus", 0]]\n': ""}), "'blocks.C'"),
    "plus-without-minus": (variant({'C_minus = [["c_minus", 0]]\n': ""}), "'blocks.C_minus'"),
    "shared-and-plus": (variant({"D = [[-1]]": "D = [[-1]]\nD_plus = [[-1]]"}), "'blocks.D_plus'"),
    "unknown-block-key": (variant({"D = [[-1]]": "D = [[-1]]\nE = [[1]]"}), "'blocks.E'"),
    "wrong-rows": (variant({"B = [[0], [1]]": "B = [[0], [1], [2]]"}), "'blocks.B'"),
    "wrong-cols": (variant({"B = [[0], [1]]": "B = [[0, 1], [1, 0]]"}), "'blocks.B'"),
    "row-not-list": (variant({"B = [[0], [1]]": "B = [0, 1]"}), "'blocks.B'"),
    "unknown-name": (variant({'["-k", "-c_plus"]': '["-kk", "-c_plus"]'}), "'blocks.A[1][0]'"),
    "unparsable": (variant({'["-k", "-c_plus"]': '["-k*/2", "-c_plus"]'}), "'blocks.A[1][0]'"),
    "empty-expression": (variant({'["-k", "-c_plus"]': '[" ", "-c_plus"]'}), "'blocks.A[1][0]'"),
    "bad-character": (variant({'["-k", "-c_plus"]': '["-k; 1", "-c_plus"]'}), "'blocks.A[1][0]'"),
    "code-injection": (
        variant({'["-k", "-c_plus"]': '["__import__(\'os\').getcwd()", "-c_plus"]'}),
        "'blocks.A[1][0]'",
    ),
    "attribute-access": (variant({'["-k", "-c_plus"]': '["k.real", "-c_plus"]'}), "'blocks.A[1][0]'"),
    "not-polynomial-eps": (variant({"D = [[-1]]": 'D = [["-1/epsilon"]]'}), "'blocks.D[0][0]'"),
    "omega-in-matrix": (variant({"D = [[-1]]": 'D = [["-Omega"]]'}), "'blocks.D[0][0]'"),
    "state-in-matrix": (variant({"D = [[-1]]": 'D = [["-x1"]]'}), "'blocks.D[0][0]'"),
    "division-by-zero": (variant({"D = [[-1]]": 'D = [["1/0"]]'}), "'blocks.D[0][0]'"),
    "entry-boolean": (variant({"D = [[-1]]": "D = [[true]]"}), "'blocks.D[0][0]'"),
    "slow-names-wrong": (variant({"[blocks]": '[blocks]\nslow = ["a", "b", "c"]'}), "'blocks.A'"),
    "state-name-clash": (variant({"[blocks]": '[blocks]\nslow = ["k", "v"]'}), "'blocks.slow[0]'"),
    "state-name-duplicate": (variant({"[blocks]": '[blocks]\nslow = ["a", "b"]\nfast = ["a"]'}), "'blocks.fast[0]'"),
    "default-name-clash": (variant({"k = 2.0": "k = 2.0\nx1 = 1.0"}), "'blocks.slow (default state name)'"),
    "regions-name-duplicate": (
        REGIONS.replace('names = ["p", "z", "v"]', 'names = ["p", "z", "p"]'),
        "'regions.names[2]'",
    ),
    "state-name-invalid": (variant({"[blocks]": '[blocks]\nfast = ["1y"]'}), "'blocks.fast[0]'"),
    "missing-switching": (variant({"[switching]\nnormal = [1, 0, 0]\n": ""}), "'switching'"),
    "missing-normal": (variant({"normal = [1, 0, 0]": "norm = [1, 0, 0]"}), "'switching.norm'"),
    "normal-missing-key": (variant({"normal = [1, 0, 0]": ""}), "'switching.normal'"),
    "normal-wrong-length": (variant({"normal = [1, 0, 0]": "normal = [1, 0]"}), "'switching.normal'"),
    "normal-zero": (variant({"normal = [1, 0, 0]": "normal = [0, 0, 0]"}), "'switching.normal'"),
    "normal-bad-name": (variant({"normal = [1, 0, 0]": 'normal = ["epsilon", 0, 0]'}), "'switching.normal[0]'"),
    "forcing-table": (variant({"[[forcing]]": "[forcing]"}), "'forcing'"),
    "forcing-unknown-state": (variant({'state = "y1"': 'state = "y9"'}), "'forcing[0].state'"),
    "forcing-index-range": (variant({'state = "y1"': "state = 3"}), "'forcing[0].state'"),
    "forcing-state-float": (variant({'state = "y1"': "state = 1.5"}), "'forcing[0].state'"),
    "forcing-unknown-kind": (variant({'kind = "cos"': 'kind = "tan"'}), "'forcing[0].kind'"),
    "forcing-harmonic-zero": (variant({"harmonic = 1": "harmonic = 0"}), "'forcing[0].harmonic'"),
    "forcing-harmonic-float": (variant({"harmonic = 1": "harmonic = 1.5"}), "'forcing[0].harmonic'"),
    "forcing-const-harmonic": (variant({'kind = "cos"': 'kind = "const"'}), "'forcing[0].harmonic'"),
    "forcing-missing-amplitude": (variant({'amplitude = "Omega"': ""}), "'forcing[0].amplitude'"),
    "forcing-unknown-key": (variant({'amplitude = "Omega"': 'amplitude = "Omega"\nphase = 1'}), "'forcing[0].phase'"),
    "forcing-amplitude-t": (variant({'amplitude = "Omega"': 'amplitude = "t"'}), "'forcing[0].amplitude'"),
    "forcing-amplitude-not-poly": (variant({'amplitude = "Omega"': 'amplitude = "1/Omega"'}), "'forcing[0].amplitude'"),
    "forcing-second-term": (variant(append='\n[[forcing]]\nstate = "x1"\nkind = "sin"\n'), "'forcing[1].amplitude'"),
    "regions-missing-K": (REGIONS.replace("K_minus = [[0, 0, 1], [1, -2, 0], [-1, 1, 0]]\n", ""), "'regions.K_minus'"),
    "regions-K-shape": (REGIONS.replace("[-1, 1, 0]]\n[switching]", "[-1, 1]]\n[switching]"), "'regions.K_minus'"),
    "regions-not-partition": (REGIONS.replace("fast = [1]", "fast = [0]"), "'regions.slow'"),
    "regions-index-range": (REGIONS.replace("fast = [1]", "fast = [5]"), "'regions.fast'"),
    "regions-names-count": (REGIONS.replace('names = ["p", "z", "v"]', 'names = ["p", "z"]'), "'regions.names'"),
    "regions-unknown-key": (REGIONS.replace("fast = [1]", "fast = [1]\nK = 1"), "'regions.K'"),
}


@pytest.mark.parametrize("case", sorted(BAD))
def test_system_file_errors_name_the_key(case):
    text, key = BAD[case]
    with pytest.raises(SystemFileError) as info:
        read_system_text(text, source="ex.toml")
    msg = str(info.value)
    assert msg.startswith("system file ex.toml: "), msg
    assert key in msg, msg
    assert "\n" not in msg


@pytest.mark.parametrize("names", [("N", "E", "beta"), ("S", "I", "gamma"), ("Q", "O", "zeta")])
def test_parameters_may_use_the_names_sympy_predefines(names):
    # read in a namespace of the file's own: N is the parameter N, not sympy's function N
    a, b, c = names
    text = variant(
        {"k = 2.0": f"{a} = 2.0\n{b} = 3.0\n{c} = 0.25", '["-k", "-c_plus"]': f'["-{a}*{b}", "-c_plus - {c}"]'}
    )
    sf = read_system_text(text, source="names.toml")
    assert {a, b, c} <= {p.name for p in sf.system.params}
    K = sf.build().K_plus.term(0)
    assert K[1, 0] == -6.0 and K[1, 1] == -0.75
    assert sf.build(values={a: 4.0}).K_plus.term(0)[1, 0] == -12.0


def test_shape_message_format():
    text = variant({"B = [[0], [1]]": "B = [[0], [1], [2]]"})
    with pytest.raises(SystemFileError, match=r"key 'blocks\.B' must be a 2×1 matrix .*got 3 rows"):
        read_system_text(text, source="ex.toml")
    text = BASE.replace("B = [[0], [1]]", "B_plus = [[0], [1], [2]]\nB_minus = [[0], [1]]")
    with pytest.raises(SystemFileError, match=r"system file ex.toml: key 'blocks\.B_plus' must be a 2×1 matrix"):
        read_system_text(text, source="ex.toml")


def test_toml_syntax_error_has_line():
    with pytest.raises(SystemFileError, match=r"line 3"):
        read_system_text('name = "a"\n\neps = = 1\n')


def test_unknown_name_lists_parameters():
    text = variant({'["-k", "-c_plus"]': '["-kk", "-c_plus"]'})
    with pytest.raises(SystemFileError, match=r"unknown name 'kk'.*c_minus, c_plus, k"):
        read_system_text(text)


def test_file_errors_name_the_path(tmp_path):
    p = tmp_path / "ex.toml"
    p.write_text(variant({'kind = "cos"': 'kind = "square"'}))
    with pytest.raises(SystemFileError, match=r"ex\.toml: key 'forcing\[0\]\.kind'"):
        read_system_file(p)


# -- the shipped examples ------------------------------------------------------------------
def test_quarter_car_example_matches_models():
    sf = read_system_file(EXAMPLES / "quarter_car.toml")
    assert sf.eps == 0.1
    ref = bilinear_damping_symbolic()
    assert sf.system.states == ref.states
    assert sf.system.switching == ref.switching
    for side in ("plus", "minus"):
        mine = S.slow_manifold_terms(sf.system, side, 1)
        theirs = S.slow_manifold_terms(ref, side, 1)
        for a, b in zip(mine, theirs):
            assert (a - b).applyfunc(sympy.simplify) == sympy.zeros(2, 1)
    # the numeric systems agree too
    mine, theirs = sf.build(), bilinear_damping(0.1)
    for side in ("plus", "minus"):
        np.testing.assert_allclose(mine.K(side).coef, theirs.K(side).coef, atol=1e-15)
    np.testing.assert_allclose(mine.forcing.coef, theirs.forcing.coef, atol=1e-15)
    np.testing.assert_allclose(mine.normal, theirs.normal)


def test_quarter_car_example_with_other_parameters():
    sf = read_system_file(EXAMPLES / "quarter_car.toml")
    p = {"c_plus": 1.8, "c_minus": 0.01, "k": 1.3, "m": 0.7, "R": 2.0}
    mine, theirs = sf.build(0.01, p), bilinear_damping(0.01, **p)
    for side in ("plus", "minus"):
        np.testing.assert_allclose(mine.K(side).coef, theirs.K(side).coef, atol=1e-14)
    np.testing.assert_allclose(mine.forcing.coef, theirs.forcing.coef, atol=1e-14)


def test_mixed_switch_example_exercises_normal_form():
    sf = read_system_file(EXAMPLES / "mixed_switch.toml")
    system = sf.build()
    s, f = system.n_slow, system.n_fast
    assert (s, f) == (2, 1)
    assert system.state_names == ("x", "v", "q")
    # the normal mixes slow and fast states
    assert np.any(system.normal[:s]) and np.any(system.normal[s:])
    nf = system.normal_form()
    assert nf.fast_switching and not np.allclose(nf.T, np.eye(3))
    assert system.attracting()
    # hand-written matrices in the user's order (x, q, v)
    p = dict(system.params)

    def K(ks):
        return np.array(
            [
                [0, 0, 1],
                [ks / p["d"], -(ks + p["k_g"]) / p["d"], 0],
                [-(p["k"] + ks) / p["m"], ks / p["m"], -p["c"] / p["m"]],
            ]
        )

    forcing = Forcing.from_terms(3, {("cos", 1): [0, 0, p["F"] / p["m"]]})
    ref = CPWLSystem.from_regions(
        K(p["k_plus"]), K(p["k_minus"]), [0, 2], [1], [1, -1, 0], sf.eps, forcing, state_names=("x", "q", "v")
    )
    np.testing.assert_allclose(system.K_plus(sf.eps), ref.K_plus(sf.eps))
    np.testing.assert_allclose(system.K_minus(sf.eps), ref.K_minus(sf.eps))
    np.testing.assert_allclose(system.forcing.matrix(sf.eps, 1.3), ref.forcing.matrix(sf.eps, 1.3))
    for variant_ in ("min", "max", "critical"):
        rt = build_model(system, variant_).runtime(1.0)
        assert rt.n_states == 2


@pytest.mark.parametrize("name", ["quarter_car.toml", "mixed_switch.toml"])
def test_examples_load_and_convert(name):
    sf = read_system_file(EXAMPLES / name)
    system = sf.build()
    assert isinstance(system, CPWLSystem)
    assert system.name == sf.name
    assert sf.description
