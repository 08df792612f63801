"""Built-in scenes run end to end; errors shrink with resolution; files as promised."""

import json

import h5py
import numpy as np
import pytest
from conftest import run_cli

from lagrange2c.simulate.driver import run_scene
from lagrange2c.simulate.scenes import SCENES, get, sedov


def test_sound_wave_error_decreases_with_resolution():
    # n = 16-64: at n = 128 the cubic at h = dx (~3e-8) reaches the error of the linear
    # exact solution itself (A^2 k t terms of the A = 1e-4 wave), not the scheme's
    errs = [run_scene(get("sound_wave_1d"), n=n, write_files=False, threads=1)["errors"]["vx_l1"]
            for n in (16, 32, 64)]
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
    # the binned density's peak (a parabola's vertex) lies behind the exact shock by a
    # fraction of h, shrinking with it: -2.4 % at n = 32, -1.2 % at n = 64
    shock = [abs(s["diagnostics"]["shock_radius_rel_error"]) for s in runs[1:]]
    assert shock[1] < 0.7 * shock[0] and shock[0] < 0.035, shock


@pytest.mark.slow
def test_sedov_3d_volume_error_decreases_with_resolution():
    # glass, n = 16 and 24 (~2 min on one core): the volume-weighted L1 falls
    # (0.127 -> 0.104; n = 32: 0.095) and the shell sharpens (rho_max 1.90 -> 2.44).
    # The per-particle rho_l1 does not yet: a shock smeared over ~2h, with h in the
    # shell 2.9 / 1.8 times the exact shell's width (shell_resolution; n = 32: 1.34),
    # misplaces the whole density spike, so rho_l1 (0.161 / 0.153; n = 32: 0.153)
    # stays at the error of the unmoved initial state (rho_l1_at_rest 0.147 / 0.152).
    runs = [run_scene(get("sedov_3d"), n=n, write_files=False, threads=1) for n in (16, 24)]
    d = [s["diagnostics"] for s in runs]
    assert d[1]["rho_l1_volume"] < 0.9 * d[0]["rho_l1_volume"], d
    assert d[1]["rho_max"] > d[0]["rho_max"] + 0.3, d
    assert d[1]["shell_resolution"] < 0.7 * d[0]["shell_resolution"], d
    for s in runs:
        assert 0.9 < s["errors"]["rho_l1"] / s["diagnostics"]["rho_l1_at_rest"] < 1.15, s
        assert abs(s["diagnostics"]["shock_radius_rel_error"]) < 0.05, s["diagnostics"]


def _resolved_blast_failures(summary):
    """The checks of a resolved 3D blast that a sedov_3d run fails (their names)."""
    d, last = summary["diagnostics"], summary["_snapshots"][-1]
    t, n = float(last["t"]), round(len(last["m"]) ** (1 / 3))
    # the kernel's own error in the shell: the exact solution placed on the scene's
    # particles of this n, its density summed (no integration; benchmarks/sedov3d_convergence.py --floor)
    st = sedov.initial(n, 3)
    x = sedov.exact_placement(st["x"], t, 3)
    placed = sedov.band_errors({"x": x, "t": t, "rho": sedov.mass_density(
        {"x": x, "m": st["m"], "h": st["h"], "A": st["A"]}, 3)}, 3)["0.95-1R"]
    shell = sedov.band_errors(last, 3)["0.95-1R"]
    checks = {"shell_resolution < 1": d["shell_resolution"] < 1.0,
              "shell band within 5 % of the placed solution's": abs(shell / placed - 1) < 0.05,
              "rho_l1 < rho_l1_at_rest": summary["errors"]["rho_l1"] < d["rho_l1_at_rest"],
              "|R error| < 2 %": abs(d["shock_radius_rel_error"]) < 0.02,
              "energy error < 2.5 %": summary["energy_rel_error"] < 0.025,
              "|dp| < 2e-5": summary["momentum_abs_error"] < 2e-5}
    return [name for name, ok in checks.items() if not ok]


