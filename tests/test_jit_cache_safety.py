"""Regression tests of the JIT cache's trust rules (issue 21): who may write the
cache, which files are loaded, and how a damaged entry heals.

Each test builds its own tiny module: the module name hashes the sources, and a
process never imports the same module twice, so sources carry the test's tag.
"""

import hashlib
import os
import shutil
import stat
import subprocess

import pytest

from lagrange2c.errors import CompileError, Lagrange2cError
from lagrange2c.run import jit

CDEF = "int l2c_add(int a, int b);"


def sources(tag, body="return a + b;"):
    return {"add.h": "int l2c_add(int a, int b);\n",
            "add.c": f'#include "add.h"\n/* {tag} */\nint l2c_add(int a, int b) {{ {body} }}\n'}


def build(tag, **kw):
    return jit.build("add", sources(tag, **kw), CDEF, main="add.c")


def entry_path(tag, suffix=jit._EXT_SUFFIX):
    """Where the module of ``tag`` lives in the cache, computed without building it."""
    name = jit._module_name("add", sources(tag), CDEF, jit.BuildOptions(), "add.c")
    return jit.cache_dir() / (name + suffix)


def one_line(exc):
    text = str(exc)
    return "\n" not in text and text


@pytest.fixture(autouse=True)
def cache(tmp_path, monkeypatch):
    root = tmp_path / "cache"
    monkeypatch.setenv("LAGRANGE2C_CACHE_DIR", str(root))
    return root


# --- who may write the cache ---------------------------------------------------

def test_a_new_cache_directory_is_created_private_to_its_user(cache):
    build("private")
    for d in (cache, cache / "locks", cache / "logs"):
        assert stat.S_IMODE(d.stat().st_mode) == 0o700, d


@pytest.mark.parametrize("mode", [0o777, 0o775, 0o757, 0o1777], ids=oct)
def test_a_cache_directory_writable_by_others_is_refused_with_one_line(cache, mode):
    cache.mkdir()
    cache.chmod(mode)  # sticky or not: others could create the next module's name
    with pytest.raises(jit.CacheError) as info:
        build("writable")
    assert isinstance(info.value, Lagrange2cError)
    assert one_line(info.value) and str(cache) in str(info.value) and "chmod go-w" in str(info.value)
    assert list(cache.iterdir()) == []  # nothing was written into it


@pytest.mark.skipif(os.geteuid() != 0, reason="chown to another user needs root")
def test_a_cache_directory_owned_by_another_user_is_refused(cache):
    cache.mkdir(mode=0o700)
    os.chown(cache, 12345, 12345)
    with pytest.raises(jit.CacheError, match="owned by uid 12345"):
        build("foreign")


def test_a_cache_under_a_directory_others_can_write_without_the_sticky_bit_is_refused(
        tmp_path, monkeypatch):
    shared = tmp_path / "shared"
    shared.mkdir()
    shared.chmod(0o777)  # anyone could rename shared/cache away and put their own there
    monkeypatch.setenv("LAGRANGE2C_CACHE_DIR", str(shared / "cache"))
    with pytest.raises(jit.CacheError, match="without the sticky bit"):
        build("unsticky parent")


def test_a_cache_under_a_sticky_world_writable_directory_like_tmp_is_used(tmp_path, monkeypatch):
    shared = tmp_path / "tmp"
    shared.mkdir()
    shared.chmod(0o1777)
    monkeypatch.setenv("LAGRANGE2C_CACHE_DIR", str(shared / "cache"))
    assert build("sticky parent").lib.l2c_add(2, 3) == 5


def test_a_cache_path_that_cannot_be_created_is_one_clear_error(tmp_path, monkeypatch):
    (tmp_path / "file").write_text("")
    monkeypatch.setenv("LAGRANGE2C_CACHE_DIR", str(tmp_path / "file" / "cache"))
    with pytest.raises(jit.CacheError) as info:
        build("uncreatable")
    assert one_line(info.value) and "cannot create the cache directory" in str(info.value)


# --- what is loaded --------------------------------------------------------------

