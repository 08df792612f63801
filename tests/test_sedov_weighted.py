"""`sedov.entropy_weighted`: the Sedov scene with its interpolant weighted by A^s (s = 0: the
density formulation, 1/gamma: pressure-entropy; docs/scenes.md, issue 20).  Oracle: with A
the same everywhere the weight is a constant factor, which cancels from h, rho = y/A^s and u,
so the weighted model's forces are the density formulation's to round-off (algebra, not the
derivation); with a hot centre they are not (the negative control), and `mass_density` of
the weighted state is the density model's rho."""

import dataclasses

import numpy as np
import pytest
from conftest import run_cli

from lagrange2c.simulate.driver import scene_model
from lagrange2c.simulate.scenes import get, sedov

N, D = 12, 2


def forces(scene, st):
    """The scene's model without dissipation (as `mass_density` compiles it: one model fewer)."""
    out = scene_model(dataclasses.replace(scene, dissipation={}), st).compiled.evaluate(st["x"], st["v"], st["m"], st["h"],
                                                   fields={"A": st["A"]}, threads=1)
    return {k: np.asarray(out[k]) for k in ("a", "h", "rho")}


@pytest.fixture(scope="module")
def states():
    """The square lattice (no glass to relax: fast) jittered by 0.15 dx, so that the forces
    are not zero by symmetry; with A uniform, and with the blast's hot centre."""
    hot = sedov.initial(N, D, lattice="square")
    hot["x"] = hot["x"] + np.random.default_rng(7).uniform(-0.15, 0.15, hot["x"].shape) / N
    return dict(hot, A=np.full(len(hot["m"]), 0.5)), hot


def test_a_uniform_entropy_makes_the_weighted_forces_the_density_formulations(states):
    cold, hot = states
    base = get("sedov_2d")
    weighted = sedov.entropy_weighted(base, 0.2)
    assert weighted.model.weight == "A**(1/5)" and weighted.name == "sedov_2d_weighted_1_5"
    ref, w = forces(base, cold), forces(weighted, cold)
    scale = np.abs(ref["a"]).max()
    assert scale > 1e-3  # (the jitter: a test of the whole force)
    assert np.allclose(w["a"], ref["a"], rtol=0, atol=1e-9 * scale)
    assert np.allclose(w["h"], ref["h"], rtol=1e-10)
    assert np.allclose(w["rho"], 0.5 ** 0.2 * ref["rho"], rtol=1e-10)  # (y = A^s rho)
    # negative control: with the hot centre the weight is not constant and the forces differ
    ref_hot, w_hot = forces(base, hot), forces(weighted, hot)
    assert np.abs(w_hot["a"] - ref_hot["a"]).max() > 1e-3 * np.abs(ref_hot["a"]).max()
    # the mass density summed at the weighted state's positions and h is the density model's rho
    assert np.allclose(sedov.mass_density({**hot, "h": ref_hot["h"]}, D), ref_hot["rho"], rtol=1e-10)


def test_power_zero_is_the_scene_and_a_power_outside_zero_to_one_over_gamma_is_refused():
    base = get("sedov_2d")
    assert sedov.entropy_weighted(base, 0) is base
    assert sedov.entropy_weighted(base, 0.6).model.weight == "A**(3/5)"  # (pressure-entropy)
    for bad in (-0.1, 0.61, float("nan"), True, "0.2"):
        with pytest.raises(ValueError, match=r"\[0, 1/gamma\]"):
            sedov.entropy_weighted(base, bad)



