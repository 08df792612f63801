"""Symbolic user input reaching SymPy: no sympify, bounded size and time, one-line errors.

Each test holds one line of issue 21 (hangs, crashes, silent folding, misleading
messages); the blow-up cases must be refused within seconds, naming file and key.
"""

import threading
import time

import pytest
import sympy as sp

import lagrange2c
from lagrange2c import budget
from lagrange2c.errors import SpecError
from lagrange2c.front import kernels
from lagrange2c.front.exprparse import parse_expression
from lagrange2c.front.spec import loads_spec
from lagrange2c.ir.symbols import Q

SOURCE = "limits.toml"


def spec_text(definitions=(("u", "K*rho**(gamma - 1)/(gamma - 1)"),), density="rho*v2/2 - rho*u",
              parameters="K = 1.0\ngamma = 1.4", kernel='name = "cubic_spline"'):
    defs = "\n".join(f'"{k}" = "{v}"' for k, v in definitions)
    return (f'name = "limits"\ndimension = 1\n[lagrangian]\ndensity = "{density}"\n'
            f"[lagrangian.definitions]\n{defs}\n[parameters]\n{parameters}\n[kernel]\n{kernel}\n")


def refused(text, *fragments, within=10.0, derive=False):
    """The one-line SpecError that ``text`` gives (naming the file), within ``within`` s."""
    start = time.monotonic()
    with pytest.raises(SpecError) as info:
        model = lagrange2c.loads(text, source=SOURCE)
        if derive:
            model.source
    elapsed = time.monotonic() - start
    message = str(info.value)
    assert elapsed < within, f"took {elapsed:.1f} s: {message}"
    assert message.startswith(SOURCE + ": ") and "\n" not in message, message
    for fragment in fragments:
        assert fragment in message, message
    return message


def nested(n, step, first="K*rho**(gamma - 1)/(gamma - 1)"):
    """Definitions d0 = first, d_k = step(d_(k-1), k); the density uses the last."""
    defs = [("d0", first)] + [(f"d{k}", step(f"d{k - 1}", k)) for k in range(1, n + 1)]
    return spec_text(defs, density=f"rho*v2/2 - rho*d{n}")


# --- 1. no user text reaches sympify/nsimplify --------------------------------------------
def test_a_kernel_support_is_made_exact_without_nsimplify(monkeypatch):
    def boom(*args, **kwargs):
        raise AssertionError("user input reached sympify/nsimplify")

    monkeypatch.setattr(sp, "nsimplify", boom)
    k = kernels.make_kernel(1, expression=sp.Piecewise(((1 - Q**2) ** 3, Q < 1), (0, True)),
                            support=1.0)
    assert k.support == 1


def test_a_kernel_support_that_is_text_is_refused_naming_the_key():
    with pytest.raises(SpecError, match=r"k\.toml: \[kernel\] support: must be a number"):
        kernels.make_kernel(1, expression=(1 - Q) ** 3, support="__import__('os')", file="k.toml")


def test_potential_flow_parameters_that_are_text_are_refused_not_evaluated():
    from lagrange2c.studies.beyond import potential_flow_equations

    with pytest.raises(SpecError, match="gamma: must be a number, got str"):
        potential_flow_equations(gamma="1 + 2/3")


# --- 2. sizes, depths and time -------------------------------------------------------------
def test_a_formula_of_two_thousand_terms_is_refused_with_one_line():
    refused(spec_text([("u", "+".join(["x"] * 2000))]), "[lagrangian.definitions] u",
            "too large")


def test_kernel_conditions_joined_with_and_are_refused_with_one_line():
    kernel = 'expression = "Piecewise(((1 - q)**3, (q < 1) and (q > 0)), (0, True))"\nsupport = 1'
    refused(spec_text(kernel=kernel), "[kernel] expression", "q < number")


@pytest.mark.parametrize("n, step", [
    (30, lambda d, k: f"{d}*{d} + sin({d})"),
    (12, lambda d, k: f"({d} + {k})**2 + exp({d}/{k})"),
])
def test_nested_definitions_that_blow_up_are_refused_within_seconds(n, step):
    refused(nested(n, step), "[lagrangian.definitions] d", "too large once the definitions",
            within=5)


