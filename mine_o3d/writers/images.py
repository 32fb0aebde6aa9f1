"""PNG writers that refuse values they cannot store."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np

from ..errors import OutputError


# Measured at 640x480 (bench/labels.py's machine): the SUB filter with zlib's
# RLE strategy encodes label maps in ~1 ms at 4-5 KB, 3-4x faster than
# OpenCV's default adaptive filtering; depth compresses best with SUB + default.
_PARAMS = {
    "label": (cv2.IMWRITE_PNG_FILTER, cv2.IMWRITE_PNG_FILTER_SUB, cv2.IMWRITE_PNG_STRATEGY, cv2.IMWRITE_PNG_STRATEGY_RLE),
    "depth": (cv2.IMWRITE_PNG_FILTER, cv2.IMWRITE_PNG_FILTER_SUB, cv2.IMWRITE_PNG_STRATEGY, cv2.IMWRITE_PNG_STRATEGY_DEFAULT),
}


def write_png(path: Path, image: np.ndarray, compression: int = 1, kind: str = "label") -> None:
    """uint8 (H, W) / (H, W, 3 RGB) or uint16 (H, W) PNG into an existing
    folder. RGB is converted to
    OpenCV's BGR order here and nowhere else. ``kind`` picks the PNG filter
    ("label" for piecewise-constant maps, "depth" for smooth ones); the pixels
    are lossless either way."""
    if image.dtype not in (np.uint8, np.uint16):
        raise OutputError(f"{path}: PNG needs uint8 or uint16 data, got {image.dtype}")
    data = image[..., ::-1] if image.ndim == 3 else image
    params = [cv2.IMWRITE_PNG_COMPRESSION, compression, *_PARAMS[kind]]
    if not cv2.imwrite(str(path), np.ascontiguousarray(data), params):
        raise OutputError(f"{path}: could not write the PNG")


def encode_depth(depth: np.ndarray, scale: float, max_depth_m: float) -> np.ndarray:
    """z-depth in metres (inf = miss) → uint16 at ``scale`` units per metre.

    0 means no hit or beyond ``max_depth_m``. Never wraps: a value that would
    not fit raises (the config check keeps max_depth_m · scale ≤ 65535).
    """
    d = np.asarray(depth)
    if np.isnan(d).any():
        raise OutputError("depth contains NaN; refusing to write it")
    # float64 arithmetic: exact rounding of every float32 depth (the product of
    # a float32 and the scale is exact in float64 for scale ≤ 2^29)
    q = d.astype(np.float64)
    q *= scale
    q[~((d > 0) & (d <= max_depth_m))] = 0.0  # misses (inf), beyond range
    np.rint(q, out=q)
    if q.max(initial=0) > 65535:
        raise OutputError(f"depth {q.max() / scale:.3f} m does not fit uint16 at scale {scale}; lower max_depth_m")
    return q.astype(np.uint16)


def panoptic_rgb(segment_map: np.ndarray) -> np.ndarray:
    """COCO panoptic PNG colours: id = R + 256·G + 256²·B."""
    s = np.ascontiguousarray(segment_map, dtype="<u4")
    return s.view(np.uint8).reshape(*s.shape, 4)[..., :3]