@pytest.mark.slow
def test_sedov_3d_block_steps_resolve_the_shell_once_h_is_below_its_width():
    # ~8 min on one core: block steps at docs/block_steps.md's 3D equal-error setting (8 bins,
    # C = 0.5), n = 24 and 56 (benchmarks/sedov3d_convergence.py, docs/scenes.md "3D at
    # n = 40-64"). At n = 56 h in the shell is 0.74 of its width and the shell (0.95-1 R)
    # carries the error of the exact solution summed on the same particles (0.0473 / 0.0460;
    # n = 24: 0.068 / 0.091). rho_l1 is below the error of doing nothing but only just:
    # rho_l1 / rho_l1_at_rest 1.016 / 0.993 / 0.990 / 0.953 / 0.995 at n = 24 / 40 / 48 / 56 / 64
    # (shell_resolution 1.84 / 1.05 / 0.87 / 0.74 / 0.65), so the bound is 1, not a fall: as in
    # 2D (0.83 / 0.82 at shell_resolution 2.1 / 0.94) the swept gas runs 2-2.4 % of R ahead at
    # every n and compresses the gas at 1-1.1 R (exact rho = 1): 0.078-0.085 of rho_l1 at
    # n = 48-64, against the placed solution's 0.016-0.012.
    runs = {n: run_scene(get("sedov_3d"), n=n, write_files=False, threads=1, block_steps=8,
                         courant=0.5) for n in (24, 56)}
    assert _resolved_blast_failures(runs[56]) == [], runs[56]["diagnostics"]
    # the negative control: at n = 24 h in the shell is 1.8 of its width
    assert {"shell_resolution < 1", "shell band within 5 % of the placed solution's",
            "rho_l1 < rho_l1_at_rest"} <= set(_resolved_blast_failures(runs[24]))
    l1 = [runs[n]["errors"]["rho_l1"] for n in (24, 56)]
    vol = [runs[n]["diagnostics"]["rho_l1_volume"] for n in (24, 56)]
    assert l1[1] < l1[0] and vol[1] < 0.8 * vol[0], (l1, vol)  # (0.1541 / 0.1435, 0.1044 / 0.0762)



def _converges_per_particle(runs):
    """Which of the checks of a per-particle convergence from n = 24 to 40 the runs {n: summary}
    fail: rho_l1 (a weighted scene's own, of the re-summed mass density) falls by > 15 %, is
    below 0.8 of the error of doing nothing at n = 40, the swept gas's lead on its exact
    placement is under 0.15 dx there, and the gas just ahead of R (1-1.1 R, exact rho = 1) carries
    under 1.5 times the exact solution placed on the same particles' error."""
    l1 = {n: s["diagnostics"].get("rho_l1", s["errors"].get("rho_l1")) for n, s in runs.items()}
    s40 = runs[40]
    first, last = s40["_snapshots"][0], s40["_snapshots"][-1]
    if s40["diagnostics"].get("rho_l1") is not None:  # (a weighted run: its rho is y)
        last = sedov.resummed(last, 3)
    st = sedov.initial(40, 3)
    x = sedov.exact_placement(st["x"], 0.05, 3)
    placed = sedov.band_errors({"x": x, "t": 0.05, "rho": sedov.mass_density(
        {"x": x, "m": st["m"], "h": st["h"], "A": st["A"]}, 3)}, 3)["1-1.1R"]
    checks = {"rho_l1 falls by > 15 %": l1[40] < 0.85 * l1[24],
              "rho_l1 < 0.8 rho_l1_at_rest": l1[40] < 0.8 * s40["diagnostics"]["rho_l1_at_rest"],
              "|lead| < 0.15 dx": abs(40 * sedov.swept_lead(first["x"], last["x"], 0.05, 3)) < 0.15,
              "1-1.1 R band < 1.5 x the placed solution's": sedov.band_errors(last, 3)["1-1.1R"] < 1.5 * placed}
    return [name for name, ok in checks.items() if not ok]


