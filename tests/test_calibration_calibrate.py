"""camlib.calibrate against the truth of synthetic views and against cv2.calibrateCamera.

The views are made with cv2.projectPoints (independent of camlib) from a known
camera: a 9x6 chessboard with 30 mm squares seen from varied orientations.
"""

from __future__ import annotations

import warnings

import cv2
import numpy as np
import pytest
from scipy.spatial.transform import Rotation

import camlib
from camlib.calibration import CalibrationResult, calibrate
from camlib.calibration.calibrate import CalibrationWarning
from camlib.calibration.targets import box_points, chessboard_points

SIZE = (640, 480)
K_TRUE = np.array([[812.0, 0.0, 321.5], [0.0, 797.0, 238.0], [0.0, 0.0, 1.0]])
DIST_TRUE = np.array([-0.24, 0.11, 0.0012, -0.0009, -0.03])
BOARD = chessboard_points((9, 6), 0.03)

# the cv2.calibrateCamera flags that select each camlib dist_model
CV_FLAGS = {
    "none": cv2.CALIB_ZERO_TANGENT_DIST | cv2.CALIB_FIX_K1 | cv2.CALIB_FIX_K2 | cv2.CALIB_FIX_K3,
    "k1": cv2.CALIB_ZERO_TANGENT_DIST | cv2.CALIB_FIX_K2 | cv2.CALIB_FIX_K3,
    "k1k2": cv2.CALIB_ZERO_TANGENT_DIST | cv2.CALIB_FIX_K3,
    "k1k2k3": cv2.CALIB_ZERO_TANGENT_DIST,
    "k1k2p1p2": cv2.CALIB_FIX_K3,
    "k1k2p1p2k3": 0,
}
MODEL_DIST = {  # the truth restricted to each model
    "none": [0, 0, 0, 0, 0],
    "k1": [-0.24, 0, 0, 0, 0],
    "k1k2": [-0.24, 0.11, 0, 0, 0],
    "k1k2k3": [-0.24, 0.11, 0, 0, -0.03],
    "k1k2p1p2": [-0.24, 0.11, 0.0012, -0.0009, 0],
    "k1k2p1p2k3": list(DIST_TRUE),
}
CRIT = (cv2.TERM_CRITERIA_COUNT + cv2.TERM_CRITERIA_EPS, 300, 1e-16)

# The synthetic boards stay near the image centre (normalised radius <= 0.36), where k3
# (true value -0.03) is not determined at 0.1-0.3 px of noise: calibrate rightly warns
# (k3 = 0.4 +- 2 for 12 views; k2 = -0.06 +- 0.1 when k1k2 must absorb the other terms).
# The tests that compare such models with OpenCV on purpose say so with this mark; the
# warning itself is tested below.
UNDETERMINED = pytest.mark.filterwarnings(
    "ignore:k[1-3] = .* is not determined:camlib.calibration.calibrate.CalibrationWarning")


def _no_calibration_warning(*args, **kwargs):
    """calibrate(*args, **kwargs), asserting it emits no CalibrationWarning."""
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        res = calibrate(*args, **kwargs)
    notes = [str(w.message) for w in caught if issubclass(w.category, CalibrationWarning)]
    assert not notes, notes
    return res


def make_poses(n_views, rng, max_tilt=40.0, centre=BOARD.mean(axis=0)):
    """Board poses (rvec, tvec): tilted up to max_tilt degrees, 0.45-0.75 m away, board centred."""
    poses = []
    for i in range(n_views):
        # alternate the tilt's sign so that every pair of views differs in orientation
        ax = rng.uniform(10, max_tilt) * (-1) ** i
        ay = rng.uniform(-max_tilt, max_tilt)
        az = rng.uniform(-20, 20)
        R = Rotation.from_euler("xyz", [ax, ay, az], degrees=True).as_matrix()
        t = -R @ centre + [rng.uniform(-0.04, 0.04), rng.uniform(-0.03, 0.03), rng.uniform(0.45, 0.75)]
        poses.append((Rotation.from_matrix(R).as_rotvec(), t))
    return poses


