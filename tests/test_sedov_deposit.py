"""The Sedov deposit's radius as an option (`sedov.initial(deposit_scale=, deposit_radius=)`,
`sedov.with_deposit`): its total energy is E, it heats exactly the particles within its radius,
and the energy inside half that radius is the kernel's continuum fraction, computed here by
adaptive quadrature (scipy.integrate.quad) of the normalised kernel, which the deposit's
discrete particle sum only approximates."""

import math

import numpy as np
import pytest
from scipy.integrate import quad

from lagrange2c.simulate.scenes import _util as U
from lagrange2c.simulate.scenes import get, sedov

D = 2


def heat(st):
    """Each particle's deposited energy m (u - u_ambient) and its radius."""
    u = st["A"] * sedov.RHO0 ** (sedov.GAMMA - 1) / (sedov.GAMMA - 1)
    ambient = sedov.P_AMBIENT / ((sedov.GAMMA - 1) * sedov.RHO0)
    return st["m"] * (u - ambient), np.linalg.norm(st["x"], axis=1)


def continuum_fraction(q):
    """Fraction of a 2D kernel's integral inside r = q h (support 2): int_0^q sigma f(s) 2 pi s ds."""
    f, _, sigma = U.kernel(sedov.KERNEL, D)
    return quad(lambda s: sigma * float(f(np.array([s]))[0]) * 2 * math.pi * s, 0, q)[0]


@pytest.mark.parametrize("n, option", [(24, {"deposit_scale": 3.0}), (24, {"deposit_radius": 0.15}),
                                       (32, {"deposit_radius": 0.15})])
def test_a_wider_deposit_keeps_E_and_heats_the_particles_within_its_radius(n, option):
    st = sedov.initial(n, D, **option)
    e, r = heat(st)
    radius = 2 * sedov.deposit_h(n, D, option.get("deposit_scale"), option.get("deposit_radius"))
    if "deposit_radius" in option:
        assert radius == pytest.approx(option["deposit_radius"], rel=1e-14)
    assert e.sum() == pytest.approx(sedov.E, rel=1e-12)
    assert np.array_equal(e > 0, r < radius)
    # the energy inside half the radius: the continuum kernel's fraction (1 % on the glass)
    assert continuum_fraction(2.0) == pytest.approx(1.0, rel=1e-9)  # (the oracle's normalisation)
    assert e[r < radius / 2].sum() == pytest.approx(continuum_fraction(1.0), abs=0.02)
    # negative control: the scene's own, narrower deposit puts far more inside that half radius
    e0, r0 = heat(sedov.initial(n, D))
    assert e0[r0 < radius / 2].sum() > continuum_fraction(1.0) + 0.05


def test_the_scene_option_changes_only_the_deposit_and_none_is_the_scene_itself():
    scene = get("sedov_2d")
    assert sedov.with_deposit(scene) is scene
    wide = sedov.with_deposit(scene, scale=2.0)
    a, b = scene.initial(16), wide.initial(16)
    assert all(np.array_equal(a[k], b[k]) for k in ("x", "v", "m", "h"))
    assert np.array_equal(b["A"], sedov.initial(16, D, deposit_scale=2.0)["A"])
    assert (heat(b)[0] > 0).sum() > 3 * (heat(a)[0] > 0).sum()  # (the control)
    assert wide.model is scene.model and wide.dissipation == scene.dissipation


@pytest.mark.parametrize("kw, message", [
    ({"scale": 2.0, "radius": 0.1}, "not both"), ({"scale": 0.0}, "positive"),
    ({"radius": float("inf")}, "positive"), ({"radius": True}, "positive"), ({"scale": "2"}, "positive")])
def test_a_bad_deposit_option_is_one_clear_error_before_any_state_is_built(kw, message):
    with pytest.raises(ValueError, match=message):
        sedov.with_deposit(get("sedov_2d"), **kw)


def test_the_single_particle_deposit_takes_no_radius():
    with pytest.raises(ValueError, match="deposit='kernel'"):
        sedov.initial(8, D, deposit="particle", deposit_scale=2.0)
