"""A camera, not a pinhole: what a real camera makes of the rendered light.

The renderer writes linear light (Filament with post-processing off: no tone
mapping, no transfer curve; a vertex colour of 0.5 comes out as 128), so a
pixel / 255 is the light reaching the sensor. Per frame, in this order:

1. **motion blur**: the image is the mean of the scene over the exposure
   ``[t − T/2, t + T/2]`` while the camera moves at its linear velocity ``V``
   and angular velocity ``Ω`` (camera frame). A static point at camera-frame
   ``Z·(x, y, 1)`` moves in the image at the motion field
   ``ẋ = (x·V_z − V_x)/Z − Ω_y + Ω_z·y + Ω_x·x·y − Ω_y·x²``,
   ``ẏ = (y·V_z − V_y)/Z + Ω_x − Ω_z·x + Ω_x·y² − Ω_y·x·y``
   (translation parallax ∝ 1/Z from the exact depth, rotation independent of
   it), and the blurred pixel averages N samples of the sharp image along that
   flow (``cv2.remap``, bilinear; N from the longest streak in the pixel's band
   of rows, samples at most a pixel apart up to ``MAX_BLUR_SAMPLES``). The
   velocity is the walk's at the frame time, held over the exposure.
   The sharp image is the pose at mid-exposure, which is also the pose the
   labels are cast from: the labels are the frame's pose at its time, and a
   blurred edge straddles them symmetrically;
2. **haze**: ``L · e^{−σ r} + A(θ) · (1 − e^{−σ r})`` with ``r`` the distance
   along the ray (z-depth × ray length; a miss is infinitely far), ``A`` the
   airlight of dust lit by the cap lamp: the lamp's colour, ``haze.airlight``
   at the beam's centre falling to 0 outside its cone as the renderer's spot
   does (``θ`` the angle from the optical axis). Applied to the blurred image
   with the mid-exposure depth (blur and haze commute except within a streak
   of a depth edge);
3. **exposure and vignetting**: × 2^ev × (1 − v·(1 − cos⁴θ));
4. **sensor noise**, in electrons: ``e = L · full_well_e``; photon shot noise
   of variance ``e`` (Gaussian with variance = mean: Poisson's mean and
   variance, Poisson's shape from a few tens of electrons up) plus Gaussian
   read noise of ``read_noise_e`` rms, clipped to [0, full well]; a dim pixel
   has fewer electrons and so a lower signal-to-noise ratio;
5. **gain, white balance, gamma**: × 10^(gain_db/20) × [r, g, b], clipped to
   full scale, encoded ``light^(1/gamma)`` (16-bit linear steps) and
   quantised to 8 bits.

JPEG quality is a file format (``outputs.jpeg_quality``: the frame is written
as a .jpg). Every random draw comes from the frame's own stream
(:func:`frame_rng`), so a frame's pixels do not depend on which process made it
or on what was made before. Only the RGB changes: the label maps are the
raycast of the frame's pose.

Cost (bench/camera_fx.py): every step is a few OpenCV passes over the frame;
the exposure, vignetting and the blur's mean share one pass, the frame's normal
draws and the haze's transmittance are made on a second thread while the first
blurs, and the steps after the blur run strip by strip (:func:`strips`) so
that their work arrays stay in cache. Each pixel's value is the same whatever
the strips or threads.
"""

from __future__ import annotations

import os
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass

import cv2
import numpy as np

from .scene.lighting import CAP_LAMP_COLOR, CAP_LAMP_INNER_DEG, CAP_LAMP_OUTER_DEG
from .types import Intrinsics

STREAM_CAMERA = 7  # SeedSequence(seed, spawn_key=(variation, STREAM_CAMERA, frame)): the sensor noise of one frame
MAX_BLUR_SAMPLES = 12  # samples along the longest streak, one per pixel of it up to this many (12 px)
BLUR_BAND_ROWS = 48  # the number of samples is chosen per band of this many rows
STRIP_PIXELS = 1 << 15  # pixels per strip of the per-pixel steps (32768: 51 rows of 640, ~0.4 MB a float array)
_GAUSS_LEVELS = 1 << 16  # the noise draws 16 random bits per sample and maps them to a normal quantile


