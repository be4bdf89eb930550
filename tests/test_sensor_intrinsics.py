"""camlib.sensor and camlib.intrinsics: the sensor and image frames, K, against OpenCV."""

from __future__ import annotations

import cv2
import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from camlib.intrinsics import (
    cam2image,
    cam2image_homogeneous,
    focal_lengths,
    image2norm,
    intrinsics_3x4,
    intrinsics_from_physical,
    norm2image,
    physical_from_intrinsics,
    pixel_size,
    sensor2image,
)
from camlib.perspective import cam2plane
from camlib.sensor import plane2sensor

K0 = np.array([[812.5, 0.0, 331.25], [0.0, 790.0, 245.5], [0.0, 0.0, 1.0]])
K_SKEW = np.array([[812.5, 3.75, 331.25], [0.0, 790.0, 245.5], [0.0, 0.0, 1.0]])

finite = dict(allow_nan=False, allow_infinity=False)
positive = st.floats(1e-3, 1e3, **finite)


def _points_cam(rng, n=50):
    return np.column_stack([rng.uniform(-2, 2, n), rng.uniform(-1.5, 1.5, n), rng.uniform(0.5, 8, n)])


def _opencv_pixels(points_cam, K):
    """cv2.projectPoints with the identity pose and no distortion."""
    out, _ = cv2.projectPoints(points_cam, np.zeros(3), np.zeros(3), K, None)
    return out.reshape(-1, 2)


# --- against OpenCV ------------------------------------------------------------------------


def test_norm2image_matches_opencv_projectpoints(rng):
    P = _points_cam(rng)
    norm = P[:, :2] / P[:, 2:]
    np.testing.assert_allclose(norm2image(norm, K0), _opencv_pixels(P, K0), rtol=0, atol=1e-9)


def test_cam2image_matches_opencv_projectpoints(rng):
    P = _points_cam(rng)
    np.testing.assert_allclose(cam2image(P, K0), _opencv_pixels(P, K0), rtol=0, atol=1e-9)


def test_image2norm_matches_opencv_undistortpoints(rng):
    uv = rng.uniform([0, 0], [640, 480], (50, 2))
    expected = cv2.undistortPoints(uv.reshape(-1, 1, 2), K0, None).reshape(-1, 2)
    np.testing.assert_allclose(image2norm(uv, K0), expected, rtol=0, atol=1e-12)


def test_skew_enters_as_K_times_the_homogeneous_point(rng):
    # independent computation: K [x y 1]^T, then divide by the last coordinate (= 1)
    norm = rng.uniform(-0.5, 0.5, (40, 2))
    expected = (np.column_stack([norm, np.ones(40)]) @ K_SKEW.T)[:, :2]
    np.testing.assert_allclose(norm2image(norm, K_SKEW), expected, rtol=0, atol=1e-10)
    assert np.abs(norm2image(norm, K_SKEW) - norm2image(norm, K0)).max() > 0.1


def test_cam2image_homogeneous_agrees_with_cam2image(rng):
    P = _points_cam(rng)
    np.testing.assert_allclose(cam2image_homogeneous(P, K_SKEW), cam2image(P, K_SKEW), rtol=1e-13, atol=1e-10)
    M = intrinsics_3x4(K_SKEW)
    assert M.shape == (3, 4)
    np.testing.assert_array_equal(M[:, :3], K_SKEW)
    np.testing.assert_array_equal(M[:, 3], 0.0)


# --- the slides' identities ----------------------------------------------------------------


