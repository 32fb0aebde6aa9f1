"""A point-cloud map from a scene's LiDAR scans (``python -m mine_o3d.map
--source lidar``): the scans in the world frame under ground-truth or
drifting poses, optionally registered scan to map by point-to-plane ICP,
voxel-averaged, and scored like a fused depth map (mapping/metrics.py).

- Poses are ``world_from_lidar`` (lidar_poses.txt) in the scene's local frame.
  ``noisy`` applies the drift model of mapping/poses.py to them.
- ``icp``: scan k is registered against the map of scans 0 … k−1 (thinned to
  one point per voxel, normals from its neighbours) with Open3D's
  point-to-plane ICP, starting from the last registered pose moved by the
  prior's (GT or noisy) relative motion; the first scan keeps its prior pose.
- The map: every return's world point, averaged per ``voxel`` cube, with the
  class most returns in that cube carry (ties: the smaller id).
- Observed GT surface: the scans' returns under GT poses (exact hits on the
  meshes; sweeping scans deskewed through the true poses, to about a centimetre),
  one per half voxel; completeness and recall are measured on it.
- Sweeping scans are deskewed (mapping/deskew.py) unless ``deskew`` is off:
  under the GT motion with GT poses; under a drifting prior's motion, its
  rotation from the walk's measured gyroscope where the walk has an IMU (and
  ``imu`` is on); ``icp`` registers the deskewed scans.
"""

from __future__ import annotations

import json
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np
import open3d as o3d

from ..core.errors import OutputError
from ..core.geometry import se3_inverse_batch
from ..dataset.reader import read_json
from .dataset import read_meshes, scene_names
from .deskew import deskew, deskew_knots, deskew_rotations, gyro_rotations, period_motions, true_knots
from .fusion import to_world, voxel_key
from .metrics import _thin, score_points
from .poses import Drift, ate_rmse, drifted, read_lidar_list, read_tum, rpe

# ICP (:func:`icp`): correspondences within 4 voxels, Tukey's robust loss at 1 voxel (returns of surfaces
# the map has not seen yet are outliers, not constraints), at most 50 Gauss-Newton steps. With Open3D's
# registration_icp the same choice gave ATE 0.025 m on the first 10 scans of trajectories/mapping.yaml
# from ground-truth poses (0.036 m by plain least squares at 2 voxels), but its poses differed in the last
# bits from run to run (it sums the normal equations across threads in no fixed order): this one sums
# them with numpy in a fixed order, so the same input gives the same map.
ICP_DISTANCE_VOXELS = 4.0
ICP_KERNEL_VOXELS = 1.0
ICP_ITERATIONS = 50
NORMAL_MAX_GAP = 0.2  # range-image neighbours farther apart than this share of the range: a depth edge


