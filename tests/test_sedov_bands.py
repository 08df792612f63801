"""`sedov.band_errors` and `sedov.swept_lead`, the split of the Sedov density error by radius and
the swept gas's lead per particle (benchmarks/sedov_floor.py --run, docs/scenes.md's fourth
pass).  Oracles: the parts of a mean sum to the mean (computed here from the exact profile), and
a radial shift of known size applied to the exact placement."""

import numpy as np
import pytest

from lagrange2c.simulate.exact import sedov as exact
from lagrange2c.simulate.scenes import sedov

T, D = 0.05, 2
R = exact.shock_radius(sedov.E, sedov.RHO0, T, sedov.GAMMA, D)


def test_the_band_parts_sum_to_the_mean_density_error_and_each_holds_only_its_own_particles():
    rng = np.random.default_rng(7)
    x = rng.uniform(-0.5, 0.5, (400, D))
    rho = rng.uniform(0.5, 4.0, 400)
    r = np.linalg.norm(x, axis=1)
    err = np.abs(rho - exact.profile(r, T, sedov.E, sedov.RHO0, sedov.GAMMA, D)["rho"])
    parts = sedov.band_errors({"x": x, "rho": rho, "t": T}, D)
    assert sum(parts.values()) == pytest.approx(err.mean(), rel=1e-12)
    in_shell = (r >= 0.95 * R) & (r < R)
    assert in_shell.sum() > 0
    assert parts["0.95-1R"] == pytest.approx(err[in_shell].sum() / len(r), rel=1e-12)
    # negative control: an error only beyond 1.3 R shows up in that band alone
    rho_far = np.where(r >= 1.3 * R, 2.0, exact.profile(r, T, sedov.E, sedov.RHO0, sedov.GAMMA, D)["rho"])
    far = sedov.band_errors({"x": x, "rho": rho_far, "t": T}, D)
    assert far["1.3-infR"] == pytest.approx(np.mean(np.where(r >= 1.3 * R, 1.0, 0.0)), rel=1e-12)
    assert all(v == 0.0 for k, v in far.items() if k != "1.3-infR")


def test_the_lead_is_zero_on_the_exact_placement_and_the_shift_of_a_shifted_one():
    rng = np.random.default_rng(3)
    x0 = rng.uniform(-0.4, 0.4, (2000, D))
    placed = sedov.exact_placement(x0, T, D)
    assert sedov.swept_lead(x0, placed, T, D) == pytest.approx(0.0, abs=1e-14)
    r = np.linalg.norm(placed, axis=1, keepdims=True)
    delta = 0.004
    assert sedov.swept_lead(x0, placed * (1 + delta / r), T, D) == pytest.approx(delta, rel=1e-10)
    # negative control: moving only the particles that started outside 0.85-1 R changes nothing
    r0 = np.linalg.norm(x0, axis=1)
    others = ~((r0 > 0.85 * R) & (r0 < R))
    moved = np.where(others[:, None], placed * 1.1, placed)
    assert sedov.swept_lead(x0, moved, T, D) == pytest.approx(0.0, abs=1e-14)
