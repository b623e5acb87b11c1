"""Parameter sweeps: `warpcapsule sweep SWEEP.toml -o DIR`, one task per point on Dask distributed.

A sweep file (TOML):

    description = "the seed's Fig. 6: D_inf against G"
    base = "default"                 # a bundled scene, a scene file (relative to the sweep file), or
                                     # an inline [base] table written like a scene
    combine = "product"              # or "zip" (every axis the same length)
    outputs = ["D_inf", "theta_inf", "status", "wall", "steps"]
    window = 1.0                     # kt at the end over which D_inf, theta_inf, Sxy, ... are averaged
    [axes]
    "membrane.G" = [0.025, 0.05, 0.1]
    "membrane.law" = ["seed", "neo-hookean"]
    "time.t_end" = {start = 2.0, stop = 4.0, num = 3}            # a range: linear, or spacing = "log"
    [plot]                           # optional: DIR/plot.png
    x = "membrane.G"
    y = ["D_inf"]
    hue = "membrane.law"             # optional: one line per value of another axis
    reference = {x = [...], y = [...], label = "..."}             # optional: published points

Every point is a fully resolved, validated scene; a bad axis (unknown key, empty list, a value the
schema refuses, zip axes of unequal length) is refused before any task starts, naming the key. The
outputs that need an output section switch it on for every point (Sxy, N1, N2: output.stresslet;
T_prime: output.tank_treading); nothing else is added.

Each point writes DIR/points/<id>.h5, id = a hash of its resolved scene, the precision and the code
(warpcapsule's version and a hash of its source, `code_version()`: a code change gives new ids, so a
rerun never mixes results of two versions of the code): a rerun finds the file and skips a point that completed or stopped (a health
check's stop is the point's outcome under that code, recorded with its reason: deterministic on the CPU; on a
GPU the atomic sums' order can move a point right at a threshold), resumes
one that was interrupted, failed or killed (warpcapsule resume), and runs afresh one whose file holds
no complete frame or cannot be read. A point that fails records "failed" and its reason in the table
and does not stop the sweep. DIR/summary.csv and DIR/summary.json (records: pandas.read_json) hold
one row per point: its index, id, axis values, outputs, action (ran, resumed, skipped) and file.

Engines: a Dask LocalCluster of worker processes (by default one per core, each point then running
cores // workers CPU threads, numerics.threads; with --device cuda one worker per GPU, each pinned to
its card), or an existing scheduler
(--scheduler tcp://host:8786). A worker lost mid-task (killed, out of memory) has its task rerun
elsewhere by Dask (the scheduler's allowed-failures), which resumes from the point's file. Without
Dask installed (pip install "warpcapsule[sweep]") or with --workers 0 the points run one after
another in this process, with the same files and table.
"""

from __future__ import annotations

import csv
import functools
import hashlib
import itertools
import json
import logging
import math
import re
import time
import uuid
import zlib
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from . import threads
from .errors import SceneError

log = logging.getLogger(__name__)

OUTPUTS = {
    "D_inf": "Taylor deformation D_xy averaged over the last `window` of kt (mean over capsules)",
    "theta_inf": "inclination theta / pi averaged over the last `window` of kt after t = 0 (mean over capsules)",
    "theta2_inf": "theta_2 / pi (the phase of the trace's l = 2 harmonic, the small-deformation theory's theta), "
                  "window mean after t = 0 (mean over capsules)",
    "D_spread": "max - min of D_xy over that window (capsule mean): how steady the point is",
    "Sxy": "particle stress Sigma_xy / Sigma^S_xy, window mean (output.stresslet)",
    "N1": "first normal-stress difference / Sigma^S_xy, window mean (output.stresslet)",
    "N2": "second normal-stress difference / Sigma^S_xy, window mean (output.stresslet)",
    "T_prime": "tank-treading period k T' from the trace velocity, window mean (output.tank_treading)",
    "status": "completed, stopped, interrupted or failed",
    "reason": "why a point stopped or failed",
    "outcome": "steady, periodic, elongating or unsettled per capsule",
    "t": "kt reached",
    "wall": "wall time of the run in s (all its resumes)",
    "steps": "accepted time steps",
}
NEEDS = {"Sxy": "output.stresslet", "N1": "output.stresslet", "N2": "output.stresslet",
         "T_prime": "output.tank_treading"}
