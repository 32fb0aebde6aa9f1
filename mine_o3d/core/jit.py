"""The Numba options every compiled kernel of mine_o3d is built with (mine_o3d/scene/trajectory.py,
mine_o3d/sensors/: shading, sampling, lidar, flow_kernels)."""

from __future__ import annotations

from types import MappingProxyType

# machine code cached on disk, no division checks, the GIL released
JIT = MappingProxyType({"cache": True, "error_model": "numpy", "nogil": True})
