"""map.png: the fused surface coloured by its distance to the GT meshes,
rendered by the process's one offscreen renderer (mine_o3d.sensors.render) from an
oblique camera fitted to the map, with the walked path, a colour scale and the
surface coverage per class (drawn with OpenCV).

Surfaces more than HEAD_CLEARANCE_M above the nearest camera position are cut
away (the roof would hide the floor and the equipment). Colours: OpenCV's
turbo map from 0 (dark blue) to 2τ and beyond (dark red), shaded by the
surface's angle to the view (1 facing the camera, SHADE_FLOOR edge-on) and
rendered unlit, so that a colour's hue is its error. Where the process
already holds a renderer of another size (Open3D allows one per process), the
view is rendered in a spawned process of its own.
"""

from __future__ import annotations

import multiprocessing
import sys
from pathlib import Path

import cv2
import numpy as np

from ..core.errors import OutputError
from ..core.geometry import camera_rotation
from ..core.types import Intrinsics, Mesh
from ..sensors.render import RenderUnavailable, renderer_size

VIEW_SIZE = (960, 640)  # the view's pixels in the picture
SUPERSAMPLE = 2  # rendered at twice the size (the renderer is made at that size) and shrunk: smooth edges
PANEL_W, BARS_W = 170, 460  # colour scale and coverage bars, right of the view
VFOV_DEG = 40.0
ELEVATION_DEG = 55.0  # the camera looks down at this angle, across the map's long axis
HEAD_CLEARANCE_M = 1.0
SHADE_FLOOR = 0.35
FIT_MARGIN = 0.92  # the map fills this share of the view's half-width or half-height
INK, GREY = (0, 0, 0), (150, 150, 150)
FONT = cv2.FONT_HERSHEY_SIMPLEX


def palette() -> np.ndarray:
    """(256, 3) uint8 RGB of the error colours, 0 → 2τ."""
    return cv2.applyColorMap(np.arange(256, dtype=np.uint8)[:, None], cv2.COLORMAP_TURBO)[:, 0, ::-1].copy()


def error_rgb(error: np.ndarray, tau: float) -> np.ndarray:
    """(n, 3) uint8 RGB of distances ``error`` (metres), clipped at 2τ."""
    x = np.nan_to_num(np.asarray(error, dtype=np.float64) / (2.0 * tau), nan=1.0, posinf=1.0)
    return palette()[np.rint(np.clip(x, 0.0, 1.0) * 255).astype(np.int64)]


def cut_away(vertices: np.ndarray, triangles: np.ndarray, path: np.ndarray) -> np.ndarray:
    """Indices of the triangles none of whose corners is HEAD_CLEARANCE_M above the nearest point of
    ``path`` (k, 3) (measured in x, y); all of them when that would leave none."""
    from scipy.spatial import cKDTree

    _, near = cKDTree(path[:, :2]).query(vertices[:, :2])
    high = vertices[:, 2] > path[near, 2] + HEAD_CLEARANCE_M
    keep = np.flatnonzero(~high[triangles].any(axis=1))
    return keep if len(keep) else np.arange(len(triangles))


def fit_camera(points: np.ndarray, size: tuple[int, int] = VIEW_SIZE) -> tuple[Intrinsics, np.ndarray]:
    """(Intrinsics, world_from_camera) of an oblique view of ``points`` (n, 3): looking down at
    ELEVATION_DEG across their long horizontal axis, at the distance that just fits them all."""
    w, h = size
    f = (h / 2.0) / np.tan(np.radians(VFOV_DEG) / 2.0)
    intr = Intrinsics(w, h, float(f), float(f), w / 2.0, h / 2.0)
    lo, hi = points.min(0), points.max(0)
    centre = (lo + hi) / 2.0
    xy = points[:, :2] - centre[:2]
    _, _, vt = np.linalg.svd(xy.T @ xy)
    axis = vt[0] * (1.0 if vt[0][int(np.argmax(np.abs(vt[0])))] > 0 else -1.0)  # a fixed sign
    side = np.array([-axis[1], axis[0]])
    el = np.radians(ELEVATION_DEG)
    forward = np.array([np.cos(el) * side[0], np.cos(el) * side[1], -np.sin(el)])
    rot = camera_rotation(forward, np.array([0.0, 0.0, 1.0]))
    c = (points - centre) @ rot  # camera-frame offsets from the centre
    tx, ty = FIT_MARGIN * (w / 2.0) / f, FIT_MARGIN * (h / 2.0) / f
    dist = max(float(np.max(np.abs(c[:, 0]) / tx - c[:, 2])), float(np.max(np.abs(c[:, 1]) / ty - c[:, 2])), 1.0)
    pose = np.eye(4)
    pose[:3, :3], pose[:3, 3] = rot, centre - dist * forward
    return intr, pose


