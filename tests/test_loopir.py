"""The loop IR (lagrange2c.emit.loopir) and its C printer (lagrange2c.emit.cprint)."""

from lagrange2c.emit import cprint
from lagrange2c.emit.loopir import (
    CONTINUE,
    Block,
    CandidateLoop,
    For,
    Geometry,
    If,
    PairBody,
    PairFunction,
    Param,
    Reduction,
    Stmt,
)

FN = PairFunction("m_pass_pair", (Param("const size_t", "j"), Param("const double", "dx"),
                                  Param("double *const", "rho_sum", reduction=True)),
                  ("*rho_sum += dx;",), (Reduction("rho_sum", "sum"),))


def test_c_nodes_print_as_nested_blocks():
    tree = [For("size_t i = 0", "i < n", "++i", (If("x", (CONTINUE,)), Stmt("a += 1;")), "why"),
            If("c", (Stmt("y();"),), (Block((Stmt("z();"),)),))]
    assert cprint.lines(tree) == [
        "for (size_t i = 0; i < n; ++i) { /* why */", "    if (x) continue;", "    a += 1;", "}",
        "if (c) {", "    y();", "} else {", "    {", "        z();", "    }", "}"]


def test_a_candidate_loop_knows_its_reductions_and_calls_its_pair_function_once_per_source():
    g = Geometry("m", ("x",), (True,), ("2.0",), adaptive=False)
    loop = CandidateLoop(("host_lists", "cell_rows"), "gather", "radius_i",
                         PairBody(FN, cutoff2="radius_i * radius_i"))
    assert loop.reductions == (Reduction("rho_sum", "sum"),)
    text = "\n".join(cprint.lines(cprint.candidate_loop(loop, g)))
    assert text.count("m_pass_pair(j, dx, &rho_sum);") == 2  # host lists, cell rows
    assert "floor(dx / 2.0 + 0.5)" in text  # host lists: minimum image per pair
    assert "x_img - p_x[j]" in text  # cells: the image of the row segment
    once = CandidateLoop(("cell_rows",), "symmetric", "c->reach", PairBody(FN), pair_once=True)
    text = "\n".join(cprint.lines(cprint.candidate_loop(once, g)))
    assert "ctx->nb" not in text and "seg_begin[s] > i ? seg_begin[s] : i + 1" in text


def test_a_pair_function_takes_its_reductions_by_pointer():
    assert cprint.pair_call(FN) == "m_pass_pair(j, dx, &rho_sum);"
    assert "double *const rho_sum)" in "\n".join(cprint.pair_function(FN))
