"""Test configuration: kernels compile once into the project's .warp_cache; tests that take a
`device` fixture run on the CPU always and on cuda:0 where there is one."""

import os
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
os.environ.setdefault("WARP_CACHE_PATH", str(ROOT / ".warp_cache"))


def share_cores_among_workers():
    """Under pytest-xdist (`-n auto`, the README's command) each worker takes its share of the cores, so
    the runs' default numerics.threads = 0 (every core the process may use) does not put every worker's
    thread pool on every core: worker k of n keeps cores k, k + n, ... (one each on a 2-core machine)."""
    worker, count = os.environ.get("PYTEST_XDIST_WORKER", ""), os.environ.get("PYTEST_XDIST_WORKER_COUNT", "")
    if not (worker.startswith("gw") and count.isdigit() and hasattr(os, "sched_setaffinity")):
        return
    cores = sorted(os.sched_getaffinity(0))
    k, n = int(worker[2:]), int(count)
    try:
        os.sched_setaffinity(0, cores[k::n] or [cores[k % len(cores)]])
    except OSError:  # a container that refuses it: the worker keeps every core
        pass


share_cores_among_workers()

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
