"""The symbols a spec may use, shared by the parser, the derivation and the printers.

Continuum symbols (``rho``, ``v2``, ``vx`` ..., ``x`` ...) appear in the Lagrangian
density as the user writes it; per-particle symbols (``rho_i``, ``x_j`` ...) appear
once the Monaghan recipe has turned the density into a sum over particles.
"""

import sympy as sp

AXES = ("x", "y", "z")

#: Mass density of the continuum (positive, which lets SymPy simplify powers).
RHO = sp.Symbol("rho", positive=True)
#: |v|^2 of the continuum velocity.
V2 = sp.Symbol("v2", real=True)
#: Dimensionless kernel argument q = r/h.
Q = sp.Symbol("q", nonnegative=True)

#: Names that are not symbols of the model but constants.
CONSTANTS: dict[str, sp.Expr] = {"pi": sp.pi, "E": sp.E}


def coordinate(axis: str) -> sp.Symbol:
    return sp.Symbol(axis, real=True)


def velocity(axis: str) -> sp.Symbol:
    return sp.Symbol("v" + axis, real=True)


def axes(dimension: int) -> tuple[str, ...]:
    return AXES[:dimension]


def continuum_symbols(dimension: int) -> dict[str, sp.Symbol]:
    """Name -> symbol for everything a density may use in this dimension."""
    names = {"rho": RHO, "v2": V2}
    for a in axes(dimension):
        names[a] = coordinate(a)
        names["v" + a] = velocity(a)
    return names


def reserved_names() -> set[str]:
    """Names a parameter, definition or field may not take (any dimension)."""
    names = set(continuum_symbols(3)) | set(CONSTANTS) | {"q", "r", "h", "m"}
    # names of generated arrays and pair variables, which a field must not shadow
    names |= {
        "drho_dt",
        "pressure",
        "du_dt",
        "energy",
        "dL_drho",
        "rinv",
        "dx",
        "dy",
        "dz",
        "ax",
        "ay",
        "az",
        "px",
        "py",
        "pz",
        "omega",
        "n",
    }
    return names


def parameter(name: str) -> sp.Symbol:
    return sp.Symbol(name, real=True)


#: the prefix of a run-time parameter's C local (and of its symbol in the derivation)
RUNTIME_PREFIX = "param_"


def runtime_parameter(name: str) -> sp.Symbol:
    """A [codegen] runtime_parameters entry as the emitted C reads it: a local of each
    pass function, copied from ctx->parameters (the prefix keeps it apart from the
    locals the passes print, which are array loads and temporaries)."""
    return sp.Symbol(RUNTIME_PREFIX + name, real=True)


def definition(name: str) -> sp.Symbol:
    return sp.Symbol(name, real=True)


def particle_field(name: str) -> sp.Symbol:
    return sp.Symbol(name, real=True)
