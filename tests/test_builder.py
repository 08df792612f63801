"""SpecBuilder: a typed model spec, rendered to the spec layout and validated."""

import dataclasses

import pytest

from lagrange2c.errors import SpecError
from lagrange2c.front.builder import SpecBuilder


def test_builder_spec_is_validated_and_cached():
    gas = SpecBuilder("gas", 1, "rho*v2/2 - rho*u", {"u": "rho"}, {}, "cubic_spline")
    assert gas.spec() is gas.spec()
    assert dataclasses.replace(gas, eta=1.0).spec().smoothing.eta == 1
    with pytest.raises(SpecError, match="kernel"):
        dataclasses.replace(gas, kernel="no_such_kernel").spec()
