"""Cullen & Dehnen's (2010) viscosity switch (``[dissipation.switch] kind = "cullen_dehnen"``):
its alpha rises in a converging flow, towards alpha_loc = alpha_max H^2 A / (H^2 A + c^2) with
the indicator A = max(tr(grad v . grad v) - div a, 0) (D(div v)/Dt < 0), and decays to alpha_min
in a uniform flow and in an expanding one (the limiter xi is 0 where every neighbour's div v > 0:
the negative control, whose indicator alone, tr(grad v^2) > 0, would be the same as the
compression's).  The expected rates are the formulas evaluated in numpy on the model's own h,
c and v_sig, at the interior particles of a lattice moving with a linear velocity field
(there the linearly exact gradients are -k and div a = 0 to round-off)."""

import dataclasses

import numpy as np
import pytest

import lagrange2c
from lagrange2c.errors import SpecError
from lagrange2c.front.builder import SpecBuilder
from lagrange2c.simulate.driver import run_scene, with_integrator
from lagrange2c.simulate.scene_inputs import dissipation_from
from lagrange2c.simulate.scenes import get

ALPHA_MIN, ALPHA_MAX, N = 0.1, 1.0, 60
_MODEL = []


def model():
    if not _MODEL:
        gas = SpecBuilder("cd_1d", 1, "rho*v2/2 - rho*u", {"u": "A*rho**(gamma - 1)/(gamma - 1)"},
                          {"gamma": 5 / 3}, "wendland_c4", smoothing="adaptive", eta=1.2, fields=["A"])
        _MODEL.append(with_integrator(lagrange2c.Model(gas.spec(source="<cd>")), {
            "viscosity": {"alpha": ALPHA_MAX, "beta": 2.0},
            "switch": {"kind": "cullen_dehnen", "alpha_min": ALPHA_MIN}}))
    return _MODEL[0]


def rates(k, alpha=0.5):
    """The model's outputs on the open lattice (0, 1) moving with v = k (x - 1/2) + 0.3, in
    cold gas (c ~ 0.013), and the particles more than two supports from the ends."""
    x = ((np.arange(N) + 0.5) / N)[:, None]
    out = model().evaluate(x, k * (x - 0.5) + 0.3, np.full(N, 1 / N), np.full(N, 1.2 / N),
                           fields={"A": np.full(N, 1e-4), "alpha": np.full(N, alpha)}, threads=1)
    inner = np.abs(x[:, 0] - 0.5) < 0.5 - 4 * 1.2 / N
    return out, inner


def decay(out, alpha):
    """-(alpha - alpha_min) / tau, tau = H / (2 l v_sig), l = 0.05, H = 2 h (Wendland C4)."""
    return -(alpha - ALPHA_MIN) * 2 * 0.05 * out["vsig_max"] / (2 * out["h"])


def test_alpha_rises_in_a_converging_flow_at_the_rate_of_its_formula():
    k = -50.0
    out, inner = rates(k)
    H, c, vsig, h = 2 * out["h"], out["sound_speed"], out["vsig_max"], out["h"]
    indicator = k**2  # tr(grad v^2) - div a, div a = 0 in the interior; xi = 1 (all compress)
    local = ALPHA_MAX * H**2 * indicator / (H**2 * indicator + c**2)
    want = (local - 0.5) * 2 * vsig / h
    assert np.all(want[inner] > 0)
    assert np.allclose(out["dalpha_dt"][inner], want[inner], rtol=1e-6)
    # above alpha_loc it decays towards it instead
    out, _ = rates(k, alpha=1.5)
    want = -(1.5 - local) * 2 * 0.05 * vsig / H
    assert np.allclose(out["dalpha_dt"][inner], want[inner], rtol=1e-6)


@pytest.mark.parametrize("k", [0.0, 50.0], ids=["uniform", "expanding"])
def test_alpha_decays_to_alpha_min_in_a_uniform_or_expanding_flow(k):
    out, inner = rates(k)
    assert np.all(out["dalpha_dt"][inner] < 0)
    assert np.allclose(out["dalpha_dt"][inner], decay(out, 0.5)[inner], rtol=1e-6)


def test_the_switch_kind_is_checked_and_the_morris_monaghan_switch_stays_the_default():
    d = dissipation_from({"viscosity": {"alpha": 1.0}, "switch": {"alpha_min": 0.1}})
    assert d.switch_kind == "morris_monaghan"
    d = dissipation_from({"viscosity": {"alpha": 1.0}, "switch": {"kind": "cullen_dehnen"}})
    assert d.switch_kind == "cullen_dehnen"
    with pytest.raises(SpecError, match="unknown switch 'balsara'; available: morris_monaghan, "
                                        "cullen_dehnen"):
        dissipation_from({"viscosity": {"alpha": 1.0}, "switch": {"kind": "balsara"}})


@pytest.mark.slow
def test_sedov_2d_with_the_cullen_dehnen_switch_converges():
    """rho L1 falls from n = 16 to 32 at t = 0.05 (the quick report's: 0.181 -> 0.140), and
    alpha has decayed more inside the blast (expanding gas) than at the shell (measured:
    interior 0.78 / 0.57, shell 0.91 / 0.75)."""
    from lagrange2c.simulate.exact import sedov as exact

    sc = get("sedov_2d")
    sc = dataclasses.replace(sc, dissipation={"viscosity": {"alpha": 1.0, "beta": 2.0},
                                              "switch": {"kind": "cullen_dehnen", "alpha_min": 0.05}})
    err = []
    for n in (16, 32):
        s = run_scene(sc, n=n, write_files=False, threads=1, progress=False, t_end=0.05)
        err.append(s["errors"]["rho_l1"])
        snap = s["_snapshots"][-1]
        r = np.sqrt((np.asarray(snap["x"]) ** 2).sum(axis=1))
        R = exact.shock_radius(1.0, 1.0, 0.05, 5 / 3, 2)
        alpha = np.asarray(snap["alpha"])
        assert alpha[(r > 0.85 * R) & (r < 1.05 * R)].mean() > alpha[r < 0.6 * R].mean() + 0.1
    assert err[1] < 0.85 * err[0], err
