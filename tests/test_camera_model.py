"""The RGB camera model on hand-made frames: blur from the motion field, noise
in electrons, haze by distance, vignetting and gamma, each against its formula."""

import numpy as np
import pytest

from mine_o3d.config.models import HazeConfig, SensorConfig
from mine_o3d.core.seeds import STREAM_CAMERA, frame_rng
from mine_o3d.core.types import Intrinsics
from mine_o3d.sensors import blur
from mine_o3d.sensors import camera as cm

INTR = Intrinsics.from_hfov(64, 48, 90.0)
SHAPE = (INTR.height, INTR.width)


def textured(seed: int = 0) -> np.ndarray:
    """(48, 64, 3) uint8 random blocks of 4×4 pixels: sharp edges everywhere."""
    blocks = np.random.default_rng(seed).integers(20, 235, (12, 16, 3), dtype=np.uint8)
    return np.repeat(np.repeat(blocks, 4, axis=0), 4, axis=1)


def fx_of(**sensor) -> cm.CameraFx:
    haze = sensor.pop("haze", {})
    return cm.CameraFx(SensorConfig(**sensor), HazeConfig(**haze), INTR)


def test_every_effect_off_returns_the_rendered_frame_itself():
    fx = fx_of()
    img = textured()
    assert not fx.on and fx.apply(img, np.full(SHAPE, 3.0, np.float32), None, frame_rng(0, 0, STREAM_CAMERA, 0)) is img


def test_motion_blur_is_zero_at_zero_velocity():
    fx = fx_of(exposure_s=0.02)  # blur only; gamma 0: the linear light back in 8 bits
    img = textured()
    still = cm.Motion(np.zeros(3), np.zeros(3))
    out = fx.apply(img, np.full(SHAPE, 2.0, np.float32), still, frame_rng(0, 0, STREAM_CAMERA, 0))
    assert out is not img and np.array_equal(out, img)


def test_motion_blur_grows_with_velocity():
    fx = fx_of(exposure_s=0.02)
    img, depth = textured(), np.full(SHAPE, 2.0, np.float32)
    change = []
    for speed in (0.1, 0.4, 1.6):
        moving = cm.Motion(np.array([speed, 0.0, 0.0]), np.array([0.0, 0.5 * speed, 0.0]))
        du, dv = cm.blur_streaks(depth, INTR, moving, 0.02)
        out = fx.apply(img, depth, moving, frame_rng(0, 0, STREAM_CAMERA, 0))
        change.append((float(np.abs(du).max()), float(np.abs(out.astype(int) - img).mean())))
    (s1, c1), (s2, c2), (s3, c3) = change
    assert s2 == pytest.approx(4 * s1, rel=1e-5) and s3 == pytest.approx(4 * s2, rel=1e-5)  # linear in velocity
    assert 0 < c1 < c2 < c3


def test_streaks_are_the_reprojection_of_each_point_over_the_exposure():
    """du, dv equal the pixel's scene point projected at the exposure's end minus at its start."""
    from scipy.spatial.transform import Rotation

    rng = np.random.default_rng(4)
    depth = rng.uniform(0.8, 12.0, SHAPE).astype(np.float32)
    depth[5, 7] = np.inf  # a miss moves with the rotation only
    motion = cm.Motion(np.array([0.3, -0.2, 1.4]), np.array([0.2, -0.35, 0.1]))
    T = 0.004
    du, dv = cm.blur_streaks(depth, INTR, motion, T)
    x, y = cm.normalised_coords(INTR)
    z = np.where(np.isfinite(depth), depth, 1e9).astype(np.float64)
    X = np.stack([x * z, y * z, z], -1)

    def seen(t):  # camera(0) → camera(t): X' = exp(−[Ω]t)(X − V t)
        rot = Rotation.from_rotvec(motion.angular_velocity * t).as_matrix()
        p = (X - motion.velocity * t) @ rot  # rows times rot = rot.T @ column
        return INTR.fx * p[..., 0] / p[..., 2], INTR.fy * p[..., 1] / p[..., 2]

    (u1, v1), (u0, v0) = seen(T / 2), seen(-T / 2)
    assert np.abs(du - (u1 - u0)).max() < 2e-3 * max(1.0, np.abs(du).max())
    assert np.abs(dv - (v1 - v0)).max() < 2e-3 * max(1.0, np.abs(dv).max())
    assert np.isfinite(du).all() and np.isfinite(dv).all()


