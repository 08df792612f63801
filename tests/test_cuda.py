"""The CUDA target without a GPU: every golden example's .cu compiles to PTX with NVRTC,
and the kernels, built as host C99 (the emulation), give the C target's results."""

import ctypes
import functools
import re
import shutil
import subprocess
import sys

import numpy as np
import pytest

from lagrange2c.api import Model
from lagrange2c.cli import main
from lagrange2c.emit.cuda import THREADS_PER_BLOCK, cuda_source, emit_cuda
from lagrange2c.errors import CompileError
from lagrange2c.run.jit import BuildOptions
from lagrange2c.run.runtime import Integrator, particle_state
from lagrange2c.verify.check import H_TOLERANCE, random_state, relative_difference
from lagrange2c.verify.golden import INTEGRATOR_VARIANTS, ROOT, _model, example_specs

GOLDEN = [p.stem for p in example_specs()]
FAST = "adaptive_polytrope_3d"  # adaptive h, 3D, a fused per-particle pass: the default suite's case
TOLERANCE = 1e-12


def nvrtc():
    from lagrange2c.run.cuda import nvrtc_version

    if nvrtc_version() is None:
        pytest.skip("NVRTC is not installed (pip install '.[cuda]')")


@functools.cache
def golden(name):
    """A golden example's model, derived once per test run (its C built without OpenMP at -O0:
    one thread gives the same sums, and the build is faster)."""
    model = _model(ROOT / "examples" / f"{name}.toml", ROOT)
    return Model(model.spec, BuildOptions(opt_flags=("-O0",), openmp=False))


@functools.cache
def variant(folder):
    from lagrange2c.simulate.driver import with_integrator

    example, dissipation = INTEGRATOR_VARIANTS[folder]
    return with_integrator(golden(example), dissipation)


def emulated(model, n, h_tolerance=H_TOLERANCE):
    from lagrange2c.run.cuda import DeviceModel, EmulatedDevice

    src = cuda_source(model.equations)
    return DeviceModel(model.equations, n, EmulatedDevice(src), src, h_tolerance=h_tolerance)


def state_of(model, n, seed):
    """Unequal masses, h and velocities (verify.check.random_state), every field set."""
    st = random_state(model.spec, n, seed=seed)
    rng = np.random.default_rng(seed + 100)
    for a in model.equations.arrays_with_role("input") + model.equations.arrays_with_role("inout"):
        if a.name not in ("m", "h") and not re.fullmatch("v?[xyz]", a.name):
            st["fields"].setdefault(a.name, rng.uniform(0.5, 1.0, n))
    return st


def per_particle(result, n):
    return {k: v for k, v in result.items() if isinstance(v, np.ndarray) and v.shape[:1] == (n,)}


def worst(got, ref):
    diffs = relative_difference(got, ref)
    return max(diffs.values()), diffs


# ------------------------------------------------------------------ NVRTC
@pytest.mark.parametrize("name", GOLDEN)
def test_every_golden_example_compiles_to_ptx_with_nvrtc_without_a_warning(name):
    nvrtc()
    from lagrange2c.run.cuda import compile_ptx

    src = cuda_source(golden(name).equations)
    ptx, _ = compile_ptx(src, strict=True)  # (a warning fails it)
    entries = set(re.findall(r"\.entry\s+(\w+)", ptx))
    assert entries == {f"{name}_{k.name}" for k in src.kernels}
    assert ".target sm_90" in ptx and ".f64" in ptx  # (double precision)
    assert ptx.count(f".maxntid {THREADS_PER_BLOCK}, 1, 1") == len(entries)  # (the launch bounds)


