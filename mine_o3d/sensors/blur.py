"""Motion blur of the camera model (mine_o3d/sensors/camera.py, step 1): the
motion field of a moving camera over the exact depth, and the mean of the
sharp image along each pixel's streak.

A static point at camera-frame ``Z·(x, y, 1)`` moves in the image at
``ẋ = (x·V_z − V_x)/Z − Ω_y + Ω_z·y + Ω_x·x·y − Ω_y·x²``,
``ẏ = (y·V_z − V_y)/Z + Ω_x − Ω_z·x + Ω_x·y² − Ω_y·x·y``; the blurred pixel
averages N samples of the sharp image along that flow (``cv2.remap``,
bilinear), N from the longest streak in its band of rows.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from ..core.buffers import Buffers
from ..core.types import Intrinsics

MAX_BLUR_SAMPLES = 12  # samples along the longest streak, one per pixel of it up to this many (12 px)
BLUR_BAND_ROWS = 48  # the number of samples is chosen per band of this many rows


def per_channel(v: float) -> tuple[float, float, float, float]:
    """A scalar for every channel: OpenCV reads a bare number as (v, 0, 0, 0) in min and max."""
    return (float(v),) * 4


@dataclass(frozen=True)
class Motion:
    """The camera's velocity at a frame's time, both in the camera frame:
    ``velocity`` (3,) m/s and ``angular_velocity`` (3,) rad/s."""

    velocity: np.ndarray
    angular_velocity: np.ndarray

    @classmethod
    def from_world(cls, world_from_camera: np.ndarray, velocity_world, angular_velocity_cam) -> Motion:
        rot = np.asarray(world_from_camera, dtype=np.float64)[:3, :3]
        return cls(rot.T @ np.asarray(velocity_world, dtype=np.float64),
                   np.asarray(angular_velocity_cam, dtype=np.float64))


@dataclass(frozen=True)
class PixelGrid:
    """(H, W) float32 maps of an image's pixel centres: ``base`` (H, W, 2)
    their column and row indices (what cv2.remap samples), normalised
    coordinates x = (u + 0.5 − cx)/fx, y = (v + 0.5 − cy)/fy and the products
    the motion field uses."""

    base: np.ndarray
    x: np.ndarray
    y: np.ndarray
    xy: np.ndarray
    one_x2: np.ndarray  # 1 + x²
    one_y2: np.ndarray  # 1 + y²
    jacobian: tuple | None = None  # a lens's (∂x_d/∂x, ∂x_d/∂y, ∂y_d/∂x, ∂y_d/∂y) per pixel; None = a pinhole


def normalised_coords(intr: Intrinsics, rays: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """(H, W) float64 x, y of every pixel centre's ray (camera frame, z = 1):
    ``rays[..., 0]``, ``rays[..., 1]`` when given ((H, W, ≥2), e.g. a lens's
    undistorted rays), else the pinhole's (u + 0.5 − cx)/fx and (v + 0.5 − cy)/fy."""
    if rays is not None:
        return np.asarray(rays[..., 0], dtype=np.float64), np.asarray(rays[..., 1], dtype=np.float64)
    u = (np.arange(intr.width) + 0.5 - intr.cx) / intr.fx
    v = (np.arange(intr.height) + 0.5 - intr.cy) / intr.fy
    shape = (intr.height, intr.width)
    return np.broadcast_to(u[None, :], shape), np.broadcast_to(v[:, None], shape)


def pixel_grid(intr: Intrinsics, rays: np.ndarray | None = None, jacobian=None) -> PixelGrid:
    """The :class:`PixelGrid` of ``intr``'s image; through a lens, ``rays``
    (H, W, 3) its undistorted z = 1 ray per pixel centre and ``jacobian`` the
    four (H, W) derivatives of its distorted normalised point by the undistorted
    one there (OpenCV's model: mine_o3d/sensors/lens.py)."""
    x, y = normalised_coords(intr, rays)
    maps = (np.ascontiguousarray(a, dtype=np.float32) for a in (x, y, x * y, 1 + x * x, 1 + y * y))
    jac = None if jacobian is None else tuple(np.ascontiguousarray(j, dtype=np.float32) for j in jacobian)
    return PixelGrid(pixel_indices(intr.height, intr.width), *maps, jacobian=jac)


