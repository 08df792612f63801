"""Shared pieces of the benchmarks: particle states, the hand-written C baseline
(built with cc + ctypes), a vectorised NumPy reference, and machine info.

Nothing here uses lagrange2c's generator; bench_eval.py compares against it.
"""

from __future__ import annotations

import ctypes
import hashlib
import os
import pathlib
import platform
import shlex
import subprocess
import sys
import sysconfig

import numpy as np

HERE = pathlib.Path(__file__).resolve().parent
ROOT = HERE.parent
BASELINE_DIR = HERE / "baseline"
BUILD_DIR = HERE / "build"
RESULTS_DIR = HERE / "results"
if str(ROOT) not in sys.path:  # run from a checkout without installing lagrange2c
    sys.path.insert(0, str(ROOT))

SPECS = {1: ROOT / "examples/polytrope_1d.toml",
         2: ROOT / "examples/polytrope_2d.toml",
         3: ROOT / "examples/polytrope_3d.toml"}
# The kernel each example spec uses (checked against the spec text in kernel_of_spec).
KERNEL_OF_DIM = {1: "cubic_spline", 2: "wendland_c2", 3: "wendland_c4"}
K_POLY, GAMMA = 1.0, 1.4
H_OVER_DX = 1.3  # smoothing length in lattice spacings


def kernel_of_spec(dim):
    import tomllib

    with open(SPECS[dim], "rb") as f:
        spec = tomllib.load(f)
    name = spec["kernel"]["name"]
    params = spec.get("parameters", {})
    assert params.get("K") == K_POLY and params.get("gamma") == GAMMA, params
    return name


# --------------------------------------------------------------------------- state
def lattice_side(dim, n_target):
    return max(2, int(round(n_target ** (1.0 / dim))))


def make_state(dim, n_target, seed=0, shuffle=True, h_over_dx=H_OVER_DX):
    """Perturbed unit-cube lattice with rho ~ 1: x, v (N, dim), m, h (N,).

    N is the nearest lattice size side**dim to n_target.  Particles are shuffled
    by default (memory order unrelated to space, as after many time steps).
    """
    rng = np.random.default_rng(seed)
    side = lattice_side(dim, n_target)
    dx = 1.0 / side
    axes = [np.arange(side)] * dim
    grid = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, dim)
    x = (grid + 0.5) * dx + rng.uniform(-0.2, 0.2, size=grid.shape) * dx
    n = len(x)
    v = 0.1 * rng.standard_normal((n, dim))
    m = np.full(n, dx**dim) * (1.0 + 0.05 * rng.uniform(-1, 1, n))
    h = np.full(n, h_over_dx * dx)
    if shuffle:
        p = rng.permutation(n)
        x, v, m = x[p], v[p], m[p]
    return (np.ascontiguousarray(x), np.ascontiguousarray(v),
            np.ascontiguousarray(m), np.ascontiguousarray(h))


# ------------------------------------------------------------------- C baseline
_KERNEL_MACRO = {"cubic_spline": "KERNEL_CUBIC", "wendland_c2": "KERNEL_WC2",
                 "wendland_c4": "KERNEL_WC4"}
BASELINE_CFLAGS = ["-O3", "-std=c99", "-fopenmp", "-shared", "-fPIC"]


def _cc():
    return shlex.split(os.environ.get("CC") or sysconfig.get_config_var("CC") or "cc")


def compiler_version():
    try:
        out = subprocess.run([*_cc(), "--version"], capture_output=True, text=True, timeout=30)
        return out.stdout.splitlines()[0]
    except Exception:  # noqa: BLE001
        return "unknown"


