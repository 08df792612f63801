"""The command line: each subcommand, and one clear line with exit code 2 for bad input."""

import json
import os
import pathlib
import re

import numpy as np
import pytest
from conftest import example, run_cli, run_cli_process

from lagrange2c.front.spec import load_spec
from lagrange2c.verify.check import random_state


def _state(tmp_path, name="polytrope_2d", n=50, **override):
    spec = load_spec(example(name))
    st = random_state(spec, n, seed=1)
    arrays = dict(x=st["x"], v=st["v"], m=st["m"], h=st["h"])
    arrays.update(override)
    path = tmp_path / "in.npz"
    np.savez(path, **arrays)
    return path, arrays


def _one_error_line(err):
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("lagrange2c: error: "), err
    return lines[0]


def test_emit_writes_header_and_source(tmp_path):
    code, out, err = run_cli("emit", example("polytrope_3d"), "-o", tmp_path / "c")
    assert code == 0, err
    assert sorted(p.name for p in (tmp_path / "c").iterdir()) == ["l2c_runtime.h", "polytrope_3d.c",
                                                                   "polytrope_3d.h"]
    assert "polytrope_3d.c" in out


def test_derive_prints_the_steps_in_the_seeds_order():
    code, out, err = run_cli("derive", example("polytrope_1d"))
    assert code == 0, err
    headings = [line for line in out.splitlines() if line.startswith("## ")]
    assert [h.split(". ", 1)[1] for h in headings] == [
        "Kernel", "Interpolation", "Discrete Lagrangian (Monaghan recipe)", "Variation",
        "Euler-Lagrange equation per particle (seed eqs. 26-28)", "Loop formulas after CSE"]
    assert "\\sigma_1 = \\frac{2}{3}" in out and "```c" in out


def test_eval_contract_and_repeat(tmp_path):
    state, arrays = _state(tmp_path)
    out_path = tmp_path / "out.npz"
    code, out, err = run_cli("eval", example("polytrope_2d"), "--state", state, "--out",
                             out_path, "--repeat", "3", "--threads", "1")
    assert code == 0, err
    timing = json.loads(out.strip().splitlines()[-1])
    assert timing["n"] == 50 and timing["seconds_per_eval"] > 0
    with np.load(out_path) as res:
        assert res["rho"].shape == (50,) and res["a"].shape == (50, 2)
        assert res["drho_dt"].shape == (50,) and res["h"].shape == (50,)
        np.testing.assert_array_equal(res["h"], arrays["h"])


def test_check_passes_and_reports(tmp_path):
    code, out, err = run_cli("check", example("polytrope_1d"), "--particles", "20",
                             "--explicit-particles", "4")
    assert code == 0, err
    assert "largest relative difference" in out and "within tolerance" in out


def test_check_fails_above_tolerance():
    code, out, _ = run_cli("check", example("polytrope_1d"), "--particles", "10",
                           "--explicit-particles", "0", "--tolerance", "1e-30")
    assert code == 1 and "ABOVE" in out


def test_check_holds_a_float32_build_to_its_documented_bound_by_default(tmp_path):
    """A mixed build differs from SymPy by float32 round-off (~1e-7): the default
    tolerance is its bound 1e-5 (docs/precision.md), double's stays 1e-12."""
    text = pathlib.Path(example("polytrope_1d")).read_text()
    spec = tmp_path / "mixed.toml"
    spec.write_text(text.replace("[codegen]", '[codegen]\nprecision = "mixed"', 1) if "[codegen]" in text
                    else text + '\n[codegen]\nprecision = "mixed"\n')
    args = ("--particles", "10", "--explicit-particles", "0")
    code, out, err = run_cli("check", str(spec), *args)
    assert code == 0 and "within tolerance 1e-05" in out, out + err
    code, out, _ = run_cli("check", str(spec), *args, "--tolerance", "1e-12")
    assert code == 1 and "ABOVE" in out  # (the control: float32's error is above double's tolerance)
    code, out, _ = run_cli("check", example("polytrope_1d"), *args)
    assert code == 0 and "within tolerance 1e-12" in out


