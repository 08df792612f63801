"""Each pair body printed once in the vector build's C (issue #15, session 15).

The buffered pair loop of a pass (emit/vector.py's Buffer) runs where the scan has
filled the buffer and after the scan, in every branch (host lists, rows of cells) and
in the tile kernels.  It is printed once, as a function of the pass
(``NAME_PASS_pairs``) that those places call, not once per place.  The counter here
reads the C text only: per pair function, the ``omp simd reduction`` loops that call
it.
"""

from __future__ import annotations

import re
from collections import Counter

import pytest
from test_vectorise import simd_loops_of

from lagrange2c.verify.golden import ROOT

GOLDEN_3D = ["polytrope_3d", "adaptive_polytrope_3d", "self_gravitating_blob_3d", "pair_once_polytrope_3d"]


def golden_c(stem: str) -> str:
    return (ROOT / "generated" / stem / f"{stem}.c").read_text()


def reduction_loops(text: str) -> list[str]:
    """The text of each loop marked NAME_SIMD("omp simd reduction..."): the pragma's
    line to the closing brace of the for below it (test_vectorise's loops)."""
    lines = text.splitlines()
    return ["\n".join(lines[a - 1 : b]) for a, b, pragma in simd_loops_of(text) if "omp simd reduction" in pragma]


def loops_per_pair(text: str) -> Counter[str]:
    """{pair function: how many vector loops over pairs call it}."""
    return Counter(name for loop in reduction_loops(text) for name in set(re.findall(r"\b(\w+_pair)\(", loop)))


def calls(text: str, name: str) -> int:
    """The call sites of function ``name`` (its definition not counted)."""
    return len(re.findall(rf"(?<!void )\b{name}\(", text))


@pytest.mark.parametrize("stem", GOLDEN_3D)
def test_each_pair_function_of_a_3d_vector_golden_has_one_vector_loop_printed(stem):
    counts = loops_per_pair(golden_c(stem))
    assert counts, f"{stem}: no vector pair loop found"
    assert set(counts.values()) == {1}, f"{stem}: pair loops printed more than once: {counts}"


def test_the_3d_golden_prints_one_loop_a_pass_which_the_passes_and_the_tile_kernels_call():
    text = golden_c("polytrope_3d")
    passes = ["polytrope_3d_density_pass", "polytrope_3d_force_pass"]
    assert loops_per_pair(text) == Counter({f"{p}_pair": 1 for p in passes})
    for p in passes:
        # the pair loop's function: called where the scan fills the buffer (host lists,
        # rows of cells) and after it; in the tile kernel, at a change of image, where
        # the buffer is full and at the end; the force pass's kept lists (emit/kept.py)
        # one more, per chunk of the density pass's list
        assert calls(text, f"{p}_pairs") == (7 if p.endswith("force_pass") else 6)
        assert calls(text, f"{p}_pair") == 1  # (from the loop, printed once)


def test_a_float32_build_prints_its_tile_pair_loop_once_too():
    from test_precision import AtPrecision

    text = AtPrecision("polytrope_3d", "mixed").source.source
    counts = loops_per_pair(text)
    assert {"polytrope_3d_density_pass_tile_pair", "polytrope_3d_force_pass_tile_pair"} <= set(counts)
    assert set(counts.values()) == {1}, counts
    assert calls(text, "polytrope_3d_density_pass_tile_pairs") == 2  # (the tile's buffer full; the end)


def test_the_counter_sees_a_pair_loop_printed_twice():
    """Negative control: the golden with one pass's loop printed a second time in place
    (as before session 15, where every flush printed it) is counted twice."""
    text = golden_c("polytrope_3d")
    (loop,) = [lp for lp in reduction_loops(text) if "polytrope_3d_density_pass_pair(" in lp]
    twice = text.replace(loop, loop + "\n" + loop)
    assert loops_per_pair(twice)["polytrope_3d_density_pass_pair"] == 2
    assert loops_per_pair(text)["polytrope_3d_density_pass_pair"] == 1


def test_the_scalar_build_has_no_vector_pair_loop_to_count():
    import dataclasses

    from lagrange2c.api import Model
    from lagrange2c.front.spec import loads_spec

    path = ROOT / "examples" / "polytrope_3d.toml"
    spec = loads_spec(path.read_text(), source="examples/polytrope_3d.toml")
    text = Model(dataclasses.replace(spec, vector=False)).source.source
    assert not loops_per_pair(text)
    assert calls(text, "polytrope_3d_density_pass_pair") >= 2  # (its scalar loops call the pair itself)


def test_a_tile_buffer_passes_its_image_and_x_i_apart_to_a_pair_function_that_reads_x_i():
    """The tile kernels' buffer subtracts x_j from the block's image x_cur; a pair function
    with a parameter x_i of its own must still get x_i (no example has one: a synthetic
    one).  The pass's buffer, whose origin is x_i, passes it once (the control)."""
    from lagrange2c.emit.loopir import Geometry, PairFunction, Param, Reduction
    from lagrange2c.emit.tiles import _ImageBuffer
    from lagrange2c.emit.vector import Buffer

    params = (Param("const size_t", "j"), Param("const double", "dx"), Param("const double", "x_i"),
              Param("double *const", "s", True))
    fn = PairFunction("m_p_pair", params, ("*s += x_i * dx;",), (Reduction("s", "sum"),))
    g = Geometry("m", ("x",), (False,), ("1.0",), False)
    tile, own = _ImageBuffer(fn, g), Buffer(fn, g)
    assert "const double dx_k = x_origin - p_x[j_k];" in map(str.strip, tile.function().body)
    assert tile.call().text.startswith("m_p_pairs_images(held, held_j, x_cur, p_x, x_i, &s);")
    assert "const double dx_k = x_i - p_x[j_k];" in map(str.strip, own.function().body)
    assert own.call().text == "m_p_pairs(held, held_j, x_i, p_x, &s);"
