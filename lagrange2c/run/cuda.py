"""The CUDA target at run time: NVRTC to PTX (cached), and the state on a device.

Two devices run the same kernels through the same driver code (:class:`DeviceModel`,
:class:`DeviceIntegrator`): :class:`CudaDevice`, a GPU through cuda-python's driver
API, and :class:`EmulatedDevice`, the .cu file built as host C99 (its kernels called
thread by thread), which is how the numerics are tested on machines without a GPU.

Why cuda-python rather than CuPy: the kernels take one pointer and the state is a
handful of raw allocations, so the driver API (``cuModuleLoadData``,
``cuLaunchKernel``, ``cuMemcpy*``) is all that is needed; cuda-python is NVIDIA's thin
binding to it and NVRTC, a small wheel with no array library, while CuPy would bring
its own array type, memory pool and a build per CUDA version for the same five calls.
Both are optional: ``pip install 'lagrange2c[cuda]'``; nothing on the CPU path imports
this module.
"""

from __future__ import annotations

import ctypes
import hashlib
import json
import pathlib

import cffi
import numpy as np

from lagrange2c import __version__
from lagrange2c.emit.cuda import PARTIAL_WIDTH, STATUS_BITS, THREADS_PER_BLOCK, CudaSource, cuda_source
from lagrange2c.errors import CompileError, EvaluationError, Lagrange2cError
from lagrange2c.fileio import write_text
from lagrange2c.ir import symbols as S
from lagrange2c.ir.equations import Equations
from lagrange2c.run import jit
from lagrange2c.run.runtime import Integrator, particle_state, totals

#: PTX for Hopper (H100, H200) by default: the driver JIT-compiles it for newer cards too
DEFAULT_ARCH = "compute_90"
PARTIALS = 4096  # threads of the chunked reductions (the same on every device: same sums)


class CudaUnavailable(Lagrange2cError):
    """NVRTC or a GPU (driver, device) is not there: ``pip install 'lagrange2c[cuda]'``."""


# ------------------------------------------------------------------------ NVRTC
def _nvrtc():
    try:
        from cuda.bindings import nvrtc
    except ImportError:
        try:
            from cuda import nvrtc  # (cuda-python < 12.6)
        except ImportError:
            raise CudaUnavailable("NVRTC is not installed: pip install 'lagrange2c[cuda]' "
                                  "(cuda-python and nvidia-cuda-nvrtc-cu12)") from None
    return nvrtc


def nvrtc_version() -> tuple[int, int] | None:
    """NVRTC's (major, minor), or None when it cannot be loaded."""
    try:
        nvrtc = _nvrtc()
        err, major, minor = nvrtc.nvrtcVersion()
    except (CudaUnavailable, RuntimeError, OSError):
        return None
    return (major, minor) if int(err) == 0 else None


def _check(nvrtc, result, what, prog=None):
    err = result[0] if isinstance(result, tuple) else result
    if int(err) == 0:
        return result[1:] if isinstance(result, tuple) else ()
    log = _log(nvrtc, prog) if prog is not None else ""
    first = next((x.strip() for x in log.splitlines() if "error" in x), log.strip()[:200])
    raise CompileError(f"NVRTC: {what} failed ({err}): {first}")


def _log(nvrtc, prog) -> str:
    _, size = nvrtc.nvrtcGetProgramLogSize(prog)
    # a fresh, writable buffer: NVRTC writes into it, and `b" " * 1` would be CPython's
    # shared one-byte object (writing a NUL there corrupted every later b" " of the process)
    buf = bytearray(size)
    nvrtc.nvrtcGetProgramLog(prog, buf)
    return bytes(buf).decode(errors="replace").rstrip("\x00")