class Baseline:
    """ctypes wrapper around benchmarks/baseline/sph_baseline.c for one DIM/kernel."""

    def __init__(self, dim, kernel=None):
        kernel = kernel or KERNEL_OF_DIM[dim]
        self.dim, self.kernel = dim, kernel
        src = BASELINE_DIR / "sph_baseline.c"
        hdr = BASELINE_DIR / "sph_baseline.h"
        flags = BASELINE_CFLAGS + [f"-DDIM={dim}", f"-DKERNEL={_KERNEL_MACRO[kernel]}"]
        key = hashlib.sha256(src.read_bytes() + hdr.read_bytes()
                             + " ".join(_cc() + flags).encode()).hexdigest()[:12]
        BUILD_DIR.mkdir(exist_ok=True)
        so = BUILD_DIR / f"libsph_baseline_{dim}d_{kernel}_{key}.so"
        if not so.exists():
            tmp = so.with_suffix(f".tmp{os.getpid()}")
            cmd = [*_cc(), *flags, str(src), "-o", str(tmp), "-lm"]
            subprocess.run(cmd, check=True)
            os.replace(tmp, so)
        self.path = so
        self.lib = ctypes.CDLL(str(so))
        dp = ctypes.POINTER(ctypes.c_double)
        self.lib.sph_baseline_evaluate.argtypes = (
            [ctypes.c_size_t, dp, dp, dp, dp, ctypes.c_double, ctypes.c_double, ctypes.c_int]
            + [dp] * 6)
        self.lib.sph_baseline_evaluate.restype = ctypes.c_int
        self.lib.sph_baseline_count_pairs.argtypes = [ctypes.c_size_t, dp, dp, ctypes.c_int]
        self.lib.sph_baseline_count_pairs.restype = ctypes.c_longlong
        assert self.lib.sph_baseline_dim() == dim

    @staticmethod
    def _p(a):
        return a.ctypes.data_as(ctypes.POINTER(ctypes.c_double))

    def prepare(self, x, v, m, h):
        """Bind inputs and allocate outputs once; returns a zero-argument callable."""
        n = len(m)
        x = np.ascontiguousarray(x, dtype=np.float64).reshape(n, self.dim)
        v = np.ascontiguousarray(v, dtype=np.float64).reshape(n, self.dim)
        m = np.ascontiguousarray(m, dtype=np.float64)
        h = np.ascontiguousarray(h, dtype=np.float64)
        out = {k: np.empty(n) for k in ("rho", "drho_dt", "pressure", "du_dt", "energy")}
        out["a"] = np.empty((n, self.dim))
        keep = (x, v, m, h)
        args = [n] + [self._p(a) for a in keep] + [K_POLY, GAMMA]
        tail = [self._p(out[k]) for k in ("rho", "drho_dt", "a", "pressure", "du_dt", "energy")]
        fn = self.lib.sph_baseline_evaluate

        def call(threads=1):
            rc = fn(*args, int(threads), *tail)
            if rc != 0:
                raise MemoryError("sph_baseline_evaluate: out of memory")
            return out

        call.keep = keep
        return call

    def evaluate(self, x, v, m, h, threads=1):
        return {k: a.copy() for k, a in self.prepare(x, v, m, h)(threads).items()}

    def count_pairs(self, x, h, threads=1):
        x = np.ascontiguousarray(x, dtype=np.float64)
        h = np.ascontiguousarray(h, dtype=np.float64)
        return int(self.lib.sph_baseline_count_pairs(len(h), self._p(x), self._p(h), threads))


# ------------------------------------------------------------------ NumPy version
SIGMA = {
    ("cubic_spline", 1): 2 / 3, ("cubic_spline", 2): 10 / (7 * np.pi),
    ("cubic_spline", 3): 1 / np.pi,
    ("wendland_c2", 1): 5 / 8, ("wendland_c2", 2): 7 / (4 * np.pi),
    ("wendland_c2", 3): 21 / (16 * np.pi),
    ("wendland_c4", 1): 3 / 4, ("wendland_c4", 2): 9 / (4 * np.pi),
    ("wendland_c4", 3): 495 / (256 * np.pi),
}


def kernel_f_df(name, dim, q):
    """f(q), f'(q) (zero for q >= 2), vectorised."""
    q = np.asarray(q)
    if name == "cubic_spline":
        s = np.clip(2.0 - q, 0.0, None)
        inner = q < 1.0
        f = np.where(inner, 1 - 1.5 * q**2 + 0.75 * q**3, 0.25 * s**3)
        df = np.where(inner, q * (-3.0 + 2.25 * q), -0.75 * s**2)
        return f, df
    s = np.clip(1.0 - 0.5 * q, 0.0, None)
    if name == "wendland_c2" and dim == 1:
        return s**3 * (1 + 1.5 * q), -3.0 * q * s**2
    if name == "wendland_c2":
        return s**4 * (1 + 2 * q), -5.0 * q * s**3
    if name == "wendland_c4" and dim == 1:
        return s**5 * (1 + 2.5 * q + 2 * q**2), -3.5 * q * (1 + 2 * q) * s**4
    if name == "wendland_c4":
        return s**6 * (1 + 3 * q + 35 / 12 * q**2), -(14 / 3) * q * (1 + 2.5 * q) * s**5
    raise KeyError(name)


