"""Seeded 3-D gradient noise and its fractal sum (fBm), vectorised in numpy.

The noise is a pure function of the point and a 64-bit key: the lattice
gradients come from hashing the integer lattice coordinates with the key, so
the same point gives the same value whatever else is evaluated with it, in
any order or chunk (no state, no global RNG).
"""

from __future__ import annotations

import numpy as np

# the 12 edge directions of a cube (Perlin's improved-noise gradients)
_GRADIENTS = np.array([[1, 1, 0], [-1, 1, 0], [1, -1, 0], [-1, -1, 0], [1, 0, 1], [-1, 0, 1], [1, 0, -1],
                       [-1, 0, -1], [0, 1, 1], [0, -1, 1], [0, 1, -1], [0, -1, -1]], dtype=np.float64)
_GRADIENTS.setflags(write=False)
# with these gradients the noise peaks near ±0.94 (measured over 4·10⁵ random points): scaled by this it fills
# about ±0.9, and it is clipped to [-1, 1] so that a stated amplitude is a bound
_SCALE = 0.95
# the fractal sum's spread is narrower (the octaves cancel in part): this gain brings it back to about ±1
_FBM_GAIN = 1.5
_M1, _M2, _M3 = np.uint64(0x9E3779B97F4A7C15), np.uint64(0xC2B2AE3D27D4EB4F), np.uint64(0x165667B19E3779F9)


def _mix(h: np.ndarray) -> np.ndarray:
    """SplitMix64's finaliser: (n,) uint64 → well-mixed (n,) uint64."""
    h = h ^ (h >> np.uint64(30))
    h = h * np.uint64(0xBF58476D1CE4E5B9)
    h = h ^ (h >> np.uint64(27))
    h = h * np.uint64(0x94D049BB133111EB)
    return h ^ (h >> np.uint64(31))


def _gradient(ix: np.ndarray, iy: np.ndarray, iz: np.ndarray, key: int) -> np.ndarray:
    """(n, 3) gradients of the lattice points (ix, iy, iz) (int64 arrays)."""
    h = ix.view(np.uint64) * _M1 ^ iy.view(np.uint64) * _M2 ^ iz.view(np.uint64) * _M3 ^ np.uint64(key)
    return _GRADIENTS[(_mix(h) % np.uint64(12)).astype(np.int64)]


def gradient_noise(points: np.ndarray, key: int) -> np.ndarray:
    """Gradient noise at ``points`` (n, 3) float (lattice units): (n,) float64 in [-1, 1], 0 at every
    lattice point, C² continuous (quintic fade)."""
    p = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    cell = np.floor(p)
    f = p - cell
    i = cell.astype(np.int64)
    u = f * f * f * (f * (f * 6.0 - 15.0) + 10.0)
    out = np.zeros(len(p))
    with np.errstate(over="ignore"):  # uint64 hashing wraps by design
        for corner in range(8):
            c = np.array([(corner >> 2) & 1, (corner >> 1) & 1, corner & 1])
            g = _gradient(i[:, 0] + c[0], i[:, 1] + c[1], i[:, 2] + c[2], key)
            w = np.prod(np.where(c == 1, u, 1.0 - u), axis=1)
            out += w * np.sum(g * (f - c), axis=1)
    return np.clip(out * _SCALE, -1.0, 1.0)


def fbm(points: np.ndarray, scale_m: float, octaves: int, key: int) -> np.ndarray:
    """Fractal sum of ``octaves`` gradient noises at points (n, 3) metres: the first of wavelength
    ``scale_m``, each next one half the wavelength and half the amplitude. (n,) float64 in [-1, 1] (standard
    deviation about 0.25)."""
    p = np.asarray(points, dtype=np.float64).reshape(-1, 3) / scale_m
    out, amp, total = np.zeros(len(p)), 1.0, 0.0
    for k in range(octaves):
        # each octave its own key and a fixed offset, so lattice zeros of the octaves do not line up
        out += amp * gradient_noise(p * 2.0**k + 0.37 * (k + 1), (key + 0x632BE59BD9B4E019 * (k + 1)) % 2**64)
        total += amp
        amp *= 0.5
    return np.clip(out / total * _FBM_GAIN, -1.0, 1.0)
