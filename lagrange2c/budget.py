"""Wall-clock budgets for the symbolic steps (derivation, CSE, kernel integrals).

Size limits (exprparse, spec) refuse most blow-ups before SymPy starts, but a
small formula can still make ``simplify`` or ``integrate`` run for minutes.  A
budget turns that into one :class:`SpecError` naming the file, key and stage.

Mechanism, chosen because this is a library that may run off the main thread:

* on the main thread of a Unix process, with no interval timer already set by
  the host, a ``SIGALRM`` timer (``setitimer``) interrupts SymPy mid-step;
* anywhere else (a worker thread, a host that owns ``SIGALRM``) no signal is
  touched and the deadline is only *checked between steps* (:func:`check`), so
  a single long SymPy call can overrun it there.

The previous handler is restored on exit.  The interrupt is a ``BaseException``
so that SymPy's ``except Exception`` cannot swallow it, and the alarm repeats
every 0.25 s after the deadline, since Python drops an exception raised inside a
garbage-collector callback or ``__del__``.
Budgets nest: an inner one never extends the outer deadline.
"""

from __future__ import annotations

import os
import signal
import threading
import time
from collections.abc import Iterator
from contextlib import contextmanager
from types import FrameType
from typing import TYPE_CHECKING

from lagrange2c.errors import Lagrange2cError, SpecError

if TYPE_CHECKING:
    from _typeshed import StrPath

#: seconds for one symbolic stage; LAGRANGE2C_SYMBOLIC_SECONDS overrides it
SECONDS = float(os.environ.get("LAGRANGE2C_SYMBOLIC_SECONDS", "30"))

_local = threading.local()


class _Expired(BaseException):
    """Raised inside SymPy by the alarm; turned into a SpecError by :func:`budget`."""


def _on_alarm(signum: int, frame: FrameType | None) -> None:
    deadline = getattr(_local, "deadline", None)
    if deadline is not None and time.monotonic() >= deadline[0]:
        raise _Expired()


def _can_use_alarm() -> bool:
    return (hasattr(signal, "setitimer") and threading.current_thread() is threading.main_thread()
            and signal.getitimer(signal.ITIMER_REAL) == (0.0, 0.0)
            and signal.getsignal(signal.SIGALRM) in (signal.SIG_DFL, signal.SIG_IGN, None))


def _error(stage: str, seconds: float, file: StrPath | None, key: str | None) -> SpecError:
    return SpecError(f"{stage} did not finish within {seconds:g} s (the expressions grow too "
                     "large: simplify the formulas)", file=file, key=key)


def _arm(deadline: float) -> None:
    # repeating: an exception raised where Python ignores it (a gc callback, __del__)
    # is lost, so the alarm rings again until one reaches the budget
    signal.setitimer(signal.ITIMER_REAL, max(deadline - time.monotonic(), 1e-3), _REPEAT)


_REPEAT = 0.25


@contextmanager
def budget(stage: str, *, file: StrPath | None = None, key: str | None = None,
           seconds: float | None = None) -> Iterator[None]:
    """Run the body within ``seconds`` (default :data:`SECONDS`), else SpecError."""
    seconds = SECONDS if seconds is None else seconds
    outer = getattr(_local, "deadline", None)
    deadline = time.monotonic() + seconds
    if outer is not None and outer[0] <= deadline:  # the outer budget ends first: it rules
        yield
        return
    _local.deadline = (deadline, stage, seconds, file, key)
    alarm = _can_use_alarm() if outer is None else getattr(_local, "alarm", False)
    previous = None
    if alarm:
        previous = signal.signal(signal.SIGALRM, _on_alarm)
    _local.alarm = alarm
    try:
        if alarm:
            _arm(deadline)
        yield
    except _Expired:
        if alarm:
            signal.setitimer(signal.ITIMER_REAL, 0)
        raise _error(stage, seconds, file, key) from None
    finally:
        if alarm:
            signal.setitimer(signal.ITIMER_REAL, 0)
            if outer is None:
                signal.signal(signal.SIGALRM, previous)
            else:  # re-arm what is left of the outer budget
                _arm(outer[0])
        _local.deadline = outer
        if outer is None:
            _local.alarm = False


#: what SymPy raises on formulas it cannot handle (not comparable, no mrv...)
SYMPY_FAILURES = (ArithmeticError, ValueError, TypeError, NotImplementedError, AttributeError,
                  RecursionError)


def sympy_failure(stage: str, error: BaseException, *, file: StrPath | None = None,
                  key: str | None = None) -> Lagrange2cError:
    """One-line SpecError for a SymPy failure in ``stage``; one of lagrange2c's own errors
    (a ValueError too, so it lands in the same handlers) is passed on unchanged."""
    if isinstance(error, Lagrange2cError):
        return error
    text = " ".join(f"{type(error).__name__}: {error}".split())
    return SpecError(f"SymPy failed in {stage}: {text}"[:300], file=file, key=key)


def check() -> None:
    """Between steps: SpecError if the innermost budget has run out (any thread)."""
    active = getattr(_local, "deadline", None)
    if active is not None and time.monotonic() > active[0]:
        _, stage, seconds, file, key = active
        raise _error(stage, seconds, file, key)
