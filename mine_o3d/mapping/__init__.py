"""Mapping experiments on a dataset: fuse its depth with ground-truth, drifting
or estimated poses, score the map against the exported meshes, and write the
poses in the formats mapping tools read (``python -m mine_o3d.map``)."""
