"""A whitelist parser for user formulas: text -> SymPy, without eval.

Spec files come from anywhere, so a formula is never handed to eval, exec,
sympify or parse_expr.  It is parsed with ``ast.parse(mode="eval")`` and the tree
is walked node by node; only numbers, allowed names, arithmetic, the functions in
:data:`FUNCTIONS` and (inside Piecewise conditions) comparisons and
``and``/``or``/``not`` are turned into SymPy objects.  Everything else, and every
failure inside Python or SymPy, becomes a one-line :class:`SpecError`.

Chained comparisons ``a < b < c`` are accepted and mean ``a < b and b < c``.
Float literals are read as the exact decimal they spell (``0.1`` -> 1/10).
"""

import ast
import math
from fractions import Fraction

import sympy as sp

from lagrange2c.errors import SpecError

MAX_LENGTH = 4000
MAX_DEPTH = 100
MAX_EXPONENT = 1000
MAX_NUMBER_BITS = 16384  # a number literal or power result bigger than this is a mistake
MAX_NODES = 2000  # operands and operations in one formula (a sum of n terms has 2n - 1)
MAX_MAGNITUDE = 1e300  # a number from TOML must print as a finite double in the C

#: name -> (SymPy class, number of arguments; None = 2 or more)
FUNCTIONS = {
    "sqrt": (sp.sqrt, 1), "exp": (sp.exp, 1), "log": (sp.log, 1),
    "sin": (sp.sin, 1), "cos": (sp.cos, 1), "tan": (sp.tan, 1),
    "tanh": (sp.tanh, 1), "sinh": (sp.sinh, 1), "cosh": (sp.cosh, 1),
    "Abs": (sp.Abs, 1), "Min": (sp.Min, None), "Max": (sp.Max, None),
    "Piecewise": (sp.Piecewise, "pieces"),
}

_OPERATORS = {ast.FloorDiv: "//", ast.Mod: "%", ast.MatMult: "@", ast.LShift: "<<",
              ast.RShift: ">>", ast.BitOr: "|", ast.BitAnd: "&"}
_COMPARISONS = {ast.Lt: sp.StrictLessThan, ast.LtE: sp.LessThan,
                ast.Gt: sp.StrictGreaterThan, ast.GtE: sp.GreaterThan}
_COMPARISON_TEXT = {ast.Eq: "==", ast.NotEq: "!=", ast.Is: "is", ast.IsNot: "is not",
                    ast.In: "in", ast.NotIn: "not in"}
_FORBIDDEN = {
    ast.Attribute: "attribute access is not allowed",
    ast.Subscript: "indexing is not allowed",
    ast.List: "lists are not allowed", ast.ListComp: "lists are not allowed",
    ast.Dict: "dictionaries are not allowed", ast.DictComp: "dictionaries are not allowed",
    ast.Set: "sets are not allowed", ast.SetComp: "sets are not allowed",
    ast.GeneratorExp: "generators are not allowed",
    ast.Lambda: "lambda is not allowed",
    ast.IfExp: "'if' expressions are not allowed: use Piecewise",
    ast.NamedExpr: "':=' is not allowed",
    ast.JoinedStr: "strings are not allowed",
    ast.Starred: "'*' unpacking is not allowed",
    ast.Tuple: "tuples are allowed only as Piecewise pieces (expr, condition)",
    ast.Slice: "slices are not allowed",
}
# What Python or SymPy may throw on hostile but syntactically valid input.
_INTERNAL_ERRORS = (ArithmeticError, ValueError, TypeError, RecursionError, MemoryError,
                    AttributeError, IndexError, KeyError, NotImplementedError)
_NOT_FINITE = (sp.zoo, sp.nan, sp.oo, -sp.oo)


