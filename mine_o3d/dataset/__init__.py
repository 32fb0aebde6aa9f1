"""The dataset on disk: the output directory and its staging, per-frame
records, the manifest, file writers, COCO annotation encoding and the one
reader that stats, evaluation, mapping and training read datasets with."""
