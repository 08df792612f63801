"""NAME_evaluate_outputs: the per-particle pass alone (energies, pressures, sound speeds).

The oracle is the full evaluation of the same state with the new velocities and
fields: where its density stage gives the same rho (and h: started at the converged h,
the solve keeps it), the pass's outputs must equal it bit for bit, and the pair
passes' outputs must be left as the host had them.  Negative controls: the outputs
before the call differ from that evaluation's (the call does something), and a model
whose energy needs a pair sum (self-gravity) has no such entry point.
"""

import numpy as np
import pytest
from test_codegen_subset import TOL, _converged, _model, _state

from lagrange2c.emit.codegen import _density_outputs
from lagrange2c.emit.driver import outputs_pass

NO_PARTICLE = 2**63


def _call(model, cols, outputs, threads=1, p_null=False):
    """NAME_evaluate_outputs on the columns and output arrays; returns (code, error index)."""
    compiled, name = model.compiled, model.name
    ffi = compiled.ffi
    p = ffi.new(f"{name}_particles *")
    p.n = len(cols["m"])
    keep = []
    for field, arr in {**cols, **outputs}.items():
        keep.append(ffi.from_buffer("double[]", arr))
        setattr(p, field, keep[-1])
    opt = ffi.new(f"{name}_options *")
    opt.num_threads = threads
    bad = ffi.new("size_t *", NO_PARTICLE)
    code = getattr(compiled.lib, f"{name}_evaluate_outputs")(ffi.NULL if p_null else p, opt, bad)
    return code, bad[0]


def _outputs(model):
    eqs = model.equations
    found = outputs_pass(eqs.passes, eqs.arrays, _density_outputs(eqs))
    assert found is not None
    return found


def _moved(model, cols, seed=5):
    """The same positions (and h) with other velocities and input fields."""
    rng = np.random.default_rng(seed)
    axes = "xyz"[: model.equations.dimension]
    new = {k: v.copy() for k, v in cols.items()}
    for a in axes:
        new["v" + a] = cols["v" + a] + rng.normal(0.0, 0.3, len(cols["m"]))
    for a in model.equations.arrays_with_role("input"):
        if a.name not in {"m", "h", *axes, *(f"v{b}" for b in axes)}:
            new[a.name] = cols[a.name] * rng.uniform(0.8, 1.2, len(cols["m"]))
    return new


@pytest.mark.parametrize("name,threads", [("polytrope_2d", 1), ("entropy_gas_1d", 1), ("entropy_gas_1d", 2)])
def test_the_outputs_pass_alone_gives_a_full_evaluations_outputs_bit_for_bit_with_new_velocities(name, threads):
    model = _model(name)
    cols = _state(model, 200)
    full = _converged(model, cols, threads=threads) if model.equations.adaptive else \
        model.compiled.evaluate_columns(cols, threads=threads)
    new = _moved(model, cols)
    want = model.compiled.evaluate_columns(new, threads=threads, h_tolerance=TOL)
    for key in ("rho", "h"):  # (the state where it must hold: the density stage unchanged)
        assert np.array_equal(want.get(key, cols["h"]), full.get(key, cols["h"])), key
    outputs = {a.name: full[a.name].copy() for a in model.equations.arrays_with_role("output")}
    inout = {a.name: new[a.name].copy() for a in model.equations.arrays_with_role("inout")}
    code, _ = _call(model, {k: v for k, v in new.items() if k not in inout}, {**outputs, **inout},
                    threads=threads)
    assert code == 0
    found = _outputs(model)
    assert "energy" in found.exact and "pressure" in found.exact
    assert found.from_rates == ("du_dt",)  # (both models: du_dt = P / rho^2 drho_dt)
    for key in found.exact:
        assert np.array_equal(outputs[key], want[key]), key  # bit for bit
    assert not np.array_equal(full["energy"], want["energy"])  # (control: the call changed them)
    for key in found.from_rates:  # (a polytrope's du_dt reads drho_dt, a pair sum of v: not claimed)
        assert not np.array_equal(outputs[key], want[key]), key
    for key in outputs:  # the pair passes' outputs: as the host had them
        if key not in found.exact + found.from_rates:
            assert np.array_equal(outputs[key], full[key]), key


def test_the_outputs_pass_refuses_a_non_finite_velocity_and_a_null_pointer_by_code():
    model = _model("polytrope_2d")
    cols = _state(model, 50)
    full = model.compiled.evaluate_columns(cols)
    outputs = {a.name: full[a.name].copy() for a in model.equations.arrays_with_role("output")}
    assert _call(model, cols, outputs, p_null=True)[0] == 1  # ERR_NULL
    cols["vx"][17] = np.nan
    code, bad = _call(model, cols, outputs)
    assert code == 3 and bad == 17  # ERR_NONFINITE_INPUT, the particle named
    assert np.array_equal(outputs["energy"], full["energy"])  # nothing half-written


def test_a_model_whose_energy_needs_a_pair_sum_has_no_outputs_pass():
    from lagrange2c.emit.codegen import emit

    model = _model("self_gravitating_blob_3d")
    eqs = model.equations
    assert any(a.name == "gravity_energy" for a in eqs.arrays)
    assert outputs_pass(eqs.passes, eqs.arrays, _density_outputs(eqs)) is None
    src = emit(eqs)
    assert "_evaluate_outputs(" not in src.cdef and "_evaluate_outputs(" not in src.source
    assert "SELF_GRAVITATING_BLOB_3D_HAS_EVALUATE_OUTPUTS 0" in src.header
    # (control: a model whose energy is per particle has it, and says so)
    poly = emit(_model("polytrope_2d").equations)
    assert "polytrope_2d_evaluate_outputs(" in poly.cdef and "POLYTROPE_2D_HAS_EVALUATE_OUTPUTS 1" in poly.header
