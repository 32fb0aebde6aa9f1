"""The only user of Open3D's OffscreenRenderer: RGB (and an exact ID pass)
from the same K and world→camera extrinsic as the raycaster.

Rules this module keeps (measured in ../shared/open3d-facts.md):

* one renderer per process, created on first use and reused for every view
  and scene variation (Filament's engine is a process-wide singleton: a second
  renderer, or rebinding one, crashes); its image size is fixed then;
* geometry is removed before the renderer goes (at interpreter exit);
* ``setup_camera(K, extrinsic, W, H)`` gets exactly the raycaster's K (pixel
  centres at +0.5) and extrinsic; the near plane it hard-codes (0.1 m) is
  replaced with ``camera.set_projection`` so nothing the raycaster sees is
  clipped;
* geometry and camera are given relative to the scene's float64 local origin.
"""

from __future__ import annotations

import atexit
import contextlib
import os
import shutil
import sys
import tempfile
from dataclasses import dataclass

import numpy as np

from .errors import MineO3DError
from .scene.materials import Look
from .types import Intrinsics, Scene

MAX_LAMPS = 200  # Filament's scene holds a bounded number of lights
NEAR_M = 0.001  # 1 mm: a camera 1 cm from a wall still sees it (the raycaster has no near plane)


def ensure_runtime_dir() -> str | None:
    """Mesa complains on stderr without XDG_RUNTIME_DIR: give it a private one.
    Returns the directory made (to remove at exit), or None."""
    if os.environ.get("XDG_RUNTIME_DIR"):
        return None
    path = tempfile.mkdtemp(prefix="mine_o3d-xdg-")
    os.environ["XDG_RUNTIME_DIR"] = path
    atexit.register(shutil.rmtree, path, True)
    return path


@contextlib.contextmanager
def _quiet_fds():
    """Send the process's stdout/stderr file descriptors to a temporary file
    (C++ code writes there directly); yields that file for error messages."""
    sys.stdout.flush()
    sys.stderr.flush()
    saved = os.dup(1), os.dup(2)
    with tempfile.TemporaryFile(mode="w+") as sink:
        os.dup2(sink.fileno(), 1)
        os.dup2(sink.fileno(), 2)
        try:
            yield sink
        finally:
            os.dup2(saved[0], 1)
            os.dup2(saved[1], 2)
            os.close(saved[0])
            os.close(saved[1])
            sink.seek(0)


class RenderUnavailable(MineO3DError):
    """Open3D's offscreen renderer could not start here."""


@dataclass(frozen=True)
class Light:
    kind: str  # "point" (tunnel lamp); the cap lamp is implicit
    position: np.ndarray  # world, metres
    color: tuple[float, float, float]
    intensity: float
    station: float = 0.0  # metres along the centreline, for culling


@dataclass(frozen=True)
class Lighting:
    cap_lamp_intensity: float
    cap_lamp_color: tuple[float, float, float]
    ambient: float  # indirect light intensity
    lamps: tuple[Light, ...]


