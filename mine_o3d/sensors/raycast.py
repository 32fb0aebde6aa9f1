"""The only user of Open3D's RaycastingScene: cast(world_from_camera) → Labels.

One scene per scene variation, built once (the BVH is built on the first
cast and reused while only the camera moves). Geometry goes in relative to the
scene's float64 ``local_origin`` so Open3D's float32 keeps millimetre-free
precision far from the origin.

Rays go through grid-cell centres ``(c + 0.5, r + 0.5)`` of an M×N grid that
spans the camera's field of view; the camera-frame directions are cached with
z = 1, so ``t_hit`` is z-depth (metres along the optical axis), exactly as
``RaycastingScene.create_rays_pinhole`` would give. With lens distortion
(:class:`mine_o3d.sensors.lens.Lens`) each cell centre is undistorted to its ray once,
when the Labeller is made; a frame then costs what a pinhole frame costs.
"""

from __future__ import annotations

import cv2
import numpy as np
import open3d as o3d

from ..core._cv import LUT16
from ..core.types import Intrinsics, Labels, Scene
from ..scene.segments import SegmentPlan
from .lens import Lens
from .rays import pose_rays

INVALID_ID = o3d.t.geometry.RaycastingScene.INVALID_ID


MAX_RAYS_PER_CAST = 1 << 20


def grid_directions(intr: Intrinsics, cols: int, rows: int, lens: Lens | None = None) -> np.ndarray:
    """(rows, cols, 3) float64 camera-frame ray directions with z = 1 through the
    centres of a cols × rows grid covering the image (through ``lens``'s
    undistortion of those image points, when given)."""
    if lens is not None:
        return lens.directions(cols, rows)
    k = intr.scaled(cols, rows)
    x = (np.arange(cols) + 0.5 - k.cx) / k.fx
    y = (np.arange(rows) + 0.5 - k.cy) / k.fy
    d = np.empty((rows, cols, 3))
    d[..., 0] = x[None, :]
    d[..., 1] = y[:, None]
    d[..., 2] = 1.0
    return d