def shaded(rgb: np.ndarray, normals: np.ndarray, forward: np.ndarray) -> np.ndarray:
    """(n, 3) float64 0-1 colours: ``rgb`` uint8 times SHADE_FLOOR + (1 − SHADE_FLOOR)·|n · view direction|."""
    k = SHADE_FLOOR + (1.0 - SHADE_FLOOR) * np.abs(normals @ forward)
    return rgb.astype(np.float64) / 255.0 * k[:, None]


def render_view(vertices: np.ndarray, triangles: np.ndarray, rgb: np.ndarray, intr: Intrinsics,
                pose: np.ndarray, here: bool = False) -> np.ndarray:
    """(H, W, 3) uint8 RGB of the mesh (local frame) in its vertex colours ``rgb`` (uint8), shaded, from ``pose``.
    Rendered by this process's renderer where it has the size needed, or where there is none yet and ``here``
    (the process is a command of its own, free to make its renderer that size); else by a spawned process's."""
    size, want = renderer_size(), (intr.width * SUPERSAMPLE, intr.height * SUPERSAMPLE)
    if size == want or (size is None and here):
        return _render_here(vertices, triangles, rgb, intr, pose)
    from concurrent.futures import ProcessPoolExecutor
    from concurrent.futures.process import BrokenProcessPool

    try:  # an executor, not a Pool: a worker that dies is an error here, not a worker started again
        with ProcessPoolExecutor(1, mp_context=multiprocessing.get_context("spawn")) as pool:
            return pool.submit(_render_here, vertices, triangles, rgb, intr, pose).result()
    except BrokenProcessPool as err:
        raise RenderUnavailable(f"the process rendering the map's view ended early ({err})") from None


def _render_here(vertices, triangles, rgb, intr, pose) -> np.ndarray:
    import open3d as o3d

    from ..core.o3d_convert import legacy_mesh
    from ..sensors.render import get_renderer

    mesh = legacy_mesh(Mesh(vertices, triangles))
    mesh.compute_vertex_normals()
    mesh.vertex_colors = o3d.utility.Vector3dVector(shaded(rgb, np.asarray(mesh.vertex_normals), pose[:3, 2]))
    s = SUPERSAMPLE
    big = Intrinsics(intr.width * s, intr.height * s, intr.fx * s, intr.fy * s, intr.cx * s, intr.cy * s)
    image = get_renderer(big.width, big.height).render_geometries([("map", mesh, "mesh")], [(big, pose)],
                                                                  background=(1.0, 1.0, 1.0, 1.0), exact=True)[0]
    return cv2.resize(image, (intr.width, intr.height), interpolation=cv2.INTER_AREA)


def _project(intr: Intrinsics, pose: np.ndarray, points: np.ndarray) -> np.ndarray:
    """(k, 2) int32 pixel positions (OpenCV drawing coordinates) of world points in front of the camera."""
    c = (points - pose[:3, 3]) @ pose[:3, :3]
    c = c[c[:, 2] > 1e-6]
    uv = np.column_stack([intr.fx * c[:, 0] / c[:, 2] + intr.cx, intr.fy * c[:, 1] / c[:, 2] + intr.cy]) - 0.5
    return np.rint(np.clip(uv, -1e4, 1e4)).astype(np.int32)


def _scale_panel(height: int, tau: float) -> np.ndarray:
    """The colour scale: 0 at the bottom, 2τ (and beyond) at the top, ticks at 0, τ/2, τ, 3τ/2, 2τ."""
    panel = np.full((height, PANEL_W, 3), 255, np.uint8)
    top, bottom, x0, x1 = 70, height - 40, 20, 55
    ramp = palette()[np.linspace(255, 0, bottom - top).astype(np.int64)]
    panel[top:bottom, x0:x1] = ramp[:, None, :]
    cv2.rectangle(panel, (x0, top), (x1 - 1, bottom - 1), INK, 1)
    cv2.putText(panel, "distance", (10, 30), FONT, 0.55, INK, 1, cv2.LINE_AA)
    cv2.putText(panel, "to GT, mm", (10, 52), FONT, 0.55, INK, 1, cv2.LINE_AA)
    for k in range(5):
        y = int(round(bottom - 1 - k / 4 * (bottom - top - 1)))
        cv2.line(panel, (x1, y), (x1 + 6, y), INK, 1)
        label = f"{k / 2 * tau * 1000:.0f}" + ("+" if k == 4 else "") + ("  = tau" if k == 2 else "")
        cv2.putText(panel, label, (x1 + 10, y + 5), FONT, 0.45, INK, 1, cv2.LINE_AA)
    return panel


