"""[codegen] pair_loop = "once": symmetric passes visit each pair once and add to both
particles.  Checked against the default gather loop (an independent loop over the
same derived sums), for conservation, thread counts and host neighbour lists; and
the finite-result check that the passes now accumulate as they go."""

import numpy as np
import pytest
from conftest import example

from lagrange2c.api import load, loads
from lagrange2c.errors import EvaluationError, SpecError
from lagrange2c.verify.check import random_state

PERIODIC_2D = """
[box]
lower = [0.0, 0.0]
size = [1.0, 1.0]
periodic = [true, true]
"""


def _once(text):
    assert "[codegen]" not in text
    return text + '\n[codegen]\npair_loop = "once"\n'


def _models(name, extra=""):
    text = example(name).read_text() + extra
    return loads(text, source=f"{name}.toml"), loads(_once(text), source=f"{name}.toml")


def _evaluate(model, st, **kw):
    return model.compiled.evaluate(st["x"], st["v"], st["m"], st["h"], fields=st["fields"] or None,
                                   h_tolerance=1e-14, **kw)


@pytest.mark.parametrize("name,extra", [("polytrope_1d", ""), ("polytrope_2d", ""),
                                        ("polytrope_2d", PERIODIC_2D),
                                        pytest.param("adaptive_polytrope_3d", "", marks=pytest.mark.slow),  # (~8 s; blob_3d stays)
                                        ("self_gravitating_blob_3d", "")])
def test_pair_once_matches_the_gather_loop(name, extra):
    gather, once = _models(name, extra)
    assert "_force_pass_once(" in once.source.source  # the option really changed the loop
    # a fixed-h density pass visits pairs once too (with its j = i term); an adaptive one
    # iterates per particle and keeps the gather loop
    assert ("_density_pass_once(" in once.source.source) == (not once.equations.adaptive)
    assert "_once(" not in gather.source.source
    st = random_state(gather.spec, 400, seed=5)
    ref = _evaluate(gather, st)
    for threads in (1, 2):
        got = _evaluate(once, st, threads=threads)
        for key in ("rho", "a", "drho_dt", "h", "energy"):
            scale = np.abs(ref[key]).max()
            assert np.abs(got[key] - ref[key]).max() <= 1e-13 * scale, (key, threads)


def test_pair_once_conserves_momentum_and_repeats_exactly():
    _, once = _models("polytrope_3d")
    st = random_state(once.spec, 600, seed=2)
    out = _evaluate(once, st, threads=2)
    force = st["m"][:, None] * out["a"]
    assert np.abs(force.sum(0)).max() <= 1e-14 * np.abs(force).sum()
    again = _evaluate(once, st, threads=2)
    assert np.array_equal(again["a"], out["a"])  # same thread count: the same sums


def test_pair_once_with_host_lists_uses_the_gather_variant():
    gather, once = _models("polytrope_2d")
    st = random_state(once.spec, 300, seed=4)
    x = st["x"]
    reach = 1.01 * float(once.spec.kernel.support) * st["h"].max()
    d = np.sqrt(((x[:, None, :] - x[None, :, :]) ** 2).sum(-1))
    rows = [np.flatnonzero(row < reach) for row in d]
    offsets = np.concatenate([[0], np.cumsum([len(r) for r in rows])])
    host = _evaluate(once, st, neighbours=(offsets, np.concatenate(rows)))
    cell = _evaluate(gather, st)
    assert np.abs(host["a"] - cell["a"]).max() <= 1e-12 * np.abs(cell["a"]).max()


def test_unknown_pair_loop_is_a_spec_error():
    text = example("polytrope_2d").read_text() + '\n[codegen]\npair_loop = "twice"\n'
    with pytest.raises(SpecError, match=r"\[codegen\] pair_loop.*'gather', 'once'"):
        loads(text, source="p.toml")


def test_a_non_finite_result_is_found_and_named():
    # log(rho - 0.9) is NaN where rho < 0.9: at the open edges of the lattice only
    text = example("polytrope_2d").read_text().replace(
        'u = "K*rho**(gamma - 1)/(gamma - 1)"', 'u = "K*log(rho - 9/10)"')
    assert "log(rho" in text
    model = loads(text, source="log.toml")
    st = random_state(model.spec, 400, seed=1, spread=0.0)
    st["m"][:] = 1.0 / 400
    rho = load(example("polytrope_2d")).evaluate(st["x"], st["v"], st["m"], st["h"])["rho"]
    assert rho.min() < 0.9 < rho.max()  # some particles fail, others do not
    with pytest.raises(EvaluationError, match=r"not finite.*particle (\d+)") as err:
        model.evaluate(st["x"], st["v"], st["m"], st["h"])
    named = int(err.value.args[0].split("particle ")[1].split()[0].rstrip(",)"))
    assert rho[named] < 0.9


def test_pair_once_runs_a_scene_with_dissipation_like_the_gather_loop():
    import dataclasses

    from lagrange2c.simulate.driver import run_scene
    from lagrange2c.simulate.scenes import SCENES

    sod = SCENES["sod"]
    once = dataclasses.replace(sod, model=dataclasses.replace(sod.model, pair_loop="once"))
    kw = dict(n=100, threads=2, write_files=False, t_end=0.3 * sod.t_end)
    a, b = run_scene(sod, **kw), run_scene(once, **kw)
    assert a["steps"] == b["steps"] > 10
    for key, err in a["errors"].items():
        assert abs(b["errors"][key] - err) <= 1e-9 * err, key
    assert abs(b["energy_rel_error"] - a["energy_rel_error"]) <= 1e-9
