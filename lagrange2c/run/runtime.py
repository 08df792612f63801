"""Calling a compiled model from Python: numpy arrays in, numpy arrays out.

The generated C takes structure-of-arrays; this module checks shapes and values
(one clear error per problem), splits (N, d) arrays into columns and back.
"""

from __future__ import annotations

import os
import threading
from typing import TYPE_CHECKING

# OpenMP threads that wait for work sleep instead of spinning: libgomp reads this
# when it is loaded, before the first compiled model is (this module is imported by
# the API first).  Spinning made the default thread count 5-24x slower than one
# thread on a shared machine (Sod); a user's own setting wins.
os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")

import numpy as np  # noqa: E402

from lagrange2c.errors import EvaluationError, ParameterError, StateError
from lagrange2c.run.precision import check_scan, check_state

if TYPE_CHECKING:  # (ir.equations imports SymPy, which calling a compiled model does not need)
    from lagrange2c.ir.equations import Equations


def _axes(dimension: int) -> tuple[str, ...]:
    """ir.symbols.axes, without importing SymPy (tests/test_startup.py checks they agree)."""
    return ("x", "y", "z")[:dimension]


def _column(name, value, n, where, scalar=False):
    """``value`` as a contiguous float64 column of n rows; with ``scalar``, a single
    number (a 0-d array) stands for the same value at every particle."""
    a = np.asarray(value)
    if a.dtype.kind not in "fiu":
        raise StateError(f"{where}'{name}': expected float64 numbers, got dtype {a.dtype}")
    if scalar and a.ndim == 0:
        return np.full(n, a, dtype=np.float64)
    a = np.ascontiguousarray(a, dtype=np.float64)
    if a.shape != (n,):
        raise StateError(f"{where}'{name}': expected shape ({n},), got {a.shape}")
    return a


def check_finite(name, a, where=""):
    bad = np.flatnonzero(~np.isfinite(a.reshape(len(a), -1)).all(axis=1)) if a.size else []
    if len(bad):
        raise StateError(f"{where}'{name}': non-finite value at particle {bad[0]}")


def particle_state(eqs: Equations, x, v, m, h, fields=None, where=""):
    """Validate a state and return {array name: contiguous float64 column}.

    ``m`` and ``h`` may be scalars, the same for every particle (a lattice of equal
    masses, a fixed h); every other array has one row per particle."""
    d = eqs.dimension
    cols = {}
    x = np.asarray(x)
    if x.ndim == 1 and d == 1:
        x = x[:, None]
    if x.ndim != 2 or x.shape[1] != d:
        raise StateError(f"{where}'x': expected shape (N, {d}), got {x.shape}")
    n = x.shape[0]
    v = np.asarray(v)
    if v.ndim == 1 and d == 1:
        v = v[:, None]
    if v.shape != (n, d):
        raise StateError(f"{where}'v': expected shape ({n}, {d}), got {v.shape}")
    for name, arr in (("x", x), ("v", v)):
        if arr.dtype.kind not in "fiu":
            raise StateError(f"{where}'{name}': expected float64 numbers, got dtype {arr.dtype}")
        check_finite(name, arr.astype(np.float64), where)
    for k, axis in enumerate(_axes(d)):
        cols[axis] = np.ascontiguousarray(x[:, k], dtype=np.float64)
        cols["v" + axis] = np.ascontiguousarray(v[:, k], dtype=np.float64)
    cols["m"] = _column("m", m, n, where, scalar=True)
    cols["h"] = _column("h", h, n, where, scalar=True)
    fields = dict(fields or {})
    for a in eqs.arrays_with_role("input") + eqs.arrays_with_role("inout"):
        if a.name in cols:
            continue
        if a.name not in fields:
            raise StateError(f"{where}missing per-particle field '{a.name}' (shape ({n},))")
        cols[a.name] = _column(a.name, fields.pop(a.name), n, where)
    if fields:
        raise StateError(f"{where}unknown field(s) {', '.join(sorted(fields))}: the model "
                         "declares none of that name")
    for name in ("m", "h") + tuple(a.name for a in eqs.arrays_with_role("input")):
        check_finite(name, cols[name], where)
    for name in ("m", "h"):
        bad = np.flatnonzero(cols[name] <= 0)
        if len(bad):
            raise StateError(f"{where}'{name}': must be positive, got {cols[name][bad[0]]} "
                             f"at particle {bad[0]}")
    check_extent(eqs, cols, where)
    return cols


