"""The human-readable side of a mapping run: ``report.md`` (its picture,
``map.png``, is drawn by mine_o3d.mapping.picture)."""

from __future__ import annotations

from pathlib import Path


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
    if "semantic_accuracy_per_class" in m:
        lines += ["", "## Semantic map per class (semantic.ply)", "",
                  "| class (nearest GT) | fused vertices voted | share voted this class |", "|---|---|---|"]
        per_class = m["semantic_accuracy_per_class"]
        lines += [f"| {k} | {v['vertices']} | {v['accuracy']:.3f} |" for k, v in per_class.items()]
    lines += ["", "## Coverage per instance", "", "| id | name | class | area, m² | coverage |",
              "|---|---|---|---|---|"]
    lines += [f"| {r['id']} | {r['name']} | {r['class']} | {r['area_m2']:.2f} | {r['coverage']:.3f} |"
              for r in m["instances"]]
    lines += ["", "Definitions: mine_o3d/mapping/metrics.py; poses and drift: mine_o3d/mapping/poses.py."]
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
