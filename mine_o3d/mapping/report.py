"""The human-readable side of a mapping run: ``report.md`` and ``map.png``
(the fused surface seen from above, coloured by its distance to the GT
meshes, with both trajectories; and the surface coverage per class)."""

from __future__ import annotations

from pathlib import Path

import numpy as np


def write_picture(path: Path, vertices: np.ndarray, error: np.ndarray, tau: float, gt_xy: np.ndarray,
                  est_xy: np.ndarray | None, coverage: dict) -> None:
    """``vertices`` (n, 3) and ``error`` (n,) metres of the fused surface; trajectories (k, 2) in the same frame."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (top, bars) = plt.subplots(1, 2, figsize=(13, 5), gridspec_kw={"width_ratios": [2.2, 1]})
    order = np.argsort(vertices[:, 2])  # higher surfaces drawn last: the roof hides the floor as in a top view
    order = order[vertices[order, 2] < np.percentile(vertices[:, 2], 80)]  # drop the roof to see inside
    sc = top.scatter(vertices[order, 0], vertices[order, 1], c=np.minimum(error[order], 2 * tau), s=0.3,
                     cmap="viridis", vmin=0, vmax=2 * tau, rasterized=True)
    top.plot(gt_xy[:, 0], gt_xy[:, 1], "r-", lw=1.2, label="ground-truth poses")
    if est_xy is not None:
        top.plot(est_xy[:, 0], est_xy[:, 1], "m--", lw=1.2, label="poses used for fusion")
    top.set_aspect("equal")
    top.set_xlabel("x, m (local frame)")
    top.set_ylabel("y, m")
    top.set_title("fused surface below the roof, from above: distance to GT")
    top.legend(loc="best", fontsize=8)
    fig.colorbar(sc, ax=top, label=f"distance to GT surface, m (clipped at 2τ = {2 * tau:.3f})")
    names = list(coverage)
    bars.barh(names, [coverage[n] for n in names], color="tab:blue")
    bars.set_xlim(0, 1)
    bars.set_xlabel("share of the class's surface within τ of the map")
    bars.set_title("coverage per class")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def write_report(path: Path, m: dict) -> None:
    """report.md from the metrics dict of a run."""
    lines = [f"# Mapping report: {m['dataset']} / {m['scene']}", "",
             f"{m['frames']} frames fused at {m['voxel_m']} m voxels (up to {m['max_range_m']} m) with "
             f"**{m['poses']}** poses, depth sensor **{m['sensor']}**.", "",
             "| metric | value |", "|---|---|",
             f"| accuracy (fused → GT), mean / median | {m['accuracy_m']['mean']:.4f} / "
             f"{m['accuracy_m']['median']:.4f} m |",
             f"| completeness (observed GT → fused), mean / median | {m['completeness_m']['mean']:.4f} / "
             f"{m['completeness_m']['median']:.4f} m |",
             f"| precision / recall / F-score at τ = {m['tau_m']:.3f} m | {m['precision']:.3f} / "
             f"{m['recall']:.3f} / {m['fscore']:.3f} |"]
    if "semantic_accuracy" in m:
        lines.append(f"| semantic accuracy (voted class = nearest GT class) | {m['semantic_accuracy']:.3f} |")
    if "ate_rmse_m" in m:
        r = m["rpe"]
        lines += [f"| ATE RMSE (unaligned / rigidly aligned) | {m['ate_rmse_m']:.4f} / "
                  f"{m['ate_aligned_rmse_m']:.4f} m |",
                  f"| RPE over {r['delta_frames']} frame: translation / rotation RMSE | "
                  f"{r['trans_rmse_m']:.4f} m / {r['rot_rmse_deg']:.3f}° |"]
    if "odometry_failures" in m:
        lines.append(f"| odometry ({m['odometry_method']}) steps that failed (previous motion repeated) | "
                     f"{m['odometry_failures']} |")
    lines += _rpe_lines(m.get("rpe_deltas"))
    lines += ["", "![map](map.png)", "", "## Coverage per class", "", "| class | coverage |", "|---|---|"]
    lines += [f"| {k} | {v:.3f} |" for k, v in m["coverage_per_class"].items()]
    lines += ["", "## Coverage per instance", "", "| id | name | class | area, m² | coverage |",
              "|---|---|---|---|---|"]
    lines += [f"| {r['id']} | {r['name']} | {r['class']} | {r['area_m2']:.2f} | {r['coverage']:.3f} |"
              for r in m["instances"]]
    lines += ["", "Definitions: mine_o3d/mapping/evaluate.py; poses and drift: mine_o3d/mapping/poses.py."]
    path.write_text("\n".join(lines) + "\n", encoding="utf-8")


def _rpe_lines(table: dict | None) -> list:
    """The RPE table of report.md: per frame delta (RMSE) and per travelled distance (KITTI-style means)."""
    if not table:
        return []
    lines = ["", "## Relative pose error", "", "| over | pairs | translation | rotation |", "|---|---|---|---|"]
    lines += [f"| {r['delta_frames']} frames | {r['pairs']} | {r['trans_rmse_m']:.4f} m RMSE | "
              f"{r['rot_rmse_deg']:.3f}° RMSE |" for r in table["frames"]]
    lines += [f"| {r['delta_m']:g} m of travel | {r['segments']} | {r['trans_pct']:.2f} % | "
              f"{r['rot_deg_per_m']:.4f}°/m |" for r in table["metres"]]
    return lines
