"""Calibration by the adjoint (issue 18, item 5): L-BFGS-B with the adjoint gradient of a
leapfrog run recovers K and the initial velocity perturbation of a periodic 1D sound
wave from the state it reaches 40 steps later; the same fit with the gradient's sign
flipped does not (the negative control)."""

import numpy as np
import pytest

from examples.calibrate_sound_wave import START, TRUE, sound_wave_problem
from lagrange2c.differentiate.calibrate import Calibration, fit
from lagrange2c.differentiate.sensitivities import SensitivityError

minimize = pytest.importorskip("scipy.optimize").minimize  # scipy: the optional [mpi] extra

BOUNDS = [(0.2, 5.0), (-1, 1), (-1, 1)]


@pytest.fixture(scope="module")
def problem():
    return sound_wave_problem()


def test_the_adjoint_gradient_of_the_misfit_equals_central_differences_of_whole_runs(problem):
    _, adjoint = problem.value_and_gradient(START)
    _, fd = problem.value_and_fd_gradient(START, eps=1e-6)
    assert np.allclose(adjoint, fd, rtol=1e-6, atol=1e-12 * np.abs(fd).max()), (adjoint, fd)
    assert np.abs(adjoint).min() > 1e-4  # every unknown moves the misfit


def test_lbfgsb_with_the_adjoint_gradient_recovers_k_and_the_velocity_perturbation(problem):
    assert problem.misfit(START) > 1e-3  # the start is far from the target
    result = fit(problem, START, "adjoint L-BFGS-B", bounds=BOUNDS)
    assert np.abs(result["p"] - TRUE).max() < 1e-6, result["p"]
    assert result["misfit"] < 1e-14
    assert result["adjoint_runs"] == result["forward_runs"] < 60


def test_the_same_fit_with_the_gradient_sign_flipped_does_not_converge(problem):
    def wrong(p):
        value, grad = problem.value_and_gradient(p)
        return value, -grad

    res = minimize(wrong, START, jac=True, method="L-BFGS-B", bounds=BOUNDS, options={"maxiter": 50})
    assert res.fun > 1e-3 and np.abs(res.x - TRUE).max() > 1e-2, res


def test_a_parameter_that_is_not_a_sensitivity_is_one_clear_error(problem):
    with pytest.raises(SensitivityError, match="'gamma' is not a sensitivity of the model"):
        Calibration(problem.run, "gamma", problem.x0, problem.v_base, problem.modes, 1,
                    problem.x0, problem.v_base)