# More smoothing lengths than this across the particles: positions that far apart
# cannot resolve h (a double has 16 digits), and the cell list would need as many cells.
MAX_EXTENT_IN_H = 1e15


def check_extent(eqs: Equations, cols, where=""):
    """Refuse what the C's cell list cannot grid: a subnormal h, or open axes whose
    extent overflows or spans more than MAX_EXTENT_IN_H smoothing lengths."""
    h = cols["h"]
    if not len(h):
        return
    k = int(np.argmin(h))
    if h[k] < np.finfo(np.float64).tiny:
        raise StateError(f"{where}'h': {h[k]} at particle {k} is subnormal (below "
                         f"{np.finfo(np.float64).tiny:.3g})")
    for axis, periodic in zip(_axes(eqs.dimension), eqs.periodic or (False,) * eqs.dimension):
        x = cols[axis]
        with np.errstate(over="ignore"):
            extent = float(x.max()) - float(x.min())
        if not periodic and not extent <= MAX_EXTENT_IN_H * h[k]:
            raise StateError(f"{where}'x': the particles span {extent:.3g} along {axis}, more "
                             f"than {MAX_EXTENT_IN_H:.0e} times the smallest h ({h[k]:.3g})")


#: threads of every evaluation and run unless told otherwise, in the API and the CLI:
#: 0 is OpenMP's default, one per core (cheap to leave idle with passive waiting)
DEFAULT_THREADS = 0


def c_threads(threads):
    """``threads`` as the C int the options hold: 0 or less is the OpenMP default,
    and the C clamps a request to the processors (3e9 overflowed the int here)."""
    return min(max(int(threads), 0), 2**31 - 1)


NO_PARTICLE = 2**64 - 1  # error_index left untouched: the error is not about one particle


def active_indices(active, n, where=""):
    """The active particles of a subset evaluation as the C takes them: increasing
    indices below n (a boolean mask of n particles stands for its true entries).
    Unsorted or repeated indices are refused, not sorted away: a repeat is a bug of
    the host's bookkeeping, and the C refuses both (ERR_BAD_ACTIVE)."""
    a = np.asarray(active)
    if a.dtype == bool and a.shape == (n,):
        return np.flatnonzero(a).astype(np.uintp)
    if a.ndim != 1:
        raise StateError(f"{where}'active': expected a 1-D array of particle indices, got shape {a.shape}")
    if a.size and a.dtype.kind not in "iu":
        raise StateError(f"{where}'active': expected integer particle indices, got dtype {a.dtype}")
    a = a.astype(np.int64)
    outside = np.flatnonzero((a < 0) | (a >= n))
    if len(outside):
        k = outside[0]
        raise StateError(f"{where}'active': index {a[k]} at position {k} is out of range for {n} particles")
    step = np.diff(a)
    disorder = np.flatnonzero(step <= 0)
    if len(disorder):
        k = disorder[0]
        if step[k] == 0:
            raise StateError(f"{where}'active': particle {a[k]} is listed twice (positions {k} and {k + 1})")
        raise StateError(f"{where}'active': not increasing at position {k + 1} ({a[k + 1]} after {a[k]}); "
                         "sort the indices (np.sort)")
    return a.astype(np.uintp)