@pytest.mark.slow
def test_sedov_3d_weighted_converges_per_particle_where_the_density_formulation_stalls():
    # ~4 min CPU (docs/scenes.md "3D with the entropy-weighted blend (session 14)"): block steps
    # as above (8 bins, C = 0.5), n = 24 and 40. sedov_3d_weighted (A^0.15): rho_l1 0.1413 ->
    # 0.1053, ratio to at rest 0.693, lead -0.04 dx, 1-1.1 R 0.0227 (placed 0.0175); sedov_3d, the
    # negative control, fails every check: 0.1541 -> 0.1508, ratio 0.993, lead +0.31 dx, 1-1.1 R 0.0746.
    runs = {name: {n: run_scene(get(name), n=n, write_files=False, threads=1, block_steps=8,
                                courant=0.5) for n in (24, 40)}
            for name in ("sedov_3d_weighted", "sedov_3d")}
    assert _converges_per_particle(runs["sedov_3d_weighted"]) == [], runs["sedov_3d_weighted"][40]["diagnostics"]
    assert len(_converges_per_particle(runs["sedov_3d"])) == 4, runs["sedov_3d"][40]["diagnostics"]
    for s in runs["sedov_3d_weighted"].values():
        assert not s.get("failed") and s["energy_rel_error"] < 0.03 and s["momentum_abs_error"] < 2e-5
    # (the peak lags R as the exact placement's does, less with n: -7.2 / -4.65 % at n = 24 / 40)
    assert abs(runs["sedov_3d_weighted"][40]["diagnostics"]["shock_radius_rel_error"]) < 0.06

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
    from lagrange2c.derive.variation import derive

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
        assert f["Header"].attrs["Time"][0] == pytest.approx(1.0)
        assert f["PartType0/Coordinates"].shape == (32, 3)  # SWIFT's 3 columns, zero-padded
        for name in ("Velocities", "Masses", "Densities", "SmoothingLengths",
                     "InternalEnergies", "Pressures"):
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
    # n = 32 to t = 1.3 (~12 s). The reference is the linear initial-value solution
    # with the scene's seed (its amplitude dips to 0.0082 before the mode takes over)
    # and the same least-squares fit over t = 0.6-1.2 of it (2.94; eigenmode 2.83).
    # At n = 32 (dx > L) the layer is unresolved and the mode grows ~10 % too fast.
    from lagrange2c.simulate.scenes import kelvin_helmholtz as KH

    s = run_scene(get("kelvin_helmholtz"), n=32, t_end=1.3, write_files=False, threads=1)
    d = s["diagnostics"]
    t, amp, lin = (np.array(d[k]) for k in ("t", "mode_amplitude", "mode_amplitude_linear"))
    assert amp.min() > 0.006 and amp[-1] > 8 * amp[0], amp
    assert np.all(np.abs(np.log(amp / lin))[t <= 0.5] < 0.25), amp / lin  # the transient
    assert d["growth_rate_linear"] == pytest.approx(KH.linear_growth_rate())
    assert d["growth_rate_reference"] == pytest.approx(2.94, abs=0.03)
    assert 0.85 < d["growth_rate"] / d["growth_rate_reference"] < 1.2, d


@pytest.mark.slow
def test_kelvin_helmholtz_rate_error_decreases_with_resolution():
    # n = 48 and 96 to t = 1.2 (~4 min on one core): growth rate 2.44 / 2.63 against
    # the linear solution's 2.94 (n = 64: 2.50, n = 128: 2.66), amplitude at t = 1
    # 0.68 / 0.79 of the linear one. Below n = 48 the layer is unresolved (n = 32: 3.29).
    runs = [run_scene(get("kelvin_helmholtz"), n=n, t_end=1.2, write_files=False,
                      threads=1)["diagnostics"] for n in (48, 96)]
    err = [abs(d["growth_rate"] / d["growth_rate_reference"] - 1) for d in runs]
    ratio = [d["amplitude_ratio"] for d in runs]
    assert err[1] < 0.8 * err[0] and err[1] < 0.15, err
    assert ratio[0] < ratio[1] < 1, ratio


@pytest.mark.slow
@pytest.mark.parametrize("name", sorted(SCENES))
def test_every_scene_runs_at_its_default_resolution(name, tmp_path):
    s = run_scene(get(name), out=tmp_path)
    assert "failed" not in s, s.get("failed")
    assert np.isfinite(s["energy_rel_error"])


def test_the_2d_sound_waves_default_kernel_survives_its_period_at_n_96_where_the_cubic_at_h_dx_does_not():
    """The square lattice amplifies round-off exponentially at a rate that grows with n
    (docs/scenes.md): with the cubic at h = dx (the negative control, once the 2D default)
    the wave is destroyed within its one period at n = 96; the default must not be."""
    from lagrange2c.studies.report import sound_wave_variant

    default = run_scene(get("sound_wave_2d"), n=96, write_files=False, threads=2)["errors"]["vx_l1"]
    cubic = run_scene(sound_wave_variant(2, "cubic_spline", q=1.0), n=96, write_files=False,
                      threads=2)["errors"]["vx_l1"]
    assert default < 1e-5, default  # measured 1.2e-6 (the amplitude is 1e-4)
    assert cubic > 1e-4, cubic  # measured 1.2e-3