def frame_rng(seed: int, variation: int, frame: int) -> np.random.Generator:
    """The camera's random stream for one frame (changing the walk's length never changes a frame's noise):
    SFC64 (cheaper raw words than PCG64's), seeded by the frame's SeedSequence."""
    return np.random.Generator(np.random.SFC64(np.random.SeedSequence(seed, spawn_key=(variation, STREAM_CAMERA,
                                                                                        frame))))


def _all(v: float) -> tuple[float, float, float, float]:
    """A scalar for every channel: OpenCV reads a bare number as (v, 0, 0, 0) in min and max."""
    return (float(v),) * 4


class Buffers:
    """Work arrays kept from frame to frame, by name and shape: a fresh
    640×480×3 float32 array costs its page faults on every frame."""

    def __init__(self):
        self._arrays: dict[tuple, np.ndarray] = {}

    def __call__(self, name: str, shape: tuple[int, ...], dtype) -> np.ndarray:
        key = (name, tuple(shape), np.dtype(dtype).str)
        a = self._arrays.get(key)
        if a is None:
            a = self._arrays[key] = np.empty(shape, dtype)
        return a


def strips(height: int, width: int) -> list[slice]:
    """Row ranges of about ``STRIP_PIXELS`` pixels: the per-pixel steps after
    the blur run strip by strip, so that their work arrays stay in the core's
    cache between steps (each step is one pass over them)."""
    rows = max(1, STRIP_PIXELS // max(1, width))
    return [slice(r, min(height, r + rows)) for r in range(0, height, rows)]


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
    one there (OpenCV's model: mine_o3d/lens.py)."""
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
        return _exposed(image, gain, scale, light)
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
            cv2.multiply(acc[band], _all(c), dst=acc[band])
        else:
            cv2.multiply(acc[band], gain[band], dst=acc[band], scale=c)
    return cv2.cvtColor(acc, cv2.COLOR_RGBA2RGB, dst=light)


def _exposed(image: np.ndarray, gain: np.ndarray | None, scale: float, out: np.ndarray) -> np.ndarray:
    """``out`` = uint8 ``image`` / 255 × ``scale`` (× ``gain``, per pixel and channel), in one pass."""
    if gain is None:  # (cv2.multiply by a scalar into another type takes a slow path)
        return cv2.addWeighted(image, scale / 255.0, image, 0.0, 0.0, dst=out, dtype=cv2.CV_32F)
    if gain.shape != image.shape:
        gain = np.ascontiguousarray(gain[..., :image.shape[-1]])
    return cv2.multiply(image, gain, dst=out, scale=scale / 255.0, dtype=cv2.CV_32F)


def beam_profile(intr: Intrinsics, rays: np.ndarray | None = None) -> np.ndarray:
    """(H, W) float32 0–1: the cap lamp's beam along each pixel's ray (1 inside
    the inner cone, 0 outside the outer one, the spot's smooth fall-off between)."""
    x, y = normalised_coords(intr, rays)
    cos_t = 1.0 / np.sqrt(1.0 + x * x + y * y)
    c_in, c_out = np.cos(np.radians(CAP_LAMP_INNER_DEG)), np.cos(np.radians(CAP_LAMP_OUTER_DEG))
    t = np.clip((cos_t - c_out) / (c_in - c_out), 0.0, 1.0)
    return (t * t).astype(np.float32)


def ray_lengths(intr: Intrinsics, rays: np.ndarray | None = None) -> np.ndarray:
    """(H, W) float32 length of each pixel's ray with camera z = 1: range = z-depth × this."""
    x, y = normalised_coords(intr, rays)
    return np.sqrt(1.0 + x * x + y * y).astype(np.float32)


def transmittance(depth: np.ndarray, lengths: np.ndarray, density_per_m: float,
                  out: np.ndarray | None = None) -> np.ndarray:
    """(H, W) float32 e^{−σ r}, r = depth × ray length (an inf depth, a miss: 0)."""
    r = cv2.multiply(np.asarray(depth, dtype=np.float32), lengths, dst=out, scale=-density_per_m)
    return cv2.exp(r, dst=r)


def vignette(intr: Intrinsics, strength: float, rays: np.ndarray | None = None) -> np.ndarray:
    """(H, W) float32 1 − strength·(1 − cos⁴θ), θ each pixel ray's angle from the optical axis."""
    x, y = normalised_coords(intr, rays)
    cos2 = 1.0 / (1.0 + x * x + y * y)
    return (1.0 - strength * (1.0 - cos2 * cos2)).astype(np.float32)


def normal_table() -> np.ndarray:
    """(65536,) float32 normal quantiles of the midpoints of 65536 equal steps
    of probability, rescaled to variance 1 exactly (tails cut at 4.3σ)."""
    from scipy.special import ndtri

    q = ndtri((np.arange(_GAUSS_LEVELS) + 0.5) / _GAUSS_LEVELS)
    return (q / np.sqrt(np.mean(q * q))).astype(np.float32)


def random16(rng: np.random.Generator, shape: tuple[int, ...]) -> np.ndarray:
    """uint16 random draws of ``shape``: the generator's raw 64-bit words, four draws a word."""
    n = int(np.prod(shape))
    words = rng.bit_generator.random_raw(-(-n // 4)).astype("<u8", copy=False)
    return words.view("<u2")[:n].reshape(shape)


def gaussian(rng: np.random.Generator, shape: tuple[int, ...], table: np.ndarray,
             out: np.ndarray | None = None) -> np.ndarray:
    """float32 standard normal draws of ``shape``: 16 random bits each
    (:func:`random16`) mapped through :func:`normal_table`: several times
    faster than numpy's normals, mean 0, variance 1."""
    return cv2.LUT(random16(rng, shape), table, dst=out)


def sensor_noise(light: np.ndarray, full_well_e: float, read_noise_e: float, rng: np.random.Generator | None,
                 table: np.ndarray | None = None, buf: Buffers | None = None,
                 normal: np.ndarray | None = None) -> np.ndarray:
    """(H, W, C) float32 light (0–1 of full scale) as read out: ``e = light ·
    full_well_e`` electrons (light clipped to the full well) with shot noise
    (variance e) and read noise (``read_noise_e`` rms), back in units of full
    scale (negative values are left to the quantiser). The standard normal
    draws are ``normal`` (light's shape) when given, else :func:`gaussian`'s
    from ``rng`` through ``table`` (a :func:`normal_table`, made here when
    None). With ``buf``, ``light`` is overwritten with the result."""
    out = light if buf is not None else light.copy()
    buf = Buffers() if buf is None else buf
    cv2.min(out, _all(1.0), dst=out)  # electrons: at most the full well and never fewer than none
    cv2.max(out, _all(0.0), dst=out)
    # in units of full scale: variance light/full_well + (read_noise/full_well)²
    std = cv2.addWeighted(out, 1.0 / full_well_e, out, 0.0, (read_noise_e / full_well_e) ** 2,
                          dst=buf("std", out.shape, np.float32))
    cv2.sqrt(std, dst=std)
    if normal is None:
        normal = gaussian(rng, out.shape, normal_table() if table is None else table,
                          buf("normal", out.shape, np.float32))
    cv2.multiply(std, normal, dst=std)
    return cv2.add(out, std, dst=out)


def dust_haze(light: np.ndarray, t3: np.ndarray, airlight: np.ndarray, k: float = 1.0) -> np.ndarray:
    """``light`` (H, W, 3) float32, exposed, seen through dust, in place:
    ``A·k + (light − A·k)·t`` with ``t3`` the :func:`transmittance` along each
    pixel's ray in three channels and ``A`` the exposed ``airlight`` (H, W, 3)
    times this frame's stops ``k``."""
    cv2.scaleAdd(airlight, -k, light, dst=light)
    cv2.multiply(light, t3, dst=light)
    return cv2.scaleAdd(airlight, k, light, dst=light)


def encode_table(gamma: float) -> np.ndarray:
    """(65536,) uint8: 16-bit linear steps → light^(1/gamma) (gamma 0 = linear) in 8 bits, rounded."""
    ramp = np.arange(_GAUSS_LEVELS, dtype=np.float64) / (_GAUSS_LEVELS - 1)
    return np.rint(255.0 * (ramp if gamma == 0 else ramp ** (1.0 / gamma))).astype(np.uint8)


def encode(light: np.ndarray, gains, table: np.ndarray, buf: Buffers | None = None,
           out: np.ndarray | None = None) -> np.ndarray:
    """(H, W, 3) uint8 of linear ``light`` (H, W, 3) × per-channel ``gains``
    (3,), clipped to [0, 1] and quantised to 16-bit linear steps (the read-out),
    then through ``table`` (:func:`encode_table`: the gamma, 8 bits); into
    ``out`` when given."""
    buf = Buffers() if buf is None else buf
    steps = float(_GAUSS_LEVELS - 1)
    m = np.zeros((3, 4), np.float32)
    m[:, 3] = 0.5  # light × gain × steps + 0.5 per channel, in one pass
    m[[0, 1, 2], [0, 1, 2]] = [float(g) * steps for g in gains]
    v = cv2.transform(light, m, dst=buf("code", light.shape, np.float32))
    cv2.min(v, _all(steps), dst=v)
    cv2.max(v, _all(0.0), dst=v)
    idx = buf("index", light.shape, np.uint16)
    np.copyto(idx, v, casting="unsafe")  # truncated after + 0.5: rounded
    return cv2.LUT(idx, table, dst=out)


class CameraFx:
    """The camera of ``camera.sensor`` and ``camera.haze`` at one image size:
    what does not change per frame is made once; :meth:`apply` per frame.
    Through a lens, ``rays`` and ``jacobian`` as :func:`pixel_grid` takes them:
    the pixels' rays then set the haze's distances, the vignetting and the beam,
    and the streaks go through the lens."""

    def __init__(self, sensor, haze, intr: Intrinsics, lamp_color=None, rays=None, jacobian=None,
                 vary_exposure: bool = False):
        self.sensor, self.haze, self.intr = sensor, haze, intr
        s = sensor
        self.on = bool(s.exposure_s > 0 or s.ev != 0 or s.gain_db != 0 or s.white_balance is not None
                       or s.vignetting > 0 or s.full_well_e > 0 or s.gamma != 0 or haze.density_per_m > 0
                       or vary_exposure)
        if not self.on:
            return
        self._buf, self._aside = Buffers(), Buffers()  # this thread's work arrays, and the second thread's
        self._pool, self._pool_pid = None, None
        self.grid = pixel_grid(intr, rays, jacobian) if s.exposure_s > 0 else None
        # light × 2^ev × the vignetting before the sensor, in the pass that reads the rendered image
        self._ev = 2.0**s.ev
        v = vignette(intr, s.vignetting, rays) if s.vignetting > 0 else None
        self._vignette = None if v is None else cv2.merge((v, v, v, v) if s.exposure_s > 0 else (v, v, v))
        if haze.density_per_m > 0:
            colour = lamp_color if lamp_color is not None else CAP_LAMP_COLOR
            air = haze.airlight * beam_profile(intr, rays) * np.float32(self._ev)
            if v is not None:
                air *= v  # the airlight is exposed like the light behind it
            self._lengths = ray_lengths(intr, rays)
            self._airlight = cv2.merge(tuple((air * c).astype(np.float32) for c in colour))
        self._normal = normal_table() if s.full_well_e > 0 else None
        wb = s.white_balance if s.white_balance is not None else (1.0, 1.0, 1.0)
        self._gains = tuple(10.0 ** (s.gain_db / 20.0) * float(g) for g in wb)
        self._encode = encode_table(s.gamma)

    def __getstate__(self) -> dict:
        """Pickled (sent to another process) without its thread and work arrays: the other process makes its own."""
        return dict(self.__dict__, _pool=None, _pool_pid=None, _buf=Buffers(), _aside=Buffers())

    def _helper(self) -> ThreadPoolExecutor:
        """The second thread, this process's own (a forked child makes its own: threads do not survive a fork)."""
        if self._pool_pid != os.getpid():
            self._pool, self._pool_pid = ThreadPoolExecutor(1, thread_name_prefix="camera-fx"), os.getpid()
        return self._pool

    def _through(self, depth: np.ndarray) -> np.ndarray:
        """(H, W, 3) the haze's transmittance of ``depth`` (the second thread's buffers)."""
        h, w = depth.shape
        t = transmittance(depth, self._lengths, self.haze.density_per_m, self._aside("t", (h, w), np.float32))
        return cv2.merge((t, t, t), dst=self._aside("t3", (h, w, 3), np.float32))

    def _normals(self, rng: np.random.Generator, shape: tuple[int, ...]) -> np.ndarray:
        """Standard normal draws of ``shape`` from the frame's stream (the second thread's buffer)."""
        return cv2.LUT(random16(rng, shape), self._normal, dst=self._aside("normal", shape, np.float32))

    def apply(self, rgb: np.ndarray, depth: np.ndarray, motion: Motion | None,
              rng: np.random.Generator, ev_offset: float = 0.0) -> np.ndarray:
        """(H, W, 3) uint8 frame this camera makes of ``rgb`` (H, W, 3) uint8
        linear light; ``depth`` (H, W) z-depth in metres (inf = a miss),
        ``motion`` the camera's at the frame time (None = still), ``rng`` the
        frame's (:func:`frame_rng`); ``ev_offset`` stops more (or less) light
        this frame, light and airlight alike (randomise.exposure_ev). Returns
        ``rgb`` itself when every effect is off."""
        if not self.on:
            return rgb
        s, hz, buf = self.sensor, self.haze, self._buf
        k = 2.0**ev_offset  # this frame's stops, on the light and the airlight alike
        noise = s.full_well_e > 0
        haze = hz.density_per_m > 0
        # made on a second thread while this one blurs: the frame's normal draws and the haze's transmittance
        draws = self._helper().submit(self._normals, rng, rgb.shape) if noise else None
        through = self._helper().submit(self._through, depth) if haze else None
        if s.exposure_s > 0 and motion is not None:
            du, dv = blur_streaks(depth, self.intr, motion, s.exposure_s, self.grid, buf)
            light = motion_blur(rgb, du, dv, self.grid, buf, self._vignette, self._ev * k)
        else:
            light = _exposed(rgb, self._vignette, self._ev * k, buf("light", rgb.shape, np.float32))
        normals = draws.result() if noise else None
        t3 = through.result() if haze else None
        out = np.empty(rgb.shape, np.uint8)
        for rows in strips(*rgb.shape[:2]):
            part = light[rows]
            if haze:
                dust_haze(part, t3[rows], self._airlight[rows], k)
            if noise:
                sensor_noise(part, s.full_well_e, s.read_noise_e, None, buf=buf, normal=normals[rows])
            encode(part, self._gains, self._encode, buf, out[rows])
        return out


def camera_frame(fx: CameraFx, rgb: np.ndarray, depth: np.ndarray, walk, f: int, seed: int,
                 variation: int, ev_offset: float = 0.0) -> np.ndarray:
    """Frame ``f`` of ``walk`` (a trajectory.Trajectory) as camera ``fx`` makes
    it of the rendered ``rgb``, with the raycast ``depth`` (grid size, taken per
    image pixel from the cell holding its centre), the walk's velocities at the
    frame time (if it has them) and the frame's random stream."""
    from .annotate import upsample_nearest

    motion = None
    if walk.velocity is not None:
        motion = Motion.from_world(walk.world_from_camera[f], walk.velocity[f], walk.angular_velocity[f])
    depth = upsample_nearest(depth, fx.intr.width, fx.intr.height)
    return fx.apply(rgb, depth, motion, frame_rng(seed, variation, f), ev_offset)
