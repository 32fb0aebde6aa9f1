"""RGB from the rays (``render.engine: raycast``): every pixel is shaded from the raycaster's own hit for
it, so its colour comes from the very triangle its label does, through the lens the labels use, with no
OpenGL, in any number of processes.

Where the label grid is the image (``camera.grid`` null, no supersampling) the label cast's hits are
shaded as they are; otherwise one ray per image pixel centre (through the lens, when there is one) is
cast into the same raycasting scene. The shading (mine_o3d/sensors/shading.py) follows the Filament
path's lights and units, so that a config looks alike in both engines: the lighting plan of
mine_o3d/scene/lighting.py (cap lamp, tunnel lamps, ambient) and the looks of mine_o3d/scene/materials.py,
in Filament's photometric units through the exposure Open3D gives Filament's camera (measured:
``FILAMENT_EXPOSURE``, ``AMBIENT_PER_UNIT``). What it adds: shadow rays towards the tunnel lamps, the
fine relief of the rock (mine_o3d/sensors/textures.py) and a cap lamp with a hot centre and a steep edge.
The image is 8-bit linear light, as the Filament path's; the camera model (mine_o3d/sensors/camera.py)
makes the frame of it.
"""

from __future__ import annotations

import numpy as np
import open3d as o3d

from ..core.buffers import Buffers
from ..core.geometry import vertex_normals
from ..core.jit import thread_map, use_threads
from ..core.o3d_convert import projected_uvs
from ..core.seeds import STREAM_SHADING, rng_for
from ..core.types import Intrinsics, Scene
from ..scene.lighting import Lighting, scene_appearance
from ..scene.materials import STUFF, Look
from . import shading
from .raycast import Labeller, grid_directions, raw_hits
from .rays import pose_rays
from .textures import RELIEF_TILE_M, dfg_table, linear_albedo, relief, srgb_table, texture_set

# Filament's camera as Open3D sets it up: a linear pixel is BRDF · illuminance (lux) · FILAMENT_EXPOSURE,
# a point light of intensity I (Open3D's units) gives I / 4π candela, a spot light I / π (measured on a
# white wall with Open3D 0.19: 2·10⁷ at 5 m → 68/255; `python bench/rgb.py calibrate` measures it again)
FILAMENT_EXPOSURE = 1.316e-5
# linear pixel of a white Lambertian surface per unit of indirect light: the average over directions of
# Open3D's default IBL (measured on six walls; the IBL is a sky, brighter from +y, a direction that means
# nothing underground: the ambient here is the same from every side; `python bench/rgb.py calibrate`)
AMBIENT_PER_UNIT = (9.40e-6, 9.85e-6, 1.013e-5)
LAMP_RADIUS_M = 25.0  # the tunnel lamps' reach (Filament's falloff window), as the Filament path sets it
LAMP_HOUSING_M = 0.2  # a shadow ray ends this far short of its lamp: what the lamp is mounted on casts none
CAP_RADIUS_M = 40.0  # the cap lamp's
# a lamp gets no shadow ray where its light is below MIN_LIGHT or REL_LIGHT × the cap lamp's there (then it
# lights the pixel as if unoccluded: a shadow that faint does not show)
MIN_LIGHT = 0.5 / 255
REL_LIGHT = 0.04
EDGE_DEPTH_STEP = 0.05  # anti-aliasing: neighbours whose z-depths differ by more than this share are an edge
# The cap lamp's beam: (outer, inner half-angle in degrees, weight) of each of Filament's spot profiles it sums
# (a ramp in cos θ from the outer to the inner cone, squared): a hard-edged hot spot and a dim wide spill, the
# pool of light an LED cap lamp throws
CAP_BEAM = ((24.0, 19.0, 1.0), (40.0, 24.0, 0.18))


