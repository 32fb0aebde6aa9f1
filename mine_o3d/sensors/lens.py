"""Lens distortion: OpenCV's five-coefficient model ``[k1, k2, p1, p2, k3]``
and its exact inverse, which the raycaster's rays and the RGB remap share.

The model maps an undistorted normalised point ``(x, y)`` (a ray ``(x, y, 1)``
in the camera frame) to the distorted normalised point

    x_d = x·R + 2·p1·x·y + p2·(r² + 2x²),   y_d = y·R + p1·(r² + 2y²) + 2·p2·x·y,
    R = 1 + k1·r² + k2·r⁴ + k3·r⁶,          r² = x² + y²,

and the image point is ``(fx·x_d + cx, fy·y_d + cy)``. Normalised points do not
depend on the pixel convention: with our ``K`` (pixel centres at +0.5) pixel
``(u, v)``'s centre is ``((u + 0.5 − cx)/fx, …)``, with ``opencv.K``
(``cx − 0.5``) OpenCV writes the same point as ``((u − cx + 0.5)/fx, …)``, so
``cv2.projectPoints(X, rvec, tvec, opencv.K, distortion)`` lands on
``(u, v)`` exactly where our ray through ``(u + 0.5, v + 0.5)`` hits X
(docs/conventions.md, "Lens distortion").

The inverse (each image point to its ray) is Newton's method on the 2×2
system, to a residual below 1e-6 px (in practice ~1e-13 px), computed once per
camera: the per-frame cost of a ray is that of a pinhole ray.
"""

from __future__ import annotations

import math
from functools import cached_property

import cv2
import numpy as np

from ..core.errors import MineO3DError
from ..core.types import Intrinsics

MAX_RESIDUAL_PX = 1e-6  # an inverse that misses its image point by more is refused
NEWTON_STEPS = 60
MARGIN_PX = 2  # source pixels around the remap's extreme sample points (bilinear reads one beyond)
MAX_SOURCE_SIDE = 8192  # the wide pinhole render the RGB is remapped from, pixels per side
BAND_POINTS = 1 << 20  # points undistorted at a time


class LensError(MineO3DError):
    """Coefficients for which the model cannot be inverted over the image."""