DIAG = {"D_inf": "D_xy", "theta_inf": "theta", "theta2_inf": "theta_2", "Sxy": "Sxy", "N1": "N1", "N2": "N2",
        "T_prime": "T_prime"}
DEFAULT_OUTPUTS = ("D_inf", "theta_inf", "status", "wall", "steps")
TOP_KEYS = ("description", "base", "combine", "outputs", "window", "precision", "axes", "plot")
FINAL = ("completed", "stopped")


@dataclass
class Sweep:
    name: str
    base_text: str
    axes: dict
    combine: str = "product"
    outputs: tuple = DEFAULT_OUTPUTS
    window: float = 1.0
    precision: str = "fp64"
    plot: dict = field(default_factory=dict)
    description: str = ""
    points: list = field(default_factory=list)  # [{key: value}] in axis order
    scenes: list = field(default_factory=list)  # validated Scenes, one per point

    def point_id(self, k: int) -> str:
        return point_id(self.scenes[k], self.precision)

    @classmethod
    def from_scenes(cls, scenes, labels: dict | None = None, name: str = "sweep", outputs=DEFAULT_OUTPUTS,
                    window: float = 1.0, precision: str = "fp64", description: str = "") -> "Sweep":
        """A sweep over given Scenes (what the scripts build): labels {column: [value per scene]} name
        the points in the table (default: a column `case` of indices). Outputs switch on their sections."""
        labels = dict(labels or {"case": list(range(len(scenes)))})
        if any(len(v) != len(scenes) for v in labels.values()):
            raise SceneError("Sweep.from_scenes: every label column needs one value per scene")
        bad = [o for o in outputs if o not in OUTPUTS]
        if bad:
            raise SceneError(f"outputs: {bad[0]!r} is not an output; allowed values are {', '.join(OUTPUTS)}")
        extra = {NEEDS[o]: True for o in outputs if o in NEEDS}
        scenes = [s.replace(**extra) if extra else s for s in scenes]
        points = [{k: v[i] for k, v in labels.items()} for i in range(len(scenes))]
        from . import scene as sc

        for k, s in enumerate(scenes):  # a point travels as TOML: it must read back as the same scene
            try:
                again = sc.load(text=s.to_toml())
            except SceneError as e:
                raise SceneError(f"Sweep.from_scenes: scene {k} {points[k]} does not read back from its TOML: {e}") from None
            if again != s:
                raise SceneError(f"Sweep.from_scenes: scene {k} {points[k]} reads back from its TOML as another scene")
        return cls(name=name, base_text="", axes=labels, combine="zip", outputs=tuple(outputs), window=float(window),
                   precision=precision, description=description, points=points, scenes=list(scenes))


@functools.cache
def code_version() -> str:
    """warpcapsule's version and a hash of its source (every .py of the package and its kernels): a
    point id changes with any change of the code that computes it, not only with a release."""
    from . import __version__
    from . import kernels

    h = hashlib.sha256()
    # the package and its kernels (inside it when installed, the top-level kernels/ in a source tree)
    for root in sorted({Path(__file__).resolve().parent, Path(kernels.__file__).resolve().parent}):
        for f in sorted(root.rglob("*.py")):
            h.update(f"{root.name}/{f.relative_to(root)}".encode())
            h.update(f.read_bytes())
    return f"{__version__}+{h.hexdigest()[:12]}"


def point_id(scene, precision: str = "fp64") -> str:
    text = f"{scene.to_toml()}\n# precision = {precision}\n# warpcapsule {code_version()}\n"
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def bundled_sweeps() -> dict:
    return {p.stem: p for p in sorted((Path(__file__).parent / "sweeps").glob("*.toml"))}


