"""The Numba options every compiled kernel of mine_o3d is built with (mine_o3d/scene/trajectory.py,
mine_o3d/sensors/: shading, sampling, rays, lidar, flow_kernels, depth), and the number of threads their parallel
loops take (the process's raycast threads: a helper process of a local run gets its share of the cores), which
:func:`thread_map` takes too."""

from __future__ import annotations

from types import MappingProxyType

# machine code cached on disk, no division checks, the GIL released
JIT = MappingProxyType({"cache": True, "error_model": "numpy", "nogil": True})


def use_threads(n: int) -> None:
    """Run the parallel kernels called from this thread on ``n`` threads (0 or more than Numba has: all of
    Numba's, one per core). The kernels give the same bytes on any number of threads."""
    from numba import config, set_num_threads

    set_num_threads(n if 0 < n <= config.NUMBA_NUM_THREADS else config.NUMBA_NUM_THREADS)


def thread_map(fn, items) -> list:
    """``[fn(x) for x in items]``, in as many threads as this thread's parallel kernels take (use_threads, which
    sets it for the thread that calls it: call this from that one): for set-up work whose numpy and OpenCV
    calls let go of the GIL. Each item is computed on its own and the results come in order, so any number
    of threads gives the same ones; the first error is raised."""
    from concurrent.futures import ThreadPoolExecutor

    from numba import get_num_threads

    items = list(items)
    n = min(get_num_threads(), len(items))
    if n <= 1:
        return [fn(x) for x in items]
    with ThreadPoolExecutor(n, thread_name_prefix="setup") as pool:
        return list(pool.map(fn, items))
