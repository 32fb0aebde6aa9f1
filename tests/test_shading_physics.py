"""The ray-shaded RGB (render.engine: raycast, mine_o3d/sensors/raytrace.py) against Filament's standard material
model, written here from "Physically Based Rendering in Filament" in numpy (float64): Lambert diffuse, the GGX
distribution, Smith-GGX correlated visibility, Schlick's Fresnel, the punctual lights' smooth distance window and
the spot profile, in the photometric units raytrace.py takes from Open3D's Filament (a point lamp of intensity I
gives I/4π cd, the cap lamp, a spot, I/π cd; a linear pixel is luminance · FILAMENT_EXPOSURE). Each scene is a few
flat quads and boxes in front of a camera looking along world +x, with the rock's relief off; the expected
image comes from the model's own ray-plane intersections, shadow tests and 8-bit rounding, not from the
renderer's kernels. Cases: a point lamp on a white wall, the inverse square law and the window at three
distances, glossy and metal highlights, a grazing reflection, the cap lamp's beam, the ambient term, a box's
shadow, extreme inputs, and lights closer than Filament's 1 cm floor on d².

Tolerance: 1 code. The model's 255 · value and the renderer's byte agree to within ±0.5 (float32 rays, hits and
kernels move a value by a few thousandths of a code here), so the one code allows only for 8-bit rounding of a
value near a half, never for a physics difference."""

from __future__ import annotations

import copy
import dataclasses
import functools

import numpy as np
import pytest

from mine_o3d import build_variation
from mine_o3d.config import parse_config
from mine_o3d.core.types import Mesh, SceneObject
from mine_o3d.scene.lighting import Light, Lighting
from mine_o3d.scene.materials import Look
from mine_o3d.scene.primitives import box
from mine_o3d.sensors.raycast import Labeller
from mine_o3d.sensors.raytrace import (
    AMBIENT_PER_UNIT,
    CAP_BEAM,
    CAP_RADIUS_M,
    FILAMENT_EXPOSURE,
    LAMP_HOUSING_M,
    LAMP_RADIUS_M,
    RayRenderer,
)

from .helpers import ROTATION_LOOKING_ALONG_X, TINY

WIDTH, HEIGHT = 80, 60  # hfov 90°: 40 px per unit of tan, the corners 51° off the axis
WALL_ID, BOX_ID = 2, 4
WHITE = (255, 255, 255)
AXIS_X = np.array([1.0, 0.0, 0.0])


# ------------------------------------------------------------------ the rig: TINY's variation with our objects
@pytest.fixture(scope="module")
def rig():
    data = copy.deepcopy(TINY)
    data["camera"].update(width=WIDTH, height=HEIGHT, grid=None)
    data["outputs"] = {"rgb": True, "coco": False, "panoptic": False, "meshes": False}
    data["render"] = {"relief": 0.0, "engine": "raycast"}
    cfg = parse_config(data, "<test>")
    var = build_variation(cfg)
    return cfg, var


@dataclasses.dataclass(frozen=True)
class Quad:
    """A flat rectangle: centre (camera-relative world metres), two orthogonal unit axes, half sizes."""

    centre: tuple
    a: tuple
    b: tuple
    half: tuple = (100.0, 100.0)

    @property
    def normal(self) -> np.ndarray:
        n = np.cross(self.a, self.b)
        return n / np.linalg.norm(n)

    def mesh(self, origin) -> Mesh:
        c, a, b = (np.asarray(x, np.float64) for x in (self.centre, self.a, self.b))
        ha, hb = self.half
        v = [c - ha * a - hb * b, c + ha * a - hb * b, c + ha * a + hb * b, c - ha * a + hb * b]
        return Mesh(np.asarray(v) + origin, np.array([[0, 1, 2], [0, 2, 3]], np.int64))


def wall_at(x: float) -> Quad:
    """A wall across the view at distance x, facing the camera (its plane x = const)."""
    return Quad((x, 0.0, 0.0), (0.0, 1.0, 0.0), (0.0, 0.0, 1.0))


def look(srgb=WHITE, roughness=1.0, metallic=0.0) -> Look:
    return Look(np.full((4, 4, 3), srgb, np.uint8), roughness, metallic)


