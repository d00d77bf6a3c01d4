"""Output a person can read (issue 21): ``check`` of several elements (the LMI on what it needs,
regions and subsystems named), ``derive``'s summary, the warning of an unforced critical ROM, the
elements named in continuation and events, ``error --measure amplitude``, ``study --variant`` and
``study``'s default output.  CLI cases run in a subprocess (like tests/test_hostile.py) where the
command's own process matters, else in-process through :func:`pwlreduce.cli.main`."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from pwlreduce.cli import main
from pwlreduce.errors import ParameterError
from pwlreduce.models.vehicles import clearance
from pwlreduce.reduction import build_model
from pwlreduce.reduction.checks import LMI_AUTO_MAX, check_model, check_system
from pwlreduce.reduction.convergence import check_convergence, distinct_matrices

SRC = Path(__file__).resolve().parents[1] / "src"
TIMEOUT = 120

#: a user's system (issue 21): a quarter car with a bilinear damper and a bump stop
QC_BUMP = """\
name = "qc-bump"
eps = 0.05
[parameters]
m = 1.0
k = 1.0
k_s = 1.0
c_plus = 0.3
c_minus = 0.1
R = 1.0
k_b = 4.0
delta = 0.5
[blocks]                      # x1 = x - z, x2 = xdot (slow); eps*y1 = z - r, y2 = zdot (fast)
slow = ["x1", "x2"]
fast = ["y1", "y2"]
A = [[0, 1], ["-k_s/m", "-c_minus/m"]]
B = [[0, -1], [0, "c_minus/m"]]
C = [[0, 0], ["k_s/m", "c_minus/m"]]
D = [[0, 1], ["-k/m", "-c_minus/m"]]
[[element]]                   # damper: extra (c+ - c-) in rebound, x2 - y2 >= 0
name = "damper"
normal = { x2 = 1, y2 = -1 }
gain = { x2 = "-(c_plus - c_minus)/m", y2 = "(c_plus - c_minus)/m" }
[[element]]                   # bump stop: k_b * max(0, -x1 - delta)
name = "bump"
normal = { x1 = -1 }
offset = "-delta"
gain = { x2 = "k_b/m", y2 = "-k_b/m" }
[[forcing]]
state = "y1"
kind = "cos"
amplitude = "-R*Omega"
"""


@pytest.fixture
def qc_bump(tmp_path) -> str:
    path = tmp_path / "qc_bump.toml"
    path.write_text(QC_BUMP)
    return str(path)


def process(*argv, cwd=None) -> subprocess.CompletedProcess:
    """``python -m pwlreduce ARGV`` in a fresh process."""
    env = dict(os.environ, PYTHONPATH=str(SRC), COLUMNS="200")
    return subprocess.run(
        [sys.executable, "-m", "pwlreduce", *map(str, argv)],
        capture_output=True,
        text=True,
        timeout=TIMEOUT,
        env=env,
        cwd=cwd,
    )


def run(capsys, *argv):
    code = main([str(a) for a in argv])
    out, err = capsys.readouterr()
    return code, out, err


def one_error_line(err: str, *words: str) -> None:
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("pwlreduce: error: "), err
    for w in words:
        assert w in lines[0], (w, lines[0])


# -- a. check: the LMI on what it needs ------------------------------------------------------------
def test_check_half_car_skips_the_large_lattice_lmis_and_says_so():
    """`pwlreduce check half-car`: the full model's LMI runs, the lattice ROMs' (1024 distinct
    linear subsystems each) are skipped by default with the reason; the text names both counts."""
    p = process("check", "half-car", "--json")
    assert p.returncode == 0, p.stderr
    doc = json.loads(p.stdout)
    assert doc["lmi"] == {"policy": "auto", "max_subsystems": LMI_AUTO_MAX, "not_checked": [],
                          "ran": ["full", "ROM critical", "ROM discontinuous"],
                          "skipped": ["ROM min", "ROM max", "ROM far-field", "ROM auto"]}  # fmt: skip
    assert doc["full"]["regions_are"] == "elements" and doc["roms"]["discontinuous"]["regions_are"] == "elements"
    assert doc["roms"]["min"]["regions_are"] == "lattice" and doc["roms"]["auto"]["regions_are"] == "bridged"
    assert doc["convergent"]["feasible"] and doc["full"]["convergence"]["status"] == "feasible"
    for v in ("min", "max", "far-field"):
        rom = doc["roms"][v]
        assert rom["n_runtime_regions"] == 1024 and rom["n_subsystems"] == 1024
        assert rom["convergence"]["status"] == "skipped"
        assert (
            "--lmi all" in rom["convergence"]["message"]
            and "1024 distinct linear subsystems" in (rom["convergence"]["message"])
        )
        assert rom["continuous"]
    # the small ROMs are still checked
    assert doc["roms"]["critical"]["convergence"]["status"] == "feasible"
    assert doc["roms"]["critical"]["n_runtime_regions"] == 16 and doc["roms"]["critical"]["n_subsystems"] == 4
    text = process("check", "half-car")
    assert text.returncode == 0, text.stderr
    head = next(line for line in text.stdout.splitlines() if line.startswith("model "))
    assert "regions" in head and "subsystems" in head
    assert "skipped: 1024 distinct linear subsystems" in text.stdout
    assert "subsystems: its distinct linear parts" in text.stdout
    # which LMIs ran, and what a lattice ROM's regions are
    assert "run on: full, ROM critical, ROM discontinuous" in text.stdout
    assert "skipped: ROM min, ROM max, ROM far-field, ROM auto; --lmi all runs them" in text.stdout
    assert "regions of ROM critical, min, max, far-field (lattice): an element pattern σ and" in text.stdout


def test_check_default_lmi_verdicts_are_those_of_lmi_all():
    """The LMIs the default runs give what --lmi all gives on the same models; --lmi all adds the
    others and says so (clearance: the lattice ROMs are small; a two-element chain: skipped by default)."""
    from pwlreduce.models.chain import chain

    for system, variants in ((clearance(), None), (chain(n_elements=2), ("critical", "discontinuous", "min"))):
        auto = check_system(system, variants=variants, n_samples=4, rtol=1e-2)
        every = check_system(system, variants=variants, n_samples=4, rtol=1e-2, lmi="all")
        assert auto["full"]["convergence"] == every["full"]["convergence"]
        assert set(auto["lmi"]["ran"]) <= set(every["lmi"]["ran"])
        assert every["lmi"]["skipped"] == [] and auto["lmi"]["not_checked"] == every["lmi"]["not_checked"]
        for v, rom in auto["roms"].items():
            if f"ROM {v}" in auto["lmi"]["ran"]:
                assert rom["convergence"] == every["roms"][v]["convergence"], v
            else:
                assert rom["convergence"]["status"] == "skipped" and f"ROM {v}" in every["lmi"]["ran"]
        assert {v: r["continuous"] for v, r in auto["roms"].items()} == {
            v: r["continuous"] for v, r in every["roms"].items()
        }


def test_check_of_the_full_car_says_what_its_lattice_roms_regions_are():
    """The full car's lattice ROMs (hundreds of surfaces) are built on entry: not checked under any
    --lmi, and the report says what their regions are (no check run: the notes from a report)."""
    report = {
        "elements": ["d1", "d2"],
        "roms": {"critical": {"regions_are": "lattice"}, "min": {"regions_are": "lattice, built on entry"},
                 "auto": {"regions_are": "bridged"}, "discontinuous": {"regions_are": "elements"}},
        "lmi": {"policy": "all", "max_subsystems": None, "ran": ["full", "ROM critical"], "skipped": [],
                "not_checked": ["ROM min", "ROM auto"]},
    }  # fmt: skip
    from pwlreduce.reduction.checks import REGION_KINDS, _lmi_lines, _regions_note

    notes = _regions_note(report)
    assert [n.split(":")[0] for n in notes] == [
        "regions of ROM critical (lattice)",
        "regions of ROM min (lattice, built on entry)",
        "regions of ROM auto (bridged)",
    ]
    assert notes[1].endswith(REGION_KINDS["lattice, built on entry"])
    lines = _lmi_lines(report)
    assert lines[0].endswith("run on: full, ROM critical") and "--lmi all: every model with a complete" in lines[0]
    assert lines[1].startswith("  not checked: ROM min, ROM auto") and len(lines) == 2
    assert _regions_note(report | {"elements": ["h"]}) == []  # one element: nothing to say


@pytest.mark.parametrize("lmi", ["full", "all"])
def test_check_system_lmi_policies(lmi):
    rep = check_system(clearance(), variants=("critical", "min", "max"), n_samples=4, lmi=lmi, rtol=1e-2)
    statuses = {v: r["convergence"]["status"] for v, r in rep["roms"].items()}
    assert rep["full"]["convergence"]["status"] == "infeasible"  # the full model's LMI always runs
    if lmi == "full":
        assert set(statuses.values()) == {"skipped"}
        assert "--lmi full" in rep["roms"]["min"]["convergence"]["message"]
    else:
        assert "skipped" not in statuses.values()
        # min and max have the same linear subsystems: one solve, the same result
        assert rep["roms"]["min"]["convergence"] == rep["roms"]["max"]["convergence"]


def test_check_model_lmi_limit():
    model = build_model(clearance(), "min")
    out = check_model(model, n_samples=4, lmi_limit=1, rtol=1e-2)
    assert out["convergence"]["status"] == "skipped" and out["n_subsystems"] == 4 and out["n_runtime_regions"] == 27
    assert out["n_regions"] == out["n_subsystems"]  # the former key, kept
    with pytest.raises(ParameterError, match="lmi_limit"):
        check_model(model, lmi_limit=-1)
    with pytest.raises(ParameterError, match="'lmi'"):
        check_system(clearance(), lmi="most")


def test_cli_check_lmi_option(capsys):
    code, _, err = run(capsys, "check", "clearance", "--lmi", "most")
    assert code == 2
    one_error_line(err, "--lmi", "auto", "all")
    code, out, err = run(capsys, "check", "clearance", "--lmi", "full", "--json")
    assert code == 0, err
    doc = json.loads(out)
    assert doc["lmi"]["policy"] == "full" and doc["roms"]["far-field"]["convergence"]["status"] == "skipped"
    code, out, _ = run(capsys, "check", "--help")
    assert "--lmi" in out and "subsystems" in out


def test_check_convergence_takes_every_system_and_model():
    system = clearance()
    res = check_convergence(system)  # a HingeSystem: its full model (was a DimensionError)
    assert res.status == "infeasible" and res.n_regions == 2
    assert check_convergence(system, "min", rtol=1e-2).n_regions == 4
    assert check_convergence(build_model(system, "critical"), rtol=1e-2).n_regions == 2
    with pytest.raises(ParameterError, match="'model_or_system' must be a CPWLSystem, a HingeSystem"):
        check_convergence("clearance")


def test_distinct_matrices_keeps_the_first_of_each_group_in_order():
    rng = np.random.default_rng(3)
    base = rng.normal(size=(5, 3, 3))
    stack = base[[0, 1, 0, 2, 3, 1, 4, 4, 2]] + 1e-15 * rng.normal(size=(9, 3, 3))
    got = distinct_matrices(stack)
    assert got.shape == (5, 3, 3)
    np.testing.assert_array_equal(got, stack[[0, 1, 3, 4, 6]])


# -- b. derive: a summary by default -------------------------------------------------------------
def test_derive_half_car_summarises_its_tables(capsys):
    code, out, err = run(capsys, "derive", "half-car")
    assert code == 0, err
    assert len(out) < 20_000  # was 1.2 MB
    assert out.count("1024 linear subsystems; not printed (--tables prints them") == 3
    assert "    y1 = max(min(h[--], h[-+]), min(h[+-], h[++]))" in out  # the auto composition
    assert "first-order terms h_1 per region" in out  # the manifolds are all there
    code, full, err = run(capsys, "derive", "half-car", "--tables")
    assert code == 0, err
    assert full.count("conditions ") == 3 and len(full) > 1_000_000
    code, tex, err = run(capsys, "derive", "half-car", "--latex")
    assert code == 0 and "% " + "  1024 linear subsystems; not printed" in tex


def test_derive_small_tables_and_json_stay_complete(capsys, qc_bump):
    code, out, _ = run(capsys, "derive", "bilinear-damping")
    assert code == 0 and out.count("h_s1- < h_s1+; h_s2- < h_s2+; h_s2+ >= 0") == 1  # Table 2's rows
    code, text, _ = run(capsys, "derive", "--system", qc_bump)
    assert code == 0
    code, out, _ = run(capsys, "derive", "--system", qc_bump, "--json")
    doc = json.loads(out)
    counts = [len(doc["subsystems"][v]["rows"]) for v in ("far-field", "min", "max")]
    assert code == 0 and min(counts) > 16  # every row in --json, the text says how many
    for n in counts:
        assert f"  {n} linear subsystems; not printed" in text
    code, out, _ = run(capsys, "derive", "--help")
    assert "--tables" in out


# -- c. the critical ROM of a system forced at order ε only ----------------------------------------
def _variant_file(tmp_path, name, old, new) -> str:
    path = tmp_path / f"{name}.toml"
    assert old in QC_BUMP
    path.write_text(QC_BUMP.replace(old, new))
    return str(path)


def test_critical_forcing_from_the_matrices(tmp_path):
    from pwlreduce.files.system_file import read_system_file
    from pwlreduce.models import bilinear_damping, bilinear_stiffness
    from pwlreduce.models.vehicles import half_car
    from pwlreduce.reduction import critical_forcing

    assert critical_forcing(bilinear_damping())[0] == 0.0  # the road input ε r(t) of Sect. 2
    assert critical_forcing(half_car())[0] == 0.0
    kept, forcing = critical_forcing(bilinear_stiffness())
    assert kept > 0.5 * forcing > 0  # forced in the fast rows at ε⁰ (Sect. 5)

    def system(path):
        return read_system_file(path).build(0.05, {})

    qc = system(_variant_file(tmp_path, "qc", "", ""))
    assert critical_forcing(qc)[0] > 0  # the damper passes the road velocity to the body at ε⁰
    at_eps = system(_variant_file(tmp_path, "eps", 'amplitude = "-R*Omega"', 'amplitude = "-eps*R*Omega"'))
    kept, forcing = critical_forcing(at_eps)
    assert kept == 0.0 and forcing > 0  # the bump stop's offset (a constant) is no forcing
    const = system(_variant_file(tmp_path, "const", 'kind = "cos"', 'kind = "const"'))
    assert critical_forcing(const) == (0.0, 0.0)  # a constant forcing only: nothing to warn about


def test_critical_rom_warns_when_unforced(tmp_path):
    import warnings

    from pwlreduce.errors import SlowFastWarning, UnforcedCriticalWarning
    from pwlreduce.models import bilinear_damping, bilinear_stiffness
    from pwlreduce.models.vehicles import half_car
    from pwlreduce.reduction import reduce

    assert issubclass(UnforcedCriticalWarning, SlowFastWarning) and issubclass(UnforcedCriticalWarning, UserWarning)
    for system in (bilinear_damping(), half_car()):
        with pytest.warns(UnforcedCriticalWarning, match=f"critical ROM of {system.name} is unforced at ε = 0"):
            reduce(system, "critical")
    with warnings.catch_warnings():
        warnings.simplefilter("error", UnforcedCriticalWarning)
        reduce(bilinear_stiffness(), "critical")
        reduce(bilinear_damping(), "min")  # only the critical ROM drops the forcing


def test_cli_critical_rom_warning_is_one_line(tmp_path, qc_bump):
    at_eps = _variant_file(tmp_path, "eps", 'amplitude = "-R*Omega"', 'amplitude = "-eps*R*Omega"')
    argv = ["--variant", "critical", "--omega", 1, "--t-end", 5, "--samples", 10]
    p = process("simulate", "--system", at_eps, *argv, "--out", tmp_path / "a.csv")
    assert p.returncode == 0, p.stderr
    warning = [line for line in p.stderr.splitlines() if "unforced" in line]
    assert len(warning) == 1 and warning[0].startswith("pwlreduce: warning: the critical ROM of qc-bump is unforced")
    p = process("simulate", "--system", qc_bump, *argv, "--out", tmp_path / "b.csv")
    assert p.returncode == 0 and "unforced" not in p.stderr
    p = process("frc", "half-car", "--variant", "critical", "--omega", "1:1.1:0.1", "--periods", 2, "--record", 1,
                "--out", tmp_path / "c.csv")  # fmt: skip
    assert p.returncode == 0 and p.stderr.count("pwlreduce: warning: the critical ROM of half-car is unforced") == 1


# -- d. the elements named: PWAModel.surface_elements, continuation, simulate --events -------------
def test_surface_elements_of_every_model(qc_bump):
    from pwlreduce.files.system_file import read_system_file
    from pwlreduce.models import bilinear_stiffness
    from pwlreduce.models.vehicles import full_car
    from pwlreduce.runtime import PWAModel

    one = bilinear_stiffness()
    assert build_model(one, "full").runtime(1.0).surface_elements == ("h",)
    rt = build_model(one, "min").runtime(1.0)
    by_name = dict(zip(rt.surface_names, rt.surface_elements))
    assert by_name["h_s_y1+ - h_s_y1-"] is None  # h⁺ − h⁻: internal
    assert by_name["h(x)"] == "h"  # the element's switching on the slow states
    rt = build_model(bilinear_stiffness(), "critical").runtime(1.0)
    assert rt.surface_elements == ("h",)

    system = read_system_file(qc_bump).build(0.05, {})
    assert build_model(system, "full").runtime(1.0).surface_elements == ("damper", "bump")
    rt = build_model(system, "critical").runtime(1.0)
    # the bump stop's own surface is stored under a piece-difference name: its element is named
    by_name = dict(zip(rt.surface_names, rt.surface_elements))
    assert by_name["h_c_y1[--] - h_c_y1[-+]"] == "bump" and by_name["h_c_y1[--] - h_c_y1[+-]"] == "damper"
    assert set(rt.surface_elements) == {"damper", "bump", None}
    rt = build_model(system, "far-field").runtime(1.0)
    for name, element in zip(rt.surface_names, rt.surface_elements):
        if name.startswith("damper on "):
            assert element == "damper"
        elif name == "bump":
            assert element == "bump"
        else:
            assert " - " in name and element is None  # h_a − h_b of the lattice
    np.testing.assert_array_equal(rt.element_surfaces, [e is not None for e in rt.surface_elements])
    # the bridged ROM: its gates and self-consistent clips are the elements' switchings, its bands internal
    rt = build_model(system, "auto").runtime(1.0)
    for name, element in zip(rt.surface_names, rt.surface_elements):
        assert (element is None) == (name.startswith("band ") or " − " in name), name
    assert set(rt.surface_elements) == {"damper", "bump", None}
    # a keyed lattice ROM (regions built on first entry)
    car = full_car()
    rt = build_model(car, "far-field").runtime(1.0)
    assert rt.selector.keyed and set(rt.surface_elements) == {None, *car.element_names}

    # a model built by hand: every surface its own element unless it says otherwise
    base = build_model(one, "full").runtime(1.0)
    fields = {k: getattr(base, k) for k in ("omega", "n_harmonics", "M", "N", "S_z", "S_phi", "L", "K", "jumps")}
    fields.update(region_of_signs=base.region_of_signs, state_names=base.state_names, output_names=base.output_names)
    assert PWAModel(**fields, surface_names=("s",)).surface_elements == ("s",)
    assert PWAModel(**fields, surface_elements=(None,)).surface_elements == (None,)
    with pytest.raises(Exception, match="'surface_elements' must hold 1 entries"):
        PWAModel(**fields, surface_elements=("a", "b"))


def test_continuation_names_the_elements_and_lists_internal_surfaces_apart(capsys, tmp_path, qc_bump):
    out = tmp_path / "cont.csv"
    argv = ["frc", "--system", qc_bump, "--variant", "far-field", "--omega", "0.5:1.5:0.05", "--method", "continuation"]
    code, text, err = run(capsys, *argv, "--out", out)
    assert code == 0, err
    special = (tmp_path / "cont.special.csv").read_text().splitlines()
    internal = (tmp_path / "cont.internal.csv").read_text().splitlines()
    assert special[0] == "kind,omega,index,branch,element" and internal[0] == "omega,index,branch,surface"
    grazings = [row.split(",") for row in special[1:] if row.startswith("grazing")]
    assert grazings and {g[4] for g in grazings} <= {"damper", "bump"} and "bump" in {g[4] for g in grazings}
    assert len(internal) > 1 and all(" - " in row for row in internal[1:])  # piece differences only
    for kind, omega, _, _, element in grazings:
        assert f"  grazing of {element} at Ω = {float(omega):.10g}" in text
    assert "internal surfaces (differences of its pieces) change their crossings; no grazings of the system" in text

    from pwlreduce.branches import continuation
    from pwlreduce.files.frc_file import write_frc
    from pwlreduce.files.system_file import read_system_file

    model = build_model(read_system_file(qc_bump).build(0.05, {}), "far-field")
    res = continuation(model, (0.5, 0.6), progress=False)
    assert all(s.kind != "internal" for s in res.special_points)
    for s in res.special("grazing"):
        assert s.info["element"] in ("damper", "bump") and s.info["elements"] and s.info["surfaces"]
    for s in res.internal_points:
        assert s.kind == "internal" and s.info["element"] is None and set(s.info["elements"]) == {None}
        assert 0 <= s.index < len(res) and res.omega[s.index] == s.omega  # a row of the result
    assert res.internal_points  # (this ROM changes pieces near the bump's grazing)
    write_frc(res, tmp_path / "c.nc")
    import xarray as xr

    ds = xr.load_dataset(tmp_path / "c.nc", engine="h5netcdf")
    assert list(ds["special_element"].values) == [s.info.get("element") or "" for s in res.special_points]
    assert ds.sizes["internal"] == len(res.internal_points) and ds["internal_surface"].attrs["long_name"]
    # the full model has no internal surface
    full = continuation(build_model(read_system_file(qc_bump).build(0.05, {}), "full"), (0.5, 0.6), progress=False)
    assert not full.internal_points and [s.info["element"] for s in full.special("grazing")] == ["bump"]


def test_simulate_events_name_the_element(capsys, tmp_path, qc_bump):
    import csv

    events = tmp_path / "ev.csv"
    argv = ["simulate", "--system", qc_bump, "--variant", "far-field", "--omega", 1, "--t-end", 20, "--samples", 20]
    code, text, err = run(capsys, *argv, "--out", tmp_path / "t.csv", "--events", events)
    assert code == 0, err
    with open(events, newline="") as fh:
        rows = list(csv.reader(fh))
    assert rows[0] == ["t", "surface", "kind", "element"]
    elements = {r[3] for r in rows[1:]}
    assert {"damper", "bump", ""} <= elements
    for r in rows[1:]:
        assert (r[3] == "") == (" - " in r[1])  # empty: a piece difference, internal to the ROM
    n_bump = sum(r[3] == "bump" for r in rows[1:] if r[2] == "crossing")
    assert f"bump {n_bump}" in text and "of the ROM's internal surfaces (no switching of the system)" in text


# -- e. error --measure amplitude -----------------------------------------------------------------
def _frc_file(path: Path, rows) -> str:
    """An FRC CSV with the columns omega,period,x1_max,x1_min (rows of four numbers)."""
    path.write_text("omega,period,x1_max,x1_min\n" + "".join(",".join(map(str, r)) + "\n" for r in rows))
    return str(path)


def test_error_amplitude_measure(capsys, tmp_path):
    # A = (max - min)/2: REF 1, 2, (period 2), 4 (a mean offset: max near 0 at Ω = 1.0); OTHER 1.1, 2, 3, 3.5
    ref = _frc_file(
        tmp_path / "ref.csv", [(0.5, 1, 1.0, -1.0), (1.0, 1, 0.001, -3.999), (1.5, 2, 3, -3), (2.0, 1, 4, -4)]
    )
    rom = _frc_file(
        tmp_path / "rom.csv", [(0.5, 1, 1.1, -1.1), (1.0, 1, 0.2, -3.8), (1.5, 1, 3, -3), (2.0, 1, 3.5, -3.5)]
    )
    out = tmp_path / "A.csv"
    code, text, err = run(capsys, "error", ref, rom, "--measure", "amplitude", "--out", out)
    assert code == 0, err
    lines = out.read_text().splitlines()
    assert lines[0] == "omega,E,A_ref,A_other"
    rows = np.array([[float(v) for v in line.split(",")] for line in lines[1:]])
    np.testing.assert_allclose(rows[:, 0], [0.5, 1.0, 2.0])  # 1.5 left out: REF has period 2 there
    np.testing.assert_allclose(rows[:, 2], [1.0, 2.0, 4.0])
    np.testing.assert_allclose(rows[:, 3], [1.1, 2.0, 3.5])
    np.testing.assert_allclose(rows[:, 1], np.abs(rows[:, 3] - rows[:, 2]) / 4.0)
    assert "E = max |Ã - A| / max A = 0.125 at Ω = 2" in text
    assert err.strip() == "pwlreduce: note: 1 frequencies of REF left out: 1.5 (period 2)"
    # the default, Eq. (60), and its columns are unchanged
    code, text, err = run(capsys, "error", ref, rom, "--out", tmp_path / "E.csv")
    assert code == 0 and (tmp_path / "E.csv").read_text().splitlines()[0] == "omega,E"
    assert "max |E| = 199 at Ω = 1" in text  # Eq. (60) divides by u = max x1 = 0.001 there

    from pwlreduce.files.frc_file import frc_amplitude_error_table

    t = frc_amplitude_error_table(ref, rom, "x1")
    assert t["E_max"] == pytest.approx(0.125) and t["omega_max"] == 2.0 and t["left_out"] == {1.5: "period 2"}
    code, _, err = run(capsys, "error", ref, rom, "--measure", "amplitude", "--out", tmp_path / "A.nc")
    assert code == 0
    import xarray as xr

    ds = xr.load_dataset(tmp_path / "A.nc", engine="h5netcdf")
    assert set(ds.data_vars) == {"E", "A_ref", "A_other"} and ds.attrs["measure"] == "amplitude"
    assert ds.attrs["left_out"] == "1.5"


def test_error_amplitude_measure_bad_input(capsys, tmp_path):
    ref = _frc_file(tmp_path / "ref.csv", [(0.5, 2, 1.0, -1.0), (1.0, 0, 1, -1)])
    code, _, err = run(capsys, "error", ref, ref, "--measure", "amplitude", "--out", tmp_path / "A.csv")
    assert code == 2
    one_error_line(err, "no frequency where REF is period 1")
    code, _, err = run(capsys, "error", ref, ref, "--measure", "peak", "--out", tmp_path / "A.csv")
    assert code == 2
    one_error_line(err, "--measure", "amplitude", "eq60")
    code, _, err = run(capsys, "error", ref, ref, "--measure", "amplitude", "--state", "q", "--out", tmp_path / "A.csv")
    assert code == 2
    one_error_line(err, "state 'q' is not in the FRC REF")
    no_period = tmp_path / "np.csv"
    no_period.write_text("omega,x1_max,x1_min\n1.0,1,-1\n")
    code, _, err = run(capsys, "error", no_period, ref, "--measure", "amplitude", "--out", tmp_path / "A.csv")
    assert code == 2
    one_error_line(err, "needs the 'period' column of REF")
    code, out, _ = run(capsys, "error", "--help")
    assert "--measure" in out and "A_ref,A_other" in out


# -- f, g. study --variant as frc takes it; the default output is the model's first state ----------
def test_study_variant_takes_the_syntax_of_frc(tmp_path, qc_bump):
    import xarray as xr

    out = tmp_path / "q.nc"
    p = process(
        "study", "--system", qc_bump, "--grid", "eps=0.05", "--omega", "0.9:1.1:0.1", "--periods", 20, "--record", 2,
        "--variant", "min,max", "--variant=-+,far-field", "--variant", "near-field,max", "--variant", "far-field/min",
        "--out", out, "--no-progress", "--workers", 1,
    )  # fmt: skip
    assert p.returncode == 0, p.stderr
    ds = xr.load_dataset(out)
    assert list(ds["variant"].values) == ["min/max", "-+/far-field", "near-field/max", "far-field/min"]
    assert (ds["status"].values == "ok").all() and np.all(np.isfinite(ds["u_rom"].values))
    assert "  near-field/max: max |E(Ω)| over the grid" in p.stdout
    # the near-field rule is chosen at the point: the same FRC as frc --variant near-field,max
    frc = tmp_path / "f.csv"
    q = process("frc", "--system", qc_bump, "--variant", "near-field,max", "--omega", "0.9:1.1:0.1", "--periods", 20,
                "--record", 2, "--out", frc)  # fmt: skip
    assert q.returncode == 0, q.stderr
    x1_max = [float(r.split(",")[2]) for r in frc.read_text().splitlines()[1:]]
    np.testing.assert_allclose(ds["u_rom"].sel(variant="near-field/max").values.ravel(), x1_max, rtol=1e-12)


@pytest.mark.parametrize(
    "variant, words",
    [
        ("min,bogus", ("--variant", "unknown variant 'min,bogus'", "near-field")),
        ("full", ("--variant", "'full' is always computed")),
        ("min,max,min", ("variant 'min/max/min' gives 3 rules", "2 fast state(s)")),
    ],
)
def test_study_variant_errors_are_one_line(capsys, tmp_path, qc_bump, variant, words):
    argv = ["study", "--system", qc_bump, "--grid", "eps=0.05", "--omega", "1", "--out", tmp_path / "s.nc"]
    code, _, err = run(capsys, *argv, f"--variant={variant}")
    assert code == 2
    one_error_line(err, *words)


def test_study_default_output_is_the_first_state(tmp_path):
    import xarray as xr

    from pwlreduce.examples import example_path
    from pwlreduce.studies import StudySpec, parse_grid

    path = example_path("mixed_switch.toml")  # states x, v, q (not x1, x2, ...)
    spec = StudySpec(grid=(parse_grid("eps=0.05"),), omega=(1.0,), variants=("min",), system_file=str(path))
    assert spec.output == "x" and StudySpec.from_json(spec.to_json()).output == "x"
    assert StudySpec(grid=(parse_grid("eps=0.05"),), omega=(1.0,), model="bilinear-damping").output == "x1"
    out = tmp_path / "m.nc"
    p = process("study", "--system", path, "--grid", "eps=0.05", "--omega", "1:1.2:0.1", "--variant", "min",
                "--periods", 20, "--record", 2, "--out", out, "--no-progress", "--workers", 1)  # fmt: skip
    assert p.returncode == 0, p.stderr  # was: output 'x1' is not a state of the model (x, v, q)
    assert xr.load_dataset(out).attrs["output"] == "x"
    code = process("study", "--help")
    assert "default: the model's first state" in code.stdout


def test_check_lattice_caches_give_what_a_fresh_computation_gives(monkeypatch):
    """The critical ROM's lattice (order 0) and the matched ROMs' (order 1) share the linear
    programs of the O(1) comparisons on the critical cells, and every fast variable each cell's deep
    direction: order 1 after order 0 solves none of the former and each of the latter once, and gives
    what order 1 alone gives; a second identical call is the first's result."""
    from pwlreduce.models.vehicles import half_car
    from pwlreduce.reduction import lattice

    lps, deeps = [], []
    lp_min, deep_direction = lattice._lp_min, lattice._deep_direction

    def counted_lp(c, A_ub, b_ub, box=None):
        lps.append(box)
        return lp_min(c, A_ub, b_ub, box)

    monkeypatch.setattr(lattice, "_lp_min", counted_lp)
    monkeypatch.setattr(lattice, "_deep_direction", lambda *a: deeps.append(1) or deep_direction(*a))
    shared = half_car()
    first = lattice.lattice_choices(shared, 0, "far-field")
    assert lattice.lattice_choices(shared, 0, "far-field") is first
    n_lp = lps.count(None)
    assert n_lp > 0
    after = lattice.lattice_choices(shared, 1, "far-field")
    assert lps.count(None) == n_lp  # the O(1) comparisons: order 0's
    n_cells = len(lattice._shared(shared.normal_form().system)["cells"])
    assert 0 < len(deeps) <= n_cells  # once a cell, for every fast variable
    del lps[:], deeps[:]
    alone = lattice.lattice_choices(half_car(), 1, "far-field")  # a new system: nothing cached
    assert after == alone and lps.count(None) == n_lp


