"""Running a trained model: COCO results (the format ``mine_o3d.evaluate``
reads) for dataset images, and predictions plus overlay PNGs for any folder
of images (e.g. real photographs)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..core.errors import OutputError

MASK_THR = 0.5  # torchvision's soft masks are binarised at 0.5, as its reference evaluation does
MIN_SCORE = 0.05  # detections kept in the results file (torchvision's box_score_thresh default)
IMAGE_SUFFIXES = (".png", ".jpg", ".jpeg")


def results_of(output: dict, image_id: int) -> list[dict]:
    """One image's model output as COCO results (compressed RLE masks, xywh boxes)."""
    from pycocotools import mask as mask_utils

    keep = output["scores"] >= MIN_SCORE
    scores = output["scores"][keep].cpu().numpy()
    labels = output["labels"][keep].cpu().numpy()
    boxes = output["boxes"][keep].cpu().numpy().astype(np.float64)
    masks = (output["masks"][keep, 0] >= MASK_THR).cpu().numpy()
    out = []
    for k in range(len(scores)):
        r = mask_utils.encode(np.asfortranarray(masks[k].astype(np.uint8)))
        x0, y0, x1, y1 = boxes[k].tolist()
        out.append({"image_id": int(image_id), "category_id": int(labels[k]), "score": round(float(scores[k]), 6),
                    "bbox": [round(x0, 3), round(y0, 3), round(x1 - x0, 3), round(y1 - y0, 3)],
                    "segmentation": {"size": [int(v) for v in r["size"]], "counts": r["counts"].decode("ascii")}})
    return out


def predict(model, images, device) -> list[dict]:
    """COCO results of ``model`` on ``images``: (image_id, CHW float tensor) pairs, one at a time."""
    import torch

    model.eval()
    results = []
    with torch.inference_mode():
        for image_id, img in images:
            results += results_of(model([img.to(device)])[0], image_id)
    return results


def image_files(folder: Path) -> list[Path]:
    """The PNG and JPEG files of ``folder`` (sorted by name); none is a one-line error."""
    folder = Path(folder)
    if not folder.is_dir():
        raise OutputError(f"--predict {folder}: not a directory; pass a folder of PNG or JPEG images")
    files = sorted(p for p in folder.iterdir() if p.suffix.lower() in IMAGE_SUFFIXES and p.is_file())
    if not files:
        raise OutputError(f"--predict {folder}: holds no .png or .jpg file")
    return files


def overlay(img_chw, results: list[dict], score_thr: float) -> np.ndarray:
    """The image (BGR uint8, for OpenCV) with the masks scored at least ``score_thr`` tinted in their
    class colour, outlined, and labelled with class name and score."""
    import cv2
    from pycocotools import mask as mask_utils

    from ..core.classes import BY_ID

    rgb = (img_chw.permute(1, 2, 0).cpu().numpy() * 255).round().astype(np.uint8)
    out = np.ascontiguousarray(rgb[:, :, ::-1])
    for r in sorted(results, key=lambda e: e["score"]):
        if r["score"] < score_thr:
            continue
        m = mask_utils.decode(r["segmentation"]).astype(bool)
        info = BY_ID.get(r["category_id"])
        color = np.array(info.color[::-1] if info else (255, 255, 255), dtype=np.float64)
        out[m] = (0.5 * out[m] + 0.5 * color).astype(np.uint8)
        contours, _ = cv2.findContours(m.astype(np.uint8), cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE)
        cv2.drawContours(out, contours, -1, color.tolist(), 1)
        x, y = int(r["bbox"][0]), max(8, int(r["bbox"][1]))
        name = info.name if info else str(r["category_id"])
        cv2.putText(out, f"{name} {r['score']:.2f}", (x, y), cv2.FONT_HERSHEY_SIMPLEX, 0.35, color.tolist(), 1,
                    cv2.LINE_AA)
    return out
