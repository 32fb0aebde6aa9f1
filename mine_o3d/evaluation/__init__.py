"""Scoring a model's predictions against a dataset: predictions, metrics
(IoU, Dice, PQ), the scorers (COCOeval, panopticapi-exact PQ) and the report."""
