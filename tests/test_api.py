"""The Python API's habits: exceptions a user catches by their built-in type, scalar m
and h, the thread default shared with the CLI, and the cache of derived models
(lagrange2c.run.modelcache) that lets a warm compile skip the derivation."""

from __future__ import annotations

import inspect
import json
import os
import subprocess
import sys

import numpy as np
import pytest
from conftest import ROOT, example

import lagrange2c
from lagrange2c import errors
from lagrange2c.api import Model
from lagrange2c.run import jit, modelcache
from lagrange2c.run.runtime import DEFAULT_THREADS

SPEC = (ROOT / "examples" / "polytrope_1d.toml").read_text()


def state(n=24):
    x = (np.arange(n) + 0.5) / n
    return x[:, None], np.zeros((n, 1)), np.full(n, 1.0 / n), np.full(n, 1.3 / n)


@pytest.fixture(scope="module")
def cache(tmp_path_factory):
    """One cache for the module: each model below compiles once."""
    old = os.environ.get("LAGRANGE2C_CACHE_DIR")
    path = tmp_path_factory.mktemp("api-cache")
    os.environ["LAGRANGE2C_CACHE_DIR"] = str(path)
    yield path
    os.environ["LAGRANGE2C_CACHE_DIR"] = old or ""


def spec_named(name):
    return SPEC.replace('name = "polytrope_1d"', f'name = "{name}"')


@pytest.fixture(scope="module")
def model(cache):
    """A model compiled (and its derivation stored) once for the module's tests."""
    model = lagrange2c.loads(spec_named("api_model"))
    model.compiled  # noqa: B018
    return model


# ---------------------------------------------------------------- exceptions
@pytest.mark.parametrize("cls, builtin", [
    (errors.SpecError, ValueError), (errors.NotSupportedError, ValueError),
    (errors.StateError, ValueError), (errors.CompileError, RuntimeError),
    (errors.EvaluationError, RuntimeError), (errors.OutputError, OSError),
    (errors.SpecFileNotFoundError, FileNotFoundError),
    (errors.StateFileNotFoundError, FileNotFoundError), (jit.CacheError, OSError)])
def test_every_error_type_is_also_the_builtin_a_user_catches(cls, builtin):
    assert issubclass(cls, errors.Lagrange2cError) and issubclass(cls, builtin)
    assert not issubclass(errors.SpecError, OSError)  # negative control: not everything


def test_a_malformed_spec_is_caught_as_value_error_with_its_one_line():
    with pytest.raises(ValueError, match=r"<t>: \[lagrangian\] density: .*foo") as info:
        lagrange2c.loads(SPEC.replace('"rho*v2/2 - rho*u"', '"rho*v2/2 - foo"'), source="<t>")
    assert isinstance(info.value, errors.SpecError) and "\n" not in str(info.value)


def test_a_missing_spec_file_is_a_file_not_found_error_and_still_a_spec_error(tmp_path):
    with pytest.raises(FileNotFoundError, match="no such file") as info:
        lagrange2c.load(tmp_path / "absent.toml")
    assert isinstance(info.value, errors.SpecError)
    assert info.value.file == str(tmp_path / "absent.toml")
    with pytest.raises(errors.SpecError) as other:  # a directory: not "not found"
        lagrange2c.load(tmp_path)
    assert not isinstance(other.value, FileNotFoundError)


def test_a_missing_state_file_is_a_file_not_found_error(tmp_path):
    from lagrange2c.run.statefile import load_state_file

    with pytest.raises(FileNotFoundError) as info:
        load_state_file(tmp_path / "absent.npz", None)
    assert isinstance(info.value, errors.StateError)


def test_a_bad_state_and_an_unwritable_output_are_value_and_os_errors(model, tmp_path):
    x, v, m, h = state()
    with pytest.raises(ValueError, match="'h': must be positive"):
        model.evaluate(x, v, m, -h)
    (tmp_path / "file").write_text("")
    with pytest.raises(OSError, match="not a directory"):
        model.write_c(tmp_path / "file" / "sub")


# ---------------------------------------------------------------- scalars and threads
def test_scalar_m_and_h_give_the_same_bits_as_full_arrays(model):
    x, v, m, h = state()
    full = model.evaluate(x, v, m, h)
    for mm, hh in ((m[0], h), (m, h[0]), (float(m[0]), float(h[0])), (np.float64(m[0]), h)):
        got = model.evaluate(x, v, mm, hh)
        for key in ("rho", "a", "pressure"):
            np.testing.assert_array_equal(got[key], full[key])
    with pytest.raises(errors.StateError, match=r"'m': expected shape \(24,\)"):
        model.evaluate(x, v, m[:3], h)  # a short array is not broadcast
    with pytest.raises(errors.StateError, match="'x'"):
        model.evaluate(0.5, v, m, h)  # nor are positions
    with pytest.raises(errors.StateError, match="'m': must be positive"):
        model.evaluate(x, v, -1.0, h)


def test_the_api_evaluate_defaults_to_the_cli_thread_count():
    from lagrange2c.cli import _threads, parser

    assert inspect.signature(Model.evaluate).parameters["threads"].default == DEFAULT_THREADS
    assert _threads(parser().parse_args(["run"])) == DEFAULT_THREADS


# ---------------------------------------------------------------- the model cache
def entry_of(model):
    key = modelcache.key_of(model.spec)
    entry = jit.cache_dir() / "models" / f"{key}.json"
    return entry, entry.with_name(entry.name + ".sha256")


