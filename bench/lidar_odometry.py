"""KISS-ICP (a LiDAR odometry) on the bundled mapping drive and on a
deliberately degenerate one → the ``lidar-odometry`` block of docs/mapping.md.

    python bench/lidar_odometry.py [--frames 600]

Walks trajectories/mapping.yaml (bare rock, a 32-channel LiDAR sweeping at
10 Hz) and its degenerate copy (the smooth design profile and the 16-channel
preset: a tube with nothing to hold the odometry along its axis), LiDAR and
meshes only, exports each as KITTI (``python -m mine_o3d.export kitti``: scans
motion-compensated under the true motion, as KITTI's are) and runs KISS-ICP
(``pip install kiss-icp``; its default configuration: voxel = max range / 100,
one thread) on three inputs: the KITTI scans (its KITTI setting, no deskew),
the walk's timed scans as they are, and the timed scans with KISS-ICP's own
constant-velocity deskew, and the timed scans deskewed before KISS-ICP sees them
by the walk's IMU (``imu:``; the measured gyroscope's rotation over the sweep,
KISS-ICP's last translation), as LiDAR-inertial front ends deskew. ATE: RMSE
after the rigid alignment, against the
scans' true poses (for KISS-ICP's deskew, at each scan's end, where its
deskew puts the scan: its 1.3 release deskews to the last point's time).
"""

from __future__ import annotations

import argparse
import shutil
import tempfile
import time
from pathlib import Path

import numpy as np
import yaml
from report import ROOT, provenance, table, update_section

from mine_o3d.config import parse_config
from mine_o3d.mapping.lidar_map import load_lidar_scene
from mine_o3d.mapping.poses import ate_rmse
from mine_o3d.run.pipeline import run

DRIVES = {"mapping.yaml (bare rock, 32 channels)": {},
          "degenerate (smooth design profile, 16 channels)": {"rock": None, "preset": 16}}


def config(frames: int, changes: dict) -> dict:
    cfg = yaml.safe_load((ROOT / "trajectories" / "mapping.yaml").read_text())
    cfg["trajectory"]["frames"] = frames
    cfg["outputs"] = {"rgb": False, "labels": False, "depth": False, "coco": False, "panoptic": False, "meshes": True}
    if "rock" in changes:
        cfg["tunnel"].pop("rock")
    if "preset" in changes:
        cfg["lidar"]["preset"] = changes["preset"]
    return cfg


def kiss_config(deskew: bool):
    """KISS-ICP's default configuration (voxel = max range / 100, its parser's rule) on one thread."""
    from kiss_icp.config import KISSConfig

    cfg = KISSConfig()
    cfg.data.deskew = deskew
    cfg.mapping.voxel_size = cfg.data.max_range / 100.0
    cfg.registration.max_num_threads = 1
    return cfg


def head_turning(scene, period: float) -> tuple[float, float]:
    """(median rotation over one sweep, degrees; median change of that rotation from one sweep to the next, as
    a share of it), from the true scan-start poses: what a constant-velocity deskew has to predict."""
    from mine_o3d.mapping.deskew import period_motions

    w = period_motions(scene.poses, scene.times, period)[0][:-1]
    size = np.linalg.norm(w, axis=1)
    return float(np.degrees(np.median(size))), float(np.median(np.linalg.norm(np.diff(w, axis=0), axis=1) / size[1:]))


def kiss_imu(scene, timed, period: float) -> tuple[np.ndarray, float]:
    """KISS-ICP on the timed scans deskewed before it sees them, as LiDAR-inertial front ends do: rotation from
    the measured gyroscope over the sweep, translation at KISS-ICP's last estimated velocity."""
    from kiss_icp.kiss_icp import KissICP

    cfg = kiss_config(deskew=False)
    from mine_o3d.mapping.deskew import deskew_rotations, gyro_rotations

    gyro = scene.gyro()
    icp, poses, step, t0 = KissICP(cfg), [], np.zeros(3), time.perf_counter()
    for k, (xyz, _, _, t) in enumerate(timed):
        rot = gyro_rotations(*gyro, float(scene.times[k]), period)
        icp.register_frame(deskew_rotations(xyz, t, period, rot, step), np.zeros(0))
        poses.append(icp.last_pose.copy())
        step = icp.last_delta[:3, 3]
    return np.array(poses), time.perf_counter() - t0


