"""Stage 3 on its own: which passes run fused, decided on the IR."""

from dataclasses import replace

from conftest import example

from lagrange2c.api import load
from lagrange2c.ir.pairs import particle
from lagrange2c.optimise.passes import fuse_particle_passes


def _unfused(eqs):
    return replace(eqs, passes=tuple(replace(p, fused_into=None) for p in eqs.passes))


def test_the_particle_pass_runs_inside_the_density_loop():
    model = load(example("polytrope_2d"))
    names = [(p.name, p.fused_into) for p in model.equations.passes]
    assert names == [("density_pass", None), ("particle_pass", "density_pass"),
                     ("force_pass", None)]
    density = model.source.source.split("_density_pass(const")[1].split("\n}\n")[0]
    assert "if (ctx->fuse_particle_pass)" in density
    # the fused block reuses the loop's rho_i and m_i instead of loading them again
    block = density.split("if (ctx->fuse_particle_pass)")[1]
    assert "p_rho[i];" not in block and "= p_vx[i];" not in block


def test_no_fusion_when_the_pair_loop_reads_what_the_particle_pass_writes():
    eqs = _unfused(load(example("polytrope_2d")).equations)
    density = eqs.passes[0]
    # a density pass whose pairs read dL_drho at j: the particle pass writes it for
    # every particle, so it must not run before the density loop has finished
    sums = (replace(density.sums[0], expr=density.sums[0].expr * particle("dL_drho", "j")),
            ) + density.sums[1:]
    eqs = replace(eqs, passes=(replace(density, sums=sums),) + eqs.passes[1:])
    assert [p.fused_into for p in fuse_particle_passes(eqs).passes] == [None, None, None]
    assert fuse_particle_passes(_unfused(load(example("polytrope_2d")).equations)) \
        .passes[1].fused_into == "density_pass"