def make_views(n_views=12, noise=0.0, seed=0, K=K_TRUE, dist=DIST_TRUE, target=BOARD):
    rng = np.random.default_rng(seed)
    dist = np.asarray(dist, dtype=np.float64)
    poses = make_poses(n_views, rng, centre=target.mean(axis=0))
    obj, img = [], []
    for rv, t in poses:
        p, _ = cv2.projectPoints(target, rv, t, K, dist)
        p = p.reshape(-1, 2)
        # cv2.projectPoints ignores K[0, 1]; the skew adds gamma * y_d = gamma (v - c_y) / f_y to u
        p[:, 0] += K[0, 1] * (p[:, 1] - K[1, 2]) / K[1, 1]
        assert np.all((p > 0) & (p < SIZE)), "synthetic view leaves the image"
        obj.append(target.copy())
        img.append(p + rng.normal(0.0, noise, p.shape))
    return obj, img, poses


def cv_calibrate(obj, img, flags, K0=None):
    o = [x.astype(np.float32) for x in obj]
    i = [x.astype(np.float32) for x in img]
    K0 = np.eye(3) if K0 is None else K0.copy()
    return cv2.calibrateCameraExtended(o, i, SIZE, K0, np.zeros(5), flags=flags, criteria=CRIT)


# ------------------------------------------------------------------ ground truth


@pytest.mark.parametrize("skew", [False, True])
def test_noise_free_recovers_the_truth(skew):
    K = K_TRUE.copy()
    if skew:
        K[0, 1] = 1.5
    obj, img, poses = make_views(10, K=K)
    res = calibrate(obj, img, SIZE, skew=skew)
    np.testing.assert_allclose(res.K, K, rtol=1e-8, atol=1e-8 * K[0, 0])
    np.testing.assert_allclose(res.dist, DIST_TRUE, rtol=1e-8, atol=1e-9)
    for (rv, t), r2, t2 in zip(poses, res.rvecs, res.tvecs):
        np.testing.assert_allclose(r2, rv, atol=1e-9)
        np.testing.assert_allclose(t2, t, atol=1e-9)
    assert res.rms < 1e-8
    assert isinstance(res, CalibrationResult)
    assert camlib.calibrate is calibrate


def test_noise_free_two_views_without_skew():
    obj, img, _ = make_views(2, seed=5)
    res = calibrate(obj, img, SIZE, dist_model="k1k2")
    K2 = calibrate(*make_views(2, seed=5, dist=MODEL_DIST["k1k2"])[:2], SIZE, dist_model="k1k2").K
    np.testing.assert_allclose(K2, K_TRUE, rtol=1e-8)
    assert res.rms > 1e-3  # the true lens has p1, p2, k3: the k1k2 model cannot fit it exactly


@pytest.mark.parametrize("opts", [dict(fix_aspect_ratio=True, aspect_ratio=812.0 / 797.0),
                                  dict(fix_principal_point=True, principal_point_px=(321.5, 238.0))])
def test_noise_free_with_fixed_parameters(opts):
    obj, img, _ = make_views(6, seed=2)
    res = calibrate(obj, img, SIZE, **opts)
    np.testing.assert_allclose(res.K, K_TRUE, rtol=1e-8)
    np.testing.assert_allclose(res.dist, DIST_TRUE, rtol=1e-7, atol=1e-9)


def test_three_dimensional_target_uses_the_dlt():
    box = box_points((6, 5), 0.03) - [0.06, 0.06, 0.06]
    obj, img, _ = make_views(4, seed=3, target=box)
    res = calibrate(obj, img, SIZE, dist_model="k1k2p1p2k3")
    np.testing.assert_allclose(res.K, K_TRUE, rtol=1e-8)
    np.testing.assert_allclose(res.dist, DIST_TRUE, rtol=1e-7, atol=1e-9)
    # one view of a 3D target suffices for K without distortion
    obj1, img1, _ = make_views(1, seed=4, target=box, dist=np.zeros(5))
    res1 = calibrate(obj1, img1, SIZE, dist_model="none")
    np.testing.assert_allclose(res1.K, K_TRUE, rtol=1e-8)


def test_noise_free_skew_with_fixed_aspect_ratio():
    K = K_TRUE.copy()
    K[0, 1] = -2.0
    obj, img, _ = make_views(6, seed=8, K=K)
    res = calibrate(obj, img, SIZE, skew=True, fix_aspect_ratio=True, aspect_ratio=812.0 / 797.0)
    np.testing.assert_allclose(res.K, K, rtol=1e-8, atol=1e-8)