def test_e4_e5_chain_equals_cam2image_with_K_from_physical(rng):
    # E1 -> E3 -> E4 step by step, against the closed form of E5 with K built by camlib
    f, sensor, image, pp = 0.0061, (0.0072, 0.0051), (1024, 768), (0.013, -0.021)
    P = _points_cam(rng)
    chain = sensor2image(plane2sensor(cam2plane(P, f), sensor, pp), image)
    K = intrinsics_from_physical(f, sensor, image, pp)
    np.testing.assert_allclose(chain, cam2image(P, K), rtol=0, atol=1e-9)
    # and the expanded E4 written out by hand
    i_w, i_h = image
    s_w, s_h = sensor
    u = i_w * f / s_w * P[:, 0] / P[:, 2] + i_w * (pp[0] + 0.5)
    v = i_h * f / s_h * P[:, 1] / P[:, 2] + i_h * (pp[1] + 0.5)
    np.testing.assert_allclose(chain, np.column_stack([u, v]), rtol=0, atol=1e-9)


def test_centre_convention_is_half_a_pixel_less():
    f, sensor, image, pp = 0.004, (0.0048, 0.0036), (800, 600), (0.01, 0.02)
    corner = intrinsics_from_physical(f, sensor, image, pp)
    centre = intrinsics_from_physical(f, sensor, image, pp, pixel_origin="centre")
    np.testing.assert_allclose(corner[:2, 2] - centre[:2, 2], [0.5, 0.5], rtol=0, atol=1e-12)
    np.testing.assert_array_equal(corner[:2, :2], centre[:2, :2])
    # the centred principal point: c_x = 0 puts it at (i_w - 1) / 2, the middle pixel centre
    mid = intrinsics_from_physical(f, sensor, image, pixel_origin="centre")
    np.testing.assert_allclose(mid[:2, 2], [399.5, 299.5], rtol=0, atol=1e-12)
    np.testing.assert_allclose(
        sensor2image([[0.0, 0.0]], image, pixel_origin="centre"), [[399.5, 299.5]], rtol=0, atol=1e-12
    )


def test_sensor_corners_map_to_image_corners():
    # the sensor spans [-1/2, 1/2]^2; the slides' O_i is its top-left corner
    uv = sensor2image([[-0.5, -0.5], [0.5, 0.5], [0.5, -0.5]], (640, 480))
    np.testing.assert_array_equal(uv, [[0, 0], [640, 480], [640, 0]])


def test_e6_square_pixels_when_aspect_ratios_match():
    image = (1920, 1080)
    s_h = 0.0054
    s_w = image[0] * s_h / image[1]  # E6: s_w = i_w s_h / i_h
    p_w, p_h = pixel_size((s_w, s_h), image)
    assert p_w == pytest.approx(p_h, rel=1e-14)
    p_w, p_h = pixel_size((s_w * 1.1, s_h), image)
    assert p_w == pytest.approx(1.1 * p_h, rel=1e-14)


@given(positive, positive, positive, positive, positive)
def test_e7_focal_lengths_are_f_over_pixel_size(f, s_w, s_h, i_w, i_h):
    f_u, f_v = focal_lengths(f, (s_w, s_h), (i_w, i_h))
    p_w, p_h = pixel_size((s_w, s_h), (i_w, i_h))
    assert f_u == pytest.approx(f / p_w, rel=1e-12)
    assert f_v == pytest.approx(f / p_h, rel=1e-12)
    assert p_w == pytest.approx(s_w / i_w, rel=1e-15)


def test_plane2sensor_by_hand_and_accepts_two_columns(rng):
    P = _points_cam(rng)
    plane = cam2plane(P, 0.005)
    s, c = (0.0064, 0.0048), (0.01, -0.02)
    expected = np.column_stack([plane[:, 0] / s[0] + c[0], plane[:, 1] / s[1] + c[1]])
    np.testing.assert_allclose(plane2sensor(plane, s, c), expected, rtol=0, atol=1e-15)
    np.testing.assert_array_equal(plane2sensor(plane[:, :2], s, c), plane2sensor(plane, s, c))


# --- round trips -----------------------------------------------------------------------------

skews = st.one_of(st.just(0.0), st.floats(-20, 20, **finite))


