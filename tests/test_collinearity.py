"""camlib.collinearity: the slides' E12 against the projection pipeline and OpenCV."""

from __future__ import annotations

import cv2
import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation

from camlib.collinearity import collinearity
from camlib.intrinsics import norm2image
from camlib.perspective import cam2norm
from camlib.pose import world2cam

F_X, F_Y, C_X, C_Y = 910.0, 890.0, 640.5, 360.25
K = np.array([[F_X, 0.0, C_X], [0.0, F_Y, C_Y], [0.0, 0.0, 1.0]])

finite = dict(allow_nan=False, allow_infinity=False)


def _scene(rng, n=60):
    R = Rotation.from_rotvec(rng.uniform(-1, 1, 3)).as_matrix()
    t = np.array([rng.uniform(-0.3, 0.3), rng.uniform(-0.3, 0.3), rng.uniform(5, 9)])
    X = rng.uniform(-1.5, 1.5, (n, 3))
    return X, R, t


def test_matches_the_pipeline(rng):
    for _ in range(5):
        X, R, t = _scene(rng)
        pipeline = norm2image(cam2norm(world2cam(X, R, t)), K)
        np.testing.assert_allclose(collinearity(X, F_X, F_Y, C_X, C_Y, R, t), pipeline, rtol=0, atol=1e-9)


def test_matches_opencv_projectpoints(rng):
    X, R, t = _scene(rng)
    expected, _ = cv2.projectPoints(X, cv2.Rodrigues(R)[0], t, K, None)
    got = collinearity(X, F_X, F_Y, C_X, C_Y, R, t.reshape(3, 1))
    np.testing.assert_allclose(got, expected.reshape(-1, 2), rtol=0, atol=1e-9)


@given(
    st.lists(st.floats(-3, 3, **finite), min_size=3, max_size=3),
    st.floats(100, 3000, **finite),
    st.floats(100, 3000, **finite),
    st.floats(-1000, 1000, **finite),
    st.floats(-1000, 1000, **finite),
)
def test_matches_the_pipeline_for_any_camera(rotvec, f_x, f_y, c_x, c_y):
    R = Rotation.from_rotvec(rotvec).as_matrix()
    t = np.array([0.1, -0.2, 10.0])
    X = np.array([[0.5, -0.5, 1.0], [-1.0, 2.0, 0.0], [0.0, 0.0, 0.0]])
    Kh = np.array([[f_x, 0.0, c_x], [0.0, f_y, c_y], [0.0, 0.0, 1.0]])
    pipeline = norm2image(cam2norm(world2cam(X, R, t)), Kh)
    np.testing.assert_allclose(collinearity(X, f_x, f_y, c_x, c_y, R, t), pipeline, rtol=1e-12, atol=1e-9)


def test_batch_dimensions_pass_through(rng):
    X, R, t = _scene(rng, 12)
    Xb = X.reshape(3, 4, 3)
    out = collinearity(Xb, F_X, F_Y, C_X, C_Y, R, t)
    assert out.shape == (3, 4, 2)
    np.testing.assert_array_equal(out.reshape(12, 2), collinearity(X, F_X, F_Y, C_X, C_Y, R, t))


def test_points_behind_the_camera():
    R, t = np.eye(3), np.zeros(3)
    X = np.array([[0.1, 0.1, 1.0], [0.1, 0.1, 0.0], [0.1, 0.1, -2.0]])
    out = collinearity(X, F_X, F_Y, C_X, C_Y, R, t)
    assert np.all(np.isfinite(out[0]))
    assert np.all(np.isnan(out[1:]))
    with pytest.raises(ValueError, match=r"2 point\(s\) on or behind the camera .*first at index \(1,\)"):
        collinearity(X, F_X, F_Y, C_X, C_Y, R, t, behind="raise")


def test_rejects_a_non_rotation_and_a_reflection():
    X = [[0.0, 0.0, 1.0]]
    with pytest.raises(ValueError, match="expected a rotation matrix"):
        collinearity(X, F_X, F_Y, C_X, C_Y, np.ones((3, 3)), np.zeros(3))
    with pytest.raises(ValueError, match="reflection"):
        collinearity(X, F_X, F_Y, C_X, C_Y, np.diag([-1.0, 1.0, 1.0]), np.zeros(3))


def test_rejects_zero_focal_length():
    with pytest.raises(ValueError, match=r"f_y: received 0.0, expected a finite number > 0"):
        collinearity([[0.0, 0.0, 1.0]], F_X, 0.0, C_X, C_Y, np.eye(3), np.zeros(3))


def test_rejects_bad_points_and_values():
    with pytest.raises(ValueError, match=r"points_world: received an array of shape \(3,\)"):
        collinearity([0.0, 0.0, 1.0], F_X, F_Y, C_X, C_Y, np.eye(3), np.zeros(3))
    with pytest.raises(ValueError, match=r"points_world: received an array of shape \(2, 4\)"):
        collinearity(np.ones((2, 4)), F_X, F_Y, C_X, C_Y, np.eye(3), np.zeros(3))
    with pytest.raises(ValueError, match=r"points_world: received 1 non-finite"):
        collinearity([[0.0, np.nan, 1.0]], F_X, F_Y, C_X, C_Y, np.eye(3), np.zeros(3))
    with pytest.raises(ValueError, match=r"c_x: received nan"):
        collinearity([[0.0, 0.0, 1.0]], F_X, F_Y, np.nan, C_Y, np.eye(3), np.zeros(3))
    with pytest.raises(ValueError, match=r"t: received an array of shape \(2,\)"):
        collinearity([[0.0, 0.0, 1.0]], F_X, F_Y, C_X, C_Y, np.eye(3), np.zeros(2))
