"""SPH kernels: shape functions with compact support, normalised symbolically.

W(r, h) = sigma_d f(r/h) / h^d with f = 0 for q = r/h >= support.  sigma_d is
*computed* (seed eq. 13): the integral of W over R^d is

    sigma_d * S_d * integral_0^support f(q) q^(d-1) dq = 1,

with S_d = 2, 2 pi, 4 pi the measure of the unit sphere in 1, 2, 3 dimensions.
"""

import mpmath
import sympy as sp

from lagrange2c import budget
from lagrange2c.errors import SpecError
from lagrange2c.front.exprparse import exact_number
from lagrange2c.ir.model import Kernel
from lagrange2c.ir.symbols import Q

R = sp.Rational

SPHERE_MEASURE = {1: sp.Integer(2), 2: 2 * sp.pi, 3: 4 * sp.pi}


def _wendland(dimension, order):
    """Wendland (1995) functions psi_{l,k} for support 2 (q = r/h, H = 2h).

    The polynomial depends on the dimension (l = floor(d/2) + k + 1): the 1D
    family differs from the 2D/3D one.
    """
    s = Q / 2
    if dimension == 1:
        polys = {2: (1 - s) ** 3 * (1 + 3 * s),
                 4: (1 - s) ** 5 * (1 + 5 * s + 8 * s**2),
                 6: (1 - s) ** 7 * (1 + 7 * s + 19 * s**2 + 21 * s**3)}
    else:
        polys = {2: (1 - s) ** 4 * (1 + 4 * s),
                 4: (1 - s) ** 6 * (1 + 6 * s + R(35, 3) * s**2),
                 6: (1 - s) ** 8 * (1 + 8 * s + 25 * s**2 + 32 * s**3)}
    return polys[order]


def _builtin_shape(name, dimension):
    """(f, support, description) of a built-in kernel."""
    if name == "cubic_spline":
        f = sp.Piecewise((1 - R(3, 2) * Q**2 + R(3, 4) * Q**3, Q < 1),
                         (R(1, 4) * (2 - Q) ** 3, True))
        return f, sp.Integer(2), "M4 cubic B-spline (Monaghan & Lattanzio 1985), support 2h"
    if name == "quintic_spline":
        f = sp.Piecewise(((3 - Q) ** 5 - 6 * (2 - Q) ** 5 + 15 * (1 - Q) ** 5, Q < 1),
                         ((3 - Q) ** 5 - 6 * (2 - Q) ** 5, Q < 2),
                         ((3 - Q) ** 5, True))
        return f, sp.Integer(3), "M6 quintic B-spline, support 3h"
    if name in ("wendland_c2", "wendland_c4", "wendland_c6"):
        order = int(name[-1])
        return (_wendland(dimension, order), sp.Integer(2),
                f"Wendland C{order} (dimension-{'1' if dimension == 1 else '2/3'} form), support 2h")
    if name == "gaussian":
        return (sp.exp(-Q**2), sp.Integer(3),
                "Gaussian exp(-q^2) truncated at q = 3 and renormalised, support 3h")
    raise KeyError(name)


BUILTIN_KERNELS = ("cubic_spline", "quintic_spline", "wendland_c2", "wendland_c4",
                   "wendland_c6", "gaussian")


#: seconds SymPy may spend on the exact integral before quadrature takes over, and on
#: the limit f'(0) before the kernel is refused
EXACT_INTEGRAL_SECONDS = SLOPE_SECONDS = 5
#: quadrature: working digits, and the relative error it must reach (else refused)
QUADRATURE_DIGITS, QUADRATURE_TOLERANCE = 40, 1e-25


def radial_moment(f, support, dimension, where=None):
    """integral_0^support f(q) q^(d-1) dq: exact where SymPy finds a closed form within
    EXACT_INTEGRAL_SECONDS, else by quadrature to a relative error below
    QUADRATURE_TOLERANCE (returned as a 30-digit Float), else a SpecError."""
    integrand = f * Q ** (dimension - 1)
    try:
        with budget.budget("exact integration", seconds=EXACT_INTEGRAL_SECONDS):
            moment = sp.integrate(integrand, (Q, 0, support))
    except SpecError:  # out of time: SymPy found no closed form quickly
        moment = None
    if moment is None or moment.has(sp.Integral, sp.exp_polar) or not moment.is_number \
            or moment.is_real is not True:
        moment = _quadrature(f, dimension, support, where or {})
    return moment


