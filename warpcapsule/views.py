"""Pictures of the capsule(s): the deformed surfaces at chosen frames, coloured by a membrane field
(`surface.png` of `warpcapsule report`), and an optional movie of every frame (`--movie`: GIF through
matplotlib's Pillow writer, which needs no extra tool; `--movie-format mp4` when ffmpeg is on the PATH).

Each chosen frame gets two views: down the vorticity axis (the shear plane xy, x to the right, the
flow's velocity direction) and an oblique one. The colour scale is shared by every panel and every
movie frame. Faces are shaded by their angle to a fixed light so that the shape reads in print.

Fields: any per-node frame field the run wrote (T_max, T_min, thickness, ...: output.fields = true),
or "radius", the distance of each node from its capsule's centroid (always available: it shows the
deformation). The default is T_max when the run has it, else radius.
"""

from __future__ import annotations

from pathlib import Path
from types import SimpleNamespace

import numpy as np

from .errors import SceneError

UNITS = {"T_max": r"$\tau_1$ / $\mu k a$", "T_min": r"$\tau_2$ / $\mu k a$", "thickness": "h'/h",
         "radius": "distance from centroid / a"}


MOVIE_FORMATS = ("gif", "mp4")


def check_movie_format(fmt: str):
    """SceneError unless `fmt` is a movie format this machine can write."""
    if fmt not in MOVIE_FORMATS:
        raise SceneError(f"--movie-format {fmt!r}: allowed values are {', '.join(MOVIE_FORMATS)}")
    if fmt == "mp4":
        from matplotlib import animation

        if not animation.writers.is_available("ffmpeg"):
            raise SceneError("--movie-format mp4 needs ffmpeg on the PATH; gif (the default) needs nothing more")


def load(path, field: str | None = None) -> SimpleNamespace:
    """A run's surfaces read once for every picture: t, x (frames, n, 3), cells, the colouring field's
    values v (frames, n) and its name; SceneError for a field the run lacks (naming the allowed ones)."""
    from .export import read_surfaces

    t, x, _, cells, fields, capsule = read_surfaces(path)
    field = field or ("T_max" if "T_max" in fields else "radius")
    return SimpleNamespace(name=Path(path).name, t=t, x=x, cells=cells, field=field,
                           v=field_values(field, x, fields, capsule))


def field_values(name: str, x, fields, capsule):
    """(frames, nodes) values of the colouring field; SceneError naming the allowed ones."""
    if name == "radius":
        out = np.empty(x.shape[:2])
        for c in np.unique(capsule):
            sel = capsule == c
            cen = x[:, sel].mean(axis=1, keepdims=True)
            out[:, sel] = np.linalg.norm(x[:, sel] - cen, axis=2)
        return out
    allowed = ["radius"] + sorted(k for k, v in fields.items() if v.ndim == 2)
    if name not in fields or fields[name].ndim != 2:
        raise SceneError(f"--field {name!r}: allowed values for this run are {', '.join(allowed)}")
    return np.asarray(fields[name], float)