def distort(c, x: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """OpenCV's model: undistorted normalised (x, y) → distorted normalised (x_d, y_d)."""
    k1, k2, p1, p2, k3 = c
    r2 = x * x + y * y
    radial = 1.0 + r2 * (k1 + r2 * (k2 + r2 * k3))
    xy = x * y
    return x * radial + 2.0 * p1 * xy + p2 * (r2 + 2.0 * x * x), y * radial + p1 * (r2 + 2.0 * y * y) + 2.0 * p2 * xy


def jacobian(c, x: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, ...]:
    """(∂x_d/∂x, ∂x_d/∂y, ∂y_d/∂x, ∂y_d/∂y) of :func:`distort` at (x, y)."""
    k1, k2, p1, p2, k3 = c
    r2 = x * x + y * y
    radial = 1.0 + r2 * (k1 + r2 * (k2 + r2 * k3))
    slope = 2.0 * (k1 + r2 * (2.0 * k2 + 3.0 * k3 * r2))  # ∂R/∂(r²), doubled: ∂R/∂x = slope·x
    cross = slope * x * y + 2.0 * p1 * x + 2.0 * p2 * y
    return (radial + slope * x * x + 2.0 * p1 * y + 6.0 * p2 * x, cross, cross,
            radial + slope * y * y + 6.0 * p1 * y + 2.0 * p2 * x)


def undistort(c, xd: np.ndarray, yd: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Distorted normalised points → (x, y, residual): the undistorted points and
    |distort(x, y) − (x_d, y_d)| (normalised units; NaN where Newton failed).
    Newton's method from (x_d, y_d); a point stops once its step is below 1e-14
    (quadratic convergence leaves ~1e-16)."""
    xd, yd = np.asarray(xd, np.float64), np.asarray(yd, np.float64)
    x, y = xd.ravel().copy(), yd.ravel().copy()
    bx, by = xd.ravel(), yd.ravel()
    todo = np.arange(x.size)
    with np.errstate(all="ignore"):
        for _ in range(NEWTON_STEPS):
            if todo.size == 0:
                break
            px, py = x[todo], y[todo]
            ex, ey = distort(c, px, py)
            ex, ey = ex - bx[todo], ey - by[todo]
            a, b, cc, d = jacobian(c, px, py)
            det = a * d - b * cc
            dx, dy = (d * ex - b * ey) / det, (a * ey - cc * ex) / det
            x[todo], y[todo] = px - dx, py - dy
            todo = todo[~(np.abs(dx) + np.abs(dy) < 1e-14)]  # a NaN stays to the last step
        ex, ey = distort(c, x, y)
        res = np.hypot(ex - bx, ey - by)
    shape = xd.shape
    return x.reshape(shape), y.reshape(shape), np.where(np.isfinite(res), res, np.nan).reshape(shape)


def _edge_points(intr: Intrinsics) -> tuple[np.ndarray, np.ndarray]:
    """Image points (+0.5 convention) on the image's outline every half pixel and
    on an interior grid of pixel centres (every one, up to 256 per side)."""
    w, h = intr.width, intr.height
    us, vs = np.linspace(0.0, w, 2 * w + 1), np.linspace(0.0, h, 2 * h + 1)
    stride = max(1, math.ceil(max(w, h) / 256))
    gu, gv = np.meshgrid(np.arange(0, w, stride) + 0.5, np.arange(0, h, stride) + 0.5)
    u = np.concatenate([us, us, np.zeros_like(vs), np.full_like(vs, w), gu.ravel()])
    v = np.concatenate([np.zeros_like(us), np.full_like(us, h), vs, vs, gv.ravel()])
    return u, v


def lens_problem(intr: Intrinsics, coeffs) -> str | None:
    """Why ``coeffs`` cannot be inverted over ``intr``'s image (a sentence), or None.

    Refused: an image point no ray reaches (the model folds over before it) or whose
    inverse misses it by more than 1e-6 px; a fold inside the image (the Jacobian's
    determinant ≤ 0 at an image point, or a radial factor r·R(r) that stops
    increasing before the image's largest undistorted radius)."""
    c = tuple(float(k) for k in coeffs)
    u, v = _edge_points(intr)
    x, y, res = undistort(c, (u - intr.cx) / intr.fx, (v - intr.cy) / intr.fy)
    bad = ~(res * max(intr.fx, intr.fy) <= MAX_RESIDUAL_PX)
    if bad.any():
        i = int(np.flatnonzero(bad)[0])
        return (f"no ray reaches image point ({u[i]:g}, {v[i]:g}): the model folds over inside the image; "
                "use smaller coefficients or a smaller camera.hfov_deg")
    a, b, cc, d = jacobian(c, x, y)
    det = a * d - b * cc
    if not np.all(det > 0):
        i = int(np.flatnonzero(~(det > 0))[0])
        return (f"the model folds over at image point ({u[i]:g}, {v[i]:g}) (its Jacobian's determinant is "
                f"{det[i]:.3g}); use smaller coefficients or a smaller camera.hfov_deg")
    t_max = float(np.max(x * x + y * y))
    k1, k2, _, _, k3 = c
    # d(r·R(r))/dr = 1 + 3·k1·t + 5·k2·t² + 7·k3·t³ with t = r²: no real root in (0, t_max]
    roots = np.polynomial.polynomial.polyroots([1.0, 3.0 * k1, 5.0 * k2, 7.0 * k3]) if any((k1, k2, k3)) else []
    folds = [r.real for r in np.atleast_1d(roots) if abs(r.imag) < 1e-12 and 0.0 < r.real <= t_max]
    if folds:
        return (f"the radial distortion stops increasing at undistorted radius {math.sqrt(min(folds)):.4g}, inside "
                f"the image's {math.sqrt(t_max):.4g}: the image folds over; use smaller coefficients or a smaller "
                "camera.hfov_deg")
    return None


def _sigma_max(a, b, c, d) -> np.ndarray:
    """Largest singular value of each 2×2 matrix [[a, b], [c, d]]."""
    fro = a * a + b * b + c * c + d * d
    det = a * d - b * c
    return np.sqrt(0.5 * (fro + np.sqrt(np.maximum(fro * fro - 4.0 * det * det, 0.0))))


def source_camera(intr: Intrinsics, coeffs) -> Intrinsics:
    """The pinhole camera the RGB is rendered with before the remap: it sees every
    undistorted image point (the outline's, exactly: the inverse is one-to-one, so
    the extremes lie on it) with MARGIN_PX to spare, at ≥ 1 source pixel per target
    pixel in every direction (its focal lengths are the image's times the largest
    singular value of the distortion's Jacobian in pixels, at least 1)."""
    c = tuple(float(k) for k in coeffs)
    u, v = _edge_points(intr)
    x, y, _ = undistort(c, (u - intr.cx) / intr.fx, (v - intr.cy) / intr.fy)
    a, b, cc, d = jacobian(c, x, y)
    s = max(1.0, float(np.max(_sigma_max(a, b * intr.fx / intr.fy, cc * intr.fy / intr.fx, d))))
    fx, fy = s * intr.fx, s * intr.fy
    x0, x1, y0, y1 = float(x.min()), float(x.max()), float(y.min()), float(y.max())
    w = math.ceil(fx * (x1 - x0) + 2 * MARGIN_PX)
    h = math.ceil(fy * (y1 - y0) + 2 * MARGIN_PX)
    return Intrinsics(w, h, fx, fy, MARGIN_PX - fx * x0, MARGIN_PX - fy * y0)


def source_problem(intr: Intrinsics, coeffs) -> str | None:
    """Why the RGB cannot be rendered through ``coeffs`` (its wide render too large), or None."""
    src = source_camera(intr, coeffs)
    if max(src.width, src.height) > MAX_SOURCE_SIDE:
        return (f"the RGB would be remapped from a {src.width}×{src.height} pinhole render, over "
                f"{MAX_SOURCE_SIDE} pixels per side; use render.engine: raycast (it casts the lens's own rays), "
                "smaller coefficients, a smaller camera.hfov_deg or image, or outputs.rgb: false")
    return None


class Lens:
    """A distorted camera: image intrinsics ``intr`` (+0.5 pixel centres) and
    OpenCV's coefficients ``[k1, k2, p1, p2, k3]``. Its tables are made once."""

    def __init__(self, intr: Intrinsics, coeffs):
        self.intr = intr
        self.coeffs = tuple(float(k) for k in coeffs)
        if len(self.coeffs) != 5:
            raise ValueError("distortion needs five coefficients [k1, k2, p1, p2, k3]")

    def directions(self, cols: int, rows: int) -> np.ndarray:
        """(rows, cols, 3) float64 camera-frame rays with z = 1 through the image
        points ``((c + 0.5)·W/cols, (r + 0.5)·H/rows)`` of the distorted image."""
        k = self.intr
        xd = ((np.arange(cols) + 0.5) * (k.width / cols) - k.cx) / k.fx
        yd = ((np.arange(rows) + 0.5) * (k.height / rows) - k.cy) / k.fy
        d = np.empty((rows, cols, 3))
        d[..., 2] = 1.0
        band = max(1, BAND_POINTS // cols)  # bounded temporaries for the largest grids
        for r0 in range(0, rows, band):
            gx, gy = np.meshgrid(xd, yd[r0 : r0 + band])
            x, y, res = undistort(self.coeffs, gx, gy)
            worst = float(np.max(res)) * max(k.fx, k.fy)  # NaN where Newton failed: never ≤
            if not worst <= MAX_RESIDUAL_PX:
                raise LensError(f"camera.distortion: {list(self.coeffs)} cannot be inverted at every ray of a "
                                f"{cols}×{rows} grid (residual {worst:.3g} px); use smaller coefficients")
            d[r0 : r0 + band, :, 0], d[r0 : r0 + band, :, 1] = x, y
        return d

    @cached_property
    def source(self) -> Intrinsics:
        """The wide pinhole camera the RGB is rendered with (:func:`source_camera`)."""
        return source_camera(self.intr, self.coeffs)

    @cached_property
    def maps(self) -> tuple[np.ndarray, np.ndarray]:
        """cv2.remap's (H, W) float32 maps: for each image pixel, where its centre's
        ray lands in the source render, in OpenCV's integer-centre coordinates."""
        d, s = self.directions(self.intr.width, self.intr.height), self.source
        return ((s.fx * d[..., 0] + s.cx - 0.5).astype(np.float32), (s.fy * d[..., 1] + s.cy - 0.5).astype(np.float32))

    def remap(self, image: np.ndarray) -> np.ndarray:
        """The distorted image of a :attr:`source` render: bilinear (OpenCV
        interpolates at 1/32 pixel). Three 8-bit channels go through four: the
        same pixels, and OpenCV's four-channel remap is the faster one."""
        if image.ndim == 3 and image.shape[2] == 3 and image.dtype == np.uint8:
            rgba = cv2.remap(cv2.cvtColor(image, cv2.COLOR_RGB2RGBA), *self.maps, interpolation=cv2.INTER_LINEAR,
                             borderMode=cv2.BORDER_REPLICATE)
            return cv2.cvtColor(rgba, cv2.COLOR_RGBA2RGB)
        return cv2.remap(image, *self.maps, interpolation=cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)

    def remap_ids(self, ids: np.ndarray) -> np.ndarray:
        """The distorted image of a :attr:`source` id render: the source pixel each
        image pixel centre falls in (ids are never blended)."""
        return cv2.remap(ids, *self.maps, interpolation=cv2.INTER_NEAREST, borderMode=cv2.BORDER_REPLICATE)


def lens_of(cfg, intr: Intrinsics) -> Lens | None:
    """The Lens of a validated config's camera.distortion for image intrinsics ``intr``, or None (a pinhole)."""
    dist = cfg.camera.distortion
    return None if dist is None else Lens(intr, dist)