def kelvin_to_rgb(k: float) -> tuple[float, float, float]:
    """Approximate colour of a black body at ``k`` kelvin (Tanner Helland's fit), 0-1."""
    t = k / 100.0
    r = 1.0 if t <= 66 else np.clip(329.698727446 * (t - 60) ** -0.1332047592 / 255, 0, 1)
    g = np.clip((99.4708025861 * np.log(t) - 161.1195681661) / 255, 0, 1) if t <= 66 else np.clip(288.1221695283 * (t - 60) ** -0.0755148492 / 255, 0, 1)
    b = 1.0 if t >= 66 else (0.0 if t <= 19 else np.clip((138.5177312231 * np.log(t - 10) - 305.0447927307) / 255, 0, 1))
    return float(r), float(g), float(b)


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
            with _quiet_fds() as chatter:  # Filament prints its start-up banner on stdout
                self._r = rendering.OffscreenRenderer(width, height)
        except Exception as err:  # noqa: BLE001 - any failure here means "no backend"
            said = chatter.read() if "chatter" in locals() else ""
            raise RenderUnavailable(
                f"Open3D's offscreen renderer could not start ({err}{'; ' + said.strip()[-300:] if said.strip() else ''}); "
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
        self._cap_intensity = 0.0
        view = self._r.scene.view
        view.set_post_processing(False)  # no tone-mapped blur across edges; IDs exact
        view.set_antialiasing(False)
        view.set_ambient_occlusion(False)
        view.set_shadowing(False, view.ShadowType.PCF)
        view.set_sample_count(1)
        self._r.scene.set_background([0.0, 0.0, 0.0, 1.0])
        self._r.scene.scene.enable_sun_light(False)

    # ------------------------------------------------------------ scene
    def load(self, scene: Scene, looks: dict[int, Look], lighting: Lighting, plan=None) -> None:
        """Swap in a scene: its geometry with materials, and its lights.

        plan : a label.SegmentPlan to cull by; then each object goes in as one
        piece per stretch, and :meth:`show_window` picks what is drawn (and
        which tunnel lamps are lit: Filament holds a bounded number of lights).
        """
        import open3d as o3d

        rs = self._r.scene
        self._clear()
        origin = scene.local_origin
        self._plan, self._lighting, self._shown, self._lamp_names = plan, lighting, set(), []
        self._scene = scene
        self._pieces: dict[int, list[str]] = {}
        for i, obj in enumerate(scene.objects):
            v = obj.mesh.vertices - origin
            t = obj.mesh.triangles
            full = o3d.geometry.TriangleMesh(o3d.utility.Vector3dVector(v), o3d.utility.Vector3iVector(t.astype(np.int32)))
            full.compute_vertex_normals()  # on the whole mesh: no shading seams between pieces
            look = looks[obj.id]
            mat = self._rendering.MaterialRecord()
            mat.shader = "defaultLit"
            mat.albedo_img = o3d.geometry.Image(np.ascontiguousarray(look.albedo))
            mat.base_roughness = look.roughness
            mat.base_metallic = look.metallic
            if plan is None:
                if obj.mesh.uvs is not None:
                    full.triangle_uvs = o3d.utility.Vector2dVector(obj.mesh.uvs[t].reshape(-1, 2))
                name = f"obj{obj.id}"
                rs.add_geometry(name, full, mat)
                self._names.append(name)
                continue
            normals = np.asarray(full.vertex_normals)
            for k, tri_idx in plan.pieces[i].items():
                sub = t[tri_idx]
                used, inverse = np.unique(sub, return_inverse=True)
                m = o3d.geometry.TriangleMesh(o3d.utility.Vector3dVector(v[used]),
                                              o3d.utility.Vector3iVector(inverse.reshape(-1, 3).astype(np.int32)))
                m.vertex_normals = o3d.utility.Vector3dVector(normals[used])
                if obj.mesh.uvs is not None:
                    m.triangle_uvs = o3d.utility.Vector2dVector(obj.mesh.uvs[sub].reshape(-1, 2))
                name = f"obj{obj.id}_s{k}"
                rs.add_geometry(name, m, mat)
                rs.show_geometry(name, False)
                self._names.append(name)
                self._pieces.setdefault(k, []).append(name)
        rs.scene.enable_indirect_light(True)
        rs.scene.set_indirect_light_intensity(lighting.ambient)
        if plan is None:
            if len(lighting.lamps) > MAX_LAMPS:
                raise RenderUnavailable(
                    f"{len(lighting.lamps)} tunnel lamps exceed what the renderer holds at once ({MAX_LAMPS}); "
                    "set tunnel.cull_segment_m so that only nearby lamps are lit"
                )
            self._set_lamps(lighting.lamps)
        rs.scene.add_spot_light("caplamp", list(lighting.cap_lamp_color), [0.0, 0.0, 0.0], [0.0, 0.0, 1.0],
                                lighting.cap_lamp_intensity, 40.0, np.radians(12), np.radians(35), False)
        self._lights.append("caplamp")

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
        a, b = lo * self._plan.length, (hi + 1) * self._plan.length
        self._set_lamps([lamp for lamp in self._lighting.lamps if a <= lamp.station <= b])

    def _clear(self) -> None:
        rs = self._r.scene
        for n in self._lights:
            rs.scene.remove_light(n)
        rs.clear_geometry()
        self._names, self._id_names, self._lights, self._lamp_names = [], [], [], []

    # ------------------------------------------------------------ views
    def _camera(self, intr: Intrinsics, world_from_camera: np.ndarray, far: float) -> None:
        assert self._scene is not None, "load a scene first"
        local = world_from_camera.copy()
        local[:3, 3] -= self._scene.local_origin
        extrinsic = np.linalg.inv(local)
        self._r.setup_camera(intr.matrix, extrinsic, intr.width, intr.height)
        self._r.scene.camera.set_projection(intr.matrix, NEAR_M, far, float(intr.width), float(intr.height))
        if "caplamp" in self._lights:
            self._r.scene.scene.update_light_position("caplamp", list(local[:3, 3]))
            self._r.scene.scene.update_light_direction("caplamp", list(local[:3, 2]))

    def render(self, intr: Intrinsics, world_from_camera: np.ndarray, far: float = 1000.0) -> np.ndarray:
        """(H, W, 3) uint8 RGB."""
        self._check(intr)
        self._camera(intr, world_from_camera, far)
        return np.asarray(self._r.render_to_image()).copy()

    def render_depth(self, intr: Intrinsics, world_from_camera: np.ndarray, far: float = 1000.0) -> np.ndarray:
        """(H, W) float32 view-space z-depth in metres (inf = background)."""
        self._check(intr)
        self._camera(intr, world_from_camera, far)
        return np.asarray(self._r.render_to_depth_image(z_in_view_space=True)).copy()

    def render_ids(self, intr: Intrinsics, world_from_camera: np.ndarray, far: float = 1000.0) -> np.ndarray:
        """(H, W) uint16 instance ids from an unlit flat-colour pass (0 = background):
        ids in per-vertex colours, white base colour, no post-processing, one sample."""
        import open3d as o3d

        self._check(intr)
        rs = self._r.scene
        if not self._id_names:
            mat = self._rendering.MaterialRecord()
            mat.shader = "defaultUnlit"
            for obj in self._scene.objects:
                m = o3d.geometry.TriangleMesh(
                    o3d.utility.Vector3dVector(obj.mesh.vertices - self._scene.local_origin),
                    o3d.utility.Vector3iVector(obj.mesh.triangles.astype(np.int32)),
                )
                rgb = np.array([obj.id & 255, (obj.id >> 8) & 255, 0], dtype=np.float64) / 255.0
                m.vertex_colors = o3d.utility.Vector3dVector(np.tile(rgb, (len(obj.mesh.vertices), 1)))
                name = f"id{obj.id}"
                rs.add_geometry(name, m, mat)
                self._id_names.append(name)
        for n in self._names:
            rs.show_geometry(n, False)
        for n in self._id_names:
            rs.show_geometry(n, True)
        try:
            self._camera(intr, world_from_camera, far)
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


def _shutdown() -> None:
    global _RENDERER
    if _RENDERER is not None:
        _RENDERER.close()  # geometry out before the renderer goes
        _RENDERER = None


def plan_lighting(cfg, scene: Scene, rng: np.random.Generator) -> Lighting:
    """Cap lamp, sparse wall lamps at random spacing, intensity and colour
    temperature, low ambient; some variations dim. cfg: config.LightingConfig."""
    dim = cfg.dim_factor if rng.random() < cfg.dim_probability else 1.0
    samples, profile = scene.samples, scene.profile
    lamps = []
    s = float(rng.uniform(2.0, cfg.lamp_spacing_m[1]))
    side = 1 if rng.random() < 0.5 else -1
    z = 0.85 * profile.wall_height
    y = float(profile.half_width(np.array(z))) - 0.15
    while s < samples.length - 1.0:
        p, _, n, b = (a[0] for a in samples.frame_at(np.array([s])))
        lamps.append(Light("point", p + side * y * n + z * b, kelvin_to_rgb(rng.uniform(*cfg.lamp_kelvin)),
                           dim * float(rng.uniform(*cfg.lamp_intensity)), s))
        s += float(rng.uniform(*cfg.lamp_spacing_m))
        side = -side
    return Lighting(
        cap_lamp_intensity=dim * float(rng.uniform(*cfg.cap_lamp_intensity)),
        cap_lamp_color=kelvin_to_rgb(5500.0),
        ambient=dim * float(rng.uniform(*cfg.ambient)),
        lamps=tuple(lamps),
    )


def renderer_for(cfg, scene: Scene, variation: int = 0, plan=None) -> Renderer:
    """The process's renderer with scene variation ``variation`` loaded: its
    seeded looks and lighting (cfg: a validated Config)."""
    from .scene.build import STREAM_LOOKS, rng_for
    from .scene.materials import scene_looks

    r = get_renderer(cfg.camera.width, cfg.camera.height)
    rng = rng_for(cfg.seed, variation, STREAM_LOOKS)
    r.load(scene, scene_looks(rng, scene), plan_lighting(cfg.lighting, scene, rng), plan=plan)
    return r