def numpy_pairs(x, h, support=2.0):
    """All ordered pairs (i, j), i != j, with r_ij < support*max(h_i, h_j).

    Grid of cells of width >= support*max(h); particles sorted by cell id; for
    each of the 3^d neighbour-cell offsets, each particle's candidate range is
    found with np.searchsorted on the sorted cell ids and expanded with
    np.repeat (no Python loop over particles).
    """
    n, dim = x.shape
    reach = support * h.max()
    lo = x.min(axis=0)
    ext = x.max(axis=0) - lo
    nc = np.maximum(1, np.floor(ext / reach).astype(np.int64))
    c = np.minimum((x - lo) * (nc / np.where(ext > 0, ext, 1.0)), nc - 1).astype(np.int64)
    c = np.maximum(c, 0)
    strides = np.cumprod(np.concatenate([[1], nc[:-1]]))
    cid = c @ strides
    order = np.argsort(cid, kind="stable")
    scid = cid[order]
    ii, jj = [], []
    offsets = np.stack(np.meshgrid(*[[-1, 0, 1]] * dim, indexing="ij"), -1).reshape(-1, dim)
    for off in offsets:
        cn = c + off
        ok = np.all((cn >= 0) & (cn < nc), axis=1)
        src = np.flatnonzero(ok)
        ncid = cn[src] @ strides
        start = np.searchsorted(scid, ncid, "left")
        stop = np.searchsorted(scid, ncid, "right")
        cnt = stop - start
        i = np.repeat(src, cnt)
        # position within each run: arange(total) - repeated run starts
        csum = np.cumsum(cnt)
        base = np.repeat(csum - cnt, cnt)
        j = order[np.repeat(start, cnt) + (np.arange(csum[-1] if len(csum) else 0) - base)]
        d = x[i] - x[j]
        r2 = np.einsum("ij,ij->i", d, d)
        hm = np.maximum(h[i], h[j])
        keep = (r2 < (support * hm) ** 2) & (i != j)
        ii.append(i[keep])
        jj.append(j[keep])
    return np.concatenate(ii), np.concatenate(jj)


def numpy_evaluate(x, v, m, h, kernel, K=K_POLY, gamma=GAMMA):
    """The same equations as sph_baseline.c, in vectorised NumPy."""
    x = np.asarray(x, dtype=np.float64)
    n, dim = x.shape
    sigma = SIGMA[(kernel, dim)]
    i, j = numpy_pairs(x, h)
    d = x[i] - x[j]
    r = np.sqrt(np.einsum("ij,ij->i", d, d))
    rhat = d / r[:, None]
    qi = r / h[i]
    fi, dfi = kernel_f_df(kernel, dim, qi)
    _, dfj = kernel_f_df(kernel, dim, r / h[j])
    f0, _ = kernel_f_df(kernel, dim, np.zeros(1))
    rho = sigma / h**dim * (m * f0[0] + np.bincount(i, m[j] * fi, minlength=n))
    dv = np.einsum("ij,ij->i", v[i] - v[j], rhat)
    drho = sigma / h ** (dim + 1) * np.bincount(i, m[j] * dfi * dv, minlength=n)
    P = K * rho**gamma
    pr2 = P / rho**2
    g = sigma * pr2 / h ** (dim + 1)
    s = m[j] * (g[i] * dfi + g[j] * dfj)
    a = np.stack([-np.bincount(i, s * rhat[:, k], minlength=n) for k in range(dim)], axis=1)
    return {"rho": rho, "drho_dt": drho, "a": a, "pressure": P, "du_dt": pr2 * drho,
            "energy": m * (0.5 * np.einsum("ij,ij->i", v, v) + P / ((gamma - 1) * rho))}


# ------------------------------------------------------------------ comparison
def rel_err(ref, got):
    """max |got - ref| / max |ref| (norm-wise: a is near zero for some particles)."""
    ref, got = np.asarray(ref), np.asarray(got)
    scale = np.max(np.abs(ref))
    return float(np.max(np.abs(got - ref)) / scale) if scale > 0 else float(np.max(np.abs(got)))


def compare(ref, got, fields=("rho", "a", "drho_dt", "pressure", "du_dt", "energy")):
    return {k: rel_err(ref[k], got[k]) for k in fields}


# ------------------------------------------------------------------ machine
def machine_info():
    cpu = "unknown"
    try:
        for line in open("/proc/cpuinfo"):
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    return {"cpu": cpu, "cores": os.cpu_count(), "platform": platform.platform(),
            "python": platform.python_version(), "numpy": np.__version__,
            "cc": compiler_version()}


def keep_heap():
    """glibc only: serve every allocation from the heap (M_MMAP_THRESHOLD) and never
    trim it (M_TRIM_THRESHOLD), so memory freed by one call is reused by the next
    instead of going back to the system and being faulted in again."""
    import ctypes

    libc = ctypes.CDLL("libc.so.6")
    M_TRIM_THRESHOLD, M_MMAP_THRESHOLD = -1, -3
    if not (libc.mallopt(M_MMAP_THRESHOLD, 1 << 30) and libc.mallopt(M_TRIM_THRESHOLD, 1 << 30)):
        raise RuntimeError("mallopt refused the thresholds")
