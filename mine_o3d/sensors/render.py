"""The only user of Open3D's OffscreenRenderer: RGB (and an exact ID pass)
from the same K and world→camera extrinsic as the raycaster.

Rules this module keeps (each measured with Open3D 0.19 on Mesa's software
rasteriser; the alignment is tested in tests/test_render.py):

* one renderer per process, created on first use and reused for every view
  and scene variation (Filament's engine is a process-wide singleton: a second
  renderer, or rebinding one, crashes); its image size is fixed then;
* geometry is removed before the renderer goes (at interpreter exit);
* ``setup_camera(K, extrinsic, W, H)`` gets exactly the raycaster's K (pixel
  centres at +0.5) and extrinsic; the near plane it hard-codes (0.1 m) is
  replaced with ``camera.set_projection`` so nothing the raycaster sees is
  clipped;
* geometry and camera are given relative to the scene's float64 local origin;
* what is drawn is planned elsewhere: looks and lighting in scene.materials
  and scene.lighting, culling stretches in scene.segments, Open3D meshes made
  by o3d_convert; the pose viewer's overview goes through the same renderer
  (:meth:`Renderer.render_geometries`).
"""

from __future__ import annotations

import atexit
import os

import numpy as np

from ..core.o3d_convert import legacy_mesh
from ..core.types import Intrinsics, Scene
from ..scene.lighting import (
    CAP_LAMP_INNER_DEG,
    CAP_LAMP_OUTER_DEG,
    Lighting,
    scene_appearance,
)
from ..scene.materials import Look
from .gl_process import RenderUnavailable, ensure_runtime_dir, quiet_fds

MAX_LAMPS = 200  # Filament's scene holds a bounded number of lights
NEAR_M = 0.001  # 1 mm: a camera 1 cm from a wall still sees it (the raycaster has no near plane)


