"""NAME_evaluate_subset: the passes' trip space restricted to the active particles.

The oracle is the full evaluation of the same state: the active particles' outputs
must equal it bit for bit, and every other output must be left as the host had it.
"""

import numpy as np
import pytest
from conftest import ROOT

from lagrange2c.api import load
from lagrange2c.run.runtime import particle_state
from lagrange2c.verify.check import random_state

SENTINEL = 7.25  # what the host had in the outputs of the particles not active


def _model(name):
    return load(ROOT / "examples" / f"{name}.toml")


def _state(model, n, seed=3):
    st = random_state(model.spec, n, seed=seed)
    fields = dict(st["fields"] or {})
    rng = np.random.default_rng(seed)
    eqs = model.equations
    given = {"m", "h", *"xyz"[: eqs.dimension], *(f"v{a}" for a in "xyz"[: eqs.dimension])}
    for a in eqs.arrays_with_role("input") + eqs.arrays_with_role("inout"):  # (the integrator's alpha)
        if a.name not in fields and a.name not in given:
            fields[a.name] = rng.uniform(0.2, 1.0, n)
    return particle_state(model.equations, st["x"], st["v"], st["m"], st["h"], fields or None)


def _all_pairs(n):
    return np.arange(n + 1, dtype=np.uintp) * n, np.tile(np.arange(n, dtype=np.uintp), n)


def _subset(model, cols, outputs, active, threads=2, neighbours=None, h_tolerance=0.0):
    """Call NAME_evaluate_subset on the columns; returns (code, error index)."""
    compiled, name = model.compiled, model.name
    ffi, lib = compiled.ffi, compiled.lib
    p = ffi.new(f"{name}_particles *")
    p.n = len(cols["m"])
    keep = []
    for field, arr in {**cols, **outputs}.items():
        keep.append(ffi.from_buffer("double[]", arr))
        setattr(p, field, keep[-1])
    opt = ffi.new(f"{name}_options *")
    opt.num_threads = threads
    if model.equations.adaptive:
        opt.h_tolerance = h_tolerance
    nb = ffi.NULL
    if neighbours is not None:
        nb = ffi.new(f"{name}_neighbours *")
        nb.n = p.n
        keep += [ffi.from_buffer("size_t[]", neighbours[0]), ffi.from_buffer("size_t[]", neighbours[1])]
        nb.offsets, nb.indices = keep[-2], keep[-1]
    idx = np.ascontiguousarray(active, dtype=np.uintp)
    bad = ffi.new("size_t *", 2**63)
    code = getattr(lib, f"{name}_evaluate_subset")(p, nb, ffi.from_buffer("size_t[]", idx), len(idx), opt, bad)
    return code, bad[0]


def _host_arrays(model, full, active):
    """What a host passes: the density stage's results of every particle (its own,
    from the last full evaluation), NaN where they are to be computed, and sentinels
    in every other output."""
    density = set(_density_outputs(model))
    out = {}
    for a in model.equations.arrays_with_role("output"):
        out[a.name] = full[a.name].copy() if a.name in density else np.full(len(full[a.name]), SENTINEL)
        if a.name in density:
            out[a.name][active] = np.nan
    return out, density


def _density_outputs(model):
    from lagrange2c.emit.codegen import _density_outputs

    return _density_outputs(model.equations)


TOL = 1e-6  # (Newton lands well inside it: started at the converged h, it keeps it)


def _converged(model, cols, **kwargs):
    """Start from the converged h: the host's h of the others is then the one the full
    evaluation has too (and the cell list, built from h, the same list)."""
    cols["h"] = model.compiled.evaluate_columns(cols, h_tolerance=TOL, **kwargs)["h"]
    full = model.compiled.evaluate_columns(cols, h_tolerance=TOL, **kwargs)
    assert np.array_equal(full["h"], cols["h"])
    return full


