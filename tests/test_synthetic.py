"""Synthetic chessboard photos: pixel convention, anti-aliasing, truth, end to end.

The renderer is checked against things it does not compute itself: a
chessboard drawn pixel by pixel with numpy slices (OpenCV's convention: the
edge between columns 79 and 80 is at u = 79.5), cv2.projectPoints for the
true corners, OpenCV's detector for the corners it sees, and finally the
camera that camlib.calibrate recovers from the rendered images.
"""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from camlib.calibration.detect import board_points, find_corners
from camlib.calibration.synthetic import (
    DEFAULT_DIST,
    DEFAULT_K,
    board_pose,
    render_chessboard,
    synthetic_calibration_set,
)

PATTERN = (9, 6)
SQUARE = 0.025
CLEAN = dict(blur_sigma=0.0, noise_sigma=0.0, vignetting=0.0, gradient=0.0)


def _drawn_board(width, height, x0, y0, px, pattern=PATTERN, dark=30, light=200):
    """A chessboard drawn with slices: square (m, n) covers columns x0 + m px .. x0 + (m + 1) px - 1."""
    cols, rows = pattern
    img = np.full((height, width), light, np.uint8)
    for n in range(rows + 1):
        for m in range(cols + 1):
            if (m + n) % 2 == 0:
                img[y0 + n * px : y0 + (n + 1) * px, x0 + m * px : x0 + (m + 1) * px] = dark
    return img


@pytest.fixture(scope="module")
def calib_set():
    """Six distorted, blurred, noisy 640x480 views (about 0.3 s each)."""
    return synthetic_calibration_set(6, seed=11)


def _match_order(detected, truth):
    """OpenCV may number a board from either end: put the detection in the truth's order."""
    if np.linalg.norm(detected[0] - truth[0]) > np.linalg.norm(detected[-1] - truth[0]):
        return detected[::-1]
    return detected


def test_fronto_parallel_render_equals_the_board_drawn_by_slices():
    # 20 px squares whose edges fall between pixels: the inner corner (0, 0)
    # sits between columns 79 and 80 and rows 59 and 60, i.e. at (79.5, 59.5)
    # in OpenCV's convention. Rendering that camera must give exactly the
    # array drawn with slices, pixel for pixel.
    px, x0, y0 = 20, 60, 40
    drawn = _drawn_board(320, 240, x0, y0, px)
    f = 1000.0  # 0.02 m squares at 1 m: 20 px
    K = np.array([[f, 0, x0 + px - 0.5], [0, f, y0 + px - 0.5], [0, 0, 1]])
    view = render_chessboard(K, None, np.eye(3), [0, 0, 1.0], (320, 240), PATTERN, 0.02,
                             margin=2.0, levels=(30, 200, 200), **CLEAN)
    np.testing.assert_array_equal(view.image, drawn)
    np.testing.assert_allclose(view.corners[0], [79.5, 59.5], atol=1e-12)


def test_opencv_detects_an_edge_between_columns_79_and_80_at_79_5():
    # The convention itself, on the array drawn by slices (no camlib rendering).
    drawn = _drawn_board(320, 240, 60, 40, 20)
    corners = find_corners(drawn, PATTERN, method="classic", subpix_window=5)
    j, i = np.meshgrid(np.arange(9), np.arange(6))
    expected = np.stack([79.5 + 20 * j.ravel(), 59.5 + 20 * i.ravel()], axis=1)
    np.testing.assert_allclose(_match_order(corners, expected), expected, atol=0.01)


def test_an_edge_through_a_pixel_centre_gives_the_mean_of_both_levels():
    # Corner 0 at u = 80.0 exactly: the edge cuts column 80 in halves, and the
    # 4x4 supersampling sees two samples on each side in every row.
    K = np.array([[1000.0, 0, 80.0], [0, 1000.0, 60.0], [0, 0, 1]])
    view = render_chessboard(K, None, np.eye(3), [0, 0, 1.0], (320, 240), PATTERN, 0.02,
                             levels=(20, 220, 220), supersample=4, **CLEAN)
    # rows 62..78 lie inside the band of squares below corner row 0 (v 60..80)
    col = view.image[62:79, 80].astype(float)
    assert np.all(col == 120.0)
    # without anti-aliasing a pixel is all one level or the other
    hard = render_chessboard(K, None, np.eye(3), [0, 0, 1.0], (320, 240), PATTERN, 0.02,
                             levels=(20, 220, 220), supersample=1, **CLEAN)
    assert set(np.unique(hard.image)) <= {20, 220}


def test_true_corners_are_opencv_projections(calib_set):
    s = calib_set
    model = board_points(PATTERN, SQUARE)
    for R, t, corners in zip(s.R, s.t, s.corners):
        rvec, _ = cv2.Rodrigues(R)
        ref, _ = cv2.projectPoints(model, rvec, t, s.K, s.dist)
        np.testing.assert_allclose(corners, ref.reshape(-1, 2), atol=1e-9)


