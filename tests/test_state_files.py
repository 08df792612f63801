"""State files (``eval --state``) that are not what they claim (issue 21): each is one
StateError naming the file and the problem, found before anything large is allocated."""

import io
import os
import zipfile

import numpy as np
import pytest
from conftest import example

from lagrange2c.api import load
from lagrange2c.errors import StateError
from lagrange2c.run.statefile import load_state_file, read_npz

N = 20


@pytest.fixture(scope="module")
def model():
    return load(example("polytrope_1d"))  # derived, never compiled here


def _arrays(**override):
    rng = np.random.default_rng(0)
    arrays = dict(x=rng.uniform(0, 1, (N, 1)), v=np.zeros((N, 1)), m=np.full(N, 1.0 / N),
                  h=np.full(N, 0.1))
    arrays.update(override)
    return arrays


def _refused(path, model, match):
    with pytest.raises(StateError, match=match) as info:
        load_state_file(path, model)
    assert str(path) in str(info.value) and "\n" not in str(info.value)


def test_a_valid_state_file_loads(tmp_path, model):
    np.savez(tmp_path / "s.npz", **_arrays())
    cols = load_state_file(tmp_path / "s.npz", model)
    assert cols["m"].dtype == np.float64 and len(cols["m"]) == N


def test_a_big_endian_float64_state_is_accepted_as_exact(tmp_path, model):
    np.savez(tmp_path / "s.npz", **{k: a.astype(">f8") for k, a in _arrays().items()})
    assert load_state_file(tmp_path / "s.npz", model)["h"][0] == 0.1


def test_an_npy_file_renamed_npz_says_it_is_a_single_array(tmp_path, model):
    np.save(tmp_path / "s.npy", np.zeros(3))
    os.rename(tmp_path / "s.npy", tmp_path / "s.npz")
    _refused(tmp_path / "s.npz", model, "a single .npy array, not an .npz archive")


def test_random_bytes_are_not_called_pickled_data(tmp_path, model):
    (tmp_path / "s.npz").write_bytes(np.random.default_rng(1).bytes(4096))
    with pytest.raises(StateError, match="not an .npz archive") as info:
        load_state_file(tmp_path / "s.npz", model)
    assert "pickle" not in str(info.value)


def test_a_truncated_npz_is_one_clear_error(tmp_path, model):
    np.savez(tmp_path / "full.npz", **_arrays())
    data = (tmp_path / "full.npz").read_bytes()
    for cut in (10, len(data) // 2, len(data) - 5):
        (tmp_path / "s.npz").write_bytes(data[:cut])
        _refused(tmp_path / "s.npz", model, "truncated or corrupt|not an .npz")


def _npz_with_header(path, shape, dtype="<f8"):
    """An npz whose 'x' header claims ``shape`` but holds only a few bytes."""
    header = io.BytesIO()
    np.lib.format.write_array_header_1_0(header, {"descr": dtype, "fortran_order": False,
                                                  "shape": shape})
    with zipfile.ZipFile(path, "w") as z:
        z.writestr("x.npy", header.getvalue() + b"\0" * 64)


def test_a_header_claiming_a_trillion_rows_is_refused_before_allocating(tmp_path, model):
    _npz_with_header(tmp_path / "s.npz", (10**12, 1))
    _refused(tmp_path / "s.npz", model, r"header claims shape \(1000000000000, 1\)")


def test_a_compressed_state_larger_than_the_memory_budget_is_refused(tmp_path):
    np.savez_compressed(tmp_path / "s.npz", x=np.zeros(1 << 20))  # 8 MiB, stored in ~8 kB

    def fail(problem):
        return StateError(problem)
    with open(tmp_path / "s.npz", "rb") as fh, pytest.raises(StateError, match="memory budget"):
        read_npz(fh, fail, budget=1 << 20)


@pytest.mark.parametrize("dtype", [np.float32, np.int64, np.longdouble, np.complex128,
                                   np.bool_])
def test_a_state_that_is_not_float64_is_refused_naming_the_array(tmp_path, model, dtype):
    np.savez(tmp_path / "s.npz", **_arrays(m=np.full(N, 1, dtype=dtype)))
    _refused(tmp_path / "s.npz", model, f"array 'm' has dtype {np.dtype(dtype)}, expected float64")


def test_an_object_array_is_never_unpickled(tmp_path, model):
    np.savez(tmp_path / "s.npz", **_arrays(m=np.array([object()] * N)))
    _refused(tmp_path / "s.npz", model, "never unpickled")


@pytest.mark.parametrize("kind", ["fifo", "dev_zero", "directory"])
def test_a_state_path_that_is_not_a_regular_file_is_refused_without_blocking(tmp_path, model,
                                                                            kind):
    path = tmp_path / "s.npz"
    if kind == "fifo":
        os.mkfifo(path)
    elif kind == "dev_zero":
        path.symlink_to("/dev/zero")
    else:
        path.mkdir()
    _refused(path, model, "not a regular file")