def test_cache_show_and_clear(tmp_path):
    env_dir = tmp_path / "cache"
    os.environ_backup = dict(os.environ)
    try:
        os.environ["LAGRANGE2C_CACHE_DIR"] = str(env_dir)
        state, _ = _state(tmp_path)
        for _ in range(2):  # the second run must reuse the module
            assert run_cli("eval", example("polytrope_2d"), "--state", state, "--out",
                           tmp_path / "o.npz")[0] == 0
        code, out, _ = run_cli("cache")
        assert code == 0 and "(1 module(s)" in out
        code, out, _ = run_cli("cache", "clear")
        assert code == 0 and "removed 1" in out
        assert "(0 module(s)" in run_cli("cache")[1]
    finally:
        os.environ.clear()
        os.environ.update(os.environ_backup)


BAD_SPECS = {
    "toml": ("name = 'x'\ndimension = [", "invalid TOML"),
    "missing": ("name = 'x'\ndimension = 2\n[kernel]\nname = 'cubic_spline'\n", "lagrangian"),
    "unknown_symbol": ("name='x'\ndimension=2\n[lagrangian]\ndensity='rho*v2/2 - foo'\n"
                       "[kernel]\nname='cubic_spline'\n", "unknown name 'foo'"),
    "injection": ("name='x'\ndimension=2\n[lagrangian]\n"
                  "density='__import__(\"os\").system(\"touch PWNED\")'\n"
                  "[kernel]\nname='cubic_spline'\n", "not allowed"),
    "unknown_function": ("name='x'\ndimension=2\n[lagrangian]\ndensity='rho*v2/2 - erf(rho)'\n"
                         "[kernel]\nname='cubic_spline'\n", "unknown function 'erf'"),
    "bad_kernel": ("name='x'\ndimension=2\n[lagrangian]\ndensity='rho*v2/2'\n"
                   "[kernel]\nexpression='exp(-q**2)'\n", "compact support"),
    "zero_support": ("name='x'\ndimension=2\n[lagrangian]\ndensity='rho*v2/2'\n"
                     "[kernel]\nexpression='(1-q)**2'\nsupport = 0\n", "support"),
    "singular": ("name='x'\ndimension=2\n[lagrangian]\ndensity='rho*vx - rho**2'\n"
                 "[kernel]\nname='cubic_spline'\n", "mass matrix"),
}


@pytest.mark.parametrize("case", sorted(BAD_SPECS))
def test_bad_spec_gives_one_line_and_exit_2(case, tmp_path):
    text, message = BAD_SPECS[case]
    spec = tmp_path / "bad.toml"
    spec.write_text(text)
    code, out, err = run_cli("emit", spec, "-o", tmp_path / "out", cwd=tmp_path)
    assert code == 2
    line = _one_error_line(err)
    assert str(spec) in line and message in line, line
    assert not (tmp_path / "out").exists() and not (tmp_path / "PWNED").exists()


@pytest.mark.parametrize("override, message", [
    (dict(x=np.zeros((50, 3))), "'x': expected shape (N, 2)"),
    (dict(m=np.ones(49)), "'m': expected shape (50,)"),
    (dict(h=np.r_[np.ones(49), np.nan]), "'h': non-finite value at particle 49"),
    (dict(m=np.r_[np.ones(49), -1.0]), "'m': must be positive"),
    (dict(v=np.full((50, 2), np.inf)), "'v': non-finite value at particle 0"),
])
def test_bad_state_gives_one_line_and_exit_2(override, message, tmp_path):
    state, _ = _state(tmp_path, **override)
    out_path = tmp_path / "out.npz"
    code, out, err = run_cli("eval", example("polytrope_2d"), "--state", state, "--out", out_path)
    assert code == 2
    line = _one_error_line(err)
    assert str(state) in line and message in line, line
    assert not out_path.exists()