def test_sedov_3d_weighted_is_the_blend_and_measures_the_mass_density_summed_again(tmp_path):
    """The registered `sedov_3d_weighted` is sedov_3d weighted by A^0.15 (docs/scenes.md, "3D
    with the entropy-weighted blend"): the same state, dissipation and duration.  Its rho is
    the weighted sum y, so its diagnostics (rho_l1 among them) are of the mass density summed
    again: oracle, the density formulation's own compiled model (sedov_3d's, with its
    viscosity) at the same positions; they do not see the snapshot's rho, which sedov_3d's
    diagnostics do (the control).  `lagrange2c run` reaches it with block steps."""
    base, scene = get("sedov_3d"), get("sedov_3d_weighted")
    assert scene.model.weight == "A**(3/20)" and scene.exact is None
    assert (scene.dissipation, scene.t_end, scene.default_n) == (base.dissipation, base.t_end, base.default_n)
    st = scene.initial(8)
    assert all(np.array_equal(st[k], base.initial(8)[k]) for k in ("x", "m", "h", "A"))
    x = sedov.exact_placement(st["x"], 0.05, 3)
    rho = np.asarray(scene_model(base, st).compiled.evaluate(x, 0 * x, st["m"], st["h"],
                                                             fields={"A": st["A"]}, threads=1)["rho"])
    first = {**st, "t": 0.0, "rho": np.full(len(x), 5.0)}
    last = {**first, "x": x, "t": 0.05}
    d = scene.diagnostics([first, last])
    exact = sedov.exact({"x": x, "t": 0.05}, 3)["rho"]
    assert d["rho_l1"] == pytest.approx(np.mean(np.abs(rho - exact)), rel=1e-9)
    assert d["rho_max"] == pytest.approx(rho.max(), rel=1e-9)
    assert scene.diagnostics([first, {**last, "rho": 2 * rho}]) == d
    assert base.diagnostics([first, last])["rho_max"] == 5.0  # (the control: the snapshot's rho)
    code, out, err = run_cli("scenes")
    assert code == 0 and "sedov_3d_weighted" in out
    code, out, err = run_cli("run", "sedov_3d_weighted", "--particles", "8", "--t-end", "0.002",
                             "--block-steps", "8", "--snapshots", "1", "--out", tmp_path / "run")
    assert code == 0, err
    assert "rho_l1 = " in out and "rho_l1_at_rest = " in out and "weighted sum y" in err

@pytest.mark.slow  # three Sedov runs (n = 32, 48 and 64) and a compile: 27 s CPU, 61 s at load 4
def test_the_A_to_the_0_15_blend_converges_at_n_32_to_64_without_the_swept_gas_leading():
    """The report's Sedov 2D norms (t = 0.05) with the interpolant weighted by A^0.15 (the
    scene's viscosity), rho the summed mass density: rho L1 falls from n = 32 to 48 to 64
    (measured 0.147 -> 0.116 -> 0.096; the scene's own stalls at 0.142 / 0.141 / 0.143), and the
    swept gas's lead on its exact placement is under 0.2 dx at n = 64 (measured +0.11; the
    scene's +0.39: docs/scenes.md), its peak within 10 % of R."""
    from lagrange2c.simulate.driver import run_scene
    from lagrange2c.studies.peer import snapshot_norms

    scene = sedov.entropy_weighted(get("sedov_2d"), 0.15)
    rho, lead, R = {}, {}, {}
    for n in (32, 48, 64):
        s = run_scene(scene, n=n, write_files=False, threads=1, progress=False, t_end=0.05)
        first, last = s["_snapshots"][0], s["_snapshots"][-1]
        assert float(last["t"]) == pytest.approx(0.05) and not s.get("failed")
        norms = snapshot_norms("sedov_2d", {**last, "rho": sedov.mass_density(last, D)})
        rho[n], R[n] = norms["rho"], norms["R_shock"]
        lead[n] = sedov.swept_lead(first["x"], last["x"], 0.05, D) * n
    assert rho[48] < 0.9 * rho[32] and rho[64] < 0.9 * rho[48], rho
    assert rho[64] < 0.11, rho  # (below PySPH's best at n = 64, psph's 0.1125)
    assert abs(lead[64]) < 0.2, lead
    assert R[64] < 0.1, R
