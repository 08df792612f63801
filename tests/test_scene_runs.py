"""Built-in scenes run end to end; errors shrink with resolution; files as promised."""

import json

import h5py
import numpy as np
import pytest

from conftest import run_cli
from lagrange2c.scenes import SCENES, get
from lagrange2c.simulate import run_scene


def test_sound_wave_error_decreases_with_resolution():
    errs = [run_scene(get("sound_wave_1d"), n=n, write_files=False, threads=1)["errors"]["vx_l1"]
            for n in (32, 64, 128)]
    assert errs[0] > errs[1] > errs[2] and errs[0] / errs[2] > 8, errs


def test_sod_error_decreases_with_resolution():
    errs = [run_scene(get("sod"), n=n, write_files=False, threads=1)["errors"]["rho_l1"]
            for n in (50, 100, 200)]
    assert errs[0] > errs[1] > errs[2], errs
    assert errs[2] < 1e-2


def test_sedov_2d_error_decreases_with_resolution():
    # glass start, kernel-weighted deposit (the defaults); ~20 s. On the square
    # lattice the errors fall too, but jets run ahead along the lattice rows:
    # front_radius_rel 1.21, 1.21, 1.24 at n = 16, 32, 64 (glass 1.21, 1.14, 1.08).
    runs = [run_scene(get("sedov_2d"), n=n, write_files=False, threads=1) for n in (16, 32, 64)]
    l1 = [s["errors"]["rho_l1"] for s in runs]
    vol = [s["diagnostics"]["rho_l1_volume"] for s in runs]
    front = [s["diagnostics"]["front_radius_rel"] for s in runs]
    assert l1[0] > l1[1] > l1[2], l1
    assert vol[1] < 0.8 * vol[0] and vol[2] < 0.8 * vol[1], vol
    assert front[0] > front[1] > front[2] and front[2] < 1.12, front
    for s in runs[1:]:
        assert abs(s["diagnostics"]["shock_radius_rel_error"]) < 0.02, s["diagnostics"]


def test_square_pressure_entropy_keeps_the_corners():
    # standard SPH rounds the square off (spurious surface tension at the contact);
    # pressure-entropy SPH, derived from its own Lagrangian, does not (t = 0.3, n = 16)
    std, pe = (run_scene(get(name), n=16, t_end=0.3, write_files=False, threads=1)["diagnostics"]
               for name in ("square", "square_pressure_entropy"))
    assert std["corner_shift"] > 1.5 and abs(pe["corner_shift"]) < 1.0, (std, pe)
    assert pe["displacement"] < 0.5 * std["displacement"], (std, pe)
    assert pe["pressure_scatter"] < 0.5 * std["pressure_scatter"], (std, pe)


@pytest.mark.slow
def test_square_pressure_entropy_with_viscosity_stays_square_to_t1():
    # ~90 s. Without dissipation the lattice-interface noise of pressure-entropy SPH
    # grows and the phases interpenetrate by t = 1 (misplaced 0.27 at n = 32, more than
    # standard SPH's 0.16); the scene's viscosity (alpha = 1, heating A through dE/dA)
    # damps it, and the corners still stay where standard SPH rounds them off
    import dataclasses

    runs = {key: run_scene(scene, n=32, t_end=1.0, write_files=False, threads=1)
            for key, scene in (("pe", get("square_pressure_entropy")),
                               ("pe_none", dataclasses.replace(get("square_pressure_entropy"),
                                                               dissipation={})),
                               ("std", get("square")))}
    pe, none, std = (runs[k]["diagnostics"] for k in ("pe", "pe_none", "std"))
    assert pe["misplaced"] < 0.6 * none["misplaced"] and pe["misplaced"] < std["misplaced"], \
        (pe, none, std)
    assert abs(pe["corner_shift"]) < 1.0 < 4.0 < std["corner_shift"], (pe, std)
    assert pe["displacement"] < 0.4 * min(none["displacement"], std["displacement"]), (pe, none, std)
    assert pe["pressure_scatter"] < 0.8 * min(none["pressure_scatter"], std["pressure_scatter"])
    assert pe["entropy_change"] < 0.02  # what the viscosity heats, little
    assert runs["pe"]["energy_rel_error"] < 1e-5 and runs["pe"]["momentum_abs_error"] < 1e-15


