"""Traps of the embedded C: degenerate states, host neighbour lists, the clock,
the ABI, threads.  Each returns an error code or a clamp, never a hang or a crash."""

import re
import subprocess
import sys

import numpy as np
import pytest
from conftest import ROOT, example

from lagrange2c.api import load
from lagrange2c.errors import EvaluationError, StateError
from lagrange2c.run.runtime import particle_state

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


def _csr(x, radius):
    d = np.sqrt(((x[:, None, :] - x[None, :, :]) ** 2).sum(-1))
    return [list(np.flatnonzero(row < radius)) for row in d]


def _flat(rows):
    return (np.concatenate([[0], np.cumsum([len(r) for r in rows])]),
            np.array([j for r in rows for j in r], dtype=np.uintp))


@pytest.mark.parametrize("spoil", ["drop_self", "duplicate", "unsorted"])
def test_a_malformed_host_neighbour_row_is_an_error_code_naming_the_particle(spoil):
    model = load(example("polytrope_2d")).compiled
    n, rng = 30, np.random.default_rng(2)
    x, h = rng.random((n, 2)), np.full(n, 0.2)
    rows = _csr(x, 2.0 * 0.2 * 1.01)
    model.evaluate(x, np.zeros((n, 2)), np.full(n, 1.0 / n), h, neighbours=_flat(rows))  # as given: fine
    row = rows[5]
    if spoil == "drop_self":
        row.remove(5)
    elif spoil == "duplicate":
        row.append(row[-1])
    else:
        row.reverse()
    with pytest.raises(EvaluationError, match=r"neighbour lists are malformed .*\(particle 5,"):
        model.evaluate(x, np.zeros((n, 2)), np.full(n, 1.0 / n), h, neighbours=_flat(rows))


def _simulated(name, adaptive=False):
    import dataclasses

    from lagrange2c.api import Model, loads
    from lagrange2c.ir.model import Simulation
    text = example(name).read_text()
    if adaptive:
        text = (text.replace(f'"{name}"', f'"{name}_adaptive"')
                .replace('mode = "fixed"', 'mode = "adaptive"\neta = 1.2'))
    return Model(dataclasses.replace(loads(text).spec, simulation=Simulation()))


def _blob_integrator(model, n=40, expansion=0.0):
    from lagrange2c.run.runtime import Integrator
    x = np.linspace(-0.5, 0.5, n)[:, None]
    cols = particle_state(model.equations, x, expansion * x, np.full(n, 1.0 / n),
                          np.full(n, 2.0 / n))
    integ = Integrator(model.compiled, cols)
    integ.keep_cell_order = False
    return integ


def test_after_advance_stops_on_max_steps_the_energy_outputs_are_current():
    model = _simulated("polytrope_1d")
    integ = _blob_integrator(model)
    integ.advance(10.0, max_steps=3)
    assert integ.steps == 3 and integ.t < 10.0
    s = integ.state()
    fresh = model.compiled.evaluate(s["x"], s["v"], s["m"], s["h"])
    for key in ("energy", "drho_dt"):
        np.testing.assert_allclose(s[key], fresh[key], rtol=1e-13, atol=1e-15, err_msg=key)


def test_in_a_free_expansion_the_step_grows_at_most_twofold_and_stays_below_dt_max():
    """Adaptive h, v = 100 x: the criterion alone grew 1e4 times per step (1e21 after 15)."""
    model = _simulated("polytrope_1d", adaptive=True)
    integ = _blob_integrator(model, n=20, expansion=100.0)
    steps = []
    for _ in range(15):
        integ.advance(1e30, max_steps=1)
        steps.append(integ.clock.dt)
    ratios = np.array(steps[1:]) / np.array(steps[:-1])
    assert ratios.max() <= 2.0 * (1 + 1e-12), ratios
    capped = _blob_integrator(model, n=20, expansion=100.0)
    capped.clock.dt_max = 0.05
    capped.advance(1e30, max_steps=15)
    assert capped.clock.dt <= 0.05 and capped.clock.dt_estimate <= 0.05


def test_advance_declares_the_arrays_it_writes_as_not_const():
    src = _simulated("polytrope_2d").source
    for a in ("x", "y", "vx", "vy"):
        assert re.search(rf"\n    double \*{a}; /\* input", src.header), a
    assert "(double *)p->" not in src.source
    assert "const double *m;" in src.header  # (what advance only reads stays const)


def _cc(*args, cwd):
    return subprocess.run(["gcc", "-std=c99", "-Wall", "-Wextra", "-Werror", *map(str, args)],
                          capture_output=True, text=True, cwd=cwd)