class _RuntimeParameters:
    """The values of a compiled model's run-time parameters ([codegen]
    runtime_parameters): one ``NAME_parameters`` struct, from the C's defaults, that
    every evaluation and integrator of the model is handed in its options."""

    def __init__(self, model):
        self.model = model
        ffi, lib, name = model.ffi, model.lib, model.name
        default = getattr(lib, f"{name}_parameters_default", None)
        self.struct = None if default is None else ffi.new(f"{name}_parameters *", default())
        self.names = () if default is None else tuple(n for n, _ in ffi.typeof(f"{name}_parameters").fields)

    def check_name(self, name):
        if not isinstance(name, str) or name not in self.names:
            have = f"its run-time parameters are {', '.join(self.names)}" if self.names else \
                "it has none ([codegen] runtime_parameters)"
            prefix = f"{self.model.source}: " if self.model.source else ""
            raise ParameterError(f"{prefix}model {self.model.name} has no run-time parameter "
                                 f"{str(name)[:64]!r}: {have}")

    def get(self, name):
        self.check_name(name)
        return float(getattr(self.struct, name))

    def set(self, values):
        """Set every (name, value) of ``values``, or none if one is bad."""
        checked = {}
        for name, value in values.items():
            self.check_name(name)
            try:
                number = float(value)
            except (TypeError, ValueError):
                raise ParameterError(f"run-time parameter {name}: must be a number, got "
                                     f"{type(value).__name__}") from None
            if isinstance(value, (bool, np.bool_)) or not np.isfinite(number):
                raise ParameterError(f"run-time parameter {name}: must be a finite number, "
                                     f"got {value!r}"[:120])
            checked[name] = number
        for name, number in checked.items():
            setattr(self.struct, name, number)

    def as_dict(self):
        return {n: float(getattr(self.struct, n)) for n in self.names}

    def pass_in(self, opt):
        """Point the options at the values (a model without run-time parameters has no field)."""
        if self.struct is not None:
            opt.parameters = self.struct


