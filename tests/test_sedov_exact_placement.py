"""`sedov.exact_placement`: the scene's particles moved to their radii in the similarity
solution (benchmarks/sedov_floor.py measures the report's norms on such a state).  The
oracle is the exact profile's mass integrated by adaptive quadrature (scipy.integrate.quad),
independent of the placement's own cumulative sum."""

import numpy as np
import pytest
from scipy.integrate import quad

from lagrange2c.simulate.exact import sedov as exact
from lagrange2c.simulate.scenes import sedov

T, D = 0.05, 2


def mass_inside(r):
    """Mass inside radius r of the exact solution at T, per radian (2D: int rho r dr)."""
    return quad(lambda s: float(exact.profile(np.array([s]), T, sedov.E, sedov.RHO0,
                                              sedov.GAMMA, D)["rho"][0]) * s, 0, r,
                limit=200)[0]


def test_each_particle_keeps_the_mass_inside_its_radius_and_its_direction():
    rng = np.random.default_rng(4)
    R = exact.shock_radius(sedov.E, sedov.RHO0, T, sedov.GAMMA, D)
    x = rng.uniform(-0.4, 0.4, (40, D))
    moved = sedov.exact_placement(x, T, D)
    r0, r1 = np.linalg.norm(x, axis=1), np.linalg.norm(moved, axis=1)
    inside = r0 < R
    assert 10 < inside.sum() < 40  # both kinds are checked
    for a, b in zip(r0[inside], r1[inside]):
        assert mass_inside(b) == pytest.approx(sedov.RHO0 * a**2 / 2, rel=1e-5, abs=1e-9)
    assert np.array_equal(moved[~inside], x[~inside])  # ahead of the shock: at rest
    cos = (x * moved).sum(axis=1) / (r0 * r1)
    assert np.allclose(cos, 1.0, atol=1e-12)
    # negative control: the swept gas is compressed into the shell, so it moved outward
    # (by more than a kernel's length for the inner particles)
    assert (r1[inside] > r0[inside]).all() and (r1 - r0).max() > 0.05
