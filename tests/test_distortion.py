"""Tests of camlib.distortion: Brown's model (slides E13-E15) and OpenCV's order."""

from __future__ import annotations

import cv2
import numpy as np
import pytest
import sympy as sp

from camlib import symbolic
from camlib.distortion import (
    _distort_jacobian_xy,
    _distort_xy,
    brown_distort,
    dist_opencv2slides,
    dist_slides2opencv,
    distort,
)


def _cv2_distort(points_norm: np.ndarray, dist) -> np.ndarray:
    """OpenCV's distortion of normalised points: projectPoints with K = I and no pose."""
    obj = np.column_stack([points_norm, np.ones(len(points_norm))])
    out, _ = cv2.projectPoints(obj, np.zeros(3), np.zeros(3), np.eye(3), np.asarray(dist, float))
    return out.reshape(-1, 2)


def _norm_points(rng, n=500, half=0.7):
    return rng.uniform(-half, half, (n, 2))


def _random_dist(rng, n):
    """A moderate distortion vector of length n in OpenCV's order."""
    scale = np.array([0.2, 0.05, 0.01, 0.01, 0.02, 0.1, 0.02, 0.01])[:n]
    return rng.normal(0.0, 1.0, n) * scale


def _brown_reference(u, v, radial, tangential):
    """E13 written out term by term, one point at a time, with plain floats."""
    r = (u * u + v * v) ** 0.5
    radial_factor = 1.0
    for i, K in enumerate(radial, start=1):
        radial_factor += K * r ** (2 * i)
    xd = u * radial_factor
    yd = v * radial_factor
    if len(tangential):
        P = list(tangential)
        scale = 1.0
        for j in range(3, len(P) + 1):  # P_3 ... P_m, with exponent 2 (j - 2)
            scale += P[j - 1] * r ** (2 * (j - 2))
        xd += (P[1] * (r**2 + 2 * u**2) + 2 * P[0] * u * v) * scale
        yd += (P[0] * (r**2 + 2 * v**2) + 2 * P[1] * u * v) * scale
    return xd, yd


# --------------------------------------------------------------------------
# the kernels
# --------------------------------------------------------------------------


@pytest.mark.parametrize("n", [4, 5, 8])
def test_kernel_matches_opencv(rng, n):
    p = _norm_points(rng)
    d = _random_dist(rng, n)
    xd, yd = _distort_xy(p[:, 0], p[:, 1], d)
    np.testing.assert_allclose(np.column_stack([xd, yd]), _cv2_distort(p, d), rtol=0, atol=1e-13)


def test_kernel_without_distortion_is_identity_and_copies(rng):
    p = _norm_points(rng, 20)
    x, y = p[:, 0].copy(), p[:, 1].copy()
    xd, yd = _distort_xy(x, y, np.zeros(0))
    np.testing.assert_array_equal(xd, x)
    np.testing.assert_array_equal(yd, y)
    xd += 1.0
    np.testing.assert_array_equal(x, p[:, 0])  # the input is untouched


def test_kernel_leaves_inputs_untouched(rng):
    p = _norm_points(rng, 50)
    x, y = p[:, 0].copy(), p[:, 1].copy()
    _distort_xy(x, y, _random_dist(rng, 8))
    _distort_jacobian_xy(x, y, _random_dist(rng, 8))
    np.testing.assert_array_equal(np.column_stack([x, y]), p)


@pytest.mark.parametrize("n", [0, 4, 5, 8])
def test_jacobian_matches_finite_differences(rng, n):
    p = _norm_points(rng, 300)
    d = _random_dist(rng, n) if n else np.zeros(0)
    x, y = p[:, 0], p[:, 1]
    h = 1e-6
    xp, yp = _distort_xy(x + h, y, d)
    xm, ym = _distort_xy(x - h, y, d)
    dxd_dx, dyd_dx = (xp - xm) / (2 * h), (yp - ym) / (2 * h)
    xp, yp = _distort_xy(x, y + h, d)
    xm, ym = _distort_xy(x, y - h, d)
    dxd_dy, dyd_dy = (xp - xm) / (2 * h), (yp - ym) / (2 * h)
    J = _distort_jacobian_xy(x, y, d)
    for got, want in zip(J, (dxd_dx, dxd_dy, dyd_dx, dyd_dy)):
        assert got.shape == x.shape
        np.testing.assert_allclose(got, want, rtol=0, atol=1e-8)