@given(
    st.floats(100, 5000, **finite),
    st.floats(100, 5000, **finite),
    skews,
    st.floats(-500, 2000, **finite),
    st.floats(-500, 2000, **finite),
    st.lists(st.floats(-2, 2, **finite), min_size=2, max_size=2),
)
def test_image2norm_inverts_norm2image(f_u, f_v, skew, c_u, c_v, xy):
    K = np.array([[f_u, skew, c_u], [0.0, f_v, c_v], [0.0, 0.0, 1.0]])
    norm = np.array([xy, [0.1, -0.2], [0.0, 0.0]])
    np.testing.assert_allclose(image2norm(norm2image(norm, K), K), norm, rtol=0, atol=1e-12)
    uv = norm2image(norm, K)
    np.testing.assert_allclose(norm2image(image2norm(uv, K), K), uv, rtol=1e-13, atol=1e-9)


@given(
    st.floats(1e-3, 0.2, **finite),
    st.floats(1e-3, 0.05, **finite),
    st.floats(1e-3, 0.05, **finite),
    st.integers(16, 8000),
    st.integers(16, 8000),
    st.floats(-0.2, 0.2, **finite),
    st.floats(-0.2, 0.2, **finite),
    st.sampled_from(["corner", "centre"]),
)
def test_physical_from_intrinsics_inverts_intrinsics_from_physical(f, s_w, s_h, i_w, i_h, c_x, c_y, origin):
    K = intrinsics_from_physical(f, (s_w, s_h), (i_w, i_h), (c_x, c_y), pixel_origin=origin)
    f2, (c_x2, c_y2) = physical_from_intrinsics(K, (s_w, s_h), (i_w, i_h), pixel_origin=origin)
    assert f2 == pytest.approx(f, rel=1e-12)
    assert c_x2 == pytest.approx(c_x, abs=1e-12)
    assert c_y2 == pytest.approx(c_y, abs=1e-12)


def test_physical_from_intrinsics_rejects_inconsistent_focal_lengths():
    # f_u / f_v = 1.2 but the sensor's pixels are square: no single f fits
    K = [[960.0, 0, 320], [0, 800, 240], [0, 0, 1]]
    with pytest.raises(ValueError, match=r"f_u = 960.0 and f_v = 800.0"):
        physical_from_intrinsics(K, (0.0064, 0.0048), (640, 480))
    (f_from_u, f_from_v), _ = physical_from_intrinsics(K, (0.0064, 0.0048), (640, 480), both=True)
    assert f_from_u == pytest.approx(960 * 0.0064 / 640, rel=1e-14)
    assert f_from_v == pytest.approx(800 * 0.0048 / 480, rel=1e-14)


def test_physical_from_intrinsics_rejects_skew():
    with pytest.raises(ValueError, match="skew"):
        physical_from_intrinsics(K_SKEW, (0.0064, 0.0048), (640, 480))


# --- shapes, batches, points behind ----------------------------------------------------------


def test_batch_dimensions_pass_through(rng):
    P = rng.uniform([-1, -1, 1], [1, 1, 5], (4, 3, 7, 3))
    uv = cam2image(P, K_SKEW)
    assert uv.shape == (4, 3, 7, 2)
    np.testing.assert_allclose(uv[2, 1], cam2image(P[2, 1], K_SKEW), rtol=0, atol=0)
    norm = rng.uniform(-1, 1, (2, 5, 2))
    assert norm2image(norm, K0).shape == (2, 5, 2)
    assert image2norm(norm, K0).shape == (2, 5, 2)
    assert sensor2image(norm, (640, 480)).shape == (2, 5, 2)
    assert plane2sensor(P, (0.01, 0.01)).shape == (4, 3, 7, 2)


def test_cam2image_points_behind_are_nan_or_raise():
    P = np.array([[0.1, 0.1, 2.0], [0.1, 0.1, 0.0], [0.1, 0.1, -3.0]])
    uv = cam2image(P, K0)
    assert np.all(np.isfinite(uv[0]))
    assert np.all(np.isnan(uv[1:]))
    assert np.all(np.isnan(cam2image_homogeneous(P, K0)[1:]))
    with pytest.raises(ValueError, match=r"2 point\(s\) on or behind the camera .* first at index \(1,\)"):
        cam2image(P, K0, behind="raise")
    with pytest.raises(ValueError, match="behind"):
        cam2image(P, K0, behind="ignore")


