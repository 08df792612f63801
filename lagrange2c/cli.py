"""The ``lagrange2c`` command line.

Every user error ends in one line ``lagrange2c: error: ...`` and exit code 2;
``check`` exits 1 when the C disagrees with SymPy beyond the tolerance.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import os
import statistics
import sys
import tempfile
import textwrap
import time
from pathlib import Path

from lagrange2c.errors import CompileError, Lagrange2cError, SpecError


def _build_options(args):
    """Compiler flags from the command line (each distinct set is its own cache entry)."""
    from lagrange2c.run.jit import BuildOptions

    return BuildOptions(march_native=getattr(args, "march_native", False),
                        opt_flags=tuple(getattr(args, "opt", None) or ("-O3",)))


def _model(path, args=None):
    from lagrange2c.api import load

    return load(path, _build_options(args)) if args is not None else load(path)


def _threads(args):
    """--threads as the C gets it: 0 (all cores) up to 4x the cores; more is clamped,
    since OpenMP gains nothing from it and a huge count crashes the runtime.  Unset:
    the Python API's default (runtime.DEFAULT_THREADS)."""
    from lagrange2c.run.runtime import DEFAULT_THREADS  # (here: numpy is not imported for --help)

    threads = DEFAULT_THREADS if args.threads is None else args.threads
    if threads < 0:
        raise SpecError(f"--threads: must be 0 (all cores) or a positive count, got {threads}")
    most = 4 * (os.cpu_count() or 1)
    if threads > most:
        print(f"lagrange2c: note: --threads {threads} is more than 4x the {os.cpu_count()} "
              f"cores; using {most}", file=sys.stderr)
        return most
    return threads


def cmd_emit(args):
    from lagrange2c.emit.buildfiles import KINDS, build_files
    from lagrange2c.fileio import check_output_path, write_files_atomically

    if args.dissipation and not args.integrator:
        raise SpecError("--dissipation needs --integrator")
    check_output_path(args.output, directory=True)
    model = _model(args.spec)
    if args.integrator:  # add the leapfrog integrator and time step for an embedding host
        from lagrange2c.simulate.driver import with_integrator

        try:
            config = json.loads(args.dissipation) if args.dissipation else {}
        except (ValueError, RecursionError) as exc:  # (JSONDecodeError is a ValueError)
            raise SpecError(f"--dissipation: not JSON ({getattr(exc, 'msg', exc)})") from None
        model = with_integrator(model, config)
    if args.target == "cuda":  # NAME.cu and NAME_cuda.h (docs/cuda.md)
        if args.build:
            raise SpecError("--build writes C build files; it does not apply to --target cuda")
        from lagrange2c.emit.cuda import emit_cuda

        files = emit_cuda(model).files()
    else:
        files = dict(model.source.files())
    if args.build:
        kinds = [k.strip() for k in args.build.split(",") if k.strip()]
        unknown = [k for k in kinds if k not in KINDS]
        if unknown:
            raise SpecError(f"--build: unknown kind(s) {', '.join(unknown)}; "
                            f"choose from {', '.join(KINDS)}")
        files.update(build_files(model.name, kinds))
    for path in write_files_atomically(Path(args.output), files):
        print(path)
    return 0


def cmd_derive(args):
    from lagrange2c.continuum.spec import has_continuum_section
    from lagrange2c.fileio import check_output_path

    if args.output:
        check_output_path(args.output)
    path = args.spec
    if args.beyond:  # seed section 5: a shortcut for its example spec
        from lagrange2c.studies.beyond import SEED_SPEC

        if path:
            raise SpecError("give a SPEC or --beyond, not both")
        path = SEED_SPEC
    if not path:
        raise SpecError("give a SPEC (or --beyond for seed section 5)")
    from lagrange2c.api import check_spec_path

    check_spec_path(path)  # before has_continuum_section reads it
    if has_continuum_section(path):  # fields besides the particles: field variations
        from lagrange2c.api import derive_fields
        from lagrange2c.continuum.doc import markdown

        text = markdown(derive_fields(path))
    else:
        text = _model(path).derivation_markdown()
    if args.output:
        from lagrange2c.fileio import write_files_atomically

        out = Path(args.output)
        write_files_atomically(out.parent if str(out.parent) else Path("."), {out.name: text})
    else:
        sys.stdout.write(text)
    return 0