def test_jacobian_matches_sympy():
    """The analytic Jacobian against sympy's derivative of the symbolic model."""
    x, y = sp.symbols("x y")
    d = [-0.21, 0.04, 0.003, -0.002, 0.011, 0.05, -0.01, 0.002]
    xd, yd = symbolic.distort_opencv(x, y, d)
    jac = sp.lambdify((x, y), [sp.diff(xd, x), sp.diff(xd, y), sp.diff(yd, x), sp.diff(yd, y)])
    px = np.array([0.3, -0.5, 0.1])
    py = np.array([-0.2, 0.4, 0.6])
    want = [np.asarray(w, float) * np.ones_like(px) for w in jac(px, py)]
    got = _distort_jacobian_xy(px, py, np.array(d))
    for g, w in zip(got, want):
        np.testing.assert_allclose(g, w, rtol=1e-12, atol=1e-14)


# --------------------------------------------------------------------------
# distort (OpenCV's order)
# --------------------------------------------------------------------------


@pytest.mark.parametrize("n", [4, 5, 8])
def test_distort_matches_opencv(rng, n):
    p = _norm_points(rng)
    d = _random_dist(rng, n)
    np.testing.assert_allclose(distort(p, d), _cv2_distort(p, d), rtol=0, atol=1e-13)


def test_distort_matches_symbolic(rng):
    x, y = sp.symbols("x y")
    d = [-0.3, 0.08, 0.001, -0.004, 0.02, 0.1, 0.01, -0.003]
    f = sp.lambdify((x, y), symbolic.distort_opencv(x, y, d))
    p = _norm_points(rng, 40)
    want = np.column_stack(f(p[:, 0], p[:, 1]))
    np.testing.assert_allclose(distort(p, d), want, rtol=1e-13, atol=1e-15)


def test_distort_none_is_identity(rng):
    p = _norm_points(rng, 10)
    np.testing.assert_array_equal(distort(p, None), p)


def test_distort_batched_keeps_shape_and_values(rng):
    p = rng.uniform(-0.5, 0.5, (2, 3, 7, 2))
    d = _random_dist(rng, 5)
    out = distort(p, d)
    assert out.shape == p.shape
    for i in range(2):
        for j in range(3):
            np.testing.assert_allclose(out[i, j], _cv2_distort(p[i, j], d), rtol=0, atol=1e-13)


def test_distort_accepts_opencv_column_vector(rng):
    p = _norm_points(rng, 10)
    d = _random_dist(rng, 5)
    np.testing.assert_array_equal(distort(p, d.reshape(1, 5)), distort(p, d))
    np.testing.assert_array_equal(distort(p, d.reshape(5, 1)), distort(p, d))


# --------------------------------------------------------------------------
# Brown's model as the slides write it
# --------------------------------------------------------------------------


def test_slides_p1_p2_are_opencv_p1_p2(rng):
    """E14 with the slides' P1, P2 put in OpenCV's p1, p2 slots, by hand, gives cv2's numbers."""
    p = _norm_points(rng)
    K1, K2, K3, P1, P2 = -0.25, 0.06, -0.01, 0.004, -0.007
    ours = brown_distort(p, radial=[K1, K2, K3], tangential=[P1, P2])
    np.testing.assert_allclose(ours, _cv2_distort(p, [K1, K2, P1, P2, K3]), rtol=0, atol=1e-13)
    # the other assignment (P1 as p2) is measurably different: the check has teeth
    swapped = _cv2_distort(p, [K1, K2, P2, P1, K3])
    assert np.max(np.abs(ours - swapped)) > 1e-3


def test_brown_five_terms_equals_distort_of_converted_vector(rng):
    p = _norm_points(rng)
    slides = np.array([-0.28, 0.07, -0.012, 0.0021, -0.0035])  # [K1 K2 K3 P1 P2]
    ours = brown_distort(p, radial=slides[:3], tangential=slides[3:])
    np.testing.assert_allclose(ours, distort(p, dist_slides2opencv(slides)), rtol=0, atol=1e-15)


@pytest.mark.parametrize("n", [0, 1, 2, 3, 4, 5, 6])
@pytest.mark.parametrize("m", [0, 2, 3, 4])
def test_brown_general_form_matches_reference(rng, n, m):
    p = _norm_points(rng, 60, half=0.8)
    radial = rng.normal(0, 0.1, n)
    tangential = rng.normal(0, 0.01, m)
    got = brown_distort(p, radial, tangential)
    want = np.array([_brown_reference(u, v, radial, tangential) for u, v in p])
    np.testing.assert_allclose(got, want, rtol=1e-13, atol=1e-15)


def test_brown_general_form_matches_symbolic(rng):
    x, y = sp.symbols("x y")
    radial = [-0.2, 0.05, -0.01, 0.002, -0.0004]
    tangential = [0.003, -0.002, 0.1, -0.05]
    f = sp.lambdify((x, y), symbolic.brown_distort(x, y, radial, tangential))
    p = _norm_points(rng, 40)
    want = np.column_stack(f(p[:, 0], p[:, 1]))
    np.testing.assert_allclose(brown_distort(p, radial, tangential), want, rtol=1e-13, atol=1e-15)