def pick_frames(t, times) -> list:
    """Indices of the frames nearest to the kt values `times` (default: first, middle, last)."""
    if times is None:
        ks = [0, len(t) // 2, len(t) - 1]
    else:
        ks = [int(np.argmin(np.abs(t - v))) for v in times]
    return sorted(set(ks))


def _draw(ax, xk, cells, vk, norm, cmap, lim, elev, azim):
    from mpl_toolkits.mplot3d.art3d import Poly3DCollection

    tri = xk[cells]
    n = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    n /= np.linalg.norm(n, axis=1, keepdims=True) + 1e-300
    e, a = np.radians(elev), np.radians(azim)
    eye = np.array([np.cos(e) * np.cos(a), np.cos(e) * np.sin(a), np.sin(e)])
    light = eye + np.array([0.3, 0.3, 0.6])
    light /= np.linalg.norm(light)
    shade = 0.45 + 0.55 * np.abs(n @ light)
    rgba = cmap(norm(vk[cells].mean(axis=1)))
    rgba[:, :3] *= shade[:, None]
    ax.add_collection3d(Poly3DCollection(tri, facecolors=rgba, edgecolors=(0, 0, 0, 0.15), linewidths=0.2))
    for set_lim, (lo, hi) in zip((ax.set_xlim, ax.set_ylim, ax.set_zlim), lim):
        set_lim(lo, hi)
    ax.set_box_aspect((1, 1, 1))
    ax.view_init(elev=elev, azim=azim)
    ax.set_axis_off()


def _limits(x):
    lo, hi = x.reshape(-1, 3).min(axis=0), x.reshape(-1, 3).max(axis=0)
    mid, half = 0.5 * (lo + hi), 0.5 * float(np.max(hi - lo)) * 1.05
    return [(m - half, m + half) for m in mid]


VIEWS = ((90.0, -90.0, "down the vorticity axis (x right, y up)"), (20.0, -60.0, "oblique"))


def surface_figure(surf: SimpleNamespace, out: Path, times=None) -> Path:
    """surface.png of `load`'s surfaces at the frames nearest to the kt values `times`."""
    import matplotlib.pyplot as plt
    from matplotlib import colors

    t, x, cells, v, field = surf.t, surf.x, surf.cells, surf.v, surf.field
    ks = pick_frames(t, times)
    norm = colors.Normalize(*np.percentile(v[ks], [0.5, 99.5]))
    cmap = plt.get_cmap("viridis")
    lim = _limits(x[ks])
    fig = plt.figure(figsize=(3.2 * len(ks) + 1.0, 6.4))
    for j, k in enumerate(ks):
        for i, (elev, azim, name) in enumerate(VIEWS):
            ax = fig.add_subplot(2, len(ks), i * len(ks) + j + 1, projection="3d")
            _draw(ax, x[k], cells, v[k], norm, cmap, lim, elev, azim)
            ax.set_title(f"kt = {t[k]:.3g}" if i == 0 else name, fontsize=8)
    fig.subplots_adjust(left=0.0, right=0.88, bottom=0.02, top=0.93, wspace=0.0, hspace=0.05)
    cax = fig.add_axes([0.9, 0.15, 0.02, 0.7])
    fig.colorbar(plt.cm.ScalarMappable(norm=norm, cmap=cmap), cax=cax, label=UNITS.get(field, field))
    fig.suptitle(f"{surf.name}: surfaces coloured by {field} (top: {VIEWS[0][2]})", fontsize=9)
    p = out / "surface.png"
    fig.savefig(p, dpi=130)
    plt.close(fig)
    return p


def movie(surf: SimpleNamespace, out: Path, fmt: str = "gif", max_frames: int = 200, fps: int = 10) -> Path:
    """Every frame of `load`'s surfaces (at most max_frames, evenly sampled) in both views; shared
    colour scale and box."""
    import matplotlib.pyplot as plt
    from matplotlib import animation, colors

    check_movie_format(fmt)
    t, x, cells, v, field = surf.t, surf.x, surf.cells, surf.v, surf.field
    ks = np.unique(np.linspace(0, len(t) - 1, min(len(t), max_frames)).round().astype(int))
    norm = colors.Normalize(*np.percentile(v, [0.5, 99.5]))
    cmap = plt.get_cmap("viridis")
    lim = _limits(x)
    fig = plt.figure(figsize=(7.5, 3.8))
    axes = [fig.add_subplot(1, 2, i + 1, projection="3d") for i in range(2)]
    fig.subplots_adjust(left=0.0, right=0.86, bottom=0.0, top=0.9, wspace=0.0)
    cax = fig.add_axes([0.88, 0.15, 0.025, 0.65])
    fig.colorbar(plt.cm.ScalarMappable(norm=norm, cmap=cmap), cax=cax, label=UNITS.get(field, field))
    title = fig.suptitle("", fontsize=9)

    def frame(k):
        for ax, (elev, azim, _) in zip(axes, VIEWS):
            ax.cla()
            _draw(ax, x[k], cells, v[k], norm, cmap, lim, elev, azim)
        title.set_text(f"{surf.name}: kt = {t[k]:.3f}, coloured by {field}")
        return axes

    anim = animation.FuncAnimation(fig, frame, frames=list(ks), blit=False)
    p = out / f"surface.{fmt}"
    writer = animation.PillowWriter(fps=fps) if fmt == "gif" else animation.FFMpegWriter(fps=fps)
    anim.save(p, writer=writer, dpi=90)
    plt.close(fig)
    return p
