"""Calibration through the dissipation (issue 18, item 5): gamma and the viscosity's alpha
of a Sod shock tube (adaptive h, viscosity, conductivity) from its density and velocity
profile, by L-BFGS-B on the adjoint gradient of the whole run (examples/calibrate_sod.py)."""

import numpy as np
import pytest

from examples.calibrate_sod import BOUNDS, NAMES, START, TRUE, sod_problem
from lagrange2c.differentiate.calibrate import ProfileCalibration, fit
from lagrange2c.differentiate.sensitivities import SensitivityError

pytestmark = pytest.mark.xdist_group("test_differentiate_calibrate_sod")  # one worker builds the derived tangent and adjoint once

pytest.importorskip("scipy.optimize")  # scipy: the optional [mpi] extra


@pytest.fixture(scope="module")
def problem():
    return sod_problem(n=16, steps=40, name="sod_fit_test")


def test_the_adjoint_gradient_in_gamma_and_alpha_equals_central_differences_of_whole_runs(problem):
    value, adjoint = problem.value_and_gradient(START)
    _, fd = problem.value_and_fd_gradient(START, eps=1e-6)
    assert np.allclose(adjoint, fd, rtol=1e-6, atol=0), (adjoint, fd)
    assert value > 1e-3 and np.abs(adjoint).min() > 1e-5  # both unknowns move the misfit
    assert problem.misfit(TRUE) == 0  # (the target is the run from the true values)


def test_a_parameter_that_is_not_a_sensitivity_of_the_run_is_one_clear_error(problem):
    with pytest.raises(SensitivityError, match="'K' is not a sensitivity of the model"):
        ProfileCalibration(problem.run, ("gamma", "K"), problem.x0, problem.start, 1,
                           problem.target_rho, problem.target_v)


@pytest.mark.slow
def test_lbfgsb_on_the_adjoint_gradient_recovers_gamma_and_alpha_from_a_sod_profile(problem):
    result = fit(problem, START, "adjoint L-BFGS-B", bounds=BOUNDS)
    assert np.abs(result["p"] - TRUE).max() < 1e-6, result["p"]
    assert result["adjoint_runs"] == result["forward_runs"] < 40
    assert NAMES == ("gamma", "viscosity_alpha")
    # negative control: a fit that holds alpha at the start's 0.4 cannot reach the target
    held = fit(problem, START, "adjoint L-BFGS-B", bounds=[BOUNDS[0], (START[1], START[1])])
    assert held["misfit"] > 1e3 * max(result["misfit"], 1e-16)