def pixel_indices(h: int, w: int) -> np.ndarray:
    """(h, w, 2) float32 column and row of every pixel: cv2.remap's identity map."""
    cols, rows = np.meshgrid(np.arange(w, dtype=np.float32), np.arange(h, dtype=np.float32))
    return cv2.merge((cols, rows))


def blur_streaks(depth: np.ndarray, intr: Intrinsics, motion: Motion, exposure_s: float,
                 grid: PixelGrid | None = None, buf: Buffers | None = None) -> tuple[np.ndarray, np.ndarray]:
    """(H, W) float32 image displacements du, dv (pixels) of each pixel's scene
    point over the whole exposure: the motion field × ``exposure_s``. ``depth``
    (H, W) z-depth in metres, inf = nothing there (rotation only); ``grid``:
    :func:`pixel_grid` of ``intr``, made here when None."""
    g = pixel_grid(intr) if grid is None else grid
    buf = Buffers() if buf is None else buf
    shape = g.x.shape
    vx, vy, vz = (float(a) for a in motion.velocity)
    wx, wy, wz = (float(a) for a in motion.angular_velocity)
    inv_z, tmp = buf("inv_z", shape, np.float32), buf("streak_tmp", shape, np.float32)
    with np.errstate(divide="ignore"):
        np.reciprocal(np.asarray(depth, dtype=np.float32), out=inv_z)  # a miss (inf) has no parallax
    np.minimum(inv_z, np.float32(1e3), out=inv_z)  # nothing nearer than 1 mm (and no inf from a zero)
    su, sv = intr.fx * exposure_s, intr.fy * exposure_s
    du, dv = buf("du", shape, np.float32), buf("dv", shape, np.float32)
    # translation (x·V_z − V_x)/Z, rotation −Ω_y(1 + x²) + Ω_z·y + Ω_x·xy; and their twins for y
    for out, p, (a, b), (q, c), (d, f), (r, e) in (
            (du, g.x, (su * vz, -su * vx), (g.one_x2, -su * wy), (g.y, su * wz), (g.xy, su * wx)),
            (dv, g.y, (sv * vz, -sv * vy), (g.one_y2, sv * wx), (g.x, -sv * wz), (g.xy, -sv * wy))):
        cv2.addWeighted(p, a, p, 0.0, b, dst=out)
        cv2.multiply(out, inv_z, dst=out)
        cv2.addWeighted(q, c, d, f, 0.0, dst=tmp)
        cv2.scaleAdd(r, e, tmp, dst=tmp)
        cv2.add(out, tmp, dst=out)
    if g.jacobian is not None:  # through the lens: (du, dv) = K · J · (ẋ, ẏ) T
        j00, j01, j10, j11 = g.jacobian
        du_lens = du * j00 + dv * (j01 * np.float32(intr.fx / intr.fy))
        dv[...] = du * (j10 * np.float32(intr.fy / intr.fx)) + dv * j11
        du[...] = du_lens
    return du, dv


def blur_samples(longest_px: float) -> int:
    """Samples along a streak of ``longest_px`` pixels: one per pixel of it, so
    that they are at most a pixel apart (at least 2, at most ``MAX_BLUR_SAMPLES``);
    1 (none) for no streak."""
    if longest_px <= 0.0:
        return 1
    return int(min(MAX_BLUR_SAMPLES, max(2, np.ceil(longest_px))))


