"""Per-frame images: depth quantisation, panoptic colours and JPEG RGB frames (PNG encoding: writers/png.py)."""

from __future__ import annotations

import cv2
import numpy as np

from ...core.errors import OutputError


def encode_depth(depth: np.ndarray, scale: float, max_depth_m: float) -> np.ndarray:
    """z-depth in metres (inf = miss) → uint16 at ``scale`` units per metre.

    0 means no hit or beyond ``max_depth_m``. Never wraps: a value that would
    not fit raises (the config check keeps max_depth_m · scale ≤ 65535).
    """
    d = np.asarray(depth)
    out = np.empty(d.shape, np.uint16)
    # In blocks of rows that stay in the CPU cache, which a raycast has just
    # flushed: fewer trips to memory than one whole-frame pass (bench/labels.py).
    step = max(1, BLOCK_ELEMENTS // max(int(np.prod(d.shape[1:])), 1))
    for r in range(0, d.shape[0], step):
        out[r : r + step] = _encode_depth_block(d[r : r + step], scale, max_depth_m)
    return out


BLOCK_ELEMENTS = 1 << 15


def _encode_depth_block(d: np.ndarray, scale: float, max_depth_m: float) -> np.ndarray:
    if np.isnan(d.max(initial=0.0)):  # max propagates NaN: one pass, no mask
        raise OutputError("depth contains NaN; refusing to write it")
    # float64 arithmetic: exact rounding of every float32 depth (the product of
    # a float32 and the scale is exact in float64 for scale ≤ 2^29)
    q = np.multiply(d, scale, dtype=np.float64)
    top = max_depth_m * scale
    np.copyto(q, 0.0, where=q > top)  # misses (inf) and beyond range
    np.maximum(q, 0.0, out=q)  # nothing at or behind the camera
    np.rint(q, out=q)
    if top > 65535 and q.max(initial=0) > 65535:
        raise OutputError(f"depth {q.max() / scale:.3f} m does not fit uint16 at scale {scale}; lower max_depth_m")
    return q.astype(np.uint16)


def panoptic_rgb(segment_map: np.ndarray) -> np.ndarray:
    """COCO panoptic PNG colours, (H, W, 3) uint8 contiguous: id = R + 256·G + 256²·B."""
    s = np.ascontiguousarray(segment_map, dtype="<u4")
    if s.max(initial=0) >= 1 << 24:
        raise OutputError(f"panoptic segment id {int(s.max())} does not fit 24-bit RGB")
    rgba = s.view(np.uint8).reshape(*s.shape, 4)  # little-endian: bytes R, G, B, 0
    return cv2.cvtColor(rgba, cv2.COLOR_RGBA2RGB)  # drops the 4th byte in one pass, unlike a strided numpy copy


def write_jpeg(path, rgb: np.ndarray, quality: int) -> str:
    """(H, W, 3) uint8 RGB as a baseline JPEG of ``quality`` (1–100, OpenCV's
    libjpeg, 4:2:0) at ``path``; returns the sha256 of the bytes written."""
    import hashlib

    from .png import write_bytes

    ok, buf = cv2.imencode(".jpg", cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR), [cv2.IMWRITE_JPEG_QUALITY, int(quality)])
    if not ok:
        raise OutputError(f"{path}: OpenCV could not encode the JPEG")
    data = buf.tobytes()
    write_bytes(path, data)  # an OSError is the machine's, not the input's: the run keeps its frames
    return hashlib.sha256(data).hexdigest()
