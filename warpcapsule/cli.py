"""Command line: `warpcapsule run SCENE -o OUT.h5`, resume, and the report/analysis commands.

    warpcapsule run [SCENE] -o OUT.h5 [--device cpu|cuda:0] [--precision fp64|fp32|mixed] [--set membrane.G=0.1 ...]
    warpcapsule resume OUT.h5 [--t-end T]  continue a run in its file from its last checkpoint
    warpcapsule check SCENE            validate a scene as run does (geometry included) and print it in full
    warpcapsule stability SCENE        eigenvalues of the velocity linearised about the unstressed shape
    warpcapsule report OUT.h5          figures and a markdown summary of a run
    warpcapsule critical-G SCENE       bracket the critical G by bisection between steady and unsteady runs
    warpcapsule convergence SCENE      error against run time over grids, time steps, integrators, precisions
SCENE is a TOML file or the name of a bundled scene (default, seed, spheroid, ...).

Exit status: 0 done; 2 refused before any work (the message names the field or option and what is
allowed; nothing is written); 3 a run stopped by a health check (every good frame kept); 130
interrupted (Ctrl-C; the file says "interrupted"); 1 failed (the file says "failed" and why).
"""

from __future__ import annotations

import argparse
import logging
import math
import os
import sys
from importlib import resources
from pathlib import Path


def bundled_scenes() -> dict:
    d = resources.files("warpcapsule") / "scenes"
    return {p.name[:-5]: p for p in d.iterdir() if p.name.endswith(".toml")}


log = logging.getLogger("warpcapsule")


class ConsoleHandler(logging.Handler):
    """Messages of the `warpcapsule` loggers for a terminal: INFO and DEBUG to stdout, WARNING and above
    to stderr, both looked up at each message (so that redirection and capture see them)."""

    def emit(self, record):
        try:
            stream = sys.stderr if record.levelno >= logging.WARNING else sys.stdout
            print(self.format(record), file=stream, flush=True)
        except Exception:  # noqa: BLE001 - logging's own convention
            self.handleError(record)


def setup_logging(level: int = logging.INFO):
    """The command line's logging: one ConsoleHandler on the `warpcapsule` logger at `level` (plain
    messages; debug ones name their module). The library itself only logs: a program that imports it
    configures logging as it likes."""
    for h in list(log.handlers):
        if isinstance(h, ConsoleHandler):
            log.removeHandler(h)
    h = ConsoleHandler()
    h.setFormatter(logging.Formatter("%(message)s" if level > logging.DEBUG else "[%(name)s] %(message)s"))
    log.addHandler(h)
    log.setLevel(level)
    log.propagate = False


def resolve_scene(name: str | None):
    from . import scene as sc

    if name is None:
        name = "default"
    p = Path(name)
    if p.exists():
        return p, sc.read_text(p)
    scenes = bundled_scenes()
    if name in scenes:
        return Path(f"<bundled {name}>"), scenes[name].read_text()
    raise sc.SceneError(f"scene {name!r}: no such file and no bundled scene of that name "
                        f"(bundled: {', '.join(sorted(scenes))})")


def load_scene(args):
    from . import scene as sc

    path, text = resolve_scene(args.scene)
    return sc.load(text=text, overrides=sc.parse_overrides(args.set)), path


def _numbers(text: str, option: str, zero: bool = False) -> list:
    """Comma-separated numbers > 0 (>= 0 with zero) of an option, or a SceneError naming it."""
    from .errors import SceneError

    out = []
    for v in text.split(","):
        try:
            x = float(v)
        except ValueError:
            raise SceneError(f"{option} = {text!r}: {v.strip()!r} is not a number") from None
        if not math.isfinite(x) or x < 0 or (x == 0 and not zero):
            raise SceneError(f"{option} = {text!r}: every value must be a finite number {'>=' if zero else '>'} 0")
        out.append(x)
    return out


