"""Work arrays kept from frame to frame (the camera model's, mine_o3d/sensors/camera.py and blur.py, and
the ray-shaded renderer's, mine_o3d/sensors/raytrace.py)."""

from __future__ import annotations

import numpy as np


class Buffers:
    """Work arrays kept from frame to frame, by name and dtype: a fresh
    640×480×3 float32 array costs its page faults on every frame. A name asked
    with a shape gets the start of the largest array it has been given, so a
    name whose size changes from frame to frame (the shadow rays of the
    ray-shaded renderer) keeps one array too."""

    def __init__(self):
        self._arrays: dict[tuple, np.ndarray] = {}

    def __call__(self, name: str, shape: tuple[int, ...], dtype) -> np.ndarray:
        key, size = (name, np.dtype(dtype).str), int(np.prod(shape))
        a = self._arrays.get(key)
        if a is None or a.size < size:
            a = self._arrays[key] = np.empty(size, dtype)
        return a[:size].reshape(shape)