def _axis_values(key: str, v) -> list:
    if isinstance(v, list):
        if not v:
            raise SceneError(f"sweep axes.{key!r}: empty list; give at least one value")
        return v
    if isinstance(v, dict):
        allowed = {"start", "stop", "num", "spacing"}
        bad = sorted(set(v) - allowed)
        if bad or not {"start", "stop", "num"} <= set(v):
            raise SceneError(f"sweep axes.{key!r}: a range is {{start, stop, num[, spacing = \"linear\" | \"log\"]}}"
                             + (f"; unknown {bad[0]!r}" if bad else ""))
        num, spacing = v["num"], v.get("spacing", "linear")
        if not isinstance(num, int) or isinstance(num, bool) or num < 1:
            raise SceneError(f"sweep axes.{key!r}: num = {num!r} must be an integer >= 1")
        if spacing not in ("linear", "log"):
            raise SceneError(f"sweep axes.{key!r}: spacing = {spacing!r}; allowed values are linear, log")
        a, b = v["start"], v["stop"]
        if not all(isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(x) for x in (a, b)):
            raise SceneError(f"sweep axes.{key!r}: start and stop must be finite numbers")
        if spacing == "log":
            if a <= 0 or b <= 0:
                raise SceneError(f"sweep axes.{key!r}: a log range needs start, stop > 0")
            return [float(x) for x in np.geomspace(a, b, num)]
        return [float(x) for x in np.linspace(a, b, num)]
    raise SceneError(f"sweep axes.{key!r}: give a list of values or a range {{start, stop, num}}, not {v!r}")