def cmd_run(args) -> int:
    from . import mesh
    from . import model as mdl
    from . import output
    from . import simulation as sim

    scene, path = load_scene(args)
    mdl.check_precision(args.precision)
    mdl.check_device(args.device)
    if args.output is None:  # a run always keeps its result: <scene>.h5 here, numbered, never an existing file
        args.output = default_output(args.scene)
        log.info(f"no -o given: writing {args.output}")
    if args.output is not None:
        n = sum(mesh.node_count(c) for c in scene.capsules)
        output.check_output_path(args.output, args.overwrite, protect=[path] if path.exists() else [],
                                 need_bytes=output.estimate_bytes(scene, n))
    log.debug("resolved scene:\n%s", scene.to_toml())
    model = mdl.Model.from_scene(scene, device=args.device, precision=args.precision, force=args.force)
    if args.precision == "mixed":
        log.warning("precision mixed: the far field's pairs in fp32, summed in fp64, the rest fp64; its error "
                    "against fp64 is in docs/results.md (warpcapsule convergence --precisions fp64,mixed measures it)")
    if args.precision == "fp32":
        log.warning("precision fp32: single-precision kernels; the measured error against fp64 is in docs/method.md "
              "and docs/convergence (warpcapsule convergence --precisions fp64,fp32 measures it for a scene)")
    meshes = ", ".join(sorted({mesh.MESHES.get(c.mesh).label(c) for c in scene.capsules}))
    log.info(f"warpcapsule run {path}: {model.mesh.n_capsules} capsule(s), mesh {meshes} ({model.n_nodes} nodes), "
          f"{membranes_line(scene)}, forces {scene.membrane.forces}, "
          f"dt = {scene.time.dt}, t_end = {scene.time.t_end:g}, {scene.time.integrator}, device {args.device}, "
          f"{args.precision}")
    s = sim.Simulation(model, path=args.output, progress=not args.quiet, meta={"scene_path": str(path)},
                       overwrite=args.overwrite)
    return _finish(s, args.output)


def default_output(scene_arg) -> str:
    """<scene name>.h5 in the working folder, or <name>-1.h5, -2, ... when that exists."""
    stem = Path(scene_arg).stem if scene_arg else "default"
    name, k = f"{stem}.h5", 0
    while Path(name).exists():
        k += 1
        name = f"{stem}-{k}.h5"
    return name


def membranes_line(scene) -> str:
    """The membranes for the banner: one when every capsule has the same, else each group of capsules."""
    groups = {}
    for i, m in enumerate(scene.membranes()):
        bend = f", bending {m.bending:g}" if m.bending > 0 else ""
        groups.setdefault(f"law {m.law}, G = {m.G:g}{bend}", []).append(i)
    if len(groups) == 1:
        return next(iter(groups))
    return "; ".join(f"capsule{'s' if len(ix) > 1 else ''} {','.join(map(str, ix))}: {k}" for k, ix in groups.items())


def _finish(s, output) -> int:
    """Run a simulation to its end and report: exit 0 completed, 3 stopped, 130 interrupted, 1 failed."""
    try:
        r = s.run()
    except KeyboardInterrupt:
        log.error(f"\ninterrupted at step {s.state.step}, kt = {s.state.t:.4g}"
                  + (f"; {output} keeps every frame written (continue with: warpcapsule resume {output})" if output
                     else ""))
        return 130
    except Exception as e:  # recorded in the file as "failed"; a message, the traceback only if asked
        if os.environ.get("WARPCAPSULE_DEBUG"):
            raise
        log.error(f"failed at step {s.state.step}, kt = {s.state.t:.4g}: {type(e).__name__}: {e} "
                  "(WARPCAPSULE_DEBUG=1 shows the traceback)")
        return 1
    d = r.final
    log.info(f"{r.status}: {r.steps} steps to kt = {r.t:.4g} in {r.wall_time:.1f} s "
          f"({r.wall_time / max(r.steps, 1) * 1e3:.2f} ms/step)")
    nc = s.model.n_capsules
    for c in range(nc):
        tag = f"capsule {c}: " if nc > 1 else ""
        if d:
            log.info(f"{tag}D_xy = {d['D_xy'][c]:.4f}, theta = {d['theta'][c] / math.pi:.4f} pi, "
                  f"volume = {d['volume'][c]:.5f}, area = {d['area'][c]:.5f}")
    outcome = getattr(s, "outcome", None) or []
    if outcome:
        words = {"steady": "steady", "periodic": "periodic (tank-treading or swinging)", "unsettled": "not settled",
                 "elongating": "still elongating"}
        log.info("outcome: " + "; ".join((f"capsule {c} " if nc > 1 else "") + words.get(o, o)
                                         for c, o in enumerate(outcome))
                 + ("" if all(o in ("steady", "periodic") for o in outcome) else
                    " (no steady state by the end: a longer time.t_end, or see checks.steady_window)"))
    if output:
        log.info(f"wrote {output} ({r.frames} frames)")
    if r.status != "completed":
        log.error(f"{r.status}: {r.reason}")
        return 3 if r.status == "stopped" else 1
    return 0


