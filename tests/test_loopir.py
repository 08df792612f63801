"""The loop IR (lagrange2c.emit.loopir) and its C printer (lagrange2c.emit.cprint)."""

import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest
from test_emit import COMPILERS, _openmp_flags

from lagrange2c.emit import cprint
from lagrange2c.emit.loopir import (
    CONTINUE,
    Accumulate,
    Accumulators,
    Block,
    CandidateLoop,
    Check,
    CombineSums,
    For,
    FusedPass,
    Geometry,
    If,
    Load,
    NewtonIteration,
    PairBody,
    PairFunction,
    PairOnce,
    Param,
    ParticleLoop,
    Particles,
    Reduction,
    ScatterSums,
    Stmt,
    Store,
    Sweep,
    Validate,
)

ROOT = Path(__file__).resolve().parent.parent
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


G1 = Geometry("m", ("x",), (False,), ("0.0",), adaptive=True)
GATHER = CandidateLoop(("host_lists", "cell_rows"), "gather", "radius_i",
                       PairBody(FN, cutoff2="radius_i * radius_i"))


def _text(nodes):
    return "\n".join(cprint.lines(nodes))


def test_a_newton_iteration_declares_its_reductions_once_and_resets_them_each_iteration():
    it = NewtonIteration("h_i", "p->h[i]", "res", "slope", 50, "tol", "ctx->unconverged",
                         reductions=FN.reductions, state=("res", "slope"),
                         body=(Stmt("const double inv_h_i = 1.0 / h_i;"), Accumulators(FN.reductions), GATHER),
                         inside=(Stmt("res = rho_sum - 1.0;"), Stmt("slope = 1.0;")),
                         stores=(Store("p->h", "i", "h_i"),))
    text = _text(cprint.statements([it], G1))
    assert text.count("double rho_sum = 0.0;") == 1  # before the iteration: it outlives it
    loop = text[text.index("for (int iteration = 0; iteration < 50; ++iteration) {"):]
    assert "    rho_sum = 0.0;" in loop.splitlines()[2]  # reset after the iteration's own lines
    assert loop.index("rho_sum = 0.0;") < loop.index("m_pass_pair(j, dx, &rho_sum);") < loop.index("res = rho_sum")
    assert text.endswith("ctx->unconverged[i] = (unsigned char)!converged;\np->h[i] = h_i;")


def test_a_particle_loop_over_an_active_subset_takes_i_from_the_index_list():
    body = (Accumulators(FN.reductions), GATHER, Store("out_rho", "oi", "rho_sum"))
    full = _text(cprint.particle_loop(ParticleLoop(Particles(), (Load("x_i", "p_x"),), body,
                                                   output_index=True), G1))
    subset = _text(cprint.particle_loop(ParticleLoop(Particles("nactive", "active"), (Load("x_i", "p_x"),), body,
                                                     output_index=True), G1))
    assert "for (size_t i = 0; i < p->n; ++i) {" in full and "active" not in full
    assert "for (size_t k = 0; k < nactive; ++k) {\n    const size_t i = active ? active[k] : k;\n" in subset
    # the same body either way: the candidates j still range over all particles
    assert full.split("const double x_i")[1] == subset.split("const double x_i")[1]


def test_a_parallel_particle_loop_refuses_a_reduction_its_pragma_does_not_make():
    loop = ParticleLoop(Particles(), (), (), reductions=(Reduction("h_max", "max"),))
    with pytest.raises(ValueError, match="cannot reduce"):
        cprint.particle_loop(loop, G1)


def test_pair_once_scatters_into_the_threads_copies_and_combines_them_in_thread_order():
    sums = (Reduction("a", "sum"), Reduction("b", "sum"))
    once = PairOnce(sums, ParticleLoop(Particles("n"), (), (Accumulators(sums), ScatterSums(sums)), reductions=(),
                                       schedule="in_region"),
                    ParticleLoop(Particles("n"), (), (CombineSums(sums),)))
    text = _text(cprint.pair_once(once, G1))
    assert "mine[i * 2 + 1] += b;" in text
    assert "for (int t = 0; t < ctx->num_threads; ++t) b += ctx->once_sums[((size_t)t * n + i) * 2 + 1];" in text
    assert text.index("#pragma omp parallel num_threads") < text.index("#pragma omp for") < text.index("M_PARALLEL_FOR")
    with pytest.raises(ValueError):  # a work-shared loop in a region has no reduction of its own
        cprint.particle_loop(once.combine.__class__(Particles("n"), (), (), schedule="in_region"), G1)


