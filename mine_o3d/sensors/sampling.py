"""Texture sampling for the ray-shaded renderer's kernels (mine_o3d/sensors/shading.py), compiled by Numba
and inlined into them: bilinear taps with wrap-around on power-of-two levels, 8-bit sRGB texels decoded
through a table, float texels as they are, and the mip level of a ray's footprint
(mine_o3d/sensors/textures.py makes the levels), and a bilinear lookup in a small 2-D table (the specular
lobe's share of the ambient light)."""

from __future__ import annotations

import math

from numba import njit

from ..core.jit import JIT


@njit(inline="always", **JIT)
def _taps(x, y, w, h):
    """The four texel indices (within a w × h level, powers of two, wrapping around) and weights of the
    bilinear sample at texel coordinates (x, y) (texel centres at +0.5)."""
    fx, fy = x - 0.5, y - 0.5
    x0, y0 = math.floor(fx), math.floor(fy)
    ax, ay = fx - x0, fy - y0
    mw, mh = w - 1, h - 1  # wrapping is a mask (two's complement: negatives too)
    c0, r0, c1, r1 = x0 & mw, y0 & mh, (x0 + 1) & mw, (y0 + 1) & mh
    return (r0 * w + c0, r0 * w + c1, r1 * w + c0, r1 * w + c1,
            (1 - ax) * (1 - ay), ax * (1 - ay), (1 - ax) * ay, ax * ay)


@njit(inline="always", **JIT)
def _bilinear(data, decode, off, w, h, x, y):
    """The bilinear sample (r, g, b) of the level at ``off`` (w × h) of 8-bit texels, each channel
    decoded through the table ``decode`` (sRGB codes → linear light)."""
    i00, i01, i10, i11, w00, w01, w10, w11 = _taps(x, y, w, h)
    i00, i01, i10, i11 = i00 + off, i01 + off, i10 + off, i11 + off
    return (decode[data[i00, 0]] * w00 + decode[data[i01, 0]] * w01 + decode[data[i10, 0]] * w10
            + decode[data[i11, 0]] * w11,
            decode[data[i00, 1]] * w00 + decode[data[i01, 1]] * w01 + decode[data[i10, 1]] * w10
            + decode[data[i11, 1]] * w11,
            decode[data[i00, 2]] * w00 + decode[data[i01, 2]] * w01 + decode[data[i10, 2]] * w10
            + decode[data[i11, 2]] * w11)


@njit(inline="always", **JIT)
def _bilinear_float(data, off, w, h, x, y):
    """The bilinear sample (a, b, c) of the level at ``off`` (w × h) of float texels."""
    i00, i01, i10, i11, w00, w01, w10, w11 = _taps(x, y, w, h)
    i00, i01, i10, i11 = i00 + off, i01 + off, i10 + off, i11 + off
    return (data[i00, 0] * w00 + data[i01, 0] * w01 + data[i10, 0] * w10 + data[i11, 0] * w11,
            data[i00, 1] * w00 + data[i01, 1] * w01 + data[i10, 1] * w10 + data[i11, 1] * w11,
            data[i00, 2] * w00 + data[i01, 2] * w01 + data[i10, 2] * w10 + data[i11, 2] * w11)


@njit(inline="always", **JIT)
def _mip(levels, t, lod):
    """(level, the share of the next level) of texture ``t`` for a footprint of 2^lod level-0 texels."""
    lam = lod if lod > 0.0 else 0.0
    top = levels[t] - 1
    l0 = min(int(lam), top)
    return l0, (lam - l0 if l0 < top else 0.0)


@njit(inline="always", **JIT)
def trilinear(data, decode, offset, width, height, levels, t, s, tt, lod):
    """8-bit texture ``t`` at coordinates (s, tt) (rows from the top: t = 1 is row 0), between the two mip
    levels around ``lod`` (log2 of the ray's footprint in level-0 texels)."""
    l0, a = _mip(levels, t, lod)
    w, h = width[t, l0], height[t, l0]
    r, g, b = _bilinear(data, decode, offset[t, l0], w, h, s * w, (1.0 - tt) * h)
    if a <= 0.0:
        return r, g, b
    w, h = width[t, l0 + 1], height[t, l0 + 1]
    r1, g1, b1 = _bilinear(data, decode, offset[t, l0 + 1], w, h, s * w, (1.0 - tt) * h)
    return r + a * (r1 - r), g + a * (g1 - g), b + a * (b1 - b)


@njit(inline="always", **JIT)
def nearest_level(data, offset, width, height, levels, t, s, tt, lod):
    """Float texture ``t`` at coordinates (s, tt) (rows from the bottom: t = 0 is row 0), bilinear in the
    mip level nearest ``lod`` (log2 of the footprint in level-0 texels; the relief: a fine detail, where a
    level's seam does not show)."""
    l0, a = _mip(levels, t, lod)
    lv = l0 + 1 if a > 0.5 else l0
    w, h = width[t, lv], height[t, lv]
    return _bilinear_float(data, offset[t, lv], w, h, s * w, tt * h)


@njit(inline="always", **JIT)
def table2(table, y, x):
    """The bilinear sample (a, b) of a (rows, columns, 2) table spanning [0, 1] along each axis (at least 2
    × 2), at y along the rows and x along the columns, each clamped to [0, 1] (NaN to 0)."""
    nr, nc = table.shape[0] - 1, table.shape[1] - 1
    y, x = (y if y > 0.0 else 0.0), (x if x > 0.0 else 0.0)  # NaN too: the first row or column
    fy, fx = (y if y < 1.0 else 1.0) * nr, (x if x < 1.0 else 1.0) * nc
    r, c = min(int(fy), nr - 1), min(int(fx), nc - 1)
    ay, ax = fy - r, fx - c
    w00, w01, w10, w11 = (1 - ay) * (1 - ax), (1 - ay) * ax, ay * (1 - ax), ay * ax
    return (table[r, c, 0] * w00 + table[r, c + 1, 0] * w01 + table[r + 1, c, 0] * w10 + table[r + 1, c + 1, 0] * w11,
            table[r, c, 1] * w00 + table[r, c + 1, 1] * w01 + table[r + 1, c, 1] * w10 + table[r + 1, c + 1, 1] * w11)
