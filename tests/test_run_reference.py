"""What a run reports knows its meaning (issue 19): an exact solution past its validity,
for another model or for other initial conditions is no comparison (skipped, with the
reason printed and in summary.json); energy and momentum a model does not conserve are
said to be so; the scene's diagnostics are printed and plotted; a run tells its user
what it is doing from its first second, with a progress bar off a terminal too (a whole
run's stage lines: tests/test_run_arguments.py, the --overwrite run)."""

import contextlib
import dataclasses
import io
import json
import subprocess
import sys

import numpy as np
import pytest
from conftest import ROOT

from lagrange2c.cli import main
from lagrange2c.simulate.driver import conservation, load_scene_file, scene_model
from lagrange2c.simulate.exact import riemann
from lagrange2c.simulate.feedback import Progress
from lagrange2c.simulate.scenes import get
from lagrange2c.simulate.scenes import sod as SOD


def run(*argv):
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        code = main([str(a) for a in argv])
    return code, out.getvalue(), err.getvalue()


def test_sods_exact_solution_holds_until_the_two_interfaces_waves_meet():
    slowest, fastest = riemann.wave_speeds(SOD.LEFT, SOD.RIGHT, SOD.GAMMA)
    t = get("sod").exact_until
    assert t == pytest.approx(0.2854, abs=1e-4)
    # the oracle: the sampled solution is undisturbed just outside the waves, disturbed inside
    x = np.array([slowest * t * 0.999, fastest * t * 0.999, slowest * t * 1.001, fastest * t * 1.001])
    s = riemann.solve(SOD.LEFT, SOD.RIGHT, SOD.GAMMA, x, t)
    assert s["rho"][0] < SOD.LEFT[0] and s["rho"][1] > SOD.RIGHT[0]
    assert s["rho"][2] == SOD.LEFT[0] and s["rho"][3] == SOD.RIGHT[0]
    assert get("sod").reference_problem(0.2) is None
    assert "0.2854" in get("sod").reference_problem(0.6)


def test_sedovs_similarity_solution_holds_until_the_blast_reaches_the_box():
    from lagrange2c.simulate.exact import sedov as S

    for name, d in (("sedov_2d", 2), ("sedov_3d", 3)):
        t = get(name).exact_until
        assert S.shock_radius(1.0, 1.0, t, 5 / 3, d) == pytest.approx(0.5, rel=1e-12)
        assert get(name).reference_problem(get(name).t_end) is None


def test_sod_past_its_exact_solutions_validity_reports_no_error_and_says_why(tmp_path):
    out = tmp_path / "o"
    code, text, err = run("run", "sod", "--particles", "16", "--t-end", "0.6", "--snapshots", "2",
                          "--threads", "1", "--out", out)
    assert code == 0, err
    assert "rho_l1" not in text and "no comparison with the exact solution: t_end = 0.6 is past" in text
    summary = json.loads((out / "summary.json").read_text())
    assert summary["errors"] == {} and summary["exact"]["valid"] is False
    assert "waves of the interfaces" in summary["exact"]["reason"]
    assert "diagnostics" not in summary and summary["diagnostics_skipped"]
    # the control: within its validity the same run reports its errors and diagnostics
    code, text, err = run("run", "sod", "--particles", "16", "--t-end", "0.02", "--snapshots", "2",
                          "--threads", "1", "--out", tmp_path / "p")
    summary = json.loads((tmp_path / "p" / "summary.json").read_text())
    assert code == 0 and "rho_l1 = " in text and summary["exact"] == {"valid": True}
    assert "rho_l1_window = " in text and (tmp_path / "p" / "sod_diagnostics.png").stat().st_size
    assert summary["diagnostics"]["rho_l1_window"] > 0


def _scene_file(tmp_path, model):
    (tmp_path / "model.toml").write_text(model.toml())
    (tmp_path / "s.toml").write_text('[scene]\nbase = "sod"\nmodel = "model.toml"\n')
    scene, _ = load_scene_file(tmp_path / "s.toml")
    return scene


def test_a_scene_file_with_another_equation_of_state_loses_the_exact_solution(tmp_path):
    scene = _scene_file(tmp_path, SOD.MODEL.with_parameters(gamma=5 / 3))
    problem = scene.reference_problem(0.1)
    assert problem and "differs from sod's in its Lagrangian density" in problem
    # the control: the same physics with another kernel keeps it, with a word on the masses
    scene = _scene_file(tmp_path, dataclasses.replace(SOD.MODEL, kernel="cubic_spline"))
    assert scene.reference_problem(0.1) is None
    assert any(f"tuned to its kernel {SOD.MODEL.kernel}" in w for w in scene.warnings)