def cmd_resume(args) -> int:
    from . import simulation as sim

    if args.t_end is not None and not (math.isfinite(args.t_end) and args.t_end > 0):
        from .errors import SceneError

        raise SceneError(f"--t-end {args.t_end!r}: must be a finite kt > 0")
    s = sim.Simulation.resume(args.run, t_end=args.t_end, device=args.device, progress=not args.quiet)
    log.info(f"warpcapsule resume {args.run}: from step {s.state.step}, kt = {s.state.t:.6g} to "
          f"kt = {s.scene.time.t_end:g} on {s.model.device}, {s.model.precision}")
    return _finish(s, args.run)


def cmd_check(args) -> int:
    """The validation `run` does before any work, geometry included (mesh.build_mesh), no device."""
    from . import mesh

    scene, path = load_scene(args)
    m = mesh.build_mesh(scene, force=args.force)
    print(f"# {path}: valid ({m.n_capsules} capsule(s), {m.n_nodes} nodes)")
    print(scene.to_toml())
    return 0


def cmd_stability(args) -> int:
    import numpy as np

    from . import model as mdl
    from . import stability as st

    scene, path = load_scene(args)
    model = mdl.Model.from_scene(scene, device=args.device, precision="fp64")
    if args.radius:  # matrix-free: the few fastest modes, and the explicit step they allow against dt = "auto"'s
        from . import stepper

        r = st.spectral_radius(model)
        G = st.the_G(model)
        rho = r.rho_G / G
        integ = scene.time.integrator
        limit, est = stepper.REAL_AXIS_LIMIT[integ] / rho, stepper.scene_dt_limit(scene)
        print(f"{path}: {3 * model.n_nodes} modes; the {len(r.eigenvalues)} of largest |sigma G| "
              f"({r.matvecs} Jacobian-vector products):")
        print("  " + ", ".join(f"{w.real:.5g}" + (f"{w.imag:+.3g}j" if abs(w.imag) > 1e-8 * abs(w) else "")
                               for w in r.eigenvalues))
        stabilized = scene.numerics.bending_step == "stabilized" and any(m.bending > 0 for m in scene.membranes())
        print(f"spectral radius {r.rho_G:.5g} E h/(mu a), {rho:.5g} k at G = {G:g}: the rest state's {integ} limit "
              f"k dt = {limit:.4g}; the dt = \"auto\" estimate {est:.4g} is {est / limit:.3f} of it"
              + (" (rho has the bending modes, which numerics.bending_step = \"stabilized\" takes out of the "
                 "explicit step and the estimate leaves out: compare with bending_step = \"explicit\")" if stabilized
                 else "" if est <= limit else " (above: the estimate admits a step the rest state cannot take)"))
        print("growing modes (Re sigma > 0, as the seed's scheme has) are slow ones, not among these: the dense "
              "spectrum (without --radius) counts them")
        return 0
    if 3 * model.n_nodes > 6000:
        log.warning(f"stability: {3 * model.n_nodes} modes: the dense spectrum forms J from {6 * model.n_nodes} "
                    "velocity evaluations and takes every eigenvalue; --radius finds the fastest ones matrix-free")
    sp = st.spectrum(model)
    print(f"{path}: {3 * model.n_nodes} modes, {sp.n_rigid} neutral (rigid motions)")
    print(f"largest Re(sigma G) of the rest: {sp.max_real:.4e}  ({sp.n_unstable} with Re > 0)")
    ev = sp.eigenvalues[sp.n_rigid:]
    slow = np.sort(-ev.real[ev.real < 0])[:6]
    print("slowest decay times mu a/(E h):", ", ".join(f"{1 / v:.4f}" for v in slow))
    print(f"asymmetry of the linearised operator: {sp.asymmetry:.3f}")
    return 0 if sp.n_unstable == 0 else 4