def _nvrtc_compile(src: CudaSource, arch: str, options: tuple[str, ...], strict: bool) -> str:
    nvrtc = _nvrtc()
    header = src.files()[f"{src.name}_cuda.h"].encode()
    (prog,) = _check(nvrtc, nvrtc.nvrtcCreateProgram(src.cu.encode(), f"{src.name}.cu".encode(), 1,
                                                      [header], [f"{src.name}_cuda.h".encode()]),
                     "creating the program")
    try:
        opts = [f"--gpu-architecture={arch}".encode(), b"--std=c++17", *(o.encode() for o in options)]
        _check(nvrtc, nvrtc.nvrtcCompileProgram(prog, len(opts), opts), f"compiling {src.name}.cu", prog)
        warning = next((x.strip() for x in _log(nvrtc, prog).splitlines() if "warning" in x), None)
        if strict and warning:  # (the emitted code is warning-free, as its C is under -Werror)
            raise CompileError(f"NVRTC: compiling {src.name}.cu warned: {warning}")
        (size,) = _check(nvrtc, nvrtc.nvrtcGetPTXSize(prog), "sizing the PTX")
        ptx = bytearray(size)  # (writable, as the log's)
        _check(nvrtc, nvrtc.nvrtcGetPTX(prog, ptx), "reading the PTX")
    finally:
        nvrtc.nvrtcDestroyProgram(prog)
    return bytes(ptx).rstrip(b"\x00").decode()


def _ptx_key(src: CudaSource, arch: str, options: tuple[str, ...], strict: bool = False) -> str:
    key = {"files": sorted(src.files().items()), "arch": arch, "options": list(options), "strict": strict,
           "nvrtc": nvrtc_version(), "lagrange2c": __version__}
    return hashlib.sha256(json.dumps(key, sort_keys=True).encode()).hexdigest()[:16]


def _entry(src: CudaSource, arch: str, options: tuple[str, ...], strict: bool) -> str:
    """The cache entry's stem: named as run.jit names a module's files, so that
    ``lagrange2c cache clear`` (jit.clear_cache) removes the PTX with the modules."""
    return f"_l2c_{src.name}_{_ptx_key(src, arch, options, strict)}"


def compile_ptx(src: CudaSource, arch: str = DEFAULT_ARCH, options: tuple[str, ...] = (),
                strict: bool = False) -> tuple[str, bool]:
    """(the PTX of ``src``, whether it came from the cache); ``strict``: a warning is a
    CompileError (the tests' setting).  Cached like the C build (run.jit, whose helpers
    these are): keyed by the sources' hash, NVRTC's version and the options, in a cache
    only its user can write, checked against a SHA-256 sidecar, written atomically and
    under a per-entry lock."""
    root = jit.cache_dir()
    jit.prepare(root)
    stem = _entry(src, arch, options, strict)
    path, sidecar = root / f"{stem}-cuda.ptx", root / f"{stem}-cuda.ptx.sha256"
    if jit.verified(path, sidecar):
        return path.read_text(), True
    with jit._build_lock, jit.lock(root / "locks" / f"{stem}.lock"):
        if jit.verified(path, sidecar):
            return path.read_text(), True
        ptx = _nvrtc_compile(src, arch, options, strict)
        jit.remove(path)  # (a directory or link in its place)
        jit.write_sidecar(sidecar, ptx.encode(), path.name)  # (first: a reader of the PTX sees its hash)
        write_text(path, ptx)
    return ptx, False


# ---------------------------------------------------------------------- devices
class EmulatedDevice:
    """The kernels built as host C99 (``CudaSource.emulation_files``) and run one
    thread after another; "device memory" is host memory."""

    def __init__(self, src: CudaSource):
        files = src.emulation_files()
        lib = jit.build(f"{src.name}_cudaemu", files, src.emulation_cdef(),
                        jit.BuildOptions(opt_flags=("-O1",), openmp=False),
                        main=f"{src.name}_emulation.c")
        self.ffi, self.lib, self.name = lib.ffi, lib.lib, src.name
        self._memory: dict[int, np.ndarray] = {}
        self._kernels = {k.name: getattr(self.lib, f"{src.name}_host_{k.name}") for k in src.kernels}
        self.description = "host emulation (C99)"

    def alloc(self, nbytes: int) -> int:
        buf = np.zeros(max(int(nbytes), 8), dtype=np.uint8)
        self._memory[buf.ctypes.data] = buf
        return buf.ctypes.data

    def upload(self, address: int, data: bytes | np.ndarray) -> None:
        raw = np.frombuffer(data, dtype=np.uint8) if isinstance(data, (bytes, bytearray)) else \
            np.ascontiguousarray(data).view(np.uint8).reshape(-1)
        ctypes.memmove(address, raw.ctypes.data, raw.nbytes)

    def download(self, address: int, out: np.ndarray) -> np.ndarray:
        ctypes.memmove(out.ctypes.data, address, out.nbytes)
        return out

    def launch(self, kernel: str, threads: int, device_struct: int) -> None:
        self._kernels[kernel](self.ffi.cast(f"{self.name}_device *", device_struct), threads)

    def synchronize(self) -> None:
        pass


