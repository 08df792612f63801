"""The Sedov scenes' shock radius (the report's R_shock for both codes): the vertex of the
parabola through the largest radially binned density and its neighbours.  On particles spread
evenly in radius with rho a parabola in r, every bin's mean is the parabola at the bin's centre
plus one constant (the spread within a bin), so the vertex is exact; the largest bin's centre
(the estimator before) is off by up to half a bin (the negative control)."""

import numpy as np
import pytest

from lagrange2c.simulate.scenes import sedov


@pytest.mark.parametrize("peak", [0.2431, 0.2587, 0.2625])
def test_the_shock_radius_is_the_vertex_of_the_binned_density_peak(peak):
    r = (np.arange(1600) + 0.5) * 0.5 / 1600  # 80 per bin of the 20 in [0, 0.5) (the 40^2 rule)
    snap = {"x": np.stack([r, np.zeros_like(r)], axis=1), "rho": 4 - ((r - peak) / 0.05) ** 2}
    assert sedov.shock_radius(snap) == pytest.approx(peak, abs=1e-9)
    centre = (np.floor(peak / 0.025) + 0.5) * 0.025  # the largest bin's centre
    assert sedov.shock_radius(snap) != pytest.approx(centre, abs=1e-3) or abs(peak - centre) < 1e-3


def test_a_peak_in_the_first_or_last_bin_gives_that_bin_s_centre():
    r = (np.arange(1600) + 0.5) * 0.5 / 1600
    snap = {"x": np.stack([r, np.zeros_like(r)], axis=1), "rho": 1 + r}  # rising to the edge
    assert sedov.shock_radius(snap) == pytest.approx(0.5 - 0.0125)
    assert sedov.shock_radius({**snap, "rho": 2 - r}) == pytest.approx(0.0125)
