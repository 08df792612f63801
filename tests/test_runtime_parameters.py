"""[codegen] runtime_parameters: parameters read from NAME_parameters at run time.

The oracle of the values is the folded build: a model whose [parameters] hold v,
compiled with v folded into the C, against the run-time build set to v.
"""

import shutil
import subprocess

import numpy as np
import pytest
from conftest import ROOT, run_cli

import lagrange2c
from lagrange2c import api
from lagrange2c.errors import ParameterError, SpecError
from lagrange2c.front.spec import loads_spec
from lagrange2c.verify.golden import RUNTIME_VARIANTS, runtime_variant_files

SPEC = """\
name = "{name}"
dimension = {d}
[lagrangian]
density = "rho*v2/2 - rho*u - rho*g*{axis}"
[lagrangian.definitions]
u = "K*rho**(gamma - 1)/(gamma - 1)"
[parameters]
K = {K}
gamma = {gamma}
g = 0.5
[kernel]
name = "cubic_spline"
{extra}"""
RUNTIME = '[codegen]\nruntime_parameters = ["K", "gamma"]\n'
ADAPTIVE = '[smoothing]\nmode = "adaptive"\neta = 1.2\ntolerance = 1e-13\n'
DEFAULTS = dict(K=1.0, gamma=1.4)
VALUES = (dict(K=0.7, gamma=5 / 3), dict(K=2.5, gamma=1.2))


def spec_text(d=1, extra=RUNTIME, name=None, **values):
    values = {**DEFAULTS, **values}
    name = name or f"rtp_{d}d_" + ("runtime" if "runtime" in extra else "folded")
    return SPEC.format(name=name, d=d, axis="xyz"[d - 1], extra=extra,
                       **{k: repr(float(v)) for k, v in values.items()})


def state(d, n_side, seed=3):
    rng = np.random.default_rng(seed)
    grid = np.stack(np.meshgrid(*[np.arange(n_side)] * d, indexing="ij"), -1).reshape(-1, d)
    x = (grid + 0.2 * rng.uniform(-1, 1, grid.shape)) / n_side
    v = 0.3 * rng.standard_normal(x.shape)
    return x, v, rng.uniform(0.8, 1.2, len(x)) / len(x), 1.3 / n_side


def relative_differences(a, b):
    """max |a - b| / max |b| of every output the two have."""
    return {k: float(np.max(np.abs(np.asarray(a[k]) - np.asarray(b[k])))
                     / max(np.max(np.abs(np.asarray(b[k]))), 1e-300)) for k in b}


def count_builds(monkeypatch):
    """The libraries api.build returned, appended as they are built or loaded."""
    built = []
    original = api.build

    def counting(*args, **kwargs):
        built.append(original(*args, **kwargs))
        return built[-1]

    monkeypatch.setattr(api, "build", counting)
    return built


def check_against_folded(monkeypatch, d, n_side, extra=""):
    """Not bit-identical: folded, gamma - 1 is an exact literal and rho**(gamma - 2) a pow of
    a rational; at run time both are rounded double operations (docs/parameters.md)."""
    built = count_builds(monkeypatch)
    runtime = lagrange2c.loads(spec_text(d, RUNTIME + extra))
    x, v, m, h = state(d, n_side)
    at_default = runtime.evaluate(x, v, m, h, threads=1)
    for values in VALUES:
        runtime.set_parameters(**values)
        assert runtime.parameters == pytest.approx(values, rel=0, abs=0)
        got = runtime.evaluate(x, v, m, h, threads=1)
        folded = lagrange2c.loads(spec_text(d, extra, **values)).evaluate(x, v, m, h, threads=1)
        worst = relative_differences(got, folded)
        assert max(worst.values()) < 1e-14, worst
        # negative control: the values are not ignored (the default differs from v)
        assert max(relative_differences(at_default, folded).values()) > 1e-3
    # one library for the run-time model (both values), one per folded build
    assert len(built) == 1 + len(VALUES)
    assert len({id(lib.lib) for lib in built}) == 1 + len(VALUES)