def cmd_report(args) -> int:
    from . import report
    from . import scene as sc

    frames = _numbers(args.frames, "--frames", zero=True) if args.frames else None
    movie = args.movie_format if args.movie else None
    if not args.movie and args.movie_format != "gif":
        raise sc.SceneError("--movie-format: give --movie too")
    for p in report.write_report(args.run, args.out, frames=frames, field=args.field, movie=movie):
        log.info(f"wrote {p}")
    return 0


def cmd_export(args) -> int:
    from . import export

    files = export.export(args.run, args.format, args.out)
    log.info(f"wrote {len(files)} files in {files[0].parent}" + (f" (open {files[-1].name})" if args.format == "vtu" else
                                                              f" (open {files[0].name})"))
    return 0


def cmd_sweep(args) -> int:
    from . import sweep

    from . import scene as sc

    # every point validated before any task starts
    sw = sweep.load_sweep(args.sweep, overrides=sc.parse_overrides(args.set))
    if args.dry_run:
        print(f"sweep {sw.name}: {len(sw.points)} points ({sw.combine} of {', '.join(sw.axes)})")
        for k, pt in enumerate(sw.points):
            f = Path(args.out) / "points" / f"{sw.point_id(k)}.h5"
            print(f"  {k:4d} {sw.point_id(k)} {sweep.file_state(f)[0]:11s} {pt}")
        return 0
    rows = sweep.run_sweep(sw, args.out, scheduler=args.scheduler, workers=args.workers, device=args.device,
                           progress=not args.quiet, echo=log.info)
    return 0 if all(r.get("status") in sweep.FINAL for r in rows) else 3


def cmd_critical(args) -> int:
    from . import critical
    from .errors import SceneError

    scene, path = load_scene(args)
    for opt, v in (("--low", args.low), ("--high", args.high), ("--t-max", args.t_max)):
        if not (math.isfinite(v) and v > 0):
            raise SceneError(f"{opt} {v!r}: must be a finite number > 0")
    if args.high <= args.low:
        raise SceneError(f"--high {args.high!r}: must be above --low {args.low!r}")
    if args.iterations < 1:
        raise SceneError(f"--iterations {args.iterations!r}: must be >= 1")
    try:
        probes, (lo, hi) = critical.bracket(scene, args.low, args.high, args.iterations, args.t_max, args.device)
    except ValueError as e:
        if isinstance(e, SceneError):
            raise
        log.error(f"error: {e}")
        return 2
    N, M = scene.capsule.grid
    print(f"critical G for {path} on {N}x{M} (steady by kt = {args.t_max:g}): between {lo:.5g} (steady) and "
          f"{hi:.5g} (not steady)")
    return 0


def cmd_convergence(args) -> int:
    from . import convergence as cv
    from . import model as mdl
    from . import scene as sc
    from . import stepper
    from .errors import SceneError

    if args.reanalyse:
        if not (Path(args.reanalyse) / "convergence.csv").is_file():
            raise SceneError(f"--reanalyse {args.reanalyse!r}: no convergence.csv in that folder")
        runs, refs, orders, outputs = cv.load(args.reanalyse)
        for p in cv.write(Path(args.reanalyse), str(args.reanalyse), runs, refs, orders, outputs, runs[0].device):
            log.info(f"wrote {p}")
        for o in outputs:
            for line in cv.recommend(runs, refs, o):
                print(line)
        return 0
    scene, path = load_scene(args)
    grids = sc.parse_meshes(args.grids)
    if args.tols:
        dts, tols = ["auto"], _numbers(args.tols, "--tols")
    else:
        dts, tols = _numbers(args.dts, "--dts"), None
        for integ in args.integrators.split(","):  # every fixed step must be stable on the finest grid
            if integ in stepper.INTEGRATORS:
                try:
                    scene.replace(**{**grids[-1].keys, "time.dt": max(dts), "time.integrator": integ})
                except SceneError as e:
                    raise SceneError(f"--dts {args.dts!r} on {grids[-1].label} ({integ}): {str(e).split(': ', 1)[1]}") from None
    integrators, precisions = args.integrators.split(","), args.precisions.split(",")
    for v in integrators:
        if v not in stepper.INTEGRATORS:
            raise SceneError(f"--integrators {v!r}: allowed {', '.join(stepper.INTEGRATORS)}")
    for v in precisions:
        mdl.check_precision(v)
    mdl.check_device(args.device)
    outputs = args.outputs.split(",")
    for o in outputs:
        if not (o.startswith("D_xy@") or o in ("D_inf", "theta_inf", "theta2_inf", "volume", "Sxy")):
            raise SceneError(f"--outputs {o!r}: allowed D_xy@T, D_inf, theta_inf, theta2_inf, volume, Sxy")
        if o.startswith("D_xy@"):
            _numbers(o.split("@", 1)[1], f"--outputs {o!r}: T")
    out = Path(args.out)
    if out.exists() and not out.is_dir():
        raise SceneError(f"--out {args.out!r}: exists and is not a folder")
    runs, refs, orders = cv.study(scene, grids, dts, integrators, precisions, outputs, args.device, tols, log=print)
    for p in cv.write(out, str(path), runs, refs, orders, outputs, args.device):
        log.info(f"wrote {p}")
    for o in outputs:
        for line in cv.recommend(runs, refs, o):
            print(line)
    return 0


