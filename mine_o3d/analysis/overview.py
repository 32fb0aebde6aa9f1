"""Looking at a walk from outside: the scene, the path and a frustum at
every pose, as a self-contained plotly page (``scene.html``) and as
offscreen-rendered bird's-eye and oblique views (``overview.png``)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

FRUSTUM_SCALE_M = 0.6


def frustum_corners(intr, world_from_camera: np.ndarray, scale: float = FRUSTUM_SCALE_M) -> np.ndarray:
    """(5, 3) world points: apex (camera centre), then the image corners at depth ``scale``."""
    k = intr.matrix
    px = np.array([[0, 0], [intr.width, 0], [intr.width, intr.height], [0, intr.height]], dtype=float)
    rays = np.column_stack([(px[:, 0] - k[0, 2]) / k[0, 0], (px[:, 1] - k[1, 2]) / k[1, 1], np.ones(4)]) * scale
    pts = np.vstack([np.zeros(3), rays])
    return pts @ world_from_camera[:3, :3].T + world_from_camera[:3, 3]


FRUSTUM_EDGES = ((0, 1), (0, 2), (0, 3), (0, 4), (1, 2), (2, 3), (3, 4), (4, 1))


def write_html(path: Path, scene, traj, intr) -> int:
    """Self-contained plotly page; returns the number of frustums drawn."""
    import plotly.graph_objects as go

    o = scene.local_origin
    data = []
    for obj in scene.objects:
        if obj.class_name == "roof":
            continue
        v = obj.mesh.vertices - o
        t = obj.mesh.triangles
        r, g, b = scene.classes.by_name[obj.class_name].color
        data.append(go.Mesh3d(x=v[:, 0], y=v[:, 1], z=v[:, 2], i=t[:, 0], j=t[:, 1], k=t[:, 2],
                              color=f"rgb({r},{g},{b})", opacity=0.35 if obj.class_name in ("floor", "wall") else 1.0,
                              name=obj.name, hoverinfo="name", flatshading=True))
    p = traj.world_from_camera[:, :3, 3] - o
    data.append(go.Scatter3d(x=p[:, 0], y=p[:, 1], z=p[:, 2], mode="lines", line={"color": "black", "width": 4},
                             name="path"))
    for k, pose in enumerate(traj.world_from_camera):
        c = frustum_corners(intr, pose) - o
        xs, ys, zs = [], [], []
        for a, b in FRUSTUM_EDGES:
            xs += [c[a, 0], c[b, 0], None]
            ys += [c[a, 1], c[b, 1], None]
            zs += [c[a, 2], c[b, 2], None]
        data.append(go.Scatter3d(x=xs, y=ys, z=zs, mode="lines", line={"color": "crimson", "width": 2},
                                 name=f"frustum {k}", showlegend=False, hoverinfo="name"))
    fig = go.Figure(data=data)
    fig.update_layout(scene={"aspectmode": "data"}, margin={"l": 0, "r": 0, "t": 30, "b": 0},
                      title=f"{scene.name}: {len(traj.times)} poses (local frame, origin {o.tolist()})")
    # After plotting, the page names itself after what it drew (read by the Chromium test).
    post = ("var gd = document.getElementById('{plot_id}');"
            "var n = gd.data.filter(function (t) { return (t.name || '').indexOf('frustum') === 0; }).length;"
            "var gl = document.querySelectorAll('canvas').length;"
            "document.title = 'frustums:' + n + ' canvases:' + gl;")
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.write_html(str(path), include_plotlyjs=True, full_html=True, post_script=post)
    return len(traj.times)


# ---------------------------------------------------------------- PNG (offscreen)
def overview_geometries(scene, traj, intr, skip=("roof",)):
    """(name, Open3D geometry, "mesh" | "line") in the scene's local frame:
    the objects coloured by class, the walking path and a frustum per pose."""
    from ..core.o3d_convert import legacy_lines, legacy_mesh

    o = scene.local_origin
    out = []
    for obj in scene.objects:
        if obj.class_name in skip:
            continue
        m = legacy_mesh(obj.mesh, o, color=np.array(scene.classes.by_name[obj.class_name].color) / 255.0)
        m.compute_vertex_normals()
        out.append((obj.name, m, "mesh"))
    p = traj.world_from_camera[:, :3, 3] - o
    out.append(("path", legacy_lines(p, np.column_stack([np.arange(len(p) - 1), np.arange(1, len(p))]), [0.05, 0.05,
                                                                                                         0.05]),
                "line"))
    pts, lines = [], []
    for pose in traj.world_from_camera:
        c = frustum_corners(intr, pose) - o
        base = len(pts) * 5
        pts.append(c)
        lines += [(base + a, base + b) for a, b in FRUSTUM_EDGES]
    out.append(("frustums", legacy_lines(np.vstack(pts), np.array(lines), [0.85, 0.1, 0.2]), "line"))
    return out


OVERVIEW_SIZE = (900, 600)  # pixels per view: the size this process's one renderer is made at
OVERVIEW_VFOV_DEG = 45.0


def overview_cameras(scene, traj, size=OVERVIEW_SIZE) -> list:
    """(Intrinsics, world_from_camera in the local frame) of the bird's eye and
    the oblique view, both looking at the centre of the walked path."""
    from ..core.geometry import camera_rotation
    from ..core.types import Intrinsics

    w, h = size
    f = (h / 2.0) / np.tan(np.radians(OVERVIEW_VFOV_DEG) / 2.0)
    intr = Intrinsics(w, h, float(f), float(f), w / 2.0, h / 2.0)
    p = traj.world_from_camera[:, :3, 3] - scene.local_origin
    lo, hi = p.min(0), p.max(0)
    centre = (lo + hi) / 2
    extent = float(np.max(hi - lo)) + 10
    cameras = []
    for eye, up in ((centre + [0, 0, 1.25 * extent], [0, 1, 0]), (centre + np.array([-0.45, -0.55, 0.4]) * extent,
                                                                  [0, 0, 1])):
        pose = np.eye(4)
        pose[:3, :3] = camera_rotation(centre - eye, np.asarray(up, dtype=np.float64))
        pose[:3, 3] = eye
        cameras.append((intr, pose))
    return cameras


def write_overview_png(path: Path, scene, traj, intr, size=OVERVIEW_SIZE) -> None:
    """Bird's eye and oblique view side by side, drawn by the process's one
    renderer (mine_o3d.sensors.render) at ``size`` per view."""
    import cv2

    from ..sensors.render import get_renderer

    r = get_renderer(*size)
    views = r.render_geometries(overview_geometries(scene, traj, intr, skip=("roof", "wall")),
                                overview_cameras(scene, traj, size))
    sheet = np.hstack(views)
    cv2.putText(sheet, "bird's eye", (10, 24), cv2.FONT_HERSHEY_SIMPLEX, 0.7, (0, 0, 0), 2)
    cv2.putText(sheet, f"oblique - {len(traj.times)} poses, path black, frustums "
                       "red", (size[0] + 10, 24), cv2.FONT_HERSHEY_SIMPLEX, 0.7, (0, 0, 0), 2)
    path.parent.mkdir(parents=True, exist_ok=True)
    cv2.imwrite(str(path), cv2.cvtColor(sheet, cv2.COLOR_RGB2BGR))


# ---------------------------------------------------------------- interactive