@dataclass(frozen=True)
class LidarScene:
    """A scene's scans: ``poses`` (n, 4, 4) world_from_lidar in the local frame (world − ``origin``), ``frames``
    the frame index of each scan (its file lidar/<frame>.ply), ``info`` lidar.json."""

    root: Path
    name: str
    origin: np.ndarray
    times: np.ndarray
    poses: np.ndarray
    frames: list
    info: dict

    @property
    def timed(self) -> bool:
        """Whether the scans sweep (each point in the LiDAR frame of its own ``time``)."""
        return bool(self.info.get("motion_distortion", False))

    def scan(self, i: int, max_range: float | None = None, times: bool = False) -> tuple[np.ndarray, ...]:
        """Scan ``i``'s returns within ``max_range``: ((n, 3) float64 LiDAR-frame points, (n,) category ids,
        (n,) rings), and with ``times`` their (n,) times from the scan's start (zeros for one-pose scans)."""
        path = self.root / "lidar" / f"{self.frames[i]:06d}.ply"
        pc = o3d.t.io.read_point_cloud(str(path))
        if not all(k in pc.point for k in ("positions", "range", "ring", "class_id")):
            raise OutputError(f"{path}: not a mine_o3d LiDAR scan (positions, range, ring and class_id); re-run the "
                              "walk")
        xyz = pc.point.positions.numpy().astype(np.float64)
        cls = pc.point["class_id"].numpy().ravel().astype(np.int64)
        ring = pc.point["ring"].numpy().ravel().astype(np.int64)
        t = pc.point["time"].numpy().ravel().astype(np.float64) if "time" in pc.point else np.zeros(len(xyz))
        if max_range is not None:
            keep = pc.point["range"].numpy().ravel() <= max_range
            xyz, cls, ring, t = xyz[keep], cls[keep], ring[keep], t[keep]
        return (xyz, cls, ring, t) if times else (xyz, cls, ring)

    def meshes(self):
        return read_meshes(self.root, self.origin)

    def knots(self) -> tuple[np.ndarray, np.ndarray]:
        """Every true world_from_lidar of the scene (local frame), sorted by time: the scans' starts and the
        camera's frames through the mount (mapping/deskew.py, :func:`true_knots`)."""
        frame_times, world_from_camera = read_tum(self.root / "groundtruth.txt")
        world_from_camera = world_from_camera.copy()
        world_from_camera[:, :3, 3] -= self.origin
        return true_knots(self.times, self.poses, frame_times, world_from_camera,
                          np.array(self.info["camera_from_lidar"], dtype=np.float64))

    def gyro(self) -> tuple[np.ndarray, np.ndarray, np.ndarray] | None:
        """The walk's IMU, if it has one: (m,) sample times, (m, 3) measured angular rates (IMU frame) and the
        (3, 3) rotation lidar_from_imu; None without imu.csv."""
        if not (self.root / "imu.csv").is_file():
            return None
        from .scene_files import read_imu_csv

        names, rows = read_imu_csv(self.root / "imu.csv")
        try:
            t, gyro = rows[:, names.index("t_s")], rows[:, [names.index(f"gyro_meas_{a}") for a in "xyz"]]
        except ValueError:
            raise OutputError(f"{self.root / 'imu.csv'}: no t_s and gyro_meas_x/y/z columns; re-run the walk") from None
        if not (self.root / "imu.json").is_file():
            raise OutputError(f"{self.root / 'imu.json'}: missing beside imu.csv; re-run the walk")
        mount = np.array(read_json(self.root / "imu.json")["camera_from_imu"], dtype=np.float64)
        return t, gyro, (np.linalg.inv(np.array(self.info["camera_from_lidar"], dtype=np.float64)) @ mount)[:3, :3]


def load_lidar_scene(out: Path, name: str) -> LidarScene:
    """Scene ``name``'s scans; a scene without them (or without meshes) is an OutputError saying what to enable."""
    root = Path(out) / "scenes" / name
    if not (root / "camera.json").is_file():
        have = ", ".join(scene_names(out)) or "none"
        raise OutputError(f"{root}: no such scene in a mine_o3d dataset (scenes: {have}); pass --scene NAME")
    needs = (("lidar.json", "a lidar: section"), ("lidar.txt", "a lidar: section"),
             ("lidar_poses.txt", "a lidar: section"), ("meshes/instances.json", "outputs.meshes: true"))
    for need, key in needs:
        if not (root / need).is_file():
            raise OutputError(f"{root / need}: missing; LiDAR mapping needs {key} in the walk's YAML")
    origin = np.array(read_json(root / "camera.json")["local_origin"], dtype=np.float64)
    times, poses, frames = read_lidar_list(root)
    poses = poses.copy()
    poses[:, :3, 3] -= origin
    return LidarScene(root, name, origin, times, poses, list(frames), read_json(root / "lidar.json"))


@dataclass(frozen=True)
class LidarMapOptions:
    """``voxel``, ``tau`` (default 2 voxels) and ``max_range`` (default: every return) in metres; ``frames``:
    the first N scans after ``stride`` (None = all)."""

    voxel: float = 0.05
    tau: float | None = None
    max_range: float | None = None
    poses: str = "gt"
    drift: Drift = field(default_factory=Drift)
    icp: bool = False
    seed: int = 0
    frames: int | None = None
    stride: int = 1
    deskew: bool = True
    imu: bool = True