def test_brown_without_terms_is_identity(rng):
    p = _norm_points(rng, 10)
    np.testing.assert_array_equal(brown_distort(p), p)
    np.testing.assert_array_equal(brown_distort(p, None, None), p)


def test_brown_batched_keeps_shape(rng):
    p = rng.uniform(-0.5, 0.5, (4, 5, 2))
    out = brown_distort(p, [0.1, 0.01], [0.001, 0.002, 0.3])
    assert out.shape == (4, 5, 2)
    np.testing.assert_array_equal(out[2], brown_distort(p[2], [0.1, 0.01], [0.001, 0.002, 0.3]))


# --------------------------------------------------------------------------
# conversions between the slides' order and OpenCV's
# --------------------------------------------------------------------------


def test_slides2opencv_order():
    # [K1 K2 K3 P1 P2] -> (k1, k2, p1, p2, k3), by the definitions of E15 and OpenCV
    K1, K2, K3, P1, P2 = 1.0, 2.0, 3.0, 4.0, 5.0
    np.testing.assert_array_equal(dist_slides2opencv([K1, K2, K3, P1, P2]), [K1, K2, P1, P2, K3])


def test_conversions_round_trip(rng):
    slides = rng.normal(size=5)
    np.testing.assert_array_equal(dist_opencv2slides(dist_slides2opencv(slides)), slides)
    opencv = rng.normal(size=5)
    np.testing.assert_array_equal(dist_slides2opencv(dist_opencv2slides(opencv)), opencv)


def test_opencv2slides_four_terms_fills_k3_with_zero(rng):
    p = _norm_points(rng, 30)
    d4 = np.array([-0.2, 0.03, 0.001, -0.002])
    slides = dist_opencv2slides(d4)
    assert slides[2] == 0.0
    np.testing.assert_allclose(
        brown_distort(p, slides[:3], slides[3:]), _cv2_distort(p, d4), rtol=0, atol=1e-13
    )


def test_opencv2slides_eight_terms_only_without_rational_part():
    d = [-0.2, 0.03, 0.001, -0.002, 0.01, 0.0, 0.0, 0.0]
    np.testing.assert_array_equal(dist_opencv2slides(d), dist_opencv2slides(d[:5]))
    with pytest.raises(ValueError, match=r"rational model"):
        dist_opencv2slides([-0.2, 0.03, 0.001, -0.002, 0.01, 0.1, 0.0, 0.0])


def test_opencv2slides_none_is_zero():
    np.testing.assert_array_equal(dist_opencv2slides(None), np.zeros(5))


# --------------------------------------------------------------------------
# bad input
# --------------------------------------------------------------------------


def test_bad_one_tangential_coefficient():
    with pytest.raises(ValueError, match=r"tangential: received 1 coefficient.*P1 and P2"):
        brown_distort([[0.1, 0.2]], [0.1], [0.01])


@pytest.mark.parametrize("n", [3, 6])
def test_bad_dist_length(n):
    with pytest.raises(ValueError, match=rf"dist: received {n} coefficients, expected 4, 5 or 8"):
        distort([[0.1, 0.2]], np.zeros(n))


def test_bad_points_shape_3d_for_distort():
    with pytest.raises(ValueError, match=r"received an array of shape \(1, 3\), expected shape \(\.\.\., N, 2\)"):
        distort([[0.1, 0.2, 1.0]], None)


def test_bad_points_single_row_vector():
    with pytest.raises(ValueError, match=r"received an array of shape \(2,\).*rows"):
        brown_distort([0.1, 0.2], [0.1])


def test_bad_nan_in_points():
    with pytest.raises(ValueError, match=r"points_norm: received 1 non-finite value"):
        distort([[0.1, np.nan]], [0.1, 0, 0, 0])


def test_bad_radial_not_a_vector():
    with pytest.raises(ValueError, match=r"radial: received .*expected a 1-D sequence"):
        brown_distort([[0.1, 0.2]], [[0.1, 0.2]])


def test_bad_nan_coefficient():
    with pytest.raises(ValueError, match=r"tangential: received 1 non-finite"):
        brown_distort([[0.1, 0.2]], [0.1], [0.01, np.nan])


@pytest.mark.parametrize("n", [4, 8])
def test_bad_slides_vector_length(n):
    with pytest.raises(ValueError, match=r"dist_slides: received .*expected shape \(5,\)"):
        dist_slides2opencv(np.zeros(n))