def _assert_subset_matches(model, cols, full, active, **kwargs):
    out, density = _host_arrays(model, full, active)
    inout = {a.name: cols[a.name].copy() for a in model.equations.arrays_with_role("inout")}
    code, _ = _subset(model, {k: v for k, v in cols.items() if k not in inout}, {**out, **inout}, active, **kwargs)
    assert code == 0
    passive = np.setdiff1d(np.arange(len(cols["m"])), active)
    for name, got in {**out, **inout}.items():
        assert np.array_equal(got[active], full[name][active]), name  # bit for bit
        host = full[name] if name in density else cols[name] if name in inout else SENTINEL
        assert np.array_equal(got[passive], np.broadcast_to(host, got.shape)[passive]), name


@pytest.mark.parametrize("threads", [1, 2])
def test_the_active_particles_outputs_are_a_full_evaluations_bit_for_bit_and_the_others_untouched(threads):
    model = _model("polytrope_2d")
    cols = _state(model, 300)
    full = model.compiled.evaluate_columns(cols, threads=threads)
    active = np.arange(1, 300, 3)
    _assert_subset_matches(model, cols, full, active, threads=threads)
    # the host's neighbour lists: the same trip space, candidates from the lists
    nb = _all_pairs(300)
    full_nb = model.compiled.evaluate_columns(cols, threads=threads, neighbours=nb)
    _assert_subset_matches(model, cols, full_nb, active, threads=threads, neighbours=nb)


def test_a_subset_with_adaptive_h_solves_h_of_the_active_particles_alone():
    model = _model("adaptive_polytrope_3d")
    cols = _state(model, 343)
    full = _converged(model, cols)
    active = np.sort(np.random.default_rng(0).choice(343, 60, replace=False))
    _assert_subset_matches(model, cols, full, active, h_tolerance=TOL)


def test_a_negative_control_a_wrong_density_of_a_passive_neighbour_changes_an_active_force():
    """The others' density is read, not recomputed: a host value that is off shows."""
    model = _model("polytrope_2d")
    cols = _state(model, 300)
    full = model.compiled.evaluate_columns(cols)
    active = np.arange(0, 300, 2)
    out, _ = _host_arrays(model, full, active)
    out["rho"][1::2] *= 1.01
    code, _ = _subset(model, cols, out, active)
    assert code == 0 and not np.array_equal(out["ax"][active], full["ax"][active])


@pytest.mark.parametrize("active, bad", [([3, 2], 1), ([0, 300], 1), ([5, 5], 1)])
def test_an_active_list_not_increasing_or_out_of_range_is_refused_and_nothing_is_written(active, bad):
    model = _model("polytrope_2d")
    cols = _state(model, 300)
    out = {a.name: np.full(300, SENTINEL) for a in model.equations.arrays_with_role("output")}
    code, index = _subset(model, cols, out, active)
    assert (code, index) == (14, bad)
    assert model.compiled.error_message(code).startswith("the active particles' indices")
    assert all(np.all(v == SENTINEL) for v in out.values())


def test_with_host_lists_a_per_particle_result_read_at_j_stays_the_hosts_for_the_others():
    """With host lists the passes work in the caller's arrays: the pressure a later
    pass reads at j is the host's for the particles not active, and is not written."""
    from lagrange2c.simulate.driver import with_integrator
    from lagrange2c.verify.golden import INTEGRATOR_VARIANTS

    example, dissipation = INTEGRATOR_VARIANTS["entropy_gas_1d_integrator"]
    model = with_integrator(_model(example), dissipation)
    assert "pressure" in _PassReads.of(model)  # (what makes this case: see the golden file)
    cols = _state(model, 200)
    nb = _all_pairs(200)
    full = _converged(model, cols, neighbours=nb)
    _assert_subset_matches(model, cols, full, np.arange(0, 200, 4), neighbours=nb, h_tolerance=TOL)


class _PassReads:
    @staticmethod
    def of(model):
        """The outputs that a per-particle pass stores and a later pass reads at j."""
        from lagrange2c.emit.codegen import _PassPrinter
        from lagrange2c.emit.printer import SPHCodePrinter

        printer = _PassPrinter(model.equations, SPHCodePrinter(model.name))
        eqs = model.equations
        return {name for k, ps in enumerate(eqs.passes) if not ps.neighbours
                for name in printer.read_later(k) if eqs.array(name).role == "output"}