def test_planar_target_outside_z0_and_mixed_targets():
    """A board lying in any plane of the world, and 3D-target views mixed with board views."""
    M = Rotation.from_euler("xyz", [30, -50, 70], degrees=True)
    shift = np.array([0.3, -0.2, 0.1])
    tilted = M.apply(BOARD) + shift  # X_w = M X_b + shift
    obj, img, poses = make_views(5, seed=9)
    res = calibrate([tilted] * 5, img, SIZE)
    np.testing.assert_allclose(res.K, K_TRUE, rtol=1e-8)
    for (rv, t), R2, t2 in zip(poses, res.R, res.tvecs):  # world -> camera = board -> camera after M^-1
        Rb = Rotation.from_rotvec(rv).as_matrix()
        np.testing.assert_allclose(R2, Rb @ M.as_matrix().T, atol=1e-9)
        np.testing.assert_allclose(t2, t - Rb @ M.as_matrix().T @ shift, atol=1e-9)
    box = box_points((6, 5), 0.03) - [0.06, 0.06, 0.06]
    o3, i3, _ = make_views(2, seed=10, target=box)
    mixed = calibrate(obj[:3] + o3, img[:3] + i3, SIZE)
    np.testing.assert_allclose(mixed.K, K_TRUE, rtol=1e-8)


@UNDETERMINED
def test_accepts_opencv_shaped_float32_input():
    obj, img, _ = make_views(5, noise=0.2, seed=12)
    ref = calibrate([o.astype(np.float32).astype(np.float64) for o in obj],
                    [p.astype(np.float32).astype(np.float64) for p in img], SIZE)
    res = calibrate([o.astype(np.float32) for o in obj], [p.astype(np.float32).reshape(-1, 1, 2) for p in img],
                    SIZE, view_names=[f"v{i}.png" for i in range(5)])
    np.testing.assert_array_equal(res.K, ref.K)
    assert res.view_names[4] == "v4.png"
    stacked = calibrate(np.array(obj), np.array(img), SIZE)  # (V, N, 3) and (V, N, 2) arrays
    assert stacked.n_views == 5


# --------------------------------------------------------------- with noise


def test_noisy_within_reported_deviations():
    obj, img, _ = make_views(15, noise=0.2, seed=11)
    res = calibrate(obj, img, SIZE)
    est = {"fx": res.K[0, 0], "fy": res.K[1, 1], "cx": res.K[0, 2], "cy": res.K[1, 2]}
    est.update(zip(("k1", "k2", "p1", "p2", "k3"), res.dist))
    true = {"fx": K_TRUE[0, 0], "fy": K_TRUE[1, 1], "cx": K_TRUE[0, 2], "cy": K_TRUE[1, 2]}
    true.update(zip(("k1", "k2", "p1", "p2", "k3"), DIST_TRUE))
    for name in true:
        z = abs(est[name] - true[name]) / res.std_intrinsics[name]
        assert z < 4.0, (name, est[name], true[name], res.std_intrinsics[name])
    # sqrt(2) * 0.2 px per point, times sqrt(1 - n_params / n_residuals) for the fit
    assert 0.25 < res.rms < 0.30


@UNDETERMINED
def test_reported_deviations_match_the_spread_over_trials():
    """30 noisy trials of the same views: the empirical std against the reported one."""
    obj, img0, _ = make_views(12, noise=0.0, seed=21)
    rng = np.random.default_rng(2026)
    names = ("fx", "fy", "cx", "cy", "k1", "k2")
    est, rep = [], []
    for _ in range(40):  # the std of 40 samples is within +-25 % (2 sigma) of the true one
        img = [p + rng.normal(0.0, 0.3, p.shape) for p in img0]
        r = calibrate(obj, img, SIZE, dist_model="k1k2p1p2k3")
        est.append([r.K[0, 0], r.K[1, 1], r.K[0, 2], r.K[1, 2], r.dist[0], r.dist[1]])
        rep.append([r.std_intrinsics[n] for n in names])
    ratio = np.std(est, axis=0, ddof=1) / np.mean(rep, axis=0)
    assert np.all((ratio > 1 / 1.5) & (ratio < 1.5)), dict(zip(names, ratio))


# ------------------------------------------------------------ against OpenCV


