"""Checks across keys, and the size budget: what a config will build is
sized before anything is built, so an impossible request fails in a line
instead of exhausting memory or disk."""

from __future__ import annotations

from types import MappingProxyType

import numpy as np

from ..core.errors import ConfigError
from .imu import imu_checks
from .models import Config

# Sweep rings per tunnel: 400k rings is 100 km at the default 0.25 m spacing.
MAX_SWEEP_RINGS = 400_000
# Tunnel triangles: ~20M triangles is ~1 GB of float64 vertices and indices in memory.
MAX_TUNNEL_TRIANGLES = 20_000_000
# Rays cast per frame: a 4096×4096 grid, i.e. ~1.3 GB of float32 ray buffers.
MAX_RAYS_PER_FRAME = 4096 * 4096
# Pixels a whole run writes (frames × variations × the larger of grid and image): 10^11 is ~200 GB of
# uint16 depth alone.
MAX_RUN_PIXELS = 10**11
# Object parts per scene variation (pipe sweep rings, flanges and brackets, ladder rungs, one per
# other object; clutter's rings and pieces), each tens of triangles: 10^6 parts is about the tunnel's
# triangle budget again.
MAX_OBJECT_PARTS = 1_000_000
# Triangles built over a whole run (variations × (tunnel + objects)), one scene build each: 10^9 is
# hours of building and, with outputs.meshes, ~50 GB of mesh files.
MAX_RUN_TRIANGLES = 10**9
# Triangles counted per object part in MAX_RUN_TRIANGLES (a 20-sided pipe ring is 40).
TRIANGLES_PER_PART = 40
# Rock surface triangles per metre of tunnel (tunnel.rock): 2 × ring points × rings per metre. 12,000 a metre is
# a 0.06 m mesh on a 5 × 4.5 m profile; culling keeps a frame's share of it to the stretches in view.
MAX_ROCK_TRIANGLES_PER_M = 12_000
# render.plan_lighting places the first lamp between 2 m and the maximum spacing.
MIN_LAMP_SPACING_MAX_M = 2.0


def config_error(path: str, key: str, msg: str) -> ConfigError:
    return ConfigError(f"{path}: {key}: {msg}")


def cross_checks(cfg: Config, path: str) -> None:
    """Every rule that relates two keys, or sizes what will be built; raises ConfigError."""
    _camera_checks(cfg, path)
    _profile_checks(cfg, path)
    _object_checks(cfg, path)
    _class_checks(cfg, path)
    _lighting_checks(cfg, path)
    _output_checks(cfg, path)
    _lidar_checks(cfg, path)
    imu_checks(cfg, path)
    _budget_checks(cfg, path)


def _lidar_channels(lc, path: str) -> None:
    """One source of channels, each well formed."""
    given = [k for k in ("preset", "elevations_deg", "vertical_fov_deg") if getattr(lc, k) is not None]
    if len(given) > 1:
        raise config_error(path, f"lidar.{given[1]}", f"give one of preset, elevations_deg or vertical_fov_deg, "
                                                      f"not {' and '.join(given)}; remove lidar.{given[1]}")
    if (lc.vertical_fov_deg is None) != (lc.channels is None):
        key = "channels" if lc.channels is None else "vertical_fov_deg"
        raise config_error(path, f"lidar.{key}", "vertical_fov_deg and channels go together: give both or neither")
    if lc.vertical_fov_deg is not None and not lc.vertical_fov_deg[0] < lc.vertical_fov_deg[1]:
        raise config_error(path, "lidar.vertical_fov_deg", f"must be [lowest, highest] elevation with lowest < "
                                                           f"highest; got {lc.vertical_fov_deg}")
    e = lc.elevations_deg
    if e is not None and any(b <= a for a, b in zip(e, e[1:])):
        raise config_error(path, "lidar.elevations_deg", f"must be strictly ascending (ring 0 is the lowest "
                                                         f"channel); got {e}")


