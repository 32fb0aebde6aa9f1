"""Polygon and RLE round trips on hand-made masks."""

import numpy as np
import pytest
from pycocotools import mask as mask_utils

from mine_o3d.dataset.annotate import annotate, polygons_decode_exactly, signed_area, trace, upsample_nearest


def decode(seg, h, w):
    if isinstance(seg, list):
        return mask_utils.decode(mask_utils.merge(mask_utils.frPyObjects(seg, h, w)))
    return mask_utils.decode(seg)


def masks():
    h, w = 20, 24
    out = {}
    m = np.zeros((h, w), np.uint16)
    m[3:9, 4:12] = 5
    out["square"] = m
    m = np.zeros((h, w), np.uint16)
    m[2:15, 3:6] = 5
    m[12:15, 3:14] = 5
    out["L"] = m
    m = np.zeros((h, w), np.uint16)
    m[4:16, 4:16] = 5
    m[8:12, 8:12] = 0
    out["donut"] = m
    m = np.zeros((h, w), np.uint16)
    m[2:10, 2:8] = 5
    m[2:10, 8:14] = 6  # touching neighbour
    out["touching"] = m
    m = np.zeros((h, w), np.uint16)
    m[10, 1:23] = 5  # one-pixel-wide rung
    out["line"] = m
    m = np.zeros((h, w), np.uint16)
    m[2:18, 2:22] = 5
    m[:, 7] = 0  # occluder columns split it in three
    m[:, 15:17] = 0
    out["split3"] = m
    m = np.zeros((h, w), np.uint16)
    for i in range(8):
        m[2 + i, 2 + i] = 5  # diagonal: one 8-connected piece
    out["diagonal"] = m
    return out


@pytest.mark.parametrize("name", list(masks()))
def test_rle_round_trip_is_exact(name):
    m = masks()[name]
    h, w = m.shape
    ids = [int(i) for i in np.unique(m) if i]
    anns = annotate(m, ids, w, h, polygons=False, min_area=1)
    assert [a.instance_id for a in anns] == ids
    for a in anns:
        d = decode(a.segmentation, h, w)
        np.testing.assert_array_equal(d, (m == a.instance_id).astype(np.uint8))
        assert a.area == int((m == a.instance_id).sum())
        x, y, bw, bh = a.bbox_xywh
        ys, xs = np.nonzero(m == a.instance_id)
        assert (x, y, x + bw - 1, y + bh - 1) == (xs.min(), ys.min(), xs.max(), ys.max())


@pytest.mark.parametrize("name", [n for n in masks() if n != "donut"])
def test_polygons_decode_to_the_same_pixels(name):
    m = masks()[name]
    h, w = m.shape
    ids = [int(i) for i in np.unique(m) if i]
    for a in annotate(m, ids, w, h, polygons=True, min_area=1):
        assert isinstance(a.segmentation, list)
        np.testing.assert_array_equal(decode(a.segmentation, h, w), (m == a.instance_id).astype(np.uint8))


def test_donut_keeps_its_hole_and_falls_back_to_rle():
    m = masks()["donut"]
    lines = trace(m == 5)
    assert len(lines.outer) == 1 and len(lines.holes) == 1
    # outer clockwise (positive shoelace in image coordinates), hole counter-clockwise
    assert signed_area(lines.outer[0]) == pytest.approx(144.0)
    assert signed_area(lines.holes[0]) == pytest.approx(-16.0)
    (a,) = annotate(m, [5], 24, 20, polygons=True, min_area=1)
    assert isinstance(a.segmentation, dict)  # RLE: polygons cannot hold holes
    np.testing.assert_array_equal(decode(a.segmentation, 20, 24), (m == 5).astype(np.uint8))


def test_split_instance_gives_every_piece_and_counts_them():
    m = masks()["split3"]
    lines = trace(m == 5)
    assert len(lines.outer) == 3
    assert all(signed_area(p) > 0 for p in lines.outer)
    (a,) = annotate(m, [5], 24, 20, polygons=True, min_area=1)
    assert a.num_pieces == 3 and len(a.segmentation) == 3


def test_one_pixel_line_has_its_full_area():
    lines = trace(masks()["line"] == 5)
    assert len(lines.outer) == 1
    assert signed_area(lines.outer[0]) == pytest.approx(22.0)


def test_min_area_drops_small_instances():
    m = np.zeros((10, 10), np.uint16)
    m[1, 1] = 4
    m[3:6, 3:6] = 7
    anns = annotate(m, [4, 7], 10, 10, polygons=False, min_area=4)
    assert [a.instance_id for a in anns] == [7]


def test_upsample_uses_pixel_centres_and_polygons_scale_with_the_grid():
    g = np.zeros((4, 4), np.uint16)
    g[1:3, 1:3] = 9
    img = upsample_nearest(g, 8, 8)
    expect = np.zeros((8, 8), np.uint16)
    expect[2:6, 2:6] = 9
    np.testing.assert_array_equal(img, expect)
    (a,) = annotate(g, [9], 8, 8, polygons=True, min_area=1)
    np.testing.assert_array_equal(decode(a.segmentation, 8, 8), (expect == 9).astype(np.uint8))
    assert a.area == 16 and a.bbox_xywh == (2, 2, 4, 4)