def test_a_fused_pass_is_lowered_from_its_nodes_under_its_flag():
    fused = FusedPass("second", ("unused text;",), (Load("u_i", "p_u"), Stmt("const double w_i = 2.0 * u_i;"),
                                                    Store("p_w", "i", "w_i", unless="ctx->skip"),
                                                    Accumulate("finite_check", "w_i * 0.0")))
    assert cprint.lines(cprint.fused_pass(fused, G1)) == [
        "if (ctx->fuse_second) { /* second for particle i, here: one loop less */",
        "    const double u_i = p_u[i];", "    const double w_i = 2.0 * u_i;",
        "    if (!ctx->skip) p_w[i] = w_i;", "    finite_check += w_i * 0.0;", "}"]


def test_the_model_template_holds_no_pass_loop():
    """The passes and the driver are printed from the loop IR: the template has no
    loop of its own (over particles, candidates, iterations), no check of values and
    no copy into cell order."""
    text = (Path(__file__).resolve().parent.parent / "templates" / "model.c.j2").read_text()
    for program in ("for (", "while", "iteration", "mine[", "isfinite", "sorted", "ps.loop", "fused.lines"):
        assert program not in text, program


def test_the_integrator_template_holds_no_particle_loop():
    """The time step's criteria, the kick and the drift are printed from the loop IR
    (emit/integrator.py): the template keeps their signatures and the step loop.
    Control: what it must not hold is what the emitted integrator holds."""
    text = (ROOT / "templates" / "integrator.c.j2").read_text()
    emitted = (ROOT / "generated" / "entropy_gas_1d_integrator" / "entropy_gas_1d.c").read_text()
    for program in ("size_t i", "[i]", "p->n", "fmin(", "*argmin = i", "drho_dt", "{% for", "{% if"):
        assert program not in text, program
        assert program in emitted or program.startswith("{%"), program


@pytest.mark.parametrize("values", [
    [3.0, 1.0, 2.0, 1.0, 5.0],  # a tie: the first keeps it
    [float("nan"), 4.0, float("nan"), 0.5, 0.5],  # NaN never moves it
    [float("inf"), float("nan"), float("inf"), float("inf"), float("inf")],  # none is below HUGE_VAL
])
def test_a_serial_min_reduction_finds_the_first_particle_of_the_minimum(tmp_path, values):
    """The time step's reduction (Accumulate min with its argument) run as C; oracle:
    numpy's nanmin and nanargmin (the first of a tie), HUGE_VAL and the index untouched
    where no value is below HUGE_VAL."""
    cc = shutil.which("cc") or shutil.which("gcc")
    if cc is None:
        pytest.skip("no C compiler")
    dt = Reduction("dt", "min", "HUGE_VAL")
    loop = ParticleLoop(Particles("n"), (Load("x_i", "x"),), (Accumulate("dt", "x_i", "min", argument="*at"),),
                        (dt,), schedule="serial")
    body = cprint.statements([Accumulators((dt,))], None) + cprint.particle_loop(loop, None)
    src = tmp_path / "m.c"
    src.write_text("#include <math.h>\n#include <stdio.h>\n#include <stddef.h>\n"
                   "static double run(const double *x, size_t n, size_t *at)\n{\n"
                   + "\n".join(cprint.lines([*body, Stmt("return dt;")], 1))
                   + "\n}\nint main(void)\n{\n    const double x[5] = { "
                   + ", ".join("NAN" if v != v else "INFINITY" if v == float("inf") else repr(v) for v in values)
                   + " };\n    size_t at = 99;\n    const double dt = run(x, 5, &at);\n"
                   '    printf("%zu %.17g\\n", at, dt);\n    return 0;\n}\n')
    subprocess.run([cc, "-std=c99", "-Wall", "-Wextra", "-Werror", "-pedantic", "-o", str(tmp_path / "m"),
                    str(src), "-lm"], check=True)
    at, got = subprocess.run([str(tmp_path / "m")], capture_output=True, text=True, check=True).stdout.split()
    finite = [v for v in values if v == v and v < float("inf")]
    expected = (values.index(min(finite)), min(finite)) if finite else (99, float("inf"))
    if finite:
        assert expected == (int(np.nanargmin(values)), float(np.nanmin(values)))
    assert (int(at), float(got)) == expected