def test_tan_nested_fifty_deep_is_refused_within_seconds():
    formula = "rho"
    for _ in range(50):
        formula = f"tan({formula})"
    refused(spec_text([("u", formula)]), "[lagrangian.definitions] u", "levels", within=5)


def test_a_derivation_over_its_time_budget_ends_in_one_clear_error(monkeypatch):
    monkeypatch.setattr(budget, "SECONDS", 2.0)
    formula = "rho"
    for _ in range(20):  # small enough to pass the size limits, slow to simplify
        formula = f"tan({formula})"
    refused(spec_text([("u", formula)]), "[lagrangian]", "did not finish within 2 s",
            derive=True, within=15)


def test_off_the_main_thread_the_budget_is_checked_between_steps():
    outcome = {}

    def work():
        try:
            with budget.budget("a stage", file="f.toml", key="[k]", seconds=0.05):
                time.sleep(0.1)  # no alarm here: only check() can notice
                budget.check()
        except SpecError as e:
            outcome["error"] = str(e)

    worker = threading.Thread(target=work)
    worker.start()
    worker.join()
    assert outcome["error"].startswith("f.toml: [k]: a stage did not finish within 0.05 s")


def test_a_budget_restores_the_previous_alarm_handler():
    import signal

    before = signal.getsignal(signal.SIGALRM)
    with budget.budget("a stage", seconds=5):
        assert signal.getsignal(signal.SIGALRM) is not before
    assert signal.getsignal(signal.SIGALRM) is before
    assert signal.getitimer(signal.ITIMER_REAL) == (0.0, 0.0)


# --- 3. kernels SymPy cannot integrate -----------------------------------------------------
def test_quadrature_normalisation_agrees_with_the_exact_one_to_25_digits(monkeypatch):
    f = sp.Piecewise(((1 - Q) ** 4 * (1 + 4 * Q), Q < 1), (0, True))
    exact = kernels.make_kernel(3, expression=f, support=sp.Integer(1)).sigma
    monkeypatch.setattr(kernels, "EXACT_INTEGRAL_SECONDS", 0.2)
    monkeypatch.setattr(kernels.sp, "integrate", lambda *a: time.sleep(30))  # too slow
    numeric = kernels.make_kernel(3, expression=f, support=sp.Integer(1)).sigma
    assert numeric.atoms(sp.Float)  # from quadrature, not a closed form
    assert abs(numeric - exact) < 1e-25 * abs(exact)


def test_a_kernel_with_a_hard_integral_is_normalised_within_seconds():
    kernel = 'expression = "Piecewise((cos(q)**40 - cos(1)**40, q < 1), (0, True))"\nsupport = 1'
    start = time.monotonic()
    spec = loads_spec(spec_text(kernel=kernel), source=SOURCE)
    assert time.monotonic() - start < 20
    assert spec.kernel.sigma.is_positive


def test_a_kernel_whose_slope_sympy_cannot_find_is_refused_with_one_line():
    kernel = 'expression = "Piecewise(((1 - q)**3*sin(q**q), q < 1), (0, True))"\nsupport = 1'
    refused(spec_text(kernel=kernel), "[kernel] expression", within=20)


# --- 4. parameter magnitudes ---------------------------------------------------------------
def test_an_integer_parameter_beyond_double_precision_is_refused_at_once():
    refused(spec_text(parameters="K = 1.0\ngamma = -9223372036854775809"),
            "[parameters] gamma", "2**53", within=3)


@pytest.mark.parametrize("gamma", ["-1e12", "1e300"])
def test_a_parameter_that_makes_an_exponent_huge_is_refused_naming_the_definition(gamma):
    refused(spec_text(parameters=f"K = 1.0\ngamma = {gamma}"), "[lagrangian.definitions] u",
            "exponent too large", "gamma = ", within=3)


# --- 5. NFKC folding -----------------------------------------------------------------------
def test_a_mathematical_italic_letter_is_refused_not_folded_into_another_name():
    refused(spec_text([("u", "K*\U0001d45fho**(gamma - 1)")]), "[lagrangian.definitions] u",
            "not plain text", "'rho'")


