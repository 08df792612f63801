import os
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
EXAMPLES = ROOT / "examples"


@pytest.fixture(scope="session", autouse=True)
def _cache_dir(tmp_path_factory):
    """Compile into a per-run cache unless the caller chose one (CI may keep one warm);
    under pytest-xdist, one per worker (its own temporary directory)."""
    if "LAGRANGE2C_CACHE_DIR" not in os.environ:
        os.environ["LAGRANGE2C_CACHE_DIR"] = str(tmp_path_factory.mktemp("l2c-cache"))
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
    """Run the CLI in a subprocess: (exit code, stdout, stderr)."""
    import subprocess

    proc = subprocess.run([sys.executable, "-m", "lagrange2c.cli", *map(str, args)],
                          capture_output=True, text=True, cwd=cwd or ROOT,
                          env={**os.environ, "PYTHONPATH": str(ROOT)})
    return proc.returncode, proc.stdout, proc.stderr
