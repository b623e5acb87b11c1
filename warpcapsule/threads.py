"""Every CPU core in one run (numerics.threads): the target-parallel launches that dominate a velocity
evaluation (the all-pairs far field, the near-field entries) are split into contiguous chunks of
targets launched at once from a pool of threads (kernels/common.py launch_split). A Warp CPU launch
releases the GIL, so the chunks run on separate cores; each target's sum runs in the same order as
in one launch, so results are identical to one thread (tests/test_threads.py checks the bits).

numerics.threads = 0 (the default) uses every core of the host (os.sched_getaffinity where the OS
has it: a job's allotted cores, not the machine's), 1 runs one launch per pass as before; CUDA
devices ignore it. A sweep on a LocalCluster gives each of its w workers cores // w threads.
"""

from __future__ import annotations

import atexit
import os
from concurrent.futures import ThreadPoolExecutor


def available_cores() -> int:
    try:
        return len(os.sched_getaffinity(0))
    except (AttributeError, OSError):
        return os.cpu_count() or 1


def resolve(threads: int) -> int:
    return available_cores() if threads == 0 else int(threads)


class Pool:
    """A fixed pool of n threads; map(fn, items) runs fn on each item and waits (re-raising errors)."""

    def __init__(self, n: int):
        self.n = n
        self._ex = ThreadPoolExecutor(max_workers=n, thread_name_prefix="warpcapsule")
        atexit.register(self._ex.shutdown, wait=False)

    def map(self, fn, items):
        """fn on every item: the first on the calling thread, the rest on the pool's (one thread wake-up fewer
        per launch, and the caller works instead of waiting)."""
        items = list(items)
        if not items:
            return
        futures = [self._ex.submit(fn, it) for it in items[1:]]
        try:
            fn(items[0])
        finally:
            for f in futures:
                f.result()

    def close(self):
        self._ex.shutdown(wait=True)


_POOLS: dict = {}


def pool_for(threads: int, device) -> Pool | None:
    """The shared pool of `threads` threads (0: every core) for a CPU device; None on a GPU or for one
    thread. Pools are shared by every model of the process with the same count."""
    n = resolve(threads)
    if n < 2 or getattr(device, "is_cuda", False):
        return None
    if n not in _POOLS:
        _POOLS[n] = Pool(n)
    return _POOLS[n]
