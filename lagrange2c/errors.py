"""The project's own exception types.

Every failure a user can cause ends in a subclass of :class:`Lagrange2cError`;
the CLI prints its one-line message and exits with code 2.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from _typeshed import StrPath


class Lagrange2cError(Exception):
    """Base class of every error lagrange2c reports to a user."""


class SpecError(Lagrange2cError):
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


class StateError(Lagrange2cError):
    """A particle state (arrays or an .npz file) has a wrong shape or value."""


class CompileError(Lagrange2cError):
    """The C compiler failed on emitted code (a bug in lagrange2c or the toolchain)."""


class EvaluationError(Lagrange2cError):
    """The generated C returned an error code."""


class OutputError(Lagrange2cError):
    """An output path cannot be written (not a directory, no space, no permission...)."""
