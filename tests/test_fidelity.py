"""The supersampled reference and the metrics, on hand-computed cases."""

import numpy as np
import pytest

from mine_o3d.analysis.fidelity import (
    MEAN_IOU_MIN,
    POOLED_IOU_MIN,
    REFERENCE_S,
    annotated_ids,
    criterion,
    majority,
    overlaps,
    reference,
    variant_mask,
)
from mine_o3d.core.types import Intrinsics, Scene, SceneObject
from mine_o3d.evaluation.metrics import boundary_f, dice, iou, max_inscribed_width, panoptic_quality
from mine_o3d.scene.primitives import box
from mine_o3d.sensors.raycast import Labeller


def square_scene():
    # Seen from the origin along +x (f = 16, cx = 16, cy = 12 at 32×24), the front face
    # x = 5 of this box projects to u ∈ [10.3, 20.7], v ∈ [5.25, 15.75] exactly:
    # u = cx − f·Y/5, v = cy − f·Z/5.
    y0, y1 = -(20.7 - 16) * 5 / 16, -(10.3 - 16) * 5 / 16
    z0, z1 = -(15.75 - 12) * 5 / 16, (12 - 5.25) * 5 / 16
    b = box((0.5, (y1 - y0) / 2, (z1 - z0) / 2), (5.5, (y0 + y1) / 2, (z0 + z1) / 2))
    return Scene("sq", (SceneObject(7, "valve", "square", b),), np.zeros(3), None, None, 0, 0)


def pose():
    p = np.eye(4)
    p[:3, :3] = np.array([[0, 0, 1], [-1, 0, 0], [0, -1, 0]], dtype=float)
    return p


def test_supersampled_coverage_of_a_subpixel_square():
    intr = Intrinsics.from_hfov(32, 24, 90.0)
    s = 4
    mode, cover = reference(Labeller(square_scene(), intr, (32 * s, 24 * s)), pose(), s)
    # samples at x + 0.125, 0.375, 0.625, 0.875: the edge at 10.3 leaves 3 of 4 inside
    # column 10, the edge at 20.7 leaves 3 of 4 inside column 20; rows: 5.25 → 3/4, 15.75 → 3/4
    expect = np.zeros((24, 32))
    cols = np.zeros(32)
    cols[11:20] = 1.0
    cols[10] = cols[20] = 0.75
    rows = np.zeros(24)
    rows[6:15] = 1.0
    rows[5] = rows[15] = 0.75
    expect = rows[:, None] * cols[None, :]
    on = expect > 0
    np.testing.assert_allclose(cover[on], expect[on])
    assert cover[5, 10] == pytest.approx(9 / 16) and mode[5, 10] == 7
    assert np.all(mode[on] == 7) and np.all(mode[~on] == 0)
    np.testing.assert_allclose(cover[~on], 1.0)  # background pixels are all miss
    # one sample per pixel hits the pixel centre: columns 10..20, rows 5..15
    single = Labeller(square_scene(), intr, (32, 24)).cast(pose()).instance
    assert np.array_equal(np.argwhere(single == 7).min(0), [5,
                                                            10]) and np.array_equal(np.argwhere(single == 7).max(0),
                                                                                    [15, 20])


def test_majority_breaks_ties_toward_the_smaller_id():
    hi = np.array([[5, 9], [9, 5]], dtype=np.uint16)
    mode, cover = majority(hi, 2)
    assert mode[0, 0] == 5 and cover[0, 0] == 0.5


def test_one_pixel_rung_survives_polygons_at_tolerance_zero():
    g = np.zeros((20, 30), np.uint16)
    g[10, 2:28] = 4
    for tracer in ("package",):
        m, seg = variant_mask(g, 4, 30, 20, mapping="polygon", tracer=tracer, tol_px=0.0)
        np.testing.assert_array_equal(m, g == 4)
    m, _ = variant_mask(g, 4, 30, 20, mapping="rle")
    np.testing.assert_array_equal(m, g == 4)
    assert max_inscribed_width(g == 4) < 3


def test_iou_dice_boundary_f_by_hand():
    a = np.zeros((10, 10), bool)
    b = np.zeros((10, 10), bool)
    a[2:6, 2:6] = True  # 16 px
    b[2:6, 4:8] = True  # 16 px, overlap 8
    assert iou(a, b) == pytest.approx(8 / 24)
    assert dice(a, b) == pytest.approx(16 / 32)
    assert boundary_f(a, a) == 1.0
    assert iou(np.zeros((3, 3), bool), np.zeros((3, 3), bool)) == 1.0


def test_panoptic_quality_by_hand():
    ref = np.zeros((4, 8), int)
    ref[:, :4] = 1  # 16 px
    ref[:, 4:] = 2  # 16 px
    pred = np.zeros((4, 8), int)
    pred[:, :3] = 1  # IoU 12/16 with ref 1 → match
    pred[:, 3:5] = 3  # overlaps both by 4 → no match: FP
    pred[:, 5:] = 2  # IoU 12/16 with ref 2 → match
    one_class = {1: 1, 2: 1, 3: 1}
    q = panoptic_quality(pred, ref, one_class, one_class)
    assert (q["tp"], q["fp"], q["fn"]) == (2, 1, 0)
    assert q["pq"] == pytest.approx((0.75 + 0.75) / (2 + 0.5))
    # the same maps with segment 2 predicted as another class: no match across classes,
    # so class 1 has TP 1, FP 1 (segment 3) and class 2 one FN, class 3 one FP
    q = panoptic_quality(pred, ref, {1: 1, 2: 3, 3: 1}, {1: 1, 2: 2})
    assert (q["tp"], q["fp"], q["fn"], q["n"]) == (1, 2, 1, 3)
    assert q["pq"] == pytest.approx((0.75 / (1 + 0.5) + 0 + 0) / 3)