def test_noise_mean_and_variance_match_the_model_on_a_flat_grey_frame():
    full_well, read = 4000.0, 12.0
    rng = np.random.default_rng(7)
    for level in (0.02, 0.2, 0.7):
        light = np.full((240, 320, 3), level, np.float32)
        out = cm.sensor_noise(light, full_well, read, rng)
        var = (level * full_well + read**2) / full_well**2  # shot (variance = electrons) + read, in full scale
        assert out.mean() == pytest.approx(level, rel=0.01)
        assert out.var() == pytest.approx(var, rel=0.05)
        assert np.array_equal(light, np.full_like(light, level))  # the input is left alone


def test_noise_through_the_camera_in_8_bits_and_dim_frames_are_noisier():
    full_well, read = 2000.0, 8.0
    fx = fx_of(full_well_e=full_well, read_noise_e=read)  # gamma 0: 8-bit linear out
    snr = []
    for grey in (10, 100):
        img = np.full((480, 640, 3), grey, np.uint8)
        out = cm.CameraFx(fx.sensor, fx.haze, Intrinsics.from_hfov(640, 480, 90.0)).apply(
            img, np.full((480, 640), 3.0, np.float32), None, frame_rng(1, 0, STREAM_CAMERA, grey)).astype(np.float64)
        level = grey / 255.0
        var = 255.0**2 * (level * full_well + read**2) / full_well**2 + 1.0 / 12.0  # + rounding to 8 bits
        assert out.mean() == pytest.approx(grey, rel=0.05)
        assert out.var() == pytest.approx(var, rel=0.05)
        snr.append(out.mean() / out.std())
    assert snr[0] < snr[1]  # fewer electrons, lower signal-to-noise ratio


def test_gaussian_draws_have_unit_variance_and_depend_on_the_stream_only():
    table = cm.normal_table()
    assert abs(float(table.astype(np.float64).mean())) < 1e-6
    assert float((table.astype(np.float64) ** 2).mean()) == pytest.approx(1.0, abs=1e-6)
    a = cm.gaussian(frame_rng(3, 0, STREAM_CAMERA, 5), (300, 300), table)
    assert abs(a.mean()) < 0.01 and a.var() == pytest.approx(1.0, rel=0.02)
    assert np.array_equal(a, cm.gaussian(frame_rng(3, 0, STREAM_CAMERA, 5), (300, 300), table))
    assert not np.array_equal(a, cm.gaussian(frame_rng(3, 0, STREAM_CAMERA, 6), (300, 300), table))


def test_haze_is_zero_at_zero_density_and_attenuates_as_exp_of_distance():
    img = np.full(SHAPE + (3,), 200, np.uint8)
    depth = np.tile(np.linspace(0.5, 40.0, INTR.width, dtype=np.float32), (INTR.height, 1))
    assert not fx_of(haze={"density_per_m": 0.0, "airlight": 0.5}).on
    sigma = 0.05
    out = fx_of(haze={"density_per_m": sigma}).apply(img, depth, None, frame_rng(0, 0, STREAM_CAMERA, 0))
    x, y = cm.normalised_coords(INTR)
    r = depth * np.sqrt(1 + x * x + y * y)  # the distance along each ray
    expect = 200.0 * np.exp(-sigma * r)
    assert np.abs(out[..., 0] - expect).max() <= 0.5 + 1e-3  # rounding to 8 bits only
    assert np.allclose(cm.transmittance(depth, cm.ray_lengths(INTR), sigma), np.exp(-sigma * r), rtol=1e-5)