@dataclass
class LidarMapResult:
    points: np.ndarray  # (n, 3) map points, local frame
    classes: np.ndarray  # (n,) category id of each
    metrics: dict
    poses: np.ndarray  # (k, 4, 4) world_from_lidar of the scans used, local frame
    times: np.ndarray  # (k,) their timestamps


def voxel_average(points: np.ndarray, classes: np.ndarray, voxel: float) -> tuple[np.ndarray, np.ndarray]:
    """One point per ``voxel`` cube: the mean of its points, and the class most of them carry (ties: the
    smaller id); in key order (deterministic)."""
    keys = voxel_key(points, voxel)
    uniq, inv = np.unique(keys, return_inverse=True)
    counts = np.bincount(inv, minlength=len(uniq)).astype(np.float64)
    mean = np.stack([np.bincount(inv, weights=points[:, i], minlength=len(uniq)) for i in range(3)], 1)
    pair, votes = np.unique(inv.astype(np.int64) << 8 | classes.astype(np.int64), return_counts=True)
    cell, cls = pair >> 8, pair & 255
    order = np.lexsort((cls, -votes, cell))  # per cube: most votes first, then the smaller id
    first = np.ones(len(order), bool)
    first[1:] = cell[order][1:] != cell[order][:-1]
    winner = np.zeros(len(uniq), np.int64)
    winner[cell[order][first]] = cls[order][first]
    return mean / counts[:, None], winner


def scan_normals(xyz: np.ndarray, ring: np.ndarray, channels: int, azimuth_step_deg: float) -> np.ndarray:
    """(n, 3) unit normals of a scan's returns from its range image (rings × azimuths): the cross product of
    the neighbours' differences along the ring and across rings (central where both neighbours returned,
    else one-sided); zero where a direction has no neighbour or the neighbours lie farther apart than
    ``NORMAL_MAX_GAP`` × range (a depth edge). Unlike normals from nearby points, these exist on one scan,
    whose rings are lines."""
    azimuths = int(round(360.0 / azimuth_step_deg))
    az = np.mod(np.rint(np.degrees(np.arctan2(xyz[:, 1], xyz[:, 0])) / azimuth_step_deg).astype(np.int64), azimuths)
    grid = np.full((channels + 2, azimuths, 3), np.nan)  # a row of nothing below and above the rings
    grid[ring + 1, az] = xyz
    rng = np.linalg.norm(xyz, axis=1)[:, None]
    r = ring + 1

    def difference(a: np.ndarray, b: np.ndarray) -> np.ndarray:
        """Central difference b − a where both exist, else one-sided against the point itself."""
        central = b - a
        d = np.where(np.isnan(central), np.where(np.isnan(b), xyz - a, b - xyz), central)
        return np.where(np.linalg.norm(d, axis=1, keepdims=True) <= NORMAL_MAX_GAP * rng, d, np.nan)

    along = difference(grid[r, (az - 1) % azimuths], grid[r, (az + 1) % azimuths])
    across = difference(grid[r - 1, az], grid[r + 1, az])
    n = np.cross(along, across)
    norm = np.linalg.norm(n, axis=1, keepdims=True)
    ok = np.isfinite(norm) & (norm > 1e-12)
    return np.where(ok, n / np.where(ok, norm, 1.0), 0.0)


def _world(pose: np.ndarray, xyz: np.ndarray) -> np.ndarray:
    return to_world(pose, xyz[:, 0], xyz[:, 1], xyz[:, 2])


def _thin_index(points: np.ndarray, cell: float) -> np.ndarray:
    """Indices of the first point of each ``cell``-sized cube, in order."""
    _, first = np.unique(voxel_key(points, cell), return_index=True)
    return np.sort(first)


