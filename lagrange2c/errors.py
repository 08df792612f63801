"""The project's own exception types.

Every failure a user can cause ends in a subclass of :class:`Lagrange2cError`;
the CLI prints its one-line message and exits with code 2.  Each type also derives
from the built-in exception a Python user would catch for that kind of failure, so
``except ValueError`` catches a bad spec or state, ``except FileNotFoundError`` a
missing spec or state file, ``except OSError`` an unwritable output, and
``except RuntimeError`` a failed compilation or evaluation:

=====================  ==========================================
SpecError              ValueError (NotSupportedError is one too)
SpecFileNotFoundError  SpecError and FileNotFoundError
StateError             ValueError
StateFileNotFoundError StateError and FileNotFoundError
CompileError           RuntimeError
EvaluationError        RuntimeError
ParameterError         ValueError
OutputError            OSError (errno None: the message says why)
=====================  ==========================================

Code that catches a built-in around a call that may raise one of these must let
them through first (``except Lagrange2cError: raise``), or it would rewrap them.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from _typeshed import StrPath


class Lagrange2cError(Exception):
    """Base class of every error lagrange2c reports to a user."""


class SpecError(Lagrange2cError, ValueError):
    """A model spec is malformed: bad TOML, a missing key, a bad expression...

    The message names the file, the key and the problem, e.g.
    ``examples/a.toml: [lagrangian] density: unknown name 'foo'``.
    """

    def __init__(self, message: str, *, file: StrPath | None = None, key: str | None = None) -> None:
        self.file = file
        self.key = key
        self.problem = message
        parts = [str(p) for p in (file, key) if p]
        super().__init__(": ".join(parts + [message]))


class NotSupportedError(SpecError):
    """The spec is well formed but asks for something not implemented yet."""


class StateError(Lagrange2cError, ValueError):
    """A particle state (arrays or an .npz file) has a wrong shape or value."""


class CompileError(Lagrange2cError, RuntimeError):
    """The C compiler failed on emitted code (a bug in lagrange2c or the toolchain)."""


class EvaluationError(Lagrange2cError, RuntimeError):
    """The generated C returned an error code."""


class ParameterError(Lagrange2cError, ValueError):
    """A run-time parameter that the compiled model does not have, or a bad value for one."""


class OutputError(Lagrange2cError, OSError):
    """An output path cannot be written (not a directory, no space, no permission...)."""


class SpecFileNotFoundError(SpecError, FileNotFoundError):
    """The spec (or scene) file named does not exist."""


class StateFileNotFoundError(StateError, FileNotFoundError):
    """The state or snapshot file named does not exist."""


def as_missing_file(exc: Exception) -> Exception:
    """``exc`` (the error an input check built for "no such file") as the matching
    FileNotFoundError subclass, with the same message; other errors unchanged."""
    if isinstance(exc, SpecError) and not isinstance(exc, FileNotFoundError):
        return SpecFileNotFoundError(exc.problem, file=exc.file, key=exc.key)
    if isinstance(exc, StateError) and not isinstance(exc, FileNotFoundError):
        return StateFileNotFoundError(*exc.args)
    return exc