def test_a_runtime_parameter_build_set_to_v_matches_the_folded_build_of_v_in_1d_with_one_compile(
        monkeypatch):
    check_against_folded(monkeypatch, 1, 40)


@pytest.mark.slow
def test_a_runtime_parameter_build_matches_the_folded_builds_in_3d_with_adaptive_h(monkeypatch):
    check_against_folded(monkeypatch, 3, 6, ADAPTIVE)


@pytest.fixture(scope="module")
def model():
    m = lagrange2c.loads(spec_text(1))
    m.compile()
    return m


def test_an_unknown_parameter_name_is_a_parameter_error_and_sets_nothing(model):
    before = model.parameters
    with pytest.raises(ParameterError, match="has no run-time parameter 'nope': its run-time "
                                             "parameters are K, gamma") as info:
        model.set_parameters(gamma=2.0, nope=1.0)
    assert "\n" not in str(info.value)
    assert model.parameters == before
    with pytest.raises(ParameterError, match="'nope'"):
        model.get_parameter("nope")


def test_a_folded_parameter_is_named_as_folded_and_a_non_number_is_refused(model):
    with pytest.raises(ParameterError, match="'g' of model rtp_1d_runtime is folded into the C: "
                                             r"list it in \[codegen\] runtime_parameters"):
        model.set_parameters(g=1.0)
    for bad in ("1.4x", None, float("nan"), float("inf"), True):
        with pytest.raises(ParameterError, match="run-time parameter gamma: must be a"):
            model.set_parameters(gamma=bad)
    assert model.get_parameter("gamma") == 1.4


def test_a_model_without_runtime_parameters_says_it_has_none():
    folded = lagrange2c.loads(spec_text(1, "", **VALUES[0]))  # (compiled by the test above)
    assert folded.parameters == {}
    with pytest.raises(ParameterError, match=r"it has none \(\[codegen\] runtime_parameters\)"):
        folded.compiled.set_parameters(K=1.0)


def test_the_c_queries_name_the_parameters_and_give_the_spec_defaults(model):
    lib, ffi = model.compiled.lib, model.compiled.ffi
    assert [lib.rtp_1d_runtime_parameter_index(n) for n in (b"K", b"gamma", b"g", b"")] == [0, 1, -1, -1]
    assert lib.rtp_1d_runtime_parameter_index(ffi.NULL) == -1
    assert [ffi.string(lib.rtp_1d_runtime_parameter_name(k)) for k in (0, 1)] == [b"K", b"gamma"]
    assert lib.rtp_1d_runtime_parameter_name(2) == ffi.NULL == lib.rtp_1d_runtime_parameter_name(-1)
    prm = ffi.new("rtp_1d_runtime_parameters *", lib.rtp_1d_runtime_parameters_default())
    assert (prm.K, prm.gamma) == (1.0, 1.4)
    lib.rtp_1d_runtime_parameter_at(prm, 1)[0] = 3.0
    assert prm.gamma == 3.0
    assert lib.rtp_1d_runtime_parameter_at(prm, 2) == ffi.NULL
    assert lib.rtp_1d_runtime_parameter_at(ffi.NULL, 0) == ffi.NULL


