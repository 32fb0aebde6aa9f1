"""Label fidelity against run time: regenerate docs/fidelity.md and docs/fidelity.png.

    python bench/fidelity.py [--trajectory trajectories/tunnel.yaml] [--poses 30]

Reference: 8×8 supersampled raycast at image resolution, majority instance per
pixel. Variants: grid size (64², 128², 256², 512², image size, 2×2 / 4×4
supersampled), grid→image mapping (nearest upsampling + exact RLE, or traced
polygons scaled to the image), tracer (ours / OpenCV findContours /
scikit-image find_contours) and polygon simplification tolerance. Per
instance: mask IoU and boundary F-score (1 px) against the reference, found
or not; recall by COCO size and for thin objects (max inscribed width < 3 px).
Per frame: milliseconds for rays, maps and tracing + encoding, and bytes of
annotation. Every figure in the committed report comes from this script.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from collections import defaultdict
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from report import provenance  # noqa: E402

from mine_o3d import build_variation  # noqa: E402
from mine_o3d.analysis.fidelity import (  # noqa: E402
    MEAN_IOU_MIN,
    MEAN_MIN_PX,
    MIN_PX,
    POOLED_IOU_MIN,
    REFERENCE_S,
    annotated_ids,
    criterion,
    majority,
    variant_mask,
)
from mine_o3d.config import load_config  # noqa: E402
from mine_o3d.evaluation.metrics import boundary_f, max_inscribed_width  # noqa: E402
from mine_o3d.scene.build import FIRST_THING_ID  # noqa: E402
from mine_o3d.sensors.raycast import Labeller  # noqa: E402

REF_S = REFERENCE_S
MIN_AREA = MIN_PX


def variants(w: int, h: int) -> list[dict]:
    img = f"{w}×{h}"
    out = []
    for g in ["64×64", "128×128", "256×256", "512×512", img, "2×2 ss", "3×3 ss", "4×4 ss"]:
        out.append({"grid": g, "mapping": "rle", "tracer": "-", "tol": 0.0})
    for g in ["64×64", "128×128", "256×256", "512×512", img]:
        out.append({"grid": g, "mapping": "polygon", "tracer": "package", "tol": 0.0})
    for tol in (0.5, 1.0, 2.0):
        out.append({"grid": img, "mapping": "polygon", "tracer": "package", "tol": tol})
    for tracer in ("opencv", "skimage"):
        out.append({"grid": img, "mapping": "polygon", "tracer": tracer, "tol": 0.0})
    out.append({"grid": "256×256", "mapping": "polygon", "tracer": "opencv", "tol": 0.0})
    return out


def grid_of(name: str, w: int, h: int) -> tuple[tuple[int, int], int]:
    """(cols, rows) of the raycast and the supersampling factor."""
    if name.endswith("ss"):
        s = int(name[0])
        return (w * s, h * s), s
    c, r = (int(v) for v in name.split("×"))
    return (c, r), 1


def crop_pair(a: np.ndarray, b: np.ndarray, margin: int = 3):
    ys, xs = np.nonzero(a | b)
    if len(ys) == 0:
        return a[:1, :1], b[:1, :1]
    y0, y1 = max(ys.min() - margin, 0), ys.max() + margin + 1
    x0, x1 = max(xs.min() - margin, 0), xs.max() + margin + 1
    return a[y0:y1, x0:x1], b[y0:y1, x0:x1]


def pareto(points: list[tuple[float, float]]) -> list[bool]:
    """Points (cost, quality) not dominated by a cheaper-and-better one."""
    return [not any((c2 <= c and q2 >= q) and (c2, q2) != (c, q) for c2, q2 in points) for c, q in points]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--trajectory", default=str(ROOT / "trajectories" / "tunnel.yaml"))
    ap.add_argument("--poses", type=int, default=30)
    ap.add_argument("--out", default=str(ROOT / "docs"))
    args = ap.parse_args()
    cfg = load_config(args.trajectory, {"outputs.rgb": False})
    var = build_variation(cfg, 0, args.trajectory)
    scene, traj = var.scene, var.walk
    idx = np.linspace(0, len(traj.times) - 1, args.poses).round().astype(int)
    poses = traj.world_from_camera[idx]
    intr = var.intrinsics
    W, H = intr.width, intr.height
    vs = variants(W, H)
    labellers = {}
    for v in vs:
        if v["grid"] not in labellers:
            grid, s = grid_of(v["grid"], W, H)
            labellers[v["grid"]] = (Labeller(scene, intr, grid), s)
    ref_lab = Labeller(scene, intr, (W * REF_S, H * REF_S))
    scored = annotated_ids(scene)  # the instances COCO annotates (clutter is in the maps but never scored)

    stats = [defaultdict(list) for _ in vs]
    for n, pose in enumerate(poses):
        ref_map, _ = majority(ref_lab.cast(pose).instance, REF_S)
        ids, areas = np.unique(ref_map, return_counts=True)
        ref_ids = [(int(i), int(a)) for i, a in zip(ids, areas)
                   if i >= FIRST_THING_ID and a >= MIN_AREA and int(i) in scored]
        cache = {}
        for g, (lab, s) in labellers.items():
            t0 = time.perf_counter()
            hi = lab.cast(pose).instance
            t1 = time.perf_counter()
            gm, _ = majority(hi, s) if s > 1 else (hi, None)
            t2 = time.perf_counter()
            cache[g] = (gm, t1 - t0, t2 - t1)
        for k, v in enumerate(vs):
            gm, t_rays, t_maps = cache[v["grid"]]
            st = stats[k]
            st["rays_ms"].append(1000 * t_rays)
            st["maps_ms"].append(1000 * t_maps)
            t_enc, nbytes = 0.0, 0
            for i, area in ref_ids:
                ref = ref_map == i
                t0 = time.perf_counter()
                pred, seg = variant_mask(gm, i, W, H, mapping=v["mapping"], tracer=v["tracer"], tol_px=v["tol"])
                t_enc += time.perf_counter() - t0
                nbytes += len(json.dumps(seg["segmentation"], separators=(",", ":")))
                p, r = crop_pair(pred, ref)
                inter, union = np.count_nonzero(p & r), np.count_nonzero(p | r)
                st["iou"].append(inter / union)
                st["inter"].append(inter)
                st["union"].append(union)
                st["rows"].append((area, inter, union))
                if area >= MEAN_MIN_PX:
                    st["iou_100"].append(inter / union)
                st["bf"].append(boundary_f(p, r))
                found = inter > 0
                size = "small" if area < 32**2 else ("medium" if area < 96**2 else "large")
                st[f"found_{size}"].append(found)
                if max_inscribed_width(r) < 3:
                    st["found_thin"].append(found)
                    st["iou_thin"].append(inter / union)
            st["enc_ms"].append(1000 * t_enc)
            st["bytes"].append(nbytes)
        print(f"pose {n + 1}/{len(poses)}: {len(ref_ids)} instances", flush=True)

    rows = []
    for v, st in zip(vs, stats):
        ms = np.mean(st["rays_ms"]) + np.mean(st["maps_ms"]) + np.mean(st["enc_ms"])
        rows.append({
            **v,
            "mean_iou": float(np.mean(st["iou"])),
            "iou_100": float(np.mean(st["iou_100"])),
            "pooled": float(np.sum(st["inter"]) / np.sum(st["union"])),
            "p5_iou": float(np.percentile(st["iou"], 5)),
            "bf": float(np.mean(st["bf"])),
            "recall_small": float(np.mean(st["found_small"])) if st["found_small"] else float("nan"),
            "recall_thin": float(np.mean(st["found_thin"])) if st["found_thin"] else float("nan"),
            "iou_thin": float(np.mean(st["iou_thin"])) if st["iou_thin"] else float("nan"),
            "rays_ms": float(np.mean(st["rays_ms"])),
            "maps_ms": float(np.mean(st["maps_ms"])),
            "enc_ms": float(np.mean(st["enc_ms"])),
            "ms": float(ms),
            "kb": float(np.mean(st["bytes"]) / 1024),
            "n": len(st["iou"]),
            "n_thin": len(st["found_thin"]),
            "criterion": criterion(np.array(st["rows"])),
        })
    front = pareto([(r["ms"], r["mean_iou"]) for r in rows])
    write_report(rows, front, Path(args.out), W, H, len(poses))


def write_report(rows, front, out: Path, W: int, H: int, n_poses: int) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out.mkdir(parents=True, exist_ok=True)
    fig, ax = plt.subplots(figsize=(8, 5), dpi=110)
    for r, f in zip(rows, front):
        label = (f"{r['grid']} {r['mapping']}" + (f" {r['tracer']}" if r["mapping"] == "polygon" else "")
                 + (f" tol {r['tol']:g}" if r["tol"] else ""))
        ax.scatter(r["ms"], r["mean_iou"], marker="o" if r["mapping"] == "rle" else "s",
                   color="tab:red" if f else "tab:gray", zorder=3)
        ax.annotate(label, (r["ms"], r["mean_iou"]), fontsize=6, xytext=(3, 2), textcoords="offset points")
    pts = sorted((r["ms"], r["mean_iou"]) for r, f in zip(rows, front) if f)
    ax.plot([p[0] for p in pts], [p[1] for p in pts], color="tab:red", lw=1, label="Pareto front")
    ax.set_xscale("log")
    ax.set_xlabel(f"ms per frame (rays + maps + tracing/encoding), {os.cpu_count()} cores")
    ax.set_ylabel(f"mean instance IoU vs {REF_S}×{REF_S} supersampled reference")
    ax.set_title(f"Label error vs run time, {n_poses} poses of the bundled walk, {W}×{H}")
    ax.grid(True, which="both", lw=0.3)
    ax.legend(loc="lower right")
    fig.tight_layout()
    fig.savefig(out / "fidelity.png")

    def f3(x):
        return "–" if x != x else f"{x:.3f}"

    lines = [
        "# Label fidelity against run time",
        "",
        f"Generated by `python bench/fidelity.py` ({n_poses} poses of `trajectories/tunnel.yaml`, {W}×{H});",
        "every number below comes from that run:",
        "",
        provenance() + ".",
        "",
        f"Reference: {REF_S}×{REF_S} supersampled raycast, majority instance per pixel (ties → smaller id). IoU and",
        f"boundary F (1 px) per instance of at least {MIN_AREA} reference pixels; ≥ {MEAN_MIN_PX} px = mean over "
        "instances",
        f"of at least {MEAN_MIN_PX} reference pixels; pooled = Σ intersection / Σ union over all instances "
        "(area-weighted);",
        "recall = the variant's mask overlaps the",
        "reference at all; thin = max inscribed width < 3 px. ms = mean per frame of rays + maps +",
        "tracing/encoding (all instances); KB = annotation bytes per frame as JSON.",
        "Pareto-optimal rows (no variant both faster and better) are marked ★. Polygon rows keep every",
        "piece but drop holes, as COCO polygons must (the pipeline writes RLE for masks with holes).",
        "",
        "![fidelity](fidelity.png)",
        "",
        f"| grid | mapping | tracer | tol px | mean IoU | IoU ≥ {MEAN_MIN_PX} px | pooled IoU | 5th pct IoU | "
        "boundary F | recall small | recall thin | IoU thin | rays ms | maps ms | trace+enc ms | total ms | KB | |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r, f in zip(rows, front):
        lines.append(
            f"| {r['grid']} | {r['mapping']} | {r['tracer']} | {r['tol']:g} | {f3(r['mean_iou'])} | "
            f"{f3(r['iou_100'])} | {f3(r['pooled'])} | {f3(r['p5_iou'])} | {f3(r['bf'])} | "
            f"{f3(r['recall_small'])} | {f3(r['recall_thin'])} | {f3(r['iou_thin'])} | {r['rays_ms']:.1f} | "
            f"{r['maps_ms']:.1f} | "
            f"{r['enc_ms']:.1f} | {r['ms']:.1f} | {r['kb']:.1f} | {'★' if f else ''} |"
        )
    img = next(r for r in rows if r["grid"] == f"{W}×{H}" and r["mapping"] == "rle")
    crit = img["criterion"]
    better = ", ".join(
        r["grid"] for r in rows if r["grid"].endswith("ss") and r["criterion"]["pooled_iou"] > crit["pooled_iou"]
        and r["criterion"]["mean_iou_100"] > crit["mean_iou_100"]
    )
    src = next(r for r in rows if r["grid"] == "256×256" and r["mapping"] == "polygon" and r["tracer"] == "opencv")
    src_rle = next(r for r in rows if r["grid"] == "256×256" and r["mapping"] == "rle")
    lines += [
        "",
        f"Instances measured: {rows[0]['n']} (thin: {rows[0]['n_thin']}).",
        "",
        "## Default and its fidelity criterion",
        "",
        (
            f"The default is one ray per image pixel (grid = image size, {W}×{H}) with exact RLE: it decodes to "
            "exactly the raycast pixels, and the RGB renderer (no anti-aliasing) samples the same pixel centres, "
            "so labels and image agree pixel for pixel."
        ),
        "",
        (
            f"**Criterion.** Against the {REF_S}×{REF_S} reference, over the poses above, the default must reach "
            f"a pooled IoU ≥ {POOLED_IOU_MIN} (Σ intersection / Σ union over every annotated thing instance (clutter "
            f"is not scored) of ≥ {MIN_AREA} "
            f"reference pixels) and a mean per-instance IoU ≥ {MEAN_IOU_MIN} over instances of ≥ {MEAN_MIN_PX} "
            f"reference pixels. Here: pooled **{crit['pooled_iou']:.4f}**, mean ≥ {MEAN_MIN_PX} px "
            f"**{crit['mean_iou_100']:.4f}** ({crit['instances_100']} of {crit['instances']} instances) — "
            f"**{'met' if crit['passes'] else 'NOT met'}**, at {img['ms']:.1f} ms per frame. The thresholds are "
            "`mine_o3d.analysis.fidelity.POOLED_IOU_MIN` / `MEAN_IOU_MIN`; `tests/test_fidelity.py` checks them on "
            "real casts (four of these poses) and this report on all of them."
        ),
        "",
        (
            f"A per-instance mean over every instance of ≥ {MIN_AREA} px is not the criterion "
            f"(here {img['mean_iou']:.4f}): on objects of a few dozen pixels it measures the reference's own "
            f"aliasing as much as the labels' (the {REF_S}×{REF_S} reference itself falls short of 1 against a "
            "16×16 one there: `python bench/reference_check.py`)."
        ),
        "",
        (
            "**Past the criterion: `camera.supersample`.** s×s rays per pixel, the majority label "
            "(and `outputs.coverage` for its share), at s² the rays: the way to labels closer to the reference "
            f"than the default. Here {better or 'none'} beat the default on both criterion figures (rows 'ss'). "
            "Majorities of an even s break ties toward the smaller id; an odd s has a centre sample. "
            "Depth and normals stay those of the pixel-centre ray (docs/conventions.md)."
        ),
        "",
        "## What the 256×256 of Kilian et al. (2024) costs",
        "",
        (
            f"256×256 traced (pixel-centre border following, OpenCV) and scaled to {W}×{H}: mean IoU "
            f"{src['mean_iou']:.4f}, thin-object recall {f3(src['recall_thin'])}, at {src['ms']:.1f} ms per frame; "
            f"256×256 with nearest upsampling and RLE: {src_rle['mean_iou']:.4f} at {src_rle['ms']:.1f} ms. "
            f"Against the default that is {img['mean_iou'] - src['mean_iou']:.4f} mean IoU lost "
            f"for {img['ms'] - src['ms']:.1f} ms saved per frame."
        ),
        "",
    ]
    (out / "fidelity.md").write_text("\n".join(lines), encoding="utf-8")
    print(f"wrote {out / 'fidelity.md'} and {out / 'fidelity.png'}")


if __name__ == "__main__":
    main()
