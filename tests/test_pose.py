"""camlib.pose: T S R, the rigid pose, its inverse, world <-> camera, against OpenCV."""

from __future__ import annotations

import cv2
import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation

from camlib.intrinsics import norm2image
from camlib.pose import (
    cam2world,
    invert_pose,
    pose_matrix,
    rigid_pose,
    rotation_matrix,
    scale_matrix,
    translation_matrix,
    world2cam,
)

K = np.array([[820.0, 0.0, 318.0], [0.0, 805.0, 242.0], [0.0, 0.0, 1.0]])

finite = dict(allow_nan=False, allow_infinity=False)
rotvecs = st.lists(st.floats(-3, 3, **finite), min_size=3, max_size=3)
translations = st.lists(st.floats(-10, 10, **finite), min_size=3, max_size=3)
scales = st.lists(st.floats(0.1, 10, **finite), min_size=3, max_size=3)


def _R(rotvec):
    return Rotation.from_rotvec(rotvec).as_matrix()


def test_world2cam_then_norm2image_matches_opencv_projectpoints(rng):
    for _ in range(10):
        rvec = rng.uniform(-2, 2, 3)
        tvec = np.array([rng.uniform(-0.5, 0.5), rng.uniform(-0.5, 0.5), rng.uniform(4, 8)])
        X = rng.uniform(-1, 1, (40, 3))
        R = cv2.Rodrigues(rvec)[0]
        cam = world2cam(X, R, tvec.reshape(3, 1))  # OpenCV's column tvec is accepted
        uv = norm2image(cam[:, :2] / cam[:, 2:], K)
        expected, _ = cv2.projectPoints(X, rvec, tvec, K, None)
        np.testing.assert_allclose(uv, expected.reshape(-1, 2), rtol=0, atol=1e-9)


def test_world2cam_is_R_times_column_plus_t(rng):
    R, t = _R(rng.uniform(-2, 2, 3)), rng.uniform(-3, 3, 3)
    X = rng.uniform(-5, 5, (2, 6, 3))
    expected = np.einsum("ij,...nj->...ni", R, X) + t
    out = world2cam(X, R, t)
    assert out.shape == (2, 6, 3)
    np.testing.assert_allclose(out, expected, rtol=0, atol=1e-13)


def test_pose_matrix_is_the_slides_e9(rng):
    R, t, s = _R(rng.uniform(-2, 2, 3)), rng.uniform(-3, 3, 3), np.array([0.5, 2.0, 3.0])
    (r11, r12, r13), (r21, r22, r23), (r31, r32, r33) = R
    (t_x, t_y, t_z), (s_x, s_y, s_z) = t, s
    expected = np.array(
        [
            [s_x * r11, s_x * r12, s_x * r13, t_x],
            [s_y * r21, s_y * r22, s_y * r23, t_y],
            [s_z * r31, s_z * r32, s_z * r33, t_z],
            [0, 0, 0, 1],
        ]
    )
    np.testing.assert_allclose(pose_matrix(R, t, s), expected, rtol=0, atol=1e-15)
    product = translation_matrix(t) @ scale_matrix(s) @ rotation_matrix(R)
    np.testing.assert_allclose(pose_matrix(R, t, s), product, rtol=0, atol=1e-15)
    # the scale acts after the rotation: diag(s) R, not R diag(s)
    assert np.abs(pose_matrix(R, t, s)[:3, :3] - R @ np.diag(s)).max() > 0.1


def test_world2cam_with_scale_is_the_pose_matrix_on_homogeneous_points(rng):
    R, t, s = _R(rng.uniform(-2, 2, 3)), rng.uniform(-3, 3, 3), np.array([0.5, 2.0, 3.0])
    X = rng.uniform(-5, 5, (30, 3))
    Xh = np.column_stack([X, np.ones(30)])
    expected = (pose_matrix(R, t, s) @ Xh.T).T[:, :3]
    np.testing.assert_allclose(world2cam(X, R, t, scale=s), expected, rtol=0, atol=1e-12)


def test_rigid_pose_is_the_unit_scale_pose(rng):
    R, t = _R(rng.uniform(-2, 2, 3)), rng.uniform(-3, 3, 3)
    np.testing.assert_array_equal(rigid_pose(R, t), pose_matrix(R, t))
    np.testing.assert_array_equal(rigid_pose(R, t)[:3, :3], R)
    np.testing.assert_array_equal(rigid_pose(R, t)[3], [0, 0, 0, 1])


@given(rotvecs, translations, st.one_of(st.none(), scales))
def test_cam2world_inverts_world2cam(rotvec, t, s):
    R = _R(rotvec)
    X = np.array([[0.3, -1.2, 4.0], [10.0, 2.0, -3.0], [0.0, 0.0, 0.0]])
    back = cam2world(world2cam(X, R, t, scale=s), R, t, scale=s)
    np.testing.assert_allclose(back, X, rtol=0, atol=1e-11)