def cmd_eval(args):
    from lagrange2c.fileio import check_output_path, save_npz
    from lagrange2c.run.statefile import load_state_file

    check_output_path(args.out)  # before the compile and the evaluation
    threads = _threads(args)
    model = _model(args.spec, args)
    cols = load_state_file(args.state, model)
    compiled = model.compiled
    times, outputs = [], None
    for _ in range(max(1, args.repeat)):
        t0 = time.perf_counter()
        outputs = compiled.evaluate_columns(cols, threads=threads)
        times.append(time.perf_counter() - t0)
    save_npz(args.out, compiled.collect(cols, outputs))
    if args.repeat > 1 or args.timing:
        print(json.dumps({"seconds_per_eval": statistics.median(times), "n": len(cols["m"]),
                          "repeat": max(1, args.repeat), "threads": threads}))
    return 0


def cmd_check(args):
    from lagrange2c.verify.check import run_check

    model = _model(args.spec)
    report = run_check(model, particles=args.particles, seed=args.seed,
                       explicit_particles=args.explicit_particles)
    worst = max(report.values())
    for name, value in report.items():
        print(f"{name:<40s} {value:.3e}")
    tolerance = args.tolerance
    if tolerance is None:  # (a float32 build is held to its documented bound, not round-off)
        from lagrange2c.run.precision import check_tolerance

        tolerance = check_tolerance(model.spec.precision)
    ok = worst <= tolerance
    print(f"largest relative difference {worst:.3e} "
          f"({'within' if ok else 'ABOVE'} tolerance {tolerance:g})")
    return 0 if ok else 1


def cmd_cache(args):
    from lagrange2c.run.jit import cache_dir, cache_entries, clear_cache

    if args.action == "clear":
        print(f"removed {clear_cache()} compiled module(s) from {cache_dir()}")
        return 0
    entries = cache_entries()
    print(f"cache: {cache_dir()} ({len(entries)} module(s), "
          f"{sum(e['size'] for e in entries) / 1e6:.1f} MB)")
    for e in entries:
        print(f"  {e['module']}  {e['size'] / 1e3:.0f} kB  "
              f"{time.strftime('%Y-%m-%d %H:%M', time.localtime(e['mtime']))}")
    return 0


def cmd_run(args):
    from lagrange2c.simulate.scenes import DEFAULT_SCENE  # (light: no SymPy yet)

    target = args.scene or DEFAULT_SCENE
    # within a second of starting: the imports and the derivation below take seconds
    say = _run_feedback()
    say.say(f"lagrange2c run {target}")
    with say.stage("loading the scene"):
        from lagrange2c.fileio import check_output_path
        from lagrange2c.parallel.launch import scene_runner
        from lagrange2c.simulate.driver import load_scene_file, run_scene
        from lagrange2c.simulate.scenes import SCENES, get

        threads = _threads(args)
        particles = args.particles
        if target in SCENES:
            scene = get(target)
        elif target.endswith(".toml"):
            scene, from_file = load_scene_file(target)
            particles = from_file if particles is None else particles
        else:
            scene = get(target)  # raises with the list of names
    if args.snapshots is not None:
        scene = dataclasses.replace(scene, n_outputs=args.snapshots)
    out = args.out or f"lagrange2c-run/{scene.name}"
    check_output_path(out, directory=True)  # before the compile and the run
    summary = scene_runner(run_scene)(scene, n=particles, out=out, threads=threads,  # MPI: P ranks
                                      t_end=args.t_end, build_options=_build_options(args),
                                      feedback=say, device=args.device, parameters=dict(args.set),
                                      **({"block_steps": args.block_steps,
                                          "block_sync_outputs": not args.block_through_outputs,
                                          "block_pair_limiter": args.block_pair_limiter}
                                         if args.block_steps is not None else {}),
                                      # the default directory is the tool's own: a rerun replaces it
                                      overwrite=args.overwrite or args.out is None)
    for line in _run_report(scene, summary):
        print(line)
    for warning in summary.get("warnings", []):
        print(f"lagrange2c: warning: {one_line(warning)}", file=sys.stderr)
    if "failed" in summary:
        print(f"lagrange2c: error: {one_line(summary['failed'])}; last good snapshot "
              f"{out}/{summary['last_good_snapshot']}", file=sys.stderr)
        print(f"results in {out}/")
        return 1
    files = [f for f in summary.get("files", []) if not f.startswith("snapshot_")]
    print(f"results in {out}/ (snapshots, {', '.join(files) or 'summary.json'})")
    return 0


