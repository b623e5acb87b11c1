"""Test configuration: kernels compile once into the project's .warp_cache; tests that take a
`device` fixture run on the CPU always and on cuda:0 where there is one."""

import os
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
os.environ.setdefault("WARP_CACHE_PATH", str(ROOT / ".warp_cache"))

import pytest  # noqa: E402
import warp as wp  # noqa: E402

import warpcapsule  # noqa: E402,F401  (sets Warp's log level)

wp.init()


def cuda_available() -> bool:
    return any(d.is_cuda for d in wp.get_devices())


# a CUDA-only Warp build (as packed for the GPU hosts) has no CPU compiler: test cuda:0 alone there
DEVICES = (["cpu"] if wp.is_cpu_available() else []) + (["cuda:0"] if cuda_available() else [])


@pytest.fixture(params=DEVICES)
def device(request):
    return request.param


def pytest_collection_modifyitems(config, items):
    skip_gpu = pytest.mark.skip(reason="no CUDA device")
    for item in items:
        if "gpu" in item.keywords and not cuda_available():
            item.add_marker(skip_gpu)