def test_a_second_compile_comes_from_the_cache_a_tampered_entry_is_rebuilt_and_cache_clear_removes_it(
        tmp_path, monkeypatch):
    nvrtc()
    monkeypatch.setenv("LAGRANGE2C_CACHE_DIR", str(tmp_path / "cache"))  # (clear_cache: not the run's)
    from lagrange2c.run.cuda import compile_ptx, pathname
    from lagrange2c.run.jit import clear_cache

    src = cuda_source(golden(FAST).equations)
    first, _ = compile_ptx(src)
    again, cached = compile_ptx(src)
    assert cached and again == first
    pathname(src).write_text(first.replace(".version", ".version 0.0 //"))  # its sidecar now disagrees
    rebuilt, cached = compile_ptx(src)
    assert not cached and rebuilt == first
    clear_cache()  # (`lagrange2c cache clear`)
    assert not pathname(src).exists() and not pathname(src).with_name(pathname(src).name + ".sha256").exists()
    assert not compile_ptx(src)[1]


def test_an_nvrtc_compile_leaves_python_s_shared_one_byte_objects_alone(tmp_path, monkeypatch):
    """NVRTC writes its log and PTX into the buffers it is given; a buffer of `b" " * 1`
    (an empty log) is CPython's shared b" ", and a NUL written there once turned the
    spaces of every later emitted C file of the process into NULs."""
    nvrtc()
    monkeypatch.setenv("LAGRANGE2C_CACHE_DIR", str(tmp_path / "cache"))  # (a real compile)
    from lagrange2c.run.cuda import compile_ptx

    compile_ptx(cuda_source(golden("polytrope_1d").equations))
    assert bytes([32]) == b" " and b"a b".split(b" ") == [b"a", b"b"]


def test_a_source_nvrtc_rejects_is_one_compile_error_line():
    nvrtc()
    import dataclasses

    from lagrange2c.run.cuda import compile_ptx

    src = cuda_source(golden("polytrope_1d").equations)
    broken = dataclasses.replace(src, cu=src.cu + "\nL2C_KERNEL void broken(void) { undeclared = 1; }\n")
    with pytest.raises(CompileError) as err:
        compile_ptx(broken)
    assert "NVRTC" in str(err.value) and "undeclared" in str(err.value) and "\n" not in str(err.value)


# ----------------------------------------------------------- the emitted text
def test_emit_target_cuda_writes_the_cu_and_its_header_with_the_c_targets_pair_functions(tmp_path, capsys):
    spec = ROOT / "examples" / f"{FAST}.toml"
    assert main(["emit", str(spec), "-o", str(tmp_path), "--target", "cuda"]) == 0
    assert sorted(p.name for p in tmp_path.iterdir()) == [f"{FAST}.cu", f"{FAST}_cuda.h"]
    cu = (tmp_path / f"{FAST}.cu").read_text()
    c = golden(FAST).source.source
    # the pair functions are the C target's, printed once from the loop IR (not re-derived)
    # (the C's loops over a pass's buffered pairs, L2C_PAIR_FUNCTION too, are not the .cu's)
    pairs = re.findall(r"L2C_PAIR_FUNCTION void \w+_pair\(.*?\n}\n", c, flags=re.S)
    assert len(pairs) == 2 and all(pair in cu for pair in pairs)
    assert f'#include "{FAST}_cuda.h"' in cu and "atomicAdd" in cu
    assert "__global__" in cu and not re.search(r"\bsum_\w+\s*\+=.*atomic", cu)  # (gather: no atomic sums)


def test_emit_target_cuda_with_build_files_is_refused_and_writes_nothing(tmp_path, capsys):
    spec = ROOT / "examples" / "polytrope_1d.toml"
    assert main(["emit", str(spec), "-o", str(tmp_path), "--target", "cuda", "--build", "make"]) == 2
    assert list(tmp_path.iterdir()) == []
    assert "--target cuda" in capsys.readouterr().err


def test_the_python_emitter_writes_the_same_files(tmp_path):
    src = emit_cuda(golden(FAST), tmp_path)
    assert {p.name: p.read_text() for p in tmp_path.iterdir()} == src.files()


@pytest.mark.skipif(not shutil.which("gcc"), reason="needs gcc")
def test_the_host_emulation_is_warning_free_c99(tmp_path):
    src = cuda_source(golden(FAST).equations)
    for name, text in src.emulation_files().items():
        (tmp_path / name).write_text(text)
    proc = subprocess.run(["gcc", "-std=c99", "-Wall", "-Wextra", "-Wshadow", "-Werror", "-pedantic",
                           "-fsyntax-only", f"{FAST}_emulation.c"], cwd=tmp_path, capture_output=True,
                          text=True)
    assert proc.returncode == 0, proc.stderr