def test_initial_conditions_of_the_users_own_lose_the_exact_solution(tmp_path):
    state = SOD.initial(16)
    np.savez(tmp_path / "ic.npz", **state)
    (tmp_path / "s.toml").write_text('[scene]\nbase = "sod"\nsnapshot = "ic.npz"\n')
    scene, _ = load_scene_file(tmp_path / "s.toml")
    assert "ic.npz, not a snapshot of sod's" in scene.reference_problem(0.1)
    assert scene.min_particles == 1 and scene.particles.startswith("ignored")


def test_dam_break_says_its_walls_and_gravity_break_momentum_and_its_viscosity_energy():
    scene = get("dam_break")
    state = scene.initial(4)
    notes = conservation(scene_model(scene, state).spec, state)
    assert not notes["momentum"]["conserved"] and "walls" in notes["momentum"]["reason"]
    assert "external potential" in notes["momentum"]["reason"]
    assert not notes["energy"]["conserved"] and "heat" in notes["energy"]["reason"]
    # without its viscosity the energy is conserved (measured: 1e-6 at n = 8, t = 0.6)
    quiet = dataclasses.replace(scene, dissipation={})
    assert conservation(scene_model(quiet, state).spec, state)["energy"] == {"conserved": True}
    sod = get("sod")  # the control: a periodic gas heating its entropy conserves both
    state = sod.initial(16)
    assert conservation(scene_model(sod, state).spec, state) == {
        "energy": {"conserved": True}, "momentum": {"conserved": True}}


def test_the_diagnostics_plot_draws_each_series_beside_its_reference(tmp_path):
    from lagrange2c.simulate.scenes._util import plot_series

    t = [0.0, 0.5, 1.0]
    assert plot_series("x", {"t": t, "front": [1, 2, 3], "front_ritter": [1, 2.5, 4],
                             "t_star": t}, str(tmp_path / "d.png"))
    assert (tmp_path / "d.png").stat().st_size > 1000
    assert not plot_series("x", {"t": t, "growth_rate": 2.8}, str(tmp_path / "e.png"))
    assert not (tmp_path / "e.png").exists()


def test_progress_off_a_terminal_is_a_line_every_tenth_with_an_eta():
    stream = io.StringIO()
    bar = Progress(0.0, 2.0, 100, stream, tty=False)
    for k in range(1, 201):
        bar.update(k / 100, 5 * k)
    bar.close()
    lines = stream.getvalue().splitlines()
    assert len(lines) == 10 and "\r" not in stream.getvalue()
    assert all("ETA" in line and "particle-steps/s" in line for line in lines)
    assert lines[0].lstrip().startswith("10%") and lines[-1].lstrip().startswith("100%")


def test_the_command_line_and_the_scene_registry_load_without_sympy():
    """So `lagrange2c run` prints its first line before the ~1 s SymPy import."""
    code = ("import sys, lagrange2c.cli, lagrange2c.simulate.feedback\n"
            "from lagrange2c.simulate.scenes import DEFAULT_SCENE\n"
            "assert 'sympy' not in sys.modules and 'numpy' not in sys.modules\n"
            "import lagrange2c.simulate.scenes as s; s.SCENES\n"
            "assert 'sympy' not in sys.modules  # the registry neither (tests/test_startup.py)\n"
            "s.SCENES['sod'].model_spec()\n"
            "assert 'sympy' in sys.modules  # the control: parsing a spec needs it\n")
    proc = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr



def test_progress_lines_take_the_eta_from_the_last_tenth_and_count_the_particles_evaluated(monkeypatch):
    """A run that slows down (a blast's shrinking steps): the mean rate since the start
    would promise the end too early; the last tenth's rate does not. Block steps count
    the particles they evaluated, not sync points x n."""
    import lagrange2c.simulate.feedback as feedback

    clock = [0.0]
    monkeypatch.setattr(feedback.time, "perf_counter", lambda: clock[0])
    stream = io.StringIO()
    bar = Progress(0.0, 1.0, 1000, stream, tty=False)
    for k in range(1, 10):  # t = 0.1 .. 0.9; each tenth takes k seconds: 45 s to t = 0.9
        clock[0] += k
        bar.update(k / 10, k, particle_steps=250 * k)
    last = stream.getvalue().splitlines()[-1]
    # the last tenth took 9 s, so 9 s remain ("00:09"); the mean rate (0.9 in 45 s) would say 5 s
    assert "ETA 00:09" in last, last
    # 250 * 9 particles evaluated in 45 s, not 9 steps x 1000 particles
    assert "50 particle-steps/s" in last, last
