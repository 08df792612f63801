"""Kernel normalisation is computed, and agrees with the literature constants."""

import pytest
import sympy as sp

from lagrange2c.errors import SpecError
from lagrange2c.front.kernels import BUILTIN_KERNELS, SPHERE_MEASURE, make_kernel
from lagrange2c.ir.symbols import Q

pi = sp.pi
# Literature values (shared/REFERENCES.md; Dehnen & Aly 2012 for Wendland with support 1):
# a kernel with support s has sigma_s = sigma_1 / s^d.
LITERATURE = {
    ("cubic_spline", 1): sp.Rational(2, 3), ("cubic_spline", 2): 10 / (7 * pi),
    ("cubic_spline", 3): 1 / pi,
    ("quintic_spline", 1): sp.Rational(1, 120), ("quintic_spline", 2): 7 / (478 * pi),
    ("quintic_spline", 3): 1 / (120 * pi),
    ("wendland_c2", 1): sp.Rational(5, 4) / 2, ("wendland_c2", 2): 7 / pi / 4,
    ("wendland_c2", 3): 21 / (2 * pi) / 8,
    ("wendland_c4", 1): sp.Rational(3, 2) / 2, ("wendland_c4", 2): 9 / pi / 4,
    ("wendland_c4", 3): 495 / (32 * pi) / 8,
    ("wendland_c6", 1): sp.Rational(55, 32) / 2, ("wendland_c6", 2): 78 / (7 * pi) / 4,
    ("wendland_c6", 3): 1365 / (64 * pi) / 8,
}


@pytest.mark.parametrize("name", BUILTIN_KERNELS)
@pytest.mark.parametrize("d", [1, 2, 3])
def test_normalisation_is_exactly_one(name, d):
    k = make_kernel(d, name=name)
    integral = k.sigma * SPHERE_MEASURE[d] * sp.integrate(k.f * Q ** (d - 1), (Q, 0, k.support))
    assert sp.simplify(integral - 1) == 0


@pytest.mark.parametrize("key", sorted(LITERATURE))
def test_matches_literature(key):
    name, d = key
    assert sp.simplify(make_kernel(d, name=name).sigma - LITERATURE[key]) == 0


@pytest.mark.parametrize("d", [1, 2, 3])
def test_gaussian_truncated_and_renormalised(d):
    k = make_kernel(d, name="gaussian")
    assert k.support == 3
    untruncated = 1 / sp.sqrt(pi) ** d  # (sqrt(pi) h)^-d exp(-q^2) on all of R^d
    ratio = float(k.sigma / untruncated)
    assert 1 < ratio < 1 + 1e-3  # renormalised for the mass beyond q = 3


@pytest.mark.parametrize("name", BUILTIN_KERNELS)
def test_kernels_vanish_at_the_support_and_are_flat_at_zero(name):
    k = make_kernel(2, name=name)
    assert sp.diff(k.f, Q).subs(Q, 0) == 0
    if name != "gaussian":
        assert sp.simplify(k.f.subs(Q, k.support)) == 0


def test_custom_kernel_normalised():
    f = sp.Piecewise(((1 - Q) ** 4 * (1 + 4 * Q), Q < 1), (0, True))
    k = make_kernel(3, expression=f, support=1)
    assert sp.simplify(k.sigma - 21 / (2 * pi)) == 0


@pytest.mark.parametrize("expression, support, message", [
    (sp.exp(-Q**2), None, "compact support"),
    ((1 - Q) ** 2, 0, "positive"),
    ((1 - Q) ** 2, -1, "positive"),
    (-(1 - Q**2) ** 2, 1, "not normalisable"),
    (1 - Q, 1, "flat at q = 0"),
])
def test_bad_custom_kernels(expression, support, message):
    with pytest.raises(SpecError, match=message):
        make_kernel(2, expression=expression, support=support)


def test_unknown_builtin():
    with pytest.raises(SpecError, match="unknown kernel 'cubic'"):
        make_kernel(2, name="cubic")