# --------------------------------------------------- lowered from the loop IR
def pass_nodes(name, pass_name):
    """The C target's PassFunction of a pass, and the geometry, as the CUDA printer reads them."""
    from lagrange2c.emit import codegen

    ctx = codegen.render_context(golden(name).equations)
    return next(fn for fn in ctx["pass_ir"] if fn.name == f"{name}_{pass_name}"), ctx["geometry"]


def test_a_pass_kernel_is_printed_from_the_pass_nodes_so_a_load_changed_there_is_changed_in_the_kernel():
    import dataclasses

    from lagrange2c.emit.cuda.printer import pass_kernel

    fn, geometry = pass_nodes(FAST, "force_pass")
    assert "    const double m_i = p_m[i];" in pass_kernel("force_pass", fn, geometry).body
    loads = tuple(dataclasses.replace(ld, pointer="p_h") if ld.target == "m_i" else ld for ld in fn.loop.loads)
    body = pass_kernel("force_pass", dataclasses.replace(fn, loop=dataclasses.replace(fn.loop, loads=loads)),
                       geometry).body
    assert "    const double m_i = p_h[i];" in body and "    const double m_i = p_m[i];" not in body


def test_the_device_lowers_the_candidate_loop_inside_the_newton_iteration_and_drops_the_subset_guards():
    from lagrange2c.emit import cprint
    from lagrange2c.emit.cuda.printer import pass_kernel

    fn, geometry = pass_nodes(FAST, "density_pass")
    c = "\n".join(cprint.pass_function(fn, geometry))
    kernel = pass_kernel("density_pass", fn, geometry)
    cu = "\n".join(kernel.body)
    assert kernel.iterates and kernel.fused == "particle_pass"
    # the C target's candidates: host lists or its cell rows; the device's: its own cells, in the iteration
    assert "ctx->nb" in c and "l2c_cell_range" in c and "ctx->nb" not in cu and "l2c_" not in cu
    newton = cu.index("for (int iteration = 0;")
    assert newton < cu.index(f"{FAST}_cell_span(grid, 0, 0, x_i, radius_i") < cu.index("\n        h_residual = ")
    assert "if (ctx->fuse_particle_pass) {" in cu and "if (!ctx->fuse_particle_pass) p_rho[i] = rho_i;" in cu
    # every particle is evaluated on the device: a subset's passive guard (a per-particle pass's) is gone
    fn, geometry = pass_nodes(FAST, "particle_pass")
    c = "\n".join(cprint.pass_function(fn, geometry))
    cu = "\n".join(pass_kernel("particle_pass", fn, geometry).body)
    assert "if (!(ctx->passive && ctx->passive[i])) out_pressure[oi] = pressure_i;" in c
    assert "ctx->passive" not in cu and "\n    out_pressure[oi] = pressure_i;" in cu


def test_a_pair_once_pass_function_has_no_device_kernel_one_value_error_line():
    from lagrange2c.emit.cuda.lower import pass_body

    fn, geometry = pass_nodes("pair_once_polytrope_3d", "force_pass_once")
    with pytest.raises(ValueError, match="pair_once_polytrope_3d_force_pass_once: the device lowers one loop"
                                         " over the particles, not PairOnce"):
        pass_body(fn, geometry)


# ------------------------------------------------------- numerics on the CPU
def check_against_c(model, n=300, seed=3):
    st = state_of(model, n, seed)
    device = emulated(model, n)
    got = per_particle(device.evaluate_state(st["x"], st["v"], st["m"], st["h"], st["fields"]), n)
    ref = per_particle(model.evaluate(st["x"], st["v"], st["m"], st["h"], st["fields"], threads=1,
                                      h_tolerance=H_TOLERANCE), n)
    assert set(got) == set(ref)
    largest, diffs = worst(got, ref)
    assert largest <= TOLERANCE, diffs
    return st, device, got