def _lidar_extrinsic(lc, path: str) -> None:
    """camera_from_lidar is rigid: a rotation, last row [0, 0, 0, 1], within 10 m of the camera."""
    if lc.extrinsic is None:
        return
    m = np.array(lc.extrinsic, dtype=np.float64)
    r = m[:3, :3]
    if not np.array_equal(m[3], [0.0, 0.0, 0.0, 1.0]):
        raise config_error(path, "lidar.extrinsic", f"the last row must be [0, 0, 0, 1]; got {lc.extrinsic[3]}")
    if np.abs(r.T @ r - np.eye(3)).max() > 1e-6 or np.linalg.det(r) < 0:
        raise config_error(path, "lidar.extrinsic", "the upper-left 3×3 must be a rotation (orthonormal to 1e-6, "
                                                    "determinant +1): camera_from_lidar is a rigid transform")
    if np.linalg.norm(m[:3, 3]) > 10.0:
        raise config_error(path, "lidar.extrinsic", "the translation must be within 10 m of the camera (metres)")


def _lidar_checks(cfg: Config, path: str) -> None:
    if cfg.lidar is None:
        return
    from .lidar import sensor_of, sweep_count

    _lidar_channels(cfg.lidar, path)
    _lidar_extrinsic(cfg.lidar, path)
    lidar = sensor_of(cfg.lidar)
    if lidar.min_range_m >= lidar.max_range_m:
        raise config_error(path, "lidar.min_range_m", f"the nearest return ({lidar.min_range_m:g} m) must be below "
                                                      f"the farthest (max_range_m {lidar.max_range_m:g} m)")
    rays = lidar.channels * lidar.azimuths
    if rays > MAX_RAYS_PER_FRAME:
        raise config_error(path, "lidar.azimuth_step_deg",
                           f"{lidar.channels} channels × {lidar.azimuths} azimuths = {rays} rays per scan exceeds "
                           f"the limit of {MAX_RAYS_PER_FRAME}; raise azimuth_step_deg or use fewer channels")
    sweep, tr = cfg.lidar.motion_distortion, cfg.trajectory
    scans = sweep_count(lidar.rate_hz, tr.frames, tr.fps) if sweep else -(-tr.frames // cfg.lidar.every)
    if sweep and scans == 0:
        raise config_error(path, "lidar.rate_hz", f"a sweep at {lidar.rate_hz:g} Hz lasts {1 / lidar.rate_hz:g} s, "
                                                  f"longer than the walk ({(tr.frames - 1) / tr.fps:g} s: {tr.frames} "
                                                  f"frames at {tr.fps:g} fps): no scan fits; raise lidar.rate_hz or "
                                                  "trajectory.frames, or set lidar.motion_distortion: false")
    scans *= cfg.variations
    if scans * rays > MAX_RUN_PIXELS:
        key, fix = (("lidar.rate_hz", "lower lidar.rate_hz, raise azimuth_step_deg") if sweep else
                    ("lidar.every", "raise lidar.every or azimuth_step_deg"))
        raise config_error(path, key, f"{scans} scans × {rays} rays = {scans * rays:.3g} returns at most, over the "
                                      f"budget of {MAX_RUN_PIXELS:.0e}; {fix}, or lower trajectory.frames")


def _camera_checks(cfg: Config, path: str) -> None:
    cam = cfg.camera
    top = cam.max_depth_m * cam.depth_scale
    if cfg.outputs.depth and top > 65535:
        raise config_error(
            path,
            "camera.max_depth_m",
            f"max_depth_m × depth_scale = {top:g} does not fit a uint16 depth PNG (≤ 65535); "
            f"lower max_depth_m to ≤ {65535 / cam.depth_scale:g} or depth_scale",
        )
    if cfg.outputs.coverage and cam.supersample == 1:
        raise config_error(path, "outputs.coverage", "needs camera.supersample > 1 (with one ray per cell the "
                                                     "coverage is 0 or 1)")
    gx, gy = cfg.grid
    if gx * gy * cam.supersample**2 > MAX_RAYS_PER_FRAME:
        raise config_error(path, "camera.grid", f"{gx}×{gy} rays per frame exceeds the 4096×4096 limit")
    if cam.distortion is not None:
        _lens_checks(cfg, path)


def _lens_checks(cfg: Config, path: str) -> None:
    """camera.distortion can be inverted over the image (and, with RGB, rendered)."""
    from ..core.types import Intrinsics
    from ..sensors.lens import lens_problem, source_problem

    cam = cfg.camera
    intr = Intrinsics.from_hfov(cam.width, cam.height, cam.hfov_deg)
    problem = lens_problem(intr, cam.distortion) or (source_problem(intr, cam.distortion) if cfg.filament else None)
    if problem:
        raise config_error(path, "camera.distortion", f"{cam.distortion}: {problem}")


def _profile_checks(cfg: Config, path: str) -> None:
    prof = cfg.tunnel.profile
    if prof.shape == "arched":
        wh = prof.wall_height if prof.wall_height is not None else 0.65 * prof.height
        if wh >= prof.height:
            raise config_error(path, "tunnel.profile.wall_height", f"must be below height ({prof.height}); got {wh}")
        if prof.height - wh > prof.width / 2 + 1e-9:
            raise config_error(
                path,
                "tunnel.profile.wall_height",
                f"the arch rise (height − wall_height = {prof.height - wh:g}) exceeds half the width "
                f"({prof.width / 2:g}); raise wall_height to ≥ {prof.height - prof.width / 2:g}",
            )
    elif prof.wall_height is not None:
        raise config_error(path, "tunnel.profile.wall_height", "only applies to shape: arched; remove it")
    tr = cfg.trajectory
    if tr.eye_height >= prof.height:
        raise config_error(path, "trajectory.eye_height", f"must be below the tunnel height ({prof.height} m); got "
                                                          f"{tr.eye_height}")
    if abs(tr.lateral_offset) >= prof.width / 2:
        raise config_error(
            path, "trajectory.lateral_offset", f"must lie within the half-width ({prof.width / 2} m); got "
                                               f"{tr.lateral_offset}"
        )


def _object_checks(cfg: Config, path: str) -> None:
    if not any(o.cls == "pipe" and o.count > 0 for o in cfg.objects):
        for i, o in enumerate(cfg.objects):
            if o.cls == "valve" and o.count > 0:
                raise config_error(path, f"objects[{i}].class", "valves sit on pipes, but no pipe is configured; add "
                                                                "a pipe entry")


def _lighting_checks(cfg: Config, path: str) -> None:
    hi = cfg.lighting.lamp_spacing_m[1]
    if hi < MIN_LAMP_SPACING_MAX_M:
        raise config_error(path, "lighting.lamp_spacing_m",
                           f"maximum spacing {hi:g} m is below {MIN_LAMP_SPACING_MAX_M:g} m (the first lamp is drawn "
                           f"from [2, max]); raise it to ≥ {MIN_LAMP_SPACING_MAX_M:g}, e.g. [14, 26]")


def _output_checks(cfg: Config, path: str) -> None:
    out, cam = cfg.outputs, cfg.camera
    if cam.sensor.read_noise_e > 0 and cam.sensor.full_well_e == 0:
        raise config_error(path, "camera.sensor.read_noise_e", "needs camera.sensor.full_well_e > 0 (the electrons "
                                                               "at full scale the noise is measured against)")
    if out.bop and not (out.coco and out.amodal):
        raise config_error(path, "outputs.bop", "BOP's masks and boxes are the COCO annotations with their amodal "
                                                "masks: turn on outputs.coco and outputs.amodal")
    if out.bop and cam.distortion is not None:
        raise config_error(path, "outputs.bop", "BOP's cameras are pinholes (cam_K, no distortion): set "
                                                "camera.distortion to null, or turn outputs.bop off")
    if not out.coco:
        return
    if not (out.rgb or out.panoptic or out.labels or out.depth):
        raise config_error(path, "outputs.coco", "COCO images[*].file_name must name a file the run writes, but rgb, "
                                                 "panoptic, labels and depth are all off; turn one of them on")
    if not (out.rgb or out.panoptic) and cfg.grid != (cam.width, cam.height):
        gx, gy = cfg.grid
        raise config_error(path, "outputs.coco",
                           f"with rgb and panoptic off, images[*].file_name names the label or depth map, which is at "
                           f"camera.grid resolution ({gx}×{gy}) while the annotations are at {cam.width}×{cam.height}; "
                           "set camera.grid to null (image size) or turn on outputs.rgb or outputs.panoptic")


def object_parts(cfg: Config, length: float) -> float:
    """Upper bound of the parts (pipe rings, flanges, brackets, rungs, whole objects) one scene
    variation builds in a tunnel ``length`` metres long."""
    parts = 0.0
    ring = min(cfg.tunnel.sample_spacing, 0.5)  # placement.build_pipe sweeps at this spacing
    for o in cfg.objects:
        if o.cls == "pipe":
            run = min(o.size.length[1], length)
            per = run / ring + 2 * run / o.size.flange_spacing[0] + run / 3.0 + 4
        elif o.cls == "ladder":
            per = o.size.height[1] / o.size.rung_spacing[0] + 6
        else:
            per = 1.0
        parts += o.count * per
    return parts


# Parts of one clutter piece (mine_o3d/scene/clutter.py), as object_parts counts them: per metre of a run, its
# sweep rings every 0.5 m (two rails; up to four cables; a duct, whose 24-sided rings are 1.2 parts of 40
# triangles) and its sleepers every 0.7 m, hangers every 1.5 m or straps every 2 m; per piece, the rings and
# pieces at a run's ends, the wire pieces and bolts of a rock-bolt panel (at most 3 × 2 m), a grate's frame and bars.
CLUTTER_PARTS_PER_M = MappingProxyType({"rails": 2 / 0.5 + 1 / 0.7, "cables": 4 / 0.5 + 1 / 1.5,
                                        "duct": 1.2 / 0.5 + 1 / 2.0})
CLUTTER_PARTS_PER_PIECE = MappingProxyType({"rails": 6, "cables": 10, "duct": 4, "rock_bolts": 220, "grate": 45})


def clutter_parts(cfg: Config, length: float) -> float:
    """Upper bound of the parts one scene variation's clutter builds in a tunnel ``length`` metres long."""
    parts = 0.0
    for c in cfg.clutter:
        run = min(c.length[1], length) if c.kind in CLUTTER_PARTS_PER_M else 0.0
        parts += c.count * (CLUTTER_PARTS_PER_M.get(c.kind, 0.0) * run + CLUTTER_PARTS_PER_PIECE[c.kind])
    return parts


def profile_perimeter(cfg: Config) -> float:
    """Length of the profile's outline (floor, walls and the arch's polygon), metres."""
    prof = cfg.tunnel.profile
    w, h = prof.width, prof.height
    if prof.shape != "arched":
        return 2 * (w + h)
    wh = prof.wall_height if prof.wall_height is not None else 0.65 * h
    rise, half = h - wh, w / 2
    r = (half * half + rise * rise) / (2 * rise)
    zc = h - r
    a = np.arctan2(wh - zc, -half) - np.arctan2(wh - zc, half)
    chord = 2 * r * np.sin(abs(a) / (2 * prof.segments))
    return w + 2 * wh + prof.segments * chord


def rock_triangles_per_m(cfg: Config) -> float:
    """Triangles per metre of tunnel of the rock surface (mine_o3d.scene.rock): 2 × ring points × rings per
    metre, ring points ~ perimeter / spacing (+ one per profile corner), rings at most spacing apart."""
    t = cfg.tunnel
    points = profile_perimeter(cfg) / t.rock.spacing_m + t.profile.segments + 4
    per = np.ceil(t.sample_spacing / t.rock.spacing_m - 1e-9)
    return float(2 * points * per / t.sample_spacing)


def centreline_length(cfg: Config) -> float:
    """Length of the polyline through the control points, metres: a lower
    bound of the spline's length (the spline passes through every point)."""
    pts = np.asarray(cfg.tunnel.centreline, dtype=np.float64)
    return float(np.linalg.norm(np.diff(pts, axis=0), axis=1).sum())


def _budget_checks(cfg: Config, path: str) -> None:
    t = cfg.tunnel
    length = centreline_length(cfg)
    rings = length / t.sample_spacing
    if not rings <= MAX_SWEEP_RINGS:
        raise config_error(path, "tunnel.centreline",
                           f"{length:.4g} m of tunnel at sample_spacing {t.sample_spacing:g} m is {rings:.3g} sweep "
                           "rings, "
                           f"over the budget of {MAX_SWEEP_RINGS}; shorten the tunnel or raise tunnel.sample_spacing")
    triangles = 2 * rings * (t.profile.segments + 4)
    if t.rock.active:
        per_m = rock_triangles_per_m(cfg)
        if per_m > MAX_ROCK_TRIANGLES_PER_M:
            raise config_error(path, "tunnel.rock.spacing_m",
                               f"the rock surface would have {per_m:.0f} triangles per metre of tunnel, over the "
                               f"budget of {MAX_ROCK_TRIANGLES_PER_M}; raise spacing_m (now {t.rock.spacing_m:g} m)")
        triangles = per_m * length
    if triangles > MAX_TUNNEL_TRIANGLES:
        raise config_error(path, "tunnel.profile.segments",
                           f"the tunnel would have {triangles:.3g} triangles, over the budget of "
                           f"{MAX_TUNNEL_TRIANGLES}; "
                           "lower segments, shorten the tunnel or raise tunnel.sample_spacing")
    parts = object_parts(cfg, length)
    if parts > MAX_OBJECT_PARTS:
        raise config_error(path, "objects", f"the objects would have up to {parts:.3g} parts (pipe rings, flanges, "
                                            f"rungs) per variation, over the budget of {MAX_OBJECT_PARTS}; lower the "
                                            "counts, shorten size.length or raise the spacings")
    clutter = clutter_parts(cfg, length)
    if parts + clutter > MAX_OBJECT_PARTS:
        raise config_error(path, "clutter", f"the clutter would have up to {clutter:.3g} parts (rails and sleepers, "
                                            f"cables and hangers, duct rings, bolt panels, grates) per variation, the "
                                            f"objects {parts:.3g}: together over the budget of {MAX_OBJECT_PARTS}; "
                                            "lower the clutter counts or shorten their length")
    per_scene = triangles + TRIANGLES_PER_PART * (parts + clutter)
    if cfg.variations * per_scene > MAX_RUN_TRIANGLES:
        raise config_error(path, "variations", f"{cfg.variations} variations × {per_scene:.3g} triangles = "
                                               f"{cfg.variations * per_scene:.3g} triangles to build, over the budget "
                                               f"of {MAX_RUN_TRIANGLES:.0e}; lower variations or shorten the tunnel")
    _pixel_budget(cfg, path)


def _pixel_budget(cfg: Config, path: str) -> None:
    gx, gy = cfg.grid
    cam = cfg.camera
    per_frame = max(gx * gy, cam.width * cam.height)
    pixels = cfg.trajectory.frames * cfg.variations * per_frame
    if pixels > MAX_RUN_PIXELS:
        w, h = (gx, gy) if gx * gy >= cam.width * cam.height else (cam.width, cam.height)
        raise config_error(path, "trajectory.frames",
                           f"{cfg.trajectory.frames} frames × {cfg.variations} variations × {w}×{h} pixels = "
                           f"{pixels:.3g} pixels, "
                           f"over the budget of {MAX_RUN_PIXELS:.0e}; lower frames, variations or the image size")


def _class_checks(cfg: Config, path: str) -> None:
    """Added classes have new, unique names; every entry's class is built in or added."""
    from ..core.classes import BY_NAME, CLUTTER

    added: dict[str, int] = {}
    for i, c in enumerate(cfg.classes):
        if c.name in BY_NAME or c.name == CLUTTER:
            raise config_error(path, f"classes[{i}].name", f"{c.name!r} is a built-in class; choose another name")
        if c.name in added:
            raise config_error(path, f"classes[{i}].name", f"{c.name!r} is already classes[{added[c.name]}]")
        added[c.name] = i
    listed = builtin_listed(cfg)
    for i, entry in enumerate(cfg.objects):
        if entry.is_builtin and entry.cls not in listed:
            raise config_error(path, f"objects[{i}].class", f"{entry.cls!r} is not among builtin_classes "
                                                            f"({', '.join(listed) or 'none'}); add it there")
        if not entry.is_builtin and entry.cls not in added:
            known = ", ".join(list(BY_NAME)[:6] + list(added))
            raise config_error(path, f"objects[{i}].class", f"unknown class {entry.cls!r}; use one of {known} or add "
                                                            "it under classes:")


def builtin_listed(cfg) -> tuple[str, ...]:
    """The built-in equipment classes a config's dataset lists (``builtin_classes``), in registry order."""
    from ..core.classes import THING_NAMES

    b = cfg.builtin_classes
    return THING_NAMES if b == "all" else () if b == "none" else tuple(n for n in THING_NAMES if n in b)