def _quadrature(f, dimension, support, where):
    """The moment by mpmath.quad, split at the pieces' bounds (kinks are not smooth)."""
    cuts = sorted({b for _, b in _pieces(f, support, where) if b > 0} | {sp.Integer(0)})
    with mpmath.workdps(QUADRATURE_DIGITS):
        fn = sp.lambdify(Q, f * Q ** (dimension - 1), "mpmath")
        try:
            value, error = mpmath.quad(fn, [mpmath.mpf(sp.Float(c, QUADRATURE_DIGITS))
                                            for c in cuts], error=True)
        except (ArithmeticError, ValueError, TypeError) as e:
            raise SpecError(f"cannot integrate the kernel numerically: {e}"[:200],
                            **where) from None
        if not (mpmath.isfinite(value) and error <= QUADRATURE_TOLERANCE * abs(value)):
            raise SpecError("the kernel's normalisation integral has no closed form and "
                            f"quadrature cannot reach a relative error of "
                            f"{QUADRATURE_TOLERANCE:g}", **where)
        return sp.Float(value, 30)


def normalisation(f, support, dimension, moment=None):
    """sigma_d such that the integral of sigma_d f(|r|/h)/h^d over R^d is 1."""
    if moment is None:
        moment = radial_moment(f, support, dimension)
    return sp.simplify(1 / (SPHERE_MEASURE[dimension] * moment))


def _validate(f, support, dimension, where):
    if not f.free_symbols <= {Q}:
        extra = ", ".join(sorted(str(s) for s in f.free_symbols - {Q}))
        raise SpecError(f"kernel may depend only on q, not on {extra}", **where)
    _pieces(f, support, where)  # conditions the C cannot branch on are refused first
    moment = radial_moment(f, support, dimension, where)
    value = complex(sp.N(moment))
    if not (abs(value.imag) < 1e-300 and value.real > 0 and value.real < float("inf")):
        raise SpecError(f"kernel is not normalisable in {dimension}D: "
                        f"integral of f(q) q^{dimension - 1} over [0, {support}] is {moment}",
                        **where)
    try:
        with budget.budget("the slope f'(0) of the kernel", seconds=SLOPE_SECONDS,
                           **where):
            fprime0 = sp.limit(sp.diff(f, Q), Q, 0, "+")
    except SpecError:
        raise  # the budget's (a ValueError too)
    except (ArithmeticError, ValueError, TypeError, NotImplementedError) as e:
        raise SpecError(f"cannot find the slope f'(0) of the kernel ({type(e).__name__}): "
                        "write it so that SymPy can take the limit q -> 0", **where) from None
    if fprime0 != 0:
        raise SpecError(f"kernel must be flat at q = 0 (f'(0) = {fprime0}, not 0): "
                        "a cusp makes the self-force undefined", **where)
    return moment


def make_kernel(dimension, *, name=None, expression=None, support=None, file=None):
    """Build a :class:`Kernel` from a built-in name or a user expression f(q).

    ``expression`` is a SymPy expression of ``symbols.Q`` (parsed by the caller's
    whitelist parser); ``support`` is required with it.
    """
    if name is not None and expression is not None:
        raise SpecError("give either 'name' or 'expression', not both", file=file, key="[kernel]")
    if expression is None:
        if name is None:
            raise SpecError("missing 'name' (a built-in kernel) or 'expression'",
                            file=file, key="[kernel]")
        try:
            f, supp, description = _builtin_shape(name, dimension)
        except KeyError:
            raise SpecError(f"unknown kernel {name!r}; built-ins: {', '.join(BUILTIN_KERNELS)}",
                            file=file, key="[kernel] name") from None
        kname = name
        moment = None
    else:
        where = dict(file=file, key="[kernel] expression")
        if support is None:
            raise SpecError("a kernel expression needs 'support' (in units of h): "
                            "kernels must have compact support", file=file, key="[kernel] support")
        supp = support if isinstance(support, sp.Basic) else \
            exact_number(support, file=file, key="[kernel] support")
        if not (supp.is_real and supp.is_finite and supp > 0):
            raise SpecError(f"support must be a positive number, got {support}",
                            file=file, key="[kernel] support")
        f = expression
        description = f"user kernel, support {supp}h"
        kname = "custom"
        moment = _validate(f, supp, dimension, where)  # computed once: integrals can be slow
    sigma = normalisation(f, supp, dimension, moment)
    return Kernel(name=kname, f=f, support=sp.Integer(supp) if supp == int(supp) else supp,
                  dimension=dimension, sigma=sigma, description=description)


def pieces(kernel):
    """The shape function as [(expression, upper bound of q)], last bound = support."""
    return _pieces(kernel.f, kernel.support, dict(key="[kernel] expression"))


def _pieces(f, support, where):
    if not isinstance(f, sp.Piecewise):
        return [(f, support)]
    out = []
    for expr, cond in f.args:
        if cond is not sp.true and not (isinstance(cond, sp.StrictLessThan) and cond.lhs == Q
                                        and cond.rhs.is_number):
            raise SpecError(f"kernel pieces must be conditions 'q < number' (the last one "
                            f"True), got {cond}"[:200], **where)
        out.append((expr, min(support if cond is sp.true else cond.rhs, support)))
    return out