@pytest.mark.parametrize("name", ["diagonal", "L", "split3", "touching"])
def test_polygons_on_a_coarse_grid_decode_exactly_at_image_size(name):
    # the 8-connected follower cuts corners diagonally; the outline must not
    g = masks()[name]
    h, w = g.shape
    ids = [int(i) for i in np.unique(g) if i]
    for a in annotate(g, ids, 2 * w, 2 * h, polygons=True, min_area=1):
        truth = (upsample_nearest(g, 2 * w, 2 * h) == a.instance_id).astype(np.uint8)
        np.testing.assert_array_equal(decode(a.segmentation, 2 * h, 2 * w), truth)


@pytest.mark.parametrize("shape", [(1, 1), (1, 9), (9, 1), (7, 5), (32, 48)])
def test_runs_match_pycocotools_on_random_maps(shape):
    """Runs' area, bbox and RLE of every id equal pycocotools' own encoding of its mask."""
    from mine_o3d.dataset.annotate import Runs

    rng = np.random.default_rng(sum(shape))
    for trial in range(20):
        k = int(rng.integers(1, 6))
        m = rng.integers(0, k, shape).astype(np.uint16)
        if trial % 2:  # blocky maps: long runs that cross column boundaries
            blocks = rng.integers(0, k, (shape[0] // 3 + 1, shape[1] // 3 + 1))
            m = np.kron(blocks, np.ones((3, 3), int))[: shape[0], : shape[1]].astype(np.uint16)
        runs = Runs(m)
        present = np.unique(m)
        runs.encode(present)
        for i in present:
            ref = mask_utils.encode(np.asfortranarray((m == i).astype(np.uint8)))
            assert runs.rle(i)["counts"] == ref["counts"].decode("ascii")
            assert runs.area[i] == int(mask_utils.area(ref))
            assert runs.bbox_xywh(i) == tuple(int(v) for v in mask_utils.toBbox(ref))
        assert [i for i in range(len(runs.area)) if runs.area[i]] == present.tolist()


@pytest.mark.parametrize("dtype", [np.uint16, np.int32])  # OpenCV's table look-up and numpy's isin
def test_panoptic_segments_void_small_ones(dtype):
    from mine_o3d.dataset.annotate import panoptic_segments

    m = np.zeros((6, 8), dtype)
    m[0, :2] = 7  # 2 px: under min_area
    m[2:4, 2:7] = 9  # 10 px
    m[5, 7] = 300  # 1 px, id beyond 255
    seg, info = panoptic_segments(m, {7: 1, 9: 2, 300: 3}, min_area=4)
    expect = m.copy()
    expect[m == 7] = 0
    expect[m == 300] = 0
    assert seg.dtype == m.dtype and np.array_equal(seg, expect)
    assert [(s["id"], s["category_id"], s["area"], s["bbox"]) for s in info] == [(9, 2, 10, [2, 2, 5, 2])]


def blobs(rows, cols, n=36, seed=0):
    """A (rows, cols) map of overlapping ellipses of ids 4 … n + 3 (pieces and holes arise)."""
    rng = np.random.default_rng(seed)
    g = np.zeros((rows, cols), np.uint16)
    yy, xx = np.ogrid[:rows, :cols]
    for k in range(4, n + 4):
        cy, cx, r = rng.integers(0, rows), rng.integers(0, cols), rng.integers(2, rows // 8)
        g[(yy - cy) ** 2 / r**2 + (xx - cx) ** 2 / (r**2 * rng.uniform(0.2, 3.0)) < 1] = k
    return g


@pytest.mark.parametrize("grid, image", [((256, 256), (640, 480)), ((640, 480), (640, 480)), ((320, 240), (640, 480)),
                                         ((100, 75), (128, 96))])
def test_polygons_decode_exactly_for_any_grid_and_agree_with_area_and_bbox(grid, image):
    # grid 256×256 on a 640×480 image: scaled grid corners would fall between
    # pixel corners (2.5 px per cell across, 1.875 down)
    (cols, rows), (w, h) = grid, image
    g = blobs(rows, cols)
    ids = [int(i) for i in np.unique(g) if i]
    img = upsample_nearest(g, w, h)
    anns = annotate(g, ids, w, h, polygons=True, min_area=1)
    assert [a.instance_id for a in anns] == ids
    n_poly = 0
    for a in anns:
        truth = (img == a.instance_id).astype(np.uint8)
        if isinstance(a.segmentation, list):
            n_poly += 1
            rle = mask_utils.merge(mask_utils.frPyObjects(a.segmentation, h, w))
            assert all(float(v).is_integer() for p in a.segmentation for v in p)  # on pixel corners
        else:
            rle = a.segmentation
        np.testing.assert_array_equal(mask_utils.decode(rle), truth)
        assert a.area == int(mask_utils.area(rle))  # pycocotools' own area and box of the decoded mask
        assert list(a.bbox_xywh) == [int(v) for v in mask_utils.toBbox(rle)]
    assert n_poly >= len(ids) // 2  # most masks here have no hole: they do get polygons


def test_polygons_that_would_not_decode_exactly_stay_rle():
    m = np.zeros((20, 24), np.uint8)
    m[3:9, 4:12] = 1
    rle = mask_utils.encode(np.asfortranarray(m))
    rle["counts"] = rle["counts"].decode("ascii")
    exact = [[4.0, 3.0, 12.0, 3.0, 12.0, 9.0, 4.0, 9.0]]
    shifted = [[4.6, 3.0, 12.6, 3.0, 12.6, 9.0, 4.6, 9.0]]  # fractional corners rasterise a column off
    assert polygons_decode_exactly(exact, rle, 20, 24)
    assert not polygons_decode_exactly(shifted, rle, 20, 24)