def parse_expression(text, names, *, file=None, key=None, allow_boolean=False, hints=None,
                     functions=None):
    """Parse ``text`` into a SymPy expression using only ``names`` as symbols.

    ``hints`` (optional, name -> text) is appended to 'unknown name' errors, so a
    caller can say e.g. ``(a 1D model has only x)``.  ``functions`` (optional,
    name -> (build, arity)) adds functions for one kind of formula only, such as
    ``diff`` in a continuum density: ``build(args, fail)`` gets the parsed SymPy
    arguments and ``fail(message)``, which makes the SpecError to raise; arity is
    a number of arguments or None for 2 or more.  Returns a ``sympy.Expr`` (or a
    Boolean when ``allow_boolean``); raises :class:`SpecError` otherwise.
    """
    def fail(message):
        return SpecError(message, file=file, key=key)

    if not isinstance(text, str):
        raise fail(f"expression must be a string, got {type(text).__name__}")
    if len(text) > MAX_LENGTH:
        raise fail(f"expression too long (more than {MAX_LENGTH} characters)")
    # Formulas may span lines in TOML; eval mode wants one line without indent.
    flat = text.replace("\r", " ").replace("\n", " ").replace("\t", " ")
    body = flat.lstrip()
    indent = len(flat) - len(body)
    if not body.strip():
        raise fail("expression is empty")
    if "\x00" in body:
        raise fail("expression contains a NUL character")
    try:
        tree = ast.parse(body, mode="eval")
    except SyntaxError as e:
        if e.msg.startswith("too many nested"):
            raise fail("expression too deeply nested") from None
        raise fail(f"invalid syntax at column {(e.offset or 1) + indent}") from None
    except (RecursionError, MemoryError):
        raise fail("expression too deeply nested") from None
    except (ValueError, TypeError, OverflowError) as e:
        raise fail(f"invalid expression: {e}") from None
    _check_tree(tree, body, fail)
    try:
        builder, top = _Builder(body, names, hints or {}, fail, functions or {}), tree.body
        boolean = isinstance(top, (ast.Compare, ast.BoolOp)) or (
            isinstance(top, ast.UnaryOp) and isinstance(top.op, ast.Not)) or (
            isinstance(top, ast.Constant) and isinstance(top.value, bool))
        result = builder.condition(top, 0) if allow_boolean and boolean else builder.value(top, 0)
        if isinstance(result, sp.logic.boolalg.Boolean) and not isinstance(result, sp.Expr):
            if not allow_boolean:
                raise fail("comparison used as a value")
            return result
        if not isinstance(result, sp.Expr):
            raise fail("expression does not evaluate to a number")
        if any(result.has(v) for v in _NOT_FINITE):
            raise fail("expression is not finite (division by zero or an infinite value)")
        if result.has(sp.I):
            raise fail("expression has an imaginary value")
        return result
    except SpecError:
        raise
    except (RecursionError, MemoryError):
        raise fail("expression too deeply nested or too large") from None
    except _INTERNAL_ERRORS as e:
        raise fail(f"cannot evaluate expression: {type(e).__name__}: {e}"[:300]) from None


def _check_tree(tree, text, fail):
    """Refuse oversized trees, and names Python's parser NFKC-folded (a mathematical
    italic r is read as r, so two different-looking names would be one symbol)."""
    nodes = 0
    for node in ast.walk(tree):  # iterative: a long flat sum cannot exhaust the stack
        nodes += isinstance(node, ast.expr)
        if nodes > MAX_NODES:
            raise fail(f"expression too large (more than {MAX_NODES} terms and operations)")
        if isinstance(node, ast.Name):
            written = ast.get_source_segment(text, node)
            if written is not None and written != node.id:
                raise fail(f"name '{written}' is not plain text: Python would read it as "
                           f"'{node.id}'; write '{node.id}' if that is meant")


def exact_number(value, *, file=None, key=None, positive=False):
    """An int or float from TOML as an exact SymPy number, without sympify: the
    simplest fraction that rounds to the same double (1.4 -> 7/5,
    1.6666666666666667 -> 5/3), else the exact decimal the literal spells.
    Refuses non-numbers, non-finite values and magnitudes no double can hold."""
    def fail(message):
        return SpecError(message, file=file, key=key)

    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise fail(f"must be a number, got {type(value).__name__}")
    if isinstance(value, int) and abs(value) > MAX_MAGNITUDE:
        raise fail(f"must be at most {MAX_MAGNITUDE:g} in magnitude")
    if not math.isfinite(value):
        raise fail(f"must be finite, got {value}")
    if abs(value) > MAX_MAGNITUDE:
        raise fail(f"must be at most {MAX_MAGNITUDE:g} in magnitude, got {value:g}")
    if positive and not value > 0:
        raise fail(f"must be positive, got {value}")
    if isinstance(value, int):
        if abs(value) > 2**53:  # beyond 2**53 a double is not this integer any more
            raise fail(f"integer {value} is not exact in double precision (more than 2**53): "
                       "write it as a float")
        return sp.Integer(value)
    simple = Fraction(value).limit_denominator(10**6)
    if float(simple) == value:
        return sp.Rational(simple.numerator, simple.denominator)
    exact = Fraction(repr(value))
    return sp.Rational(exact.numerator, exact.denominator)


