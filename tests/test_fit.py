"""`lagrange2c fit FIT.toml` (issue 18, item 5): the worked example's fit file recovers K
and the initial velocity modes of a sound wave through the command line, an HDF5
snapshot serves as the target, and every bad input is one line, exit 2, nothing
written.  The fitted values are checked against the values the target was run from
(examples/calibrate_sound_wave.py TRUE), an independent oracle of the whole chain."""

import json
import re
import shutil
from pathlib import Path

import numpy as np
import pytest

from examples.calibrate_sound_wave import TRUE
from lagrange2c.cli import main
from lagrange2c.differentiate.fitspec import FitError, loads_fit
from lagrange2c.differentiate.sensitivities import SensitivityError

pytest.importorskip("scipy.optimize")  # scipy: the optional [fit] extra (and [test])

EXAMPLES = Path(__file__).resolve().parent.parent / "examples" / "fit_sound_wave"
FILES = ("fit_sound_wave.toml", "fit_sound_wave_model.toml", "fit_sound_wave_initial.npz",
         "fit_sound_wave_target.npz")


@pytest.fixture
def folder(tmp_path):
    """The example's files in a temporary folder, the fit file naming the model spec in
    examples/ (its path is in the emitted header: a copy elsewhere would compile anew)."""
    for name in FILES[2:]:
        shutil.copy(EXAMPLES / name, tmp_path / name)
    text = (EXAMPLES / FILES[0]).read_text()
    (tmp_path / FILES[0]).write_text(text.replace(f'"{FILES[1]}"', json.dumps(str(EXAMPLES / FILES[1]))))
    return tmp_path


def edited(folder, pattern, replacement, count=1):
    """The example fit file with one edit, written beside it as edited.toml."""
    text = (folder / "fit_sound_wave.toml").read_text()
    new, n = re.subn(pattern, replacement, text, count=count, flags=re.M)
    assert n == count, pattern
    (folder / "edited.toml").write_text(new)
    return str(folder / "edited.toml")


def test_the_example_fit_file_recovers_k_and_both_velocity_modes_through_the_cli(folder, capsys):
    out = folder / "out"
    assert main(["fit", str(EXAMPLES / "fit_sound_wave.toml"), "--out", str(out)]) == 0
    result = json.loads((out / "fit.json").read_text())
    got = np.array([result["values"][k] for k in ("K", "vx_sin_x", "vx_cos_x")])
    assert np.abs(got - TRUE).max() < 1e-6, got
    assert result["misfit_start"] > 1e-3 and result["misfit"] < 1e-14
    assert result["adjoint_runs"] == result["forward_runs"] < 60
    assert (out / "fit.png").read_bytes()[:4] == b"\x89PNG"  # [method] plot = true
    assert "K = 0.99999" in capsys.readouterr().out


def test_an_hdf5_snapshot_target_sets_the_time_and_k_alone_is_recovered(folder):
    from lagrange2c.simulate.snapshots import write_snapshot

    target = np.load(folder / "fit_sound_wave_target.npz")
    start = np.load(folder / "fit_sound_wave_initial.npz")
    dt = 0.0034334391598345986
    write_snapshot(folder / "target.hdf5", {"x": np.mod(target["x"], 1.0), "v": target["v"],
                                            "m": start["m"], "h": start["h"], "t": 40 * dt})
    text = (folder / "fit_sound_wave.toml").read_text()
    text = text.replace("fit_sound_wave_target.npz", "target.hdf5")
    text = re.sub(r"^dt = .*$", "", text, flags=re.M)  # the snapshot's time / steps
    # the velocity modes known, K alone fitted
    text = text.replace("[initial]\nfile = \"fit_sound_wave_initial.npz\"", "[initial]\nfile = \"moved.npz\"")
    blocks = text.split("[[unknown]]")
    text = "[[unknown]]".join(blocks[:2]) + blocks[-1][blocks[-1].index("[target]"):]
    np.savez(folder / "moved.npz", x=start["x"], m=start["m"], h=start["h"],
             v=0.05 * np.sin(2 * np.pi * start["x"]) + 0.02 * np.cos(2 * np.pi * start["x"]))
    (folder / "k.toml").write_text(text)
    out = folder / "out"
    assert main(["fit", str(folder / "k.toml"), "--out", str(out)]) == 0
    result = json.loads((out / "fit.json").read_text())
    assert list(result["values"]) == ["K"]
    assert abs(result["values"]["K"] - 1.0) < 1e-6  # the wrapped positions compared by image
    assert abs(result["dt"] - dt) < 1e-15


BAD = [  # (edit of the example, what the one line says)
    ((r"^steps = 40", "steps = 40\nstep = 3"), "unknown key 'step' in [run] (did you mean 'steps'?)"),
    ((r'^parameter = "K"', 'parameter = "kappa"'), "'kappa' is not a parameter of model calibrate_wave_1d"),
    ((r"^bounds = \[0.2, 5.0\]", "bounds = [5.0, 0.2]"), "low must be below high"),
    ((r"^bounds = \[0.2, 5.0\]", "bounds = [0.2, 1.0]"), "start 1.3 is outside bounds"),
    ((r"^bounds = \[0.2, 5.0\]", "bounds = [0.2, nan]"), "must be a finite number"),
    ((r"fit_sound_wave_target.npz", "no_such_target.npz"), "'no_such_target.npz': no such file"),
    ((r'^name = "lbfgsb-adjoint"', 'name = "bfgs"'), "must be one of lbfgsb-adjoint, lbfgsb-fd"),
    ((r'^fields = \["x", "v"\]', 'fields = ["x", "pressure"]'), "must be one of x, v, rho"),
    ((r'^spec = .*$', 'scene = "sod"'), "has dissipation"),
    ((r'^velocity = "sin"', 'velocity = "sin"\ncomponent = "y"'), "a 1D model has only x"),
    ((r'^parameter = "K"', 'parameter = "__import__(\'os\')"'), "must be a parameter name"),
]


