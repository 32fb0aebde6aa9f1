"""The compiled passes of optical flow (mine_o3d/products/flow.py's ``forward_flow``), by Numba, the cells in
parallel: each cell's point projected into the next camera, the occlusion rays of the cells that land in the
image (shortened by the tolerance, for an any-hit query), the flow and its valid mask from the query, and
KITTI's 16-bit pixels. The projection and the flow are the float64 operations of the plain formulas, in their
order; the rays are float32 as Open3D takes them."""

from __future__ import annotations

import numpy as np
from numba import njit, prange

from ..core.jit import JIT


@njit(parallel=True, **JIT)
def project(d, rx, ry, rel, max_range):
    """(x, y, ok) of each cell (depth ``d``, centre ray (rx, ry, 1)): its point ``d · (rx, ry, 1)`` in the next
    camera's frame (``rel``: camera 1 from camera 0) divided by its depth, and whether the cell has a depth
    within ``max_range`` and the point lies in front of the next camera within it (x, y mean nothing where not)."""
    n = d.shape[0]
    x, y, ok = np.empty(n), np.empty(n), np.empty(n, np.bool_)
    for i in prange(n):
        di = np.float64(d[i])
        hit = np.isfinite(di) and di <= max_range
        if not hit:
            di = 0.0
        a, b = rx[i], ry[i]
        qx = di * (a * rel[0, 0] + b * rel[0, 1] + rel[0, 2]) + rel[0, 3]
        qy = di * (a * rel[1, 0] + b * rel[1, 1] + rel[1, 2]) + rel[1, 3]
        z = di * (a * rel[2, 0] + b * rel[2, 1] + rel[2, 2]) + rel[2, 3]
        ok[i] = hit and z > 0 and z <= max_range
        if not ok[i]:
            z = 1.0
        x[i], y[i] = qx / z, qy / z
    return x, y, ok


CHUNKS = 16  # cast_rays' parallel blocks of cells (the rays are in cell order whatever their number)


@njit(parallel=True, **JIT)
def cast_rays(d, rx, ry, x, y, ok, fx, cx, fy, cy, cols, rows, pose0, origin, o32, tol_m, tol_rel):
    """Clear ``ok`` where the image point (fx·x + cx, fy·y + cy) falls outside the image; then (idx, rays): the
    cells still valid, in order, and for each the float32 ray from the next camera (local origin ``o32``)
    towards its point (world, less ``origin``), shortened by ``tol_m`` + ``tol_rel`` of the distance: a surface
    the ray meets within t ∈ [0, 1] lies before the point by more than that, and hides it. Blocks of cells in
    parallel: each counts its valid cells, then lists them from its offset."""
    n = d.shape[0]
    size = (n + CHUNKS - 1) // CHUNKS
    count = np.zeros(CHUNKS + 1, np.int64)
    for b in prange(CHUNKS):
        for i in range(b * size, min(n, (b + 1) * size)):
            if ok[i]:
                u, v = fx * x[i] + cx, fy * y[i] + cy
                ok[i] = u >= 0 and u < cols and v >= 0 and v < rows
                count[b + 1] += ok[i]
    start = np.cumsum(count)
    m = start[CHUNKS]
    idx = np.empty(m, np.int64)
    for b in prange(CHUNKS):
        j = start[b]
        for i in range(b * size, min(n, (b + 1) * size)):
            if ok[i]:
                idx[j] = i
                j += 1
    rays = np.empty((m, 6), np.float32)
    for j in prange(m):
        i = idx[j]
        di, a, b = np.float64(d[i]), rx[i], ry[i]
        reach = 0.0
        for q in range(3):
            end = di * (a * pose0[q, 0] + b * pose0[q, 1] + pose0[q, 2]) + (pose0[q, 3] - origin[q])
            rays[j, q] = o32[q]
            rays[j, 3 + q] = np.float32(end) - o32[q]
            reach += np.float64(rays[j, 3 + q]) * np.float64(rays[j, 3 + q])
        reach = np.sqrt(reach)
        keep = 1.0 - (tol_m + tol_rel * reach) / reach if reach > 0.0 else 0.0
        for q in range(3):
            rays[j, 3 + q] = np.float32(rays[j, 3 + q] * max(keep, 0.0))
    return idx, rays


@njit(parallel=True, **JIT)
def finish(x, y, ok, idx, hidden, fx, cx, fy, cy, cols, flow):
    """Clear ``ok`` of the cast cells whose point is hidden; ``flow`` (cells, 2): the image point less the
    cell's centre where valid, 0 elsewhere."""
    for j in prange(idx.shape[0]):
        if hidden[j]:
            ok[idx[j]] = False
    for i in prange(ok.shape[0]):
        if ok[i]:
            flow[i, 0] = fx * x[i] + cx - ((i % cols) + 0.5)
            flow[i, 1] = fy * y[i] + cy - ((i // cols) + 0.5)
        else:
            flow[i, 0] = flow[i, 1] = 0.0


@njit(parallel=True, **JIT)
def kitti_pixels(flow, valid, scale, zero, largest, img):
    """KITTI's 16-bit flow pixels into ``img`` (rows, cols, 3) uint16: R, G = rint(u, v · ``scale`` + ``zero``)
    clipped to 16 bits, B = 1 where ``valid`` and both |u|, |v| <= ``largest`` (what the format holds); all 0
    elsewhere."""
    rows, cols = valid.shape
    for r in prange(rows):
        for c in range(cols):
            ok = valid[r, c] and abs(flow[r, c, 0]) <= largest and abs(flow[r, c, 1]) <= largest
            for k in range(2):
                q = np.rint(flow[r, c, k] * scale + zero) if ok else 0.0
                img[r, c, k] = np.uint16(min(max(q, 0.0), 65535.0))
            img[r, c, 2] = 1 if ok else 0
