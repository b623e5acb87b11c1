"""warpcapsule: liquid capsules enclosed by elastic membranes in Stokes flow (boundary elements, Warp).

Reproduces Pozrikidis (1995), J. Fluid Mech. 297, 123-152, and goes beyond it. Names from the paper:
G = mu k a / (E h) (dimensionless shear rate), D_xy (Taylor deformation of the xy-trace), lam
(viscosity ratio), theta (inclination), Sigma (particle stress tensor).
"""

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