def icp(source: np.ndarray, target, normals: np.ndarray, init: np.ndarray, voxel: float) -> tuple[np.ndarray, dict]:
    """Point-to-plane ICP of ``source`` (n, 3) onto a map (``target``: a cKDTree of its points, ``normals``
    (m, 3) theirs) from ``init`` (4, 4): Gauss–Newton on the plane distances of the correspondences within
    ICP_DISTANCE_VOXELS, weighted by Tukey's biweight at ICP_KERNEL_VOXELS. Returns the pose and the share of
    source points with a correspondence (``fitness``) and their RMS plane distance (``inlier_rmse_m``)."""
    from scipy.spatial.transform import Rotation

    pose, k = init.copy(), ICP_KERNEL_VOXELS * voxel
    for _ in range(ICP_ITERATIONS):
        p = source @ pose[:3, :3].T + pose[:3, 3]
        dist, j = target.query(p, k=1, distance_upper_bound=ICP_DISTANCE_VOXELS * voxel)
        ok = np.isfinite(dist)
        if ok.sum() < 6:
            break
        p, n = p[ok], normals[j[ok]]
        r = np.einsum("ij,ij->i", p - target.data[j[ok]], n)
        w = np.where(np.abs(r) < k, (1.0 - (r / k) ** 2) ** 2, 0.0)
        jac = np.hstack([np.cross(p, n), n])  # d r / d(rotation vector, translation), applied on the left
        step = np.linalg.lstsq(jac.T @ (jac * w[:, None]), -jac.T @ (w * r), rcond=None)[0]
        delta = np.eye(4)
        delta[:3, :3], delta[:3, 3] = Rotation.from_rotvec(step[:3]).as_matrix(), step[3:]
        pose = delta @ pose
        if np.linalg.norm(step) < 1e-7:
            break
    p = source @ pose[:3, :3].T + pose[:3, 3]
    dist, j = target.query(p, k=1, distance_upper_bound=ICP_DISTANCE_VOXELS * voxel)
    ok = np.isfinite(dist)
    r = np.einsum("ij,ij->i", p[ok] - target.data[j[ok]], normals[j[ok]]) if ok.any() else np.zeros(1)
    return pose, {"fitness": float(ok.mean()) if len(ok) else 0.0, "inlier_rmse_m": float(np.sqrt(np.mean(r**2)))}


def register(scans: list[tuple[np.ndarray, np.ndarray]], prior: np.ndarray, voxel: float
             ) -> tuple[np.ndarray, list[dict]]:
    """Scan-to-map registration (module docstring): ``scans`` (LiDAR-frame points, their normals from
    :func:`scan_normals`), ``prior`` (n, 4, 4) world_from_lidar. Returns the registered poses and, per scan
    after the first, :func:`icp`'s fitness and inlier RMSE."""
    est, stats = prior.copy(), []
    inv = se3_inverse_batch(prior)
    pts, nrm = np.zeros((0, 3)), np.zeros((0, 3))
    for k, (xyz, normals) in enumerate(scans):
        if k > 0 and len(pts) >= 6 and len(xyz):
            init = est[k - 1] @ inv[k - 1] @ prior[k]
            est[k], st = icp(xyz[_thin_index(xyz, voxel)], _kdtree(pts), nrm, init, voxel)
            st["failed"] = not (st["fitness"] > 0 and np.all(np.isfinite(est[k])))
            if st["failed"]:
                est[k] = init
            stats.append(st)
        elif k > 0:
            est[k] = est[k - 1] @ inv[k - 1] @ prior[k]
            stats.append({"fitness": 0.0, "inlier_rmse_m": 0.0, "failed": True})
        has = np.any(normals != 0, axis=1)
        pts = np.concatenate([pts, _world(est[k], xyz[has])])
        nrm = np.concatenate([nrm, normals[has] @ est[k][:3, :3].T])
        keep = _thin_index(pts, voxel)
        pts, nrm = pts[keep], nrm[keep]
    return est, stats