HOST = r"""#include "rtp_1d_runtime.h"
#include <stdio.h>
#define SHOW(n, v) printf(#n " %g %g\n", prm.n, v);
/* three particles; pressure = K rho^gamma, so doubling K doubles it (rho does not change) */
int main(void)
{
    double x[3] = {0.0, 0.1, 0.25}, vx[3] = {0.0, 0.0, 0.0}, m[3] = {0.1, 0.1, 0.1}, h[3] = {0.2, 0.2, 0.2};
    double rho[3], drho_dt[3], ax[3], pressure[3], du_dt[3], energy[3], first[3];
    rtp_1d_runtime_particles p = {3, x, vx, m, h, rho, drho_dt, ax, pressure, du_dt, energy};
    rtp_1d_runtime_parameters prm = rtp_1d_runtime_parameters_default();
    rtp_1d_runtime_options opt = {1, NULL, NULL};
    if (RTP_1D_RUNTIME_ABI_CHECK() != RTP_1D_RUNTIME_OK) return 1;
    if (rtp_1d_runtime_evaluate(&p, NULL, NULL) != RTP_1D_RUNTIME_OK) return 2;
    for (int k = 0; k < 3; ++k) first[k] = pressure[k];
    *rtp_1d_runtime_parameter_at(&prm, rtp_1d_runtime_parameter_index("K")) = 2.0;
    opt.parameters = &prm;
    if (rtp_1d_runtime_evaluate(&p, &opt, NULL) != RTP_1D_RUNTIME_OK) return 3;
    RTP_1D_RUNTIME_PARAMETERS(SHOW)
    for (int k = 0; k < 3; ++k) printf("%.17g\n", pressure[k] / first[k]);
    return 0;
}
"""


def test_a_c_host_sets_a_parameter_by_name_and_lists_them_with_the_x_macro(model, tmp_path):
    model.write_c(tmp_path)
    header = (tmp_path / "rtp_1d_runtime.h").read_text()
    assert ("#define RTP_1D_RUNTIME_PARAMETERS(RTP_1D_RUNTIME_X) RTP_1D_RUNTIME_X(K, 1.0) "
            "RTP_1D_RUNTIME_X(gamma, 1.4)\n") in header
    (tmp_path / "host.c").write_text(HOST)
    cc = ["cc", "-std=c99", "-Wall", "-Wextra", "-Wshadow", "-Werror", "-pedantic", "-fopenmp", "-O1"]
    subprocess.run([*cc, "-o", str(tmp_path / "host"), "host.c", "rtp_1d_runtime.c", "-lm"],
                   check=True, cwd=tmp_path)
    out = subprocess.run([str(tmp_path / "host")], capture_output=True, text=True, check=True).stdout
    lines = out.splitlines()
    assert lines[:2] == ["K 2 1", "gamma 1.4 1.4"]
    assert [float(r) for r in lines[2:]] == pytest.approx([2.0] * 3, rel=1e-15)


def test_a_folded_build_has_no_parameters_struct_and_unchanged_options():
    src = lagrange2c.loads(spec_text(1, "", name="rtp_1d_folded")).source
    assert "_parameters" not in src.header and "param_" not in src.source


@pytest.mark.parametrize("value, message", [
    ('["K", "nope"]', "'nope' is not a name of [parameters]"),
    ('["u"]', "'u' is not a name of [parameters] (it is defined in [lagrangian.definitions])"),
    ('["K", "K"]', "'K' is listed twice"),
    ('"some"', 'must be "all" or an array of [parameters] names, got a string'),
    ("[1]", "must be an array of names (strings)"),
    ("3", 'must be "all" or an array of [parameters] names, got an integer'),
])
def test_a_bad_runtime_parameters_entry_is_one_line_naming_the_key(value, message):
    with pytest.raises(SpecError) as info:
        loads_spec(spec_text(1, f"[codegen]\nruntime_parameters = {value}\n"), source="m.toml")
    assert str(info.value) == f"m.toml: [codegen] runtime_parameters: {message}"


@pytest.mark.parametrize("name, why", [
    ("errno", "a macro (or a reserved name) of the C headers the generated code includes"),
    ("M_sun", "a macro (or a reserved name) of the C headers the generated code includes"),
    ("RTP_1D_RUNTIME_k", "in the namespace of the model's own macros (RTP_1D_RUNTIME_...)"),
    ("new", "a C++ keyword (the header is read by C++ hosts)"),
])
def test_a_runtime_parameter_that_cannot_be_a_struct_member_is_refused_when_emitting(name, why):
    text = spec_text(1, f'[codegen]\nruntime_parameters = ["{name}"]\n').replace("g = 0.5", f"g = 0.5\n{name} = 0.5")
    with pytest.raises(SpecError) as info:
        lagrange2c.loads(text, source="m.toml").source
    assert str(info.value) == (f"m.toml: [codegen] runtime_parameters: '{name}' is {why}: it cannot be a "
                               "field of rtp_1d_runtime_parameters; rename the parameter")