def lighting(origin, lamps=(), cap=0.0, cap_color=(1.0, 1.0, 1.0), ambient=0.0) -> Lighting:
    """lamps: (camera-relative position, colour, intensity) of each point lamp."""
    return Lighting(cap_lamp_intensity=cap, cap_lamp_color=cap_color, ambient=ambient,
                    lamps=tuple(Light("point", np.asarray(p, np.float64) + origin, tuple(c), float(i))
                                for p, c, i in lamps))


def camera_pose(origin) -> np.ndarray:
    """world_from_camera of the camera at ``origin`` looking along world +x (image right = world −y, down = −z)."""
    pose = np.eye(4)
    pose[:3, :3] = ROTATION_LOOKING_ALONG_X
    pose[:3, 3] = origin
    return pose


def render(rig, objects, looks, light) -> np.ndarray:
    """The renderer's (H, W, 3) uint8 image of ``objects`` ((id, class, Quad or Mesh) in camera-relative metres)."""
    cfg, var = rig
    origin = var.scene.local_origin
    objs = tuple(SceneObject(i, cls, f"{cls}{i}", g.mesh(origin) if isinstance(g, Quad) else
                             Mesh(g.vertices + origin, g.triangles, g.uvs)) for i, cls, g in objects)
    scene = dataclasses.replace(var.scene, objects=objs)
    lab = Labeller(scene, var.intrinsics, cfg.grid, max_range=cfg.camera.max_depth_m, keep_hits=True)
    rr = RayRenderer(cfg, scene, 0, lab, var.intrinsics, lighting=light, looks=looks)
    pose = camera_pose(origin)
    lab.cast(pose)
    img = rr.render(pose)
    assert img.dtype == np.uint8 and img.shape == (HEIGHT, WIDTH, 3)
    return img


# ------------------------------------------------------------------ the model (Filament's documentation)
def pixel_rays(rig) -> np.ndarray:
    """(H, W, 3) world directions through the pixel centres (u + ½, v + ½) with camera z = 1 (t = z-depth)."""
    intr = rig[1].intrinsics
    u, v = np.meshgrid(np.arange(intr.width) + 0.5, np.arange(intr.height) + 0.5)
    cam = np.stack([(u - intr.cx) / intr.fx, (v - intr.cy) / intr.fy, np.ones_like(u)], -1)
    return cam @ ROTATION_LOOKING_ALONG_X.T


def hit_plane(rays: np.ndarray, quad: Quad) -> tuple[np.ndarray, np.ndarray]:
    """(z-depth, point) of each ray from the camera (at 0) on the quad's plane; inf where it misses."""
    n, c = quad.normal, np.asarray(quad.centre, np.float64)
    with np.errstate(divide="ignore", invalid="ignore"):
        t = (c @ n) / (rays @ n)
    p = rays * t[..., None]
    rel = p - c
    inside = (np.abs(rel @ np.asarray(quad.a)) <= quad.half[0]) & (np.abs(rel @ np.asarray(quad.b)) <= quad.half[1])
    t = np.where((t > 0) & inside, t, np.inf)
    return t, p


def srgb_to_linear(code) -> np.ndarray:
    c = np.asarray(code, np.float64) / 255.0  # IEC 61966-2-1
    return np.where(c <= 0.04045, c / 12.92, ((c + 0.055) / 1.055) ** 2.4)


def dot(a, b):
    return np.sum(a * b, axis=-1)


def unit(a):
    return a / np.linalg.norm(a, axis=-1, keepdims=True)


def d_ggx(noh, a):
    """Walter et al.'s GGX normal distribution (Filament: D_GGX)."""
    a2 = a * a
    f = noh * noh * (a2 - 1.0) + 1.0
    return a2 / (np.pi * f * f)


def v_smith_ggx_correlated(nov, nol, a):
    """Heitz's height-correlated Smith visibility, G / (4 n·l n·v) (Filament: V_SmithGGXCorrelated)."""
    a2 = a * a
    ggx_v = nol * np.sqrt(nov * nov * (1.0 - a2) + a2)
    ggx_l = nov * np.sqrt(nol * nol * (1.0 - a2) + a2)
    return 0.5 / (ggx_v + ggx_l)


def f_schlick(voh, f0):
    return f0 + (1.0 - f0) * (1.0 - voh) ** 5  # f90 = 1


