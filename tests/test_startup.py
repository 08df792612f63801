"""Start-up of `lagrange2c run`: a warm run of a built-in scene takes its model from
the model cache without SymPy, and the cache key misses on every change that could
change the model (simulate/scenemodel.py, run/modelcache.py value_key)."""

from __future__ import annotations

import dataclasses
import json
import os
import pickle
import subprocess
import sys
from pathlib import Path

import pytest

from lagrange2c.run import modelcache
from lagrange2c.simulate.scenemodel import (
    SceneModel,
    facts_from_json,
    facts_of,
    scene_key,
)
from lagrange2c.simulate.scenes import _util as U
from lagrange2c.simulate.scenes import get

ROOT = Path(__file__).resolve().parent.parent


@pytest.fixture
def cache(tmp_path, monkeypatch):
    monkeypatch.setenv("LAGRANGE2C_CACHE_DIR", str(tmp_path / "cache"))
    return tmp_path / "cache"


def _child(code, cache):
    env = {**os.environ, "LAGRANGE2C_CACHE_DIR": str(cache),
           "PYTHONPATH": os.pathsep.join([str(ROOT), os.environ.get("PYTHONPATH", "")])}
    proc = subprocess.run([sys.executable, "-c", code], cwd=ROOT, env=env, capture_output=True,
                          text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    return proc.stdout.strip().splitlines()[-1]


WARM = """
import sys
from lagrange2c.simulate.driver import scene_model
from lagrange2c.simulate.scenes import DEFAULT_SCENE, get
scene = get(DEFAULT_SCENE)
state = scene.initial(scene.default_n)
model = scene_model(scene, state)
print(model.interface.name, model.facts.layout.dimension, "sympy" in sys.modules, end=" ")
model.spec  # the control: parsing the spec imports SymPy
print("sympy" in sys.modules)
"""


def test_a_warm_run_of_the_default_scene_reaches_its_model_without_importing_sympy(cache):
    scene = get("sod")
    U.lattice_numbers.cache_clear()  # (else a sum kept in memory by an earlier test is not
    state = scene.initial(scene.default_n)  # stored in this cache, and the child needs it)
    cold = SceneModel(scene, "fixed" in state, None)
    emitted, facts = cold.emitted, cold.facts  # derived (the cache is empty) and stored
    assert cold.__dict__["_warm"] is None and "model" in cold.__dict__
    assert _child(WARM, cache) == "sod 1 False True"
    warm = SceneModel(scene, "fixed" in state, None)  # what the child read
    assert warm._warm is not None and "model" not in warm.__dict__  # nothing parsed
    assert warm.emitted.files == emitted.files and warm.emitted.cdef == emitted.cdef
    same = lambda iface: {k: v for k, v in dataclasses.asdict(iface).items()  # noqa: E731
                          if k not in ("simulation", "full")}
    assert same(warm.interface) == same(emitted.interface)
    assert warm.facts.to_json() == facts.to_json() == facts_of(cold.spec).to_json()
    assert warm.interface.simulation.heat_field == cold.spec.simulation.heat_field == "A"
    # an MPI rank is sent the equations (it emits its own C), not the closure of a view
    sent = pickle.loads(pickle.dumps(cold.interface))
    assert type(sent).__name__ == "Equations" and sent.passes == cold.equations.passes
    bare = dataclasses.replace(warm.interface, full=None, simulation=None)
    assert pickle.loads(pickle.dumps(bare)) == bare  # (nothing to derive: itself)


@pytest.mark.slow
def test_the_warm_command_line_run_imports_no_sympy_and_gives_the_cold_runs_results(tmp_path):
    code = ("import sys, json\nfrom lagrange2c.cli import main\n"
            "assert main(['run', '--t-end', '0.004', '--snapshots', '2', '--threads', '1', "
            "'--out', sys.argv[1], '--overwrite']) == 0\n"
            "print(json.dumps(['sympy' in sys.modules, "
            "json.load(open(sys.argv[1] + '/summary.json'))]))")
    env = {**os.environ, "LAGRANGE2C_CACHE_DIR": str(tmp_path / "cache")}
    runs = []
    for _ in range(2):
        proc = subprocess.run([sys.executable, "-c", code, str(tmp_path / "out")], cwd=ROOT,
                              env=env, capture_output=True, text=True, timeout=600)
        assert proc.returncode == 0, proc.stderr
        runs.append(json.loads(proc.stdout.strip().splitlines()[-1]))
    (cold_sympy, cold), (warm_sympy, warm) = runs
    assert cold_sympy and not warm_sympy
    for summary in (cold, warm):
        del summary["wall_seconds"], summary["particle_steps_per_second"]
    assert warm == cold


@pytest.mark.parametrize("name", ["sod", "dam_break", "hydrostatic", "sedov_2d", "gresho"])
def test_the_run_facts_survive_their_json_and_follow_the_spec(name):
    scene = get(name)
    walls = name == "dam_break"
    spec = SceneModel(scene, walls, None).spec
    facts = facts_of(spec)
    again = facts_from_json(json.loads(json.dumps(facts.to_json())))
    assert again is not None and again.to_json() == facts.to_json()
    assert facts.walls == walls and facts.layout.dimension == spec.dimension
    assert (facts.external == ("y",)) == (name in ("dam_break", "hydrostatic"))  # gravity
    assert facts.layout.hydro[0][1] == f"lagrange2c Lagrangian SPH ({spec.name})".encode()


@pytest.mark.parametrize("damage", [
    lambda r: r.update(name=3), lambda r: r.update(walls="no"),
    lambda r: r.update(external=["w"]), lambda r: r.update(switch_alpha_max=float("nan")),
    lambda r: r["layout"].update(dimension=4), lambda r: r["layout"].update(lower=[0.0, 1.0]),
    lambda r: r["layout"].update(periodic=[1]), lambda r: r["layout"]["hydro"].append(["x", "pickle", 1]),
    lambda r: r.pop("heat_field")])
def test_a_damaged_facts_record_is_refused(damage):
    scene = get("sod")
    record = facts_of(SceneModel(scene, False, None).spec).to_json()
    assert facts_from_json(json.loads(json.dumps(record))) is not None  # the control
    damage(record)
    assert facts_from_json(record) is None


def test_a_damaged_or_stale_entry_is_a_miss_and_is_derived_again(cache):
    scene = get("sound_wave_1d")
    key = scene_key(scene, False)
    modelcache.store_value(key, {"model key": "0" * 64,
                                 "facts": facts_of(SceneModel(scene, False, None).spec).to_json()})
    model = SceneModel(scene, False, None)
    assert model._warm is None  # it points at no model
    model.emitted  # derives and rewrites the entry
    assert SceneModel(scene, False, None)._warm is not None
    entry = cache / "models" / f"{key}.value.json"
    entry.write_text(entry.read_text().replace('"walls": false', '"walls": true'))
    assert SceneModel(scene, False, None)._warm is None  # its SHA-256 no longer matches


def test_the_scene_key_misses_on_every_change_of_what_the_model_is_made_of(monkeypatch):
    sod = get("sod")
    key = scene_key(sod, False)
    assert key == scene_key(dataclasses.replace(sod, t_end=0.1, default_n=50), False)  # the run's
    builder = sod.model
    variants = {
        "spec text": dataclasses.replace(sod, model=builder.with_parameters(gamma=1.6)),
        "kernel": dataclasses.replace(sod, model=dataclasses.replace(builder, kernel="quintic_spline")),
        "eta": dataclasses.replace(sod, model=dataclasses.replace(builder, eta=1.2)),
        "dissipation": dataclasses.replace(sod, dissipation={"viscosity": {"alpha": 1.0}}),
        "dissipation number": dataclasses.replace(sod, dissipation={
            **sod.dissipation, "conductivity": {"alpha": 0.5}}),
        "source": dataclasses.replace(sod, name="sod_copy"),
    }
    keys = {what: scene_key(s, False) for what, s in variants.items()}
    keys["walls"] = scene_key(sod, True)
    for what, patch in {"lagrange2c version": ("__version__", "9.9"),
                        "code": ("code_digest", lambda: "0" * 64),
                        "sympy version": ("_installed_version", lambda name: "0.0")}.items():
        with monkeypatch.context() as m:
            m.setattr(modelcache, *patch)
            keys[what] = scene_key(sod, False)
    assert all(k is not None for k in keys.values())
    assert len(set(keys.values()) | {key}) == len(keys) + 1, keys


def test_a_value_stored_by_another_version_is_not_read(cache, monkeypatch):
    key = modelcache.value_key("test", {"a": [1, 2.5, None, True]})
    assert modelcache.store_value(key, [1.5, 2.5])
    assert modelcache.load_value(key) == [1.5, 2.5]
    monkeypatch.setattr(modelcache, "__version__", "9.9")
    assert modelcache.load_value(key, "missing") == "missing"


def test_a_scene_file_model_or_a_replaced_stage_takes_the_parsing_path(monkeypatch):
    sod = get("sod")
    assert scene_key(dataclasses.replace(sod, model=sod.model_spec()), False) is None
    from lagrange2c import api

    monkeypatch.setattr(api, "derive", lambda spec: None, raising=False)
    assert scene_key(sod, False) is None


def test_the_cached_lattice_numbers_are_the_kernels(cache):
    # the oracle: the sums from the kernel's SymPy formula, computed here afresh
    for kernel, d, q, eta in (("cubic_spline", 2, 1.3, None), ("wendland_c4", 1, None, 1.1)):
        U.lattice_numbers.cache_clear()
        qq = U.lattice_q(kernel, d, q=q, eta=eta)
        expected = (qq, U.lattice_sum(kernel, d, qq))
        first = U.lattice_numbers(kernel, d, q=q, eta=eta)  # computed and stored
        U.lattice_numbers.cache_clear()
        assert U.lattice_numbers(kernel, d, q=q, eta=eta) == first == expected  # read back
    assert first != U.lattice_numbers("wendland_c4", 1, eta=1.2)  # another key
    key = modelcache.value_key("lattice q and sum", {"kernel": "wendland_c4", "dimension": 1,
                                                     "q": None, "eta": 1.1})
    assert modelcache.load_value(key) == list(U.lattice_numbers("wendland_c4", 1, eta=1.1))
    modelcache.store_value(key, [-1.0, "2"])  # damaged: computed again
    U.lattice_numbers.cache_clear()
    assert U.lattice_numbers("wendland_c4", 1, eta=1.1) == first


def test_the_runtimes_axes_are_the_irs():
    from lagrange2c.ir.symbols import axes
    from lagrange2c.run.runtime import _axes

    assert [_axes(d) for d in (1, 2, 3)] == [axes(d) for d in (1, 2, 3)]


def test_a_restart_of_a_scene_without_walls_keys_the_model_of_the_interrupted_run():
    import numpy as np

    from lagrange2c.simulate.driver import scene_model

    sod = get("sod")
    state = sod.initial(12)
    restart = {**state, "fixed": np.zeros(len(state["m"]), bool)}  # every snapshot has the mask
    assert scene_model(sod, restart).key == scene_model(sod, state).key
    walls = {**state, "fixed": np.arange(len(state["m"])) == 0}  # the control
    assert scene_model(sod, walls).walls and scene_model(sod, walls).key != scene_model(sod, state).key


def test_the_sympy_version_read_without_importing_it_is_the_imported_ones():
    import importlib.metadata

    import sympy

    read = modelcache._version_without_import("sympy")
    assert read == sympy.__version__ == importlib.metadata.version("sympy")
    # a key made before SymPy was imported matches one made after: the same versions
    assert modelcache._installed_version("sympy") == read
