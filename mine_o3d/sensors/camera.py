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

import cv2
import numpy as np

from ..core.buffers import Buffers
from ..core.seeds import STREAM_CAMERA, frame_rng
from ..core.types import Intrinsics
from ..scene.lighting import CAP_LAMP_COLOR, CAP_LAMP_INNER_DEG, CAP_LAMP_OUTER_DEG
from .blur import (
    Motion,
    blur_streaks,
    exposed,
    motion_blur,
    normalised_coords,
    per_channel,
    pixel_grid,
)

STRIP_PIXELS = 1 << 15  # pixels per strip of the per-pixel steps (32768: 51 rows of 640, ~0.4 MB a float array)
_GAUSS_LEVELS = 1 << 16  # the noise draws 16 random bits per sample and maps them to a normal quantile


def strips(height: int, width: int) -> list[slice]:
    """Row ranges of about ``STRIP_PIXELS`` pixels: the per-pixel steps after
    the blur run strip by strip, so that their work arrays stay in the core's
    cache between steps (each step is one pass over them)."""
    rows = max(1, STRIP_PIXELS // max(1, width))
    return [slice(r, min(height, r + rows)) for r in range(0, height, rows)]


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
    cv2.min(out, per_channel(1.0), dst=out)  # electrons: at most the full well and never fewer than none
    cv2.max(out, per_channel(0.0), dst=out)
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
    cv2.min(v, per_channel(steps), dst=v)
    cv2.max(v, per_channel(0.0), dst=v)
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
            light = exposed(rgb, self._vignette, self._ev * k, buf("light", rgb.shape, np.float32))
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
    from ..dataset.annotate import upsample_nearest

    motion = None
    if walk.velocity is not None:
        motion = Motion.from_world(walk.world_from_camera[f], walk.velocity[f], walk.angular_velocity[f])
    depth = upsample_nearest(depth, fx.intr.width, fx.intr.height)
    return fx.apply(rgb, depth, motion, frame_rng(seed, variation, STREAM_CAMERA, f), ev_offset)