class CompiledModel:
    """A model's compiled C (a cffi library) with a numpy interface."""

    def __init__(self, eqs: Equations, library, source=""):
        self.equations = eqs
        self.source = source  # the spec file, named in every error
        self.library = library
        self.ffi, self.lib = library.ffi, library.lib
        self.name = eqs.name
        self._evaluate = getattr(self.lib, f"{eqs.name}_evaluate")
        self._error_string = getattr(self.lib, f"{eqs.name}_error_string")
        self._workspaces = threading.local()  # one per Python thread: a workspace serves one call
        self.run_time = _RuntimeParameters(self)

    def new_workspace(self):
        """A C workspace (``NAME_workspace``), freed when it is garbage-collected."""
        ws = getattr(self.lib, f"{self.name}_workspace_new")()
        if ws == self.ffi.NULL:
            raise MemoryError(f"{self.name}_workspace_new: out of memory")
        return self.ffi.gc(ws, getattr(self.lib, f"{self.name}_workspace_free"))

    def workspace(self):
        """This thread's workspace: the C's scratch buffers, kept between calls so that
        repeated evaluations do not allocate and fault in their memory each time."""
        ws = getattr(self._workspaces, "ws", None)
        if ws is None:
            ws = self._workspaces.ws = self.new_workspace()
        return ws

    def raise_for(self, code, bad, what):
        """EvaluationError for a non-zero return code; names the particle when the C did."""
        if code != 0:
            where = f"particle {bad[0]}, " if bad[0] != NO_PARTICLE else ""
            prefix = f"{self.source}: " if self.source else ""
            raise EvaluationError(f"{prefix}{what}: {self.error_message(code)} ({where}code {code})")

    def check_precision(self, cols):
        """PrecisionError for a state a float32 build cannot evaluate within its bound
        (run/precision.py: the inputs but the positions, whose differences are double)."""
        eqs = self.equations
        precision = getattr(eqs, "precision", "double")
        if precision == "double":  # (every call of a double build: nothing to look at)
            return
        axes = set(_axes(eqs.dimension))
        names = [a.name for a in eqs.arrays if a.role in ("input", "inout") and a.name not in axes]
        check_state(precision, cols, names, self.source)
        if eqs.dimension == 3 and not any(eqs.periodic):  # (the float32 scan: run/precision.py)
            support = getattr(self.lib, f"{self.name}_kernel_reach")(1.0)
            check_scan(cols, support, self.source)

    def error_message(self, code):
        return self.ffi.string(self._error_string(code)).decode()

    def cell_order(self, cols):
        """The permutation that puts particles in the order of the C's cell list
        (``NAME_cell_order``), or None if they already are in it.

        The evaluation sorts particles into cells anyway; kept in that order between
        steps, its copies into cell order and its stores back are sequential instead
        of random memory accesses, which keeps the time per particle flat in N.
        """
        ffi, n = self.ffi, len(cols["m"])
        p = ffi.new(f"{self.name}_particles *")
        p.n = n
        keep = {a: ffi.from_buffer("double[]", cols[a])  # (only positions and h are read)
                for a in _axes(self.equations.dimension) + ("h",)}
        for a, buf in keep.items():
            setattr(p, a, buf)
        order = np.empty(n, dtype=np.uintp)
        bad = ffi.new("size_t *", NO_PARTICLE)
        code = getattr(self.lib, f"{self.name}_cell_order")(p, ffi.from_buffer("size_t[]", order), bad)
        self.raise_for(code, bad, f"{self.name}_cell_order failed")
        return None if np.all(order[1:] > order[:-1]) else order.astype(np.intp)

    def evaluate_columns(self, cols, threads=DEFAULT_THREADS, h_tolerance=None, neighbours=None,
                         stage=None,
                         outputs=None, workspace="thread"):
        """Run the C on validated columns; returns {output name: array}.

        In/out arrays (h with adaptive smoothing) are copied first: the caller's
        columns are never modified.  ``h_tolerance`` overrides the spec's.
        ``neighbours``: host lists ``(offsets, indices)``, or ``(offsets, indices, reach)``
        to have the C check every kernel against the distance they are complete to.
        ``workspace``: "thread" (this thread's, kept between calls), one from
        ``new_workspace``, or None (scratch memory allocated for this call alone).
        """
        eqs = self.equations
        n = len(cols["m"])
        self.check_precision(cols)
        if outputs is None:  # (a host doing the stages itself passes them between calls)
            outputs = {a.name: np.empty(n) for a in eqs.arrays_with_role("output")}
            outputs.update({a.name: cols[a.name].copy() for a in eqs.arrays_with_role("inout")})
        keep = []
        p, opt = self._particles(cols, outputs, keep), self._options(threads, h_tolerance, workspace)
        bad = self.ffi.new("size_t *", NO_PARTICLE)
        if stage is not None:  # "density" or "forces": one stage, as a halo-exchanging host
            if neighbours is not None:
                raise StateError("stage= with neighbours= is not wired in Python; use the C")
            code = getattr(self.lib, f"{self.name}_{stage}")(p, self.ffi.NULL, opt, bad)
        elif neighbours is None:
            code = self._evaluate(p, opt, bad)
        else:  # host neighbour lists (CSR), as an embedding host would pass them, and their reach
            nb = self._neighbours(neighbours, n, keep)
            code = getattr(self.lib, f"{self.name}_evaluate_neighbours")(p, nb, opt, bad)
        self.raise_for(code, bad, f"{self.name}_evaluate failed")
        return outputs

    def _particles(self, cols, outputs, keep):
        """The C's particles struct over the columns and outputs (``keep`` holds the buffers)."""
        p = self.ffi.new(f"{self.name}_particles *")
        p.n = len(cols["m"])
        for name, arr in list(cols.items()) + list(outputs.items()):
            if name in outputs and arr is cols.get(name):
                continue
            buf = self.ffi.from_buffer("double[]", outputs.get(name, arr))
            keep.append(buf)
            setattr(p, name, buf)
        return p

    def _options(self, threads, h_tolerance, workspace):
        opt = self.ffi.new(f"{self.name}_options *")
        opt.num_threads = c_threads(threads)
        opt.workspace = (self.workspace() if isinstance(workspace, str) and workspace == "thread"
                         else workspace if workspace is not None else self.ffi.NULL)
        if self.equations.adaptive:
            opt.h_tolerance = float(h_tolerance or 0.0)
        self.run_time.pass_in(opt)
        return opt

    def _neighbours(self, neighbours, n, keep):
        """Host neighbour lists ``(offsets, indices[, reach])`` as the C's struct."""
        offsets = np.ascontiguousarray(neighbours[0], dtype=np.uintp)
        indices = np.ascontiguousarray(neighbours[1], dtype=np.uintp)
        if offsets.shape != (n + 1,):
            raise StateError(f"neighbour offsets: expected shape ({n + 1},), got {offsets.shape}")
        nb = self.ffi.new(f"{self.name}_neighbours *")
        nb.n = n
        nb.reach = float(neighbours[2]) if len(neighbours) > 2 else 0.0  # (0: not checked)
        keep += [self.ffi.from_buffer("size_t[]", offsets), self.ffi.from_buffer("size_t[]", indices)]
        nb.offsets, nb.indices = keep[-2], keep[-1]
        return nb

    def evaluate_subset_columns(self, cols, active, outputs, threads=DEFAULT_THREADS, h_tolerance=None,
                                neighbours=None, workspace="thread"):
        """Evaluate the active particles alone (``NAME_evaluate_subset``), reading the others.

        ``active``: increasing particle indices (or a boolean mask).  ``outputs``:
        {output name: column}, the host's results of every particle (a last full
        evaluation's): the density stage's results of the others (rho, ...) are read
        from them, since an active particle's forces need its neighbours'.  Returns
        new columns: the host's, with the active particles' results computed (bit for
        bit those of a full evaluation of the same state); ``outputs`` is not written.
        In/out arrays (h) not in ``outputs`` start from ``cols``: with adaptive h, the
        others' h is read as it is there (their converged h).
        """
        eqs, n = self.equations, len(cols["m"])
        self.check_precision(cols)
        idx = active_indices(active, n)
        expected = [a.name for a in eqs.arrays_with_role("output")]
        unknown = sorted(set(outputs) - set(expected) - {a.name for a in eqs.arrays_with_role("inout")})
        if unknown:
            raise StateError(f"outputs: unknown array(s) {', '.join(unknown)}: the model has no such output")
        for name in expected:
            if name not in outputs:
                raise StateError(f"outputs: missing '{name}' (the host's results of every particle, "
                                 f"shape ({n},))")
        work = {name: _column(name, outputs[name], n, "outputs ").copy() for name in expected}
        work.update({a.name: _column(a.name, outputs.get(a.name, cols[a.name]), n, "outputs ").copy()
                     for a in eqs.arrays_with_role("inout")})
        keep = []
        p, opt = self._particles(cols, work, keep), self._options(threads, h_tolerance, workspace)
        nb = self.ffi.NULL if neighbours is None else self._neighbours(neighbours, n, keep)
        bad = self.ffi.new("size_t *", NO_PARTICLE)
        code = getattr(self.lib, f"{self.name}_evaluate_subset")(
            p, nb, self.ffi.from_buffer("size_t[]", idx), len(idx), opt, bad)
        self.raise_for(code, bad, f"{self.name}_evaluate_subset failed")
        return work

    @property
    def parameters(self):
        """{name: value} of the run-time parameters (empty when all are folded)."""
        return self.run_time.as_dict()

    def get_parameter(self, name):
        """A run-time parameter's value; ParameterError if the model has no such one."""
        return self.run_time.get(name)

    def set_parameters(self, **values):
        """Set run-time parameters by name (no recompilation): the next evaluation and
        every integrator of this model use them.  ParameterError (none set) for a name
        the model does not have or a value that is not a finite number."""
        self.run_time.set(values)

    def evaluate(self, x, v, m, h, fields=None, threads=DEFAULT_THREADS, h_tolerance=None,
                 neighbours=None):
        """Equations of motion for one state.

        Returns a dict with ``rho``, ``drho_dt``, ``a`` (N, d), ``h`` and, where
        the model has them, ``pressure``, ``du_dt``; ``energy`` per particle.
        """
        cols = particle_state(self.equations, x, v, m, h, fields)
        return self.collect(cols, self.evaluate_columns(cols, threads, h_tolerance, neighbours))

    def evaluate_subset(self, x, v, m, h, active, previous, fields=None, threads=DEFAULT_THREADS,
                        h_tolerance=None):
        """The results of ``evaluate`` for the ``active`` particles alone, those of the
        others as in ``previous`` (an earlier ``evaluate`` result of every particle,
        whose density-stage results of the others are read).  With adaptive h pass
        ``previous["h"]`` as ``h``: the others' h is read, not solved."""
        cols = particle_state(self.equations, x, v, m, h, fields)
        axes = _axes(self.equations.dimension)
        outputs = {}
        for a in self.equations.arrays_with_role("output"):
            k = axes.index(a.name[1:]) if a.name[0] == "a" and a.name[1:] in axes else None
            if (a.name if k is None else "a") not in previous:
                raise StateError(f"previous: missing '{a.name if k is None else 'a'}' (an evaluate() result)")
            outputs[a.name] = np.asarray(previous["a"])[:, k] if k is not None else previous[a.name]
        return self.collect(cols, self.evaluate_subset_columns(cols, active, outputs, threads, h_tolerance))

    def collect(self, cols, outputs):
        axes = _axes(self.equations.dimension)
        result = {k: v for k, v in outputs.items() if not (k[0] == "a" and k[1:] in axes)}
        result["a"] = np.stack([outputs["a" + ax] for ax in axes], axis=1)
        result["h"] = outputs["h"] if "h" in outputs else cols["h"].copy()
        result.update(totals(self.equations, cols, outputs))
        return result


