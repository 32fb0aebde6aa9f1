"""File writers: images (PNG), COCO instances/panoptic, TUM trajectories,
meshes, and the atomic output directory they all write into."""
