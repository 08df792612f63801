"""Traps of the embedded C: degenerate states, host neighbour lists, the clock,
the ABI, threads.  Each returns an error code or a clamp, never a hang or a crash."""

import subprocess
import sys

import numpy as np
import pytest

from conftest import ROOT, example
from lagrange2c.api import load
from lagrange2c.errors import EvaluationError, StateError
from lagrange2c.runtime import particle_state

# The C is called with columns that skip the Python checks (as an embedding host would).
DEGENERATE = """
import sys, numpy as np
from lagrange2c.api import load
from lagrange2c.errors import EvaluationError
model = load(sys.argv[1]).compile()
eqs = model.equations
n, d = 50, eqs.dimension
rng = np.random.default_rng(0)
x = rng.random((n, d)); h = np.full(n, 0.1)
case = sys.argv[2]
if case == "subnormal": h[:] = 1e-320
if case == "one_tiny": h[7] = 5e-324
if case == "overflow": x[0] = 1.7e308; x[1] = -1.7e308
if case == "far": x *= 1e200; h[:] = 1e-200
cols = {a: np.ascontiguousarray(x[:, k]) for k, a in enumerate("xyz"[:d])}
cols.update({"v" + a: np.zeros(n) for a in "xyz"[:d]})
cols.update(m=np.full(n, 1.0 / n), h=h)
try:
    model.evaluate_columns(cols)
    print("ok")
except EvaluationError as e:
    print("error:", e)
"""


@pytest.mark.parametrize("spec,case", [("polytrope_2d", "subnormal"), ("polytrope_2d", "one_tiny"),
                                       ("polytrope_2d", "overflow"),
                                       ("adaptive_polytrope_3d", "far"),
                                       ("adaptive_polytrope_3d", "one_tiny")])
def test_a_degenerate_state_returns_from_the_cell_list_instead_of_hanging(spec, case):
    load(example(spec)).compile()  # (compiled here: the subprocess only loads it)
    proc = subprocess.run([sys.executable, "-c", DEGENERATE, str(example(spec)), case],
                          capture_output=True, text=True, timeout=60, cwd=ROOT)
    assert proc.returncode == 0, proc.stderr[-2000:]
    if case == "overflow":
        assert "extent is not finite" in proc.stdout


@pytest.mark.parametrize("change,message", [
    (lambda x, h: h.__setitem__(3, 1e-320), "subnormal"),
    (lambda x, h: x.__setitem__((0, 0), 1.7e308) or x.__setitem__((1, 0), -1.7e308), "span"),
    (lambda x, h: (x.__imul__(1e200), h.__imul__(1e-201)), "span"),
])
def test_python_refuses_a_state_the_cell_list_cannot_grid_with_one_line(change, message):
    eqs = load(example("polytrope_2d")).equations
    n = 20
    x, h = np.random.default_rng(1).random((n, 2)), np.full(n, 0.1)
    change(x, h)
    with pytest.raises(StateError, match=message) as e:
        particle_state(eqs, x, np.zeros((n, 2)), np.full(n, 0.05), h)
    assert "\n" not in str(e.value)
