"""torchvision's Mask R-CNN R50-FPN (v1, or the "improved" v2), or the light
ResNet-18 one for training from scratch on a CPU (r18, light.py), for our classes:
built without any download, COCO weights read from a file the user supplies,
the class-size-dependent heads replaced, the ResNet body frozen on request,
and our own checkpoints written and read back.
"""

from __future__ import annotations

from pathlib import Path

from ..core.errors import OutputError

COCO_CLASSES = 91  # torchvision's COCO checkpoints: 90 categories + background
FORMAT = "mine_o3d-maskrcnn-1"  # the marker of our checkpoints
ARCHS = ("v1", "v2", "r18")


def _builder(arch: str):
    from torchvision.models.detection import maskrcnn_resnet50_fpn, maskrcnn_resnet50_fpn_v2

    return {"v1": maskrcnn_resnet50_fpn, "v2": maskrcnn_resnet50_fpn_v2}[arch]


def build(arch: str, num_classes: int, size: tuple[int, int], light: bool = False):
    """A randomly initialised model; ``size`` (height, width) fixes torchvision's resize to the
    images' own size, and ``light`` cuts the proposals (200 per image, 64 boxes sampled) for quick runs.

    ``weights_backbone=None`` always: its default would download ImageNet weights. Without
    weights torchvision builds the body with trainable BatchNorm (frozen BatchNorm with random
    statistics diverges to NaN within a few iterations). ``r18`` has its own proposal counts
    (``light`` plays no part in it).
    """
    if arch == "r18":
        from .light import build_r18

        return build_r18(num_classes, size)
    kw = {"min_size": min(size), "max_size": max(size)}
    if light:
        kw |= {"rpn_pre_nms_top_n_train": 200, "rpn_post_nms_top_n_train": 200, "rpn_pre_nms_top_n_test": 200,
               "rpn_post_nms_top_n_test": 100, "box_batch_size_per_image": 64}
    return _builder(arch)(weights=None, weights_backbone=None, num_classes=num_classes, **kw)


def replace_heads(model, num_classes: int) -> None:
    """New box and mask predictors for ``num_classes`` (background included), as in
    torchvision's fine-tuning recipe; everything else keeps its weights."""
    from torchvision.models.detection.faster_rcnn import FastRCNNPredictor
    from torchvision.models.detection.mask_rcnn import MaskRCNNPredictor

    box = model.roi_heads.box_predictor
    model.roi_heads.box_predictor = FastRCNNPredictor(box.cls_score.in_features, num_classes)
    mask = model.roi_heads.mask_predictor
    model.roi_heads.mask_predictor = MaskRCNNPredictor(mask.conv5_mask.in_channels, mask.conv5_mask.out_channels,
                                                       num_classes)


def freeze_body(model, grads: bool = False) -> None:
    """Replace the ResNet body's BatchNorms by FrozenBatchNorm2d with the same statistics, so that
    training never moves them (batches of 2 would), and unless ``grads`` stop its gradients too:
    the frozen backbone (the FPN and heads stay trainable). torchvision freezes BatchNorm the same
    way whenever it loads pretrained weights."""
    import torch
    from torchvision.ops import FrozenBatchNorm2d

    def swap(module) -> None:
        for name, child in module.named_children():
            if isinstance(child, torch.nn.BatchNorm2d):
                frozen = FrozenBatchNorm2d(child.num_features, eps=child.eps)
                for key in ("weight", "bias", "running_mean", "running_var"):
                    getattr(frozen, key).copy_(getattr(child, key).detach())
                setattr(module, name, frozen)
            else:
                swap(child)

    swap(model.backbone.body)
    if not grads:
        model.backbone.body.requires_grad_(False)


def check_weights_file(path: Path) -> None:
    """A missing weights file is one line (the CLI asks before it imports torch)."""
    if not Path(path).is_file():
        raise OutputError(f"--weights {path}: no such file; pass a local .pth file (nothing is downloaded)")


def read_state(path: Path) -> dict:
    """The dict in a weights file (torch.load, tensors only); a missing or unreadable file is one line."""
    import torch

    path = Path(path)
    check_weights_file(path)
    try:
        state = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as err:  # torch raises many kinds on a corrupt or foreign file
        raise OutputError(f"--weights {path}: cannot be read by torch.load ({type(err).__name__}); pass a "
                          "torchvision Mask R-CNN checkpoint") from None
    if not isinstance(state, dict):
        raise OutputError(f"--weights {path}: holds a {type(state).__name__}, not a state dict")
    return state


def load_weights(model, state: dict, path: Path, arch: str) -> None:
    """Load ``state`` strictly; missing or unexpected keys are one line naming the first of them."""
    own = model.state_dict()
    shapes = [k for k, v in state.items() if k in own and getattr(v, "shape", None) != own[k].shape]
    result = model.load_state_dict({k: v for k, v in state.items() if k not in shapes}, strict=False)
    missing = [k for k in result.missing_keys if not k.endswith("num_batches_tracked") and k not in shapes]
    if missing or result.unexpected_keys or shapes:
        what = (f"{len(missing)} keys missing (e.g. {missing[0]})" if missing
                else f"{len(result.unexpected_keys)} unexpected keys (e.g. {result.unexpected_keys[0]})"
                if result.unexpected_keys else f"{len(shapes)} tensors of another shape (e.g. {shapes[0]})")
        if arch == "r18":
            raise OutputError(f"--weights {path}: not a checkpoint of the r18 model: {what}; pass one of ours "
                              "(no COCO weights exist for it), or change --arch")
        raise OutputError(f"--weights {path}: not a Mask R-CNN R50-FPN {arch} checkpoint: {what}; pass "
                          f"maskrcnn_resnet50_fpn{'_v2' if arch == 'v2' else ''}_coco-*.pth or one of ours, or "
                          "change --arch")


def model_from(arch: str, weights: Path | None, num_classes: int, size: tuple[int, int], light: bool,
               frozen: bool):
    """(model, meta): ours when ``weights`` is our checkpoint, else COCO weights (or none) with new heads."""
    state = read_state(weights) if weights is not None else None
    if state is not None and state.get("format") == FORMAT:
        meta = state["meta"]
        model = build(meta["arch"], meta["num_classes"], size, light)
        if meta["frozen_bn"]:
            freeze_body(model, grads=not meta["frozen"])
        load_weights(model, state["model"], weights, meta["arch"])
        return model, meta
    model = build(arch, COCO_CLASSES if state is not None else num_classes, size, light)
    if state is not None:
        load_weights(model, state, weights, arch)
        replace_heads(model, num_classes)
    frozen_bn = state is not None or frozen  # from scratch, trainable BatchNorm unless the body is frozen
    if frozen_bn:
        freeze_body(model, grads=not frozen)
    return model, {"arch": arch, "num_classes": num_classes, "frozen": frozen, "frozen_bn": frozen_bn}


def save_checkpoint(path: Path, model, meta: dict, extra: dict) -> None:
    """Our checkpoint (model, meta, and ``extra``: optimizer, scheduler, epoch, RNG), written atomically."""
    import os

    import torch

    tmp = path.with_name(f".{path.name}.tmp")
    torch.save({"format": FORMAT, "meta": meta, "model": model.state_dict(), **extra}, tmp)
    os.replace(tmp, path)