@given(rotvecs, translations, st.one_of(st.none(), scales))
def test_invert_pose(rotvec, t, s):
    R = _R(rotvec)
    T = pose_matrix(R, t) if s is None else pose_matrix(R, t, s)
    Ti = invert_pose(T)
    np.testing.assert_allclose(Ti @ T, np.eye(4), rtol=0, atol=1e-12)
    np.testing.assert_allclose(T @ Ti, np.eye(4), rtol=0, atol=1e-11)
    np.testing.assert_allclose(Ti, np.linalg.inv(T), rtol=1e-10, atol=1e-12)
    np.testing.assert_array_equal(Ti[3], [0, 0, 0, 1])


def test_invert_rigid_pose_is_transpose_and_minus_RT_t(rng):
    R, t = _R(rng.uniform(-2, 2, 3)), rng.uniform(-3, 3, 3)
    Ti = invert_pose(rigid_pose(R, t))
    np.testing.assert_array_equal(Ti[:3, :3], R.T)
    np.testing.assert_allclose(Ti[:3, 3], -R.T @ t, rtol=0, atol=1e-15)
    # the inverse pose takes camera points back to the world: the camera centre -R^T t
    np.testing.assert_allclose(world2cam(Ti[:3, 3][None], R, t), [[0.0, 0.0, 0.0]], atol=1e-14)


# --- bad input -------------------------------------------------------------------------------


def test_world2cam_rejects_a_non_rotation():
    with pytest.raises(ValueError, match=r"R: received a matrix with max \|R\^T R - I\|"):
        world2cam([[0.0, 0.0, 1.0]], 2 * np.eye(3), [0.0, 0.0, 0.0])


def test_world2cam_rejects_a_reflection():
    with pytest.raises(ValueError, match="reflection"):
        world2cam([[0.0, 0.0, 1.0]], np.diag([1.0, 1.0, -1.0]), [0.0, 0.0, 0.0])
    with pytest.raises(ValueError, match="reflection"):
        rigid_pose(-np.eye(3), [0.0, 0.0, 0.0])


def test_single_point_must_be_a_row():
    with pytest.raises(ValueError, match=r"points_world: received an array of shape \(3,\).*points are rows"):
        world2cam([1.0, 2.0, 3.0], np.eye(3), [0.0, 0.0, 0.0])


def test_columns_instead_of_rows_are_rejected():
    with pytest.raises(ValueError, match=r"shape \(3, 10\).*not columns"):
        world2cam(np.zeros((3, 10)), np.eye(3), [0.0, 0.0, 0.0])


def test_four_columns_where_three_expected():
    with pytest.raises(ValueError, match=r"points_cam: received an array of shape \(5, 4\), expected shape \(\.\.\., N, 3\)"):
        cam2world(np.zeros((5, 4)), np.eye(3), [0.0, 0.0, 0.0])


def test_t_of_wrong_shape_is_rejected():
    with pytest.raises(ValueError, match=r"t: received an array of shape \(4,\), expected shape \(3,\) or \(3, 1\)"):
        world2cam([[0.0, 0.0, 1.0]], np.eye(3), [0.0, 0.0, 0.0, 1.0])
    with pytest.raises(ValueError, match=r"t: received an array of shape \(2, 3\)"):
        translation_matrix(np.zeros((2, 3)))


def test_non_finite_input_is_rejected():
    with pytest.raises(ValueError, match=r"points_world: received 1 non-finite"):
        world2cam([[0.0, np.nan, 1.0]], np.eye(3), [0.0, 0.0, 0.0])
    with pytest.raises(ValueError, match=r"t: received 1 non-finite"):
        world2cam([[0.0, 0.0, 1.0]], np.eye(3), [0.0, np.inf, 0.0])


@pytest.mark.parametrize("s", [(1.0, 0.0, 1.0), (1.0, 1.0, -2.0)])
def test_non_positive_scale_is_rejected(s):
    with pytest.raises(ValueError, match=r"scale\[[12]\]: received .*expected a finite number > 0"):
        world2cam([[0.0, 0.0, 1.0]], np.eye(3), [0.0, 0.0, 0.0], scale=s)
    with pytest.raises(ValueError, match=r"^scale\[[12]\]"):
        scale_matrix(s)


def test_invert_pose_rejects_singular_and_projective_matrices():
    T = np.eye(4)
    T[2, 2] = 0.0
    with pytest.raises(ValueError, match="expected an invertible pose"):
        invert_pose(T)
    P = np.eye(4)
    P[3, 2] = 1.0
    with pytest.raises(ValueError, match=r"last row \[0.0, 0.0, 1.0, 1.0\], expected \[0, 0, 0, 1\]"):
        invert_pose(P)
    with pytest.raises(ValueError, match=r"T: received an array of shape \(3, 4\)"):
        invert_pose(np.eye(4)[:3])
