"""`warpcapsule report OUT.h5`: PNG figures and a markdown summary of a run.

Figures (each only when the run wrote what it needs):
  deformation.png   D_xy and theta (and theta_2, the l = 2 phase) against kt (seed Fig. 4, 8), with the
                    linear theory for a sphere
  trace.png         along the xy-trace at the last frame with fields: u_t, h'/h, T1, T2 against the
                    meridional angle (Fig. 9, 16), with the rigid-sphere T2 = 2.5 sin 2 theta and the
                    linear theory's thickness
  rheology.png      Sigma_xy / Sigma^S, N1 / Sigma^S, N2 / Sigma^S against kt (Fig. 11), with the
                    first-order theory for Sigma_xy
  summary.md        the scene, status, final and late-time values
"""

from __future__ import annotations

from pathlib import Path

import h5py
import numpy as np

from . import theory
from .analysis import marker_period
from .diagnostics import late_window
from .errors import SceneError
from .output import read_run


def mesh_label(c) -> str:
    from .mesh import MESHES

    return MESHES.get(c.mesh).label(c)


def late(t, y, window=1.0, after_start=False):
    """Mean and spread of y over the last `window` of t (diagnostics.late_window)."""
    y = late_window(t, y, window, after_start)
    return (float(np.mean(y)), float(np.max(y) - np.min(y))) if y.size else (float("nan"), float("nan"))


def block_mean(t, y, t_from: float, n_blocks: int = 5):
    """Mean of y over t >= t_from and its standard error from n_blocks equal blocks of the samples (the
    blocks' spread / sqrt(n_blocks - 1)); (nan, nan) with fewer than 2 samples per block."""
    y = np.asarray(y, float)[np.asarray(t) >= t_from]
    m = len(y) // n_blocks
    if m < 2:
        return float("nan"), float("nan")
    b = y[: m * n_blocks].reshape(n_blocks, m).mean(axis=1)
    return float(b.mean()), float(b.std(ddof=1) / np.sqrt(n_blocks))