def test_all_makes_every_parameter_a_runtime_one_in_the_order_of_parameters():
    spec = loads_spec(spec_text(1, '[codegen]\nruntime_parameters = ["g", "K"]\n'))
    assert spec.runtime_parameters == ("K", "g")
    spec = loads_spec(spec_text(1, '[codegen]\nruntime_parameters = "all"\n'))
    assert spec.runtime_parameters == ("K", "gamma", "g")


def test_the_cli_emit_refuses_a_bad_runtime_parameter_with_exit_2_and_no_output(tmp_path):
    path = tmp_path / "bad.toml"
    path.write_text(spec_text(1, '[codegen]\nruntime_parameters = ["Kk"]\n'))
    code, out, err = run_cli("emit", path, "-o", tmp_path / "out")
    assert code == 2
    assert err.strip().splitlines() == [f"lagrange2c: error: {path}: [codegen] runtime_parameters: "
                                        "'Kk' is not a name of [parameters]"]
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize("folder", sorted(RUNTIME_VARIANTS))
def test_the_golden_runtime_parameter_variants_are_up_to_date_and_strict_c99(folder):
    files = runtime_variant_files(folder, ROOT)
    for rel, text in files.items():
        path = ROOT / rel
        assert path.exists() and path.read_text() == text, f"{rel}: run python -m lagrange2c.verify.golden"
    source = next(ROOT / rel for rel in files if rel.suffix == ".c")
    for cc in [c for c in ("gcc", "clang") if shutil.which(c)]:
        subprocess.run([cc, "-std=c99", "-Wall", "-Wextra", "-Wshadow", "-Werror", "-pedantic",
                        "-fsyntax-only", "-I", str(ROOT / "generated"), str(source)], check=True)


DISSIPATION = {"viscosity": {"alpha": 1.0, "beta": 2.0}, "conductivity": {"alpha": 0.5}}
SET_DISSIPATION = dict(viscosity_alpha=0.3, viscosity_beta=1.5, conductivity_alpha=0.8, gamma=1.25)


def advanced(model, steps=5):
    """The state after a few fixed steps of the model's own integrator (its parameters)."""
    from lagrange2c.run.runtime import Integrator, particle_state

    x, v, m, h = state(1, 40)
    integ = Integrator(model.compiled, particle_state(model.interface, x, v, m, h), threads=1,
                       dt_fixed=2e-3)
    integ.advance(1.0, max_steps=steps)
    return integ.arrays


def test_scene_dissipation_coefficients_at_run_time_step_as_the_folded_build_of_the_same_values():
    from lagrange2c.simulate.driver import with_integrator

    runtime = with_integrator(lagrange2c.loads(spec_text(1, '[codegen]\nruntime_parameters = ["gamma"]\n')),
                              {**DISSIPATION, "runtime_parameters": "all"})
    assert runtime.parameters == dict(gamma=1.4, viscosity_alpha=1.0, viscosity_beta=2.0,
                                      conductivity_alpha=0.5)
    before = advanced(runtime)
    runtime.set_parameters(**SET_DISSIPATION)
    got = advanced(runtime)
    folded = with_integrator(lagrange2c.loads(spec_text(1, "", gamma=1.25)), {
        "viscosity": {"alpha": 0.3, "beta": 1.5}, "conductivity": {"alpha": 0.8}})
    want = advanced(folded)
    assert max(relative_differences(got, want).values()) < 1e-13
    assert max(relative_differences(before, want).values()) > 1e-6  # (the values act)