def map_lidar(data: LidarScene, opts: LidarMapOptions) -> LidarMapResult:
    """Accumulate ``data``'s scans under ``opts`` into a point-cloud map and score it against the GT meshes."""
    if opts.poses not in ("gt", "noisy"):
        raise OutputError(f"--source lidar maps with --poses gt or noisy (add --icp to register the scans), "
                          f"not {opts.poses}")
    idx = list(range(0, len(data.times), opts.stride))[: opts.frames]
    gt, times = data.poses[idx], data.times[idx]
    timed = [data.scan(i, opts.max_range, times=True) for i in idx]
    if sum(len(xyz) for xyz, *_ in timed) == 0:
        fix = f" within {opts.max_range} m; raise --max-range" if opts.max_range else "; re-run the walk"
        raise OutputError(f"{data.root}: the scans hold no returns{fix}")
    prior = gt if opts.poses == "gt" else drifted(times, gt, opts.drift)
    extra = {} if opts.poses == "gt" else {"drift": asdict(opts.drift)}
    scans = truth = [s[:3] for s in timed]
    if data.timed:  # each point into its scan's start frame (mapping/deskew.py)
        extra["deskew"] = opts.deskew
        knot_times, knot_poses = data.knots()
        truth = [(deskew_knots(xyz, t, float(data.times[i]), knot_times, knot_poses), c, r)
                 for i, (xyz, c, r, t) in zip(idx, timed)]
        gyro = data.gyro() if opts.deskew and opts.imu and opts.poses != "gt" else None
        if opts.deskew:
            extra["deskew_rotation"] = "truth" if opts.poses == "gt" else "imu" if gyro else "poses"
            scans = truth if opts.poses == "gt" else _deskewed(timed, prior, times, data.info, gyro)
    poses = prior
    if opts.icp:
        channels, step = int(data.info["channels"]), float(data.info["azimuth_step_deg"])
        poses, stats = register([(xyz, scan_normals(xyz, ring, channels, step)) for xyz, _, ring in scans], prior,
                                opts.voxel)
        extra.update(icp_fitness_mean=float(np.mean([s["fitness"] for s in stats])) if stats else 1.0,
                     icp_inlier_rmse_mean_m=float(np.mean([s["inlier_rmse_m"] for s in stats])) if stats else 0.0,
                     icp_failures=int(sum(s["failed"] for s in stats)),
                     prior_ate_rmse_m=ate_rmse(gt, prior))
    pts = np.concatenate([_world(p, xyz) for p, (xyz, _, _) in zip(poses, scans)])
    cls = np.concatenate([c for _, c, _ in scans])
    points, classes = voxel_average(pts, cls, opts.voxel)
    observed = _thin(np.concatenate([_world(p, xyz) for p, (xyz, _, _) in zip(gt, truth)]), opts.voxel / 2)
    tree = _kdtree(points)
    tau = 2 * opts.voxel if opts.tau is None else opts.tau
    m = score_points(points, lambda q: tree.query(q, k=1)[0], data.meshes(), observed, tau, opts.seed, classes)
    m.pop("_accuracy")
    m.update(extra, scene=data.name, frames=len(idx), voxel_m=opts.voxel,
             max_range_m=opts.max_range if opts.max_range is not None else data.info["max_range_m"],
             poses=opts.poses, icp=opts.icp, sensor="lidar", lidar=data.info["name"], seed=opts.seed)
    if opts.poses != "gt" or opts.icp:
        m.update(ate_rmse_m=ate_rmse(gt, poses), ate_aligned_rmse_m=ate_rmse(gt, poses, align=True),
                 rpe=rpe(gt, poses, 1))
    return LidarMapResult(points, classes, m, poses, times)


