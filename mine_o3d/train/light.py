"""A light Mask R-CNN for training from scratch on a CPU (``--arch r18``).

torchvision's Mask R-CNN with a ResNet-18 body (``weights=None``, every layer
trainable, trainable BatchNorm), a 64-channel FPN, and slimmer, cheaper heads
than R50-FPN's: a 512-wide box head, a mask head of two 64-channel convs,
600/300 RPN proposals per image in training (300/150 in inference) and 128
RoIs sampled per image. Anchors are half the R50-FPN default (16-256 px) to fit
256-px frames. docs/training.md gives what each choice saves.
"""

from __future__ import annotations

from types import MappingProxyType

FPN_CHANNELS = 64  # R50-FPN: 256
BOX_HEAD_WIDTH = 512  # R50-FPN: 1024
MASK_HEAD = (64, 64)  # conv widths of the mask head (R50-FPN: four of 256)
ANCHOR_SIZES = ((16,), (32,), (64,), (128,), (256,))  # one size per FPN level ('0'..'3', 'pool')
PROPOSALS = MappingProxyType({"rpn_pre_nms_top_n_train": 600, "rpn_post_nms_top_n_train": 300,
                              "rpn_pre_nms_top_n_test": 300, "rpn_post_nms_top_n_test": 150,
                              "box_batch_size_per_image": 128})


def backbone_r18(norm: str = "bn", fpn: int = FPN_CHANNELS, blocks=(2, 2, 2, 2)):
    """ResNet-18 body (``blocks`` basic blocks per stage) with an ``fpn``-channel FPN (levels '0'-'3'
    and 'pool'), randomly initialised.

    ``norm``: 'bn' (trainable BatchNorm) or 'gn' (GroupNorm, 32 groups; batch-size independent)."""
    import torch
    from torchvision.models.detection.backbone_utils import BackboneWithFPN
    from torchvision.models.resnet import BasicBlock, ResNet
    from torchvision.ops.feature_pyramid_network import LastLevelMaxPool

    layer = torch.nn.BatchNorm2d if norm == "bn" else (lambda c: torch.nn.GroupNorm(32, c))
    body = ResNet(BasicBlock, list(blocks), norm_layer=layer)
    return_layers = {f"layer{k}": str(k - 1) for k in (1, 2, 3, 4)}
    return BackboneWithFPN(body, return_layers, [64, 128, 256, 512], fpn, extra_blocks=LastLevelMaxPool())


def build_r18(num_classes: int, size: tuple[int, int], norm: str = "bn", fpn: int = FPN_CHANNELS,
              blocks=(2, 2, 2, 2), box: int = BOX_HEAD_WIDTH, mask=MASK_HEAD):
    """The light Mask R-CNN for ``num_classes`` (background included); ``size`` (height, width) fixes
    torchvision's resize to the images' own size. The other arguments are for measuring variants
    (bench/train.py --profile)."""
    from torchvision.models.detection import MaskRCNN
    from torchvision.models.detection.anchor_utils import AnchorGenerator
    from torchvision.models.detection.faster_rcnn import FastRCNNPredictor, TwoMLPHead
    from torchvision.models.detection.mask_rcnn import MaskRCNNHeads, MaskRCNNPredictor
    from torchvision.models.detection.rpn import RPNHead

    anchors = AnchorGenerator(ANCHOR_SIZES, ((0.5, 1.0, 2.0),) * len(ANCHOR_SIZES))
    return MaskRCNN(
        backbone_r18(norm, fpn, blocks), num_classes=None, min_size=min(size), max_size=max(size),
        rpn_anchor_generator=anchors, rpn_head=RPNHead(fpn, 3),
        box_head=TwoMLPHead(fpn * 7 * 7, box), box_predictor=FastRCNNPredictor(box, num_classes),
        mask_head=MaskRCNNHeads(fpn, tuple(mask), 1),
        mask_predictor=MaskRCNNPredictor(mask[-1], mask[-1], num_classes), **PROPOSALS)
