import contextlib
import io
import os
import sys
import traceback
import warnings
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
EXAMPLES = ROOT / "examples"


@pytest.fixture(scope="session", autouse=True)
def _cache_dir(tmp_path_factory):
    """Compile into one cache for the whole run unless the caller chose one (CI may keep
    one warm).  Under pytest-xdist every worker shares it (the parent of the workers'
    own temporary directories is the run's): a model two workers need is derived and
    compiled once, not once a worker (the cache is locked and keyed by content, so
    sharing it is safe; tests of a fresh cache make their own)."""
    if "LAGRANGE2C_CACHE_DIR" not in os.environ:
        base = tmp_path_factory.getbasetemp()
        root = (base.parent if os.environ.get("PYTEST_XDIST_WORKER") else base) / "l2c-cache"
        root.mkdir(mode=0o700, exist_ok=True)
        os.environ["LAGRANGE2C_CACHE_DIR"] = str(root)
    yield


# Pressure-entropy SPH, derived from a weighted interpolant (fixed h; add a
# [smoothing] table for adaptive h): used by the Lagrangian and the dissipation tests.
PRESSURE_ENTROPY_2D = """
name = "{name}"
dimension = 2
[lagrangian]
density = "rho*v2/2 - rho*u"
weight = "A**(1/gamma)"
[lagrangian.definitions]
u = "A**(1/gamma)*rho**(gamma - 1)/(gamma - 1)"
[parameters]
gamma = 1.6666666666666667
[particles]
fields = ["A"]
[kernel]
name = "cubic_spline"
"""
ADAPTIVE_H = '[smoothing]\nmode = "adaptive"\neta = 1.2\ntolerance = 1e-14\n'


def example(name):
    return EXAMPLES / f"{name}.toml"


def run_cli(*args, cwd=None):
    """The CLI as a child process would run it, but in this one: (exit code, stdout,
    stderr).  A child paid ~1.2 CPU-s a call for the interpreter and its imports (SymPy,
    NumPy) and derived every model again; here the worker's imports and derivations are
    shared.  What a child would do is kept: the working directory (the checkout unless
    ``cwd``), argparse's exits, an uncaught exception as a traceback and exit 1, and
    the warnings a child prints (Python's default filters) on its stderr, so a test of
    "exactly one line" still sees them.  ``run_cli_process`` crosses the real process
    boundary (the entry point's own exit status)."""
    from lagrange2c.cli import main

    out, err = io.StringIO(), io.StringIO()
    here = os.getcwd()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err), \
            warnings.catch_warnings(record=True) as caught:
        warnings.resetwarnings()
        warnings.simplefilter("default")
        for category in (DeprecationWarning, PendingDeprecationWarning, ImportWarning, ResourceWarning):
            warnings.filterwarnings("ignore", category=category)
        os.chdir(cwd or ROOT)
        try:
            code = _exit_status(main([str(a) for a in args]))
        except SystemExit as exit_:  # argparse: --help, --version, a bad option
            code = _exit_status(exit_.code)
        except Exception:  # the interpreter's answer to an uncaught exception
            traceback.print_exc()
            code = 1
        finally:
            os.chdir(here)
    for w in caught:
        err.write(warnings.formatwarning(w.message, w.category, w.filename, w.lineno, w.line))
    return code, out.getvalue(), err.getvalue()


def _exit_status(value):
    """The status ``sys.exit(value)`` gives a process (a non-integer: printed, then 1)."""
    if value is None:
        return 0
    if isinstance(value, int):
        return value
    print(value, file=sys.stderr)
    return 1


def run_cli_process(*args, cwd=None):
    """Run the CLI in a subprocess (``python -m lagrange2c.cli``): (exit code, stdout, stderr)."""
    import subprocess

    proc = subprocess.run([sys.executable, "-m", "lagrange2c.cli", *map(str, args)],
                          capture_output=True, text=True, cwd=cwd or ROOT,
                          env={**os.environ, "PYTHONPATH": str(ROOT)})
    return proc.returncode, proc.stdout, proc.stderr