HOST = """
#include <stdio.h>
#include "polytrope_2d.h"
int main(void)
{
    int ok = POLYTROPE_2D_ABI_CHECK();
    int other = polytrope_2d_check_abi(POLYTROPE_2D_ABI_VERSION, "x:input", sizeof(polytrope_2d_particles),
                                       sizeof(polytrope_2d_options), 0);
    int old = polytrope_2d_check_abi(2, POLYTROPE_2D_FIELDS, sizeof(polytrope_2d_particles),
                                     sizeof(polytrope_2d_options), 0);
    printf("%d %d %d %d\\n", ok, other, old, POLYTROPE_2D_HAS_ADVANCE);
    return 0;
}
"""


def test_a_host_can_check_the_abi_and_the_field_list_at_run_time(tmp_path):
    golden = ROOT / "generated" / "polytrope_2d"
    (tmp_path / "host.c").write_text(HOST)
    proc = _cc("host.c", golden / "polytrope_2d.c", f"-I{golden}", f"-I{golden.parent}", "-o", "host", "-lm", cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr[-2000:]
    out = subprocess.run(["./host"], capture_output=True, text=True, cwd=tmp_path).stdout.split()
    assert out == ["0", "12", "12", "0"]


def test_building_with_fast_math_stops_with_one_clear_error_unless_allowed(tmp_path):
    golden = ROOT / "generated" / "polytrope_2d"
    refused = _cc("-ffast-math", "-c", golden / "polytrope_2d.c", f"-I{golden}", f"-I{golden.parent}", cwd=tmp_path)
    assert refused.returncode != 0 and "-ffast-math" in refused.stderr
    allowed = _cc("-ffast-math", "-DPOLYTROPE_2D_ALLOW_FAST_MATH", "-c", golden / "polytrope_2d.c",
                  f"-I{golden}", f"-I{golden.parent}", cwd=tmp_path)
    assert allowed.returncode == 0, allowed.stderr[-2000:]


@pytest.mark.skipif(not __import__("shutil").which("g++"), reason="no C++ compiler")
def test_the_c_of_a_model_with_the_integrator_compiles_as_c99_and_as_cpp(tmp_path):
    src = _simulated("adaptive_polytrope_3d").source
    for name, text in src.files().items():
        (tmp_path / name).write_text(text)
    proc = subprocess.run(["g++", "-x", "c++", "-std=c++11", "-Wall", "-Wextra", "-Werror", "-fopenmp",
                           "-fsyntax-only", f"{src.name}.c"], capture_output=True, text=True, cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr[-3000:]
    as_c = _cc("-pedantic", "-fopenmp", "-fsyntax-only", f"{src.name}.c", cwd=tmp_path)
    assert as_c.returncode == 0, as_c.stderr[-3000:]


THREADS = """
import sys, numpy as np
from lagrange2c.api import load
from lagrange2c.verify.check import random_state
model = load(sys.argv[1])
st = random_state(model.spec, 200, seed=4)
one = model.compiled.evaluate(st["x"], st["v"], st["m"], st["h"], threads=1)
for t in (100000, 3000000000, 0, -7):
    out = model.compiled.evaluate(st["x"], st["v"], st["m"], st["h"], threads=t)
    assert np.allclose(out["a"], one["a"], rtol=1e-12, atol=1e-12 * np.abs(one["a"]).max()), t
print("ok")
"""


def test_a_thread_count_beyond_the_machine_zero_or_negative_is_clamped_not_a_crash():
    spec = example("self_gravitating_blob_3d")  # (a pair-once pass: a sum copy per thread)
    load(spec).compile()
    proc = subprocess.run([sys.executable, "-c", THREADS, str(spec)], capture_output=True,
                          text=True, timeout=120, cwd=ROOT)
    assert proc.returncode == 0 and "ok" in proc.stdout, proc.stderr[-2000:]


def test_host_lists_built_from_the_unconverged_h_are_an_error_code_when_their_reach_is_given():
    """Before: lists from the initial h of an adaptive model gave results ~1 % off, code 0."""
    model = load(example("adaptive_polytrope_3d"))
    support = float(model.spec.kernel.support)
    n, rng = 300, np.random.default_rng(6)
    x = rng.random((n, 3))
    state = (x, np.zeros((n, 3)), np.full(n, 1.0 / n), np.full(n, 0.1))
    cell = model.compiled.evaluate(*state)
    short = 0.9 * support * cell["h"].max()  # as if built from a smaller guess of h
    with pytest.raises(EvaluationError, match="beyond the neighbour lists' reach"):
        model.compiled.evaluate(*state, neighbours=_flat(_csr(x, short)) + (short,))
    reach = 1.01 * support * cell["h"].max()
    host = model.compiled.evaluate(*state, neighbours=_flat(_csr(x, reach)) + (reach,))
    np.testing.assert_allclose(host["rho"], cell["rho"], rtol=1e-10)