def test_stores_update_in_place_and_only_an_extreme_has_an_argument():
    assert _text([cprint.store(Store("x", "i", "L * floor(x[i] / L)", op="-="))]) == "x[i] -= L * floor(x[i] / L);"
    assert _text([cprint.store(Store("v", "i", "dt * a[i]", op="+=", unless="f[i]"))]) == "if (!f[i]) v[i] += dt * a[i];"
    with pytest.raises(ValueError, match="no argument"):
        cprint.accumulate(Accumulate("s", "x_i", "sum", argument="*at"))
    with pytest.raises(ValueError, match="geometry"):  # a threaded loop names the model's PARALLEL_FOR
        cprint.particle_loop(ParticleLoop(Particles(), (), ()), None)


@pytest.mark.parametrize("cc", COMPILERS)
@pytest.mark.parametrize("openmp", [False, True])
def test_a_scene_with_walls_and_a_periodic_axis_compiles_warning_free(cc, openmp, tmp_path):
    """The integrator's walls mask and periodic wrap (no golden file has them): strict
    C99, no shadowed local, with and without OpenMP."""
    from lagrange2c.simulate.driver import scene_model
    from lagrange2c.simulate.scenes import get

    scene = get("hydrostatic")
    model = scene_model(scene, scene.initial(8))
    assert model.spec.simulation.walls and any(model.interface.periodic) and not all(model.interface.periodic)
    model.write_c(tmp_path)
    text = (tmp_path / f"{model.name}.c").read_text()
    assert "if (p->fixed[i] != 0.0) continue;" in text and "* floor((y[i]" not in text and "* floor((x[i]" in text
    flags = ["-std=c99", "-Wall", "-Wextra", "-Wshadow", "-Werror", "-pedantic", "-O2", "-c"]
    flags += _openmp_flags(cc, tmp_path) if openmp else []
    proc = subprocess.run([cc, *flags, f"{model.name}.c", "-o", "model.o"], cwd=tmp_path,
                          capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr


CHECKS = Validate(Particles("n"), (Check("!(x[i] > 0.0)", "1"), Check("!(y[i] < 5.0)", "2")),
                  screen="(x[i] > 0.0) & (y[i] < 5.0)", threads="1")
HARNESS = """#include <stddef.h>
static int l2c_fail(size_t *error_index, size_t i, int code) { *error_index = i; return code; }
static int run(const double *x, const double *y, size_t n, size_t *error_index)
{
    const int num_threads = 1;
    (void)num_threads;
%s
    return 0;
}
int main(void)
{
    const double x[5] = { %s }, y[5] = { %s };
    size_t at = 99;
    const int code = run(x, y, 5, &at);
    return code * 10 + (int)(at == 99 ? 9 : at);
}
"""


@pytest.mark.parametrize("x, y, expected", [
    ([1, 1, 1, 1, 1], [0, 0, 0, 0, 0], 9),  # all pass: 0, index untouched
    ([1, 1, -1, 1, 1], [0, 0, 0, 9, 0], 12),  # the first particle that fails, its first check
    ([1, 1, 1, -1, 1], [0, 9, 0, 0, 0], 21),  # y fails first, at particle 1
])
def test_a_validate_loop_fails_with_the_first_failing_check_of_the_first_failing_particle(tmp_path, x, y, expected):
    """Oracle: the checks scanned in order, in Python; run as C."""
    cc = shutil.which("cc") or shutil.which("gcc")
    if cc is None:
        pytest.skip("no C compiler")
    body = "\n".join("    " + line for line in cprint.lines(cprint.validate(CHECKS)))
    src = tmp_path / "v.c"
    src.write_text(HARNESS % (body, ", ".join(map(str, map(float, x))), ", ".join(map(str, map(float, y)))))
    subprocess.run([cc, "-std=c99", "-Wall", "-Wextra", "-Werror", "-o", str(tmp_path / "v"), str(src)], check=True)
    assert subprocess.run([str(tmp_path / "v")]).returncode == expected
    oracle = next((10 * (1 if not a > 0 else 2) + k for k, (a, b) in enumerate(zip(x, y))
                   if not (a > 0 and b < 5)), 9)
    assert oracle == expected


def test_a_screened_check_refuses_a_subset_and_a_sweep_takes_i_from_its_order():
    with pytest.raises(ValueError, match="every particle"):
        cprint.validate(Validate(Particles("n", "active"), (), screen="1"))
    text = _text(cprint.sweep(Sweep(Particles("p->n", "order"), (Store("s_x", "k", "p->x[i]"),), "t"), G1))
    assert "#pragma omp parallel for schedule(static) num_threads(t)" in text
    assert "for (size_t k = 0; k < p->n; ++k) {\n    const size_t i = order ? order[k] : k;\n    s_x[k] = p->x[i];" in text