class RayRenderer:
    """The ray-shaded RGB of one scene variation, cast through ``labeller`` (which must keep its hits when
    it casts the image's own grid) at the image size of ``intr``."""

    def __init__(self, cfg, scene: Scene, variation: int, labeller: Labeller, intr: Intrinsics, lens=None,
                 lighting: Lighting | None = None, looks: dict[int, Look] | None = None):
        drawn_looks, drawn_light = scene_appearance(cfg, scene, variation)
        self.lighting = drawn_light if lighting is None else lighting
        self.lab, self.intr = labeller, intr
        self.shared = (labeller.cols, labeller.rows) == (intr.width, intr.height) and labeller.supersample == 1
        dirs = grid_directions(intr, intr.width, intr.height, lens).astype(np.float32)
        self.dxy = np.ascontiguousarray(dirs[..., :2].reshape(-1, 2))
        self.reach = float(np.linalg.norm(dirs, axis=-1).max()) * (labeller.max_range or 1e4)
        self.relief_strength, self.shadows = float(cfg.render.relief), bool(cfg.render.shadows)
        self.antialias, self.lens, self._sub_dxy = int(cfg.render.antialias), lens, None
        self.edge_count = 0  # pixels anti-aliased so far (bench/rgb.py reports them per frame)
        self._tables(scene, drawn_looks if looks is None else looks, rng_seed=(cfg.seed, variation))
        self._lights(scene)
        self.cap_scale = 1.0
        self._window = None
        self._buf = Buffers()  # the work arrays of _shade, kept from frame to frame
        self.shadow_rays = 0  # cast so far (bench/rgb.py reports them per frame)

    # ------------------------------------------------------------ set-up
    def _tables(self, scene: Scene, looks: dict[int, Look], rng_seed) -> None:
        table = srgb_table()
        vnorms, tris, uvs, grads, dens, mats = [], [], [], [], [], []
        self.tri_base, vbase, albedos, tex_of = [], 0, [], {}
        rel_images, self.mat = [], {"tex": [], "relief": [], "shift": [], "rough": [], "metal": []}
        per_object = thread_map(lambda o: self._object_tables(o, rng_seed), scene.objects)
        for obj, (vn, (uv, gr, de), tile, shift) in zip(scene.objects, per_object):
            m = obj.mesh
            self.tri_base.append(sum(len(t) for t in tris))
            vnorms.append(vn)
            tris.append(m.triangles + vbase)
            vbase += len(m.vertices)
            uvs.append(uv)
            grads.append(gr)
            dens.append(de)
            relief_id = -1
            if tile is not None:
                rel_images.append(tile)
                relief_id = len(rel_images) - 1
            tri_mat = np.zeros(len(m.triangles), np.int32)
            for look, keep in looks[obj.id].layers():
                key = id(look.albedo)
                if key not in tex_of:
                    tex_of[key] = len(albedos)
                    albedos.append(look.albedo)
                tri_mat[slice(None) if keep is None else keep] = len(self.mat["tex"])
                for k, val in zip(self.mat, (tex_of[key], relief_id, shift, look.roughness, look.metallic)):
                    self.mat[k].append(val)
            mats.append(tri_mat)
        textures = thread_map(lambda a: linear_albedo(a, table), albedos)
        self.tri_obj = np.repeat(np.arange(len(scene.objects), dtype=np.int64),
                                 [len(o.mesh.triangles) for o in scene.objects])
        self.vnorm = np.ascontiguousarray(np.concatenate(vnorms), np.float32)
        self.tri_vert = np.ascontiguousarray(np.concatenate(tris), np.int64)
        self.tri_uv, self.tri_grad, self.tri_mat = np.concatenate(uvs), np.concatenate(grads), np.concatenate(mats)
        with np.errstate(divide="ignore"):  # a triangle with no UV area: -inf, the finest level
            self.tri_lod = np.log2(np.concatenate(dens)).astype(np.float32)
        self.mat = {k: np.asarray(v, np.float32 if k in ("shift", "rough", "metal") else np.int64)
                    for k, v in self.mat.items()}
        self.tex, self.srgb = _as_tuple(texture_set(textures, srgb=True)), table
        self.relief = _as_tuple(texture_set(rel_images or [np.zeros((1, 1, 3), np.float32)]))
        self.tex_lod = np.log2(self.tex[2][:, 0]).astype(np.float32)  # level-0 widths: powers of two
        self.relief_lod = np.log2(self.relief[2][:, 0] / RELIEF_TILE_M).astype(np.float32)

    def _object_tables(self, obj, rng_seed) -> tuple:
        """One object's vertex normals, triangle_uvs and, for a tunnel surface with relief, its seeded relief
        tile and the tile's shift (else None and zeros): each object on its own (in threads)."""
        m = obj.mesh
        tile, shift = None, np.zeros(2, np.float32)
        if obj.class_name in STUFF and obj.texture is None and self.relief_strength > 0:
            rng = rng_for(rng_seed[0], rng_seed[1], STREAM_SHADING, obj.id)
            tile = relief(rng, obj.class_name)
            tile[..., 1:] *= self.relief_strength  # the slopes: the normal's tilt
            shift = rng.random(2).astype(np.float32)
        return vertex_normals(m.vertices, m.triangles), triangle_uvs(m), tile, shift

    def _lights(self, scene: Scene) -> None:
        lt = self.lighting
        origin = scene.local_origin
        pos = [np.asarray(lamp.position, np.float64) - origin for lamp in lt.lamps]
        self.lamp_pos = np.asarray(pos, np.float32).reshape(-1, 3)
        k = FILAMENT_EXPOSURE / (4 * np.pi)
        self.lamp_int = np.asarray([np.asarray(lamp.color) * lamp.intensity * k for lamp in lt.lamps],
                                   np.float32).reshape(-1, 3)
        self.ambient = np.asarray(AMBIENT_PER_UNIT, np.float32) * np.float32(lt.ambient)
        self.dfg = dfg_table()
        self.cap_cones = np.asarray([(np.cos(np.radians(o)), np.cos(np.radians(i)), w) for o, i, w in CAP_BEAM],
                                    np.float32)

    def set_cap_lamp(self, scale: float) -> None:
        """The cap lamp at ``scale`` × the lighting's intensity (per-frame randomisation)."""
        self.cap_scale = float(scale)

    def _prim_tables(self) -> None:
        """Geometry id → the scene's triangle ids, for the labeller's current raycasting scene."""
        key = (self.lab.rebuilds, len(self.lab.geometry))
        if self._window == key:
            return
        base, parts, at = [], [], 0
        for i, sel in self.lab.geometry:
            n = len(self.lab._tris[i]) if sel is None else len(sel)
            base.append(at)
            parts.append(self.tri_base[i] + (np.arange(n) if sel is None else sel))
            at += n
        self.prim_base = np.asarray(base + [0], np.int64)
        self.prim_map = np.ascontiguousarray(np.concatenate(parts) if parts else np.zeros(1), np.int64)
        self._window = key

    # ------------------------------------------------------------ frames
    def hits(self, world_from_camera: np.ndarray) -> dict:
        """The raw hits of the image's pixel rays: the label cast's (shared grid) or a cast of their own."""
        if self.shared:
            if self.lab.hits is None:
                raise RuntimeError("the labeller keeps no hits: make it with keep_hits=True and cast first")
            return self.lab.hits
        ans = self.lab.cast_raw(pose_rays(self.dxy, world_from_camera, self.lab.origin))
        return raw_hits(ans)

    def render(self, world_from_camera: np.ndarray) -> np.ndarray:
        """(H, W, 3) uint8 linear RGB of the pose (after the labeller's cast of it, when the grid is shared);
        with render.antialias s > 1, the pixels on an outline or a depth step are the mean of s×s rays."""
        use_threads(self.lab.threads)
        self._prim_tables()
        h = self.hits(world_from_camera)
        rot = np.ascontiguousarray(world_from_camera[:3, :3], np.float32)
        org = (world_from_camera[:3, 3] - self.lab.origin).astype(np.float32)
        out = self._shade(h, self.dxy, 1.0 / self.intr.fx, rot, org, self.intr.width)
        if self.antialias > 1:
            self._smooth_edges(out, h, world_from_camera, rot, org)
        return out.reshape(self.intr.height, self.intr.width, 3)

    def _shade(self, h: dict, dxy: np.ndarray, pix_angle: float, rot, org, width: int | None) -> np.ndarray:
        """(n, 3) uint8 linear light of the hits ``h`` of rays ``dxy`` (camera-frame (x, y), z = 1);
        ``width``: the rays are an image of that width (shadow rays coarse to fine), None: any set."""
        n = h["gid"].shape[0]
        pos, nrm, geo, base = (self._buf(k, (n, 3), np.float32) for k in ("pos", "nrm", "geo", "base"))
        rough, metal = (self._buf(k, (n,), np.float32) for k in ("rough", "metal"))
        hit = self._buf("hit", (n,), np.bool_)
        shading.surface(h["gid"], h["prim"], h["uv"], h["t"], h["nrm"], dxy, rot, org,
                        np.float32(self.lab.max_range or np.inf), self.prim_base, self.prim_map, self.tri_vert,
                        self.vnorm, self.tri_uv, self.tri_mat, self.tri_grad, self.tri_lod,
                        self.mat["tex"], self.mat["relief"], self.mat["shift"], self.mat["rough"],
                        self.mat["metal"], self.tex, self.tex_lod, self.srgb, self.relief, self.relief_lod,
                        np.float32(1.0 / RELIEF_TILE_M), np.float32(pix_angle), pos, nrm, geo, base, rough, metal,
                        hit)
        lamps = self._near_lamps(org)
        lt = self.lighting
        cap = np.asarray(lt.cap_lamp_color, np.float32) * np.float32(
            lt.cap_lamp_intensity * self.cap_scale * FILAMENT_EXPOSURE / np.pi)
        need = self._buf("need", (n, len(lamps)), np.uint8)
        lp, li = self.lamp_pos[lamps], self.lamp_int[lamps]
        r2, cap_dir = np.float32(LAMP_RADIUS_M**2), rot[:, 2].copy()
        if len(lamps) and not lt.unlit:
            shading.lamp_needs(pos, nrm, base, rough, hit, org, cap_dir, cap, self.cap_cones, lp, li, r2,
                               np.float32(MIN_LIGHT), np.float32(REL_LIGHT), need)
            if not self.shadows:  # every ask is answered "unoccluded"
                np.minimum(need, shading.LIT, out=need)
            elif width is None:
                self._cast_asks(shading.all_asks(need), need, pos, geo, lp)
            else:
                self._occlude(need, pos, geo, lp, width)
        else:
            need.fill(shading.DARK)
        out = np.empty((n, 3), np.uint8)
        shading.shade(pos, nrm, base, rough, metal, hit, org, cap_dir, cap, self.cap_cones,
                      np.float32(CAP_RADIUS_M**2), lp, li, r2, need, self.ambient, self.dfg, bool(lt.unlit), out)
        return out

    def _smooth_edges(self, out: np.ndarray, h: dict, world_from_camera, rot, org) -> None:
        """Replace the outline and depth-step pixels of ``out`` by the mean of their s×s sub-pixel rays."""
        s, w = self.antialias, self.intr.width
        edges = shading.edge_pixels(h["gid"], h["prim"], h["t"], np.float32(self.lab.max_range or np.inf),
                                    self.prim_base, self.prim_map, self.tri_obj, w, np.float32(EDGE_DEPTH_STEP))
        self.edge_count += len(edges)
        if not len(edges):
            return
        if self._sub_dxy is None:  # the sub-pixel centres: the cell centres of the image's s-times finer grid
            fine = grid_directions(self.intr, w * s, self.intr.height * s, self.lens).astype(np.float32)
            self._sub_dxy = np.ascontiguousarray(fine[..., :2])
        r, c = edges // w, edges % w
        a = np.arange(s)
        rows = (r[:, None, None] * s + a[None, :, None]).repeat(s, axis=2)
        cols = (c[:, None, None] * s + a[None, None, :]).repeat(s, axis=1)
        dxy = np.ascontiguousarray(self._sub_dxy[rows.reshape(-1), cols.reshape(-1)])
        ans = self.lab.cast_raw(pose_rays(dxy, world_from_camera, self.lab.origin))
        shaded = self._shade(raw_hits(ans), dxy, 1.0 / (self.intr.fx * s), rot, org, None)
        mean = shaded.reshape(len(edges), s * s, 3).astype(np.float32).mean(axis=1)
        out[edges] = np.rint(mean).astype(np.uint8)

    def _near_lamps(self, org: np.ndarray) -> np.ndarray:
        """Indices of the lamps that can light something the camera sees (within reach + their radius)."""
        if not len(self.lamp_pos):
            return np.zeros(0, np.int64)
        d = np.linalg.norm(self.lamp_pos - org, axis=1)
        return np.flatnonzero(d < self.reach + LAMP_RADIUS_M)

    def _occlude(self, need: np.ndarray, pos, geo, lamp_pos, width: int) -> None:
        """Shadow rays for the asks of ``need`` (an image ``width`` pixels wide): first at every other row and
        column, then where the coarse answers around a pixel disagree (or are missing); every ask ends SEEN
        or HIDDEN."""
        self._cast_asks(shading.coarse_asks(need, width), need, pos, geo, lamp_pos)
        shading.fill_asks(need, width)
        self._cast_asks(shading.all_asks(need), need, pos, geo, lamp_pos)

    def _cast_asks(self, flat: np.ndarray, need: np.ndarray, pos, geo, lamp_pos) -> None:
        if not len(flat):
            return
        rays = self._buf("rays", (len(flat), 6), np.float32)
        shading.shadow_rays(flat, need.shape[1], pos, geo, lamp_pos, np.float32(LAMP_HOUSING_M), rays)
        blocked = self.lab.occluded(o3d.core.Tensor.from_numpy(rays))
        need.reshape(-1)[flat] = np.where(blocked, shading.HIDDEN, shading.SEEN)
        self.shadow_rays += len(flat)