def test_airlight_fills_a_miss_with_the_lamp_lit_dust():
    from mine_o3d.scene.lighting import CAP_LAMP_COLOR

    img = np.zeros(SHAPE + (3,), np.uint8)
    depth = np.full(SHAPE, np.inf, np.float32)
    out = fx_of(haze={"density_per_m": 0.1, "airlight": 0.4}).apply(img, depth, None, frame_rng(0, 0, STREAM_CAMERA, 0))
    centre = out[INTR.height // 2, INTR.width // 2].astype(float)
    assert np.allclose(centre, 255 * 0.4 * np.array(CAP_LAMP_COLOR), atol=0.6)  # inside the beam's inner cone
    assert out[0, 0].max() == 0  # a corner ray (56° off axis) is outside the 35° beam
    assert np.isfinite(out).all()


def test_vignetting_exposure_white_balance_and_gamma():
    img = np.full(SHAPE + (3,), 100, np.uint8)
    depth = np.full(SHAPE, 5.0, np.float32)
    out = fx_of(vignetting=1.0).apply(img, depth, None, frame_rng(0, 0, STREAM_CAMERA, 0)).astype(float)
    x, y = cm.normalised_coords(INTR)
    cos4 = (1.0 / (1.0 + x * x + y * y)) ** 2
    assert np.abs(out[..., 1] - 100 * cos4).max() <= 0.5 + 1e-3
    out = fx_of(ev=1.0, white_balance=[1.5, 1.0, 0.5]).apply(img, depth, None, frame_rng(0, 0, STREAM_CAMERA, 0))
    assert out[0, 0].tolist() == [255, 200, 100]  # 100 × 2 × gains, clipped at full scale
    out = fx_of(gamma=2.2).apply(img, depth, None, frame_rng(0, 0, STREAM_CAMERA, 0))
    assert out[0, 0, 0] == round(255 * (100 / 255) ** (1 / 2.2))


def test_every_effect_on_is_deterministic_finite_and_per_frame():
    fx = fx_of(exposure_s=0.01, ev=0.3, gain_db=6, white_balance=[1.1, 1.0, 0.9], vignetting=0.4,
               full_well_e=6000, read_noise_e=5, gamma=2.2, haze={"density_per_m": 0.05, "airlight": 0.2})
    img, depth = textured(), np.random.default_rng(2).uniform(0.5, 30, SHAPE).astype(np.float32)
    depth[:3] = np.inf
    motion = cm.Motion(np.array([0.1, 0.2, 1.2]), np.array([0.1, 0.3, 0.0]))
    a = fx.apply(img, depth, motion, frame_rng(5, 1, STREAM_CAMERA, 9))
    b = fx.apply(img, depth, motion, frame_rng(5, 1, STREAM_CAMERA, 9))
    c = fx.apply(img, depth, motion, frame_rng(5, 1, STREAM_CAMERA, 10))
    assert a.dtype == np.uint8 and a.shape == img.shape
    assert np.array_equal(a, b) and not np.array_equal(a, c)


def test_blur_is_the_mean_of_samples_along_each_streak():
    import cv2

    img = np.vstack([textured(3), textured(4), textured(5)])  # 144 rows: three bands
    h, w = img.shape[:2]
    du = np.full((h, w), 0.3, np.float32)
    dv = np.tile(np.linspace(-6.0, 0.5, h, dtype=np.float32)[:, None], (1, w))
    out = cm.motion_blur(img, du, dv)
    cols, rows = np.meshgrid(np.arange(w, dtype=np.float32), np.arange(h, dtype=np.float32))
    used = set()
    for r in (0, 47, 60, 100, 143):  # rows of different bands take different numbers of samples
        band = slice(r - r % blur.BLUR_BAND_ROWS, r - r % blur.BLUR_BAND_ROWS + blur.BLUR_BAND_ROWS)
        n = blur.blur_samples(float(np.hypot(du[band], dv[band]).max()))
        ref = np.mean([cv2.remap(img.astype(np.float32), cols - np.float32(a) * du, rows - np.float32(a) * dv,
                                 cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE).astype(np.float64)
                       for a in (np.arange(n) + 0.5) / n - 0.5], axis=0) / 255.0
        assert np.abs(out[r] - ref[r]).max() < 1e-6
        used.add(n)
    assert len(used) == 3


def test_degenerate_frames_and_extreme_settings_stay_finite():
    fx = fx_of(exposure_s=1.0, ev=10.0, gain_db=48, vignetting=1.0, full_well_e=1e-3, read_noise_e=1e4, gamma=5.0,
               haze={"density_per_m": 10.0, "airlight": 1.0})
    motion = cm.Motion(np.array([10.0, -10.0, 10.0]), np.array([20.0, -20.0, 20.0]))
    for img in (np.zeros(SHAPE + (3,), np.uint8), np.full(SHAPE + (3,), 255, np.uint8), textured()):
        for depth in (np.zeros(SHAPE, np.float32), np.full(SHAPE, np.inf, np.float32),
                      np.full(SHAPE, 1e-6, np.float32)):
            du, dv = cm.blur_streaks(depth, INTR, motion, 1.0)
            assert np.isfinite(du).all() and np.isfinite(dv).all()
            light = cm.motion_blur(img, du, dv)
            assert np.isfinite(light).all() and 0 <= light.min() and light.max() <= 1  # 12 samples however long
            out = fx.apply(img, depth, motion, frame_rng(0, 0, STREAM_CAMERA, 0))
            assert out.dtype == np.uint8 and out.shape == img.shape
    assert blur.blur_samples(0.0) == 1 and blur.blur_samples(0.01) == 2
    assert blur.blur_samples(1e9) == blur.MAX_BLUR_SAMPLES


def test_streaks_through_a_lens_are_the_reprojection_through_it():
    """With a lens's undistorted rays and Jacobian (radial k1 = 0.1 here), du, dv are the distorted image's."""
    from scipy.spatial.transform import Rotation

    k1 = 0.1
    xd, yd = cm.normalised_coords(INTR)  # each pixel centre's distorted normalised point
    x, y = xd.copy(), yd.copy()
    for _ in range(100):  # undistort: x = x_d / (1 + k1·r²), to convergence
        r2 = x * x + y * y
        x, y = xd / (1 + k1 * r2), yd / (1 + k1 * r2)
    r2 = x * x + y * y
    assert np.allclose(x * (1 + k1 * r2), xd, atol=1e-12) and np.allclose(y * (1 + k1 * r2), yd, atol=1e-12)
    jac = (1 + k1 * r2 + 2 * k1 * x * x, 2 * k1 * x * y, 2 * k1 * x * y, 1 + k1 * r2 + 2 * k1 * y * y)
    rays = np.stack([x, y, np.ones_like(x)], -1)
    depth = np.random.default_rng(8).uniform(1.0, 9.0, SHAPE).astype(np.float32)
    motion = cm.Motion(np.array([0.4, 0.1, 1.2]), np.array([0.1, -0.3, 0.2]))
    T = 0.004
    du, dv = cm.blur_streaks(depth, INTR, motion, T, cm.pixel_grid(INTR, rays, jac))
    X = rays * depth[..., None].astype(np.float64)

    def seen(t):
        p = (X - motion.velocity * t) @ Rotation.from_rotvec(motion.angular_velocity * t).as_matrix()
        px, py = p[..., 0] / p[..., 2], p[..., 1] / p[..., 2]
        radial = 1 + k1 * (px * px + py * py)
        return INTR.fx * px * radial, INTR.fy * py * radial

    (u1, v1), (u0, v0) = seen(T / 2), seen(-T / 2)
    assert np.abs(du - (u1 - u0)).max() < 2e-3 * np.abs(du).max()
    assert np.abs(dv - (v1 - v0)).max() < 2e-3 * np.abs(dv).max()
    pinhole = cm.blur_streaks(depth, INTR, motion, T)[0]
    assert np.abs(pinhole - (u1 - u0)).max() > 20 * np.abs(du - (u1 - u0)).max()  # the lens matters here


def test_pinhole_rays_given_as_a_lens_change_nothing():
    x, y = cm.normalised_coords(INTR)
    rays = np.stack([x, y, np.ones_like(x)], -1)
    ones, zeros = np.ones(SHAPE), np.zeros(SHAPE)
    sensor = SensorConfig(exposure_s=0.01, vignetting=0.5, full_well_e=5000, gamma=2.2)
    haze = HazeConfig(density_per_m=0.05, airlight=0.3)
    img, depth = textured(), np.random.default_rng(1).uniform(0.5, 30, SHAPE).astype(np.float32)
    motion = cm.Motion(np.array([0.1, 0.2, 1.2]), np.array([0.1, 0.3, 0.0]))
    a = cm.CameraFx(sensor, haze, INTR).apply(img, depth, motion, frame_rng(0, 0, STREAM_CAMERA, 1))
    b = cm.CameraFx(sensor, haze, INTR, rays=rays, jacobian=(ones, zeros, zeros, ones)).apply(
        img, depth, motion, frame_rng(0, 0, STREAM_CAMERA, 1))
    assert np.abs(a.astype(int) - b).max() <= 1  # float32 rounding of the identity lens at most


def test_a_camera_pickled_after_use_gives_the_same_frames():
    """Its second thread stays behind; the copy starts its own (a worker process gets cameras this way)."""
    import pickle

    fx = fx_of(exposure_s=0.01, full_well_e=5000, haze={"density_per_m": 0.05})
    img, depth = textured(), np.random.default_rng(2).uniform(0.5, 30, SHAPE).astype(np.float32)
    motion = cm.Motion(np.array([0.1, 0.2, 1.2]), np.array([0.1, 0.3, 0.0]))
    a = fx.apply(img, depth, motion, frame_rng(0, 0, STREAM_CAMERA, 3))
    copy = pickle.loads(pickle.dumps(fx))
    assert np.array_equal(copy.apply(img, depth, motion, frame_rng(0, 0, STREAM_CAMERA, 3)), a)


def test_black_seen_through_no_dust_stays_black_without_read_noise():
    """Haze at t = 1 (depth 0) may leave light a rounding below zero; the sensor reads it as no electrons."""
    fx = cm.CameraFx(SensorConfig(full_well_e=20000.0), HazeConfig(density_per_m=0.1, airlight=1.0), INTR,
                     vary_exposure=True)
    img, depth = np.zeros(SHAPE + (3,), np.uint8), np.zeros(SHAPE, np.float32)
    for ev in (0.0, 0.25, -1.3):
        out = fx.apply(img, depth, None, frame_rng(0, 0, STREAM_CAMERA, 0), ev_offset=ev)
        assert out.max() == 0


def test_pixels_do_not_depend_on_the_strips(monkeypatch):
    fx = fx_of(exposure_s=0.01, vignetting=0.4, full_well_e=5000, read_noise_e=3, white_balance=[1.1, 1.0, 0.9],
               gamma=2.2, haze={"density_per_m": 0.05, "airlight": 0.3})
    img, depth = textured(), np.random.default_rng(5).uniform(0.5, 30, SHAPE).astype(np.float32)
    motion = cm.Motion(np.array([0.1, 0.2, 1.2]), np.array([0.1, 0.3, 0.0]))
    outs = []
    for pixels in (1 << 30, 1 << 15, 97):  # one strip, the default, strips of less than a row
        monkeypatch.setattr(cm, "STRIP_PIXELS", pixels)
        outs.append(fx.apply(img, depth, motion, frame_rng(1, 0, STREAM_CAMERA, 4), ev_offset=0.3))
    assert all(np.array_equal(outs[0], o) for o in outs[1:])