@pytest.mark.parametrize("value, message", [
    (["viscosity_alpha", "switch_alpha_min"], "'switch_alpha_min' is not a coefficient of this "
                                              "dissipation; it has viscosity_alpha, viscosity_beta"),
    ("some", 'must be "all" or an array of coefficient names, got a string \'some\''),
])
def test_a_bad_dissipation_runtime_parameters_entry_is_one_line(value, message):
    from lagrange2c.simulate.scene_inputs import dissipation_from

    with pytest.raises(SpecError) as info:
        dissipation_from({"viscosity": {"alpha": 1.0}, "runtime_parameters": value})
    assert str(info.value) == f"[scene.dissipation] runtime_parameters: {message}"


def test_with_a_switch_the_viscosity_alpha_is_per_particle_and_not_a_runtime_coefficient():
    from lagrange2c.simulate.scene_inputs import dissipation_from

    diss = dissipation_from({"viscosity": {"alpha": 1.0}, "switch": {"alpha_min": 0.1},
                             "runtime_parameters": "all"})
    assert diss.runtime == ("viscosity_beta", "switch_alpha_min", "switch_alpha_max")


def scene_with_runtime_viscosity(tmp_path):
    path = tmp_path / "scene.toml"
    path.write_text('[scene]\nbase = "sound_wave_1d"\nt_end = 0.01\nn_outputs = 1\n[scene.dissipation]\n'
                    'runtime_parameters = "all"\nviscosity = { alpha = 1.0, beta = 2.0 }\n')
    return path


@pytest.mark.parametrize("setting, message", [
    ("gamma=1.3", "--set gamma: the model sound_wave_1d has no run-time parameter of that name: its "
                  "run-time parameters are viscosity_alpha, viscosity_beta"),
    ("viscosity_alpha=x1", "argument --set: viscosity_alpha: must be a number, got 'x1'"),
    ("viscosity_alpha=nan", "argument --set: viscosity_alpha: must be finite, got 'nan'"),
    ("viscosity_alpha", "argument --set: must be NAME=VALUE, got 'viscosity_alpha'"),
])
def test_run_set_refuses_a_bad_name_or_value_in_one_line_with_exit_2_and_writes_nothing(
        tmp_path, setting, message):
    out = tmp_path / "run"
    code, _, err = run_cli("run", scene_with_runtime_viscosity(tmp_path), "--particles", "16",
                           "--set", setting, "--out", out)
    assert code == 2
    assert err.strip().splitlines()[-1].startswith(f"lagrange2c: error: {message}")
    assert len(err.strip().splitlines()) == 1 and not out.exists()


@pytest.mark.slow
def test_run_set_runs_the_scene_with_the_value_and_reports_it_in_the_summary_and_snapshots(tmp_path):
    import json

    import h5py

    out = tmp_path / "run"
    code, _, err = run_cli("run", scene_with_runtime_viscosity(tmp_path), "--particles", "16",
                           "--set", "viscosity_alpha=0.5", "--threads", "1", "--out", out)
    assert code == 0, err
    summary = json.loads((out / "summary.json").read_text())
    assert summary["runtime_parameters"] == {"viscosity_alpha": 0.5, "viscosity_beta": 2.0}
    with h5py.File(out / "snapshot_0001.hdf5") as f:
        assert f["HydroScheme"].attrs["Viscosity alpha"][0] == 0.5


def test_the_c_at_set_values_matches_the_30_digit_sympy_passes_at_those_values(model):
    """An oracle beside the folded build: the derived passes evaluated by mpmath."""
    from lagrange2c.run.runtime import particle_state
    from lagrange2c.verify.check import random_state, relative_difference, sympy_reference

    state = random_state(model.spec, 12, seed=4)
    cols = particle_state(model.equations, state["x"], state["v"], state["m"], state["h"], state["fields"])
    try:
        model.set_parameters(**VALUES[1])
        got = model.compiled.evaluate_columns(cols, threads=1)
        worst = relative_difference(got, sympy_reference(model.derivation, state, VALUES[1]))
        stale = relative_difference(got, sympy_reference(model.derivation, state))  # the defaults
    finally:
        model.set_parameters(**DEFAULTS)
    assert max(worst.values()) < 1e-13, worst
    assert max(stale.values()) > 1e-3
