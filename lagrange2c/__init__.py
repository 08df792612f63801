"""lagrange2c: compile symbolic SPH Lagrangians to fast, standalone C.

    >>> import lagrange2c
    >>> model = lagrange2c.load("examples/polytrope_2d.toml")
    >>> out = model.evaluate(x, v, m, h)
"""

__version__ = "0.1.0"

from lagrange2c.errors import (
    CompileError,
    EvaluationError,
    Lagrange2cError,
    NotSupportedError,
    SpecError,
    StateError,
)

__all__ = ["load", "loads", "Model", "derive_fields", "Lagrange2cError", "SpecError", "NotSupportedError",
           "StateError", "CompileError", "EvaluationError", "__version__"]


def __getattr__(name):
    # the API pulls in SymPy; keep `import lagrange2c` (and the CLI's --help) light
    if name in ("load", "loads", "Model", "derive_fields"):
        from lagrange2c import api

        return getattr(api, name)
    raise AttributeError(f"module 'lagrange2c' has no attribute {name!r}")
