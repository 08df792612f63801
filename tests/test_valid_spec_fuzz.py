"""Property test over *valid* specs: random formulas through the whole compiler.

Unlike test_spec_fuzz.py (garbled text), every spec here is well formed: random
definitions from rho, v2, the parameters and the allowed functions, a random
kernel, dimension 1-3, fixed or adaptive h.  Each is parsed, derived, emitted,
compiled and evaluated on a tiny state; the only outcomes allowed are success or
a Lagrange2cError whose one-line message names the spec, within a time limit.

The default run is a small, derandomised profile; ``-m slow`` runs the long one.
"""

import time

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import lagrange2c
from lagrange2c import budget
from lagrange2c.errors import Lagrange2cError
from lagrange2c.run.jit import BuildOptions

SOURCE = "fuzzed.toml"
CASE_SECONDS = 60  # derivation and CSE each get budget.SECONDS (set below), plus the C build
PARAMETERS = ("K", "gamma", "c0")
UNARY = ("sqrt", "exp", "log", "sin", "cos", "tan", "tanh", "sinh", "cosh", "Abs")
KERNELS = ('name = "cubic_spline"', 'name = "quintic_spline"', 'name = "wendland_c2"',
           'name = "wendland_c4"', 'name = "gaussian"',
           'expression = "Piecewise(((1 - q**2)**3, q < 1), (0, True))"\nsupport = 1',
           'expression = "Piecewise(((1 - q/2)**4*(1 + 2*q), q < 2), (0, True))"\nsupport = 2')


def formulas(leaves):
    """Random formula text over ``leaves`` (names and numbers), a few operations deep."""
    numbers = st.sampled_from(["0", "1", "2", "3", "0.5", "1.5", "1e-3", "1e6", "-1"])

    def extend(inner):
        return st.one_of(
            st.tuples(inner, st.sampled_from(["+", "-", "*", "/"]), inner).map(
                lambda t: f"({t[0]} {t[1]} {t[2]})"),
            st.tuples(inner, st.sampled_from(["2", "3", "0.5", "-1", "gamma - 1", "1/3"])).map(
                lambda t: f"({t[0]})**({t[1]})"),
            st.tuples(st.sampled_from(UNARY), inner).map(lambda t: f"{t[0]}({t[1]})"),
            st.tuples(st.sampled_from(["Min", "Max"]), inner, inner).map(
                lambda t: f"{t[0]}({t[1]}, {t[2]})"),
            st.tuples(inner, inner, inner).map(
                lambda t: f"Piecewise(({t[0]}, {t[1]} < {t[2]}), ({t[2]}, True))"))

    return st.recursive(st.one_of(st.sampled_from(leaves), numbers), extend, max_leaves=8)


@st.composite
def specs(draw):
    dimension = draw(st.integers(1, 3))
    values = {p: draw(st.sampled_from([0.5, 1.0, 1.4, 2, 1.6666666666666667]))
              for p in PARAMETERS}
    names = ["rho", "v2", "x"] + list(PARAMETERS)
    definitions = []
    for k in range(draw(st.integers(1, 3))):
        definitions.append((f"d{k}", draw(formulas(names))))
        names.append(f"d{k}")
    internal = definitions[-1][0]
    kinetic = draw(st.sampled_from(["rho*v2/2", "rho*v2/2*(1 + c0*rho)",
                                    f"rho*v2/2*exp(-{internal}/10)", f"rho*v2/2 + {internal}*v2"]))
    smoothing = draw(st.sampled_from(["", '[smoothing]\nmode = "adaptive"\neta = 1.2\n']))
    # parameters folded, or some or all of them read at run time (symbols in the derivation)
    codegen = draw(st.sampled_from(["", '[codegen]\nruntime_parameters = "all"\n',
                                    '[codegen]\nruntime_parameters = ["gamma"]\n']))
    return "\n".join([
        'name = "fuzzed"', f"dimension = {dimension}", "[lagrangian]",
        f'density = "{kinetic} - rho*{internal}"', "[lagrangian.definitions]",
        *(f'{n} = "{f}"' for n, f in definitions), "[parameters]",
        *(f"{p} = {v}" for p, v in values.items()), "[kernel]", draw(st.sampled_from(KERNELS)),
        smoothing, codegen])


def tiny_state(dimension, n=6):
    rng = np.random.default_rng(0)
    x = rng.uniform(0.0, 1.0, size=(n, dimension))
    v = rng.normal(0.0, 0.1, size=(n, dimension))
    return x, v, np.full(n, 1.0 / n), np.full(n, 0.6)


def run_case(text):
    """Parse, derive, emit, compile, evaluate; returns None or the Lagrange2cError."""
    try:
        model = lagrange2c.loads(text, source=SOURCE,
                                 build_options=BuildOptions(opt_flags=("-O0",), openmp=False))
        model.source
        model.evaluate(*tiny_state(model.dimension))
    except Lagrange2cError as e:
        return e
    return None


def check_case(text, monkeypatch):
    monkeypatch.setattr(budget, "SECONDS", 15.0)
    start = time.monotonic()
    error = run_case(text)  # any other exception fails the test with its traceback
    elapsed = time.monotonic() - start
    assert elapsed < CASE_SECONDS, f"took {elapsed:.0f} s:\n{text}"
    if error is not None:
        message = str(error)
        assert "\n" not in message.strip(), f"not one line: {message!r}\n{text}"
        if not isinstance(error, (lagrange2c.errors.EvaluationError,
                                  lagrange2c.errors.StateError)):  # about the state, not a file
            assert message.startswith(SOURCE), f"does not name the file: {message}\n{text}"
        assert not isinstance(error, lagrange2c.errors.CompileError), \
            f"a valid spec whose C does not compile: {message}\n{text}"


FAST = settings(max_examples=5, deadline=None, derandomize=True, database=None,
                suppress_health_check=list(HealthCheck))
LONG = settings(max_examples=300, deadline=None, database=None,
                suppress_health_check=list(HealthCheck))


@FAST
@given(specs())
def test_random_valid_specs_compile_and_run_or_fail_with_one_line(monkeypatch_session, text):
    check_case(text, monkeypatch_session)


@pytest.mark.slow
@LONG
@given(specs())
def test_many_random_valid_specs_compile_and_run_or_fail_with_one_line(monkeypatch_session,
                                                                        text):
    check_case(text, monkeypatch_session)


@pytest.fixture(scope="module")
def monkeypatch_session():
    """Hypothesis reruns the test body per example, so a module-wide monkeypatch."""
    with pytest.MonkeyPatch.context() as mp:
        yield mp