def test_check_cell_minimum_in_closed_form_is_the_linear_programs():
    """The far-field groups' O(1) comparisons (min of a piece difference over a critical cell):
    where the closed form decides (independent rows or one dependent row, no tie), it gives the
    linear program's answer, unbounded or the value, on random cells with an interior."""
    from scipy.optimize import linprog

    from pwlreduce.reduction.lattice import _UNDECIDED, _cell_min

    rng = np.random.default_rng(7)
    decided = 0
    for _ in range(400):
        s = int(rng.integers(1, 6))
        m = int(rng.integers(1, s + 2))
        A = rng.normal(size=(m, s))
        if m >= 2 and rng.random() < 0.5:
            A[-1] = A[:-1].T @ rng.normal(size=m - 1)  # one dependent row (the full car's wheels)
        b = A @ rng.normal(size=s) + rng.uniform(0.1, 1.0, size=m)  # an interior point
        c = A.T @ rng.normal(size=m) if rng.random() < 0.8 else rng.normal(size=s)
        got = _cell_min(c, A, b)
        if got is _UNDECIDED:
            continue
        decided += 1
        res = linprog(c, A_ub=A, b_ub=b, bounds=[(None, None)] * s, method="highs")
        if res.status == 0:
            assert got is not None and abs(got - res.fun) <= 1e-9 * max(1.0, abs(res.fun))
        else:
            assert got is None  # (HiGHS: unbounded, or "infeasible" from presolve; _lp_min's None either way)
    assert decided > 300
    # a tie (c along one row only, the other multiplier 0) is left to the linear program
    assert _cell_min(np.array([0.0, 1.0]), np.eye(2), np.zeros(2)) is _UNDECIDED