@UNDETERMINED
@pytest.mark.parametrize("dist_model", list(CV_FLAGS))
def test_agrees_with_opencv_for_every_distortion_model(dist_model):
    obj, img, _ = make_views(10, noise=0.2, seed=31)
    img = [p.astype(np.float32).astype(np.float64) for p in img]  # the same float32 points for both
    res = calibrate(obj, img, SIZE, dist_model=dist_model)
    out = cv_calibrate(obj, img, CV_FLAGS[dist_model])
    rms, Kc, dc = out[0], out[1], out[2].ravel()
    assert abs(res.rms - rms) < 1e-6
    np.testing.assert_allclose(res.K, Kc, rtol=1e-6, atol=1e-6 * Kc[0, 0])
    # OpenCV's per-view errors are a few 1e-6 px off its own parameters (as its RMS is)
    np.testing.assert_allclose(res.per_view_rms, out[7].ravel(), atol=2e-5)
    # the distortion along the flat k2-k3 valley: agree to 1e-3 of its own uncertainty
    std = np.array([res.std_intrinsics[n] for n in ("k1", "k2", "p1", "p2", "k3")])
    assert np.all(np.abs(res.dist - dc[:5]) <= 1e-3 * std + 1e-12)
    # and camlib's optimum is at least as low as OpenCV's, both evaluated by cv2.projectPoints
    sq = sum(float(((cv2.projectPoints(o, r, t, Kc, dc)[0].reshape(-1, 2) - p) ** 2).sum())
             for o, p, r, t in zip(obj, img, out[3], out[4]))
    assert res.rms <= np.sqrt(sq / res.n_points) + 1e-12


@UNDETERMINED
@pytest.mark.parametrize("opts, flags", [
    (dict(fix_aspect_ratio=True), cv2.CALIB_FIX_ASPECT_RATIO),
    (dict(fix_principal_point=True), cv2.CALIB_FIX_PRINCIPAL_POINT),
    (dict(fix_aspect_ratio=True, fix_principal_point=True, dist_model="k1k2"),
     cv2.CALIB_FIX_ASPECT_RATIO | cv2.CALIB_FIX_PRINCIPAL_POINT | CV_FLAGS["k1k2"]),
])
def test_agrees_with_opencv_with_fixed_parameters(opts, flags):
    obj, img, _ = make_views(8, noise=0.2, seed=41)
    img = [p.astype(np.float32).astype(np.float64) for p in img]
    res = calibrate(obj, img, SIZE, **opts)
    # OpenCV takes the aspect ratio from the initial matrix (here 1) and puts a
    # fixed principal point at ((w - 1) / 2, (h - 1) / 2), as camlib does by default
    out = cv_calibrate(obj, img, flags)
    assert abs(res.rms - out[0]) < 1e-6
    np.testing.assert_allclose(res.K, out[1], rtol=1e-6, atol=1e-6 * out[1][0, 0])
    if opts.get("fix_principal_point"):
        assert res.K[0, 2] == (SIZE[0] - 1) / 2 and res.K[1, 2] == (SIZE[1] - 1) / 2
    if opts.get("fix_aspect_ratio"):
        assert res.K[0, 0] == pytest.approx(res.K[1, 1], rel=1e-15)


@UNDETERMINED
def test_standard_deviations_agree_with_opencv():
    """calibrateCameraExtended's stdDeviationsIntrinsics / Extrinsics: sqrt(diag((J^T J)^-1) s^2),
    s^2 = residual sum of squares / (2 * points - free parameters)."""
    obj, img, _ = make_views(12, noise=0.2, seed=51)
    img = [p.astype(np.float32).astype(np.float64) for p in img]
    res = calibrate(obj, img, SIZE)
    out = cv_calibrate(obj, img, 0)
    std_cv = out[5].ravel()  # fx, fy, cx, cy, k1, k2, p1, p2, k3, k4, ...
    mine = np.array([res.std_intrinsics[n] for n in ("fx", "fy", "cx", "cy", "k1", "k2", "p1", "p2", "k3")])
    np.testing.assert_allclose(mine, std_cv[:9], rtol=5e-5)
    assert np.all(std_cv[9:] == 0) and res.std_intrinsics["skew"] == 0.0  # not estimated
    np.testing.assert_allclose(res.std_extrinsics, out[6].reshape(-1, 6), rtol=5e-5)


@UNDETERMINED
@pytest.mark.parametrize("method", ["lm", "trf"])
def test_least_squares_methods_reach_the_same_optimum(method):
    """The Schur-complement LM against scipy's least_squares (dense MINPACK, sparse trf)."""
    obj, img, _ = make_views(6, noise=0.3, seed=61)
    a = calibrate(obj, img, SIZE, method="schur")
    b = calibrate(obj, img, SIZE, method=method)
    assert abs(a.rms - b.rms) < 1e-10
    np.testing.assert_allclose(a.K, b.K, rtol=1e-7)
    for i, j, name in ((0, 0, "fx"), (1, 1, "fy"), (0, 2, "cx"), (1, 2, "cy")):
        assert abs(a.K[i, j] - b.K[i, j]) < 1e-4 * a.std_intrinsics[name]


