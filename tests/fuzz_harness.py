"""Run one CLI case in a forked child and judge its outcome (tests/test_fuzz_surfaces.py).

Why a child: a case must not take the test run down with it.  A segfault, a
SIGBUS or an endless loop inside the generated C cannot be caught in-process,
yet a fresh interpreter per case costs seconds of imports.  The child is forked
from a fork server that has the imports and warm caches, and calls
``lagrange2c.cli.main(argv)``; the parent kills it after the time limit.

The allowed outcomes are success (exit 0, or 1 where the CLI documents it)
or the project's own error: exit 2 with exactly one ``lagrange2c: error: ...``
line on stderr.  Every other outcome raises its own exception class from its
own line, so that Hypothesis reports each kind of failure with its own
minimal example.
"""

from __future__ import annotations

import contextlib
import dataclasses
import functools
import json
import multiprocessing
import os
import signal
import sys
import time
import traceback

from hypothesis import HealthCheck, Phase, settings

# Bounded: part of the default suite, deterministic so that it cannot turn red at
# random, and without shrinking (each shrink step is one more case of up to the
# time limit); 6 drawn cases beside the explicit ones keep the default suite short; long:
# `pytest -m slow`, fresh random cases, shrunk to a minimum.
settings.register_profile("l2c-fuzz-bounded", max_examples=6, deadline=None, derandomize=True,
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
class EmittedCDoesNotBuild(AssertionError): pass  # noqa: E701
class ReplacedADevice(AssertionError): pass       # noqa: E701


def check_devices_intact(cwd, outcome):
    """An output path that names a device (through the case's ``dev_null`` link) must be
    written through or refused, never replaced by a regular file."""
    if not os.path.islink(os.path.join(cwd, "dev_null")):
        _fail(ReplacedADevice, "the output replaced the link to /dev/null by a file", outcome)


def check_emitted_c(directory, outcome):
    """``emit`` succeeded: its C must compile as the JIT compiles it (the directory on the
    include path, so a NAME.h called stdlib.h would shadow <stdlib.h> here too)."""
    import subprocess

    from lagrange2c.run.jit import _compiler

    for c_file in sorted(os.listdir(directory)):
        if c_file.endswith(".c"):
            out = subprocess.run([*_compiler(), "-std=c99", "-fsyntax-only", "-I", directory,
                                  os.path.join(directory, c_file)], capture_output=True, text=True)
            if out.returncode:
                errors = [x for x in out.stderr.splitlines() if "error" in x] or [out.stderr]
                _fail(EmittedCDoesNotBuild, f"emit exited 0 but {c_file} does not compile: "
                      + errors[0].replace(directory + os.sep, ""), outcome)


def _child(argv, cwd, env, prepare):
    """In the child: run main(argv) in ``cwd`` with fds 1/2 in files; the result in a file."""
    report = {"rc": None, "exception": None}
    try:
        os.setsid()  # its own process group: a kill after the time limit reaches gcc too
        os.chdir(cwd)
        os.environ.update(env)
        for fd, name in ((1, _STDOUT), (2, _STDERR)):
            os.dup2(os.open(name, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o600), fd)
        sys.stdout = open(1, "w", closefd=False, buffering=1)
        sys.stderr = open(2, "w", closefd=False, buffering=1)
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
            with open(_RESULT, "w") as f:
                json.dump(report, f, default=str)
        finally:
            os._exit(0)


_STDOUT, _STDERR, _RESULT = ".fuzz-stdout", ".fuzz-stderr", ".fuzz-result"


@functools.cache
def _context():
    """Children fork from a fork server: a fresh interpreter that has imported and warmed
    what the cases need (tests/fuzz_zygote.py) but never ran OpenMP.  Forking the test
    process itself would not do: once it has run an OpenMP region (any earlier test),
    libgomp hangs in a forked child that starts one."""
    ctx = multiprocessing.get_context("forkserver")
    ctx.set_forkserver_preload(["fuzz_zygote"])
    return ctx


def run_case(argv, cwd, *, timeout=20.0, env=None, prepare=None, label="") -> Outcome:
    """``lagrange2c argv`` in a child inside ``cwd``; ``prepare()`` (a module-level
    function) runs first there."""
    argv = [str(a) for a in argv]
    t0 = time.monotonic()
    child = _context().Process(target=_child, args=(argv, cwd, env or {}, prepare), daemon=True)
    child.start()
    child.join(timeout)
    outcome = Outcome(argv=argv, label=label)
    outcome.hung = child.exitcode is None
    with contextlib.suppress(ProcessLookupError, PermissionError):
        # the group, not just the child: a compiler it started must not run on and
        # slow down (or time out) the cases after it
        os.killpg(child.pid, signal.SIGKILL)
    child.join()
    outcome.seconds = time.monotonic() - t0
    if child.exitcode < 0 and not outcome.hung:
        outcome.signal = -child.exitcode
    for attr, name in (("stdout", _STDOUT), ("stderr", _STDERR), ("result", _RESULT)):
        try:
            with open(os.path.join(cwd, name), errors="replace") as f:
                text = f.read()
            os.unlink(os.path.join(cwd, name))
        except OSError:
            continue
        if attr == "result":
            report = json.loads(text)
            outcome.rc, outcome.exception = report["rc"], report["exception"]
        else:
            setattr(outcome, attr, text)
    outcome.ran_user_text = os.path.exists(os.path.join(cwd, MARKER))
    return outcome


def stub_costly_stages():
    """Run in the child before main() in the bounded profile: simulations and sweeps
    become stubs, so that no case compiles a model; validation stays real."""
    from lagrange2c.simulate import driver as simulate
    from lagrange2c.studies import demo, report, stability

    def run_scene(scene, n=None, out=None, **kw):
        state = scene.initial(min(n or scene.default_n, 16))  # reads the snapshot, if any
        return {"n": len(state["m"]), "steps": 0, "t_end": 0.0, "wall_seconds": 0.0,
                "particle_steps_per_second": 0.0, "errors": {}, "energy_rel_error": 0.0,
                "momentum_abs_error": 0.0}

    simulate.run_scene = run_scene
    report.run_report = lambda out, quick=False: out
    stability.run_battery = lambda out, quick=False: []
    demo.run_demo = lambda out: 0


def check(outcome: Outcome, ok_codes=(0,)) -> Outcome:
    """Raise unless the outcome is success (``ok_codes``) or one error line with exit 2."""
    if outcome.ran_user_text:
        _fail(UserTextRan, "user text ran as code", outcome)
    if outcome.hung:
        _fail(Hang, "no answer within the time limit", outcome)
    if outcome.signal is not None:
        _fail(Crash, f"killed by signal {outcome.signal}", outcome)
    if outcome.exception is not None:
        _fail(Traceback, "exception escaped main()", outcome)
    if outcome.rc == 2:
        lines = outcome.stderr.strip().splitlines()
        if len(lines) != 1 or not lines[0].startswith("lagrange2c: error: "):
            _fail(NotOneLine, "exit 2 without exactly one 'lagrange2c: error:' line", outcome)
    elif outcome.rc not in ok_codes:
        _fail(UnexpectedExitCode, f"exit code {outcome.rc}", outcome)
    return outcome


def _fail(kind, message, outcome):
    """Raise ``kind``; with L2C_FUZZ_LOG=FILE, first add the case to FILE as one JSON line:
    a long run cut short still leaves its findings (Hypothesis prints them only at the end)."""
    path = os.environ.get("L2C_FUZZ_LOG")
    if path:
        with open(path, "a") as f:
            f.write(json.dumps({"kind": kind.__name__, "message": message, "input": outcome.label,
                                **dataclasses.asdict(outcome)}, default=str) + "\n")
    raise kind(f"{message}: {outcome}")