def _run_feedback():
    from lagrange2c.simulate.feedback import Feedback

    return Feedback(sys.stdout)


def _run_report(scene, summary):
    """The lines a finished run prints: its size and speed, its errors (or why there
    are none), what it conserves, and the scene's diagnostics."""
    lines = [f"{scene.name}: N = {summary['n']}, {summary['steps']} steps to t = "
             f"{summary['t_end']:.4g} in {summary['wall_seconds']:.2f} s "
             f"({summary['particle_steps_per_second']:.3g} particle-steps/s)"]
    exact = summary.get("exact", {})
    lines += [f"  {k} = {v:.3e}" for k, v in summary["errors"].items()]
    if scene.exact is not None and not exact.get("valid", True):
        lines.append(f"  no comparison with the exact solution: {exact['reason']}")
    conserved = summary.get("conservation", {})
    for key, word in (("energy_rel_error", "energy"), ("momentum_abs_error", "momentum")):
        note = conserved.get(word, {})
        why = "" if note.get("conserved", True) else f" (not conserved: {note['reason']})"
        lines.append(f"  {key} = {summary[key]:.2e}{why}")
    diagnostics = summary.get("diagnostics")
    if diagnostics:
        lines.append("  diagnostics:")
        for k, v in diagnostics.items():
            if isinstance(v, (int, float)):
                lines.append(f"    {k} = {v:.4g}")
        t = diagnostics.get("t") or [summary["t_end"]]
        for k, v in diagnostics.items():  # a time series: its last value (plotted against t)
            if isinstance(v, list) and v and k != "t" and not k.startswith("t_"):
                lines.append(f"    {k} = {v[-1]:.4g} at t = {t[-1]:.4g}")
    elif "diagnostics_skipped" in summary:
        why = summary["diagnostics_skipped"]
        lines.append("  no diagnostics either: they compare with the same reference"
                     if why == exact.get("reason") else f"  no diagnostics: {why}")
    return lines


def cmd_scenes(args):
    from lagrange2c.simulate.scenes import DEFAULT_SCENE, SCENES

    for name, scene in SCENES.items():
        mark = " (default)" if name == DEFAULT_SCENE else ""
        print(f"{name:<24s} {scene.dimension}D  {scene.description}{mark}")
        print(f"{'':<28s}--particles N: {scene.particles}; default {scene.default_n}, "
              f"at least {scene.min_particles}")
    return 0


def cmd_report(args):
    from lagrange2c.studies.report import run_report

    path = run_report(args.out, quick=args.quick, peer_root=args.peer_root,
                      peer_json=args.peer_json)
    print(f"report: {path}")
    return 0


def cmd_stability(args):
    from lagrange2c.studies.stability import run_battery

    rows = run_battery(args.out, quick=args.quick)
    survived = sum(1 for r in rows if r.get("survived") in (True, "yes"))
    print(f"{survived}/{len(rows)} cases survived; table in {args.out}/stability.md")
    return 0