def totals(eqs: Equations, cols, outputs):
    """Total energy (the Hamiltonian, pair energies included; not for a model emitted
    with ``[codegen] energy = false``) and canonical momentum."""
    axes = _axes(eqs.dimension)
    if all(f"p{a}" in outputs for a in axes):
        momentum = [outputs[f"p{a}"].sum() for a in axes]
    else:
        momentum = [(cols["m"] * cols["v" + a]).sum() for a in axes]
    out = {"total_momentum": np.array(momentum)}
    if "energy" in outputs:
        out["total_energy"] = np.array(outputs["energy"].sum() + sum(
            outputs[a.name].sum() for a in eqs.arrays
            if a.name.endswith("_energy") and a.role == "output"))
    return out


def limited_step(clock, dt: float) -> float:
    """``dt`` grown at most ``clock.dt_growth`` (default 2) times the last step and at
    most ``clock.dt_max``, recorded as the clock's estimate: the rule of the C's step
    (templates/integrator.c.j2), for the Python drivers that choose a step themselves
    (block steps, the MPI runner).  ``clock``: a ``NAME_clock`` or its Python twin."""
    growth = clock.dt_growth if clock.dt_growth > 0 else 2.0
    if clock.dt_estimate > 0 and dt > growth * clock.dt_estimate:
        dt = growth * clock.dt_estimate
    if clock.dt_max > 0 and dt > clock.dt_max:
        dt = clock.dt_max
    clock.dt_estimate = dt
    return dt


