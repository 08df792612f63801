"""Two changes of the emitted C that must not change a result (session 14).

* The copies into cell order are one array a loop (``l2c_gather``; periodic axes their
  own wrapping loop): a state given shuffled and the same state given in cell order
  (``NAME_cell_order``) are then copied into the same arrays, and every output agrees
  bit for bit, with 1 and 2 threads.  The negative control: particles of a cell given
  in another order change the sums' order, and the comparison sees it.
* The symmetric cutoff takes the larger h as its own temporary (``h_ij_cut``), which
  gcc compiles to a max instead of the branch it kept when the max sat inside the
  product (a branch that mispredicts where h varies); the old form is the control."""

from __future__ import annotations

import re
import shutil
import subprocess

import numpy as np
import pytest
from conftest import example

from lagrange2c.api import loads
from lagrange2c.run.runtime import particle_state
from lagrange2c.verify.check import random_state


def _state(model, n, seed):
    st = random_state(model.spec, n, seed=seed)
    return particle_state(model.equations, st["x"], st["v"], st["m"], st["h"], st["fields"] or None)


def _permuted(cols, order):
    return {k: np.ascontiguousarray(v[order]) for k, v in cols.items()}


@pytest.mark.parametrize("name", ["polytrope_3d", "periodic_polytrope_2d", "adaptive_polytrope_3d"])
def test_a_shuffled_state_and_the_same_state_in_cell_order_give_the_same_outputs_bit_for_bit(name):
    model = loads(example(name).read_text(), source=f"{name}.toml")  # (2D: periodic x and y wrapped)
    assert "l2c_gather(sorted_m, p->m, order, p->n, ctx.num_threads);" in model.source.source
    c = model.compiled
    cols = _state(model, 700, seed=5)
    order = c.cell_order(cols)
    assert order is not None
    sorted_cols = _permuted(cols, order)
    assert c.cell_order(sorted_cols) is None  # (in cell order already: the copies are its own)
    for threads in (1, 2):
        shuffled = c.evaluate_columns(cols, threads=threads)
        in_order = c.evaluate_columns(sorted_cols, threads=threads)
        for k in shuffled:
            np.testing.assert_array_equal(shuffled[k][order], in_order[k], err_msg=f"{k}, {threads} threads")


def test_particles_of_a_cell_given_in_another_order_are_summed_in_another_order_and_the_comparison_sees_it():
    model = loads(example("polytrope_3d").read_text(), source="polytrope_3d.toml")
    c = model.compiled
    cols = _state(model, 700, seed=5)
    sorted_cols = _permuted(cols, c.cell_order(cols))
    reverse = np.arange(len(sorted_cols["m"]))[::-1]
    flipped = _permuted(sorted_cols, reverse)  # (the cell list's sort is stable: each cell reversed)
    a = c.evaluate_columns(sorted_cols, threads=1)
    b = {k: v[reverse] for k, v in c.evaluate_columns(flipped, threads=1).items()}
    assert [k for k in a if not np.array_equal(a[k], b[k])], "reversed cells summed in the same order?"
    for k in a:  # (the same pairs: equal to round-off)
        np.testing.assert_allclose(b[k], a[k], rtol=0, atol=1e-13 * np.abs(a[k]).max(), err_msg=k)


OLD_CUTOFF = "const double reach_ij = {support} * (h_i > h_j_cut ? h_i : h_j_cut);"
TEMPORARY = "const double h_ij_cut = h_i > h_j_cut ? h_i : h_j_cut;"


def _maxsd(source, tmp_path, tag):
    """The maxsd instructions gcc -O3 (the JIT's value-safe flags) prints for a model file."""
    c = tmp_path / f"{tag}.c"
    c.write_text(source)
    flags = ["-std=c99", "-O3", "-fno-math-errno", "-fno-trapping-math", "-S", "-o", "-"]
    asm = subprocess.run(["gcc", *flags, f"-I{tmp_path}", str(c)], capture_output=True, text=True, check=True)
    return len(re.findall(r"\bv?maxsd\b", asm.stdout))


@pytest.mark.skipif(not shutil.which("gcc"), reason="gcc")
def test_the_symmetric_cutoff_compiles_to_a_max_where_the_old_form_kept_a_branch(tmp_path):
    text = example("polytrope_1d").read_text().replace(
        '[smoothing]\nmode = "fixed"\n', '[smoothing]\nmode = "adaptive"\neta = 1.3\ntolerance = 1e-8\n')
    model = loads(text, source="polytrope_1d.toml")  # (scalar: 1D's default)
    model.write_c(tmp_path)
    source = (tmp_path / "polytrope_1d.c").read_text()
    sites = source.count(TEMPORARY)
    assert sites >= 2  # (the force pass's candidate loops: host lists, cell rows, layered cells)
    old = re.sub(re.escape(TEMPORARY) + r"\n\s*const double reach_ij = POLYTROPE_1D_KERNEL_SUPPORT \* h_ij_cut;",
                 OLD_CUTOFF.format(support="POLYTROPE_1D_KERNEL_SUPPORT"), source)
    assert TEMPORARY not in old
    with_temporary, without = _maxsd(source, tmp_path, "new"), _maxsd(old, tmp_path, "old")
    # (gcc 12.2: 9 against 7, the file's other maxima 6: every site a max with the
    # temporary, one of the three without it)
    assert with_temporary > without, (with_temporary, without, sites)