def cmd_demo(args):
    from lagrange2c.studies.demo import run_demo

    return run_demo(args.out)


def cmd_fit(args):
    from lagrange2c.differentiate.fitspec import load_fit
    from lagrange2c.fileio import check_output_path
    from lagrange2c.studies.fit import run_fit

    check_output_path(args.out, directory=True)  # before the compile and the fit
    result = run_fit(load_fit(args.fit), args.out, method=args.method, plot=args.plot or None,
                     build_options=_build_options(args))
    values = ", ".join(f"{k} = {v:.9g}" for k, v in result["values"].items())
    print(f"{result['method']}: {values}; misfit {result['misfit_start']:.3e} -> {result['misfit']:.3e} "
          f"in {result['forward_runs']} forward and {result['adjoint_runs']} adjoint runs, "
          f"{result['wall_s']:.2f} s")
    print(f"results in {args.out}/ ({', '.join(Path(f).name for f in result['files'])})")
    return 0


def _compiler_flags(s):
    s.add_argument("--march-native", action="store_true",
                   help="compile with -march=native (off by default: portable cached modules)")
    s.add_argument("--opt", action="append", metavar="FLAG",
                   help="optimisation flag instead of -O3 (repeatable, e.g. --opt=-O2)")


def _count(low, high=None):
    """An argparse type: an integer in [low, high], with a message that says which."""
    def parse(text):
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"must be an integer, got {text!r}") from None
        if value < low or (high is not None and value > high):
            bound = f"at least {low}" if high is None else f"from {low} to {high}"
            raise argparse.ArgumentTypeError(f"must be {bound}, got {value}")
        return value
    return parse


def _assignment(text):
    """An argparse type: NAME=VALUE with a finite number (--set of a run-time parameter)."""
    name, eq, value = text.partition("=")
    name = name.strip()
    if not eq or not name:
        raise argparse.ArgumentTypeError(f"must be NAME=VALUE, got {text[:60]!r}")
    try:
        number = float(value)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{name[:60]}: must be a number, got {value[:60]!r}") from None
    if not math.isfinite(number):
        raise argparse.ArgumentTypeError(f"{name[:60]}: must be finite, got {value[:60]!r}")
    return name, number


def _positive_number(text):
    """An argparse type: a finite float above 0."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be a number, got {text!r}") from None
    if not math.isfinite(value):
        raise argparse.ArgumentTypeError(f"must be finite, got {text!r}")
    if value <= 0:
        raise argparse.ArgumentTypeError(f"must be above 0, got {text}")
    return value


def _threads_option(s):
    s.add_argument("--threads", type=_count(0), default=None,
                   help="OpenMP threads (0, the default as in the Python API: all cores; "
                        "idle ones sleep, OMP_WAIT_POLICY=passive)")


def _command(sub, name, summary, description, **kw):
    """A subcommand: ``summary`` in the list of commands, ``description`` on its --help."""
    return sub.add_parser(name, help=summary, description=f"{summary[0].upper()}{summary[1:]}. "
                          f"{description}", **kw)


class _Parser(argparse.ArgumentParser):
    """argparse's errors as the one line every other error is (no usage block)."""

    def error(self, message):
        self.exit(2, f"lagrange2c: error: {one_line(message)} (see `{self.prog} --help`)\n")


def _scene_particles_epilog():
    """What --particles counts in each built-in scene (for `run --help` only: building
    the registry imports SymPy, which no other command line needs)."""
    from lagrange2c.simulate.scenes import SCENES

    return "--particles N in each scene:\n" + "\n".join(
        textwrap.fill(f"{name}: {scene.particles}; default {scene.default_n}, at least "
                      f"{scene.min_particles}", width=78, initial_indent="  ",
                      subsequent_indent="      ") for name, scene in SCENES.items())