def test_the_parser_compares_each_name_with_its_source_text():
    with pytest.raises(SpecError, match="not plain text"):
        parse_expression("\uff58 + 1", {"x": sp.Symbol("x")})  # fullwidth x
    assert parse_expression("x + 1", {"x": sp.Symbol("x")}) == sp.Symbol("x") + 1


# --- 6. division by zero named where it happens --------------------------------------------
def test_gamma_one_is_reported_as_a_division_by_zero_in_u_not_a_singular_matrix():
    message = refused(spec_text(parameters="K = 1.0\ngamma = 1"), "[lagrangian.definitions] u",
                      "division by zero", "gamma = 1")
    assert "mass matrix" not in message


def test_a_constant_definition_that_divides_by_zero_later_is_named():
    defs = [("g1", "gamma - 1"), ("u", "K*rho**g1/g1")]
    refused(spec_text(defs, parameters="K = 1.0\ngamma = 1"), "[lagrangian.definitions] u",
            "division by zero")


def test_a_derivation_that_makes_zoo_in_a_piecewise_branch_is_refused_naming_the_file():
    # log(0) appears only in d/dv of the branch where d0 = 0: the C printer used to crash
    defs = [("d0", "Piecewise((v2, x < 0), (0, True))"), ("u", "log(d0)")]
    refused(spec_text(defs, parameters="K = 1.0"), "[lagrangian]", "infinite or undefined",
            derive=True)


def test_nested_continuum_definitions_that_blow_up_are_refused_within_seconds():
    from lagrange2c.continuum.spec import loads_continuum_spec

    defs = "\n".join(['d0 = "v"'] + [f'd{k} = "d{k - 1}*d{k - 1} + sin(d{k - 1})"'
                                     for k in range(1, 31)])
    text = (f'name = "c"\ndimension = 1\n[continuum]\nfields = ["v"]\n'
            f'lagrangian_density = "rho*d30"\n[continuum.definitions]\n{defs}\n')
    start = time.monotonic()
    with pytest.raises(SpecError, match=r"^c\.toml: \[continuum\.definitions\] d\d+: too large"):
        loads_continuum_spec(text, source="c.toml")
    assert time.monotonic() - start < 5


@pytest.mark.filterwarnings("ignore::pytest.PytestUnraisableExceptionWarning")
def test_a_budget_survives_its_first_alarm_being_lost_in_a_destructor():
    class Slow:
        def __del__(self):
            time.sleep(0.3)  # the alarm rings here, where Python ignores exceptions

    start = time.monotonic()
    with pytest.raises(SpecError, match="did not finish within 0.1 s"):
        with budget.budget("a stage", seconds=0.1):
            Slow()
            while time.monotonic() - start < 3:
                pass
    assert time.monotonic() - start < 1.5


def test_a_definition_imaginary_once_the_parameters_are_in_is_refused_naming_it():
    defs = [("u", "rho*(Min(-1, sinh(gamma)))**(0.5)")]
    refused(spec_text(defs), "[lagrangian.definitions] u", "imaginary", "gamma = 7/5")


def test_min_differentiated_twice_in_the_velocity_is_refused_not_a_printer_traceback():
    defs = [("u", "Min(tanh(gamma), -1/v2)")]
    refused(spec_text(defs, parameters="gamma = 0.5"), "[lagrangian]", "Min, Max, Abs",
            derive=True, within=40)  # SymPy simplifies the momentum first: about 10 s


def test_a_sympy_failure_in_the_derivation_is_one_line_naming_the_file():
    # SymPy cannot compare x/rho with tan(7/5) inside Min: was a ValueError traceback
    text = spec_text([("d0", "Min(x/rho, tan(c0))")], density="rho*v2/2*(1 + c0*rho) - rho*d0",
                     parameters="c0 = 1.4").replace("dimension = 1", "dimension = 2")
    refused(text + '[smoothing]\nmode = "adaptive"\n', "[lagrangian]",
            "SymPy failed in the derivation", derive=True, within=40)
