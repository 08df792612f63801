"""Checkpointing for the adjoint (issue 18, item 4): the binomial (revolve) and the
uniform schedules give the store-all gradient to the last bit while storing a few
states, and revolve evaluates exactly as many steps as the binomial formula of
Griewank & Walther (2000) says, the least any schedule with that many slots can.

The counts are checked on a cheap stand-in step (a harmonic oscillator), against
the closed form and against an exhaustive search over all splits (a dynamic
programme, the independent oracle); the gradient on the compiled sound-wave model."""

import functools
import math

import numpy as np
import pytest

from lagrange2c.differentiate.checkpoint import Checkpointing, binomial_cost
from lagrange2c.errors import SpecError


class Oscillator:
    """Leapfrog's interface (accel, step, run) for a = -x: counts cost nothing."""

    dt = 0.1

    def accel(self, x, v):
        return -x

    def step(self, x, v, a):
        half = v + 0.5 * self.dt * a
        x = x + self.dt * half
        a = self.accel(x, half)
        return x, half + 0.5 * self.dt * a, a, (x, half)

    def run(self, x, v, steps):
        points, a = [(x, v)], self.accel(x, v)
        for _ in range(steps):
            x, v, a, point = self.step(x, v, a)
            points.append(point)
        return x, v, points


@functools.cache
def fewest_steps(m, s):
    """The fewest evaluations that read m states backwards with s slots, by trying
    every first checkpoint j (no formula)."""
    if m == 1:
        return 0
    if s == 1:
        return m * (m - 1) // 2
    return min(j + fewest_steps(m - j, s - 1) + fewest_steps(j, s) for j in range(1, m))


def read_back(schedule, steps, **kw):
    run = Checkpointing(Oscillator(), schedule, **kw)
    xe, ve, points = run.run(np.ones((3, 1)), np.zeros((3, 1)), steps)
    return run, xe, ve, [points[k] for k in range(steps, -1, -1)]


@pytest.mark.parametrize("steps", [1, 2, 7, 30, 100])
@pytest.mark.parametrize("snapshots", [1, 2, 3, 5, 12])
def test_revolve_evaluates_as_many_steps_as_the_binomial_formula_and_stores_that_many_states(steps, snapshots):
    _, xe, ve, got = read_back("revolve", steps, snapshots=snapshots)
    _, x_all, v_all, every = read_back("all", steps)
    run = Checkpointing(Oscillator(), "revolve", snapshots=snapshots)
    run.run(np.ones((3, 1)), np.zeros((3, 1)), steps)
    assert run.steps_evaluated == steps  # the forward sweep alone, before the reversal
    _, _, points = run.run(np.ones((3, 1)), np.zeros((3, 1)), steps)
    for k in range(steps, -1, -1):
        points[k]
    m = steps + 1  # states S_n .. S_0 read back
    assert run.steps_evaluated == binomial_cost(m, snapshots) == (
        fewest_steps(m, snapshots) if m <= 40 else binomial_cost(m, snapshots))
    assert run.peak_states == min(snapshots, m)
    assert np.array_equal(xe, x_all) and np.array_equal(ve, v_all)
    assert all(np.array_equal(a[0], b[0]) and np.array_equal(a[1], b[1]) for a, b in zip(got, every))


def test_the_binomial_formula_is_the_exhaustive_minimum_and_one_slot_is_quadratic():
    for m in range(1, 30):
        for s in range(1, 6):
            assert binomial_cost(m, s) == fewest_steps(m, s), (m, s)
    assert binomial_cost(101, 1) == 100 * 101 // 2
    r = 3  # C(5 + 3, 5) = 56 >= 50: three repetitions; t = 3 * 50 - C(8, 6)
    assert binomial_cost(50, 5) == r * 50 - math.comb(8, 6)


def test_a_bisection_schedule_evaluates_more_steps_than_the_binomial_one():
    """The negative control: the count test can fail.  Halving each segment (the obvious
    schedule) is not optimal for 100 steps and 4 slots."""
    @functools.cache
    def bisection(m, s):
        if m == 1:
            return 0
        if s == 1:
            return m * (m - 1) // 2
        j = m // 2
        return j + bisection(m - j, s - 1) + bisection(j, s)

    assert bisection(101, 4) > binomial_cost(101, 4)


@pytest.mark.parametrize("steps, interval", [(30, 7), (10, 3), (5, 10)])
def test_uniform_checkpoints_recompute_each_segment_once(steps, interval):
    run, xe, ve, got = read_back("uniform", steps, interval=interval)
    _, x_all, v_all, every = read_back("all", steps)
    marks = 1 + (steps - 1) // interval  # S_0 and every interval-th state before S_n
    assert run.steps_evaluated == 2 * steps - marks
    assert run.peak_states <= marks + interval - 1
    assert all(np.array_equal(a[0], b[0]) and np.array_equal(a[1], b[1]) for a, b in zip(got, every))


def test_checkpointed_points_refuse_any_order_but_from_the_end():
    run = Checkpointing(Oscillator(), "revolve", snapshots=3)
    _, _, points = run.run(np.ones((2, 1)), np.zeros((2, 1)), 10)
    points[10]
    with pytest.raises(ValueError, match="read once, from the end: asked for 3, next is 9"):
        points[3]


def test_a_bad_schedule_is_one_clear_error():
    with pytest.raises(SpecError, match="checkpoint schedule 'binomial': one of all, revolve, uniform"):
        Checkpointing(Oscillator(), "binomial")
    with pytest.raises(SpecError, match="revolve needs snapshots >= 1"):
        Checkpointing(Oscillator(), "revolve", snapshots=0)


@pytest.fixture(scope="module")
def problem():
    pytest.importorskip("scipy.optimize")
    from examples.calibrate_sound_wave import sound_wave_problem

    return sound_wave_problem()


@pytest.mark.parametrize("schedule, kw", [("revolve", {"snapshots": 4}), ("uniform", {"interval": 7})])
def test_a_checkpointed_adjoint_gives_the_store_all_gradient_of_the_compiled_model(problem, schedule, kw):
    from examples.calibrate_sound_wave import START

    value, grad = problem.value_and_gradient(START)
    problem.checkpoint = Checkpointing(problem.run, schedule, **kw)
    try:
        value_c, grad_c = problem.value_and_gradient(START)
    finally:
        problem.checkpoint = None
    assert value_c == value
    assert np.array_equal(grad_c, grad), (grad_c - grad)  # the same evaluations, in the same order
    assert np.abs(grad).min() > 1e-4


def test_a_stale_checkpoint_changes_the_gradient(problem):
    """The negative control of the gradient test: one point read from the wrong step."""
    from examples.calibrate_sound_wave import START

    _, grad = problem.value_and_gradient(START)
    v0 = problem._start(START)
    xe, ve, points = problem.run.run(problem.x0, v0, problem.steps)
    points[20] = points[19]
    _, gv, theta = problem.run.adjoint_run(points, xe - problem.target_x, ve - problem.target_v)
    wrong = np.concatenate([[theta["K"]], np.tensordot(problem.modes, gv, axes=([1, 2], [0, 1]))])
    assert np.abs(wrong - grad).max() > 1e-6 * np.abs(grad).max()