def brdf(n, v, ldir, lk: Look) -> np.ndarray:
    """(..., 3) Filament's standard model: (1 − metallic) · base / π + D · V · F."""
    base = srgb_to_linear(lk.albedo[0, 0])
    m = lk.metallic
    # α = roughness², clamped as shading.py clamps it (α ≥ 0.002, about Filament's own floor of perceptual
    # roughness 0.045: α ≥ 0.045² ≈ 0.002)
    a = max(lk.roughness**2, 0.002)
    h = unit(v + ldir)
    nov = np.maximum(dot(n, v), 1e-4)  # Filament's clampNoV (MIN_N_DOT_V)
    nol = np.clip(dot(n, ldir), 0.0, 1.0)
    noh = np.clip(dot(n, h), 0.0, 1.0)
    voh = np.clip(dot(v, h), 0.0, 1.0)
    f0 = 0.04 * (1.0 - m) + base * m  # reflectance 0.5: 0.16 · 0.5² = 0.04
    spec = (d_ggx(noh, a) * v_smith_ggx_correlated(nov, nol, a))[..., None] * f_schlick(voh[..., None], f0)
    return (1.0 - m) * base / np.pi + spec


def distance_window(d2, radius):
    """Filament's smooth window of a punctual light of falloff radius ``radius``: (1 − (d²/r²)²)², ≥ 0."""
    return np.clip(1.0 - (d2 / radius**2) ** 2, 0.0, None) ** 2


def spot_profile(cos_t):
    """The cap lamp's beam, CAP_BEAM: Σ weight · (Filament's spot attenuation), that being
    saturate((cos θ − cos outer) / (cos inner − cos outer))²."""
    out = np.zeros_like(cos_t)
    for outer, inner, weight in CAP_BEAM:
        co, ci = np.cos(np.radians(outer)), np.cos(np.radians(inner))
        out += weight * np.clip((cos_t - co) / (ci - co), 0.0, 1.0) ** 2
    return out


def punctual(p, n, lk, light_pos, candela, radius, spot_dir=None):
    """(..., 3) linear light of a punctual source at ``light_pos`` (candela (3,)) on points p with normals n,
    seen from the camera at 0: BRDF · illuminance, illuminance = I · window / d² · n·l (Filament clamps d² at
    1e-4); ``spot_dir``: the source is the cap lamp's spot."""
    lv = np.asarray(light_pos, np.float64) - p
    d2 = dot(lv, lv)
    ldir = lv / np.sqrt(d2)[..., None]
    v = unit(-p)
    att = distance_window(d2, radius) / np.maximum(d2, 1e-4)
    if spot_dir is not None:
        att = att * spot_profile(dot(-ldir, np.asarray(spot_dir, np.float64)))
    e = att * np.clip(dot(n, ldir), 0.0, None)
    return brdf(n, v, ldir, lk) * (e[..., None] * np.asarray(candela, np.float64))


def lamp_light(p, n, lk, pos, color, intensity):
    """A tunnel lamp (Filament point light, I / 4π cd) in linear pixel units."""
    cd = np.asarray(color, np.float64) * intensity / (4 * np.pi) * FILAMENT_EXPOSURE
    return punctual(p, n, lk, pos, cd, LAMP_RADIUS_M)


def cap_light(p, n, lk, color, intensity):
    """The cap lamp: a spot (I / π cd) at the camera along the optical axis (world +x here)."""
    cd = np.asarray(color, np.float64) * intensity / np.pi * FILAMENT_EXPOSURE
    return punctual(p, n, lk, np.zeros(3), cd, CAP_RADIUS_M, spot_dir=AXIS_X)


@functools.lru_cache(maxsize=None)
def _lobe_table(roughness: float, f0: tuple) -> tuple[np.ndarray, np.ndarray]:
    """(n·v grid, (41, 3) E at each) for a lobe of ``roughness`` and F0 ``f0`` (see lobe_share)."""
    a = max(roughness**2, 0.002)
    k = 480
    theta = (np.arange(k) + 0.5) * (np.pi / 2) / k
    phi = (np.arange(2 * k) + 0.5) * (2 * np.pi) / (2 * k)
    th, ph = np.meshgrid(theta, phi, indexing="ij")
    ldir = np.stack([np.sin(th) * np.cos(ph), np.sin(th) * np.sin(ph), np.cos(th)], -1)
    d_omega = np.sin(th) * (np.pi / 2 / k) * (2 * np.pi / (2 * k))
    grid = np.linspace(1e-4, 1.0, 41)
    table = []
    for c in grid:
        v = np.array([np.sqrt(1.0 - c * c), 0.0, c])
        h = unit(ldir + v)
        nol, noh, voh = ldir[..., 2], np.clip(h[..., 2], 0, 1), np.clip(dot(h, v), 0, 1)
        w = d_ggx(noh, a) * v_smith_ggx_correlated(c, nol, a) * nol * d_omega
        table.append([float((w * f_schlick(voh, f)).sum()) for f in f0])
    return grid, np.asarray(table)