def test_a_second_model_of_the_same_spec_compiles_without_deriving(model):
    first = model
    x, v, m, h = state()
    want = first.evaluate(x, v, m, h)
    assert "derivation" in first.__dict__  # derived once, and stored
    entry, sidecar = entry_of(first)
    assert jit.verified(entry, sidecar)
    second = lagrange2c.loads(spec_named("api_model"))
    got = second.evaluate(x, v, m, h)
    assert "derivation" not in second.__dict__ and "source" not in second.__dict__
    # the same module: the cached C is the derived C, file order included
    assert second.compiled.library.module_name == first.compiled.library.module_name
    assert second.compiled.library.was_cached
    for key in ("rho", "a", "pressure", "energy"):
        np.testing.assert_array_equal(got[key], want[key])
    iface, eqs = second.compiled.equations, first.equations
    assert [(a.name, a.role) for a in iface.arrays] == [(a.name, a.role) for a in eqs.arrays]
    assert "derivation" not in second.__dict__
    # what the interface does not hold is the full derivation, computed on demand
    assert [p.name for p in iface.passes] == [p.name for p in eqs.passes]


def test_a_changed_spec_is_a_different_entry(cache):
    a = lagrange2c.loads(spec_named("api_key"))
    b = lagrange2c.loads(spec_named("api_key").replace("gamma = 1.4", "gamma = 1.5"))
    assert modelcache.key_of(a.spec) != modelcache.key_of(b.spec)
    assert modelcache.key_of(a.spec) == modelcache.key_of(lagrange2c.loads(spec_named("api_key")).spec)


def _tamper_text(entry, sidecar):
    data = entry.read_bytes().replace(b"l2c_", b"l2c_x", 1)
    entry.write_bytes(data)  # the sidecar no longer matches


def _tamper_consistently(field, value):
    def tamper(entry, sidecar):
        record = json.loads(entry.read_bytes())
        target = record["interface"] if field in record["interface"] else record
        target[field] = value
        data = json.dumps(record).encode()
        entry.write_bytes(data)
        jit.write_sidecar(sidecar, data, entry.name)  # as if by someone who can write it
    return tamper


@pytest.mark.parametrize("tamper", [
    _tamper_text, lambda e, s: s.unlink(), lambda e, s: e.write_bytes(b"{not json"),
    _tamper_consistently("key", "0" * 64), _tamper_consistently("sympy", "0.0"),
    _tamper_consistently("files", [["../evil.c", "int x;"]]),
    _tamper_consistently("arrays", [["rho", "bogus_role", ""]]),
    _tamper_consistently("dimension", 7), _tamper_consistently("pickle", "cos\nsystem\n"),
    lambda e, s: (e.unlink(), e.mkdir(), (e / "x").write_text("")),
    lambda e, s: (e.unlink(), e.symlink_to(s)),
], ids=["edited", "no-sidecar", "not-json", "other-key", "other-sympy", "path-in-name",
        "bad-role", "bad-dimension", "extra-field-is-harmless", "a-directory", "a-symlink"])
def test_a_tampered_entry_is_derived_again_and_healed(cache, tamper, request):
    name = "api_tamper"
    lagrange2c.loads(spec_named(name)).emitted  # noqa: B018  (stored)
    model = lagrange2c.loads(spec_named(name))
    entry, sidecar = entry_of(model)
    assert jit.verified(entry, sidecar)
    tamper(entry, sidecar)
    emitted = model.emitted
    harmless = request.node.callspec.id == "extra-field-is-harmless"
    assert ("derivation" in model.__dict__) != harmless  # a miss derives; a hit does not
    assert emitted.files[f"{name}.c"] == lagrange2c.loads(spec_named(name)).source.source
    assert jit.verified(entry, sidecar) and not entry.is_symlink()  # rewritten, or as it was


def _stages_imported(spec_text, attribute):
    code = ("import sys, lagrange2c\n"
            f"getattr(lagrange2c.loads({spec_text!r}), {attribute!r})\n"
            "print(sorted(k for k in sys.modules if k.startswith(('lagrange2c.derive', "
            "'lagrange2c.optimise', 'lagrange2c.emit'))))\n")
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    return subprocess.run([sys.executable, "-c", code], env=env, capture_output=True,
                          text=True, check=True).stdout.strip()


def test_a_warm_process_compiles_without_importing_the_derivation_or_the_emitter(model):
    assert _stages_imported(spec_named("api_model"), "compiled") == "[]"
    # the control: a spec not in the cache imports them (derived, not compiled here)
    assert "lagrange2c.derive.variation" in _stages_imported(spec_named("api_other"), "emitted")


def test_clearing_the_cache_removes_the_derived_models_too(tmp_path, monkeypatch):
    monkeypatch.setenv("LAGRANGE2C_CACHE_DIR", str(tmp_path / "c"))
    model = lagrange2c.load(example("polytrope_1d"))
    model.emitted  # noqa: B018
    assert list((tmp_path / "c" / "models").glob("*.json"))
    jit.clear_cache()
    assert not (tmp_path / "c" / "models").exists()


def test_a_replaced_derivation_stage_is_used_and_bypasses_the_cache(model, monkeypatch):
    import lagrange2c.api as api

    calls = []
    original = api.derive  # (imported on first use)

    def derive(spec):
        calls.append(spec.name)
        return original(spec)
    monkeypatch.setattr(api, "derive", derive)
    again = lagrange2c.loads(spec_named("api_model"))  # in the cache, but not for this derive
    again.emitted  # noqa: B018
    assert calls == ["api_model"]
    monkeypatch.undo()
    assert api.derive is original and api._stages_are_original()
    fresh = lagrange2c.loads(spec_named("api_model"))
    fresh.emitted  # noqa: B018
    assert "derivation" not in fresh.__dict__  # the cache is used again
