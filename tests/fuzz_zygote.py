"""Imported once by the fuzzer's fork server (tests/fuzz_harness.py): the modules and
symbolic caches every case needs, so that a forked case starts in milliseconds."""

import h5py  # noqa: F401
import numpy  # noqa: F401

import lagrange2c.cli  # noqa: F401
from lagrange2c import api  # noqa: F401
from lagrange2c.front.spec import _builtin_kernel
from lagrange2c.simulate import driver as simulate  # noqa: F401
from lagrange2c.simulate.scenes import SCENES
from lagrange2c.studies import demo, report, stability  # noqa: F401

# Built-in kernels are normalised by SymPy integration once per process: do it here,
# for the fuzz model and the scenes, instead of once per case.
for _scene in SCENES.values():
    _scene.model_spec()
_builtin_kernel(1, "cubic_spline")
