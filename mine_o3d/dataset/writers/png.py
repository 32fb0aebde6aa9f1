"""PNG encoding for the per-frame maps: numpy filtering + libdeflate.

Why not OpenCV's encoder: libpng + zlib took a large share of each frame's
time next to the raycast; the same PNG filter done in numpy with the IDAT
compressed in one call by libdeflate (the ``deflate`` package, which bundles
it) is faster on all but the instance-id maps (about as fast there) and its
files are smaller; ``python bench/png.py`` measures both on the bundled walk
(docs/performance.md).

Why libdeflate: its output is a pure function of the input, the level and the
libdeflate version (its author: "no version of libdeflate has ever been
non-deterministic"); each call allocates a fresh compressor and compresses the
whole buffer, so nothing from earlier calls or from the process's heap
reaches the parse. Intel ISA-L, used before, gave a different parse of the
same pixels in different processes.

The files are plain PNGs (one IDAT chunk, 8-bit grey / RGB / RGBA or 16-bit
grey, no interlace) read by libpng, OpenCV, Pillow and Open3D alike
(tests/test_png.py). Encoding is a pure function of the pixels and the level,
whatever process runs it (tests/test_png.py checks fresh processes).

A frame's PNGs are encoded and written in :func:`encoder` threads while the
frame's other files are made (:meth:`mine_o3d.products.Frame.png`): numpy's
filter, libdeflate and sha256 let go of the GIL, so two maps are compressed at
once on two cores; a process that casts on one core (a local run's helper)
encodes in its own thread (:func:`encode_threads`). The bytes do not depend on
which thread made them.
"""

from __future__ import annotations

import hashlib
import os
import struct
import zlib
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path
from types import MappingProxyType

import deflate
import numpy as np

from ...core.errors import OutputError

SIGNATURE = b"\x89PNG\r\n\x1a\n"
LEVELS = (0, 1, 2, 3)
# outputs.png_compression → libdeflate level: stored (no compression), its
# fastest, its default, its slowest before the near-optimal parsers (10–12)
LIBDEFLATE_LEVEL = MappingProxyType({0: 0, 1: 1, 2: 6, 3: 9})
_COLOUR_TYPE = MappingProxyType({1: 0, 3: 2, 4: 6})  # channels → PNG colour type (grey, RGB, RGBA)
ENCODE_THREADS = 2  # PNGs of a frame encoded at once, at most (a frame has a few)
_encoder: dict = {"threads": ENCODE_THREADS}  # this process's share, and its pool once started ("pool")


def encode_threads(n: int) -> None:
    """Encode PNGs on ``n`` threads (0: ENCODE_THREADS; 1: in the caller's thread, no pool): a helper
    process of a local run that casts on one core writes on one too."""
    _encoder["threads"] = ENCODE_THREADS if n <= 0 else min(n, ENCODE_THREADS)


def encoder() -> ThreadPoolExecutor | None:
    """This process's PNG-encoding threads (started on first use), or None where they are one: the caller's."""
    if _encoder["threads"] <= 1:
        return None
    if "pool" not in _encoder:
        _encoder["pool"] = ThreadPoolExecutor(ENCODE_THREADS, thread_name_prefix="png")
    return _encoder["pool"]


os.register_at_fork(after_in_child=lambda: _encoder.pop("pool", None))  # a forked child has none of its threads


def _chunk(kind: bytes, data: bytes) -> bytes:
    return struct.pack(">I", len(data)) + kind + data + struct.pack(">I", zlib.crc32(data, zlib.crc32(kind)))


def filtered_rows(image: np.ndarray) -> np.ndarray:
    """(H, 1 + W·bpp) uint8 scanlines, each with PNG filter type 1 (SUB):
    every byte minus the byte one pixel to its left, modulo 256."""
    h, w = image.shape[:2]
    if image.dtype == np.uint16:
        raw = image.astype(">u2", copy=False)  # PNG stores 16-bit samples big-endian
    else:
        raw = image
    raw = np.ascontiguousarray(raw).view(np.uint8).reshape(h, -1)
    bpp = raw.shape[1] // w
    rows = np.empty((h, raw.shape[1] + 1), np.uint8)
    rows[:, 0] = 1
    rows[:, 1 : 1 + bpp] = raw[:, :bpp]
    np.subtract(raw[:, bpp:], raw[:, :-bpp], out=rows[:, 1 + bpp :])
    return rows


def encode_png(image: np.ndarray, level: int = 1) -> bytes:
    """PNG bytes of a uint8 (H, W) / (H, W, 3 RGB) / (H, W, 4 RGBA) or uint16 (H, W) array."""
    image = np.asarray(image)
    channels = 1 if image.ndim == 2 else (image.shape[2] if image.ndim == 3 else 0)
    if (image.dtype not in (np.uint8, np.uint16) or channels not in _COLOUR_TYPE
            or (image.dtype == np.uint16 and channels != 1)):
        raise OutputError(f"PNG needs uint8 (H, W[, 3|4]) or uint16 (H, W) data, got {image.dtype} {image.shape}")
    h, w = image.shape[:2]
    if h == 0 or w == 0:
        raise OutputError(f"PNG needs a non-empty image, got {image.shape}")
    if level not in LEVELS:
        raise OutputError(f"PNG compression level must be one of {LEVELS}, got {level}")
    bit_depth = 16 if image.dtype == np.uint16 else 8
    header = struct.pack(">IIBBBBB", w, h, bit_depth, _COLOUR_TYPE[channels], 0, 0, 0)
    idat = deflate.zlib_compress(filtered_rows(image), LIBDEFLATE_LEVEL[level])
    return SIGNATURE + _chunk(b"IHDR", header) + _chunk(b"IDAT", idat) + _chunk(b"IEND", b"")


def write_png(path: Path, image: np.ndarray, level: int = 1) -> str:
    """Encode and write ``image`` to ``path`` (its folder exists); returns the
    file's sha256 (hex), computed from the bytes written, not re-read."""
    data = encode_png(image, level)
    write_bytes(path, data)  # an OSError is the machine's, not the input's: the run keeps its frames
    return hashlib.sha256(data).hexdigest()


def write_bytes(path, data: bytes) -> None:
    """``data`` to a new file at ``path``: open, write, close, without the
    buffered-file layers of ``Path.write_bytes`` (five files a frame). A
    failed write or close (a full disk) is an OSError that names ``path``."""
    try:
        fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o666)
        try:
            view = memoryview(data)
            while view:
                view = view[os.write(fd, view):]
        finally:
            os.close(fd)
    except OSError as e:
        if e.filename is not None:
            raise
        raise OSError(e.errno, e.strerror, os.fspath(path)) from None
