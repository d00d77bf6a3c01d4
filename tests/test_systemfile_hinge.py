"""System files with [[element]] tables: the hinge form read from TOML, its two layouts and its errors."""

from pathlib import Path

import numpy as np
import pytest

from pwlreduce.errors import ContinuityError, SystemFileError
from pwlreduce.files.system_file import read_system_file, read_system_text
from pwlreduce.reduction import reduce
from pwlreduce.symbolic.hinge import SymbolicHingeSystem
from pwlreduce.system.hinge import HingeSystem

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"

# 2 slow, 1 fast; two elements (one on a slow state with an offset, one on the fast state)
HINGE = """
name = "two-hinges"
eps = 0.05

[parameters]
k = 2.0
c = 0.5
g = 0.3

[blocks]
A = [[0, 1], ["-k", "-c"]]
B = [[0], [1]]
C = [[1, 0]]
D = [[-1]]

[[element]]
name = "stop"
normal = [1, 0, 0]
offset = "-g"
gain = [0, "-k", "k*epsilon"]

[[element]]
name = "damper"
normal = { y1 = 1 }
gain = { x2 = "-c", y1 = "-c*(1 + epsilon)" }

[[forcing]]
state = "y1"
kind = "cos"
amplitude = "Omega"
"""

# the same system with full matrices in the ordering (x2, y1, x1): K and the vectors in that order
HINGE_REGIONS = """
name = "two-hinges"
eps = 0.05

[parameters]
k = 2.0
c = 0.5
g = 0.3

[regions]
names = ["x2", "y1", "x1"]
slow = [2, 0]
fast = [1]
K = [["-c", 1, "-k"], [0, -1, 1], [1, 0, 0]]

[[element]]
name = "stop"
normal = [0, 0, 1]
offset = "-g"
gain = ["-k", "k*epsilon", 0]

[[element]]
name = "damper"
normal = [0, 1, 0]
gain = ["-c", "-c*(1 + epsilon)", 0]

[[forcing]]
state = "y1"
kind = "cos"
amplitude = "Omega"
"""


def replaced(text, **subs):
    for old, new in subs.items():
        assert old in text, old
        text = text.replace(old, new)
    return text


def test_blocks_file_builds_the_hinge_system():
    sf = read_system_text(HINGE, source="h.toml")
    assert sf.is_hinge and isinstance(sf.system, SymbolicHingeSystem)
    h = sf.build()
    assert isinstance(h, HingeSystem)
    assert h.element_names == ("stop", "damper") and h.state_names == ("x1", "x2", "y1")
    np.testing.assert_array_equal(h.K(0.0), [[0, 1, 0], [-2, -0.5, 1], [1, 0, -1]])
    stop, damper = h.elements
    np.testing.assert_array_equal(stop.normal, [1, 0, 0])
    assert stop.offset == -0.3
    np.testing.assert_array_equal(stop.gain.coef[:, :, 0], [[0, -2, 0], [0, 0, 2]])  # ε-coefficients
    np.testing.assert_array_equal(damper.gain.coef[:, :, 0], [[0, -0.5, -0.5], [0, 0, -0.5]])
    assert damper.offset == 0.0
    assert [h.label(p) for p in h.patterns] == ["--", "+-", "-+", "++"]
    # the region "+-": K plus the stop's gain times its normal; its constant rides on φ_0
    np.testing.assert_allclose(h.region_K(1)(0.0)[1], [-2 - 2, -0.5, 1])
    np.testing.assert_allclose(h.region_forcing(1).matrix(0.0, 1.0)[1, 0], (-2) * (-0.3))


def test_regions_file_equals_the_blocks_file():
    a = read_system_text(HINGE).build()
    b = read_system_text(HINGE_REGIONS).build()
    assert b.state_names == ("x1", "x2", "y1")  # slow first, in the order of 'slow' = [2, 0]
    np.testing.assert_array_equal(a.K.coef, b.K.coef)
    for ea, eb in zip(a.elements, b.elements):
        np.testing.assert_array_equal(ea.normal, eb.normal)
        np.testing.assert_array_equal(ea.gain.coef, eb.gain.coef)
        assert ea.offset == eb.offset
    np.testing.assert_array_equal(a.forcing.coef, b.forcing.coef)


def test_set_values_and_eps_reach_the_elements():
    sf = read_system_text(HINGE)
    h = sf.build(0.02, {"g": 0.1, "c": 0.7})
    assert h.eps == 0.02 and h.elements[0].offset == -0.1
    np.testing.assert_allclose(h.elements[1].gain(0.02)[:, 0], [0, -0.7, -0.7 * 1.02])


def test_clearance_example_is_the_built_in_model():
    """The shipped clearance.toml is ``--model clearance`` (pwlreduce.models.vehicles.clearance) as a file."""
    from pwlreduce.models.vehicles import clearance

    got = read_system_file(EXAMPLES / "clearance.toml").build()
    want = clearance(0.01)
    np.testing.assert_allclose(got.K.coef, want.K.coef, atol=1e-15)
    np.testing.assert_allclose(got.forcing.coef, want.forcing.coef, atol=1e-15)
    for eg, ew in zip(got.elements, want.elements):
        np.testing.assert_array_equal(eg.normal, ew.normal)
        np.testing.assert_array_equal(eg.gain.coef, ew.gain.coef)
        assert eg.offset == ew.offset
    assert [got.label(p) for p in got.patterns] == ["--", "+-", "-+"]  # "++" cannot occur