LANDING_SLACK = 1e-9  # l2c_runtime.h's L2C_LANDING_SLACK


def landed_step(t: float, dt: float, t_stop: float, dt_min: float) -> float:
    """The step from ``t`` of at most ``dt`` that lands on ``t_stop`` (the C's
    ``l2c_landed_step``): one that would end past it, or leave less than ``dt_min``
    (or 1e-9 of itself, the round-off of summing fixed steps) before it, takes what
    is left, so no sliver below ``dt_min`` remains to collapse the next step."""
    slack = max(dt_min, LANDING_SLACK * dt)
    return t_stop - t if t + dt > t_stop - slack else dt


class Integrator:
    """A particle state owned by numpy arrays, advanced in time by the C.

    The arrays live as long as this object (the C struct points into them), so
    ``advance`` can be called repeatedly; Python runs once per call, not per step.
    Before a call, if ``sort_interval`` steps have passed since the last sort, the
    particles are put in cell order (``CompiledModel.cell_order``, in place; ``ids``
    says where each came from): ``state`` gives them back in the original order.
    ``keep_cell_order = False`` leaves them as they are.
    """

    def __init__(self, compiled: CompiledModel, cols, threads=DEFAULT_THREADS, h_tolerance=None,
                 courant=0.3, dt_fixed=0.0, dt_min=0.0):
        eqs, ffi = compiled.equations, compiled.ffi
        if eqs.simulation is None:
            raise EvaluationError(f"model {eqs.name} was not emitted with an integrator")
        self.compiled, self.eqs, self.ffi = compiled, eqs, ffi
        n = len(cols["m"])
        self.arrays = {k: np.array(v, dtype=np.float64, copy=True) for k, v in cols.items()}
        for a in eqs.arrays_with_role("output"):
            self.arrays[a.name] = np.zeros(n)
        self.ids = np.arange(n)
        self.keep_cell_order = True
        self.sort_interval = 16  # steps between sorts (one costs a fraction of a step)
        self._sorted_at = None
        self.p = ffi.new(f"{eqs.name}_particles *")
        self.p.n = n
        self._keep = []
        for a in eqs.arrays:
            if a.role == "work":
                continue
            buf = ffi.from_buffer("double[]", self.arrays[a.name])
            self._keep.append(buf)
            setattr(self.p, a.name, buf)
        self.opt = ffi.new(f"{eqs.name}_options *")
        self.opt.num_threads = c_threads(threads)
        self._workspace = compiled.new_workspace()  # its own: kept across advance calls
        self.opt.workspace = self._workspace
        if eqs.adaptive:
            self.opt.h_tolerance = float(h_tolerance or 0.0)
        compiled.run_time.pass_in(self.opt)  # (the model's: a later set_parameters applies)
        self.clock = ffi.new(f"{eqs.name}_clock *")
        self.clock.courant, self.clock.dt_fixed, self.clock.dt_min = courant, dt_fixed, dt_min
        self._advance = getattr(compiled.lib, f"{eqs.name}_advance")

    @property
    def t(self):
        return self.clock.t

    @property
    def steps(self):
        return self.clock.steps

    def advance(self, t_stop, max_steps=2**62):
        if self.keep_cell_order and (self._sorted_at is None
                                     or self.clock.steps - self._sorted_at >= self.sort_interval):
            self._sort_into_cells()
            self._sorted_at = self.clock.steps
        self.compiled.check_precision(self.arrays)  # (the state a run reached, too)
        bad = self.ffi.new("size_t *", NO_PARTICLE)
        code = self._advance(self.p, self.opt, self.clock, float(t_stop), int(max_steps), bad)
        if code and bad[0] < len(self.ids):
            bad[0] = int(self.ids[bad[0]])  # report the particle by its original index
        self.compiled.raise_for(code, bad, f"{self.eqs.name}_advance failed at "
                                           f"t = {self.clock.t:.6g}, step {self.clock.steps}")

    def _sort_into_cells(self):
        try:
            order = self.compiled.cell_order(self.arrays)
        except EvaluationError:
            return  # (a non-finite x or bad h: the evaluation reports it, by particle)
        if order is None:
            return
        for v in self.arrays.values():
            v[:] = v[order]  # in place: the C struct points into these arrays
        self.ids = self.ids[order]

    def state(self):
        """A copy of every array, in the original particle order, with x, v and a as (N, d)."""
        axes = _axes(self.eqs.dimension)
        where = np.empty_like(self.ids)
        where[self.ids] = np.arange(len(self.ids))  # the current position of each particle
        out = {k: v[where] for k, v in self.arrays.items()}
        for stem in ("", "v", "a"):
            out[stem or "x"] = np.stack([out.pop(stem + ax) for ax in axes], axis=1)
        out.update(totals(self.eqs, self.arrays, self.arrays))
        out["t"] = self.clock.t
        return out
