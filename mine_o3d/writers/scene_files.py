"""The files of one scene variation that do not depend on its frames: the
camera, the poses (TUM and Open3D's trajectory), the file lists and the meshes."""

from __future__ import annotations

from pathlib import Path

from ..config import Config
from ..types import Intrinsics, Scene
from ..variation import Variation
from .files import write_json
from .meshes import write_meshes
from .o3d_trajectory import write_open3d_trajectory
from .tum import write_file_list, write_groundtruth

# per-frame folders of a scene and the output that asks for each
FRAME_FOLDERS = (("labels", "labels"), ("classes", "labels"), ("depth", "depth"), ("normals", "normals"),
                 ("rgb", "rgb"), ("coverage", "coverage"))


def camera_record(cfg: Config, intr: Intrinsics, scene: Scene) -> dict:
    cols, rows = cfg.grid
    g = intr.scaled(cols, rows)
    return {
        "convention": "pixel centres at (u + 0.5, v + 0.5), as Open3D's raycaster and renderer; "
        "'opencv' holds the same camera with integer pixel centres (cx - 0.5, cy - 0.5)",
        "width": intr.width,
        "height": intr.height,
        "fx": intr.fx,
        "fy": intr.fy,
        "cx": intr.cx,
        "cy": intr.cy,
        "K": intr.matrix.tolist(),
        "opencv": {"fx": intr.fx, "fy": intr.fy, "cx": intr.cx - 0.5, "cy": intr.cy - 0.5,
                   "K": intr.opencv_matrix.tolist()},
        "hfov_deg": cfg.camera.hfov_deg,
        "grid": {"cols": cols, "rows": rows, "fx": g.fx, "fy": g.fy, "cx": g.cx, "cy": g.cy, "K": g.matrix.tolist(),
                 "supersample": cfg.camera.supersample},
        **({"distortion": list(cfg.camera.distortion),
            "distortion_model": "OpenCV's [k1, k2, p1, p2, k3] on normalised coordinates: cv2.projectPoints and "
            "cv2.undistortPoints take it with opencv.K (or grid K, less 0.5 in cx and cy, for the grid); "
            "depth is z-depth along each pixel centre's undistorted ray"}
           if cfg.camera.distortion is not None else {}),
        "depth_scale": cfg.camera.depth_scale,
        **({"depth_sensor": cfg.camera.depth_sensor.model_dump(mode="json"),
            "depth_gt": "depth_gt/<frame>.png: the raycast depth; depth/ holds the sensor's"}
           if cfg.camera.depth_sensor.model != "ideal" else {}),
        "depth_unit": "uint16 PNG value / depth_scale = z-depth in metres along the optical axis; "
        "0 = no hit or beyond max_depth_m",
        "max_depth_m": cfg.camera.max_depth_m,
        "local_origin": scene.local_origin.tolist(),
        "pose_convention": "world_from_camera, OpenCV optical frame (x right, y down, z forward), metres",
    }


def write_scene_files(tmp: Path, cfg: Config, var: Variation) -> list[str]:
    """Write variation ``var``'s scene files under ``tmp/scenes/<name>/`` (and
    make its per-frame folders); returns the files written, relative to ``tmp``."""
    o, traj, scene, intr = cfg.outputs, var.walk, var.scene, var.intrinsics
    sdir = Path(tmp) / "scenes" / scene.name
    sdir.mkdir(parents=True, exist_ok=True)
    for sub, output in FRAME_FOLDERS:
        if getattr(o, output):
            (sdir / sub).mkdir(exist_ok=True)
    if o.depth and cfg.camera.depth_sensor.model != "ideal":
        (sdir / "depth_gt").mkdir(exist_ok=True)  # the raycast depth beside the sensor's
    if o.panoptic:
        (Path(tmp) / "panoptic").mkdir(exist_ok=True)
    stems = [f"{f:06d}.png" for f in range(len(traj.times))]
    written = [sdir / "camera.json", sdir / "groundtruth.txt", sdir / "trajectory.json"]
    write_json(written[0], camera_record(cfg, intr, scene), indent=2)
    write_groundtruth(written[1], traj.times, traj.world_from_camera)
    write_open3d_trajectory(written[2], intr, traj.world_from_camera)
    if o.depth:
        written.append(sdir / "depth.txt")
        write_file_list(written[-1], "depth", traj.times, [f"depth/{s}" for s in stems])
    if o.rgb:
        written.append(sdir / "rgb.txt")
        suffix = ".jpg" if o.jpeg_quality else ".png"
        write_file_list(written[-1], "color", traj.times, [f"rgb/{f:06d}{suffix}" for f in range(len(traj.times))])
    if cfg.lidar is not None:
        from ..lidar_scans import write_lidar_files

        written += write_lidar_files(cfg, sdir, traj.times, traj.world_from_camera)
    if o.meshes:
        index = write_meshes(sdir / "meshes", scene)
        written.append(sdir / "meshes" / "instances.json")
        write_json(written[-1], {"local_origin": scene.local_origin.tolist(), "instances": index}, indent=2)
        written += [sdir / entry["file"] for entry in index]
    return [p.relative_to(tmp).as_posix() for p in written]