def write_report(path, out=None, frames=None, field: str | None = None, movie: str | None = None) -> list:
    """The figures and summary.md under `out`; frames (kt values), field and movie ("gif"/"mp4") choose
    the surface views (warpcapsule.views). Bad choices are refused before anything is written."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from . import views

    view_times = list(frames) if frames else None  # `frames` names the run's frame group below
    path = Path(path)
    run = read_run(path)  # a file that is no run is refused before anything is made
    has_x = "x" in run.frame_names()
    if (field or movie or view_times) and not has_x:
        raise SceneError(f"{path}: the run wrote no node positions per frame (output.frames = false): "
                         "no surface views (--frames, --field, --movie)")
    if movie is not None:
        views.check_movie_format(movie)
    # the surfaces read once, before anything is written (a field the run lacks is refused here)
    surf = views.load(path, field) if has_x and run.n_frames > 0 else None
    out = Path(out) if out else path.with_name(path.stem + "_report")
    if out.exists() and not out.is_dir():
        raise SceneError(f"--out {str(out)!r}: exists and is not a folder")
    out.mkdir(parents=True, exist_ok=True)
    scene = run.scene
    t = run.t
    written = []
    sphere = all(c.shape == "sphere" for c in scene.capsules)
    mem = scene.membrane_of(0)  # the curves are capsule 0's; so are the theory lines, from its own membrane
    G, law, C, pre = mem.G, mem.law, mem.C, mem.prestress
    bent = mem.bending > 0
    one = np.ndim(run.D_xy) == 1

    def col(a):
        return a if one else a[:, 0]

    nc = 1 if one else np.shape(run.D_xy)[1]
    sched = sorted(tuple(map(float, v)) for v in scene.flow.schedule)

    def rate(x):  # the schedule's k(t)/k, so the theory lines relax where the run does
        return next((r for t0, r in reversed(sched) if x + 1e-12 >= t0), 0.0)

    lam = scene.flow.viscosity_ratio
    tt = np.linspace(0, t[-1], 200) if len(t) > 1 else np.zeros(1)
    # the O(G) theory (theory.rotation_theory) for capsule 0's membrane, where it applies: a sphere, and with
    # bending only at lambda = 1 without prestress and with the rest or zero spontaneous curvature
    # and with the rotated part's feedback (feedback=True: (G tau)^2 / 2 off D, 7.6 % at lambda = 5, G = 0.0125;
    # closer to runs there in D, Sigma_xy and N1: docs/method.md, the lambda section)
    rot = rot_fb = None
    if sphere and len(t) > 1 and (not bent or (lam == 1 and pre == 0 and mem.spontaneous_curvature in ("rest", 0.0))):
        kw = dict(lam=lam, rate=rate, prestress=pre, bending=mem.bending, spontaneous_curvature=mem.spontaneous_curvature)
        rot = theory.rotation_theory(tt, G, law, C, **kw)
        rot_fb = theory.rotation_theory(tt, G, law, C, feedback=True, **kw)
    fig, ax = plt.subplots(1, 2, figsize=(10, 4))
    # theta of the undeformed sphere at t = 0 is undefined (the trace is a circle): not drawn
    th_ok = slice(1, None) if sphere and len(t) > 1 else slice(None)
    if nc == 1:
        ax[0].plot(t, col(run.D_xy), label=f"G = {G:g}")
        ax[1].plot(t[th_ok], col(run.theta)[th_ok] / np.pi, label=r"$\theta$ (longest radius)")
        if "theta_2" in run.diagnostics:  # written since the l = 2 phase was added; older files lack it
            ax[1].plot(t[th_ok], col(run.theta_2)[th_ok] / np.pi, lw=0.9, label=r"$\theta_2$ (the trace's $l = 2$ part)")
    else:  # every capsule (the theory lines below are capsule 0's membrane's)
        for c in range(nc):
            ax[0].plot(t, run.D_xy[:, c], lw=0.9, label=f"capsule {c}" if nc <= 8 else None)
            ax[1].plot(t[th_ok], run.theta[th_ok, c] / np.pi, lw=0.9)
    grid = ", ".join(sorted({mesh_label(c) for c in scene.capsules}))
    fig.suptitle(f"{path.name}: {nc} capsule(s), {grid}, {law}, G = {G:g}, forces {scene.membrane.forces}"
                 + (f", lambda = {scene.flow.viscosity_ratio:g}" if scene.flow.viscosity_ratio != 1 else ""),
                 fontsize=9)
    if sphere and len(t) > 1:
        for t0, r in sched[1:]:
            ax[0].axvline(t0, color="0.6", lw=0.8, ls="--")
            ax[0].text(t0, ax[0].get_ylim()[1], f" k = {r:g}", fontsize=7, va="top", color="0.4")
        if not bent:
            ax[0].plot(tt, theory.D_theory(tt, G, law=law, C=C, lam=lam, prestress=pre, rate=rate), "k:",
                       label="linear theory")
            if rot_fb is not None:
                ax[0].plot(tt, rot_fb["D"], "k--", lw=0.8, label="with the rotated part's feedback")
        elif rot is not None:
            ax[0].axhline(theory.D_steady_bending(G, law, C, mem.bending, mem.spontaneous_curvature), color="k", ls=":",
                          lw=0.8, label="first-order steady D with bending")
        ax[1].axhline(0.25, color="0.6", ls="--", lw=0.6, label=r"$\pi/4$ (first order)")
        if rot is not None:
            ax[1].plot(tt, rot["theta"] / np.pi, "k:", label=r"$O(G)$ theory (co-rotation)")
        ax[1].legend(fontsize=7)
    ax[0].set_xlabel("kt")
    ax[0].set_ylabel(r"$D_{xy}$")
    ax[0].legend()
    ax[1].set_xlabel("kt")
    ax[1].set_ylabel(r"$\theta / \pi$")
    fig.tight_layout()
    p = out / "deformation.png"
    fig.savefig(p, dpi=130)
    plt.close(fig)
    written.append(p)

    outcome = str(run.attrs.get("outcome", ""))
    words = {"steady": "steady", "periodic": "periodic", "unsettled": "transient (not settled)",
             "elongating": "transient (still elongating)"}
    settled = ", ".join((f"capsule {c}: " if nc > 1 else "") + words.get(o, o)
                        for c, o in enumerate(outcome.split(","))) if outcome else "not classified"
    lines = [f"# Run report: {path.name}", "", f"status: **{run.status}** {run.attrs.get('reason', '')}",
             f"state at the end: **{settled}** (the means of D_xy and theta over the last two checks.steady_window)",
             f"device {run.attrs.get('device')}, {run.attrs.get('precision')}, wall time "
             f"{float(run.attrs.get('wall_time', np.nan)):.1f} s, {int(run.attrs.get('steps', 0))} steps",
             "", "| quantity | final | mean over the last kt | spread over the last kt |", "| --- | --- | --- | --- |"]
    for k in ("D_xy", "theta", "theta_2", "volume", "area", "Sxy", "N1", "N2", "intrinsic_viscosity", "T_prime", "u_t_mean",
              "T_max", "thickness_min", "stresslet_AB", "sawtooth"):
        if k in run.diagnostics and len(t):
            y = col(run.diagnostics[k]) / (np.pi if k.startswith("theta") else 1.0)
            m, s = late(t, y, after_start=k.startswith("theta"))
            name = f"{k} / pi" if k.startswith("theta") else k
            lines.append(f"| {name} | {y[-1]:.5g} | {m:.5g} | {s:.2g} |")
    if nc > 1 and len(t):  # the table above is capsule 0's: every capsule's final values
        lines += ["", "| capsule | D_xy | theta / pi | volume | centroid (a) |", "| --- | --- | --- | --- | --- |"]
        cen = run.diagnostics.get("centroid")
        for c in range(nc):
            cc = "" if cen is None else ", ".join(f"{v:.3f}" for v in np.asarray(cen)[-1, c])
            lines.append(f"| {c} | {run.D_xy[-1, c]:.5g} | {run.theta[-1, c] / np.pi:.5g} | "
                         f"{np.asarray(run.diagnostics['volume'])[-1, c]:.6g} | {cc} |")

    st = None  # the steady theory: steady shear at the scene's rate k throughout (the summary, the N2 line)
    if rot is not None and sched == [(0.0, 1.0)]:
        kw = dict(lam=lam, prestress=pre, bending=mem.bending, spontaneous_curvature=mem.spontaneous_curvature)
        st = theory.steady_rheology(G, law, C, **kw)
        fb = theory.steady_rheology(G, law, C, feedback=True, **kw)
        lines += ["", "Small-deformation theory of this capsule in steady shear (theory.steady_rheology; capsule 0's "
                      f"membrane): D_xy = {st['D']:.5g} (first order), theta / pi = {0.25 + st['dtheta'] / np.pi:.5g}, "
                      f"N1 = {st['N1']:.5g}, N2 = {st['N2']:.5g} (O(G), in Sigma^S_xy); with the rotated part's "
                      f"feedback (feedback=True) D_xy = {fb['D']:.5g}, theta / pi = {0.25 + fb['dtheta'] / np.pi:.5g}, "
                      f"Sigma_xy = {fb['Sxy']:.5g}, N1 = {fb['N1']:.5g}. A guide where G is small: "
                      "docs/method.md (the lambda section) compares both with runs."]
    stops = [t0 for (t0, r), (_, r_prev) in zip(scene.flow.schedule[1:], scene.flow.schedule[:-1])
             if r == 0 and r_prev != 0]
    if stops and len(t):  # a relaxation: the slowest time after the flow stops (relaxation.fit_relaxation)
        from .relaxation import fit_relaxation

        try:
            fit = fit_relaxation(t, col(run.D_xy), float(col(run.D_xy)[0]), float(stops[0]), G)
            lines += ["", f"Relaxation after the flow stops at kt = {stops[0]:g}: tau = {fit.tau:.4g} ± "
                          f"{fit.tau_err:.2g} mu a/(E h) (ln(D - D_0) fitted over t E h/(mu a) = {fit.window[0]:.3g}-"
                          f"{fit.window[1]:.3g}, {fit.points} frames, rms residual {fit.residual:.2g}; the linear "
                          "theory's slow time for a sphere, this law: "
                          f"{theory.relaxation_times(law, C=C, lam=lam)[0]:.4g})",
                      "Over thirds of that window: " + ", ".join(f"tau = {v:.4g} over {a:.3g}-{b:.3g}"
                                                                  for a, b, v in fit.local)
                      + " (equal for one exponential; a trend says the decay mixes modes)"]
        except ValueError as e:
            lines += ["", f"Relaxation after kt = {stops[0]:g}: no fit ({e})"]
    if "eta_r" in run.diagnostics and len(t) > 10:  # a periodic box: the bulk stress over the second half
        lines += ["", f"Bulk stress of the periodic box over kt >= {t[-1] / 2:.3g} (mean and standard error of 5 "
                      "block means; phi = " + f"{float(np.mean(run.diagnostics['phi'])):.4g}):", "",
                  "| quantity | mean | standard error |", "| --- | --- | --- |"]
        for k in ("eta_r", "N1_bulk", "N2_bulk"):
            m, e = block_mean(t, run.diagnostics[k], t[-1] / 2)
            lines.append(f"| {k} | {m:.5g} | {e:.2g} |")

    with h5py.File(path, "r") as f:
        frames = f["frames"]
        if "trace_angle" in frames:
            ang = frames["trace_angle"][-1]
            o = np.argsort(ang)
            fig, ax = plt.subplots(2, 2, figsize=(10, 7))
            for a, key, lab in ((ax[0, 0], "trace_ut", "u_t / (k a)"), (ax[0, 1], "trace_thickness", "h'/h"),
                                (ax[1, 0], "trace_T1", "T1 / (mu k a)"), (ax[1, 1], "trace_T2", "T2 / (mu k a)")):
                a.plot(ang[o] / np.pi, frames[key][-1][o], "o-", ms=3)
                a.set_xlabel("meridional angle / pi")
                a.set_ylabel(lab)
            th = np.linspace(-1, 1, 200) * np.pi
            if sphere:  # the rigid sphere's T2 and the thickness theory are a sphere's
                ax[1, 1].plot(th / np.pi, 2.5 * np.sin(2 * th), "k:", label=r"rigid sphere $2.5 \sin 2\theta$")
                ax[1, 1].legend(fontsize=7)
                ax[0, 1].plot(th / np.pi, theory.thickness_theory(th, float(frames["t"][-1]), G), "k:",
                              label="linear theory")
                ax[0, 1].legend(fontsize=7)
            fig.suptitle(f"along the xy-trace at kt = {float(frames['t'][-1]):.3g}")
            fig.tight_layout()
            p = out / "trace.png"
            fig.savefig(p, dpi=130)
            plt.close(fig)
            written.append(p)
            T1 = frames["trace_T1"][-1]
            T2 = frames["trace_T2"][-1]
            h = frames["trace_thickness"][-1]
            k1, k2, kh = np.argmax(T1), np.argmax(T2), np.argmin(h)
            lines += ["", "Along the xy-trace at the last frame (angle from the x axis, counterclockwise):",
                      f"max T1 = {T1[k1]:.4g} at {ang[k1] / np.pi:.3f} pi; max T2 = {T2[k2]:.4g} at {ang[k2] / np.pi:.3f} pi; "
                      f"min h'/h = {h[kh]:.4g} at {ang[kh] / np.pi:.3f} pi"]
        if "marker_angle" in frames and frames["marker_angle"].shape[0] > 3:
            ft = frames["t"][...]
            lines.append(f"T' from the markers' mean angular speed over the second half: "
                         f"{marker_period(ft, frames['marker_angle'][...]):.4f}")
    if "Sxy" in run.diagnostics:
        fig, ax = plt.subplots(1, 3, figsize=(13, 4))
        tex = {"Sxy": r"$\Sigma_{xy} / \Sigma^S_{xy}$", "N1": r"$N_1 / \Sigma^S_{xy}$", "N2": r"$N_2 / \Sigma^S_{xy}$"}
        for a, k in zip(ax, ("Sxy", "N1", "N2")):
            a.plot(t, col(run.diagnostics[k]))
            a.set_xlabel("kt")
            a.set_ylabel(tex[k])
        if rot is not None:  # order 1 for Sigma_xy, O(G) for N1 (transient) and N2 (steady only)
            ax[0].plot(tt, rot["Sxy"], "k:", label="first-order theory")
            ax[1].plot(tt, rot["N1"], "k:", label=r"$O(G)$ theory")
            for a, k in zip(ax[:2], ("Sxy", "N1")):
                a.plot(tt, rot_fb[k], "k--", lw=0.8, label="with the rotated part's feedback")
            if st is not None:  # the steady N2 over the late half only
                ax[2].hlines(st["N2"], 0.5 * t[-1], t[-1], color="k", ls=":", lw=0.8,
                             label=rf"$O(G)$ theory, steady: ${st['N2'] / G:.3f}\,G$")
                ax[2].legend(fontsize=7, loc="upper right")
            for a in ax[:2]:
                a.legend(fontsize=7, loc="lower right")
        fig.tight_layout()
        p = out / "rheology.png"
        fig.savefig(p, dpi=130)
        plt.close(fig)
        written.append(p)
    if surf is not None:
        p = views.surface_figure(surf, out, view_times)
        written.append(p)
        lines += ["", f"Surface views: {p.name} (the frames nearest to kt = "
                  f"{', '.join(f'{t[k]:.3g}' for k in views.pick_frames(t, view_times))})"]
        if movie:
            written.append(views.movie(surf, out, movie))
            lines.append(f"Movie: {written[-1].name}")
    else:
        lines += ["", "No surface views: the run wrote no node positions per frame (output.frames = false)."]
    lines += ["", "## Scene", "", "```toml", scene.to_toml().strip(), "```", ""]
    p = out / "summary.md"
    p.write_text("\n".join(lines) + "\n")
    written.append(p)
    return written