def test_panoptic_quality_leaves_void_out():
    ref = np.zeros((4, 8), int)
    ref[:, :4] = 1  # 16 px of class 1; columns 4-7 are void
    pred = np.zeros((4, 8), int)
    pred[:, 1:6] = 1  # 12 px on the segment, 8 px on void: IoU 12 / (20 + 16 − 12 − 8) = 0.75
    pred[:, 6:] = 2  # wholly on void: no false positive
    q = panoptic_quality(pred, ref, {1: 1, 2: 1}, {1: 1})
    assert (q["tp"], q["fp"], q["fn"]) == (1, 0, 0)
    assert q["pq"] == pytest.approx(0.75) and q["sq"] == pytest.approx(0.75) and q["rq"] == 1.0


def test_supersampled_labeller_gives_majority_depth_and_coverage():
    intr = Intrinsics.from_hfov(32, 24, 90.0)
    lab = Labeller(square_scene(), intr, (32, 24), supersample=4).cast(pose())
    mode, cover = reference(Labeller(square_scene(), intr, (128, 96)), pose(), 4)
    np.testing.assert_array_equal(lab.instance, mode)
    np.testing.assert_array_equal(lab.coverage, cover)
    np.testing.assert_allclose(lab.depth[lab.instance == 7], 5.0, atol=1e-5)
    assert np.all(np.isinf(lab.depth[lab.instance == 0]))
    assert np.all(lab.class_id[lab.instance == 7] == 2) and np.all(lab.class_id[lab.instance == 0] == 0)


def test_pipeline_coverage_output(tmp_path, tiny_dict):
    import cv2

    from mine_o3d.config import parse_config

    from .helpers import run

    tiny_dict["trajectory"]["frames"] = 1
    tiny_dict["camera"]["supersample"] = 2
    tiny_dict["outputs"] = {"coverage": True, "panoptic": False, "meshes": False}
    run(parse_config(tiny_dict), tmp_path / "o")
    cov = cv2.imread(str(tmp_path / "o/scenes/scene_000/coverage/000000.png"), cv2.IMREAD_UNCHANGED)
    assert cov.shape == (96, 128) and set(np.unique(cov)) <= {64, 128, 191, 255}  # 1/4 … 4/4


def test_coverage_needs_supersampling(tiny_dict):
    from mine_o3d.config import parse_config
    from mine_o3d.core.errors import ConfigError

    tiny_dict["outputs"] = {"coverage": True}
    with pytest.raises(ConfigError, match="outputs.coverage: needs camera.supersample > 1"):
        parse_config(tiny_dict)


def test_criterion_by_hand():
    ref = np.zeros((20, 20), np.uint16)
    ref[0:10, 0:10] = 4  # 100 px: counts for the mean
    ref[15:17, 15:17] = 5  # 4 px: pooled only
    ref[19, 0:3] = 6  # 3 px: under MIN_PX, left out
    ref[12:20, 0:2] = 2  # stuff: left out
    pred = ref.copy()
    pred[0:10, 9] = 0  # instance 4: IoU 90 / 100
    pred[15, 15] = 0  # instance 5: IoU 3 / 4
    rows = overlaps(pred, ref, first_id=4)
    assert rows.tolist() == [[100, 90, 100], [4, 3, 4]]
    c = criterion(rows)
    assert c["pooled_iou"] == pytest.approx(93 / 104) and c["mean_iou_100"] == pytest.approx(0.9)
    assert (c["instances"], c["instances_100"], c["passes"]) == (2, 1, False)
    assert criterion(overlaps(ref, ref, first_id=4))["passes"]


@pytest.mark.slow
def test_default_labels_meet_the_fidelity_criterion_on_real_casts():
    """The default (one ray per pixel at image size) against the 8×8 reference,
    on four of the 30 bench poses (docs/fidelity.md holds all 30; a reference
    cast is ~20 Mrays, so the test takes a sample of them)."""
    from mine_o3d import build_variation
    from mine_o3d.config import load_config
    from mine_o3d.scene.build import FIRST_THING_ID

    cfg = load_config("trajectories/tunnel.yaml", {"outputs.rgb": False})
    var = build_variation(cfg, 0, None)
    intr, reach, cull = var.intrinsics, cfg.camera.max_depth_m, cfg.tunnel.cull_segment_m
    assert cfg.grid == (intr.width, intr.height) and cfg.camera.supersample == 1  # the default
    ref = Labeller(var.scene, intr, (intr.width * REFERENCE_S, intr.height * REFERENCE_S), max_range=reach,
                   cull_segment=cull)
    lab = Labeller(var.scene, intr, cfg.grid, max_range=reach, cull_segment=cull)
    bench_poses = np.linspace(0, len(var.walk.times) - 1, 30).round().astype(int)  # as bench/fidelity.py
    rows = []
    for f in bench_poses[[10, 13, 16, 19]]:
        pose, station = var.walk.world_from_camera[f], float(var.walk.stations[f])
        ref_map, _ = majority(ref.cast(pose, station).instance, REFERENCE_S)
        rows.append(overlaps(lab.cast(pose, station).instance, ref_map, FIRST_THING_ID, annotated_ids(var.scene)))
    c = criterion(np.concatenate(rows))
    assert c["instances_100"] >= 20
    assert c["pooled_iou"] >= POOLED_IOU_MIN and c["mean_iou_100"] >= MEAN_IOU_MIN, c
