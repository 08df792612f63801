"""Model.evaluate_subset (NAME_evaluate_subset from Python): the active particles'
results are a full evaluation's bit for bit, the others' those the host passed."""

import numpy as np
import pytest
from conftest import ROOT

from lagrange2c.api import load
from lagrange2c.errors import StateError
from lagrange2c.verify.check import random_state

N = 300
SENTINEL = 7.25  # the host's results of the particles not active, where they are not read


@pytest.fixture(scope="module")
def case():
    model = load(ROOT / "examples" / "polytrope_2d.toml")
    st = random_state(model.spec, N, seed=5)
    state = (st["x"], st["v"], st["m"], st["h"])
    full = model.evaluate(*state, threads=2)
    return model, state, full


def _previous(full, active):
    """A host's earlier results: the densities (read at the others) as they were,
    every other result a sentinel, and NaN in what the subset is to compute."""
    prev = {k: np.array(v, dtype=float, copy=True) for k, v in full.items() if np.ndim(v) >= 1}
    for k in prev:
        if k not in ("rho", "h", "total_momentum"):
            prev[k][...] = SENTINEL
        if k != "total_momentum":
            prev[k][active] = np.nan
    return prev


def test_the_active_particles_results_equal_a_full_evaluations_and_the_others_are_the_hosts(case):
    model, state, full = case
    active = np.arange(2, N, 5)
    prev = _previous(full, active)
    got = model.evaluate_subset(*state, active, prev, threads=2)
    passive = np.setdiff1d(np.arange(N), active)
    for name in ("rho", "drho_dt", "a", "pressure", "energy"):
        assert np.array_equal(got[name][active], full[name][active]), name  # bit for bit
        assert np.array_equal(got[name][passive], prev[name][passive], equal_nan=True), name
    # a boolean mask is the same subset
    mask = np.zeros(N, dtype=bool)
    mask[active] = True
    assert np.array_equal(model.evaluate_subset(*state, mask, prev, threads=1)["a"], got["a"])


def test_a_negative_control_a_wrong_density_of_the_others_changes_the_active_forces(case):
    model, state, full = case
    active = np.arange(0, N, 2)
    prev = _previous(full, active)
    prev["rho"][1::2] *= 1.01  # (read, not recomputed: the error shows in the forces)
    got = model.evaluate_subset(*state, active, prev)
    assert not np.array_equal(got["a"][active], full["a"][active])


@pytest.mark.parametrize("active, message", [
    ([0, N], f"index {N} at position 1 is out of range for {N} particles"),
    ([-1, 4], "index -1 at position 0 is out of range"),
    ([5, 5], "particle 5 is listed twice (positions 0 and 1)"),
    ([3, 9, 2], "not increasing at position 2 (2 after 9); sort the indices"),
    ([[1, 2]], "expected a 1-D array of particle indices, got shape (1, 2)"),
    ([1.0, 2.0], "expected integer particle indices, got dtype float64"),
])
def test_a_bad_active_list_is_refused_in_one_line_and_the_hosts_results_are_not_written(case, active, message):
    model, state, full = case
    prev = _previous(full, [])
    before = {k: v.copy() for k, v in prev.items()}
    with pytest.raises(StateError) as err:
        model.evaluate_subset(*state, active, prev)
    assert message in str(err.value) and "\n" not in str(err.value)
    assert all(np.array_equal(prev[k], before[k]) for k in prev)


def test_previous_results_without_a_density_are_refused(case):
    model, state, full = case
    prev = {k: v for k, v in _previous(full, []).items() if k != "rho"}
    with pytest.raises(StateError, match="previous: missing 'rho'"):
        model.evaluate_subset(*state, [1, 2], prev)