def test_lmi_solver_options_put_clarabel_on_one_thread_where_it_has_threads(monkeypatch):
    """The SDPs run Clarabel on one thread when the installed version has the setting (the same
    certificate as on two, faster on a shared machine), and without the setting otherwise."""
    from pwlreduce.reduction.convergence import sdp

    opts = sdp._options("CLARABEL", 16)
    assert {k: v for k, v in opts.items() if k != "max_threads"} == sdp._SOLVER_OPTIONS["CLARABEL"]
    assert opts.get("max_threads") == (1 if sdp._clarabel_has_threads() else None)
    assert "max_threads" not in sdp._options("SCS", 16)
    assert sdp._options("CLARABEL", sdp.ONE_THREAD_MAX + 1) == sdp._SOLVER_OPTIONS["CLARABEL"]  # a large SDP
    monkeypatch.setattr(sdp, "_clarabel_has_threads", lambda: False)  # an older Clarabel
    assert sdp._options("CLARABEL", 16) == sdp._SOLVER_OPTIONS["CLARABEL"]


# -- coupled classes: `auto` is the bridged composition all the same, and says so ----------------
COUPLED = """
name = "tyre-stop"
eps = 0.01
[parameters]
k_t = 1.8
k_s = 0.9
c = 0.25
[blocks]
slow = ["x1", "x2"]
fast = ["y1", "y2"]
A = [[0, 1], ["-k_s", "-c"]]
B = [[0, -1], [0, "c"]]
C = [[0, 0], ["k_s", "c"]]
D = [[0, 1], ["-k_t", "-c"]]
[[element]]                   # a stop on the slow deflection, acting in the wheel's equation too
name = "stop"
normal = { x1 = -1 }
offset = "-0.4"
gain = { x2 = 2.0, y2 = -2.0 }
[[element]]                   # a tyre that stiffens beyond a compression (an element of y1)
name = "tyre"
normal = { y1 = -1 }
offset = "-0.3"
gain = { y2 = 1.2 }
[[forcing]]
state = "y1"
kind = "cos"
amplitude = "-Omega"
"""


