"""The Numba options every compiled kernel of mine_o3d is built with (mine_o3d/scene/trajectory.py,
mine_o3d/sensors/: shading, sampling, rays, lidar, flow_kernels, depth), and the number of threads their parallel
loops take (the process's raycast threads: a helper process of a local run gets its share of the cores)."""

from __future__ import annotations

from types import MappingProxyType

# machine code cached on disk, no division checks, the GIL released
JIT = MappingProxyType({"cache": True, "error_model": "numpy", "nogil": True})


def use_threads(n: int) -> None:
    """Run the parallel kernels called from this thread on ``n`` threads (0 or more than Numba has: all of
    Numba's, one per core). The kernels give the same bytes on any number of threads."""
    from numba import config, set_num_threads

    set_num_threads(n if 0 < n <= config.NUMBA_NUM_THREADS else config.NUMBA_NUM_THREADS)
