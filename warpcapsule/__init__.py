"""warpcapsule: liquid capsules enclosed by elastic membranes in Stokes flow (boundary elements, Warp).

Reproduces Pozrikidis (1995), J. Fluid Mech. 297, 123-152, and goes beyond it. Names from the paper:
G = mu k a / (E h) (dimensionless shear rate), D_xy (Taylor deformation of the xy-trace), lam
(viscosity ratio), theta (inclination), Sigma (particle stress tensor).

The Python API (docs/api.md; what `warpcapsule run` does, in three lines):

    import warpcapsule as wc
    sim = wc.simulate(wc.load_scene("default", {"membrane.G": 0.1}), output="out.h5")
    D = sim.series("D_xy")                      # at every frame; sim.series("t") the times

  load_scene(name_or_path="default", overrides=None) -> Scene   a bundled scene or a TOML file, validated
  simulate(scene, output=None, device="cpu", precision="fp64", progress=False) -> Simulation (already run)
  read_run(path) -> Run            a run's file: .t, .D_xy, .theta, .diagnostics, .attrs, .scene
  Scene, Simulation, Model, SceneError; the modules theory, placement, report (write_report)
  log_to_console(level="INFO")     show the `warpcapsule` loggers' messages as the command line does

Messages go to the standard `logging` module (loggers under "warpcapsule"): a run that stops or fails,
a sweep's failed points, are WARNINGs, which Python shows on stderr unless logging is configured;
progress and summaries (the end of a run, a sweep's points, the convergence ladders) are INFO, shown by
log_to_console() or logging.basicConfig(level=logging.INFO).
"""

import logging as _logging
import os as _os
import sys as _sys
from pathlib import Path as _Path

__version__ = "0.1.0"


def _source_tree_kernels():
    """In a clone's root (the source tree first on sys.path) warpcapsule.kernels is the top-level kernels/
    folder, which an install maps into the package: map it here too, so the clone imports as it stands."""
    here = _Path(__file__).resolve().parent
    src = here.parent / "kernels"
    if (here / "kernels").exists() or "warpcapsule.kernels" in _sys.modules or not (src / "__init__.py").exists():
        return
    import importlib.util

    spec = importlib.util.spec_from_file_location("warpcapsule.kernels", src / "__init__.py",
                                                  submodule_search_locations=[str(src)])
    if spec is None:
        return
    mod = importlib.util.module_from_spec(spec)
    _sys.modules["warpcapsule.kernels"] = mod
    spec.loader.exec_module(mod)


_source_tree_kernels()

import warp as _wp  # noqa: E402

_wp.config.log_level = _wp.LOG_WARNING
_wp.config.enable_backward = False
if _os.environ.get("WARPCAPSULE_VERBOSE"):
    _wp.config.log_level = _wp.LOG_INFO


def init_warp():
    """wp.init() without the native CUDA-driver notice on a machine that has no GPU (Warp prints it to the
    process's stderr unconditionally; a CPU run does not need it, and a --device cuda:N that is absent
    is refused with its own message). WARPCAPSULE_VERBOSE=1 shows it."""
    ctx = getattr(getattr(_wp, "_src", None), "context", None)
    if ctx is not None and getattr(ctx, "runtime", None) is not None:  # initialised already
        return
    if _os.environ.get("WARPCAPSULE_VERBOSE"):
        _wp.init()
        return
    try:
        fd = _sys.stderr.fileno()
    except (AttributeError, ValueError, OSError):  # no real stderr (captured): nothing to hide
        _wp.init()
        return
    _sys.stderr.flush()
    saved, null = _os.dup(fd), _os.open(_os.devnull, _os.O_WRONLY)
    try:
        _os.dup2(null, fd)
        _wp.init()
    finally:
        _os.dup2(saved, fd)
        _os.close(saved)
        _os.close(null)


def load_scene(scene: str = "default", overrides: dict | None = None):
    """A validated Scene from a bundled scene's name or a TOML file's path, with dotted overrides
    ({"membrane.G": 0.1, "capsule.grid": [32, 16]}); a SceneError names a bad field."""
    from . import scene as _sc
    from .cli import resolve_scene

    _, text = resolve_scene(scene)
    return _sc.load(text=text, overrides=dict(overrides or {}))


def simulate(scene, output=None, device: str = "cpu", precision: str = "fp64", progress: bool = False,
             overwrite: bool = False):
    """Run a scene to its end; returns the Simulation (its .result a RunResult: status, reason, steps, t,
    wall_time; .series(name, capsule) the frame values; .last_frame). output: an HDF5 path (None keeps
    nothing on disk); an existing file is refused unless overwrite."""
    from . import output as _out
    from .model import Model
    from .simulation import Simulation

    init_warp()
    if output is not None:
        _out.check_output_path(output, overwrite)
    sim = Simulation(Model.from_scene(scene, device=device, precision=precision), path=output, progress=progress,
                     overwrite=overwrite)
    sim.result = r = sim.run()
    log = _logging.getLogger("warpcapsule.simulation")
    if r.status == "completed":
        log.info("completed: %d steps to kt = %.4g in %.1f s%s", r.steps, r.t, r.wall_time,
                 f"; wrote {output} ({r.frames} frames)" if output is not None else "")
    else:  # a stop is a finding: said even where logging is not configured (WARNING reaches stderr)
        log.warning("%s at kt = %.4g after %d steps: %s%s", r.status, r.t, r.steps, r.reason,
                    f" (the good frames are in {output})" if output is not None else "")
    return sim


def log_to_console(level="INFO"):
    """Show the `warpcapsule` loggers' messages the way the command line does (INFO and DEBUG on stdout,
    WARNING and above on stderr); level is a logging level or its name ("DEBUG", "INFO", "WARNING")."""
    from .cli import setup_logging

    setup_logging(_logging.getLevelName(level.upper()) if isinstance(level, str) else int(level))


_LAZY = {"Scene": ("scene", "Scene"), "SceneError": ("errors", "SceneError"), "Simulation": ("simulation", "Simulation"),
         "Model": ("model", "Model"), "read_run": ("output", "read_run"), "theory": ("theory", None),
         "placement": ("placement", None), "report": ("report", None),
         "sweep": ("sweep", None)}

__all__ = ["load_scene", "simulate", "init_warp", "log_to_console", "__version__", *_LAZY]


def __getattr__(name):
    if name in _LAZY:
        import importlib

        mod, attr = _LAZY[name]
        m = importlib.import_module(f".{mod}", __name__)
        return m if attr is None else getattr(m, attr)
    raise AttributeError(f"module 'warpcapsule' has no attribute {name!r}")


def __dir__():
    return sorted(list(globals()) + list(_LAZY))