def substitute(expr, values, fail):
    """``expr`` with ``values`` (symbol -> number) put in, rebuilt bottom-up so that
    each power is checked as a literal one is: rho**(gamma - 1) with gamma = -1e12
    is refused, not handed to SymPy, whose assumptions would expand it.  ``fail``
    makes the SpecError to raise."""
    power, memo = _Builder("", {}, {}, fail, {})._power, {}

    def walk(e):
        if e in values:
            return values[e]
        if not e.args:
            return e
        if e not in memo:
            args = [walk(a) for a in e.args]
            memo[e] = power(*args) if isinstance(e, sp.Pow) else e.func(*args)
        return memo[e]

    try:
        return walk(expr)
    except SpecError:
        raise  # a refused power (a ValueError too: not to be rewrapped below)
    except (RecursionError, MemoryError):
        raise fail("expression too deeply nested or too large") from None
    except _INTERNAL_ERRORS as e:
        raise fail(f"cannot evaluate expression: {type(e).__name__}: {e}"[:300]) from None


class _Builder:
    """Walks an AST, building SymPy objects; value() and condition() recurse."""

    def __init__(self, text, names, hints, fail, functions):
        self.text, self.names, self.hints, self.fail = text, names, hints, fail
        self.functions = functions

    def _forbidden(self, node):
        for cls, message in _FORBIDDEN.items():
            if isinstance(node, cls):
                return self.fail(message)
        return self.fail(f"'{type(node).__name__}' is not allowed in a formula")

    def value(self, node, depth):
        if depth > MAX_DEPTH:
            raise self.fail("expression too deeply nested")
        d = depth + 1
        if isinstance(node, ast.Constant):
            return self._constant(node)
        if isinstance(node, ast.Name):
            return self._name(node.id)
        if isinstance(node, ast.BinOp):
            return self._binop(node, d)
        if isinstance(node, ast.UnaryOp):
            if isinstance(node.op, ast.USub):
                return -self.value(node.operand, d)
            if isinstance(node.op, ast.UAdd):
                return self.value(node.operand, d)
            if isinstance(node.op, ast.Not):
                raise self.fail("'not' is allowed only in Piecewise conditions")
            raise self.fail("'~' is not allowed")
        if isinstance(node, ast.Call):
            return self._call(node, d)
        if isinstance(node, ast.Compare):
            raise self.fail("comparison used as a value")
        if isinstance(node, ast.BoolOp):
            raise self.fail("'and'/'or' are allowed only in Piecewise conditions")
        raise self._forbidden(node)

    def condition(self, node, depth):
        """A Piecewise condition: comparisons joined by and/or/not, or True/False."""
        if depth > MAX_DEPTH:
            raise self.fail("expression too deeply nested")
        d = depth + 1
        if isinstance(node, ast.Constant) and isinstance(node.value, bool):
            return sp.true if node.value else sp.false
        if isinstance(node, ast.BoolOp):
            parts = [self.condition(v, d) for v in node.values]
            return sp.And(*parts) if isinstance(node.op, ast.And) else sp.Or(*parts)
        if isinstance(node, ast.UnaryOp) and isinstance(node.op, ast.Not):
            return sp.Not(self.condition(node.operand, d))
        if isinstance(node, ast.Compare):
            return self._compare(node, d)
        raise self.fail("a Piecewise condition must be a comparison such as 'q < 1', or True")

    def _compare(self, node, depth):
        operands = [self.value(node.left, depth)] + [self.value(c, depth) for c in node.comparators]
        parts = []
        for op, lhs, rhs in zip(node.ops, operands, operands[1:]):
            cls = _COMPARISONS.get(type(op))
            if cls is None:
                raise self.fail(f"'{_COMPARISON_TEXT[type(op)]}' is not allowed: use < <= > >=")
            if lhs.has(sp.I) or rhs.has(sp.I):
                raise self.fail("comparison of an imaginary value")
            parts.append(cls(lhs, rhs))
        return sp.And(*parts)

    def _constant(self, node):
        v = node.value
        if isinstance(v, bool):
            raise self.fail(f"{v} is allowed only as a Piecewise condition")
        if isinstance(v, int):
            if v.bit_length() > MAX_NUMBER_BITS:
                raise self.fail("number too large")
            return sp.Integer(v)
        if isinstance(v, float):
            if not math.isfinite(v):
                raise self.fail("number is not finite")
            literal = (ast.get_source_segment(self.text, node) or repr(v)).replace("_", "")
            try:
                exact = Fraction(literal)
            except (ValueError, ZeroDivisionError):
                exact = Fraction(repr(v))
            if exact.numerator.bit_length() + exact.denominator.bit_length() > MAX_NUMBER_BITS:
                raise self.fail("number too large")
            return sp.Rational(exact.numerator, exact.denominator)
        if isinstance(v, complex):
            raise self.fail("complex numbers are not allowed")
        if isinstance(v, (str, bytes)):
            raise self.fail("strings are not allowed")
        raise self.fail(f"{v!r} is not allowed")

    def _name(self, name):
        if name in self.names:
            return self.names[name]
        if name in FUNCTIONS or name in self.functions:
            raise self.fail(f"function '{name}' used without arguments: write {name}(...)")
        hint = self.hints.get(name)
        raise self.fail(f"unknown name '{name}'" + (f" {hint}" if hint else ""))

    def _binop(self, node, depth):
        op = node.op
        if isinstance(op, (ast.Add, ast.Sub)):
            terms = []  # flatten a + b - c ... iteratively, so long sums are not "deep"
            while isinstance(node, ast.BinOp) and isinstance(node.op, (ast.Add, ast.Sub)):
                t = self.value(node.right, depth)
                terms.append(-t if isinstance(node.op, ast.Sub) else t)
                node = node.left
            terms.append(self.value(node, depth))
            return sp.Add(*reversed(terms))
        if isinstance(op, (ast.Mult, ast.Div)):
            factors = []
            while isinstance(node, ast.BinOp) and isinstance(node.op, (ast.Mult, ast.Div)):
                f = self.value(node.right, depth)
                if isinstance(node.op, ast.Div):
                    if f.is_zero:
                        raise self.fail("division by zero")
                    f = sp.Pow(f, -1)
                factors.append(f)
                node = node.left
            factors.append(self.value(node, depth))
            return sp.Mul(*reversed(factors))
        if isinstance(op, ast.Pow):
            return self._power(self.value(node.left, depth), self.value(node.right, depth))
        if isinstance(op, ast.BitXor):
            raise self.fail("'^' is not a power: use '**'")
        raise self.fail(f"operator '{_OPERATORS.get(type(op), '?')}' is not allowed")

    def _power(self, base, exponent):
        """base**exponent, refusing powers SymPy would spend forever computing."""
        if exponent.is_number and exponent.is_Rational and abs(exponent) > MAX_EXPONENT:
            raise self.fail("exponent too large")
        if base.is_number and exponent.is_number:
            if not exponent.is_Rational:
                ex = complex(sp.N(exponent, 15)) if exponent.is_finite else None
                if ex is None or abs(ex) > MAX_EXPONENT:
                    raise self.fail("exponent too large")
            if base.is_Rational:
                bits = base.p.bit_length() + base.q.bit_length()
                if bits * abs(float(sp.N(exponent))) > MAX_NUMBER_BITS:
                    raise self.fail("exponent too large")
            if base.is_zero and (exponent.is_negative or exponent.is_zero is None):
                raise self.fail("division by zero")
        return sp.Pow(base, exponent)

    def _call(self, node, depth):
        func = node.func
        if isinstance(func, ast.Attribute):
            raise self.fail("attribute access is not allowed")
        if not isinstance(func, ast.Name):
            raise self.fail("only the named functions can be called: " + ", ".join(FUNCTIONS))
        name = func.id
        if name not in FUNCTIONS and name not in self.functions:
            raise self.fail(f"unknown function '{name}'")
        if node.keywords:
            raise self.fail("keyword arguments are not allowed")
        if any(isinstance(a, ast.Starred) for a in node.args):
            raise self.fail("'*' unpacking is not allowed")
        cls, arity = self.functions[name] if name in self.functions else FUNCTIONS[name]
        n = len(node.args)
        if arity == "pieces":
            return self._piecewise(node.args, depth)
        if arity is None and n < 2:
            raise self.fail(f"{name} takes 2 or more arguments, got {n}")
        if arity is not None and n != arity:
            raise self.fail(f"{name} takes {arity} argument{'s' if arity > 1 else ''}, got {n}")
        args = [self.value(a, depth) for a in node.args]
        if name in self.functions:
            return cls(args, self.fail)
        return cls(*args)

    def _piecewise(self, args, depth):
        if not args:
            raise self.fail("Piecewise takes 1 or more pieces (expr, condition)")
        pieces = []
        for i, a in enumerate(args):
            if not (isinstance(a, ast.Tuple) and len(a.elts) == 2):
                raise self.fail("each Piecewise argument must be a pair (expr, condition)")
            cond = self.condition(a.elts[1], depth)
            if cond is sp.true and i != len(args) - 1:
                raise self.fail("only the last Piecewise condition may be True")
            pieces.append((self.value(a.elts[0], depth), cond))
        return sp.Piecewise(*pieces)