def _sample_runs(longest: np.ndarray) -> list[tuple[slice, int]]:
    """(rows, N) of the bands of ``BLUR_BAND_ROWS`` rows, N from each band's
    longest streak (``longest``: per row), neighbouring bands of the same N
    joined: one call per sample for each run of rows."""
    runs: list[tuple[slice, int]] = []
    for r0 in range(0, len(longest), BLUR_BAND_ROWS):
        r1 = min(len(longest), r0 + BLUR_BAND_ROWS)
        n = blur_samples(float(longest[r0:r1].max()))
        if runs and runs[-1][1] == n:
            runs[-1] = (slice(runs[-1][0].start, r1), n)
        else:
            runs.append((slice(r0, r1), n))
    return runs


def motion_blur(image: np.ndarray, du: np.ndarray, dv: np.ndarray, grid: PixelGrid | None = None,
                buf: Buffers | None = None, gain: np.ndarray | None = None, scale: float = 1.0) -> np.ndarray:
    """(H, W, 3) float32 light (0–1): the mean of ``image`` ((H, W, 3) uint8
    linear light, interpolated bilinearly in float) sampled at the midpoints
    of N equal parts of each pixel's streak, centred on the pixel: what the
    pixel saw while its scene point moved by (du, dv) during the exposure. N
    (:func:`blur_samples`) is chosen per band of ``BLUR_BAND_ROWS`` rows from
    its longest streak, so the near floor's long streaks do not cost the far
    tunnel's short ones. The mean is multiplied by ``scale`` and, when given,
    by ``gain`` ((H, W, 4) float32 per pixel, the fourth channel unused) in
    the same pass."""
    h, w = du.shape
    buf = Buffers() if buf is None else buf
    light = buf("light", (h, w, 3), np.float32)
    longest = cv2.magnitude(du, dv).max(axis=1) if du.size else np.zeros(0, np.float32)  # per row
    if not du.size or float(longest.max()) == 0.0:
        return exposed(image, gain, scale, light)
    base = grid.base if grid is not None else pixel_indices(h, w)
    # OpenCV remaps four float channels faster than three, or than 8-bit ones
    src = buf("src", (h, w, 4), np.float32)
    np.copyto(src, cv2.cvtColor(image, cv2.COLOR_RGB2RGBA, dst=buf("rgba", (h, w, 4), np.uint8)))
    duv = cv2.merge((du, dv), dst=buf("duv", (h, w, 2), np.float32))
    acc, sample = buf("acc", (h, w, 4), np.float32), buf("sample", (h, w, 4), np.float32)
    where = buf("map", (h, w, 2), np.float32)
    for band, n in _sample_runs(longest):  # whole rows: every array below is a contiguous view, written in place
        for k in range(n):
            a = (k + 0.5) / n - 0.5  # the sample's time from mid-exposure, as a share of the exposure
            # at time a·T the pixel sees what the mid-exposure image holds a·(du, dv) behind it
            cv2.scaleAdd(duv[band], -a, base[band], dst=where[band])
            cv2.remap(src, where[band], None, cv2.INTER_LINEAR, dst=(sample if k else acc)[band],
                      borderMode=cv2.BORDER_REPLICATE)
            if k:
                cv2.add(acc[band], sample[band], dst=acc[band])
        c = scale / (255.0 * n)
        if gain is None:
            cv2.multiply(acc[band], per_channel(c), dst=acc[band])
        else:
            cv2.multiply(acc[band], gain[band], dst=acc[band], scale=c)
    return cv2.cvtColor(acc, cv2.COLOR_RGBA2RGB, dst=light)


def exposed(image: np.ndarray, gain: np.ndarray | None, scale: float, out: np.ndarray) -> np.ndarray:
    """``out`` = uint8 ``image`` / 255 × ``scale`` (× ``gain``, per pixel and channel), in one pass."""
    if gain is None:  # (cv2.multiply by a scalar into another type takes a slow path)
        return cv2.addWeighted(image, scale / 255.0, image, 0.0, 0.0, dst=out, dtype=cv2.CV_32F)
    if gain.shape != image.shape:
        gain = np.ascontiguousarray(gain[..., :image.shape[-1]])
    return cv2.multiply(image, gain, dst=out, scale=scale / 255.0, dtype=cv2.CV_32F)
