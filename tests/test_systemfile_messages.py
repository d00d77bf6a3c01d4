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