class Renderer:
    """Process-wide offscreen renderer. Use :func:`get_renderer`."""

    def __init__(self, width: int, height: int):
        os.environ.setdefault("EGL_PLATFORM", "surfaceless")  # Open3D 0.19 headless EGL
        self._xdg = ensure_runtime_dir()
        try:
            import open3d as o3d
            from open3d.visualization import rendering

            o3d.utility.set_verbosity_level(o3d.utility.VerbosityLevel.Warning)
            self._rendering = rendering
            with quiet_fds() as chatter:  # Filament prints its start-up banner on stdout
                self._r = rendering.OffscreenRenderer(width, height)
        except Exception as err:  # noqa: BLE001 - any failure here means "no backend"
            said = chatter.read() if "chatter" in locals() else ""
            raise RenderUnavailable(
                "Open3D's offscreen renderer could not start "
                f"({err}{'; ' + said.strip()[-300:] if said.strip() else ''}); "
                "it needs EGL/OpenGL (Debian: libegl1 libgl1 libgomp1; Mesa for software rendering) — "
                "install them, or set outputs.rgb: false to write labels without RGB"
            ) from None
        self.width, self.height = width, height
        self._names: list[str] = []
        self._id_names: list[str] = []
        self._lights: list[str] = []
        self._scene: Scene | None = None
        self._lamp_names: list[str] = []
        self._plan = None
        self._lighting: Lighting | None = None
        self._pieces: dict[int, list[str]] = {}
        self._shown: set[int] = set()
        self._dataset_view(True)

    def _dataset_view(self, exact: bool) -> None:
        """exact: the dataset's view — no post-processing (no tone-mapped blur
        across edges; IDs exact), one sample, black background, no sun.
        Otherwise Open3D's default view (tone mapping, FXAA, SSAO, shadows,
        4× MSAA; post-processing with one sample renders garbage)."""
        view = self._r.scene.view
        view.set_post_processing(not exact)
        view.set_antialiasing(not exact)
        view.set_ambient_occlusion(not exact)
        view.set_shadowing(not exact, view.ShadowType.PCF)
        view.set_sample_count(1 if exact else 4)
        if exact:
            self._r.scene.set_background([0.0, 0.0, 0.0, 1.0])
            self._r.scene.scene.enable_sun_light(False)

    # ------------------------------------------------------------ scene
    def load(self, scene: Scene, looks: dict[int, Look], lighting: Lighting, plan=None) -> None:
        """Swap in a scene: its geometry with materials, and its lights.

        plan : a scene.segments.SegmentPlan to cull by; then each object goes
        in as one piece per stretch, and :meth:`show_window` picks what is
        drawn (and which tunnel lamps are lit: Filament holds a bounded number
        of lights).
        """
        rs = self._r.scene
        self._clear()
        self._plan, self._lighting, self._shown, self._lamp_names = plan, lighting, set(), []
        self._scene = scene
        self._pieces: dict[int, list[str]] = {}
        for i, obj in enumerate(scene.objects):
            self._add_object(obj, looks[obj.id], None if plan is None else plan.pieces[i])
        rs.scene.enable_indirect_light(True)
        rs.scene.set_indirect_light_intensity(lighting.ambient)
        if lighting.unlit:
            return
        if plan is None:
            if len(lighting.lamps) > MAX_LAMPS:
                raise RenderUnavailable(
                    f"{len(lighting.lamps)} tunnel lamps exceed what the renderer holds at once ({MAX_LAMPS}); "
                    "set tunnel.cull_segment_m so that only nearby lamps are lit"
                )
            self._set_lamps(lighting.lamps)
        rs.scene.add_spot_light("caplamp", list(lighting.cap_lamp_color), [0.0, 0.0, 0.0], [0.0, 0.0, 1.0],
                                lighting.cap_lamp_intensity, 40.0, np.radians(CAP_LAMP_INNER_DEG),
                                np.radians(CAP_LAMP_OUTER_DEG), False)
        self._lights.append("caplamp")

    def _material(self, look: Look):
        import open3d as o3d

        mat = self._rendering.MaterialRecord()
        mat.shader = "defaultUnlit" if self._lighting.unlit else "defaultLit"
        mat.albedo_img = o3d.geometry.Image(np.ascontiguousarray(look.albedo))
        mat.base_roughness = look.roughness
        mat.base_metallic = look.metallic
        return mat

    def _add_object(self, obj, look: Look, pieces: dict | None) -> None:
        """One scene object with its look: whole, or (pieces: {stretch:
        triangle indices}) one hidden piece per stretch; a look with an
        alternate (shotcrete sections) or an asset file's materials splits each part by material."""
        rs = self._r.scene
        layers = look.layers()
        whole = pieces is None and len(layers) == 1
        # unlit shows albedo × vertex colour, and a mesh without vertex colours is drawn as 0.5 grey: white
        white = (1.0, 1.0, 1.0) if self._lighting.unlit else None
        full = legacy_mesh(obj.mesh, self._scene.local_origin, uvs=whole, color=white)
        full.compute_vertex_normals()  # on the whole mesh: no shading seams between pieces
        mats = [(self._material(lk), keep) for lk, keep in layers]
        if whole:
            name = f"obj{obj.id}"
            rs.add_geometry(name, full, mats[0][0])
            self._names.append(name)
            return
        normals = np.asarray(full.vertex_normals)
        parts = pieces if pieces is not None else {None: np.arange(len(obj.mesh.triangles))}
        for k, tri_idx in parts.items():
            for j, (m_rec, keep) in enumerate(mats):
                idx = tri_idx if keep is None else tri_idx[keep[tri_idx]]
                if len(idx) == 0:
                    continue
                m = legacy_mesh(obj.mesh, self._scene.local_origin, triangles=idx, vertex_normals=normals, uvs=True,
                                color=white)
                name = f"obj{obj.id}_s{k}" + (f"_m{j}" if j else "")
                rs.add_geometry(name, m, m_rec)
                self._names.append(name)
                if k is not None:
                    rs.show_geometry(name, False)
                    self._pieces.setdefault(k, []).append(name)

    @property
    def lighting(self) -> Lighting | None:
        """The lighting of the loaded scene."""
        return self._lighting

    def set_cap_lamp(self, scale: float) -> None:
        """The cap lamp at ``scale`` × the loaded lighting's intensity (per-frame randomisation)."""
        if "caplamp" in self._lights and self._lighting is not None:
            self._r.scene.scene.update_light_intensity("caplamp", self._lighting.cap_lamp_intensity * scale)

    def _set_lamps(self, lamps) -> None:
        rs = self._r.scene
        for n in self._lamp_names:
            rs.scene.remove_light(n)
            self._lights.remove(n)
        self._lamp_names = []
        for lamp in lamps[:MAX_LAMPS]:
            name = f"lamp{len(self._lamp_names)}"
            pos = lamp.position - self._scene.local_origin
            rs.scene.add_point_light(name, list(lamp.color), list(pos), lamp.intensity, 25.0, False)
            self._lamp_names.append(name)
            self._lights.append(name)

    def show_window(self, lo: int, hi: int) -> None:
        """Draw the stretches lo…hi (and light their lamps); hide the rest."""
        if self._plan is None:
            return
        want = set(range(lo, hi + 1))
        if want == self._shown:
            return
        rs = self._r.scene
        for k in self._shown - want:
            for n in self._pieces.get(k, []):
                rs.show_geometry(n, False)
        for k in want - self._shown:
            for n in self._pieces.get(k, []):
                rs.show_geometry(n, True)
        self._shown = want
        self._set_lamps(self._lighting.lamps_between(*self._plan.stations(lo, hi)))

    def _clear(self) -> None:
        rs = self._r.scene
        for n in self._lights:
            rs.scene.remove_light(n)
        rs.clear_geometry()
        self._names, self._id_names, self._lights, self._lamp_names = [], [], [], []
        self._scene, self._plan, self._pieces, self._shown = None, None, {}, set()

    # ------------------------------------------------------------ views
    def _camera(self, intr: Intrinsics, world_from_camera: np.ndarray, far: float, origin: np.ndarray) -> None:
        """Camera (and cap lamp) at a world pose, given to Filament relative to ``origin``."""
        local = world_from_camera.copy()
        local[:3, 3] -= origin
        extrinsic = np.linalg.inv(local)
        self._r.setup_camera(intr.matrix, extrinsic, intr.width, intr.height)
        self._r.scene.camera.set_projection(intr.matrix, NEAR_M, far, float(intr.width), float(intr.height))
        if "caplamp" in self._lights:
            self._r.scene.scene.update_light_position("caplamp", list(local[:3, 3]))
            self._r.scene.scene.update_light_direction("caplamp", list(local[:3, 2]))

    def _scene_camera(self, intr: Intrinsics, world_from_camera: np.ndarray, far: float) -> None:
        if self._scene is None:
            raise RenderUnavailable("no scene is loaded in this process's renderer: load one (renderer_for) before "
                                    "rendering a frame")
        self._camera(intr, world_from_camera, far, self._scene.local_origin)

    def render(self, intr: Intrinsics, world_from_camera: np.ndarray, far: float = 1000.0) -> np.ndarray:
        """(H, W, 3) uint8 RGB."""
        self._check(intr)
        self._scene_camera(intr, world_from_camera, far)
        return np.asarray(self._r.render_to_image()).copy()

    def render_depth(self, intr: Intrinsics, world_from_camera: np.ndarray, far: float = 1000.0) -> np.ndarray:
        """(H, W) float32 view-space z-depth in metres (inf = background)."""
        self._check(intr)
        self._scene_camera(intr, world_from_camera, far)
        return np.asarray(self._r.render_to_depth_image(z_in_view_space=True)).copy()

    def render_ids(self, intr: Intrinsics, world_from_camera: np.ndarray, far: float = 1000.0) -> np.ndarray:
        """(H, W) uint16 instance ids from an unlit flat-colour pass (0 = background):
        ids in per-vertex colours, white base colour, no post-processing, one sample."""
        self._check(intr)
        rs = self._r.scene
        if not self._id_names and self._scene is not None:
            mat = self._rendering.MaterialRecord()
            mat.shader = "defaultUnlit"
            for obj in self._scene.objects:
                rgb = np.array([obj.id & 255, (obj.id >> 8) & 255, 0], dtype=np.float64) / 255.0
                m = legacy_mesh(obj.mesh, self._scene.local_origin, color=rgb)
                name = f"id{obj.id}"
                rs.add_geometry(name, m, mat)
                self._id_names.append(name)
        for n in self._names:
            rs.show_geometry(n, False)
        for n in self._id_names:
            rs.show_geometry(n, True)
        try:
            self._scene_camera(intr, world_from_camera, far)
            img = np.asarray(self._r.render_to_image()).astype(np.uint16)
        finally:
            for n in self._id_names:
                rs.show_geometry(n, False)
            for n in self._names:
                rs.show_geometry(n, True)
        return img[..., 0] + (img[..., 1] << 8)

    def _check(self, intr: Intrinsics) -> None:
        if (intr.width, intr.height) != (self.width, self.height):
            raise RenderUnavailable(
                f"this process's renderer renders {self.width}×{self.height}; a {intr.width}×{intr.height} "
                "image needs a new process (Open3D allows one offscreen renderer per process)"
            )

    # ------------------------------------------------------------ other geometry
    def render_geometries(self, geometries, cameras, *, far: float = 1.0e5, background=(1.0, 1.0, 1.0, 1.0),
                          sun_direction=(-0.3, -0.4, -1.0), sun_lux: float = 90000.0,
                          line_width: float = 2.0, exact: bool = False) -> list[np.ndarray]:
        """(H, W, 3) uint8 images of ready-made Open3D geometries, one per camera:
        the pose viewer's overview, drawn by this process's one renderer.

        geometries : (name, legacy geometry, "mesh" | "line") in the frame the
            cameras are given in (the viewer's local frame); meshes are lit
            (defaultLit, their vertex colours), lines unlit.
        cameras : (Intrinsics at this renderer's size, (4, 4) world_from_camera).
        The look: Open3D's default view with a plain background and a sun, no
        lamps; ``exact``: meshes unlit in their vertex colours as given, with the
        dataset's view (no tone mapping, one sample: render larger and shrink to
        smooth edges). Whatever scene was loaded is unloaded (load one again to
        render frames); the dataset's exact view is restored afterwards.
        """
        for intr, _ in cameras:
            self._check(intr)
        rs = self._r.scene
        self._clear()
        lit, line = self._rendering.MaterialRecord(), self._rendering.MaterialRecord()
        lit.shader, line.shader, line.line_width = "defaultUnlit" if exact else "defaultLit", "unlitLine", line_width
        try:
            self._dataset_view(exact)
            for name, g, kind in geometries:
                rs.add_geometry(name, g, lit if kind == "mesh" else line)
            rs.set_background(list(background))
            rs.scene.set_sun_light(list(sun_direction), [1.0, 1.0, 1.0], sun_lux)
            rs.scene.enable_sun_light(not exact)
            images = []
            for intr, pose in cameras:
                self._camera(intr, np.asarray(pose, dtype=np.float64), far, np.zeros(3))
                images.append(np.asarray(self._r.render_to_image()).copy())
        finally:
            rs.clear_geometry()
            self._dataset_view(True)
        return images

    def close(self) -> None:
        if getattr(self, "_r", None) is not None:
            self._clear()
            self._r = None