DAMPER_ONLY = HINGE.replace(
    '[[element]]\nname = "stop"\nnormal = [1, 0, 0]\noffset = "-g"\ngain = [0, "-k", "k*epsilon"]\n\n', ""
)
# the same damper as one switching hyperplane: K⁺ = K + u nᵀ in the blocks B and D
DAMPER_SWITCHING = """
eps = 0.05
[parameters]
k = 2.0
c = 0.5
[blocks]
A = [[0, 1], ["-k", "-c"]]
B_plus = [[0], ["1 - c"]]
B_minus = [[0], [1]]
C = [[1, 0]]
D_plus = [["-1 - c*(1 + epsilon)"]]
D_minus = [[-1]]
[switching]
normal = [0, 0, 1]
[[forcing]]
state = "y1"
kind = "cos"
amplitude = "Omega"
"""


def test_one_element_file_gives_the_roms_of_the_switching_file():
    """[[element]] with one element is the [switching] file (K⁺ = K + u nᵀ): the same ROMs."""
    one = read_system_text(DAMPER_ONLY.replace("g = 0.3\n", "")).build()
    cpwl = read_system_text(DAMPER_SWITCHING).build()
    assert one.n_elements == 1 and one.element_names == ("damper",)
    z = np.array([0.3, -0.2])
    for v in ("min", "max", "critical", "discontinuous"):
        a, b = reduce(one, v, 1).runtime(1.0), reduce(cpwl, v, 1).runtime(1.0)
        for t in (0.0, 0.7, 2.1):
            np.testing.assert_allclose(a.lift(z, t), b.lift(z, t), rtol=1e-12, atol=1e-14)


ERRORS = [
    (lambda t: t + "\n[switching]\nnormal = [1, 0, 0]\n", "give either [switching]"),
    (
        lambda t: replaced(t, **{"D = [[-1]]": "D = [[-1]]\nD_plus = [[-2]]"}),
        "key 'blocks.D_plus' is not used with [[element]]",
    ),
    (lambda t: replaced(t, **{"C = [[1, 0]]\n": ""}), "key 'blocks.C' is missing"),
    (lambda t: replaced(t, **{"normal = [1, 0, 0]": ""}), "key 'element[0].normal' (element 'stop') is missing"),
    (
        lambda t: replaced(t, **{'gain = [0, "-k", "k*epsilon"]': 'gain = [0, "-k"]'}),
        "key 'element[0].gain' (element 'stop') must be a vector of 3 entries (slow states first, then fast), got 2",
    ),
    (
        lambda t: replaced(t, **{"normal = { y1 = 1 }": "normal = { q = 1 }"}),
        "key 'element[1].normal' (element 'damper') names an unknown state 'q'; states: x1, x2, y1",
    ),
    (
        lambda t: replaced(t, **{'gain = [0, "-k", "k*epsilon"]': 'gain = [0, "-k/epsilon", 0]'}),
        "key 'element[0].gain[1]' must be a polynomial in epsilon",
    ),
    (
        lambda t: replaced(t, **{'offset = "-g"': 'offset = "-g*epsilon"'}),
        "key 'element[0].offset' has an unknown name 'epsilon'",
    ),
    (
        lambda t: replaced(t, **{'gain = [0, "-k", "k*epsilon"]': "gain = [0, 0, 0]"}),
        "(element 'stop') must not be zero",
    ),
    (
        lambda t: replaced(t, **{"normal = [1, 0, 0]": "normal = [0, 0, 0]"}),
        "key 'element[0].normal' (element 'stop') must not be zero",
    ),
    (lambda t: replaced(t, **{'name = "damper"': 'name = "stop"'}), "repeats the element name 'stop' of element[0]"),
    (
        lambda t: replaced(t, **{'name = "damper"': 'name = "my damper"'}),
        "key 'element[1].name' must be a non-empty name",
    ),
    (
        lambda t: replaced(t, **{'name = "damper"': 'name = "damper"\ngap = 1'}),
        "key 'element[1].gap' is not known; expected one of: name, normal, offset, gain",
    ),
    (
        lambda t: t.split("[[element]]")[0] + "[element]\nnormal = [1, 0, 0]\ngain = [0, 1, 0]\n",
        "write each element as [[element]], not [element]",
    ),
]


@pytest.mark.parametrize("make, message", ERRORS)
def test_element_errors_name_the_element_and_key(make, message):
    with pytest.raises(SystemFileError) as info:
        read_system_text(make(HINGE), source="bad.toml")
    msg = str(info.value)
    assert msg.startswith("system file bad.toml: ") and message in msg and "\n" not in msg


def test_regions_with_elements_take_one_matrix_K():
    with pytest.raises(SystemFileError, match=r"key 'regions.K_plus' is not used with \[\[element\]\] tables"):
        read_system_text(HINGE_REGIONS.replace("K = ", "K_plus = "))
    with pytest.raises(SystemFileError, match=r"key 'regions.K' must be a 3×3 matrix .*row 2 has 2 entries"):
        read_system_text(HINGE_REGIONS.replace("[1, 0, 0]]", "[1, 0]]"))
    with pytest.raises(SystemFileError, match="must be a vector of 3 entries \\(the order of 'regions.names'\\)"):
        read_system_text(HINGE_REGIONS.replace("normal = [0, 0, 1]", "normal = [0, 1]"))


def test_switching_files_are_unchanged():
    # [regions] with K_plus/K_minus still needs both (and no K)
    text = HINGE_REGIONS.split("[[element]]")[0].replace("K = ", "K_plus = ") + "\n[switching]\nnormal = [0, 1, 0]\n"
    with pytest.raises(SystemFileError, match="key 'regions.K_minus' is missing"):
        read_system_text(text)
    with pytest.raises(ContinuityError):  # K_minus differs off the switching direction
        read_system_text(text.replace("[switching]", 'K_minus = [["-c", 1, 0], [0, -1, 0], [1, 0, 0]]\n[switching]'))