def _as_tuple(ts) -> tuple:
    return ts.data, ts.offset, ts.width, ts.height, ts.levels


def triangle_uvs(mesh) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per triangle of ``mesh``: (m, 6) float32 corner UVs (the mesh's, or the box projection in metres the
    Filament path draws), (m, 6) float32 the world gradients of u and of v on the triangle's plane (UV
    units per metre: the directions the relief's slopes tilt the normal along), (m,) float32 UV units per
    metre (the square root of the areas' ratio: the texture's footprint scale)."""
    t = mesh.triangles
    p = mesh.vertices[t]
    uv = mesh.uvs[t] if mesh.uvs is not None else projected_uvs(mesh, t).reshape(-1, 3, 2)
    e1, e2 = p[:, 1] - p[:, 0], p[:, 2] - p[:, 0]
    d1, d2 = uv[:, 1] - uv[:, 0], uv[:, 2] - uv[:, 0]
    # the gradient G of a linear function on the plane with G·e1 = Δ1, G·e2 = Δ2: G = E (EᵀE)⁻¹ Δ, E = [e1 e2]
    a, b, c = (e1 * e1).sum(1), (e1 * e2).sum(1), (e2 * e2).sum(1)
    det = a * c - b * b
    inv = np.where(np.abs(det) > 1e-18, 1.0 / np.where(det == 0, 1.0, det), 0.0)
    grads = []
    for k in range(2):
        x = (c * d1[:, k] - b * d2[:, k]) * inv
        y = (a * d2[:, k] - b * d1[:, k]) * inv
        grads.append(x[:, None] * e1 + y[:, None] * e2)
    uv_area = np.abs(d1[:, 0] * d2[:, 1] - d1[:, 1] * d2[:, 0]) / 2
    area = np.linalg.norm(np.cross(e1, e2), axis=1) / 2
    dens = np.sqrt(uv_area / np.maximum(area, 1e-12))
    return (uv.reshape(-1, 6).astype(np.float32), np.concatenate(grads, 1).astype(np.float32),
            dens.astype(np.float32))