# --- bad input -------------------------------------------------------------------------------


def test_single_point_must_be_a_row():
    with pytest.raises(ValueError, match=r"shape \(2,\).*points are rows"):
        norm2image([0.1, 0.2], K0)


def test_columns_instead_of_rows_are_rejected():
    with pytest.raises(ValueError, match=r"shape \(2, 5\).*not columns"):
        image2norm(np.zeros((2, 5)), K0)


def test_three_columns_where_two_expected():
    with pytest.raises(ValueError, match=r"received an array of shape \(4, 3\), expected shape \(\.\.\., N, 2\)"):
        norm2image(np.zeros((4, 3)), K0)
    with pytest.raises(ValueError, match=r"shape \(4, 4\), expected shape \(\.\.\., N, 3\)"):
        plane2sensor(np.zeros((4, 4)), (0.01, 0.01))


def test_non_finite_points_are_rejected():
    with pytest.raises(ValueError, match=r"points_norm: received 1 non-finite"):
        norm2image([[0.1, np.nan]], K0)
    with pytest.raises(ValueError, match=r"pixels: received 1 non-finite"):
        image2norm([[np.inf, 1.0]], K0)


def test_K_with_zero_focal_length_is_rejected():
    K = K0.copy()
    K[1, 1] = 0.0
    with pytest.raises(ValueError, match=r"focal length K\[1, 1\] = 0.0"):
        norm2image([[0.1, 0.2]], K)
    with pytest.raises(ValueError, match=r"focal length K\[1, 1\] = 0.0"):
        image2norm([[0.1, 0.2]], K)


def test_K_of_wrong_shape_is_rejected():
    with pytest.raises(ValueError, match=r"K: received an array of shape \(3, 4\)"):
        cam2image([[0.0, 0.0, 1.0]], intrinsics_3x4(K0))


@pytest.mark.parametrize("bad", [(0, 480), (640, -1), (640, np.nan)])
def test_non_positive_image_size_is_rejected(bad):
    with pytest.raises(ValueError, match=r"image_size\[[01]\] \((width|height)\): received .*expected a finite number > 0"):
        sensor2image([[0.0, 0.0]], bad)
    with pytest.raises(ValueError, match="image_size"):
        intrinsics_from_physical(0.004, (0.0064, 0.0048), bad)


@pytest.mark.parametrize("bad", [(0.0, 0.0048), (0.0064, -0.0048)])
def test_non_positive_sensor_size_is_rejected(bad):
    with pytest.raises(ValueError, match=r"sensor_size\[[01]\]"):
        pixel_size(bad, (640, 480))
    with pytest.raises(ValueError, match=r"sensor_size\[[01]\]"):
        plane2sensor([[0.0, 0.0, 0.004]], bad)


def test_size_must_be_a_pair():
    with pytest.raises(ValueError, match=r"image_size: received the scalar 640, expected a \(width, height\) pair"):
        focal_lengths(0.004, (0.0064, 0.0048), 640)
    with pytest.raises(ValueError, match=r"sensor_size: received an array of shape \(3,\)"):
        focal_lengths(0.004, (0.0064, 0.0048, 1.0), (640, 480))


def test_non_positive_focal_length_is_rejected():
    with pytest.raises(ValueError, match=r"f: received -0.004, expected a finite number > 0"):
        intrinsics_from_physical(-0.004, (0.0064, 0.0048), (640, 480))


def test_unknown_pixel_origin_is_rejected():
    with pytest.raises(ValueError, match=r"pixel_origin: received 'middle'"):
        sensor2image([[0.0, 0.0]], (640, 480), pixel_origin="middle")
