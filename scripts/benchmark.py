"""Performance of the single-layer sum and of whole time steps, side by side in one run on one device.

    python scripts/benchmark.py --device cuda:0 --out bench_gpu     # on a GPU host (PyTorch compared there)
    python scripts/benchmark.py --device cpu --out bench_cpu --small # the CPU against NumPy

A. The all-pairs single-layer sum alone (targets = nodes, sources = edge midpoints with strengths),
   in pair evaluations per second, fp64 and fp32, for one capsule on grids up to 512x256 and for
   several capsules of 64x32: warpcapsule's kernel (tiled on a GPU), against a plain chunked
   PyTorch version on the same GPU (or NumPy on the CPU), checked equal, with the ratio, and
   pykeops where it is installed (on the GPU through PyTorch; on the CPU its NumPy binding, whose
   generated C++ runs on every core with OpenMP, while the Warp CPU kernel here is one thread). The
   Stokeslet G.q = q/r + r (r.q)/r^3 costs about 25 flops per pair (3 sub, 5 for r.r, 1 sqrt and
   1 divide counted as 4 each, 2 mul, 5 for r.q, 6 for the two fused updates); the fraction of
   peak uses the card's fp32 and fp64 (non-tensor) peaks given by --peak-fp32/--peak-fp64 (TFLOP/s).
B. Whole RK2 steps (membrane forces, load density, sources, all-pairs, near-singular correction,
   volume constraint, advection) in steps per second for grids 16x8 to 256x128, eagerly and replayed
   as a CUDA graph.
C. The components of one velocity evaluation of a suspension (K capsules of NxM on a cubic lattice
   whose neighbours are 0.3 a apart; the near-pairs column says whether the near field between capsules
   had corrections to make or only its search): membrane forces,
   far field, each capsule's near field, the near field between capsules, the volume constraint,
   in ms and as a share of the evaluation; --cases-c 1x128x64,... gives one capsule's breakdown (issue 21),
   --precisions-c fp64,fp32,mixed the same breakdown per precision (the mixed far field beside the fp32 one).
Writes benchmark.md (and .csv) into --out.
"""

from __future__ import annotations

import argparse
import csv
import importlib.util
import math
import platform
import time
from pathlib import Path

import numpy as np
import warp as wp

from warpcapsule import grid as gridmod
from warpcapsule import model as mdl
from warpcapsule import placement
from warpcapsule import scene as sc
from warpcapsule import simulation as sim
from warpcapsule.kernels import common, far_field

FLOPS_PER_PAIR = 25
KEOPS = {}
TORCH_MAX_PAIRS = 5e9  # the plain PyTorch version takes 10 s per call beyond this


def timed(fn, sync, reps=None, min_time=0.3):
    fn()
    sync()
    n = 0
    t0 = time.perf_counter()
    while True:
        fn()
        n += 1
        if reps and n >= reps:
            break
        if not reps and time.perf_counter() - t0 > min_time and n >= 3:
            break
    sync()
    return (time.perf_counter() - t0) / n


