"""Training and running torchvision's Mask R-CNN on a mine_o3d dataset
(``python -m mine_o3d.train``): Kilian et al.'s recipe by default.

Needs the optional extra ``[train]`` (torch, torchvision); nothing in it is
imported by the rest of mine_o3d, and nothing is ever downloaded: COCO weights
come from a local file (``--weights``).
"""