def load_sweep(source: str | Path | None = None, text: str | None = None, base_dir: Path | None = None,
               overrides: dict | None = None) -> Sweep:
    """A validated Sweep from a file, a bundled sweep's name, or TOML text; every point's scene is
    resolved and validated here (SceneError naming the key). overrides (dotted keys, like --set) change
    the base scene of every point; the axes are applied after them."""
    from . import scene as sc
    from .cli import resolve_scene
    from .scene import tomllib

    name = "sweep"
    if text is None:
        if source is None:
            raise SceneError("no sweep given")
        p = Path(source)
        if not p.is_file() and str(source) in bundled_sweeps():  # e.g. after `sweep fig6 -o fig6`
            p = bundled_sweeps()[str(source)]
        if not p.is_file() and not p.exists():
            raise SceneError(f"sweep {str(source)!r}: no such file and no bundled sweep of that name "
                             f"(bundled: {', '.join(bundled_sweeps()) or 'none'})")
        text = sc.read_text(p)
        base_dir = p.parent
        name = p.stem
    try:
        d = tomllib.loads(text)
    except tomllib.TOMLDecodeError as e:
        raise SceneError(f"sweep is not valid TOML: {e}") from None
    bad = sorted(set(d) - set(TOP_KEYS))
    if bad:
        raise SceneError(f"sweep: unknown key {bad[0]!r}; allowed keys are {', '.join(TOP_KEYS)}")
    base = d.get("base", "default")
    if isinstance(base, dict):
        base_text = sc.dumps(base)
    elif isinstance(base, str):
        cand = (base_dir / base) if base_dir is not None and not Path(base).is_absolute() else Path(base)
        if cand.suffix == ".toml" and cand.exists():
            base_text = sc.read_text(cand)
        else:
            try:
                _, base_text = resolve_scene(base)
            except SceneError as e:
                raise SceneError(f"sweep base = {base!r}: {e}") from None
    else:
        raise SceneError(f"sweep base = {base!r}: give a bundled scene name, a scene file, or a [base] table")
    if overrides:
        try:
            base_text = sc.load(text=base_text, overrides=overrides).to_toml()
        except SceneError as e:
            raise SceneError(f"sweep base with --set: {e}") from None
    combine = d.get("combine", "product")
    if combine not in ("product", "zip"):
        raise SceneError(f"sweep combine = {combine!r}; allowed values are product, zip")
    outputs = d.get("outputs", list(DEFAULT_OUTPUTS))
    if not isinstance(outputs, list) or not outputs:
        raise SceneError(f"sweep outputs = {outputs!r}: give a non-empty list from {', '.join(OUTPUTS)}")
    for o in outputs:
        if o not in OUTPUTS:
            raise SceneError(f"sweep outputs: {o!r} is not an output; allowed values are {', '.join(OUTPUTS)}")
    window = d.get("window", 1.0)
    if not isinstance(window, (int, float)) or isinstance(window, bool) or not (window > 0 and math.isfinite(window)):
        raise SceneError(f"sweep window = {window!r}: must be a number > 0 (kt)")
    precision = d.get("precision", "fp64")
    if precision not in ("fp64", "fp32", "mixed"):
        raise SceneError(f"sweep precision = {precision!r}; allowed values are fp64, fp32, mixed")
    raw = d.get("axes")
    if not isinstance(raw, dict) or not raw:
        raise SceneError("sweep: an [axes] table of dotted scene keys and their values is needed, e.g. "
                         "\"membrane.G\" = [0.05, 0.1]")
    axes = {k: _axis_values(k, v) for k, v in raw.items()}
    for k in axes:
        if "." not in k:
            raise SceneError(f"sweep axes.{k!r}: give a dotted scene key, section.key (e.g. membrane.G)")
    if combine == "zip" and len({len(v) for v in axes.values()}) > 1:
        lens = ", ".join(f"{k}: {len(v)}" for k, v in axes.items())
        raise SceneError(f"sweep combine = \"zip\": every axis needs the same number of values ({lens})")
    keys = list(axes)
    combos = itertools.product(*axes.values()) if combine == "product" else zip(*axes.values())
    points = [dict(zip(keys, c)) for c in combos]
    extra = {NEEDS[o]: True for o in outputs if o in NEEDS}
    base_dict = tomllib.loads(base_text)
    try:
        sc.from_dict(base_dict)
    except SceneError as e:
        raise SceneError(f"sweep base: {e}") from None
    scenes = []
    for pt in points:
        try:
            scenes.append(sc.load(text=base_text, overrides={**extra, **pt}))
        except SceneError as e:  # name the axis the message is about (the whole key), else the whole point
            named = next((k for k in sorted(pt, key=len, reverse=True)
                          if re.search(rf"(?<![\w.]){re.escape(k)}(?![\w.])", str(e))), None)
            if named is not None:
                raise SceneError(f"sweep axes.{named!r} = {pt[named]!r}: {e}") from None
            raise SceneError(f"sweep point {pt}: {e}") from None
    ids = [point_id(s_, precision) for s_ in scenes]
    seen: dict = {}
    for k, i in enumerate(ids):
        if i in seen:
            raise SceneError(f"sweep: points {seen[i]} {points[seen[i]]} and {k} {points[k]} are the same scene "
                             "(one file each would be written twice at once); give each axis distinct values")
        seen[i] = k
    plot = d.get("plot", {})
    _check_plot(plot, keys, outputs)
    if plot and not all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in axes[plot["x"]]):
        raise SceneError(f"sweep plot.x = {plot['x']!r}: its values must be numbers (use it as plot.hue instead)")
    return Sweep(name=name, base_text=base_text, axes=axes, combine=combine, outputs=tuple(outputs), window=float(window),
                 precision=precision, plot=plot, description=str(d.get("description", "")), points=points, scenes=scenes)