def lobe_share(nov, lk: Look) -> np.ndarray:
    """(..., 3) E: the share of light that is the same from every side which the specular lobe reflects towards
    a viewer at n·v = ``nov``, ∫ D · V · F · n·l over the hemisphere of light directions (a midpoint rule on a
    fine grid of polar angles and azimuths, tabled over n·v and interpolated)."""
    base, m = srgb_to_linear(lk.albedo[0, 0]), lk.metallic
    grid, table = _lobe_table(float(lk.roughness), tuple(float(f) for f in 0.04 * (1.0 - m) + base * m))
    x = np.clip(np.asarray(nov, np.float64), 1e-4, 1.0)
    return np.stack([np.interp(x, grid, table[:, ch]) for ch in range(3)], -1)


def ambient_response(p, n, lk: Look, ambient: float) -> np.ndarray:
    """(..., 3) ambient light alone: ambient × AMBIENT_PER_UNIT (a white rough wall's pixel per unit, measured on
    Filament) × Filament's split of light from every side between its lobes: the specular lobe reflects E
    (lobe_share) and the diffuse albedo (1 − metallic) · base the rest, (1 − E)."""
    base, m = srgb_to_linear(lk.albedo[0, 0]), lk.metallic
    nov = np.maximum(dot(n, unit(-p)), 1e-4)
    e = lobe_share(nov, lk)
    return ambient * np.asarray(AMBIENT_PER_UNIT) * ((1 - m) * base * (1 - e) + e)


def facing(quad: Quad, p) -> np.ndarray:
    """The quad's normal turned towards the camera (at 0), broadcast over the points p."""
    n = quad.normal
    return np.broadcast_to(n if np.dot(n, -np.asarray(quad.centre)) > 0 else -n, p.shape)


def to8(x) -> np.ndarray:
    """8-bit linear light: round(255 · x) clamped to [0, 255]."""
    return np.clip(np.rint(255.0 * x), 0, 255)


def assert_close(got, want, mask=None, tol=1):
    """|got − want| ≤ tol codes wherever ``mask`` ((H, W) per pixel or (H, W, 3) per channel; default:
    everywhere)."""
    diff = np.abs(got.astype(np.int64) - want.astype(np.int64))
    if mask is not None:
        diff = np.where(mask if mask.ndim == 3 else mask[..., None], diff, 0)
    worst = np.unravel_index(np.argmax(diff), diff.shape)
    assert diff.max() <= tol, f"pixel {worst[:2]}: got {got[worst[:2]]}, model {want[worst[:2]]}"


# ------------------------------------------------------------------ the tests
def test_a_point_lamp_on_a_white_wall(rig):
    """A white Lambertian wall (roughness 1, metallic 0) 4 m ahead, one warm lamp 1 m in front of it and off
    the axis, no cap lamp, no ambient: every pixel is the model's (diffuse + the rough specular lobe, 1/d²,
    n·l from head-on to grazing) within 1 code, the 8-bit rounding (float32 rays and hits move a value by
    far less than a code)."""
    origin = rig[1].scene.local_origin
    wall, lk = wall_at(4.0), look()
    lamp = ((3.0, 1.0, 0.6), (1.0, 0.85, 0.6), 2.8e6)
    got = render(rig, [(WALL_ID, "wall", wall)], {WALL_ID: lk}, lighting(origin, [lamp]))
    t, p = hit_plane(pixel_rays(rig), wall)
    assert np.isfinite(t).all()
    want = to8(lamp_light(p, facing(wall, p), lk, *lamp))
    assert want.max() > 200 and want.min() < 10 and not (want == 255).any()  # a wide range, nothing saturated
    assert_close(got, want)