def test_missing_state_file_and_missing_key(tmp_path):
    code, _, err = run_cli("eval", example("polytrope_2d"), "--state", tmp_path / "nope.npz",
                           "--out", tmp_path / "o.npz")
    assert code == 2 and "no such file" in _one_error_line(err)
    np.savez(tmp_path / "partial.npz", x=np.zeros((3, 2)))
    code, _, err = run_cli("eval", example("polytrope_2d"), "--state", tmp_path / "partial.npz",
                           "--out", tmp_path / "o.npz")
    assert code == 2 and "missing array(s) v, m, h" in _one_error_line(err)


def test_missing_spec_file(tmp_path):
    # a real child (python -m lagrange2c.cli): the entry point's exit status, not main()'s return
    code, _, err = run_cli_process("derive", tmp_path / "nope.toml")
    assert code == 2 and "cannot read spec" in _one_error_line(err)


def test_emit_with_build_files(tmp_path):
    code, out, err = run_cli("emit", example("polytrope_1d"), "-o", tmp_path, "--build",
                             "cmake,make,pkgconfig")
    assert code == 0, err
    names = sorted(p.name for p in tmp_path.iterdir())
    assert names == ["CMakeLists.txt", "Makefile", "l2c_runtime.h", "polytrope_1d.c", "polytrope_1d.h",
                     "polytrope_1d.pc"]
    code, _, err = run_cli("emit", example("polytrope_1d"), "-o", tmp_path / "x", "--build", "scons")
    assert code == 2 and "unknown kind(s) scons" in _one_error_line(err)
    assert not (tmp_path / "x").exists()


def test_emit_with_integrator_compiles_strictly(tmp_path):
    import subprocess

    code, _, err = run_cli("emit", example("polytrope_2d"), "-o", tmp_path, "--integrator",
                           "--dissipation", '{"viscosity": {"alpha": 1, "beta": 2}}')
    assert code == 0, err
    src = (tmp_path / "polytrope_2d.c").read_text()
    assert "polytrope_2d_advance" in src and "polytrope_2d_stable_time_step" in src
    assert "viscosity" in src
    proc = subprocess.run(["gcc", "-std=c99", "-Wall", "-Wextra", "-Werror", "-pedantic", "-c",
                           "polytrope_2d.c"], cwd=tmp_path, capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr
    code, _, err = run_cli("emit", example("polytrope_2d"), "-o", tmp_path / "x", "--integrator",
                           "--dissipation", '{"visc": 1}')
    assert code == 2 and "unknown dissipation term(s) visc" in _one_error_line(err)


def test_compiler_flags_are_a_separate_cache_entry(tmp_path):
    state, _ = _state(tmp_path, n=30)
    for extra in ([], ["--march-native", "--opt=-O2"]):
        code, _, err = run_cli("eval", example("polytrope_2d"), "--state", state, "--out",
                               tmp_path / "o.npz", *extra)
        assert code == 0, err
    from lagrange2c.run.jit import BuildOptions

    assert "-march=native" in BuildOptions(march_native=True).compile_args()
    assert "-march=native" not in BuildOptions().compile_args()


def test_emit_with_dissipation_puts_the_heat_into_the_entropy_field(tmp_path):
    """u = A rho^(gamma-1)/(gamma-1): the dissipated heat must raise A (dA/dt in the
    kick), as in a scene; without a heat field it would be lost."""
    code, _, err = run_cli("emit", example("entropy_gas_1d"), "-o", tmp_path, "--integrator",
                           "--dissipation", '{"viscosity": {"alpha": 1, "beta": 2}}')
    assert code == 0, err
    src = (tmp_path / "entropy_gas_1d.c").read_text()
    assert "dA_dt" in src and re.search(r"A\[i\] \+= dt \* p->dA_dt\[i\]", src)
