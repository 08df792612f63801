"""Files the tool writes follow the umask; thread defaults are one value that does
not spin on a shared machine."""

from __future__ import annotations

import inspect
import os
import stat
import subprocess
import sys

import numpy as np
import pytest

from lagrange2c import fileio


@pytest.fixture
def umask():
    old = os.umask(0o022)
    yield
    os.umask(old)


def mode(path):
    return stat.S_IMODE(os.stat(path).st_mode)


def test_every_writer_gives_mode_0644_under_umask_022(tmp_path, umask):
    from lagrange2c.simulate.snapshots import write_snapshot

    paths = [fileio.write_atomically(tmp_path / "one.txt", lambda fh: fh.write(b"x")),
             *fileio.write_files_atomically(tmp_path / "emit", {"m.c": "int x;", "m.h": "x"}),
             fileio.save_npz(tmp_path / "out.npz", {"rho": np.ones(3)}),
             write_snapshot(tmp_path / "s.hdf5", {"t": 0.0, "x": np.zeros((2, 1)),
                                                  "v": np.zeros((2, 1)), "m": np.ones(2),
                                                  "h": np.ones(2)})]
    assert {p.name: oct(mode(p)) for p in paths} == {p.name: "0o644" for p in paths}


def test_a_stricter_umask_is_followed_too(tmp_path):
    old = os.umask(0o077)
    try:
        path = fileio.write_atomically(tmp_path / "private.txt", lambda fh: fh.write(b"x"))
    finally:
        os.umask(old)
    assert mode(path) == 0o600


def _wait_policy(env):
    code = "import os, lagrange2c.run.runtime; print(os.environ['OMP_WAIT_POLICY'])"
    return subprocess.run([sys.executable, "-c", code], env=env, capture_output=True,
                          text=True, check=True).stdout.strip()


def test_openmp_threads_sleep_while_waiting_unless_the_user_says_otherwise():
    env = {k: v for k, v in os.environ.items() if k != "OMP_WAIT_POLICY"}
    assert _wait_policy(env) == "PASSIVE"
    assert _wait_policy({**env, "OMP_WAIT_POLICY": "ACTIVE"}) == "ACTIVE"


def test_the_cli_and_the_python_api_default_to_the_same_thread_count():
    from lagrange2c.cli import _threads, parser
    from lagrange2c.run.runtime import DEFAULT_THREADS, CompiledModel, Integrator
    from lagrange2c.simulate.driver import run_scene

    for command in (["run"], ["eval", "spec.toml", "--state", "in.npz", "--out", "o.npz"]):
        assert _threads(parser().parse_args(command)) == DEFAULT_THREADS
    for function in (run_scene, Integrator, CompiledModel.evaluate,
                     CompiledModel.evaluate_columns):
        assert inspect.signature(function).parameters["threads"].default == DEFAULT_THREADS