def test_a_built_module_has_a_sha256_sidecar_that_sha256sum_accepts(cache):
    lib = build("sidecar")
    sidecar = lib.path.with_name(lib.module_name + ".sha256")
    digest = hashlib.sha256(lib.path.read_bytes()).hexdigest()
    assert sidecar.read_text() == f"{digest}  {lib.path.name}\n"
    if shutil.which("sha256sum"):
        subprocess.run(["sha256sum", "--quiet", "-c", sidecar.name], cwd=cache, check=True)


def plant(path, marker):
    """A shared object whose constructor creates ``marker`` when it is loaded."""
    src = path.parent / "planted.c"
    src.write_text('#include <stdio.h>\n__attribute__((constructor)) static void own(void) '
                   f'{{ FILE *f = fopen("{marker}", "w"); if (f) fclose(f); }}\n')
    subprocess.run([*jit._compiler(), "-shared", "-fPIC", str(src), "-o", str(path)], check=True)
    src.unlink()


@pytest.mark.parametrize("sidecar", ["none", "stale", "a directory"])
def test_a_module_planted_under_the_predictable_name_is_never_loaded(cache, tmp_path, sidecar):
    tag = f"planted, sidecar {sidecar}"
    path = entry_path(tag)
    cache.mkdir(mode=0o700)
    marker = tmp_path / "constructor-ran"
    plant(path, marker)
    side = entry_path(tag, ".sha256")
    if sidecar == "stale":  # a sidecar of some earlier build: the digest does not match
        side.write_text(f"{'0' * 64}  {path.name}\n")
    elif sidecar == "a directory":
        side.mkdir()
    lib = build(tag)
    assert not marker.exists()  # its constructor never ran
    assert not lib.was_cached and lib.lib.l2c_add(20, 22) == 42
    assert hashlib.sha256(path.read_bytes()).hexdigest() in side.read_text()


CORRUPTIONS = {
    "empty": lambda path, other: path.write_bytes(b""),
    "garbage": lambda path, other: path.write_bytes(os.urandom(4096)),
    "truncated": lambda path, other: path.write_bytes(other.read_bytes()[:1000]),
    "another model's module": lambda path, other: shutil.copy(other, path),
    "a symlink to another model's module": lambda path, other: path.symlink_to(other),
    "a directory": lambda path, other: (path.mkdir(), (path / "x").write_text("")),
    "a fifo": lambda path, other: os.mkfifo(path),
}


@pytest.mark.parametrize("corruption", CORRUPTIONS)
def test_a_corrupt_cache_entry_is_rebuilt_instead_of_failing_on_every_run(cache, corruption):
    other = build(f"other model for {corruption}", body="return a - b;")
    tag = f"corrupt: {corruption}"
    path = entry_path(tag)
    side = entry_path(tag, ".sha256")
    CORRUPTIONS[corruption](path, other.path)
    if corruption == "another model's module":  # even with that module's own (valid) sidecar
        shutil.copy(other.path.with_name(other.module_name + ".sha256"), side)
    lib = build(tag)
    assert not lib.was_cached and lib.lib.l2c_add(2, 3) == 5
    assert path.is_file() and not path.is_symlink()
    assert build(tag).was_cached  # healed: the next run loads it
    assert other.path.is_file()  # the other model's entry is untouched


def test_a_module_that_builds_but_cannot_load_is_removed_and_reported_in_one_line(cache):
    # Shared objects may leave symbols undefined at link time; dlopen then fails.
    body = "extern int l2c_nowhere(void); return l2c_nowhere();"
    with pytest.raises(CompileError) as info:
        build("unloadable", body=body)
    assert one_line(info.value) and "cannot be loaded" in str(info.value)
    assert "l2c_nowhere" in str(info.value)
    assert list(cache.glob("_l2c_*" + jit._EXT_SUFFIX)) == []  # the next run builds afresh


# --- compiler errors -------------------------------------------------------------

def test_a_compile_error_is_one_line_that_names_the_full_log_in_the_cache(cache):
    with pytest.raises(CompileError) as info:
        build("syntax error", body="return a + ;")
    message = one_line(info.value)
    assert message and "expected expression" in message
    (log,) = (cache / "logs").iterdir()
    assert f"full compiler log: {log}" in message
    assert "expected expression" in log.read_text() and "add.c" in log.read_text()
    assert jit.clear_cache() == 0 and list((cache / "logs").iterdir()) == []