@pytest.mark.parametrize("edit, message", BAD, ids=[m for _, m in BAD])
def test_a_bad_fit_file_is_one_line_exit_2_and_nothing_written(folder, capsys, edit, message):
    path = edited(folder, *edit)
    out = folder / "out"
    assert main(["fit", path, "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("lagrange2c: error: "), err
    assert message in err[0], err
    assert not out.exists()


def test_without_scipy_the_fit_is_one_line_naming_the_extra_exit_2_and_nothing_written(folder, capsys,
                                                                                         monkeypatch):
    import sys

    monkeypatch.setitem(sys.modules, "scipy.optimize", None)  # (import scipy.optimize now fails)
    out = folder / "out"
    assert main(["fit", str(folder / "fit_sound_wave.toml"), "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "pip install 'lagrange2c[fit]'" in err[0], err
    assert not out.exists()
    monkeypatch.undo()  # control: with scipy the check passes, and the fit's own check (later) speaks
    path = edited(folder, r'^parameter = "K"', 'parameter = "kappa"')
    assert main(["fit", path, "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "'kappa' is not a parameter" in err[0] and "lagrange2c[fit]" not in err[0], err


def test_a_target_with_another_particle_count_is_one_line_and_nothing_written(folder, capsys):
    target = np.load(folder / "fit_sound_wave_target.npz")
    np.savez(folder / "short.npz", x=target["x"][:-1], v=target["v"][:-1])
    path = edited(folder, r"fit_sound_wave_target.npz", "short.npz")
    assert main(["fit", path, "--out", str(folder / "out")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "x has shape (63, 1), but the initial state has 64 particles" in err[0], err
    assert not (folder / "out").exists()


def test_the_fit_file_is_read_without_evaluating_any_of_its_text():
    base = EXAMPLES
    text = (EXAMPLES / "fit_sound_wave.toml").read_text()
    fs = loads_fit(text, "f.toml", base)
    assert fs.parameters == ("K",) and [u.velocity for u in fs.unknowns] == [None, "sin", "cos"]
    for hostile in ("1e3 * 2", "__import__('os').system('true')", "K + 1"):
        with pytest.raises(FitError, match="must be a number, got a string"):
            loads_fit(text.replace("start = 1.3", f"start = {json.dumps(hostile)}"), "f.toml", base)


def test_a_density_misfit_has_the_gradient_of_central_differences_of_whole_runs():
    """The rho term's share comes from one more adjoint evaluation at the end state; the
    same gradient without it (the v term alone) is the negative control."""
    from dataclasses import replace

    from examples.calibrate_sound_wave import START, sound_wave_problem

    wave = sound_wave_problem()
    target_rho = wave._density(wave.target_x, wave.target_v)
    problem = replace(wave, fields=("v", "rho"), target_rho=target_rho)
    _, adjoint = problem.value_and_gradient(START)
    _, fd = problem.value_and_fd_gradient(START, eps=1e-6)
    assert np.allclose(adjoint, fd, rtol=1e-6, atol=1e-12 * np.abs(fd).max()), (adjoint, fd)
    _, v_only = replace(wave, fields=("v",)).value_and_gradient(START)
    assert np.abs(v_only - fd).max() > 1e-2 * np.abs(fd).max()
    with pytest.raises(SensitivityError, match="a misfit of rho needs target_rho"):
        replace(wave, fields=("rho",))


@pytest.mark.slow
def test_a_snapshot_written_by_lagrange2c_run_is_a_target_and_the_scene_k_is_recovered(tmp_path):
    """The scene's own run (adaptive dt) as the target of a fixed-dt fit of its model:
    K = P0 / rho0^gamma = 1/gamma = 0.6 back to the time-step error, and the velocity
    mode (none was added) back to zero."""
    run = tmp_path / "run"
    assert main(["run", "sound_wave_1d", "--particles", "32", "--t-end", "0.05", "--snapshots", "1",
                 "--threads", "1", "--out", str(run)]) == 0
    steps = json.loads((run / "summary.json").read_text())["steps"]
    (run / "fit.toml").write_text(f"""
[model]
scene = "sound_wave_1d"
particles = 32
[run]
steps = {steps}
[[unknown]]
parameter = "K"
start = 0.8
bounds = [0.3, 2.0]
[[unknown]]
velocity = "sin"
start = 0.0
bounds = [-0.01, 0.01]
[target]
file = "snapshot_0001.hdf5"
fields = ["x", "v", "rho"]
""")
    assert main(["fit", str(run / "fit.toml"), "--out", str(tmp_path / "fit")]) == 0
    result = json.loads((tmp_path / "fit" / "fit.json").read_text())
    assert abs(result["values"]["K"] - 0.6) < 1e-3, result["values"]
    assert abs(result["values"]["vx_sin_x"]) < 1e-6 and result["misfit"] < 1e-3 * result["misfit_start"]