def gpu_unavailable() -> str | None:
    """Why no CUDA device can be used here (no cuda-python, no driver, no device), or None."""
    try:
        from cuda.bindings import driver
    except ImportError:
        return "cuda-python is not installed"
    try:
        (err,) = driver.cuInit(0)
        if int(err) == 0:
            err, count = driver.cuDeviceGetCount()
            if int(err) == 0 and count > 0:
                return None
        return f"no CUDA device ({err})"
    except Exception as exc:  # (no driver library: cuda-python raises its own types)
        return f"no CUDA driver: {jit._first_line(exc)}"


class CudaDevice:
    """A GPU through the CUDA driver API (cuda-python); needs a GPU and its driver."""

    def __init__(self, src: CudaSource, ordinal: int = 0):
        try:
            from cuda.bindings import driver
        except ImportError:
            try:
                from cuda import cuda as driver  # (cuda-python < 12.6)
            except ImportError:
                raise CudaUnavailable("cuda-python is not installed: "
                                      "pip install 'lagrange2c[cuda]'") from None
        self.driver = driver
        try:
            self._call(driver.cuInit(0), "cuInit")
        except Exception as exc:  # (no driver library: cuda-python raises its own types)
            raise CudaUnavailable(f"no CUDA device: {jit._first_line(exc)}") from None
        (self.dev,) = self._call(driver.cuDeviceGet(ordinal), "cuDeviceGet")
        (self.context,) = self._call(driver.cuDevicePrimaryCtxRetain(self.dev), "cuDevicePrimaryCtxRetain")
        self._call(driver.cuCtxSetCurrent(self.context), "cuCtxSetCurrent")
        (name,) = self._call(driver.cuDeviceGetName(64, self.dev), "cuDeviceGetName")
        self.description = name.split(b"\x00")[0].decode()
        major = self.attribute("CU_DEVICE_ATTRIBUTE_COMPUTE_CAPABILITY_MAJOR")
        minor = self.attribute("CU_DEVICE_ATTRIBUTE_COMPUTE_CAPABILITY_MINOR")
        ptx, _ = compile_ptx(src, arch=f"compute_{major}{minor}")
        (self.module,) = self._call(driver.cuModuleLoadData(ptx.encode() + b"\x00"), "cuModuleLoadData")
        self._kernels = {k.name: self._call(driver.cuModuleGetFunction(
            self.module, f"{src.name}_{k.name}".encode()), f"cuModuleGetFunction {k.name}")[0]
            for k in src.kernels}
        self._allocations: list = []

    def _call(self, result, what):
        err, *rest = result if isinstance(result, tuple) else (result,)
        if int(err) != 0:
            raise EvaluationError(f"CUDA: {what} failed ({err})")
        return rest

    def attribute(self, name: str) -> int:
        attr = getattr(self.driver.CUdevice_attribute, name)
        return int(self._call(self.driver.cuDeviceGetAttribute(attr, self.dev), name)[0])

    def alloc(self, nbytes: int) -> int:
        (ptr,) = self._call(self.driver.cuMemAlloc(max(int(nbytes), 8)), "cuMemAlloc")
        self._allocations.append(ptr)
        self._call(self.driver.cuMemsetD8(ptr, 0, max(int(nbytes), 8)), "cuMemsetD8")
        return int(ptr)

    def upload(self, address: int, data: bytes | np.ndarray) -> None:
        raw = np.frombuffer(data, dtype=np.uint8) if isinstance(data, (bytes, bytearray)) else \
            np.ascontiguousarray(data).view(np.uint8).reshape(-1)
        self._call(self.driver.cuMemcpyHtoD(address, raw.ctypes.data, raw.nbytes), "cuMemcpyHtoD")

    def download(self, address: int, out: np.ndarray) -> np.ndarray:
        self._call(self.driver.cuMemcpyDtoH(out.ctypes.data, address, out.nbytes), "cuMemcpyDtoH")
        return out

    def launch(self, kernel: str, threads: int, device_struct: int) -> None:
        arg = np.array([device_struct], dtype=np.uint64)
        params = np.array([arg.ctypes.data], dtype=np.uint64)
        blocks = max(1, -(-int(threads) // THREADS_PER_BLOCK))
        self._call(self.driver.cuLaunchKernel(self._kernels[kernel], blocks, 1, 1, THREADS_PER_BLOCK, 1, 1,
                                              0, 0, params.ctypes.data, 0), f"launching {kernel}")

    def synchronize(self) -> None:
        self._call(self.driver.cuCtxSynchronize(), "cuCtxSynchronize")

    def close(self) -> None:
        for ptr in self._allocations:
            self.driver.cuMemFree(ptr)
        self._allocations.clear()


# ---------------------------------------------------------------- the state
def _status_message(status: int) -> str:
    return "; ".join(text for bit, _, text in STATUS_BITS if status & bit)


class DeviceModel:
    """A model's state on a device: the particles in the caller's order, their copies
    in cell order, the cell list and the work arrays.  ``evaluate`` launches the
    kernels of one evaluation; nothing comes back to the host unless asked."""

    def __init__(self, eqs: Equations, n: int, device=None, src: CudaSource | None = None,
                 h_tolerance: float | None = None, partials: int = PARTIALS):
        self.equations, self.n = eqs, int(n)
        self.src = src or cuda_source(eqs)
        self.device = device if device is not None else CudaDevice(self.src)
        self.fields = [a.name for a in eqs.arrays if a.role != "work"]
        self.ffi = cffi.FFI()  # (ABI mode: only the structs' layout, shared with the C99 build)
        self.ffi.cdef(self.src.structs)
        self.capacity, self.partials = 2 * self.n + 16, int(partials)  # (device memory; C: 8 n + 16)
        dev, ffi, name, n = self.device, self.ffi, self.src.name, self.n
        d = ffi.new(f"{name}_device *")
        d.n, d.capacity, d.partials = n, self.capacity, self.partials
        self.arrays = {f: dev.alloc(8 * n) for f in self.fields}
        # (the C target's cell-ordered copies: inputs, h, and the outputs a later pass reads)
        self.sorted = {f: dev.alloc(8 * n) for f in self.src.sorted_arrays}
        for part, arrays in (("state", self.arrays), ("sorted", self.sorted)):
            getattr(d, part).n = n
            for f, addr in arrays.items():
                setattr(getattr(d, part), f, ffi.cast("double *", addr))
        for a in eqs.arrays_with_role("work"):
            setattr(d.ctx, a.name, ffi.cast("double *", dev.alloc(8 * n)))
        tolerance = h_tolerance or spec_tolerance(eqs)
        d.ctx.h_tolerance = tolerance
        d.ctx.unconverged = ffi.cast("unsigned char *", dev.alloc(n))
        for f in self.src.fused:
            setattr(d.ctx, f"fuse_{f}", 1)
        self.order = dev.alloc(8 * n)
        d.order = d.ctx.order = ffi.cast("size_t *", self.order)
        d.key = ffi.cast("long long *", dev.alloc(8 * n))
        d.count = ffi.cast("unsigned int *", dev.alloc(4 * self.capacity))
        d.start = ffi.cast("size_t *", dev.alloc(8 * (self.capacity + 1)))
        d.partial = ffi.cast("double *", dev.alloc(8 * PARTIAL_WIDTH * self.partials))
        if eqs.adaptive:
            d.cell_hmax = ffi.cast("double *", dev.alloc(8 * self.capacity))
        self.grid = dev.alloc(ffi.sizeof(f"{name}_dgrid"))
        self.clock = dev.alloc(ffi.sizeof(f"{name}_dclock"))
        self.status_address = dev.alloc(8)
        d.grid = ffi.cast(f"{name}_dgrid *", self.grid)
        d.clock = ffi.cast(f"{name}_dclock *", self.clock)
        d.status = ffi.cast("int *", self.status_address)
        self.address = dev.alloc(ffi.sizeof(f"{name}_device"))
        d.ctx.out = ffi.cast(f"{name}_dparticles *", self.address + ffi.offsetof(f"{name}_device", "state"))
        dev.upload(self.address, bytes(ffi.buffer(d)))
        self._struct = d

    def set_h_tolerance(self, tolerance: float) -> None:
        """The relative tolerance of the h solve from the next evaluation on."""
        self._struct.ctx.h_tolerance = float(tolerance)
        self.device.upload(self.address, bytes(self.ffi.buffer(self._struct)))

    def threads(self, space: str) -> int:
        return {"particles": self.n, "cells": self.capacity, "partials": self.partials, "one": 1}[space]

    def launch(self, *kernels: str) -> None:
        spaces = {k.name: k.space for k in self.src.kernels}
        for k in kernels:
            self.device.launch(k, self.threads(spaces[k]), self.address)

    def upload(self, cols: dict[str, np.ndarray]) -> None:
        for f, value in cols.items():
            self.device.upload(self.arrays[f], np.ascontiguousarray(value, dtype=np.float64))

    def download(self, names=None) -> dict[str, np.ndarray]:
        self.device.synchronize()
        return {f: self.device.download(self.arrays[f], np.empty(self.n)) for f in (names or self.fields)}

    def status(self) -> int:
        self.device.synchronize()
        return int(self.device.download(self.status_address, np.zeros(1, dtype=np.int32))[0])

    def clear_status(self) -> None:
        self.device.upload(self.status_address, np.zeros(2, dtype=np.int32))

    def check(self, what: str) -> None:
        status = self.status()
        if status:
            raise EvaluationError(f"{self.src.name} on {self.device.description}: {what}: "
                                  f"{_status_message(status)} (status {status})")

    def evaluate(self) -> None:
        """One evaluation of every pass, queued on the device (none for no particles)."""
        if self.n:
            self.launch(*self.src.evaluation)

    def evaluate_state(self, x, v, m, h, fields=None):
        """rho, a, ... of one state (as ``CompiledModel.evaluate``), through the device."""
        cols = particle_state(self.equations, x, v, m, h, fields)
        self.upload(cols)
        self.clear_status()
        self.evaluate()
        self.check("evaluation failed")
        outputs = self.download([a.name for a in self.equations.arrays
                                 if a.role in ("output", "inout")])
        return collect(self.equations, cols, outputs)


def spec_tolerance(eqs: Equations) -> float:
    return next((float(ps.iterate.tolerance) for ps in eqs.passes if ps.iterate), 0.0)


def collect(eqs: Equations, cols, outputs):
    """The result dict of ``CompiledModel.collect``: ``a`` stacked (N, d), totals added."""
    axes = S.axes(eqs.dimension)
    result = {k: v for k, v in outputs.items() if not (k[0] == "a" and k[1:] in axes)}
    result["a"] = np.stack([outputs["a" + ax] for ax in axes], axis=1)
    result["h"] = outputs["h"] if "h" in outputs else cols["h"].copy()
    result.update(totals(eqs, cols, outputs))
    return result


class DeviceIntegrator:
    """The leapfrog on the device, as ``runtime.Integrator`` runs it in C: the state
    stays there; each step is queued without waiting (dt comes from a reduction on
    the device, and a step after the end is a no-op), and the host reads the clock
    only every ``chunk`` steps and the state only when asked."""

    STEP = ("dt_partial", "dt_top", "kick_drift")

    def __init__(self, model: DeviceModel, cols: dict[str, np.ndarray], courant=0.0, force_factor=0.0,
                 dt_fixed=0.0, dt_max=0.0, dt_growth=0.0, dt_min=0.0, chunk=32):
        self.model, self.chunk = model, int(chunk)
        model.upload(cols)
        model.clear_status()
        c = model.ffi.new(f"{model.src.name}_dclock *")
        c.courant, c.force_factor, c.dt_fixed = courant, force_factor, dt_fixed
        c.dt_max, c.dt_growth, c.dt_min = dt_max, dt_growth, dt_min
        self._clock = c
        self._upload_clock()
        self.initialised = False

    def _upload_clock(self):
        self.model.device.upload(self.model.clock, bytes(self.model.ffi.buffer(self._clock)))

    def _read_clock(self):
        raw = self.model.device.download(self.model.clock, np.empty(self.model.ffi.sizeof(self._clock[0]),
                                                                    dtype=np.uint8))
        self.model.ffi.buffer(self._clock)[:] = raw.tobytes()
        return self._clock

    @property
    def clock(self):
        """A copy of the device's clock (t, steps, dt, dt_estimate...), as read now."""
        return self._read_clock()

    def start_at(self, t: float, steps: int, dt_estimate: float) -> None:
        """The clock a run (or a restart from a snapshot) starts from."""
        clock = self._read_clock()
        clock.t, clock.steps, clock.dt_estimate = t, steps, dt_estimate
        self._upload_clock()

    @property
    def t(self) -> float:
        return float(self._read_clock().t)

    @property
    def steps(self) -> int:
        return int(self._read_clock().steps)

    def set_stop(self, t_stop: float, max_steps: int = 2**62) -> None:
        """Where the queued steps end: at t_stop, or after max_steps more steps."""
        clock = self._read_clock()
        clock.t_stop, clock.max_steps = t_stop, clock.steps + min(int(max_steps), 2**62)
        self._upload_clock()

    def advance(self, t_stop: float, max_steps: int = 2**62) -> None:
        m = self.model
        self.set_stop(t_stop, max_steps)
        if not self.initialised:  # accelerations of the initial state
            m.evaluate()
            m.check("the initial evaluation failed")
            self.initialised = True
        clock = self._read_clock()
        if not (clock.t < t_stop) or clock.steps >= clock.max_steps:
            return
        queued = self.chunk
        while True:
            self.queue_steps(queued)
            m.check(f"step {self.steps}")
            clock = self._read_clock()
            if not (clock.t < t_stop) or clock.steps >= clock.max_steps:
                break
            # (a step queued after the end still evaluates: queue about as many as are left)
            left = clock.max_steps - clock.steps
            if clock.dt > 0:
                left = min(left, int(np.ceil((t_stop - clock.t) / clock.dt)) + 1)
            queued = max(1, min(self.chunk, left))
        m.evaluate()  # outputs at the final x and v
        m.check("the final evaluation failed")

    def queue_steps(self, k: int) -> None:
        """Launch k leapfrog steps (kick, drift, evaluation, kick) without waiting."""
        m = self.model
        for _ in range(int(k) if m.n else 0):
            m.launch(*self.STEP)
            m.evaluate()
            m.launch("kick", "clock_advance")

    def state(self) -> dict[str, np.ndarray]:
        """A copy of every array, as ``runtime.Integrator.state``: x, v and a as (N, d),
        the totals (energy, momentum) and t."""
        eqs = self.model.equations
        arrays = self.model.download()
        out = dict(arrays)
        for stem in ("", "v", "a"):
            out[stem or "x"] = np.stack([out.pop(stem + ax) for ax in S.axes(eqs.dimension)], axis=1)
        out.update(totals(eqs, arrays, arrays))
        out["t"] = self.t
        return out


def on_device(integ: Integrator, device=None) -> DeviceIntegrator:
    """The run a C ``runtime.Integrator`` is set up for (not yet advanced), moved to the
    device: its state, its clock and time-step settings and its h tolerance
    (``lagrange2c run SCENE --device cuda``: the scene driver sets up the C run, then
    hands it here).  ``device``: a GPU (``CudaDevice``) unless given."""
    eqs, c = integ.eqs, integ.clock
    cols = {a.name: integ.arrays[a.name] for a in eqs.arrays if a.role in ("input", "inout")}
    tolerance = float(integ.opt.h_tolerance) if eqs.adaptive else None
    model = DeviceModel(eqs, len(cols["m"]), device, h_tolerance=tolerance or None)
    out = DeviceIntegrator(model, cols, courant=c.courant, force_factor=c.force_factor, dt_fixed=c.dt_fixed,
                           dt_max=c.dt_max, dt_growth=c.dt_growth, dt_min=c.dt_min)
    out.start_at(c.t, c.steps, c.dt_estimate)
    return out


def pathname(src: CudaSource) -> pathlib.Path:
    """Where ``compile_ptx`` keeps the PTX of ``src`` for the default architecture."""
    return jit.cache_dir() / f"{_entry(src, DEFAULT_ARCH, (), False)}-cuda.ptx"