class _RunHelpFormatter(argparse.RawDescriptionHelpFormatter):
    """Keeps the epilog's one line per scene (the description is wrapped by hand)."""


def parser(scene_help=False):
    """The command line; ``scene_help``: `run --help` lists what --particles counts."""
    p = _Parser(prog="lagrange2c", description=(
        "Compile symbolic SPH Lagrangians to fast, standalone C."))
    from lagrange2c import __version__

    p.add_argument("--version", action="version", version=f"lagrange2c {__version__}")
    sub = p.add_subparsers(dest="command", required=True)

    s = _command(sub, "emit", "write NAME.h and NAME.c for a model spec",
                 "Derives the model's equations of motion, optimises them and writes the "
                 "standalone C99 header and source (with --integrator also the leapfrog "
                 "step and time step for an embedding host; docs/embedding.md).")
    s.add_argument("spec")
    s.add_argument("-o", "--output", default=".", help="output directory (default: .)")
    s.add_argument("--integrator", action="store_true",
                   help="also emit NAME_advance (leapfrog) and NAME_stable_time_step")
    s.add_argument("--dissipation", metavar="JSON",
                   help='with --integrator: e.g. \'{"viscosity": {"alpha": 1, "beta": 2}}\'')
    s.add_argument("--build", default="", metavar="KINDS",
                   help="also write build files for a host: comma-separated cmake,make,pkgconfig")
    s.add_argument("--target", choices=("c", "cuda"), default="c",
                   help="c: NAME.h and NAME.c (default); cuda: NAME.cu and NAME_cuda.h")
    s.set_defaults(func=cmd_emit)

    s = _command(sub, "derive", "print the derivation as Markdown with LaTeX",
                 "The kernel, the interpolant, the discrete Lagrangian, its variation, the "
                 "Euler-Lagrange equation per particle and the loop formulas after CSE; for a "
                 "spec with a [continuum] section the field equations and their meaning.")
    s.add_argument("spec", nargs="?")
    s.add_argument("--beyond", action="store_true",
                   help="derive seed section 5 (examples/beyond_monaghan.toml: velocity and "
                        "multiplier fields) instead")
    s.add_argument("-o", "--output", help="write to this file instead of stdout")
    s.set_defaults(func=cmd_derive)

    s = _command(sub, "eval", "compile (cached) and evaluate the equations of motion",
                 "Reads a particle state from an .npz file, evaluates the compiled model once "
                 "(or --repeat times, printing the median time) and writes its outputs.")
    s.add_argument("spec")
    s.add_argument("--state", required=True, help="IN.npz with x (N,d), v (N,d), m (N,), h (N,)")
    s.add_argument("--out", required=True, help="OUT.npz: rho, a, h, drho_dt and more")
    s.add_argument("--repeat", type=_count(1), default=1,
                   help="evaluate K times, print the median time")
    _threads_option(s)
    s.add_argument("--timing", action="store_true", help="print the timing line even for K=1")
    _compiler_flags(s)
    s.set_defaults(func=cmd_eval)

    s = _command(sub, "check", "cross-check the compiled C against SymPy",
                 "Evaluates the derived, unoptimised passes in 30-digit arithmetic and the "
                 "written-out N-particle Lagrangian on random states; exit 0 within "
                 "--tolerance, 1 above it.")
    s.add_argument("spec")
    s.add_argument("--particles", type=_count(1), default=40,
                   help="particles of the random state for the SymPy pass evaluation")
    s.add_argument("--explicit-particles", type=_count(0), default=5,
                   help="particles of the written-out N-particle Lagrangian (0: skip)")
    s.add_argument("--seed", type=int, default=0)
    s.add_argument("--tolerance", type=_positive_number, default=None,
                   help="largest relative difference accepted (default 1e-12; a float32 build, "
                        "[codegen] precision = \"mixed\" or \"single\": its bound 1e-5)")
    s.set_defaults(func=cmd_check)

    s = _command(sub, "cache", "show or clear the cache of compiled models",
                 "Compiled modules are kept by a hash of their source, compiler and flags "
                 "($LAGRANGE2C_CACHE_DIR, else the user cache directory).")
    s.add_argument("action", nargs="?", choices=("show", "clear"), default="show")
    s.set_defaults(func=cmd_cache)

    s = _command(sub, "run", "run a scene (built-in name or scene TOML); no argument: the "
                             "default scene",
                 "Derives, compiles and integrates the scene in C; writes snapshots (SWIFT "
                 "layout), summary.json and plots to --out, and prints the errors against "
                 "the exact solution (where one applies) and the scene's diagnostics. "
                 "`lagrange2c scenes` says what --particles counts in each scene.",
                 formatter_class=_RunHelpFormatter,
                 epilog=_scene_particles_epilog() if scene_help else None)
    s.description = textwrap.fill(s.description, width=78)
    s.add_argument("scene", nargs="?", help="built-in scene name or SCENE.toml")
    s.add_argument("--out", help="output directory (default: lagrange2c-run/<scene>, whose "
                                   "previous run a new one replaces)")
    s.add_argument("--overwrite", action="store_true",
                   help="replace a previous run in --out (only the files it wrote are removed)")
    s.add_argument("--particles", type=_count(1), metavar="N",
                   help="resolution: what N counts depends on the scene (particles per side, "
                        "or along the main axis; see `lagrange2c scenes`); the scene's default "
                        "if absent")
    _threads_option(s)
    s.add_argument("--t-end", type=_positive_number, help="stop at this time instead of the scene's")
    s.add_argument("--snapshots", type=_count(1, 100_000), metavar="K",
                   help="snapshot intervals (K + 1 snapshots; the scene's default if absent)")
    s.add_argument("--device", choices=("cpu", "cuda"), default="cpu",
                   help="cpu: the C (default); cuda: the CUDA target on a GPU (docs/cuda.md)")
    s.add_argument("--block-steps", type=_count(0, 40), metavar="BINS",
                   help="individual time steps in BINS power-of-two bins below the largest, "
                        "with a neighbour limiter (docs/block_steps.md); absent: one global step")
    s.add_argument("--block-through-outputs", action="store_true",
                   help="with --block-steps: the cycles run through the snapshot times, each snapshot "
                        "drifted and predicted as SWIFT writes them (the trajectory independent of "
                        "the snapshot times); default: every snapshot time a full sync point, the "
                        "state of a full evaluation (docs/block_steps.md)")
    s.add_argument("--block-pair-limiter", action=argparse.BooleanOptionalAction, default=None,
                   help="with --block-steps: the neighbour limiter over the pairs within the larger "
                        "kernel reach themselves, the default (--no-block-pair-limiter: over the levels' "
                        "blocks of cells, a superset: docs/block_steps.md)")
    s.add_argument("--set", type=_assignment, action="append", default=[], metavar="NAME=VALUE",
                   help="a run-time parameter of the scene's model ([codegen] runtime_parameters, "
                        "or a dissipation coefficient of its runtime_parameters): no recompilation "
                        "(docs/parameters.md); repeatable")
    _compiler_flags(s)
    s.set_defaults(func=cmd_run)

    s = _command(sub, "fit", "calibrate parameters and initial velocities against a target state",
                 "Reads FIT.toml (the model or scene, the unknowns with start values and bounds, "
                 "the target snapshot or .npz, the method; docs/sensitivities.md), fits by "
                 "L-BFGS-B with the adjoint gradient (or finite differences, or Nelder-Mead) and "
                 "writes fit.json (and fit.png) to --out.")
    s.add_argument("fit", metavar="FIT.toml")
    s.add_argument("--out", default="lagrange2c-fit", help="output directory (default: lagrange2c-fit)")
    s.add_argument("--method", choices=("lbfgsb-adjoint", "lbfgsb-fd", "nelder-mead"),
                   help="instead of the fit file's [method] name")
    s.add_argument("--plot", action="store_true", help="also write fit.png (misfit vs forward runs)")
    _compiler_flags(s)
    s.set_defaults(func=cmd_fit)

    s = _command(sub, "scenes", "list the built-in scenes",
                 "Each scene's dimension, description and what its --particles counts.")
    s.set_defaults(func=cmd_scenes)

    s = _command(sub, "report", "error against run time: sweep scenes, kernels, resolutions",
                 "Writes report.md, figures and results.json, with PySPH on the same axes "
                 "where a PySPH environment is found.")
    s.add_argument("--quick", action="store_true", help="a few minutes on 2 cores")
    s.add_argument("--out", default="lagrange2c-report")
    s.add_argument("--peer-root", default=".", metavar="CHECKOUT",
                   help="a lagrange2c checkout with benchmarks/.venv-pysph for the PySPH curves "
                        "(default: the current directory; absent: the curves are skipped)")
    s.add_argument("--peer-json", metavar="FILE",
                   help="PySPH's runs (default: CHECKOUT/benchmarks/results/peer_report.json, "
                        "made by benchmarks/pysph/peer_report.py)")
    s.set_defaults(func=cmd_report)

    s = _command(sub, "stability", "run the battery of stiff and extreme cases",
                 "Writes a table of which cases survive to --out/stability.md.")
    s.add_argument("--quick", action="store_true")
    s.add_argument("--out", default="lagrange2c-stability")
    s.set_defaults(func=cmd_stability)

    s = _command(sub, "demo", "derive, compile, check and evaluate a built-in 2D model",
                 "A tour of the pipeline in a few seconds, written to --out.")
    s.add_argument("--out", default="lagrange2c-demo", help="output directory")
    s.set_defaults(func=cmd_demo)
    return p