def test_the_emulated_kernels_give_the_c_targets_results_on_the_adaptive_3d_golden_model():
    model = golden(FAST)
    st, device, got = check_against_c(model)
    # negative control: the same comparison sees one particle's mass changed by 1e-9
    m = st["m"].copy()
    m[7] *= 1 + 1e-9
    other = per_particle(model.evaluate(st["x"], st["v"], m, st["h"], st["fields"], threads=1,
                                        h_tolerance=H_TOLERANCE), len(m))
    assert worst(got, other)[0] > 10 * TOLERANCE


def test_a_kernel_reach_beyond_half_the_periodic_box_is_one_evaluation_error_line():
    from lagrange2c.errors import EvaluationError

    model = golden("periodic_polytrope_2d")
    st = state_of(model, 100, seed=2)
    device = emulated(model, 100)
    with pytest.raises(EvaluationError) as err:
        device.evaluate_state(st["x"], st["v"], st["m"], np.full(100, 0.3), st["fields"])
    assert "periodic box side is shorter than twice the kernel reach" in str(err.value)
    assert "\n" not in str(err.value)
    # the same device evaluates a valid state afterwards (the status is cleared per evaluation)
    out = device.evaluate_state(st["x"], st["v"], st["m"], st["h"], st["fields"])
    assert np.all(np.isfinite(out["a"]))


def test_an_infinite_position_on_the_device_is_a_bad_extent_not_a_hang():
    """What the integrator could leave there (the host refuses it in a state it uploads)."""
    from lagrange2c.errors import EvaluationError

    model = golden(FAST)
    st = state_of(model, 50, seed=1)
    device = emulated(model, 50)
    cols = particle_state(model.equations, st["x"], st["v"], st["m"], st["h"], st["fields"])
    cols["x"][3] = np.inf
    device.upload(cols)
    device.clear_status()
    device.evaluate()
    with pytest.raises(EvaluationError, match="extent is not finite"):
        device.check("evaluation")


@pytest.mark.slow
@pytest.mark.parametrize("name", [g for g in GOLDEN if g != FAST])
def test_the_emulated_kernels_give_the_c_targets_results_on_every_golden_model(name):
    check_against_c(golden(name))