def test_detected_corners_match_the_truth_without_half_pixel_bias(calib_set):
    s = calib_set
    errors = []
    for image, truth in zip(s.images, s.corners):
        found = find_corners(image, PATTERN, method="classic")
        assert found is not None
        errors.append(_match_order(found, truth) - truth)
    e = np.concatenate(errors)
    mean_error = np.linalg.norm(e, axis=1).mean()
    bias = e.mean(axis=0)
    assert mean_error < 0.06, mean_error
    # a renderer off by half a pixel would give a bias of 0.5 in u and v
    assert np.all(np.abs(bias) < 0.02), bias


def test_the_photo_effects_are_there_and_seeded():
    K, d = DEFAULT_K, DEFAULT_DIST
    R, t = board_pose([10, -15, 5], [0.0, 0.0, 0.45])
    a = render_chessboard(K, d, R, t, seed=5)
    b = render_chessboard(K, d, R, t, seed=5)
    c = render_chessboard(K, d, R, t, seed=6)
    np.testing.assert_array_equal(a.image, b.image)
    assert np.any(a.image != c.image)
    # vignetting: the background is darker in the image corners than near the middle
    img = a.image.astype(float)
    assert img[:20, :20].mean() < img[230:250, :20].mean()
    # noise: the background is not flat
    assert img[:40, :40].std() > 0.5
    # blur: the steepest step between neighbouring pixels is much smaller
    sharp = render_chessboard(K, d, R, t, seed=5, **CLEAN).image.astype(float)
    steepest = np.abs(np.diff(img, axis=1)).max()
    assert steepest < 0.75 * np.abs(np.diff(sharp, axis=1)).max()


def test_distortion_bends_the_board_as_the_truth_says():
    # The same pose with and without distortion: the detected corners follow
    # each camera's projection (an independent check that the inverse mapping
    # uses the exact undistortion).
    R, t = board_pose([0, 20, 0], [0.02, 0.01, 0.42])
    for d in (None, DEFAULT_DIST):
        view = render_chessboard(DEFAULT_K, d, R, t, seed=1)
        found = _match_order(find_corners(view.image, PATTERN), view.corners)
        error = np.linalg.norm(found - view.corners, axis=1)
        assert error.mean() < 0.06 and error.max() < 0.3, (error.mean(), error.max())
    straight = render_chessboard(DEFAULT_K, None, R, t, seed=1).corners
    bent = render_chessboard(DEFAULT_K, DEFAULT_DIST, R, t, seed=1).corners
    assert np.abs(straight - bent).max() > 5.0


def test_calibration_from_rendered_images_recovers_the_camera(calib_set):
    from camlib import calibrate

    s = calib_set
    image_points = []
    for image in s.images:
        found = find_corners(image, PATTERN)
        assert found is not None
        image_points.append(found)
    result = calibrate(s.object_points, image_points, s.image_size, dist_model="k1k2p1p2")
    K = np.asarray(result.K)
    assert abs(K[0, 0] / s.K[0, 0] - 1) < 0.005
    assert abs(K[1, 1] / s.K[1, 1] - 1) < 0.005
    assert abs(K[0, 2] - s.K[0, 2]) < 3.0
    assert abs(K[1, 2] - s.K[1, 2]) < 3.0
    dist = np.asarray(result.dist).ravel()
    assert abs(dist[0] - s.dist[0]) < 0.02
    assert abs(dist[1] - s.dist[1]) < 0.05
    assert result.rms < 0.1


def test_bad_input():
    R, t = board_pose([0, 0, 0], [0, 0, 0.5])
    with pytest.raises(ValueError, match="outside the 640x480 image"):
        render_chessboard(DEFAULT_K, None, R, [0.5, 0, 0.5])
    with pytest.raises(ValueError, match="supersample"):
        render_chessboard(DEFAULT_K, None, R, t, supersample=0)
    with pytest.raises(ValueError, match="image_size"):
        render_chessboard(DEFAULT_K, None, R, t, image_size=(640,))
    with pytest.raises(ValueError, match="R: received"):
        render_chessboard(DEFAULT_K, None, 2 * R, t)
    with pytest.raises(ValueError, match="dist"):
        render_chessboard(DEFAULT_K, [0.1, 0.0, 0.0], R, t)
    with pytest.raises(ValueError, match="n_views"):
        synthetic_calibration_set(0)
    # a strong barrel lens (k1 = -0.6) folds at r = 0.50 (normalised): a board
    # whose outer corners lie beyond it would have a false truth
    near = board_pose([0, 0, 0], [0, 0, 0.15])
    with pytest.raises(ValueError, match="4 of 54 corners lie beyond the radius where this lens folds"):
        render_chessboard(DEFAULT_K, [-0.6, 0, 0, 0, 0], *near)


def test_pixels_beyond_the_fold_show_the_background():
    # The same lens with the board inside the invertible part: no error, and
    # the image corners (beyond the fold) are background, not board.
    R, t = board_pose([0, 0, 0], [0, 0, 0.2])
    view = render_chessboard(DEFAULT_K, [-0.6, 0, 0, 0, 0], R, t, levels=(20, 230, 90), **CLEAN)
    assert view.image[0, 0] == 90 and view.image[-1, -1] == 90
    found = _match_order(find_corners(view.image, PATTERN), view.corners)
    assert np.linalg.norm(found - view.corners, axis=1).mean() < 0.1