def _bars_panel(height: int, coverage: dict) -> np.ndarray:
    """Horizontal bars: the share of each class's surface within τ of the map."""
    panel = np.full((height, BARS_W, 3), 255, np.uint8)
    cv2.putText(panel, "coverage per class", (20, 30), FONT, 0.65, INK, 1, cv2.LINE_AA)
    cv2.putText(panel, "(share of its surface within tau)", (20, 52), FONT, 0.45, INK, 1, cv2.LINE_AA)
    names = list(coverage)
    left, right, top = 170, BARS_W - 60, 75
    step = min(40, (height - top - 30) // max(len(names), 1))
    for i, name in enumerate(names):
        y = top + i * step
        share = float(np.clip(coverage[name], 0.0, 1.0))
        cv2.putText(panel, name[:18], (10, y + step // 2 + 4), FONT, 0.45, INK, 1, cv2.LINE_AA)
        cv2.rectangle(panel, (left, y + 4), (right, y + step - 4), GREY, 1)
        cv2.rectangle(panel, (left, y + 4), (left + int(round(share * (right - left))), y + step - 4), (31, 119, 180),
                      -1)
        cv2.putText(panel, f"{share:.2f}", (right + 6, y + step // 2 + 4), FONT, 0.45, INK, 1, cv2.LINE_AA)
    return panel


def write_picture(path: Path, mesh, error: np.ndarray, tau: float, gt_path: np.ndarray, est_path: np.ndarray | None,
                  coverage: dict, here: bool = False) -> tuple[Intrinsics, np.ndarray]:
    """``mesh``: the fused surface (legacy, local frame); ``error`` (n,) each vertex's distance to GT, metres;
    ``gt_path`` / ``est_path`` (k, 3) camera positions in the same frame (est: None with GT poses); ``here``:
    see :func:`render_view`. Returns the view's camera (Intrinsics, world_from_camera), the picture's left part."""
    v, t = np.asarray(mesh.vertices), np.asarray(mesh.triangles)
    keep = cut_away(v, t, gt_path)
    shown = [v[np.unique(t[keep])], gt_path] + ([] if est_path is None else [est_path])
    intr, pose = fit_camera(np.concatenate(shown))
    try:
        view = np.ascontiguousarray(render_view(v, t[keep], error_rgb(error, tau), intr, pose, here)[..., ::-1])
    except RenderUnavailable as err:  # the metrics and files stand without the view: say so in its place
        print(f"warning: map.png without the rendered view: {err}", file=sys.stderr)
        view = np.full((intr.height, intr.width, 3), 235, np.uint8)
        cv2.putText(view, "Open3D's offscreen renderer could not start here", (12, intr.height // 2), FONT, 0.7,
                    INK, 1, cv2.LINE_AA)
    for pts, colour in ((est_path, (255, 0, 255)), (gt_path, INK)):  # the ground truth on top
        if pts is not None and len(pts) > 1:
            cv2.polylines(view, [_project(intr, pose, pts)], False, colour, 2, cv2.LINE_AA)
    cv2.putText(view, "fused surface, roof cut away: distance to GT", (12, 28), FONT, 0.7, INK, 2, cv2.LINE_AA)
    legend = "path: ground truth (black)" + ("" if est_path is None else ", poses fused with (magenta)")
    cv2.putText(view, legend, (12, intr.height - 14), FONT, 0.55, INK, 1, cv2.LINE_AA)
    sheet = np.hstack([view, _scale_panel(intr.height, tau)[..., ::-1], _bars_panel(intr.height, coverage)[..., ::-1]])
    if not cv2.imwrite(str(path), sheet):
        raise OutputError(f"{path}: the map picture could not be written")
    return intr, pose