def test_inverse_square_and_the_window(rig):
    """A lamp at the camera and a white wall at 3, 10 and 18 m, the lamp's intensity scaled by d² / window(d)
    (d the wall's distance): the centre pixels are the same at every distance, every pixel is the model's
    within 1 code, and the pixels farther than LAMP_RADIUS_M (the far wall's corners) get no light at all."""
    origin = rig[1].scene.local_origin
    lk, rays = look(), pixel_rays(rig)
    centres = []
    for d in (3.0, 10.0, 18.0):
        intensity = 2.4e6 * d**2 / distance_window(d**2, LAMP_RADIUS_M)
        lamp = ((0.0, 0.0, 0.0), (1.0, 1.0, 1.0), intensity)
        wall = wall_at(d)
        got = render(rig, [(WALL_ID, "wall", wall)], {WALL_ID: lk}, lighting(origin, [lamp]))
        _, p = hit_plane(rays, wall)
        want = to8(lamp_light(p, facing(wall, p), lk, *lamp))
        assert_close(got, want)
        centres.append(got[HEIGHT // 2 - 1: HEIGHT // 2 + 1, WIDTH // 2 - 1: WIDTH // 2 + 1].astype(int))
        beyond = np.linalg.norm(p, axis=-1) >= LAMP_RADIUS_M
        assert (got[beyond] == 0).all()
        if d == 18.0:
            assert beyond.sum() > 100
    assert 150 < centres[0].min() and not (centres[0] == 255).any()
    for c in centres[1:]:
        assert np.abs(c - centres[0]).max() <= 1


@pytest.mark.parametrize("srgb, roughness, metallic, intensity", [
    ((240, 170, 80), 0.3, 1.0, 5.0e5),
    ((200, 200, 200), 0.3, 0.0, 6.0e6),
    ((120, 200, 240), 0.45, 0.5, 3.0e6),
], ids=["gold-metal", "glossy-dielectric", "half-metal"])
def test_glossy_and_metal_highlights(rig, srgb, roughness, metallic, intensity):
    """A lamp 2 m in front of a glossy wall whose mirror image falls in the view: the highlight's pixels (GGX
    lobe, correlated visibility, Schlick's Fresnel with F0 = 0.04 (1 − metallic) + base · metallic, no
    diffuse for a metal) are the model's within 1 code where neither saturates."""
    origin = rig[1].scene.local_origin
    wall, lk = wall_at(4.0), look(srgb, roughness, metallic)
    lamp = ((2.0, 0.5, 0.3), (1.0, 1.0, 1.0), intensity)
    got = render(rig, [(WALL_ID, "wall", wall)], {WALL_ID: lk}, lighting(origin, [lamp]))
    _, p = hit_plane(pixel_rays(rig), wall)
    lin = lamp_light(p, facing(wall, p), lk, *lamp)
    want = to8(lin)
    ok = lin < 254.5 / 255  # per channel: not saturated
    assert ok.all(-1).mean() > 0.98 and want[ok].max() > 180  # a bright highlight, nearly all unsaturated
    peak = np.unravel_index(np.argmax(lin.max(-1)), lin.shape[:2])
    mirror = np.array([4.0, 0.5 * 4 / 6, 0.3 * 4 / 6])  # where the lamp's mirror image (x = 6) is seen
    assert np.linalg.norm(p[peak] - mirror) < 0.15
    assert_close(got, want, ok)
    assert (got[~ok] >= 254).all()


def test_a_grazing_reflection_rises_with_fresnel(rig):
    """A glossy dielectric floor 30 cm below the camera and a lamp 20 m ahead, 50 cm up: its reflection is seen
    about 3° below the horizon, where l·h is near 0 and Schlick's Fresnel lifts F from 0.04 towards 1, and where
    the correlated visibility is far from its head-on value. Every pixel that sees the floor within the view
    range is the model's within 1 code; the rest is black."""
    origin = rig[1].scene.local_origin
    floor = Quad((55.0, 0.0, -0.3), (1.0, 0.0, 0.0), (0.0, 1.0, 0.0), (56.0, 60.0))
    lk = look((150, 150, 150), 0.3, 0.0)
    lamp = ((20.0, 0.0, 0.5), (1.0, 1.0, 1.0), 1.5e8)
    got = render(rig, [(WALL_ID, "floor", floor)], {WALL_ID: lk}, lighting(origin, [lamp]))
    t, p = hit_plane(pixel_rays(rig), floor)
    max_range = rig[0].camera.max_depth_m
    seen = t <= max_range
    p = np.where(seen[..., None], p, 1.0)
    lin = np.where(seen[..., None], lamp_light(p, facing(floor, p), lk, *lamp), 0.0)
    sure = np.abs(t - max_range) > 0.5  # a hit right at the view range may go either way
    want = to8(lin)
    ok = (lin < 254.5 / 255) & sure[..., None]
    peak = np.unravel_index(np.argmax(lin.max(-1)), lin.shape[:2])
    assert seen.sum() > 1000 and want[ok].max() > 150 and abs(np.degrees(np.arctan2(-p[peak][2], p[peak][0])) - 3) < 1
    assert_close(got, want, ok)
    assert (got[~ok & sure[..., None]] >= 254).all()


@pytest.mark.parametrize("distance", [3.0, 22.0])
def test_the_cap_lamp_beam(rig, distance):
    """The cap lamp alone on a white wall facing the camera: every pixel is the beam profile (CAP_BEAM: a hot
    spot to 19°/24° and a spill to 24°/40°) × the BRDF (lamp at the eye: n·l = n·v) × window(CAP_RADIUS_M) / d²,
    within 1 code; beyond 40° off the axis the wall is black. Pixels in both ramps of the beam are in the
    comparison."""
    origin = rig[1].scene.local_origin
    wall, lk = wall_at(distance), look()
    color = (1.0, 0.9, 0.8)
    intensity = 5.0e6 * (distance / 3.0) ** 2 / distance_window(distance**2, CAP_RADIUS_M)
    got = render(rig, [(WALL_ID, "wall", wall)], {WALL_ID: lk}, lighting(origin, cap=intensity, cap_color=color))
    rays = pixel_rays(rig)
    _, p = hit_plane(rays, wall)
    want = to8(cap_light(p, facing(wall, p), lk, color, intensity))
    assert want.max() > 200 and not (want == 255).any()
    angle = np.degrees(np.arccos(rays[..., 0] / np.linalg.norm(rays, axis=-1)))
    for lo, hi in ((19.5, 23.5), (24.5, 39.5)):  # inside each ramp
        assert ((angle > lo) & (angle < hi)).sum() > 40
    assert_close(got, want)
    outside = angle > max(o for o, _, _ in CAP_BEAM)
    assert outside.sum() > 500 and (got[outside] == 0).all()


def test_the_ambient_term(rig):
    """Ambient light alone, the same from every side: ambient × AMBIENT_PER_UNIT per channel times the share
    each lobe returns (ambient_response: E by the specular lobe, from the grazing rise of a wall seen at 51° to
    a metal's near-mirror reflection; (1 − E) of the diffuse albedo), on a white rough wall and on a tilted
    coloured metal panel in front of it, within 1 code."""
    origin = rig[1].scene.local_origin
    amb = 3.0e4
    wall, panel = wall_at(8.0), Quad((3.0, -0.5, 0.0), tuple(unit(np.array([1.0, 1.0, 0.0]))), (0.0, 0.0, 1.0),
                                     (0.6, 0.8))
    looks = {WALL_ID: look(), BOX_ID: look((230, 120, 60), 0.4, 1.0)}
    got = render(rig, [(WALL_ID, "wall", wall), (BOX_ID, "pipe", panel)], looks, lighting(origin, ambient=amb))
    rays = pixel_rays(rig)
    t_wall, p_wall = hit_plane(rays, wall)
    t_panel, p_panel = hit_plane(rays, panel)
    on_panel = t_panel < t_wall
    edge = _grow(on_panel, 1) & _grow(~on_panel, 1)  # a pixel on the panel's outline may go either way: left out
    for mask, lk, quad, p in ((~on_panel & ~edge, looks[WALL_ID], wall, p_wall),
                              (on_panel & ~edge, looks[BOX_ID], panel, p_panel)):
        assert mask.sum() > 100
        p = np.where(mask[..., None], p, 1.0)
        assert_close(got, to8(ambient_response(p, facing(quad, p), lk, amb)), mask)
    assert 50 < got[~on_panel & ~edge].min()
    metal = got[on_panel & ~edge].astype(float).mean(0)
    assert metal[0] > 2 * metal[2]  # the metal's ambient is its own colour (F0 = base)


def _in_box(o, d, lo, hi, t_max):
    """Whether the segments o + s·d, 0 ≤ s ≤ t_max, meet the axis-aligned box [lo, hi] (slab test)."""
    with np.errstate(divide="ignore", invalid="ignore"):
        t1, t2 = (lo - o) / d, (hi - o) / d
    near = np.nanmax(np.minimum(t1, t2), axis=-1)
    far = np.nanmin(np.maximum(t1, t2), axis=-1)
    return (near <= far) & (far >= 0) & (near <= t_max)


def _grow(mask, k):
    out = mask.copy()
    for dr in range(-k, k + 1):
        for dc in range(-k, k + 1):
            shifted = np.zeros_like(mask)
            r0, r1 = max(dr, 0), mask.shape[0] + min(dr, 0)
            c0, c1 = max(dc, 0), mask.shape[1] + min(dc, 0)
            shifted[r0:r1, c0:c1] = mask[r0 - dr:r1 - dr, c0 - dc:c1 - dc]
            out |= shifted
    return out


@pytest.mark.parametrize("cap, ambient", [(0.0, 0.0), (1.5e6, 2.0e4)], ids=["lamp-only", "with-cap-and-ambient"])
def test_a_box_casts_a_shadow(rig, cap, ambient):
    """A 40 cm box between a lamp and a white wall: the wall pixels whose segment to the lamp (ending
    LAMP_HOUSING_M short of it) passes through the box, 2 pixels or more inside the shadow's outline, get
    none of the lamp's light (only the cap lamp's and the ambient's); those 2 pixels or more outside it get
    the model's full value, within 1 code. Pixels that see the box are left out."""
    origin = rig[1].scene.local_origin
    wall, lk = wall_at(4.0), look()
    centre, half = np.array([2.5, 0.9, 0.2]), np.array([0.2, 0.2, 0.2])
    lamp = ((1.0, 1.5, 0.5), (1.0, 1.0, 1.0), 2.0e7)
    objects = [(WALL_ID, "wall", wall), (BOX_ID, "pipe", box(tuple(half), tuple(centre)))]
    looks = {WALL_ID: lk, BOX_ID: look((128, 128, 128))}
    color = (1.0, 1.0, 1.0)
    got = render(rig, objects, looks, lighting(origin, [lamp], cap=cap, cap_color=color, ambient=ambient))
    rays = pixel_rays(rig)
    t, p = hit_plane(rays, wall)
    lo, hi = centre - half, centre + half
    sees_box = _in_box(np.zeros(3), rays, lo, hi, t)
    to_lamp = np.asarray(lamp[0]) - p
    length = np.linalg.norm(to_lamp, axis=-1)
    shadow = _in_box(p, to_lamp / length[..., None], lo, hi, length - LAMP_HOUSING_M)
    n = facing(wall, p)
    other = cap_light(p, n, lk, color, cap) + ambient_response(p, n, lk, ambient)
    lit = other + lamp_light(p, n, lk, *lamp)
    keep = ~_grow(sees_box, 2)
    inside, outside = ~_grow(~shadow, 2) & keep, ~_grow(shadow, 2) & keep
    assert inside.sum() > 30 and outside.sum() > 2000
    assert (to8(lit)[inside] - to8(other)[inside]).min() > 60  # a leak would show
    assert_close(got, to8(other), inside)
    assert_close(got, to8(lit), outside)


def _black_metal(rig):
    origin = rig[1].scene.local_origin
    wall = wall_at(3.0)
    light = lighting(origin, [((2.0, 0.3, 0.2), (1, 1, 1), 1e7)], cap=5e6, ambient=3e4)
    return wall, look((0, 0, 0), 0.5, 1.0), light


def _mirror(rig):
    origin = rig[1].scene.local_origin
    # the lamp's mirror image (6, −0.075, −0.075) is seen through the centre of pixel (40, 30): the peak there
    # (D = 1 / (π α²) with the clamped α) saturates, and the pixels next to it are the lobe's skirt, 5 to 10 codes
    # above the diffuse light only because α is not 0
    light = lighting(origin, [((2.0, -0.075, -0.075), (1, 1, 1), 1e7)])
    return wall_at(4.0), look(WHITE, 0.0, 0.0), light


def _one_cm(rig):
    origin = rig[1].scene.local_origin
    light = lighting(origin, [((-0.5, 0.2, 0.1), (1, 1, 1), 3e5)], cap=20.0, ambient=1e4)
    return wall_at(0.01), look(), light


def _grazing(rig):
    origin = rig[1].scene.local_origin
    tilt = np.radians(1.0)  # the axis meets the wall 89° from its normal
    wall = Quad((5.0, 0.0, 0.0), (np.cos(tilt), -np.sin(tilt), 0.0), (0.0, 0.0, 1.0), (150.0, 50.0))
    light = lighting(origin, [((8.0, 0.5, 0.5), (1, 1, 1), 3e6)], cap=5e6, ambient=1e4)
    return wall, look((180, 180, 180), 0.6, 0.0), light


def _lamp_on_the_wall(rig):
    origin = rig[1].scene.local_origin
    light = lighting(origin, [((4.0 - 1e-3, 0.2, 0.1), (1, 1, 1), 5e5)])
    return wall_at(4.0), look(), light


def _out_of_range(rig):
    origin = rig[1].scene.local_origin
    far = rig[0].camera.max_depth_m + 10.0
    light = lighting(origin, [((far - 1.0, 0.0, 0.0), (1, 1, 1), 1e9)], cap=1e9, ambient=1e5)
    return wall_at(far), look(), light


EXTREMES = {"black-metal": _black_metal, "roughness-0": _mirror, "wall-1cm-away": _one_cm, "grazing-89deg": _grazing,
            "lamp-touching-the-wall": _lamp_on_the_wall, "beyond-max-range": _out_of_range}


@pytest.mark.parametrize("case", list(EXTREMES))
def test_extreme_inputs(rig, case):
    """Inputs at the edges of the model (roughness 0, clamped to α = 0.002; a black metal; a wall 1 cm
    away; a wall seen at 89°; a lamp 1 mm off the wall; a wall beyond camera.max_depth_m): uint8 output, black
    where the ray misses (or hits beyond the view range), and elsewhere the model's value within 1 code (a
    NaN would come out black, so only the model tells it from a dark pixel)."""
    wall, lk, light = EXTREMES[case](rig)
    got = render(rig, [(WALL_ID, "wall", wall)], {WALL_ID: lk}, light)
    t, p = hit_plane(pixel_rays(rig), wall)
    max_range = rig[0].camera.max_depth_m
    seen = t <= max_range
    p = np.where(seen[..., None], p, 1.0)
    n = facing(wall, p)
    lin = ambient_response(p, n, lk, light.ambient)
    lin = lin + cap_light(p, n, lk, light.cap_lamp_color, light.cap_lamp_intensity)
    for lamp in light.lamps:
        lin = lin + lamp_light(p, n, lk, lamp.position - rig[1].scene.local_origin, lamp.color, lamp.intensity)
    assert np.isfinite(lin[seen]).all()
    want = np.where(seen[..., None], to8(lin), 0)
    sure = np.abs(t - max_range) > 0.5  # a hit right at the view range may go either way
    assert (got[~seen & sure] == 0).all()
    assert_close(got, want, sure)
    if case == "beyond-max-range":
        assert not seen.any()
    elif case == "black-metal":  # no diffuse, F0 = 0: only Schlick's rise towards grazing reflects
        assert want.max() <= 3
    else:
        assert seen.sum() > 100 and want.max() > 100


@pytest.mark.parametrize("case", ["lamp-2mm-off-the-wall", "wall-5mm-from-the-cap-lamp"])
def test_a_light_closer_than_a_centimetre(rig, case):
    """Filament's distance attenuation divides by max(d², 1e-4) ("a punctual light occupies a volume of 1 cm"):
    a lamp 2 mm in front of the wall point a pixel's ray hits, or a wall 5 mm from the cap lamp, lights that
    pixel as a light 1 cm away would, not 25 or 4 times brighter; every pixel is the model's within 1 code."""
    origin = rig[1].scene.local_origin
    if case == "lamp-2mm-off-the-wall":  # pixel (40, 30)'s ray meets the wall at (4, −0.05, −0.05)
        wall, light = wall_at(4.0), lighting(origin, [((4.0 - 2e-3, -0.05, -0.05), (1, 1, 1), 120.0)])
    else:
        wall, light = wall_at(5e-3), lighting(origin, cap=25.0)
    lk = look()
    got = render(rig, [(WALL_ID, "wall", wall)], {WALL_ID: lk}, light)
    _, p = hit_plane(pixel_rays(rig), wall)
    n = facing(wall, p)
    lin = cap_light(p, n, lk, light.cap_lamp_color, light.cap_lamp_intensity)
    for lamp in light.lamps:
        lin = lin + lamp_light(p, n, lk, lamp.position - origin, lamp.color, lamp.intensity)
    want = to8(lin)
    assert 50 < want.max() < 255
    assert_close(got, want)
