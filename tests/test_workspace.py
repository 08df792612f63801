"""NAME_workspace: an evaluation's scratch memory kept between calls.

The buffers are reused, so their old contents must never leak into a result: every
path (cells, copies in cell order, work arrays, pair-once sums, the h solve, one
stage at a time, host neighbour lists) is compared bit for bit with a call that
allocates its own memory, while the number of particles grows and shrinks."""

import sys

import numpy as np
import pytest
from conftest import example

from lagrange2c.api import load, loads
from lagrange2c.run.runtime import Integrator, particle_state
from lagrange2c.verify.check import random_state

ONCE = '\n[codegen]\npair_loop = "once"\n'


def _cols(model, n, seed):
    st = random_state(model.spec, n, seed=seed)
    return particle_state(model.equations, st["x"], st["v"], st["m"], st["h"], st["fields"] or None)


@pytest.mark.parametrize("name,extra", [("polytrope_1d", ""), ("polytrope_2d", ONCE),
                                        ("adaptive_polytrope_3d", ""),
                                        ("self_gravitating_blob_3d", ONCE)])
def test_a_reused_workspace_gives_the_results_of_a_fresh_one(name, extra):
    model = loads(example(name).read_text() + extra, source=f"{name}.toml")
    c = model.compiled
    ws = c.new_workspace()
    for n, seed, threads in [(200, 1, 1), (900, 2, 2), (150, 3, 2), (900, 4, 1)]:
        cols = _cols(model, n, seed)
        fresh = c.evaluate_columns(cols, threads=threads, workspace=None)
        reused = c.evaluate_columns(cols, threads=threads, workspace=ws)
        per_thread = c.evaluate_columns(cols, threads=threads)  # the default: this thread's
        for k in fresh:
            np.testing.assert_array_equal(reused[k], fresh[k], err_msg=f"{k}, n = {n}")
            np.testing.assert_array_equal(per_thread[k], fresh[k], err_msg=f"{k}, n = {n}")


def test_stages_and_host_lists_with_a_workspace():
    model = load(example("adaptive_polytrope_3d"))
    c = model.compiled
    ws = c.new_workspace()
    cols = _cols(model, 400, 5)
    whole = c.evaluate_columns(cols, h_tolerance=1e-14, workspace=None)

    def close(got, key):  # (the force stage's cells follow the converged h: sums in another order)
        np.testing.assert_allclose(got, whole[key], rtol=1e-12, atol=1e-12 * np.abs(whole[key]).max(),
                                   err_msg=key)
    outs = c.evaluate_columns(cols, h_tolerance=1e-14, stage="density", workspace=ws)
    outs = c.evaluate_columns(cols, h_tolerance=1e-14, stage="forces", outputs=outs, workspace=ws)
    for k in whole:
        close(outs[k], k)
    n = len(cols["m"])
    everyone = (np.arange(n + 1) * n, np.tile(np.arange(n), n))  # all pairs as candidates
    listed = c.evaluate_columns(cols, h_tolerance=1e-14, neighbours=everyone, workspace=ws)
    again = c.evaluate_columns(cols, h_tolerance=1e-14, workspace=ws)  # cells after a call without
    for k in whole:
        close(listed[k], k)
        np.testing.assert_array_equal(again[k], whole[k], err_msg=k)

@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="minor page faults: Linux getrusage")
def test_repeated_evaluations_do_not_fault_their_memory_in_again():
    import resource

    model = load(example("polytrope_1d"))
    c = model.compiled
    cols = _cols(model, 20000, 6)
    outs = {k: np.empty_like(v) for k, v in c.evaluate_columns(cols).items()}

    def faults_per_call(workspace):
        c.evaluate_columns(cols, outputs=outs, workspace=workspace)
        before = resource.getrusage(resource.RUSAGE_SELF).ru_minflt
        for _ in range(5):
            c.evaluate_columns(cols, outputs=outs, workspace=workspace)
        return (resource.getrusage(resource.RUSAGE_SELF).ru_minflt - before) / 5

    # 20000 particles: ~16 scratch arrays of 160 kB, i.e. ~600 pages if allocated anew
    assert faults_per_call("thread") < 50


def test_integrator_with_its_workspace_matches_steps_without():
    from lagrange2c.simulate.driver import scene_model
    from lagrange2c.simulate.scenes import get

    scene = get("sod_classic")  # (no switch: the state needs no alpha)
    state = scene.initial(100)
    model = scene_model(scene, state)
    cols = particle_state(model.equations, state["x"], state["v"], state["m"], state["h"],
                          {k: v for k, v in state.items() if k not in ("x", "v", "m", "h")})
    a = Integrator(model.compiled, cols)
    a.advance(0.02)
    b = Integrator(model.compiled, cols)
    b.opt.workspace = model.compiled.ffi.NULL  # advance then keeps one of its own per call
    b.advance(0.02)
    assert a.steps == b.steps > 5
    sa, sb = a.state(), b.state()
    for k in ("x", "v", "a", "rho"):
        np.testing.assert_array_equal(sa[k], sb[k], err_msg=k)