def test_square_pressure_entropy_heating_conserves_energy_in_a_run(monkeypatch):
    # the scene heated as dA/dt = q/(du/dA) (the neighbours' energy left out) gains
    # energy as it dissipates; with the derived dE/dA only the time step's error remains
    import functools

    import lagrange2c.api
    from lagrange2c.variation import derive

    scene = get("square_pressure_entropy")
    good = run_scene(scene, n=16, t_end=0.5, write_files=False, threads=1)
    monkeypatch.setattr(lagrange2c.api, "derive", functools.partial(derive, heat_balance=False))
    naive = run_scene(scene, n=16, t_end=0.5, write_files=False, threads=1)
    assert good["energy_rel_error"] < 1e-5, good
    assert naive["energy_rel_error"] > 30 * good["energy_rel_error"], (good, naive)


def test_hydrostatic_column_stays_at_rest():
    s = run_scene(get("hydrostatic"), write_files=False, threads=1)
    assert "failed" not in s and s["errors"]["speed_l1"] < 1e-3


def test_gresho_runs_briefly_and_conserves_momentum():
    s = run_scene(get("gresho"), n=16, t_end=0.05, write_files=False, threads=1)
    assert "failed" not in s and s["momentum_abs_error"] < 1e-13
    assert s["errors"]["speed_l1"] < 0.1


def test_run_cli_writes_snapshots_summary_and_plot(tmp_path):
    code, out, err = run_cli("run", "sound_wave_1d", "--out", tmp_path, "--particles", "32")
    assert code == 0, err
    summary = json.loads((tmp_path / "summary.json").read_text())
    for key in ("scene", "n", "steps", "t_end", "wall_seconds", "errors", "energy_rel_error",
                "momentum_abs_error"):
        assert key in summary
    assert summary["errors"]["vx_l1"] < 1e-5 and (tmp_path / "sound_wave_1d.png").stat().st_size
    with h5py.File(tmp_path / "snapshot_0010.hdf5") as f:
        assert f["Header"].attrs["Time"] == pytest.approx(1.0)
        assert f["PartType0/Coordinates"].shape == (32, 1)
        for name in ("Velocities", "Masses", "Density", "SmoothingLength", "InternalEnergy",
                     "Pressure"):
            assert name in f["PartType0"]
        assert list(f["Header"].attrs["NumPart_ThisFile"])[0] == 32


def test_scene_file_and_listing(tmp_path):
    code, out, _ = run_cli("scenes")
    assert code == 0 and all(name in out for name in SCENES)
    scene = tmp_path / "short_sod.toml"
    scene.write_text('[scene]\nbase = "sod"\nt_end = 0.02\nparticles = 50\nn_outputs = 2\n'
                     '[scene.dissipation]\nviscosity = {alpha = 1.5, beta = 3.0}\n')
    code, out, err = run_cli("run", scene, "--out", tmp_path / "o")
    assert code == 0, err
    assert json.loads((tmp_path / "o" / "summary.json").read_text())["t_end"] == pytest.approx(0.02)
    scene.write_text('[scene]\nbase = "sod"\nt_edn = 0.02\n')
    code, _, err = run_cli("run", scene)
    assert code == 2 and "unknown key(s) t_edn" in err and str(scene) in err


@pytest.mark.slow
def test_kelvin_helmholtz_mode_grows_at_the_linear_rate():
    # n = 32 to t = 1.3 (~30 s). With the switch started at alpha_max the seed fell to
    # 0.0035 by t = 0.4 (min > 0.005 fails); the linear rate of this profile is 2.83.
    from lagrange2c.scenes import kelvin_helmholtz as KH

    s = run_scene(get("kelvin_helmholtz"), n=32, t_end=1.3, write_files=False, threads=1)
    d = s["diagnostics"]
    amp = np.array(d["mode_amplitude"])
    assert amp.min() > 0.005, amp
    assert amp[-1] > 3 * amp[0], amp  # grew out of the seed
    assert d["growth_rate_linear"] == pytest.approx(KH.linear_growth_rate())
    assert 0.7 < d["growth_rate"] / d["growth_rate_linear"] < 1.3, d


@pytest.mark.slow
@pytest.mark.parametrize("name", sorted(SCENES))
def test_every_scene_runs_at_its_default_resolution(name, tmp_path):
    s = run_scene(get(name), out=tmp_path)
    assert "failed" not in s, s.get("failed")
    assert np.isfinite(s["energy_rel_error"])
