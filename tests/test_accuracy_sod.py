"""Sod's schemes against the exact Riemann solution (issue 20): the default converges at
first order in rho, v and P and is below PySPH's TSPH; each new dissipation option
converges too; the scheme before issue 20 is still there as ``sod_classic``."""

import dataclasses
import math

import pytest

from lagrange2c.simulate.driver import run_scene
from lagrange2c.simulate.scenes import get

NORMS = ("rho_l1_window", "vx_l1_window", "pressure_l1_window")
# PySPH 1.0b2 TSPH, its own sod_shocktube example, n = 200 (docs: /work/shared/REFERENCES.md,
# re-measured by benchmarks/pysph/sod_accuracy.py)
TSPH_200 = {"rho_l1_window": 7.09e-3, "vx_l1_window": 1.39e-2, "pressure_l1_window": 8.50e-3}


def errors(scene, ns):
    return [run_scene(scene, n=n, write_files=False, threads=1)["diagnostics"] for n in ns]


def orders(errs, ns):
    return {k: math.log(errs[0][k] / errs[-1][k]) / math.log(ns[-1] / ns[0]) for k in NORMS}


@pytest.mark.slow  # two runs with their derivations, ~15 s
def test_the_default_sod_scheme_converges_at_first_order_and_is_below_pysph_tsph():
    ns = (50, 200)
    errs = errors(get("sod"), ns)
    assert all(p > 0.8 for p in orders(errs, ns).values()), orders(errs, ns)
    assert all(errs[-1][k] < 0.8 * TSPH_200[k] for k in NORMS), errs[-1]


def with_dissipation(**changes):
    """The default Sod scene with terms of its [dissipation] table changed."""
    sod = get("sod")
    table = {term: dict(keys) for term, keys in sod.dissipation.items()}
    for term, keys in changes.items():
        table[term].update(keys)
    return dataclasses.replace(sod, dissipation=table)


@pytest.mark.slow
@pytest.mark.parametrize("changes", [
    {"conductivity": {"reconstruction": "limited_linear"}},
    {"conductivity": {"signal": "approach"}},
], ids=["conductivity_reconstructed", "conductivity_approach_signal"])
def test_each_dissipation_option_converges_at_first_order_on_sod(changes):
    ns = (50, 200)
    errs = errors(with_dissipation(**changes), ns)
    assert all(p > 0.8 for p in orders(errs, ns).values()), orders(errs, ns)
    assert all(errs[-1][k] < TSPH_200[k] for k in NORMS), errs[-1]


def test_the_classic_sod_scheme_is_selectable_and_gives_its_errors_from_before_issue_20():
    classic = get("sod_classic")
    assert get("sod").dissipation != classic.dissipation  # (the default is not it)
    assert classic.model.kernel == "quintic_spline" and classic.model.eta == 1.2
    assert "switch" not in classic.dissipation
    # the default scene of commit 0ae2642 (before issue 20), n = 100, one thread
    before = {"rho_l1_window": 0.015916637583408857, "vx_l1_window": 0.03169050439627101,
              "pressure_l1_window": 0.01718751376780566}
    got = errors(classic, (100,))[0]
    for k in NORMS:
        assert got[k] == pytest.approx(before[k], rel=1e-6), k