class Labeller:
    """Raycast labels for one scene.

    scene : the built scene; intr : image intrinsics; grid : (cols, rows)
    normals : also return world-frame face normals (only when asked)
    threads : raycast threads (0 = Open3D's default, every core); a process
        among N making frames uses cores // N so that they share the cores
    fast_lookup : map geometry ids through OpenCV's 16-bit LUT where it can
        (OpenCV ≥ 5, < 65535 geometries); False: always np.take (the same maps)
    lens : the camera's lens distortion (None: a pinhole); every sample point
        of every cell (supersampling, grid) goes through its undistortion
    keep_hits : keep each cast's raw hits in :attr:`hits` (:func:`raw_hits`, per
        ray, rows·cols), for the ray-shaded RGB
    """

    def __init__(self, scene: Scene, intr: Intrinsics, grid: tuple[int, int], *, normals: bool = False,
                 supersample: int = 1, max_range: float | None = None, cull_segment: float | None = None,
                 threads: int = 0, fast_lookup: bool = True, lens: Lens | None = None, keep_hits: bool = False):
        if lens is not None and lens.intr != intr:
            raise ValueError("the lens belongs to another camera: make it with these intrinsics")
        self.threads = threads
        self.fast_lookup = fast_lookup and LUT16
        self.origin = np.asarray(scene.local_origin, dtype=np.float64)
        self.out_cols, self.out_rows = grid
        self.supersample = supersample
        # with supersampling, s×s rays per output cell through its sub-cell centres
        self.cols, self.rows = grid[0] * supersample, grid[1] * supersample
        self.want_normals = normals
        self.max_range = max_range
        self.keep_hits = keep_hits
        self.hits: dict | None = None  # the last cast's raw hits (keep_hits)
        self.geometry: list[tuple[int, np.ndarray | None]] = []  # per geometry id: (object index, its triangles)
        self._verts = [(obj.mesh.vertices - self.origin).astype(np.float32) for obj in scene.objects]
        self._tris = [obj.mesh.triangles.astype(np.uint32) for obj in scene.objects]
        self._obj_instance = np.array([obj.id for obj in scene.objects], dtype=np.uint16)
        self._obj_class = np.array([scene.classes.by_name[obj.class_name].id for obj in scene.objects], dtype=np.uint8)
        all_inst = np.append(self._obj_instance, np.uint16(0))
        order = np.argsort(all_inst, kind="stable")  # instance id → class, for reduced maps
        self._lut_instance_sorted = all_inst[order]
        self._lut_class_by_sorted = np.append(self._obj_class, np.uint8(0))[order]
        dirs = grid_directions(intr, self.cols, self.rows, lens)
        self.cull = None
        if cull_segment is not None:
            if max_range is None or scene.samples is None:
                raise ValueError("culling needs max_range and a scene with a centreline")
            ray_reach = float(np.linalg.norm(dirs, axis=-1).max()) * max_range  # z-depth → distance
            self.cull = SegmentPlan(scene, cull_segment, ray_reach)
        self.window: tuple[int, int] | None = None  # stretches in the raycast scene (culling)
        self.rebuilds = 0
        if self.cull is None:
            self._build(list(range(len(scene.objects))), None)
        dirs = dirs.astype(np.float32)
        self._x, self._y = dirs[0, :, 0].copy(), dirs[:, 0, 1].copy()
        self._xy = None if lens is None else dirs[..., :2].copy()  # distorted: x and y are not separable
        # an even s puts no sample on a cell centre: the centre rays, cast apart for depth and normals
        self._centre_dirs = None if supersample % 2 else grid_directions(intr, *grid, lens).astype(np.float32)
        # Large grids are cast in bands of rows so that rays and results stay
        # bounded (~56 bytes a ray): 4096x4096 goes in 16 bands of 1 Mray.
        self.band_rows = max(1, min(self.rows, MAX_RAYS_PER_CAST // self.cols))
        self._whole = None  # the whole grid's (x, y) when it is one band (a pinhole's: made from _x and _y)
        if self.band_rows == self.rows and lens is None:
            self._whole = self._grid_xy(0, self.rows)

    def _build(self, objects: list[int], tri_sel: dict | None) -> None:
        """A RaycastingScene of ``objects`` (indices), all of each object's
        triangles or those in ``tri_sel[index]``, and its BVH."""
        self._rs = o3d.t.geometry.RaycastingScene()
        inst, cls, self.geometry = [], [], []
        for i in objects:
            tris = self._tris[i] if tri_sel is None else self._tris[i][tri_sel[i]]
            if len(tris) == 0:
                continue
            gid = self._rs.add_triangles(o3d.core.Tensor(self._verts[i]), o3d.core.Tensor(tris))
            assert gid == len(inst)  # geometry ids are assigned in order from 0
            self.geometry.append((i, None if tri_sel is None else np.asarray(tri_sel[i])))
            inst.append(self._obj_instance[i])
            cls.append(self._obj_class[i])
        # the last entry stands for a miss (INVALID_ID is clipped onto it)
        self._lut_instance = np.array(inst + [0], dtype=np.uint16)
        self._lut_class = np.array(cls + [0], dtype=np.uint8)
        # Open3D builds the BVH lazily on the first query: build it now, with
        # the set-up, not inside the first frame's cast.
        self._rs.cast_rays(o3d.core.Tensor(np.array([[0, 0, 0, 0, 0, 1]], np.float32)), nthreads=self.threads)
        # With fewer than 65535 geometries, ids fit uint16 (INVALID_ID becomes
        # 65535, a miss) and OpenCV's 16-bit LUT maps them without np.take's
        # widening of every index to int64 (bench/labels.py times the maps).
        self._lut16 = None
        if self.fast_lookup and len(inst) < 0xFFFF:
            self._lut16 = (np.zeros(1 << 16, np.uint16), np.zeros(1 << 16, np.uint8))
            self._lut16[0][: len(inst)] = inst
            self._lut16[1][: len(cls)] = cls

    def prepare(self, world_from_camera: np.ndarray, station: float | None = None) -> None:
        """Build the raycasting scene (culling window and BVH) a cast from this
        pose needs, ahead of it: set-up work, kept out of the first frame."""
        if self.cull is not None:
            self._ensure_window(world_from_camera, station)

    def _ensure_window(self, world_from_camera: np.ndarray, station: float | None) -> None:
        # the window is a function of this pose alone, never of the casts before it (SegmentPlan)
        lo, hi = self.cull.cover(*self.cull.window(world_from_camera[:3, 3], station))
        if self.window == (lo, hi):
            return
        objects, sel = self.cull.select(lo, hi)
        self._build(objects, sel)
        self.window = (lo, hi)
        self.rebuilds += 1

    def _grid_xy(self, row0: int, rows: int) -> np.ndarray:
        """(rows, cols, 2) float32 camera-frame directions (x, y) (z = 1) of grid rows ``row0 … row0 + rows``."""
        if self._xy is not None:
            return self._xy[row0 : row0 + rows]
        if self._whole is not None and (row0, rows) == (0, self.rows):
            return self._whole
        h = np.empty((rows, self.cols, 2), np.float32)
        h[..., 0] = self._x[None, :]
        h[..., 1] = self._y[row0 : row0 + rows, None]
        return h

    def rays(self, world_from_camera: np.ndarray, row0: int = 0, rows: int | None = None) -> o3d.core.Tensor:
        """(rows·cols, 6) float32 rays in the local frame for this pose, for grid rows ``row0 … row0 + rows``
        (default: the first band), as an Open3D tensor: origin o and direction R·(x, y, 1) per ray, made by
        :func:`mine_o3d.sensors.rays.pose_rays` as every cast of camera directions makes them (one compiled
        pass on the raycast's threads)."""
        rows = self.band_rows if rows is None else rows
        return pose_rays(self._grid_xy(row0, rows), world_from_camera, self.origin)

    def cast_raw(self, rays: o3d.core.Tensor, threads: int | None = None) -> dict:
        """Open3D's cast_rays on rays from :meth:`rays`, nothing else, on
        ``threads`` threads (default: the Labeller's; 0: every core)."""
        return self._rs.cast_rays(rays, nthreads=self.threads if threads is None else threads)

    def occluded(self, rays: o3d.core.Tensor, threads: int | None = None, tfar: float = 1.0) -> np.ndarray:
        """(n,) bool: whether each ray meets a surface within t ∈ [0, ``tfar``] (Open3D's test_occlusions, an
        any-hit query: cheaper than :meth:`cast_raw`), on ``threads`` threads (default: the Labeller's)."""
        return self._rs.test_occlusions(rays, tnear=0.0, tfar=tfar,
                                        nthreads=self.threads if threads is None else threads).numpy().astype(bool)

    def id_tables(self) -> tuple[np.ndarray, np.ndarray]:
        """(instance id uint16, category id uint8) per geometry id, the last entry for a miss (clip onto it)."""
        return self._lut_instance, self._lut_class

    def cast(self, world_from_camera: np.ndarray, station: float | None = None) -> Labels:
        """Labels for one pose. ``station`` (metres along the centreline, if the
        caller knows it) spares the culling window a nearest-sample search."""
        if not np.all(np.isfinite(world_from_camera)):
            raise ValueError("pose must be finite")
        if self.cull is not None:
            self._ensure_window(world_from_camera, station)
        shape = (self.rows, self.cols)
        instance = np.empty(shape, np.uint16)
        class_id = np.empty(shape, np.uint8)
        one_band = self.band_rows == self.rows
        depth = None if one_band else np.empty(shape, np.float32)  # one band: Open3D's own t_hit array
        normals = np.empty((*shape, 3), np.float32) if self.want_normals else None
        keep = self._hit_arrays(one_band)
        for row0 in range(0, self.rows, self.band_rows):
            n = min(self.band_rows, self.rows - row0)
            ans = self.cast_raw(self.rays(world_from_camera, row0, n))
            band = slice(row0, row0 + n)
            gid = ans["geometry_ids"].numpy().reshape(n, self.cols)
            t_hit = ans["t_hit"].numpy().reshape(n, self.cols)
            if self._lut16 is not None:
                g16 = gid.astype(np.uint16)  # INVALID_ID (2^32 - 1) → 65535 → 0
                cv2.LUT(g16, self._lut16[0], dst=instance[band])
                cv2.LUT(g16, self._lut16[1], dst=class_id[band])
            else:  # mode="clip" sends INVALID_ID (2^32 - 1) to the last entry: the miss
                np.take(self._lut_instance, gid, mode="clip", out=instance[band])
                np.take(self._lut_class, gid, mode="clip", out=class_id[band])
            if one_band:  # the numpy view keeps Open3D's buffer alive (its base holds it)
                depth = t_hit
            else:
                depth[band] = t_hit
            if normals is not None:
                normals[band] = ans["primitive_normals"].numpy().reshape(n, self.cols, 3)
            if self.keep_hits:
                self._keep(keep, ans, row0 * self.cols, n * self.cols)
            if self.max_range is not None:  # the view range: hits beyond it are misses in every map
                far = t_hit > self.max_range  # (true misses are inf already)
                if far.any():  # masked copies: no index arrays
                    np.copyto(instance[band], 0, where=far)
                    np.copyto(class_id[band], 0, where=far)
                    np.copyto(depth[band], np.inf, where=far)
                    if normals is not None:
                        np.copyto(normals[band], 0.0, where=far[..., None])
        if self.supersample == 1:
            return Labels(instance=instance, class_id=class_id, depth=depth, normals=normals)
        return self._reduce(instance, depth, normals, world_from_camera)

    def _hit_arrays(self, one_band: bool) -> dict | None:
        """Arrays for a cast's raw hits (keep_hits): None for one band (Open3D's own arrays are kept)."""
        self.hits = None
        if not self.keep_hits or one_band:
            return None
        n = self.rows * self.cols
        return {"gid": np.empty(n, np.uint32), "prim": np.empty(n, np.uint32), "uv": np.empty((n, 2), np.float32),
                "t": np.empty(n, np.float32), "nrm": np.empty((n, 3), np.float32)}

    def _keep(self, keep: dict | None, ans: dict, at: int, n: int) -> None:
        got = raw_hits(ans)
        if keep is None:
            self.hits = got
            return
        for k, a in got.items():
            keep[k][at : at + n] = a
        self.hits = keep

    def _reduce(self, instance, depth, normals, world_from_camera) -> Labels:
        """Majority instance per output cell and ``coverage``, its share of the
        samples. Depth and normal are those of the cell's centre ray where that
        ray hits the majority instance, and none (inf, zero normal) elsewhere:
        any other sample's depth, or a mean, back-projected through the pixel
        centre misses the surface (a mean can land in empty space)."""
        mode, cover = majority(instance, self.supersample)
        idx = np.searchsorted(self._lut_instance_sorted, mode)
        class_id = self._lut_class_by_sorted[idx]
        c_inst, c_depth, c_nrm = self._centre(instance, depth, normals, world_from_camera)
        on = (c_inst == mode) & (mode > 0)
        d = np.where(on, c_depth, np.float32(np.inf)).astype(np.float32)
        nrm = None if normals is None else np.where(on[..., None], c_nrm, np.float32(0.0)).astype(np.float32)
        return Labels(instance=mode, class_id=class_id, depth=d, normals=nrm, coverage=cover)

    def _centre(self, instance, depth, normals, world_from_camera):
        """(instance, depth, normals | None) of the output cells' centre rays:
        the middle sample of each s×s block for an odd s, a cast of its own for
        an even s (the rays a one-sample-per-cell cast would shoot)."""
        s = self.supersample
        if self._centre_dirs is None:
            c = slice(s // 2, None, s)
            return instance[c, c], depth[c, c], None if normals is None else normals[c, c]
        h, w = self.out_rows, self.out_cols
        c_inst, c_depth = np.empty((h, w), np.uint16), np.empty((h, w), np.float32)
        c_nrm = np.empty((h, w, 3), np.float32) if normals is not None else None
        band = max(1, MAX_RAYS_PER_CAST // w)
        for r0 in range(0, h, band):
            d = self._centre_dirs[r0 : r0 + band]
            ans = self.cast_raw(pose_rays(d[..., :2], world_from_camera, self.origin))
            n = d.shape[0]
            t_hit = ans["t_hit"].numpy().reshape(n, w)
            gid = ans["geometry_ids"].numpy().reshape(n, w)
            inst = np.take(self._lut_instance, gid, mode="clip")  # INVALID_ID → the last entry: a miss
            if self.max_range is not None:
                inst = np.where(t_hit > self.max_range, 0, inst)
            c_inst[r0 : r0 + n], c_depth[r0 : r0 + n] = inst, t_hit
            if c_nrm is not None:
                c_nrm[r0 : r0 + n] = ans["primitive_normals"].numpy().reshape(n, w, 3)
        return c_inst, c_depth, c_nrm


def raw_hits(ans: dict) -> dict:
    """The hits of an Open3D cast_rays answer as flat numpy views: geometry and triangle ids (``gid``,
    ``prim``), barycentrics (``uv``), z-depth (``t``) and the triangle's unit normal (``nrm``) per ray."""
    return {"gid": ans["geometry_ids"].numpy().reshape(-1), "prim": ans["primitive_ids"].numpy().reshape(-1),
            "uv": ans["primitive_uvs"].numpy().reshape(-1, 2), "t": ans["t_hit"].numpy().reshape(-1),
            "nrm": ans["primitive_normals"].numpy().reshape(-1, 3)}


def majority(ids_hi: np.ndarray, s: int) -> tuple[np.ndarray, np.ndarray]:
    """(H·s, W·s) sample ids → (H, W) majority id and (H, W) float32 coverage
    (the majority's share of the s² samples; ties go to the smaller id)."""
    hs, ws = ids_hi.shape
    h, w = hs // s, ws // s
    if s == 1:
        return ids_hi, np.ones(ids_hi.shape, np.float32)
    blocks = ids_hi.reshape(h, s, w, s).transpose(0, 2, 1, 3).reshape(h, w, s * s)
    srt = np.sort(blocks, axis=-1)
    counts = np.zeros(srt.shape, np.int16)
    for k in range(s * s):  # occurrences of each sorted sample in its block
        counts += srt == srt[..., k : k + 1]
    j = counts.argmax(axis=-1)  # first maximum in sorted order: the smaller id on ties
    mode = np.take_along_axis(srt, j[..., None], axis=-1)[..., 0]
    cover = np.take_along_axis(counts, j[..., None], axis=-1)[..., 0].astype(np.float32) / (s * s)
    return mode, cover