def _check_plot(plot, keys, outputs):
    if not plot:
        return
    if not isinstance(plot, dict):
        raise SceneError("sweep [plot]: a table with x, y (and optionally hue, logx, reference)")
    bad = sorted(set(plot) - {"x", "y", "hue", "logx", "reference"})
    if bad:
        raise SceneError(f"sweep plot: unknown key {bad[0]!r}; allowed keys are x, y, hue, logx, reference")
    if plot.get("x") not in keys:
        raise SceneError(f"sweep plot.x = {plot.get('x')!r}: must be one of the axes ({', '.join(keys)})")
    ys = plot.get("y", ["D_inf"])
    ys = [ys] if isinstance(ys, str) else ys
    for y in ys:
        if y not in outputs or y in ("status", "reason", "outcome"):
            raise SceneError(f"sweep plot.y: {y!r} must be a numeric output the sweep collects "
                             f"({', '.join(o for o in outputs if o not in ('status', 'reason', 'outcome'))})")
    if "hue" in plot and plot["hue"] not in keys:
        raise SceneError(f"sweep plot.hue = {plot['hue']!r}: must be one of the axes ({', '.join(keys)})")
    ref = plot.get("reference")
    if ref is not None and (not isinstance(ref, dict) or len(ref.get("x", [])) != len(ref.get("y", [None]))):
        raise SceneError("sweep plot.reference: {x = [...], y = [...], label = \"...\"} with as many x as y")


# -- one point -------------------------------------------------------------------------------------
def file_state(path: Path) -> tuple:
    """(status, complete frames) of a point's file: ("absent", 0), ("unreadable", 0) or the file's own."""
    import h5py

    if not path.exists():
        return "absent", 0
    try:
        with h5py.File(path, "r", locking=False) as f:
            return str(f.attrs.get("status", "unreadable")), int(f.attrs.get("complete_frames", 0))
    except (OSError, KeyError, ValueError):
        return "unreadable", 0


def _device_for_worker(device: str) -> str:
    """'cuda' on a Dask worker: the card numbered by the worker (LocalCluster names them 0, 1, ...)."""
    if device != "cuda":
        return device
    import warp as wp

    n = wp.get_cuda_device_count()
    if n == 0:
        raise SceneError("--device cuda: no CUDA device on this worker")
    idx = 0
    try:
        from distributed import get_worker

        name = str(get_worker().name)
        # LocalCluster names its workers 0, 1, ...; other names (dask worker --name) by a stable hash.
        # A cluster started elsewhere should give each worker one card (CUDA_VISIBLE_DEVICES, as
        # dask-cuda does): the worker then sees n = 1 and takes cuda:0.
        idx = int(name) % n if name.isdigit() else zlib.crc32(name.encode()) % n
    except (ImportError, ValueError):
        pass
    return f"cuda:{idx}"


def failed_row(outputs, reason: str) -> dict:
    """The row of a point with no result: every output nan, status failed, the reason."""
    return {**{o: float("nan") for o in outputs}, "status": "failed", "reason": reason}


def run_point(scene_toml: str, path: str, device: str = "cpu", precision: str = "fp64", outputs=DEFAULT_OUTPUTS,
              window: float = 1.0, n_threads: int | None = None) -> dict:
    """Run (or skip, or resume) one point into `path` and return its row of outputs. Exceptions become a
    "failed" row: one point never stops a sweep."""
    from . import init_warp
    from . import scene as sc

    from .output import is_locked

    p = Path(path)
    t0 = time.perf_counter()
    action = "skipped"
    try:
        if p.exists() and is_locked(p):  # another sweep (or a live task) writes it: never touch it
            return dict(failed_row(outputs, f"{p.name} is being written by another process; rerun the sweep "
                                            "once that one ends"), action="busy", task_wall=0.0)
        init_warp()
        from .model import Model
        from .simulation import Simulation

        status, n = file_state(p)
        if status not in FINAL:
            dev = _device_for_worker(device)
            sim = None
            if status in ("interrupted", "failed", "running") and n > 0:
                try:  # only opening the file for a resume may fail over to a fresh run
                    sim = Simulation.resume(p, device=dev)
                    action = "resumed"
                except SceneError as e:
                    if "later --t-end" in str(e):  # stopped after its last frame: nothing left to run
                        sim, action = None, "skipped"
                        status = "final"
                    else:
                        raise
                except (OSError, KeyError, ValueError):  # a file cut mid-write: run it afresh
                    sim = None
            if sim is None and status != "final":
                action = "ran"
                if p.exists():
                    p.unlink()
                sim = Simulation(Model.from_scene(sc.load(text=scene_toml), device=dev, precision=precision,
                                                  threads=n_threads), path=p)
            if sim is not None:
                sim.run()  # a failure here is the point's: recorded below, its file kept
        row = summarise(p, outputs, window)
    except Exception as e:  # noqa: BLE001 - recorded in the table, the sweep goes on
        row = failed_row(outputs, f"{type(e).__name__}: {e}")
    row["action"] = action
    row["task_wall"] = time.perf_counter() - t0
    return row


