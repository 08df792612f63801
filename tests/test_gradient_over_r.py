"""The kernel gradient's 1/r without a division in vector builds (optimise/gradient_over_r.py,
docs/vectorisation.md "Session 17"): (1/r) f'(r/h) written (1/h) (f'/q)(r/h) where f'/q is
a polynomial.  Oracles: SymPy's own derivative of the kernel (the rewritten product equals
the original at r > 0), and the scalar build (vector = false), which keeps the 1/r and is
the shape of main's C; negative controls: the cubic spline (its outer piece's f'/q is not
a polynomial) and a product that does not vanish at zero separation are left alone.
"""

from __future__ import annotations

import dataclasses
import random

import numpy as np
import sympy as sp

from lagrange2c.api import Model
from lagrange2c.front.kernels import pieces
from lagrange2c.front.spec import loads_spec
from lagrange2c.ir.pairs import RINV, KernelDF, KernelDFQ, R, particle, separation
from lagrange2c.ir.symbols import Q
from lagrange2c.optimise.gradient_over_r import applies, over_q, rewrite_expr
from lagrange2c.run.runtime import particle_state
from lagrange2c.verify.check import random_state
from lagrange2c.verify.golden import ROOT

SPEC = ROOT / "examples" / "polytrope_3d.toml"  # (Wendland C4)
CUBIC = ROOT / "examples" / "adaptive_polytrope_3d.toml"  # (cubic spline)


def _models(path, vector_values=(True, False)) -> dict[bool, Model]:
    spec = loads_spec(path.read_text(), source=str(path))
    return {v: Model(dataclasses.replace(spec, vector=v)) for v in vector_values}


def _pair_functions(source: str) -> str:
    """The text of the emitted pair functions (``L2C_PAIR_FUNCTION void NAME_PASS_pair(``)."""
    chunks = source.split("L2C_PAIR_FUNCTION void ")[1:]
    return "\n".join(c.split("\n}\n")[0] for c in chunks if c.split("(")[0].endswith("_pair"))


def test_the_vector_build_pair_functions_divide_by_nothing_where_the_slope_over_q_is_a_polynomial():
    models = _models(SPEC)
    vec, sca = (_pair_functions(models[v].source.source) for v in (True, False))
    assert vec and sca
    assert "rinv" not in vec and "/ r" not in vec and "_kernel_dfdq_q(" in vec
    # the scalar build (main's shape) keeps the division: the rewrite is the vector build's
    assert "rinv = r > 0.0 ? 1.0 / r : 0.0" in sca and "_kernel_dfdq_q(" not in sca


def test_a_kernel_whose_slope_over_q_is_not_a_polynomial_keeps_its_one_over_r():
    spec = loads_spec(CUBIC.read_text(), source=str(CUBIC))
    assert [over_q(p) is None for p, _ in pieces(spec.kernel)] == [False, True]  # (2 - q)^2 / q
    model = Model(dataclasses.replace(spec, vector=True))
    assert not applies(model.equations)
    text = _pair_functions(model.source.source)
    assert "rinv" in text and "_kernel_dfdq_q(" not in text


def test_the_rewritten_gradient_equals_the_original_at_every_positive_separation():
    spec = loads_spec(SPEC.read_text(), source=str(SPEC))
    ((f, _),) = pieces(spec.kernel)
    h, m, dx = particle("h", "i"), particle("m", "j"), separation("x")
    original = m * dx * RINV * KernelDF(R / h)
    rewritten = rewrite_expr(original)
    assert rewritten != original and not rewritten.has(RINV) and rewritten.has(KernelDFQ)

    def value(e, r, hv):  # (the kernel's functions from SymPy's derivative: independent of over_q)
        e = e.replace(KernelDF, lambda a: sp.diff(f, Q).subs(Q, a))
        e = e.replace(KernelDFQ, lambda a: (sp.diff(f, Q) / Q).subs(Q, a))
        return e.subs({RINV: 1 / r, R: r, h: hv, m: sp.Rational(3, 2), dx: r / 3}).evalf(40)

    rng = random.Random(1)
    for _ in range(20):
        r, hv = sp.Rational(rng.randint(1, 999), 500), sp.Rational(rng.randint(300, 900), 500)
        assert abs(value(rewritten, r, hv) - value(original, r, hv)) <= 1e-30 * (1 + abs(value(original, r, hv)))


def test_a_product_that_does_not_vanish_at_zero_separation_is_left_alone():
    h, m = particle("h", "i"), particle("m", "j")
    alone = m * RINV * KernelDF(R / h)  # (at r = 0 the C's rinv makes it 0; (1/h) g(0) m would not be)
    assert rewrite_expr(alone) == alone
    with_separation = alone * separation("y")
    assert rewrite_expr(with_separation) != with_separation  # (the control: the same product with dy)


def test_coincident_particles_give_the_scalar_build_results_within_round_off():
    models = _models(SPEC)
    st = random_state(models[True].spec, 300, seed=4)
    st["x"][1::7] = st["x"][0::7][: len(st["x"][1::7])]  # (pairs at r = 0, j != i)
    cols = particle_state(models[True].equations, st["x"], st["v"], st["m"], st["h"], st["fields"] or None)
    out = {v: models[v].compiled.evaluate_columns(cols, threads=1) for v in (True, False)}
    for name, ref in out[False].items():
        got = out[True][name]
        assert np.all(np.isfinite(got)), name
        assert np.max(np.abs(got - ref)) <= 1e-13 * np.max(np.abs(ref)), name


def test_a_pass_that_computes_the_slope_for_another_term_keeps_its_one_over_r():
    blob = ROOT / "examples" / "self_gravitating_blob_3d.toml"  # (adaptive h: the density pass sums r f'(r/h) too)
    source = _models(blob, (True,))[True].source.source
    pair = {c.split("(")[0]: c.split("\n}\n")[0] for c in source.split("L2C_PAIR_FUNCTION void ")[1:]}
    density, force = pair["self_gravitating_blob_3d_density_pass_pair"], pair["self_gravitating_blob_3d_force_pass_pair"]
    # a second kernel polynomial would replace the division there: left as it was (main's shape)
    assert "rinv = r > 0.0 ? 1.0 / r : 0.0" in density and "_kernel_dfdq_q(" not in density
    assert "rinv" not in force and "_kernel_dfdq_q(" in force  # (the control: the force pass is rewritten)