def _deskewed(timed: list, poses: np.ndarray, times: np.ndarray, info: dict, gyro=None) -> list:
    """(points, classes, rings) of each timed scan in its start frame under the motion of ``poses``, with the
    rotation from the IMU where ``gyro`` (:meth:`LidarScene.gyro`) is given."""
    period = 1.0 / float(info["rate_hz"])
    rotvec, trans = period_motions(poses, times, period)
    if gyro is None:
        return [(deskew(xyz, t, period, rotvec[k], trans[k]), c, r) for k, (xyz, c, r, t) in enumerate(timed)]
    return [(deskew_rotations(xyz, t, period, gyro_rotations(*gyro, float(times[k]), period), trans[k]), c, r)
            for k, (xyz, c, r, t) in enumerate(timed)]


def _kdtree(points: np.ndarray):
    from scipy.spatial import cKDTree

    return cKDTree(points)


def write_lidar_map(out: Path, res: LidarMapResult, origin: np.ndarray, dataset: str) -> dict:
    """fused.ply (the map's points and category ids, world frame), metrics.json, report.md and, unless the
    poses are GT, poses_<noisy|icp>.txt into the folder ``out`` (new, empty)."""
    from ..dataset.writers.lidar import write_lidar_poses

    m = dict(res.metrics, dataset=dataset)
    pc = o3d.t.geometry.PointCloud(o3d.core.Tensor(res.points + origin))
    pc.point["class_id"] = o3d.core.Tensor(res.classes.astype(np.uint8)[:, None])
    if not o3d.t.io.write_point_cloud(str(out / "fused.ply"), pc, write_ascii=False):
        raise OutputError(f"{out / 'fused.ply'}: Open3D could not write the map")
    (out / "metrics.json").write_text(json.dumps(m, indent=2, sort_keys=True, allow_nan=False) + "\n")
    if m["icp"] or m["poses"] != "gt":
        world = res.poses.copy()
        world[:, :3, 3] += origin
        write_lidar_poses(out / f"poses_{'icp' if m['icp'] else m['poses']}.txt", res.times, world)
    (out / "report.md").write_text(report(m), encoding="utf-8")
    return m


def report(m: dict) -> str:
    """report.md of a LiDAR map."""
    how = f"**{m['poses']}** poses" + (", registered scan to map by point-to-plane ICP" if m["icp"] else "")
    lines = [f"# LiDAR mapping report: {m['dataset']} / {m['scene']}", "",
             f"{m['frames']} scans of the {m['lidar']}-channel LiDAR (up to {m['max_range_m']} m) accumulated with "
             f"{how}, averaged in {m['voxel_m']} m voxels.", "", "| metric | value |", "|---|---|",
             f"| accuracy (map → GT), mean / median | {m['accuracy_m']['mean']:.4f} / {m['accuracy_m']['median']:.4f}"
             " m |",
             f"| completeness (observed GT → map), mean / median | {m['completeness_m']['mean']:.4f} / "
             f"{m['completeness_m']['median']:.4f} m |",
             f"| precision / recall / F-score at τ = {m['tau_m']:.3f} m | {m['precision']:.3f} / {m['recall']:.3f} / "
             f"{m['fscore']:.3f} |",
             f"| semantic accuracy (point class = nearest GT class) | {m['semantic_accuracy']:.3f} |"]
    if "ate_rmse_m" in m:
        lines += [f"| ATE RMSE (unaligned / rigidly aligned) | {m['ate_rmse_m']:.4f} / {m['ate_aligned_rmse_m']:.4f}"
                  " m |", f"| RPE RMSE, 1 scan | {m['rpe']['trans_rmse_m']:.4f} m / {m['rpe']['rot_rmse_deg']:.3f}° |"]
    if "prior_ate_rmse_m" in m:
        lines.append(f"| ATE RMSE of the prior poses (before ICP) | {m['prior_ate_rmse_m']:.4f} m |")
    lines += ["", "| class | coverage |", "|---|---|"]
    lines += [f"| {k} | {v:.3f} |" for k, v in m["coverage_per_class"].items()]
    return "\n".join(lines) + "\n"