def summarise(path: Path, outputs=DEFAULT_OUTPUTS, window: float = 1.0) -> dict:
    """The outputs of a point's file: late means over the last `window` of kt, averaged over capsules."""
    from .output import open_run

    row = {}
    with open_run(path) as f:
        n = int(f.attrs.get("complete_frames", 0))
        d = f["diagnostics"]
        t = d["t"][:n] if "t" in d else np.zeros(0)
        sel = t >= (t[-1] - window) if len(t) else np.zeros(0, bool)
        for o in outputs:
            if o in DIAG:
                k = DIAG[o]
                if f"{k}_set" in d:  # several capsules: the particle stress of the set is the sum
                    k = f"{k}_set"
                if k not in d or not len(t):
                    row[o] = float("nan")
                    continue
                v = np.asarray(d[k][:n], float)
                v = v.reshape(len(t), -1).mean(axis=1)  # D_xy, theta, T': the mean over capsules
                if o in ("theta_inf", "theta2_inf"):  # not t = 0 (a circle); NaN rows of a resumed older file out
                    from .diagnostics import late_window

                    w = late_window(t, v, window, after_start=True)
                    row[o] = float(np.mean(w) / np.pi) if w.size else float("nan")
                else:
                    row[o] = float(np.mean(v[sel]))
            elif o == "D_spread":  # the largest of the capsules' own spreads (out-of-phase swings count)
                v = np.asarray(d["D_xy"][:n], float).reshape(len(t), -1) if len(t) else np.zeros((0, 1))
                row[o] = float(np.ptp(v[sel], axis=0).max()) if len(t) else float("nan")
            elif o in ("status", "reason", "outcome"):
                row[o] = str(f.attrs.get(o, ""))
            elif o == "t":
                row[o] = float(t[-1]) if len(t) else float("nan")
            elif o == "wall":
                row[o] = float(f.attrs.get("wall_time", float("nan")))
            elif o == "steps":
                row[o] = int(f.attrs.get("steps", 0))
        row.setdefault("status", str(f.attrs.get("status", "")))  # every row has them, asked for or not
        row.setdefault("reason", str(f.attrs.get("reason", "")))
    return row


# -- the sweep -------------------------------------------------------------------------------------
def _cluster(workers: int | None, device: str):
    from distributed import Client, LocalCluster

    if device == "cuda":
        import warp as wp

        n_gpu = wp.get_cuda_device_count()
        if n_gpu == 0:
            raise SceneError("--device cuda: this host has no CUDA device")
        n = workers or n_gpu
    else:
        n = workers or threads.available_cores()  # the cores this process may use (a batch job's share)
    cluster = LocalCluster(n_workers=n, threads_per_worker=1, processes=True, dashboard_address=":0",
                           silence_logs=40)
    return Client(cluster)


def dask_available() -> bool:
    import importlib.util

    return importlib.util.find_spec("distributed") is not None