def one_line(text):
    """``text`` on one line: newlines and other control characters escaped (a name
    like "x\\n" in a message must not start a second line a caller could misread)."""
    return "".join(c if c.isprintable() or c == " " else c.encode("unicode_escape")
                   .decode("ascii") for c in str(text))


def _compile_error_line(exc):
    """The first line of a compile error; the whole compiler output goes to a log."""
    first, _, rest = str(exc).partition("\n")
    if not rest.strip():
        return first
    try:
        fd, log = tempfile.mkstemp(prefix="lagrange2c-compile-", suffix=".log")
        with os.fdopen(fd, "w") as fh:
            fh.write(str(exc) + "\n")
    except OSError:
        return f"{first} (compiler output not saved: no writable temporary directory)"
    return f"{first} (compiler output in {log})"


def _error(message):
    print(f"lagrange2c: error: {one_line(message)}", file=sys.stderr)
    return 2


def main(argv=None):
    from lagrange2c.parallel.launch import quiet_other_ranks  # (light: no MPI)

    quiet_other_ranks()  # under mpiexec rank 0 alone speaks: a bad value is one line, not one a rank
    argv = sys.argv[1:] if argv is None else argv
    run_help = bool(argv) and argv[0] == "run" and ("-h" in argv or "--help" in argv)
    args = (parser(scene_help=True) if run_help else parser()).parse_args(argv)
    try:
        return args.func(args)
    except CompileError as exc:
        return _error(_compile_error_line(exc))
    except Lagrange2cError as exc:
        return _error(exc)
    except KeyboardInterrupt:
        print("lagrange2c: interrupted", file=sys.stderr)
        return 130
    except OSError as exc:  # a file the user named: no traceback for a user's mistake
        where = f"{exc.filename}: " if exc.filename else ""
        return _error(f"{where}{exc.strerror or exc} (a file or directory given on the "
                      "command line cannot be used)")
    except MemoryError:
        return _error("out of memory: use fewer particles or outputs")


if __name__ == "__main__":
    sys.exit(main())
