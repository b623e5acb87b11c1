"""Every Warp kernel compiles for a GPU, on a machine without one: each kernel family of warpcapsule/kernels,
in fp64 and fp32 (and the mixed-precision and tiled far-field variants), compiled ahead of time to PTX for
sm_90 (H100/H200) with Warp's NVRTC (wp.compile_aot_module; the tiled kernels to CUBIN, which assembles their
inline PTX too). CUDA-only code (the tiled far field's shared
memory tiles, its inline PTX reciprocal square roots, `#if defined(__CUDA_ARCH__)` branches) is never
compiled by the CPU tests; this catches its compile errors on CI. Skips where this Warp build has no NVRTC.
What it cannot check is the running: that is the `device` fixture's cuda:0 cases, on a GPU host."""

import importlib

import pytest
import warp as wp

FAMILIES = ["advect", "bending", "contact", "cross_near", "double_layer", "ewald", "far_field", "health",
            "laws", "membrane", "single_layer", "traction"]
ARCH = 90


def kernels_of(ns):
    if isinstance(ns, wp.Kernel):
        return [ns]
    return [o for o in vars(ns).values() if isinstance(o, wp.Kernel)]


def family_kernels(name):
    m = importlib.import_module(f"warpcapsule.kernels.{name}")
    out = []
    for sc in (wp.float64, wp.float32):
        if hasattr(m, "build") and name != "common":  # common: functions and types, compiled in every module
            out += kernels_of(m.build(sc))
        if name == "laws":
            out += kernels_of(m.build_values(sc))
        if name == "far_field":
            out += [k for pt in m.PER_THREAD for r in m.RSQRT_MODES for k in kernels_of(m.build_tiled(sc, pt, r))]
    if name == "far_field":
        out += kernels_of(m.build_mixed())
    return out


@pytest.fixture(scope="module")
def nvrtc(tmp_path_factory):
    @wp.kernel(module="unique")
    def probe(a: wp.array(dtype=wp.float64)):
        a[wp.tid()] = wp.float64(1.0)

    try:
        wp.compile_aot_module(probe.module, arch=ARCH, module_dir=str(tmp_path_factory.mktemp("probe")), use_ptx=True)
    except Exception as e:  # a Warp without NVRTC (or a CUDA-only build's missing host compiler)
        pytest.skip(f"this Warp cannot compile CUDA ahead of time: {e}")


def test_every_family_is_listed():
    """The list above is every module of kernels/ that builds kernels (a new one must join it); common's
    functions and types are compiled inside each of them."""
    import pkgutil

    import warpcapsule.kernels as K

    names = [m.name for m in pkgutil.iter_modules(K.__path__)]
    builds = {n for n in names if any(hasattr(importlib.import_module(f"warpcapsule.kernels.{n}"), b)
                                      for b in ("build", "build_values"))}
    assert builds == set(FAMILIES) | {"common"}
    assert not kernels_of(importlib.import_module("warpcapsule.kernels.common").build(wp.float64))


@pytest.mark.parametrize("name", FAMILIES)
def test_kernels_compile_for_sm90(name, nvrtc, tmp_path):
    ks = family_kernels(name)
    assert ks, name
    modules = {k.module.name: k.module for k in ks}
    for mod in modules.values():
        # PTX checks the C++ (NVRTC); the tiled far field's inline PTX is checked only by assembling it: a
        # CUBIN there (about 1.5 s a module against 0.3 s; a bogus instruction passes as PTX, fails as CUBIN)
        cubin = mod.name.startswith("build_tiled")
        paths = wp.compile_aot_module(mod, arch=ARCH, module_dir=str(tmp_path), use_ptx=not cubin)
        out = [p for p in paths if str(p).endswith(f"sm{ARCH}.cubin" if cubin else f"sm{ARCH}.ptx")]
        assert out and all(p.stat().st_size > 0 for p in out), (mod.name, paths)
        if not cubin:
            assert f".target sm_{ARCH}" in out[0].read_text()
