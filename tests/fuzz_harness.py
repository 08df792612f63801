"""Run one CLI case in a forked child and judge its outcome (tests/test_fuzz_surfaces.py).

Why fork: a case must not take the test run down with it.  A segfault, a SIGBUS
or an endless loop inside the generated C cannot be caught in-process, yet a
fresh interpreter per case costs seconds of imports.  The child inherits the
imported modules (SymPy, the compiled model, warmed caches) and calls
``lagrange2c.cli.main(argv)``; the parent kills it after the time limit.

The allowed outcomes are success (exit 0, or 1 where the CLI documents it)
or the project's own error: exit 2 with exactly one ``lagrange2c: error: ...``
line on stderr.  Every other outcome raises its own exception class from its
own line, so that Hypothesis reports each kind of failure with its own
minimal example.
"""

from __future__ import annotations

import dataclasses
import json
import os
import select
import signal
import sys
import time
import traceback

from hypothesis import HealthCheck, Phase, settings

# Bounded: part of the default suite, deterministic so that it cannot turn red at
# random, and without shrinking (each shrink step is one more case of up to the
# time limit); long: `pytest -m slow`, fresh random cases, shrunk to a minimum.
settings.register_profile("l2c-fuzz-bounded", max_examples=12, deadline=None, derandomize=True,
                          database=None, phases=[Phase.explicit, Phase.generate],
                          suppress_health_check=list(HealthCheck))
settings.register_profile("l2c-fuzz-long", deadline=None,
                          max_examples=int(os.environ.get("L2C_FUZZ_LONG_EXAMPLES", 300)),
                          suppress_health_check=list(HealthCheck))
BOUNDED = settings.get_profile("l2c-fuzz-bounded")
LONG = settings.get_profile("l2c-fuzz-long")

MARKER = "l2c-user-text-ran"  # a payload that runs creates this file in the case's directory
PAYLOAD = f"__import__('pathlib').Path('{MARKER}').touch() or 1"


@dataclasses.dataclass
class Outcome:
    argv: list
    rc: int | None = None  # None: killed (hang) or died from a signal
    stdout: str = ""
    stderr: str = ""
    exception: str | None = None  # a traceback that escaped main()
    signal: int | None = None
    hung: bool = False
    seconds: float = 0.0
    ran_user_text: bool = False
    label: str = ""  # the drawn input, for the findings log

    def __str__(self):
        tail = (self.exception or self.stderr).strip().splitlines()[-3:]
        return (f"argv={self.argv!r} rc={self.rc} signal={self.signal} hung={self.hung} "
                f"{self.seconds:.1f}s stderr/traceback tail: {' | '.join(tail)}")


class UserTextRan(AssertionError): pass          # noqa: E701  (one line per failure kind)
class Hang(AssertionError): pass                 # noqa: E701
class Crash(AssertionError): pass                # noqa: E701
class Traceback(AssertionError): pass            # noqa: E701
class NotOneLine(AssertionError): pass           # noqa: E701
class UnexpectedExitCode(AssertionError): pass   # noqa: E701


def _child(argv, cwd, env, prepare, result_fd, out_path, err_path):
    """In the forked child: run main(argv) with fds 1/2 in files, report through the pipe."""
    report = {"rc": None, "exception": None}
    try:
        os.chdir(cwd)
        os.environ.update(env)
        for fd, path in ((1, out_path), (2, err_path)):
            os.dup2(os.open(path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o600), fd)
        sys.stdout = open(1, "w", closefd=False, buffering=1)
        sys.stderr = open(2, "w", closefd=False, buffering=1)
        sys.stdin = open(os.devnull)
        signal.signal(signal.SIGINT, signal.SIG_DFL)
        if prepare:
            prepare()
        from lagrange2c.cli import main

        try:
            report["rc"] = main(argv)
        except SystemExit as exc:  # argparse
            report["rc"] = exc.code if isinstance(exc.code, int) else (0 if exc.code is None else 1)
    except BaseException:  # noqa: BLE001  (anything that escapes main is the finding)
        report["exception"] = traceback.format_exc()
    finally:
        try:
            sys.stdout.flush()
            sys.stderr.flush()
            os.write(result_fd, json.dumps(report, default=str).encode())
        finally:
            os._exit(0)


def run_case(argv, cwd, *, timeout=20.0, env=None, prepare=None, label="") -> Outcome:
    """``lagrange2c argv`` in a forked child inside ``cwd``; ``prepare()`` runs first there."""
    argv = [str(a) for a in argv]
    out_path, err_path = os.path.join(cwd, ".fuzz-stdout"), os.path.join(cwd, ".fuzz-stderr")
    r, w = os.pipe()
    t0 = time.monotonic()
    sys.stdout.flush()
    sys.stderr.flush()
    pid = os.fork()
    if pid == 0:
        os.close(r)
        _child(argv, cwd, env or {}, prepare, w, out_path, err_path)
    os.close(w)
    outcome = Outcome(argv=argv, label=label)
    data = b""
    try:
        while True:
            left = timeout - (time.monotonic() - t0)
            if left <= 0 or not select.select([r], [], [], left)[0]:
                outcome.hung = True
                os.kill(pid, signal.SIGKILL)
                break
            chunk = os.read(r, 1 << 16)
            if not chunk:
                break
            data += chunk
    finally:
        os.close(r)
        _, status = os.waitpid(pid, 0)
    outcome.seconds = time.monotonic() - t0
    if os.WIFSIGNALED(status) and not outcome.hung:
        outcome.signal = os.WTERMSIG(status)
    for attr, path in (("stdout", out_path), ("stderr", err_path)):
        try:
            with open(path, errors="replace") as f:
                setattr(outcome, attr, f.read())
            os.unlink(path)
        except OSError:
            pass
    if data:
        report = json.loads(data)
        outcome.rc, outcome.exception = report["rc"], report["exception"]
    outcome.ran_user_text = os.path.exists(os.path.join(cwd, MARKER))
    return outcome


def check(outcome: Outcome, ok_codes=(0,)) -> Outcome:
    """Raise unless the outcome is success (``ok_codes``) or one error line with exit 2."""
    try:
        return _judge(outcome, ok_codes)
    except AssertionError as failure:
        _log(failure, outcome)
        raise


def _log(failure, outcome):
    """With L2C_FUZZ_LOG=FILE, every failing case as one JSON line, as it happens: a long
    run cut short still leaves its findings (Hypothesis prints them only at the end)."""
    path = os.environ.get("L2C_FUZZ_LOG")
    if path:
        with open(path, "a") as f:
            f.write(json.dumps({"kind": type(failure).__name__, "input": outcome.label,
                                **dataclasses.asdict(outcome)}, default=str) + "\n")


def _judge(outcome, ok_codes):
    if outcome.ran_user_text:
        raise UserTextRan(f"user text ran as code: {outcome}")
    if outcome.hung:
        raise Hang(f"no answer within the time limit: {outcome}")
    if outcome.signal is not None:
        raise Crash(f"killed by signal {outcome.signal}: {outcome}")
    if outcome.exception is not None:
        raise Traceback(f"exception escaped main(): {outcome}")
    if outcome.rc == 2:
        lines = outcome.stderr.strip().splitlines()
        if len(lines) != 1 or not lines[0].startswith("lagrange2c: error: "):
            raise NotOneLine(f"exit 2 without exactly one 'lagrange2c: error:' line: {outcome}")
        return outcome
    if outcome.rc not in ok_codes:
        raise UnexpectedExitCode(f"exit code {outcome.rc}: {outcome}")
    return outcome