def integrate_both(model, cols, t_stop, steps):
    from lagrange2c.run.cuda import DeviceIntegrator

    n = len(cols["m"])
    device = DeviceIntegrator(emulated(model, n), cols, chunk=4)
    c = Integrator(model.compiled, cols, threads=1, h_tolerance=H_TOLERANCE)
    for integ in (device, c):  # (two calls, as the scene driver makes them between snapshots)
        integ.advance(t_stop / 2, max_steps=steps // 2)
        integ.advance(t_stop, max_steps=steps - integ.steps)
    ref, got = c.state(), device.state()
    assert (device.steps, got["t"]) == (c.steps, pytest.approx(ref["t"], rel=1e-13))
    assert set(got) == set(ref)
    return worst(per_particle(got, n), per_particle(ref, n))


@pytest.mark.slow
@pytest.mark.parametrize("folder", sorted(INTEGRATOR_VARIANTS))
def test_the_device_leapfrog_follows_the_c_integrator_step_for_step(folder):
    model = variant(folder)
    st = state_of(model, 200, seed=5)
    cols = particle_state(model.equations, st["x"], st["v"], st["m"], st["h"], st["fields"])
    largest, diffs = integrate_both(model, cols, t_stop=0.01, steps=12)
    assert largest <= TOLERANCE, diffs


@pytest.mark.slow
@pytest.mark.parametrize("scene,n", [("sedov_3d", 12), ("sod", 200), ("gresho", 24)])
def test_scene_states_with_unequal_masses_evaluate_and_step_as_in_c(scene, n):
    """A scene's model and initial state (n: its resolution; adaptive h, dissipation), masses
    made unequal."""
    from lagrange2c.simulate import scenes
    from lagrange2c.simulate.driver import scene_model

    sc = scenes.get(scene)
    state = sc.initial(n)
    model = scene_model(sc, state, BuildOptions(opt_flags=("-O0",), openmp=False))
    rng = np.random.default_rng(11)
    fields = {k: np.asarray(v, dtype=float) for k, v in state.items() if k not in ("x", "v", "m", "h")}
    names = {a.name for a in model.equations.arrays}
    if "alpha" in names:
        fields.setdefault("alpha", np.full(len(state["m"]), 1.0))
    cols = particle_state(model.equations, state["x"], state["v"],
                          state["m"] * rng.uniform(0.8, 1.25, len(state["m"])), state["h"],
                          {k: v for k, v in fields.items() if k in names})
    largest, diffs = integrate_both(model, cols, t_stop=sc.t_end, steps=5)
    assert largest <= TOLERANCE, diffs


def test_the_device_runtime_says_in_one_line_when_there_is_no_gpu():
    from lagrange2c.run.cuda import CudaDevice, CudaUnavailable

    src = cuda_source(golden("polytrope_1d").equations)
    try:
        CudaDevice(src)
    except CudaUnavailable as exc:
        assert "\n" not in str(exc)
    else:
        pytest.skip("a CUDA device is present")


class FakeDriver:
    """The CUDA driver calls CudaDevice makes, on host memory, each launch run by the host
    emulation: CudaDevice's own code (PTX loading, allocation, copies, the packing of the
    kernel argument, the grid size) is then exercised without a GPU."""

    class CUdevice_attribute:
        CU_DEVICE_ATTRIBUTE_COMPUTE_CAPABILITY_MAJOR = "major"
        CU_DEVICE_ATTRIBUTE_COMPUTE_CAPABILITY_MINOR = "minor"

    def __init__(self, emulation):
        self.emulation, self.memory, self.launches = emulation, {}, []

    def cuInit(self, flags):
        return (0,)

    def cuDeviceGet(self, ordinal):
        return 0, ordinal

    def cuDevicePrimaryCtxRetain(self, dev):
        return 0, "context"

    def cuCtxSetCurrent(self, ctx):
        return (0,)

    def cuDeviceGetName(self, size, dev):
        return 0, b"Fake GPU".ljust(size, b"\0")

    def cuDeviceGetAttribute(self, attr, dev):
        return 0, {"major": 9, "minor": 0}[attr]

    def cuModuleLoadData(self, image):
        self.entries = set(re.findall(r"\.entry\s+(\w+)", bytes(image).decode()))
        return 0, "module"

    def cuModuleGetFunction(self, module, name):
        assert name.decode() in self.entries
        return 0, name.decode()

    def cuMemAlloc(self, nbytes):
        buf = np.zeros(nbytes, dtype=np.uint8)
        self.memory[buf.ctypes.data] = buf
        return 0, buf.ctypes.data

    def cuMemsetD8(self, ptr, value, nbytes):
        self.memory[ptr][:nbytes] = value
        return (0,)

    def cuMemcpyHtoD(self, dst, src, nbytes):
        ctypes.memmove(dst, src, nbytes)
        return (0,)

    def cuMemcpyDtoH(self, dst, src, nbytes):
        ctypes.memmove(dst, src, nbytes)
        return (0,)

    def cuLaunchKernel(self, f, gx, gy, gz, bx, by, bz, shared, stream, params, extra):
        argument = ctypes.cast(params, ctypes.POINTER(ctypes.c_void_p))[0]  # kernelParams[0]
        d = ctypes.cast(argument, ctypes.POINTER(ctypes.c_uint64))[0]  # the kernel's one argument
        assert (by, bz, gy, gz, bx) == (1, 1, 1, 1, THREADS_PER_BLOCK)
        self.launches.append(f)
        self.emulation.launch(f.removeprefix(self.emulation.name + "_"), gx * bx, d)
        return (0,)

    def cuCtxSynchronize(self):
        return (0,)

    def cuMemFree(self, ptr):
        self.memory.pop(ptr)
        return (0,)


def test_the_gpu_runtime_s_driver_calls_give_the_c_targets_results_on_a_fake_driver(monkeypatch):
    nvrtc()
    import cuda.bindings

    from lagrange2c.run.cuda import CudaDevice, DeviceModel, EmulatedDevice

    model = golden(FAST)
    src = cuda_source(model.equations)
    fake = FakeDriver(EmulatedDevice(src))
    monkeypatch.setattr(cuda.bindings, "driver", fake, raising=False)
    monkeypatch.setitem(sys.modules, "cuda.bindings.driver", fake)
    device = CudaDevice(src)
    assert device.description == "Fake GPU"
    st = state_of(model, 300, seed=8)
    got = per_particle(DeviceModel(model.equations, 300, device, src, h_tolerance=H_TOLERANCE)
                       .evaluate_state(st["x"], st["v"], st["m"], st["h"], st["fields"]), 300)
    ref = per_particle(model.evaluate(st["x"], st["v"], st["m"], st["h"], st["fields"], threads=1,
                                      h_tolerance=H_TOLERANCE), 300)
    assert worst(got, ref)[0] <= TOLERANCE
    assert fake.launches[:2] == [f"{FAST}_bounds_partial", f"{FAST}_grid_setup"]
    device.close()
    assert fake.memory == {}


def fake_gpu(monkeypatch, model):
    """CudaDevice on a FakeDriver whose launches run the host emulation of ``model``'s kernels."""
    import cuda.bindings

    from lagrange2c.run.cuda import EmulatedDevice

    fake = FakeDriver(EmulatedDevice(cuda_source(model.equations)))
    monkeypatch.setattr(cuda.bindings, "driver", fake, raising=False)
    monkeypatch.setitem(sys.modules, "cuda.bindings.driver", fake)
    return fake


@pytest.mark.slow
def test_run_device_cuda_takes_the_c_runs_steps_to_the_same_snapshots(monkeypatch, tmp_path):
    """`lagrange2c run sod --device cuda` (on the fake driver) against the same run in C."""
    nvrtc()
    from lagrange2c.simulate import scenes
    from lagrange2c.simulate.driver import run_scene, scene_model

    sc = scenes.get("sod")
    fake = fake_gpu(monkeypatch, scene_model(sc, sc.initial(100)))
    args = ["run", "sod", "--particles", "100", "--t-end", "0.004", "--threads", "1"]
    assert main(args + ["--device", "cuda", "--out", str(tmp_path / "gpu")]) == 0
    assert sum(f.endswith("_kick_drift") for f in fake.launches) > 2  # (the steps ran on the "GPU")
    assert main(args + ["--out", str(tmp_path / "c")]) == 0
    import json

    gpu, c = (json.loads((tmp_path / k / "summary.json").read_text()) for k in ("gpu", "c"))
    assert gpu["steps"] == c["steps"] > 2 and gpu["t_end"] == pytest.approx(c["t_end"], rel=1e-13)
    assert gpu["energy_rel_error"] == pytest.approx(c["energy_rel_error"], rel=1e-6, abs=1e-13)
    # the snapshots, particle by particle (through the Python API: the same run_scene, h solved to 1e-14
    # on both sides; at the CLI's 1e-10 a re-solved h differs by that much)
    kw = dict(n=100, t_end=0.004, threads=1, write_files=False, h_tolerance=H_TOLERANCE)
    got = run_scene(sc, device="cuda", **kw)["_snapshots"][-1]
    ref = run_scene(sc, **kw)["_snapshots"][-1]
    fields = {k: v for k, v in per_particle(ref, len(ref["m"])).items() if k != "fixed"}
    largest, diffs = worst({k: got[k] for k in fields}, fields)
    assert largest <= TOLERANCE, diffs


@pytest.mark.slow
def test_run_device_cuda_without_a_gpu_is_one_error_line_and_writes_nothing(tmp_path, capsys):
    from lagrange2c.run.cuda import gpu_unavailable

    if gpu_unavailable() is None:
        pytest.skip("a CUDA device is present")
    out = tmp_path / "run"
    assert main(["run", "sod", "--particles", "50", "--device", "cuda", "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "CUDA" in err and not out.exists()