@UNDETERMINED
def test_progress_callback_and_quiet_default(capsys):
    obj, img, _ = make_views(4, noise=0.1, seed=71)
    seen = []
    calibrate(obj, img, SIZE, callback=lambda k, rms: seen.append((k, rms)))
    assert len(seen) >= 2 and seen[-1][1] <= seen[0][1]
    assert capsys.readouterr().out == ""
    calibrate(obj, img, SIZE, verbose=True)
    assert "RMS" in capsys.readouterr().out


# ---------------------------------------------------------------- bad input


def test_bad_input_raises_clear_errors():
    obj, img, _ = make_views(4, seed=81)
    with pytest.raises(ValueError, match="4 and 3 views"):
        calibrate(obj, img[:3], SIZE)
    with pytest.raises(ValueError, match=r"view 1: received 54 object points and 53 image points"):
        calibrate(obj, [img[0], img[1][:-1], img[2], img[3]], SIZE)
    bad = [p.copy() for p in img]
    bad[2][5, 0] = np.nan
    with pytest.raises(ValueError, match=r"image_points\[2\].*non-finite"):
        calibrate(obj, bad, SIZE)
    with pytest.raises(ValueError, match="received 1 view.*expected at least 2"):
        calibrate(obj[:1], img[:1], SIZE)
    with pytest.raises(ValueError, match="received 2 view.*expected at least 3"):
        calibrate(obj[:2], img[:2], SIZE, skew=True)
    with pytest.raises(ValueError, match="received 3 points, expected at least 4"):
        calibrate([o[:3] for o in obj], [p[:3] for p in img], SIZE)
    with pytest.raises(ValueError, match="dist_model: received 'k1k2k3k4'"):
        calibrate(obj, img, SIZE, dist_model="k1k2k3k4")
    with pytest.raises(ValueError, match="image_size"):
        calibrate(obj, img, (640, -480))
    with pytest.raises(ValueError, match="object_points"):
        calibrate(np.zeros((4, 54)), img, SIZE)
    with pytest.raises(ValueError, match="object_points.*no views"):
        calibrate([], [], SIZE)


def test_all_boards_parallel_is_an_error():
    rng = np.random.default_rng(5)
    obj, img = [], []
    R = Rotation.from_euler("xyz", [20, -10, 5], degrees=True)
    for i in range(5):
        t = -R.as_matrix() @ BOARD.mean(0) + [0.02 * i - 0.04, 0.01 * i, 0.5 + 0.05 * i]
        p, _ = cv2.projectPoints(BOARD, R.as_rotvec(), t, K_TRUE, DIST_TRUE)
        obj.append(BOARD)
        img.append(p.reshape(-1, 2) + rng.normal(0, 0.01, (54, 2)))
    with pytest.raises(ValueError, match="not all parallel"):
        calibrate(obj, img, SIZE)
    # noise-free without distortion: the linear system itself is rank-deficient
    exact = [cv2.projectPoints(BOARD, R.as_rotvec(), -R.as_matrix() @ BOARD.mean(0) + [0.02 * i, 0, 0.5 + 0.05 * i],
                               K_TRUE, None)[0].reshape(-1, 2) for i in range(5)]
    with pytest.raises(ValueError, match="rank-deficient.*not all parallel"):
        calibrate([BOARD] * 5, exact, SIZE, dist_model="none")


def test_fewer_points_than_parameters():
    obj, img, _ = make_views(2, seed=13)
    corners = [0, 8, 45, 53]
    with pytest.raises(ValueError, match=r"received 8 points in 2 views, expected at least 11 for the 21 parameters"):
        calibrate([o[corners] for o in obj], [p[corners] for p in img], SIZE)


def test_no_convergence_is_a_convergence_error():
    obj, img, _ = make_views(4, noise=0.2, seed=91)
    with pytest.raises(camlib.ConvergenceError, match="stopped after 3 evaluations"):
        calibrate(obj, img, SIZE, max_nfev=3)


def test_too_few_points_for_a_3d_target():
    box = box_points((3, 3), 0.03)[[0, 4, 9, 13, 18]] - 0.05  # 5 points, not coplanar
    with pytest.raises(ValueError, match="received 5 points, expected at least 6"):
        calibrate([box], [np.random.default_rng(0).uniform(0, 400, (5, 2))], SIZE)


# ------------------------------------------------ image size and determination


