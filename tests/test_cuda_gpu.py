"""The CUDA target on a GPU (marked gpu: skipped without a device; benchmarks/gpu/run.sh
runs them): the device's results are the C target's, to round-off."""

import functools

import numpy as np
import pytest

from lagrange2c.emit.cuda import cuda_source
from lagrange2c.run.runtime import Integrator, particle_state
from lagrange2c.verify.check import H_TOLERANCE, random_state, relative_difference
from lagrange2c.verify.golden import INTEGRATOR_VARIANTS, ROOT, _model


def _unavailable():
    from lagrange2c.run.cuda import gpu_unavailable

    return gpu_unavailable()


REASON = _unavailable()
pytestmark = [pytest.mark.gpu, pytest.mark.skipif(REASON is not None, reason=f"needs a GPU: {REASON}")]
TOLERANCE = 1e-12


@functools.cache
def device_for(name):
    """A golden example's model, its CUDA source and a CudaDevice running it."""
    from lagrange2c.run.cuda import CudaDevice

    model = _model(ROOT / "examples" / f"{name}.toml", ROOT)
    src = cuda_source(model.equations)
    return model, src, CudaDevice(src)


def per_particle(result, n):
    return {k: v for k, v in result.items() if isinstance(v, np.ndarray) and v.shape[:1] == (n,)}


@pytest.mark.parametrize("name,n", [("adaptive_polytrope_3d", 20000), ("periodic_polytrope_2d", 5000),
                                    ("entropy_gas_1d", 2000), ("pair_once_polytrope_3d", 20000)])
def test_the_gpu_gives_the_c_targets_results(name, n):
    from lagrange2c.run.cuda import DeviceModel

    model, src, device = device_for(name)
    st = random_state(model.spec, n, seed=4)
    dm = DeviceModel(model.equations, n, device, src, h_tolerance=H_TOLERANCE)
    got = per_particle(dm.evaluate_state(st["x"], st["v"], st["m"], st["h"], st["fields"]), n)
    ref = per_particle(model.evaluate(st["x"], st["v"], st["m"], st["h"], st["fields"],
                                      h_tolerance=H_TOLERANCE), n)
    diffs = relative_difference(got, ref)
    assert max(diffs.values()) <= TOLERANCE, diffs
    # negative control: another state's results are far from these
    m = st["m"] * 1.001
    other = per_particle(model.evaluate(st["x"], st["v"], m, st["h"], st["fields"],
                                        h_tolerance=H_TOLERANCE), n)
    assert max(relative_difference(got, other).values()) > 1e-6


def test_the_gpu_leapfrog_follows_the_c_integrator():
    from lagrange2c.run.cuda import CudaDevice, DeviceIntegrator, DeviceModel
    from lagrange2c.simulate.driver import with_integrator

    example, dissipation = INTEGRATOR_VARIANTS["polytrope_2d_integrator"]
    model = with_integrator(_model(ROOT / "examples" / f"{example}.toml", ROOT), dissipation)
    st = random_state(model.spec, 4000, seed=6)
    cols = particle_state(model.equations, st["x"], st["v"], st["m"], st["h"], st["fields"])
    src = cuda_source(model.equations)
    integ = DeviceIntegrator(DeviceModel(model.equations, 4000, CudaDevice(src), src), cols, chunk=8)
    integ.advance(0.01, max_steps=20)
    c = Integrator(model.compiled, cols, h_tolerance=H_TOLERANCE)
    c.advance(0.01, max_steps=20)
    assert integ.steps == c.steps > 1
    ref, got = c.state(), integ.state()
    diffs = relative_difference(per_particle(got, 4000), per_particle(ref, 4000))
    assert max(diffs.values()) <= TOLERANCE, diffs