def run_sweep(sw: Sweep, out, scheduler: str | None = None, workers: int | None = None, device: str = "cpu",
              client=None, progress: bool = True, echo=None) -> list:
    """Run every point of sw under out/ (see the module's docstring); returns the rows in point order and
    writes out/summary.csv, out/summary.json, out/sweep.json (and out/plot.png with a [plot]).
    echo(message) takes the progress lines (default: the `warpcapsule.sweep` logger at INFO); a point
    that fails is also a WARNING there."""
    out = Path(out)
    if out.exists() and not out.is_dir():
        raise SceneError(f"-o {str(out)!r}: exists and is not a folder")
    echo = echo or log.info
    if device not in ("cpu", "cuda"):
        raise SceneError(f"--device {device!r}: allowed values are cpu, cuda (a sweep places its points on the cards)")
    if workers is not None and workers < 0:
        raise SceneError(f"--workers {workers}: must be >= 0 (0: every point in this process, one after another)")
    (out / "points").mkdir(parents=True, exist_ok=True)
    ids = [sw.point_id(k) for k in range(len(sw.points))]
    files = [out / "points" / f"{i}.h5" for i in ids]
    manifest = {"name": sw.name, "description": sw.description, "code_version": code_version(), "combine": sw.combine, "axes": sw.axes,
                "outputs": list(sw.outputs), "window": sw.window, "precision": sw.precision, "base": sw.base_text,
                "points": [{"index": k, "id": ids[k], "values": sw.points[k], "file": f"points/{ids[k]}.h5"}
                           for k in range(len(ids))]}
    (out / "sweep.json").write_text(json.dumps(manifest, indent=1, default=_plain) + "\n")
    args = [(s.to_toml(), str(f.resolve()), device, sw.precision, tuple(sw.outputs), sw.window)
            for s, f in zip(sw.scenes, files)]
    done = sum(file_state(f)[0] in FINAL for f in files)
    echo(f"sweep {sw.name}: {len(args)} points ({done} already done) into {out}")
    rows: list = [None] * len(args)
    t0 = time.perf_counter()
    sequential = workers == 0 or (client is None and scheduler is None and not dask_available())
    if sequential:
        if workers != 0:
            echo('Dask is not installed (pip install "warpcapsule[sweep]"): running the points one after another here')
        bar = _bar(len(args), progress)
        for k, a in enumerate(args):
            rows[k] = run_point(*a)
            bar.update(1)
        bar.close()
    else:
        from distributed import Client, as_completed

        own = client is None
        if own:
            client = Client(scheduler) if scheduler else _cluster(workers, device)
        try:
            import importlib.util

            if importlib.util.find_spec("bokeh") is not None:
                echo(f"Dask dashboard: {client.dashboard_link}")
            else:
                echo(f"Dask scheduler {client.scheduler.address} (the dashboard needs bokeh: pip install bokeh)")
            # CPU threads per point: this host's cores shared by the workers of a cluster on this host
            # (numerics.threads of the scene where the scheduler is elsewhere); the same results
            n_threads = None
            if device == "cpu" and not scheduler:
                n_w = max(1, len(client.scheduler_info().get("workers", {})))
                n_threads = max(1, threads.available_cores() // n_w)
            # a fresh key per submission: Dask hands back a held key's old result instead of running it
            token = uuid.uuid4().hex[:8]
            futs = {client.submit(run_point, *a, n_threads, key=f"warpcapsule-point-{k}-{ids[k]}-{token}"): k
                    for k, a in enumerate(args)}
            bar = _bar(len(args), progress)
            for fut in as_completed(futs):
                k = futs[fut]
                try:
                    rows[k] = fut.result()
                except Exception as e:  # noqa: BLE001 - a task Dask gave up on (its worker died too often)
                    rows[k] = dict(failed_row(sw.outputs, f"{type(e).__name__}: {e}"), action="lost")
                bar.update(1)
            bar.close()
        finally:
            if own:
                cluster = getattr(client, "cluster", None)
                client.close()
                if cluster is not None:
                    cluster.close()
    for k, r in enumerate(rows):
        r.update({"point": k, "id": ids[k], **sw.points[k], "file": f"points/{ids[k]}.h5"})
    write_tables(sw, rows, out)
    if sw.plot:
        plot(sw, rows, out)
    n_ok = sum(r.get("status") == "completed" for r in rows)
    for r in rows:
        if r.get("status") == "failed":
            log.warning("sweep %s: point %d (%s) failed: %s", sw.name, r["point"], r["id"], r.get("reason", ""))
    echo(f"sweep {sw.name}: {n_ok}/{len(rows)} completed, "
         f"{sum(r['action'] == 'ran' for r in rows)} ran, {sum(r['action'] == 'resumed' for r in rows)} resumed, "
         f"{sum(r['action'] == 'skipped' for r in rows)} skipped in {time.perf_counter() - t0:.1f} s; "
         f"wrote {out / 'summary.csv'}")
    return rows


def _bar(n, progress):
    from tqdm import tqdm

    return tqdm(total=n, unit="point", disable=not progress, dynamic_ncols=True)


def columns(sw: Sweep) -> list:
    return ["point", "id", *sw.axes, *sw.outputs, *(o for o in ("status", "reason") if o not in sw.outputs),
            "action", "task_wall", "file"]


def _cell(v):
    if isinstance(v, float):
        return repr(v)
    if isinstance(v, (list, tuple, dict)):
        return json.dumps(v, default=_plain)
    return v


def _plain(v):
    """numpy scalars and arrays (labels of Sweep.from_scenes) as JSON values."""
    return v.tolist() if hasattr(v, "tolist") else str(v)


def write_tables(sw: Sweep, rows: list, out: Path):
    cols = columns(sw)
    with open(out / "summary.csv", "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(cols)
        for r in rows:
            w.writerow([_cell(r.get(c, "")) for c in cols])
    recs = [{c: (None if isinstance(r.get(c), float) and not math.isfinite(r[c]) else r.get(c)) for c in cols} for r in rows]
    (out / "summary.json").write_text(json.dumps(recs, indent=1, default=_plain) + "\n")


LABELS = {"D_inf": r"$D_\infty$", "theta_inf": r"$\theta_\infty / \pi$", "theta2_inf": r"$\theta_{2,\infty} / \pi$", "Sxy": r"$\Sigma_{xy} / \Sigma^S_{xy}$",
          "N1": r"$N_1 / \Sigma^S_{xy}$", "N2": r"$N_2 / \Sigma^S_{xy}$", "T_prime": "k T'", "wall": "wall time (s)",
          "D_spread": r"spread of $D_{xy}$ over the window"}


def plot(sw: Sweep, rows: list, out: Path) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    x, hue = sw.plot["x"], sw.plot.get("hue")
    ys = sw.plot.get("y", ["D_inf"])
    ys = [ys] if isinstance(ys, str) else ys
    fig, axs = plt.subplots(1, len(ys), figsize=(5 * len(ys), 4), squeeze=False)
    groups = sorted({json.dumps(r[hue]) for r in rows}) if hue else [None]
    for ax, y in zip(axs[0], ys):
        for g in groups:
            sel = [r for r in rows if g is None or json.dumps(r[hue]) == g]
            sel.sort(key=lambda r: r[x])
            xs = [r[x] for r in sel]
            vs = [r[y] if r.get("status") == "completed" else float("nan") for r in sel]
            ax.plot(xs, vs, "o-", label=(f"{hue} = {json.loads(g)}" if g else "warpcapsule"))
            for r in sel:
                if r.get("status") != "completed":
                    ax.annotate(r.get("status", "?"), (r[x], 0), xycoords=("data", "axes fraction"), fontsize=7,
                                rotation=90, va="bottom")
        ref = sw.plot.get("reference")
        if ref and y == ys[0]:
            ax.plot(ref["x"], ref["y"], "ks", mfc="none", label=ref.get("label", "reference"))
        ax.set_xlabel(x)
        ax.set_ylabel(LABELS.get(y, y))
        xs_all = sorted({r[x] for r in rows if isinstance(r[x], (int, float))})
        if sw.plot.get("logx"):
            ax.set_xscale("log")
            ax.minorticks_off()
        if 0 < len(xs_all) <= 12:
            ax.set_xticks(xs_all, [f"{v:g}" for v in xs_all])
        ax.legend(fontsize=8)
    fig.suptitle(sw.description or sw.name, fontsize=9)
    fig.tight_layout()
    p = out / "plot.png"
    fig.savefig(p, dpi=130)
    plt.close(fig)
    return p
