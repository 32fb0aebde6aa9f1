"""The camera of a scene and its walk: ``camera.json`` (intrinsics of the
image and the ray grid, lens, depth encoding), ``groundtruth.txt`` (TUM
poses) and ``trajectory.json`` (Open3D's camera trajectory). Always written."""

from __future__ import annotations

from pathlib import Path

from ..dataset.writers.files import write_json
from ..dataset.writers.o3d_trajectory import write_open3d_trajectory
from ..dataset.writers.tum import write_groundtruth
from .base import Product


def camera_record(cfg, intr, scene) -> dict:
    """camera.json's content for ``intr`` (image intrinsics) and ``scene``."""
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


class Camera(Product):
    name = "camera"
    doc = ("`scenes/<s>/camera.json`, `groundtruth.txt` (TUM, world_from_camera), `trajectory.json` (Open3D's "
           "PinholeCameraTrajectory)")
    order = 0

    @classmethod
    def enabled(cls, cfg) -> bool:
        return True

    def scene_files(self, tmp: Path, variation) -> list[str]:
        sdir = Path(tmp) / self.info.scene_dir()
        traj = variation.walk
        write_json(sdir / "camera.json", camera_record(self.cfg, variation.intrinsics, variation.scene), indent=2)
        write_groundtruth(sdir / "groundtruth.txt", traj.times, traj.world_from_camera)
        write_open3d_trajectory(sdir / "trajectory.json", variation.intrinsics, traj.world_from_camera)
        return [f"{self.info.scene_dir()}/{n}" for n in ("camera.json", "groundtruth.txt", "trajectory.json")]


PRODUCT = Camera