def test_pixels_outside_the_image_size_are_an_error_naming_the_farthest():
    obj, img, _ = make_views(5, seed=14)
    pts = np.concatenate(img)
    v, j = np.unravel_index(np.argmax(np.array(img)[..., 0]), np.array(img).shape[:2])
    u_max = pts[:, 0].max()
    assert u_max > 480 + 3 and np.all(pts[:, 1] < 480)  # the data fit (640, 480), not a width of 480
    names = [f"v{i}.png" for i in range(5)]
    with pytest.raises(ValueError, match=(
            rf"^image_points\[{v}\] \(v{v}\.png\): received a pixel at \(u, v\) = \({u_max:.6g}, "
            rf"{img[v][j, 1]:.6g}\), outside the image_size \(480, 640\) given, .*u in \[-0\.5, 479\.5\].*"
            r"\(width, height\); every point fits \(640, 480\): was \(height, width\) given\?$")):
        calibrate(obj, img, (480, 640), view_names=names)
    # a margin of 3 px beyond [-0.5, width - 0.5]: the smallest accepted width, and one less
    w_bad = int(np.floor(u_max + 0.5 - 3.0))
    with pytest.raises(ValueError, match=r"outside the image_size .*: image_size is \(width, height\)$"):
        calibrate(obj, img, (w_bad, 480))
    res = calibrate(obj, img, (w_bad + 1, 480))
    assert res.image_size == (w_bad + 1, 480)
    shifted = [p - [0.0, p[:, 1].min() + 3.4] if i == 2 else p for i, p in enumerate(img)]  # v down to -3.4
    calibrate(obj, shifted, SIZE)
    with pytest.raises(ValueError, match=r"^image_points\[2\]: received a pixel at \(u, v\) = \(.*, -3\.6\)"):
        calibrate(obj, [p - [0.0, 0.2] if i == 2 else p for i, p in enumerate(shifted)], SIZE)


def test_two_views_warn_that_the_five_term_model_is_not_determined():
    obj, img, _ = make_views(2, noise=0.2, seed=5)
    with pytest.warns(CalibrationWarning, match=(
            r"^2 views of a planar target are too few for the 5-term distortion model 'k1k2p1p2k3'"
            r".*at least 4 views.*use dist_model=\"k1k2\" \(camlib calibrate --dist-model k1k2\) or add views$")):
        calibrate(obj, img, SIZE)
    assert issubclass(CalibrationWarning, UserWarning)
    # with skew, Zhang needs 3 views and the terms beyond k1, k2 two more
    obj5, img5, _ = make_views(4, noise=0.2, seed=15)
    with pytest.warns(CalibrationWarning, match=r"^4 views .* at least 5 views"):
        calibrate(obj5, img5, SIZE, skew=True, dist_model="k1k2p1p2")
    # noise-free views of a k1 k2 lens: two views determine the k1k2 model, no warning
    exact = make_views(2, seed=5, dist=MODEL_DIST["k1k2"])[:2]
    _no_calibration_warning(*exact, SIZE, dist_model="k1k2")


def test_an_undetermined_k3_warns_as_opencvs_deviations_say():
    # 12 views near the image centre with 0.2 px noise: OpenCV's own standard
    # deviation of k3 exceeds its estimate, so camlib warns and suggests k1k2p1p2
    obj, img, _ = make_views(12, noise=0.2, seed=51)
    img = [p.astype(np.float32).astype(np.float64) for p in img]
    out = cv_calibrate(obj, img, 0)
    k3_cv, std_cv = out[2].ravel()[4], out[5].ravel()[8]
    assert std_cv > abs(k3_cv)
    with pytest.warns(CalibrationWarning, match=(
            r"^k3 = .* \+- .* is not determined by these 12 views \(standard deviation above the value, "
            r"moving the outermost points by .* px\): use dist_model=\"k1k2p1p2\" .*or add views$")) as rec:
        res = calibrate(obj, img, SIZE)
    assert len([w for w in rec if issubclass(w.category, CalibrationWarning)]) == 1
    assert f"k3 = {res.dist[4]:.2g} +- {std_cv:.2g}" in str(rec[0].message)
    # the suggested model: p1 is well determined (so no warning on the pair)
    res4 = _no_calibration_warning(obj, img, SIZE, dist_model="k1k2p1p2")
    assert abs(res4.dist[2]) > 3 * res4.std_intrinsics["p1"]
    # the same views noise-free: k3 is determined (to 1e-9), no warning
    exact = make_views(12, seed=51)[:2]
    _no_calibration_warning(*exact, SIZE)
