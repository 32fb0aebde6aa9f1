"""Centreline splines by arc length, their rotation-minimising frames, and the
rotations and quaternions of poses."""

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from mine_o3d.core.errors import GeometryError
from mine_o3d.core.geometry import Centreline, camera_rotation, matrix_from_quat, quat_from_matrix

from .helpers import ROTATION_LOOKING_ALONG_X, frame_determinants, frame_orthonormality_error


def test_straight_two_point_line_is_exact():
    c = Centreline(np.array([[0.0, 0, 0], [10, 0, 0]]))
    s = c.sample(0.5)
    assert c.length == pytest.approx(10.0, abs=1e-9)
    np.testing.assert_allclose(s.position[:, 0], s.s, atol=1e-9)
    np.testing.assert_allclose(s.tangent, np.tile([1, 0, 0], (len(s.s), 1)), atol=1e-12)
    # left of +x with z up is +y
    np.testing.assert_allclose(s.normal, np.tile([0, 1, 0], (len(s.s), 1)), atol=1e-12)


def test_passes_through_control_points_and_arc_length_is_uniform():
    pts = np.array([[0.0, 0, 0], [20, 0, 0], [40, 10, 1], [60, 30, 3]])
    c = Centreline(pts)
    s = c.sample(0.1)
    d = np.linalg.norm(np.diff(s.position, axis=0), axis=1)
    # chord ≈ arc at 10 cm spacing; equal spacing to 1e-4 relative
    assert np.ptp(d) / d.mean() < 1e-3
    for p in pts:
        assert np.min(np.linalg.norm(s.position - p, axis=1)) < 0.06
    assert frame_orthonormality_error(s) < 1e-9 and np.allclose(frame_determinants(s), 1.0)
    assert np.allclose(np.linalg.norm(s.tangent, axis=1), 1.0, atol=1e-12)


def test_rotation_minimising_frame_does_not_twist_on_planar_bend():
    # a planar curve in the xy-plane: the RMF normal stays in the plane, binormal stays +z
    c = Centreline(np.array([[0.0, 0, 0], [20, 0, 0], [35, 10, 0], [40, 30, 0]]))
    s = c.sample(0.25)
    np.testing.assert_allclose(s.binormal, np.tile([0, 0, 1], (len(s.s), 1)), atol=1e-9)


def test_vertical_shaft_and_duplicates():
    c = Centreline(np.array([[0.0, 0, 0], [0, 0, 0], [0, 0, 1e-5], [0, 0, -30], [0, 0, -60]]))
    s = c.sample(0.5)
    assert np.all(np.isfinite(s.normal))
    assert frame_orthonormality_error(s) < 1e-9
    np.testing.assert_allclose(np.abs(s.tangent[:, 2]), 1.0, atol=1e-9)


def test_single_distinct_point_is_an_error():
    with pytest.raises(GeometryError, match="at least 2 distinct"):
        Centreline(np.array([[1.0, 2, 3], [1, 2, 3]]))


def test_far_from_origin_matches_origin():
    pts = np.array([[0.0, 0, 0], [20, 0, 0], [40, 10, 1]])
    shift = np.array([3e5, 7e6, 1.2e3])
    a = Centreline(pts).sample(0.25)
    b = Centreline(pts + shift).sample(0.25)
    np.testing.assert_allclose(b.position - shift, a.position, atol=1e-8)
    np.testing.assert_allclose(b.normal, a.normal, atol=1e-12)


def test_quaternion_round_trip():
    rng = np.random.default_rng(0)
    for _ in range(50):
        q = rng.normal(size=4)
        q /= np.linalg.norm(q)
        r = matrix_from_quat(q)
        q2 = quat_from_matrix(r)
        np.testing.assert_allclose(matrix_from_quat(q2), r, atol=1e-12)
        assert q2[3] >= 0


def test_camera_rotation_is_opencv_frame():
    r = camera_rotation(np.array([1.0, 0, 0]), np.array([0.0, 0, 1]))
    # x right = -y world, y down = -z world, z forward = +x world
    np.testing.assert_allclose(r[:, 0], [0, -1, 0], atol=1e-12)
    np.testing.assert_allclose(r[:, 1], [0, 0, -1], atol=1e-12)
    np.testing.assert_allclose(r[:, 2], [1, 0, 0], atol=1e-12)
    # the analytic tests' camera (tests/helpers.py) is this one, written out by hand
    np.testing.assert_allclose(r, ROTATION_LOOKING_ALONG_X, atol=1e-12)


point = st.tuples(*[st.floats(-200, 200, allow_nan=False) for _ in range(3)])


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.lists(point, min_size=2, max_size=6))
def test_property_frames_stay_orthonormal(points):
    pts = np.array(points, dtype=np.float64)
    try:
        c = Centreline(pts)
        s = c.sample(max(c.length / 200, 0.05))
    except GeometryError as err:
        # fewer than two distinct points, or an exact reversal: a clear error is the contract
        assert "tunnel.centreline" in str(err)
        return
    assert np.all(np.isfinite(s.position)) and np.all(np.isfinite(s.normal))
    assert frame_orthonormality_error(s) < 1e-9
    assert np.allclose(frame_determinants(s), 1.0, atol=1e-9)
    # no flips between neighbouring samples wherever the sampling resolves the
    # turn (a near-cusp coarser than the spacing is rejected later by the bend check)
    resolved = np.sum(s.tangent[1:] * s.tangent[:-1], axis=1) > 0.5
    assert np.all(np.sum(s.normal[1:] * s.normal[:-1], axis=1)[resolved] > 0)


def test_cross3_is_np_cross_to_the_bit():
    """cross3 stands in for np.cross where a scene build crosses one pair at a time: the same value, bit for bit,
    on random pairs over 16 decades and on extreme ones (zeros, signed zeros, subnormals, inf, NaN)."""
    from mine_o3d.core.geometry import cross3

    rng = np.random.default_rng(11)
    pairs = [(rng.normal(size=3) * 10.0 ** rng.uniform(-8, 8), rng.normal(size=3) * 10.0 ** rng.uniform(-8, 8))
             for _ in range(5000)]
    odd = [0.0, -0.0, 5e-324, -1e308, 1e308, np.inf, -np.inf, np.nan, 1.0]
    pairs += [(np.array(rng.choice(odd, 3)), np.array(rng.choice(odd, 3))) for _ in range(2000)]
    with np.errstate(all="ignore"):
        for a, b in pairs:
            got, want = cross3(a, b), np.cross(a, b)
            assert got.dtype == want.dtype and got.tobytes() == want.tobytes(), (a, b)