def kiss(scans, times=None) -> tuple[np.ndarray, float]:
    """KISS-ICP's poses of ``scans`` (its own deskew when ``times``, normalised to the scan) and seconds."""
    from kiss_icp.kiss_icp import KissICP

    cfg = kiss_config(deskew=times is not None)
    icp, poses, t0 = KissICP(cfg), [], time.perf_counter()
    for k, xyz in enumerate(scans):
        icp.register_frame(np.asarray(xyz, dtype=np.float64), np.zeros(0) if times is None else times[k])
        poses.append(icp.last_pose.copy())
    return np.array(poses), time.perf_counter() - t0


def drive(tmp: Path, frames: int, label: str, changes: dict) -> tuple[list[list[str]], str]:
    """The table's rows of one drive, and a sentence on its head's turning."""
    from mine_o3d.cli.export import main as export

    out = tmp / label.split()[0]
    run(parse_config(config(frames, changes)), out)
    if export(["kitti", str(out), "--out", str(out.parent / (out.name + "-kitti"))]) != 0:
        raise SystemExit("export kitti failed")
    scene = load_lidar_scene(out, "scene_000")
    truth = np.linalg.inv(scene.poses[0]) @ scene.poses
    path = float(np.linalg.norm(np.diff(truth[:, :3, 3], axis=0), axis=1).sum())
    kitti = sorted((out.parent / (out.name + "-kitti") / "velodyne").glob("*.bin"))
    compensated = [np.fromfile(p, dtype="<f4").reshape(-1, 4)[:, :3] for p in kitti]
    timed = [scene.scan(i, times=True) for i in range(len(scene.frames))]
    period = 1.0 / float(scene.info["rate_hz"])
    turn, change = head_turning(scene, period)
    print(f"{label}: the head turns {turn:.2f}° a sweep (median), changing by {100 * change:.0f} % from one sweep "
          "to the next", flush=True)
    rows = []
    for name, scans, times, ref in (
            ("KITTI export (motion-compensated)", compensated, None, truth[:len(compensated)]),
            ("timed scans, no deskew", [s[0] for s in timed], None, truth),
            ("timed scans, KISS-ICP's deskew", [s[0] for s in timed], [s[3] / period for s in timed], truth[1:])):
        est, seconds = kiss(scans, times)
        rows.append(row(label, name, len(scans), path, ate_rmse(ref, est[:len(ref)], align=True), seconds))
    est, seconds = kiss_imu(scene, timed, period)
    rows.append(row(label, "timed scans, deskewed with the IMU's gyroscope", len(timed), path,
                    ate_rmse(truth, est, align=True), seconds))
    return rows, (f"{label}: {turn:.2f}° a sweep (median), changing by a median {100 * change:.0f} % from one "
                  "sweep to the next")


def row(label: str, name: str, n: int, path: float, ate: float, seconds: float) -> list[str]:
    out = [label, name, str(n), f"{path:.1f}", f"{ate:.3f}", f"{100 * ate / path:.2f}", f"{seconds:.0f}"]
    print(out, flush=True)
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--frames", type=int, default=600)
    args = ap.parse_args()
    tmp = Path(tempfile.mkdtemp(prefix="mine_o3d_bench_lidar_odometry_"))
    try:
        runs = [drive(tmp, args.frames, label, changes) for label, changes in DRIVES.items()]
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    import kiss_icp

    body = (f"{provenance()}, KISS-ICP {kiss_icp.__version__}\n\n{args.frames} frames of each drive (20 fps, "
            "scans at 10 Hz); ATE after rigid alignment. The head's turning, from the true scan-start poses: "
            + "; ".join(turning for _, turning in runs) + ".\n\n"
            + table(["drive", "KISS-ICP's input", "scans", "path, m", "ATE, m", "ATE, % of path", "seconds"],
                    [r for rows, _ in runs for r in rows]))
    update_section("lidar-odometry", body, ROOT / "docs" / "mapping.md")
    print(body)


if __name__ == "__main__":
    main()