def capsule_points(grids, spacing=3.0):
    """Targets (nodes) and sources (edge midpoints) of capsules on a square lattice in the xy-plane."""
    gs = [gridmod.build_grid(N, M) for N, M in grids]
    side = int(math.ceil(math.sqrt(len(gs))))
    pos = [g.directions + spacing * np.array([i % side, i // side, 0.0]) for i, g in enumerate(gs)]
    mesh = gridmod.concatenate(gs, pos)
    src = 0.5 * (mesh.X[mesh.edges[:, 0]] + mesh.X[mesh.edges[:, 1]])
    rng = np.random.default_rng(7)
    return mesh.X, src, rng.standard_normal(src.shape)


def torch_all_pairs(tgt, src, q, chunk_bytes=2 << 30):
    import torch

    n, ns = tgt.shape[0], src.shape[0]
    out = torch.empty_like(tgt)
    chunk = max(1, int(chunk_bytes / (ns * 3 * tgt.element_size() * 4)))
    for i in range(0, n, chunk):
        r = src[None, :, :] - tgt[i:i + chunk, None, :]
        inv = torch.rsqrt((r * r).sum(-1))
        rq = (r * q[None]).sum(-1)
        out[i:i + chunk] = (q[None] * inv[..., None] + r * (rq * inv**3)[..., None]).sum(1)
    return out


def _keops_stokeslet(LazyTensor, tgt, src, q):
    """sum_j G(x_i - y_j) . q_j as a KeOps reduction over j (either binding's LazyTensor)."""
    x_i = LazyTensor(tgt[:, None, :])
    y_j = LazyTensor(src[None, :, :])
    q_j = LazyTensor(q[None, :, :])
    r = y_j - x_i
    inv = (r**2).sum(-1).rsqrt()
    rq = (r * q_j).sum(-1)
    return (q_j * inv + r * (rq * inv**3)).sum(1)


def keops_all_pairs(tgt, src, q):
    """On a GPU, through pykeops' PyTorch binding."""
    from pykeops.torch import LazyTensor

    return _keops_stokeslet(LazyTensor, tgt, src, q)


def keops_numpy_all_pairs(tgt, src, q):
    """keops_all_pairs on host arrays (pykeops.numpy: KeOps' CPU back end, its own C++ code compiled
    once with OpenMP over the targets, so every core of the host)."""
    from pykeops.numpy import LazyTensor

    return _keops_stokeslet(LazyTensor, tgt, src, q)


def numpy_all_pairs(tgt, src, q, chunk=256):
    """The CPU baseline: a chunked, broadcast NumPy Stokeslet on component planes. Per block of 256
    targets, contiguous (targets, sources) arrays rx, ry, rz, 1/|r| and w = (r . q) / |r|^3, the q / |r|
    term as one matrix product (inv @ q, BLAS) and the r w term by einsum. 5x the former version
    (an (n, ns, 3) broadcast with np.sum: 6.7e6 against 3.4e7 pairs/s on the 2-core CI CPU, same
    values to 5e-15)."""
    out = np.empty_like(tgt)
    sx, sy, sz = np.ascontiguousarray(src.T)
    for i in range(0, len(tgt), chunk):
        t = tgt[i:i + chunk]
        rx, ry, rz = sx[None] - t[:, 0:1], sy[None] - t[:, 1:2], sz[None] - t[:, 2:3]
        inv = 1.0 / np.sqrt(rx * rx + ry * ry + rz * rz)
        w = (rx * q[:, 0] + ry * q[:, 1] + rz * q[:, 2]) * inv**3
        o = inv @ q
        o[:, 0] += np.einsum("ij,ij->i", rx, w)
        o[:, 1] += np.einsum("ij,ij->i", ry, w)
        o[:, 2] += np.einsum("ij,ij->i", rz, w)
        out[i:i + chunk] = o
    return out


def far_variants(prec):
    """(targets per thread, fp64 1/|r| start) of the tiled far field; fp32 has one 1/|r|."""
    modes = far_field.RSQRT_MODES if prec == "fp64" else far_field.RSQRT_MODES[:1]
    return [(P, m) for P in far_field.PER_THREAD for m in modes]


def part_a(device, cases, precisions, peaks, rows, use_torch, variants=False):
    dev = wp.get_device(device)
    sync = lambda: wp.synchronize_device(device)  # noqa: E731
    for label, grids in cases:
        X, S, Q = capsule_points(grids)
        n, ns = len(X), len(S)
        for prec in precisions:
            scalar = wp.float64 if prec == "fp64" else wp.float32
            T = common.types(scalar)
            k = far_field.build(scalar)
            tgt = wp.array(X, dtype=T.vec3, device=device)
            far = wp.zeros(n, dtype=T.vec3, device=device)
            if dev.is_cuda:
                sx, sq = far_field.tiled_sources(k, wp.array(S, dtype=T.vec3, device=device),
                                                 wp.array(Q, dtype=T.vec3, device=device))
                nsp = sx.shape[0]
                plan = far_field.TiledAllPairs(scalar, n, nsp, device)
                fn = lambda: plan(tgt, sx, sq, far)  # noqa: E731
                kind = f"warp tiled (S={plan.splits})"
            else:
                sx = wp.array(S, dtype=T.vec3, device=device)
                sq = wp.array(Q, dtype=T.vec3, device=device)
                fn = lambda: far_field.launch_all_pairs(k, tgt, sx, sq, far)  # noqa: E731
                kind = "warp"
            t_w = timed(fn, sync)
            u_w = far.numpy().astype(np.float64)
            # every far-field variant, each checked against the default's result
            for P, mode in (far_variants(prec) if dev.is_cuda and variants else []):
                default = (P, mode) == (far_field.DEFAULT_PER_THREAD, far_field.DEFAULT_RSQRT)
                if default:  # measured above
                    vplan, t_v, diff = plan, t_w, 0.0
                else:
                    vplan = far_field.TiledAllPairs(scalar, n, nsp, device, per_thread=P, rsqrt=mode)
                    t_v = timed(lambda: vplan(tgt, sx, sq, far), sync)
                    diff = float(np.abs(far.numpy() - u_w).max() / np.abs(u_w).max())
                rows.append(dict(part="A2", case=label, precision=prec, targets=n, sources=ns,
                                 kind=f"P={P} {mode} (S={vplan.splits})", ms=t_v * 1e3, pairs_per_s=n * ns / t_v,
                                 default=default, rel_diff=diff))
                print(f"A2 {label:18s} {prec} {rows[-1]['kind']:24s} {t_v * 1e3:9.3f} ms {n * ns / t_v:.3g} pairs/s",
                      flush=True)
            if dev.is_cuda and use_torch and n * ns <= TORCH_MAX_PAIRS:
                import torch

                tdt = torch.float64 if prec == "fp64" else torch.float32
                tdev = wp.device_to_torch(dev)  # the card the Warp run is on (--device cuda:N)
                tt, ts, tq = (torch.tensor(v, dtype=tdt, device=tdev) for v in (X, S, Q))
                tsync = lambda: torch.cuda.synchronize(tdev)  # noqa: E731
                res = {}
                t_o = timed(lambda: res.__setitem__("u", torch_all_pairs(tt, ts, tq)), tsync)
                u_o = res["u"].cpu().numpy().astype(np.float64)
                other = "pytorch"
            elif not dev.is_cuda and n * ns <= 4e7:
                Xc, Sc, Qc = (a.astype(np.float64 if prec == "fp64" else np.float32) for a in (X, S, Q))
                res = {}
                t_o = timed(lambda: res.__setitem__("u", numpy_all_pairs(Xc, Sc, Qc)), lambda: None)
                u_o = res["u"].astype(np.float64)
                other = "numpy"
            else:
                t_o, u_o, other = float("nan"), None, "-"
            err = float(np.abs(u_w - u_o).max() / np.abs(u_o).max()) if u_o is not None else float("nan")
            keops_ms, keops_err = float("nan"), float("nan")
            if not dev.is_cuda and n * ns <= 4e8 and KEOPS.get("ok", True) and importlib.util.find_spec("pykeops"):
                try:
                    Xc, Sc, Qc = (a.astype(np.float64 if prec == "fp64" else np.float32) for a in (X, S, Q))
                    res = {}
                    keops_numpy_all_pairs(Xc, Sc, Qc)  # compiles once per precision, outside the timing
                    t_k = timed(lambda: res.__setitem__("u", keops_numpy_all_pairs(Xc, Sc, Qc)), lambda: None)
                    keops_ms = t_k * 1e3
                    keops_err = float(np.abs(u_w - res["u"]).max() / np.abs(u_w).max())
                except Exception as e:  # pykeops failing to build: say why, once
                    KEOPS["ok"] = False
                    KEOPS["why"] = f"{type(e).__name__}: {str(e).splitlines()[0][:200] if str(e) else ''}"
                    print(f"pykeops not available: {KEOPS['why']}", flush=True)
            if dev.is_cuda and use_torch and n * ns <= TORCH_MAX_PAIRS and KEOPS.get("ok", True):
                try:
                    res = {}
                    t_k = timed(lambda: res.__setitem__("u", keops_all_pairs(tt, ts, tq)), tsync)
                    keops_ms = t_k * 1e3
                    keops_err = float(np.abs(u_w - res["u"].cpu().numpy()).max() / np.abs(u_w).max())
                except Exception as e:  # pykeops absent or failing to build: say why, once
                    KEOPS["ok"] = False
                    KEOPS["why"] = f"{type(e).__name__}: {str(e).splitlines()[0][:200] if str(e) else ''}"
                    print(f"pykeops not available: {KEOPS['why']}", flush=True)
            pairs = n * ns
            rate = pairs / t_w
            peak = peaks.get(prec)
            frac = rate * FLOPS_PER_PAIR / (peak * 1e12) if peak else float("nan")
            rows.append(dict(part="A", case=label, precision=prec, targets=n, sources=ns, kind=kind,
                             ms=t_w * 1e3, pairs_per_s=rate, other=other, other_ms=t_o * 1e3,
                             other_pairs_per_s=pairs / t_o if np.isfinite(t_o) else float("nan"),
                             ratio=t_o / t_w if np.isfinite(t_o) else float("nan"), rel_diff=err, peak_fraction=frac,
                             keops_ms=keops_ms, keops_ratio=keops_ms / (t_w * 1e3), keops_diff=keops_err))
            r = rows[-1]
            print(f"A {label:18s} {prec} n={n:7d} ns={ns:7d} {kind:18s} {r['ms']:9.3f} ms {rate:.3g} pairs/s "
                  f"({100 * frac:.1f} % of peak) | {other} {r['other_ms']:9.3f} ms ratio {r['ratio']:.1f} diff {err:.1e}",
                  flush=True)


def part_b(device, grids, precisions, rows, steps=30, graphs=None):
    dev = wp.get_device(device)
    for N, M in grids:
        for prec in precisions:
            for graph in (graphs if graphs is not None else ((False, True) if dev.is_cuda else (False,))):
                scene = sc.from_dict({"capsule": {"grid": [N, M]}, "membrane": {"G": 0.05},
                                      "time": {"integrator": "rk2", "dt": 1e-5, "t_end": 1.0},
                                      "numerics": {"cuda_graph": graph}, "output": {"frames": False}})
                m = mdl.Model.from_scene(scene, device=device, precision=prec)
                s = sim.Simulation(m, checks=[])
                m.flow.set_time(0.0)  # the shear on (a device parameter of the model)
                s._advance(1e-5)
                s._advance(1e-5)  # compile, capture
                sync = lambda: wp.synchronize_device(device)  # noqa: E731
                t = timed(lambda: s._advance(1e-5), sync, reps=steps if N >= 128 else None)
                rows.append(dict(part="B", case=f"{N}x{M}", precision=prec, targets=m.n_nodes, graph=graph,
                                 ms=t * 1e3, steps_per_s=1.0 / t))
                print(f"B {N}x{M} {prec} graph={graph}: {t * 1e3:.3f} ms/step = {1 / t:.1f} RK2 steps/s", flush=True)


def part_c(device, cases, rows, gap=0.3, reps=5, precisions=("fp64",)):
    """Per-component time of one velocity evaluation for K capsules on a lattice, per precision."""
    for (K, (N, M)), prec in ((c, p) for c in cases for p in precisions):
        centers = placement.lattice_centers(K, gap).tolist()  # the smallest cube holding K, the first K sites
        scene = sc.from_dict({"capsule": [{"grid": [N, M], "center": c} for c in centers], "membrane": {"G": 0.05},
                              "time": {"integrator": "rk2", "dt": 1e-5, "t_end": 1.0}, "output": {"frames": False}})
        m = mdl.Model.from_scene(scene, device=device, precision=prec)
        v = m.velocity()
        x = m.vectors(m.X)
        u = m.zeros(m.types.vec3, m.n_nodes)
        m.flow.set_time(0.0)
        v(x, u)  # compile
        sync = lambda: wp.synchronize_device(device)  # noqa: E731
        parts = {
            "forces": lambda: v.forces.evaluate(x),
            "far field": lambda: v.far.evaluate(x, v.forces.outputs["tri_q"]),
            "near field (each capsule's own)": lambda: v.near.evaluate(x, v.far.outputs["far"], m.flow.grad_u, v.coef, u),
            "near field between capsules": (lambda: v.cross.evaluate(x, v.coef, u)) if v.cross is not None else None,
            "  of which its BVH refit": (lambda: v.cross.bvh.update_near(x)) if v.cross is not None else None,
            "volume constraint": (lambda: v.constraint.project(x, u)) if v.constraint is not None else None,
        }
        total = timed(lambda: v(x, u), sync, reps=reps)
        count = int(v.cross.outputs["count"].numpy().sum()) if v.cross is not None else 0
        for name, f in parts.items():
            if f is None:
                continue
            t = timed(f, sync, reps=reps)
            label = f"{K} x {N}x{M}" + ("" if prec == "fp64" else f" {prec}")
            rows.append(dict(part="C", case=label, component=name, targets=m.n_nodes, ms=t * 1e3,
                             share=t / total, evaluation_ms=total * 1e3, near_pairs=count))
            print(f"C {label} {name}: {t * 1e3:.3f} ms = {100 * t / total:.1f} % of {total * 1e3:.3f} ms", flush=True)


def write(out: Path, rows, device, peaks):
    out.mkdir(parents=True, exist_ok=True)
    dev = wp.get_device(device)
    head = f"device {device}: {dev.name}; host {platform.processor() or platform.machine()}; warp {wp.config.version}"
    md = ["# Benchmark", "", head, "",
          f"Peaks used for the fraction: fp32 {peaks.get('fp32')} TFLOP/s, fp64 {peaks.get('fp64')} TFLOP/s; "
          f"{FLOPS_PER_PAIR} flops per pair.", "",
          "## A. Single-layer all-pairs sum", "",
          "| case | precision | targets | sources | kernel | ms | pairs/s | % of peak | compared | ms | pairs/s | speed-up | "
          "max rel. diff | pykeops ms | pykeops / warp |",
          "| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |"]
    for r in rows:
        if r["part"] == "A":
            md.append(f"| {r['case']} | {r['precision']} | {r['targets']} | {r['sources']} | {r['kind']} | {r['ms']:.3f} | "
                      f"{r['pairs_per_s']:.3g} | {100 * r['peak_fraction']:.1f} | {r['other']} | {r['other_ms']:.3f} | "
                      f"{r['other_pairs_per_s']:.3g} | {r['ratio']:.1f} | {r['rel_diff']:.1e} | {r['keops_ms']:.3f} | "
                      f"{r['keops_ratio']:.2f} |")
    if KEOPS.get("why"):
        md += ["", f"pykeops: not run ({KEOPS['why']})"]
    if any(r["part"] == "A2" for r in rows):
        md += ["", "## A2. Far-field variants (targets per thread P, fp64 1/|r| start)", "",
               "| case | precision | variant | default | ms | pairs/s | max rel. diff from the default |",
               "| --- | --- | --- | --- | --- | --- | --- |"]
        for r in rows:
            if r["part"] == "A2":
                md.append(f"| {r['case']} | {r['precision']} | {r['kind']} | {'yes' if r['default'] else ''} | "
                          f"{r['ms']:.3f} | {r['pairs_per_s']:.3g} | {r['rel_diff']:.1e} |")
    if any(r["part"] == "B" for r in rows):
        md += ["", "## B. Whole RK2 time steps", "", "| grid | nodes | precision | CUDA graph | ms/step | steps/s |",
               "| --- | --- | --- | --- | --- | --- |"]
    for r in rows:
        if r["part"] == "B":
            md.append(f"| {r['case']} | {r['targets']} | {r['precision']} | {r['graph']} | {r['ms']:.3f} | {r['steps_per_s']:.1f} |")
    if any(r["part"] == "C" for r in rows):
        md += ["", "## C. Components of one velocity evaluation of a suspension", "",
               "| case | nodes | component | ms | share of the evaluation | evaluation ms | near triangle-node pairs |",
               "| --- | --- | --- | --- | --- | --- | --- |"]
        for r in rows:
            if r["part"] == "C":
                md.append(f"| {r['case']} | {r['targets']} | {r['component']} | {r['ms']:.3f} | {100 * r['share']:.1f} % | "
                          f"{r['evaluation_ms']:.3f} | {r['near_pairs']} |")
    (out / "benchmark.md").write_text("\n".join(md) + "\n")
    keys = sorted({k for r in rows for k in r})
    with open(out / "benchmark.csv", "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=keys)
        w.writeheader()
        w.writerows(rows)
    print("\n".join(md))


def parse_case(text):
    """'16x64x32' -> ('16 x 64x32', [(64, 32)] * 16)."""
    try:
        k, N, M = (int(v) for v in text.strip().split("x"))
    except ValueError:
        raise SystemExit(f"--cases = {text!r}: each case must be written KxNxM (K capsules of an NxM grid)")
    return f"{k} x {N}x{M}", [(N, M)] * k


def main(argv=None):
    ap = argparse.ArgumentParser()
    ap.add_argument("--device", default="cpu")
    ap.add_argument("--out", default="bench")
    ap.add_argument("--small", action="store_true", help="small sizes (the CPU, or a smoke test)")
    ap.add_argument("--peak-fp32", type=float, default=None, help="TFLOP/s (H100 SXM: 67)")
    ap.add_argument("--peak-fp64", type=float, default=None, help="TFLOP/s (H100 SXM: 34)")
    ap.add_argument("--no-torch", action="store_true")
    ap.add_argument("--parts", default="A,B", help="A, B, C (the suspension's components)")
    ap.add_argument("--graph-only", action="store_true", help="part B: CUDA-graph steps only")
    ap.add_argument("--variants", action="store_true", help="part A on a GPU: time every far-field variant too")
    ap.add_argument("--precisions", default="fp64,fp32", help="part B: precisions side by side (fp64, fp32, mixed)")
    ap.add_argument("--precisions-c", default="fp64", help="part C: precisions (fp64, fp32, mixed)")
    ap.add_argument("--grids-b", default=None, help="part B: grids NxM,... instead of the default list")
    ap.add_argument("--cases", default=None,
                    help="part A cases instead of the default list: KxNxM,... (K capsules of an NxM grid), e.g. 16x64x32")
    ap.add_argument("--cases-c", default=None,
                    help="part C cases instead of the default list: KxNxM,..., e.g. 1x128x64 (one capsule's step breakdown)")
    a = ap.parse_args(argv)
    wp.init()
    if not a.no_torch and "A" in a.parts and wp.get_device(a.device).is_cuda:
        import importlib.util

        if importlib.util.find_spec("torch") is None:  # part A's PyTorch comparison (pykeops is tried per case)
            raise SystemExit('benchmark.py part A on a GPU compares with PyTorch and pykeops: pip install '
                             '"warpcapsule[bench]" (or pass --no-torch)')
    peaks = {k: v for k, v in (("fp32", a.peak_fp32), ("fp64", a.peak_fp64)) if v}
    rows = []
    if a.small:
        cases = [("1 x 16x8", [(16, 8)]), ("1 x 32x16", [(32, 16)]), ("1 x 64x32", [(64, 32)])]
        grids_b = [(16, 8), (32, 16)]
    else:
        cases = [("1 x 64x32", [(64, 32)]), ("1 x 128x64", [(128, 64)]), ("1 x 256x128", [(256, 128)]),
                 ("1 x 512x256", [(512, 256)]), ("16 x 64x32", [(64, 32)] * 16), ("64 x 64x32", [(64, 32)] * 64)]
        grids_b = [(16, 8), (32, 16), (64, 32), (128, 64), (256, 128)]
    if a.cases:
        cases = [parse_case(c) for c in a.cases.split(",")]
    if a.grids_b:
        grids_b = sc.parse_grids(a.grids_b, "--grids-b")
    precisions_b = tuple(a.precisions.split(","))
    precisions_c = tuple(a.precisions_c.split(","))
    for prec in precisions_b + precisions_c:
        mdl.check_precision(prec)
    if "A" in a.parts:
        part_a(a.device, cases, ("fp64", "fp32"), peaks, rows, not a.no_torch, a.variants)
    if "B" in a.parts:
        part_b(a.device, grids_b, precisions_b, rows, graphs=(True,) if a.graph_only else None)
    if "C" in a.parts:
        cases_c = [(8, (16, 8))] if a.small else [(8, (32, 16)), (64, (32, 16))]
        if a.cases_c:
            cases_c = [(len(grids), grids[0]) for _, grids in (parse_case(c) for c in a.cases_c.split(","))]
        part_c(a.device, cases_c, rows, precisions=precisions_c)
    write(Path(a.out), rows, a.device, peaks)


if __name__ == "__main__":
    main()
