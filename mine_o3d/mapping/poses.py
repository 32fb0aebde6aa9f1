"""Trajectories for mapping: TUM files, a seeded drift model, ATE and RPE.

Poses are ``world_from_camera`` (n, 4, 4) float64 in the OpenCV optical frame
(docs/conventions.md). ATE and RPE follow the definitions of the TUM RGB-D
benchmark as evo implements them (a test checks against evo to 1e-6): ATE is
the RMSE of the position differences, RPE the RMSE of the translation of
``(gt_i⁻¹ gt_j)⁻¹ (est_i⁻¹ est_j)`` over every frame pair ``j = i + delta``
(evo's ``--all_pairs``).
RPE over travelled distance is KITTI's odometry score (Geiger et al. 2012):
from every frame, the segment to the first frame more than ``delta_m`` further
along the GT path; its translation error in % and rotation error in degrees,
both per metre of that segment's GT path length, averaged over the segments.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..core.errors import OutputError
from ..core.geometry import matrix_from_quat, quat_from_matrix, rot_z, se3_inverse_batch
from ..core.seeds import STREAM_MAP_DRIFT, run_rng


def read_tum(path: Path) -> tuple[np.ndarray, np.ndarray]:
    """A TUM trajectory → (times (n,) float64, world_from_camera (n, 4, 4)); a
    malformed line is an OutputError naming the file and line."""
    times, poses = [], []
    try:
        text = Path(path).read_text(encoding="ascii")
    except (OSError, UnicodeDecodeError) as err:
        raise OutputError(f"{path}: cannot be read as a TUM trajectory ({err}); re-run the walk") from None
    for n, line in enumerate(text.splitlines(), 1):
        if not line.strip() or line.startswith("#"):
            continue
        try:
            v = [float(x) for x in line.split()]
        except ValueError:
            v = []
        if len(v) != 8 or not np.all(np.isfinite(v)) or np.linalg.norm(v[4:]) < 1e-9:
            raise OutputError(f"{path}:{n}: expected 'timestamp tx ty tz qx qy qz qw' (8 finite numbers)")
        m = np.eye(4)
        m[:3, :3] = matrix_from_quat(np.array(v[4:]))
        m[:3, 3] = v[1:4]
        times.append(v[0])
        poses.append(m)
    if not poses:
        raise OutputError(f"{path}: holds no poses; re-run the walk")
    return np.array(times), np.array(poses)


def write_tum(path: Path, times: np.ndarray, world_from_camera: np.ndarray, title: str) -> None:
    """TUM ``timestamp tx ty tz qx qy qz qw`` (9 decimals), as groundtruth.txt."""
    lines = [f"# {title} (mine_o3d): camera-to-world, OpenCV optical frame", "# timestamp tx ty tz qx qy qz qw"]
    for t, m in zip(times, world_from_camera):
        q = quat_from_matrix(m[:3, :3])
        x, y, z = m[:3, 3]
        lines.append(f"{t:.6f} {x:.9f} {y:.9f} {z:.9f} {q[0]:.9f} {q[1]:.9f} {q[2]:.9f} {q[3]:.9f}")
    Path(path).write_text("\n".join(lines) + "\n", encoding="ascii")


@dataclass(frozen=True)
class Drift:
    """Odometry-like drift: the true frame-to-frame motion applied to the
    estimate, plus a random walk in position (``position_m_per_sqrt_s``: std of
    each axis's increment per √second) and heading about world +z
    (``heading_deg_per_sqrt_s``), from ``seed``."""

    position_m_per_sqrt_s: float = 0.02
    heading_deg_per_sqrt_s: float = 0.5
    seed: int = 0


def drifted(times: np.ndarray, world_from_camera: np.ndarray, drift: Drift) -> np.ndarray:
    """The poses a drifting estimator reports: the first pose is exact; each
    later one is the previous estimate moved by the true relative motion, then
    shifted by a position step and turned by a heading step about world +z
    through the camera centre. The same seed draws the same unit noise, so
    larger rates give proportionally larger drift."""
    gt = np.asarray(world_from_camera, dtype=np.float64)
    rng = run_rng(drift.seed, STREAM_MAP_DRIFT)
    unit = rng.standard_normal((len(gt), 4))
    est = gt.copy()
    inv = se3_inverse_batch(gt)
    for k in range(1, len(gt)):
        sq = np.sqrt(max(float(times[k] - times[k - 1]), 0.0))
        m = est[k - 1] @ inv[k - 1] @ gt[k]
        turn = np.eye(4)
        turn[:3, :3] = rot_z(np.radians(drift.heading_deg_per_sqrt_s) * sq * unit[k, 3])
        c = m[:3, 3].copy()
        m[:3, 3] = 0.0
        m = turn @ m
        m[:3, 3] = c + drift.position_m_per_sqrt_s * sq * unit[k, :3]
        est[k] = m
    return est


def ate_rmse(gt: np.ndarray, est: np.ndarray, align: bool = False) -> float:
    """Absolute trajectory error, metres: RMSE of the camera-centre differences
    (``align``: after the least-squares rigid alignment of est onto gt, Umeyama 1991)."""
    p, q = np.asarray(gt)[:, :3, 3], np.asarray(est)[:, :3, 3]
    if align:
        r, t = rigid_alignment(q, p)
        q = q @ r.T + t
    return float(np.sqrt(np.mean(np.sum((p - q) ** 2, axis=1))))


def rigid_alignment(src: np.ndarray, dst: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(R, t) minimising Σ‖R·src + t − dst‖² (Umeyama, without scale); (n, 3) each."""
    ms, md = src.mean(0), dst.mean(0)
    u, _, vt = np.linalg.svd((dst - md).T @ (src - ms))
    s = np.eye(3)
    s[2, 2] = np.sign(np.linalg.det(u @ vt)) or 1.0
    r = u @ s @ vt
    return r, md - r @ ms


RPE_FRAMES = (1, 5, 10, 30)  # frame deltas reported (those shorter than the run)
RPE_METRES = (1.0, 10.0)  # travelled-distance deltas reported (those the GT path is long enough for)


def _pair_errors(gt: np.ndarray, est: np.ndarray, i: np.ndarray, j: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(translation metres, rotation degrees) of ``(gt_i⁻¹ gt_j)⁻¹ (est_i⁻¹ est_j)`` per pair."""
    err = se3_inverse_batch(se3_inverse_batch(gt[i]) @ gt[j]) @ (se3_inverse_batch(est[i]) @ est[j])
    cos = np.clip((np.trace(err[:, :3, :3], axis1=1, axis2=2) - 1.0) / 2.0, -1.0, 1.0)
    return np.linalg.norm(err[:, :3, 3], axis=1), np.degrees(np.arccos(cos))


def rpe(gt: np.ndarray, est: np.ndarray, delta: int = 1) -> dict:
    """Relative pose error over frame pairs ``delta`` apart: translation RMSE
    (metres) and rotation RMSE (degrees)."""
    gt, est = np.asarray(gt), np.asarray(est)
    if len(gt) <= delta:
        return {"delta_frames": delta, "trans_rmse_m": 0.0, "rot_rmse_deg": 0.0, "pairs": 0}
    i = np.arange(len(gt) - delta)
    trans, rot = _pair_errors(gt, est, i, i + delta)
    return {"delta_frames": delta, "trans_rmse_m": float(np.sqrt(np.mean(trans**2))),
            "rot_rmse_deg": float(np.sqrt(np.mean(rot**2))), "pairs": int(len(i))}


def rpe_distance(gt: np.ndarray, est: np.ndarray, delta_m: float) -> dict | None:
    """KITTI-style RPE over ``delta_m`` metres of GT travel (module docstring): ``trans_pct`` (% of the
    distance) and ``rot_deg_per_m``, means over ``segments``; None when the GT path is not that long."""
    gt, est = np.asarray(gt), np.asarray(est)
    path = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(gt[:, :3, 3], axis=0), axis=1))])
    j = np.searchsorted(path, path + delta_m, side="right")  # the first frame strictly beyond delta_m
    i = np.flatnonzero(j < len(gt))
    if len(i) == 0:
        return None
    j = j[i]
    length = path[j] - path[i]
    trans, rot = _pair_errors(gt, est, i, j)
    return {"delta_m": float(delta_m), "trans_pct": float(np.mean(100.0 * trans / length)),
            "rot_deg_per_m": float(np.mean(rot / length)), "segments": int(len(i))}


def rpe_table(gt: np.ndarray, est: np.ndarray) -> dict:
    """RPE at every delta of RPE_FRAMES shorter than the run and RPE_METRES the GT path holds."""
    by_m = [rpe_distance(gt, est, d) for d in RPE_METRES]
    return {"frames": [rpe(gt, est, d) for d in RPE_FRAMES if d < len(gt)], "metres": [r for r in by_m if r]}


def read_lidar_list(root: Path) -> tuple[np.ndarray, np.ndarray, tuple[int, ...]]:
    """A scene's LiDAR scans: (n,) start times and (n, 4, 4) world_from_lidar of lidar_poses.txt, and the
    number of each scan's file in lidar.txt (lidar/<number>.ply), checked to agree."""
    times, poses = read_tum(root / "lidar_poses.txt")
    numbers = []
    for n, line in enumerate((root / "lidar.txt").read_text(encoding="ascii").splitlines(), 1):
        if line.strip() and not line.startswith("#"):
            stem = line.split()[-1].rsplit("/", 1)[-1].removesuffix(".ply")
            if not stem.isdigit():
                raise OutputError(f"{root / 'lidar.txt'}:{n}: expected 'timestamp lidar/<number>.ply'")
            numbers.append(int(stem))
    if len(numbers) != len(times):
        raise OutputError(f"{root}: lidar.txt lists {len(numbers)} scans but lidar_poses.txt {len(times)}; re-run "
                          "the walk")
    return times, poses, tuple(numbers)