def test_auto_on_coupled_classes_warns_names_the_couplings_and_points_to_the_discontinuous_rom(tmp_path):
    """Where a slow element and an element of a fast coordinate both act in the wheel's equation, the
    critical manifold couples them: `frc --variant auto` runs the bridged composition all the same,
    with one warning line naming the coupling and one naming the fast variables and the region deep
    inside which the lift is not the region's own piece, pointing to the discontinuous ROM."""
    path = tmp_path / "coupled.toml"
    path.write_text(COUPLED)
    p = process("frc", "--system", path, "--variant", "auto", "--omega", "0.8:1.2:0.2", "--out", tmp_path / "o.csv")
    assert p.returncode == 0, p.stderr
    warn = [ln for ln in p.stderr.splitlines() if ln.startswith("pwlreduce: warning: ")]
    assert "Traceback" not in p.stderr
    coupled = [ln for ln in warn if "couples elements of two classes" in ln]
    assert len(coupled) == 1 and "h(y1): stop, tyre" in coupled[0] and "all the same" in coupled[0]
    deep = [ln for ln in warn if "deep inside some regions" in ln]
    assert len(deep) == 1 and "region ++" in deep[0] and "variant 'discontinuous'" in deep[0], warn
    assert (tmp_path / "o.csv").exists()