def main(argv=None) -> int:
    from . import init_warp
    from . import scene as sc

    init_warp()
    from . import __version__

    p = argparse.ArgumentParser(prog="warpcapsule", description=__doc__.split("\n")[0])
    p.add_argument("--version", action="version", version=f"warpcapsule {__version__}")
    p.add_argument("-v", "--verbose", dest="log_verbose", action="store_true",
                   help="debug messages too (each frame of a run, the resolved scene); before the command")
    p.add_argument("-q", "--quiet", dest="log_quiet", action="store_true",
                   help="warnings and errors only, no progress bar; before the command (a command's own -q "
                        "only drops the progress bar)")
    sub = p.add_subparsers(dest="cmd", required=True)

    def scene_args(q, device=True):
        q.add_argument("scene", nargs="?", default=None, help="scene TOML file or bundled scene name (default: default)")
        q.add_argument("--set", action="append", metavar="SECTION.KEY=VALUE", help="override a scene key")
        if device:
            q.add_argument("--device", default="cpu", help="Warp device: cpu or cuda:0")

    q = sub.add_parser("run", help="run a scene")
    scene_args(q)
    q.add_argument("-o", "--output", default=None, help="HDF5 output file (refused if it exists, unless --overwrite)")
    q.add_argument("--overwrite", action="store_true", help="replace an existing output file")
    q.add_argument("--force", action="store_true", help="build a mesh larger than the host-memory check allows")
    q.add_argument("--precision", default="fp64", help="fp64 (default), fp32, or mixed (the far field's pairs in fp32, "
                   "summed in fp64; the rest fp64)")
    q.add_argument("-q", "--quiet", action="store_true", help="no progress bar")
    q.set_defaults(func=cmd_run)

    q = sub.add_parser("resume", help="continue a run in its file from its last complete checkpoint")
    q.add_argument("run", help="OUT.h5 of a run (completed, stopped, interrupted or killed)")
    q.add_argument("--t-end", type=float, default=None, help="final kt (extends a completed run)")
    q.add_argument("--device", default=None, help="Warp device (default: the run's own)")
    q.add_argument("-q", "--quiet", action="store_true", help="no progress bar")
    q.set_defaults(func=cmd_resume)

    q = sub.add_parser("check", help="validate a scene (as run does, geometry included) and print it in full")
    scene_args(q, device=False)
    q.add_argument("--force", action="store_true", help="accept a mesh larger than the host-memory check allows")
    q.set_defaults(func=cmd_check)

    q = sub.add_parser("stability", help="linear stability about the unstressed shape")
    scene_args(q)
    q.add_argument("--radius", action="store_true", help="only the modes of largest |sigma| (matrix-free, ARPACK: fine "
                   "grids) and the explicit step they allow against the dt = \"auto\" estimate")
    q.set_defaults(func=cmd_stability)

    q = sub.add_parser("report", help="figures and a markdown summary of a run")
    q.add_argument("run", help="OUT.h5 of a run")
    q.add_argument("--out", default=None, help="folder for the report (default: OUT_report/ beside OUT.h5)")
    q.add_argument("--frames", default=None, help="kt values of the surface views, comma-separated (default: first, "
                   "middle and last frame)")
    q.add_argument("--field", default=None, help="colouring of the surface views: radius, or a per-node field the run "
                   "wrote (T_max, T_min, thickness, ...; default T_max when written, else radius)")
    q.add_argument("--movie", action="store_true", help="also a movie of every frame (surface.gif)")
    q.add_argument("--movie-format", default="gif", help="gif (default, needs nothing more) or mp4 (needs ffmpeg)")
    q.set_defaults(func=cmd_report)

    q = sub.add_parser("export", help="the run's moving surfaces for ParaView/VisIt (meshio: vtu series + .pvd, or xdmf)")
    q.add_argument("run", help="OUT.h5 of a run (with output.frames = true)")
    q.add_argument("--format", default="vtu", help="vtu (one file per frame and a .pvd collection) or xdmf")
    q.add_argument("--out", default=None, help="folder (default: OUT_<format>/ beside OUT.h5)")
    q.set_defaults(func=cmd_export)

    q = sub.add_parser("sweep", help="a family of scenes (SWEEP.toml: base scene, axes) on Dask; a table of outputs")
    q.add_argument("sweep", help="SWEEP.toml, or a bundled sweep (fig6)")
    q.add_argument("-o", "--out", required=True, help="folder: points/<id>.h5, summary.csv, summary.json, plot.png")
    q.add_argument("--scheduler", default=None, help="address of a running Dask scheduler (default: a LocalCluster)")
    q.add_argument("--workers", type=int, default=None, help="LocalCluster worker processes (default: one per CPU "
                   "core, or per GPU with --device cuda; 0: every point in this process)")
    q.add_argument("--device", default="cpu", help="cpu, or cuda (one worker per card, each pinned to its own)")
    q.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                   help="override a key of the base scene for every point (the axes apply after it)")
    q.add_argument("--dry-run", action="store_true", help="list the points, their ids and file states; run nothing")
    q.add_argument("-q", "--quiet", action="store_true", help="no progress bar")
    q.set_defaults(func=cmd_sweep)

    q = sub.add_parser("critical-G", help="bracket the G above which no steady shape is reached")
    scene_args(q)
    q.add_argument("--low", type=float, default=0.05, help="a steady G")
    q.add_argument("--high", type=float, default=1.0, help="an unsteady G")
    q.add_argument("--iterations", type=int, default=5)
    q.add_argument("--t-max", type=float, default=20.0, help="kt by which a run must be steady")
    q.set_defaults(func=cmd_critical)

    q = sub.add_parser("convergence", help="error against run time over grids, time steps, integrators, precisions")
    scene_args(q)
    q.add_argument("--grids", default="8x4,16x8,24x12,32x16", help="a ladder NxM,... (latlong) or gS,... (geodesic)")
    q.add_argument("--dts", default="0.008,0.004,0.002", help="fixed time steps, coarse to fine (each below the finest grid's explicit limit)")
    q.add_argument("--tols", default=None, help='tolerances for dt = "auto" instead of --dts, loose to tight')
    q.add_argument("--integrators", default="rk2")
    q.add_argument("--precisions", default="fp64")
    q.add_argument("--outputs", default="D_inf", help="D_xy@T, D_inf, theta_inf, theta2_inf, volume, Sxy (comma-separated)")
    q.add_argument("--out", default="convergence", help="folder for convergence.{csv,md,png}")
    q.add_argument("--reanalyse", default=None, metavar="FOLDER", help="re-analyse a finished study's convergence.csv")
    q.set_defaults(func=cmd_convergence)

    args = p.parse_args(argv)
    setup_logging(logging.WARNING if args.log_quiet else logging.DEBUG if args.log_verbose else logging.INFO)
    if args.log_quiet and hasattr(args, "quiet"):
        args.quiet = True
    try:
        return args.func(args)
    except sc.SceneError as e:
        log.error(f"error: {e}")
        return 2
    except KeyboardInterrupt:
        log.error("\ninterrupted")
        return 130


if __name__ == "__main__":
    sys.exit(main())