_RENDERER: Renderer | None = None


def get_renderer(width: int, height: int) -> Renderer:
    """The process's one renderer, created on first call."""
    global _RENDERER
    if _RENDERER is None:
        _RENDERER = Renderer(width, height)
        atexit.register(_shutdown)
    elif (_RENDERER.width, _RENDERER.height) != (width, height):
        raise RenderUnavailable(
            f"this process's renderer renders {_RENDERER.width}×{_RENDERER.height}; a {width}×{height} "
            "image needs a new process (Open3D allows one offscreen renderer per process)"
        )
    return _RENDERER


def renderer_size() -> tuple[int, int] | None:
    """(width, height) of this process's renderer; None before one was made."""
    return None if _RENDERER is None else (_RENDERER.width, _RENDERER.height)


def _shutdown() -> None:
    global _RENDERER
    if _RENDERER is not None:
        _RENDERER.close()  # geometry out before the renderer goes
        _RENDERER = None


def render_size(cfg) -> tuple[int, int]:
    """(width, height) a config's frames are rendered at: the image's, or with
    camera.distortion the wide pinhole source the RGB is remapped from."""
    cam = cfg.camera
    if cam.distortion is None:
        return cam.width, cam.height
    from ..scene.variation import intrinsics_of
    from .lens import source_camera

    src = source_camera(intrinsics_of(cfg), cam.distortion)
    return src.width, src.height


def renderer_for(cfg, scene: Scene, variation: int = 0, plan=None) -> Renderer:
    """The process's renderer with scene variation ``variation`` loaded: its
    seeded looks and lighting (cfg: a validated Config; plan: a
    scene.segments.SegmentPlan to cull by, or None), at :func:`render_size`."""
    r = get_renderer(*render_size(cfg))
    r.load(scene, *scene_appearance(cfg, scene, variation), plan=plan)
    return r
