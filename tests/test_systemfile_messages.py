"""System-file messages: the scaled-form hint for forcing amplitudes, the block entry of a continuity error."""

import pytest
from test_systemfile import BASE  # the small valid system of the reader's tests

from pwlreduce.errors import ContinuityError, SystemFileError
from pwlreduce.files.system_file import read_system_text


def test_amplitude_over_epsilon_gets_the_scaled_form_hint():
    with pytest.raises(SystemFileError) as info:
        read_system_text(BASE.replace('amplitude = "Omega"', 'amplitude = "0.5/epsilon"'), source="bad.toml")
    msg = str(info.value)
    assert "'forcing[0].amplitude'" in msg and "scaled form of Eq. 5" in msg and "a/epsilon is written a" in msg
    # the matrix entries keep their hint
    with pytest.raises(SystemFileError, match="k/epsilon is written k"):
        read_system_text(BASE.replace("D = [[-1]]", 'D = [["-1/epsilon"]]'))
    # a polynomial amplitude in 1/Omega is not an ε problem: no hint
    with pytest.raises(SystemFileError) as info:
        read_system_text(BASE.replace('amplitude = "Omega"', 'amplitude = "1/Omega"'))
    assert "scaled form" not in str(info.value)


def test_continuity_error_names_the_block_entry():
    text = BASE.replace('C_minus = [["c_minus", 0]]', 'C_minus = [["c_minus", 1]]')
    with pytest.raises(ContinuityError) as info:
        read_system_text(text, source="bad.toml")
    msg = str(info.value)
    assert msg.startswith("system file bad.toml: the two regions differ")
    assert "C[0][1] = K[2][1] (the x2 coefficient of epsilon*dy1/dt: plus − minus = -1)" in msg
    assert "SymbolicSystem" not in msg and "[[" not in msg  # no class name, no matrix dump
    # an ε term is named as such
    text = BASE.replace('C_minus = [["c_minus", 0]]', 'C_minus = [["c_minus", "2*epsilon"]]')
    with pytest.raises(ContinuityError, match=r"C\[0\]\[1\] = K\[2\]\[1\] \(the x2 coefficient times epsilon of"):
        read_system_text(text)


def test_every_error_of_the_independent_parts_is_reported_in_one_run():
    """issue 25: a file with an error in its ε, its name, its switching and its forcing says all four."""
    text = (
        BASE.replace("eps = 0.05", "eps = -1")
        .replace('name = "small"', "name = 3")
        .replace("normal = [1, 0, 0]", "normal = [1, 0]")
        .replace('state = "y1"', 'state = "y9"')
    )
    with pytest.raises(SystemFileError) as info:
        read_system_text(text, source="bad.toml")
    msg = str(info.value)
    assert msg.startswith("system file bad.toml: 4 errors: ") and msg.count("system file") == 1
    for key in ("'name'", "'eps'", "'switching.normal'", "'forcing[0].state'"):
        assert key in msg, (key, msg)
    # one error stays as it was
    with pytest.raises(SystemFileError, match=r"^system file bad.toml: key 'eps' must be a number > 0"):
        read_system_text(BASE.replace("eps = 0.05", "eps = -1"), source="bad.toml")
    # a part that needs a failed one is not read (no follow-on errors from [parameters])
    with pytest.raises(SystemFileError) as info:
        read_system_text(BASE.replace("k = 2.0", 'k = "two"'), source="bad.toml")
    assert "errors:" not in str(info.value) and "'parameters.k'" in str(info.value)
