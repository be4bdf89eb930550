"""The exercises 03 (pose), 04 (collinearity) and 05 (homography) of the grader.

The checks: the solution notebooks score full marks, on the default hidden
cases and on other seeds (an instructor's ``--seed``); camlib, the reference,
agrees with OpenCV on every case (cv2.transform, cv2.projectPoints,
cv2.findHomography), so the expected answers are right; each classic mistake,
written here independently of the grader's own copies, scores less and gets
the hint that names it; bad input must raise ValueError; the homography's
judge accepts any H that fits as well (an unnormalised DLT, OpenCV's
refined fit) and rejects one that fits noisy points worse, an H not scaled to
H[2, 2] = 1, or non-finite entries; and the solution notebooks graded in the
sandbox get full marks.
"""

from __future__ import annotations

import math
from pathlib import Path

import cv2
import nbformat
import numpy as np
import pytest

from grader.check import EXERCISES, QUESTIONS, Outcome, cases_for, compare, evaluate, get_question

ROOT = Path(__file__).resolve().parents[1]
SOLUTIONS = ROOT / "solutions"
NEW = ("03.pose_matrix", "03.world2cam", "04.collinearity", "05.homography_dlt")


def solution_namespace(stem: str) -> dict:
    """Run the code cells of a solution notebook (not its check and hidden cells)."""
    nb = nbformat.read(SOLUTIONS / f"{stem}.ipynb", as_version=4)
    ns: dict = {}
    for cell in nb.cells:
        if cell.cell_type == "code" and "grader" not in cell.source and not cell.source.startswith("# HIDDEN"):
            exec(cell.source, ns)  # noqa: S102 - our own notebooks
    return ns


def solution(name: str):
    q = QUESTIONS[name]
    return solution_namespace(EXERCISES[q.exercise].stem)[q.function]


def valid_cases(name: str, seed: int = 1214):
    return [c for c in cases_for(name, hidden=True, seed=seed) if not c.raises]


# ---------------------------------------------------------------------------
# Registration, and the solutions score full marks
# ---------------------------------------------------------------------------


def test_the_three_exercises_are_registered_in_order():
    assert list(EXERCISES) == ["01", "02", "03", "04", "05", "06"]
    assert EXERCISES["03"].questions == ("03.pose_matrix", "03.world2cam")
    assert EXERCISES["04"].questions == ("04.collinearity",)
    assert EXERCISES["05"].questions == ("05.homography_dlt",)
    assert [EXERCISES[n].points for n in ("03", "04", "05")] == [4.0, 3.0, 3.0]
    for name in NEW:
        assert (SOLUTIONS / EXERCISES[name[:2]].filename).exists()
        assert (ROOT / "exercises" / EXERCISES[name[:2]].filename).exists()


@pytest.mark.parametrize("seed", [1214, 7, 84613])
@pytest.mark.parametrize("name", NEW)
def test_solution_scores_full_marks_on_any_seed(name, seed):
    result = evaluate(name, solution(name), hidden=True, seed=seed)
    assert result.passed == len(result.cases), result.report(show_passed=False)
    assert result.score == QUESTIONS[name].points
    assert sum(c.raises for c in cases_for(name, hidden=True, seed=seed)) >= 3


@pytest.mark.parametrize("name", NEW)
def test_reference_raises_on_every_bad_input_and_solution_too(name):
    q, func = QUESTIONS[name], solution(name)
    for case in cases_for(name, hidden=True):
        if not case.raises:
            continue
        with pytest.raises(ValueError):
            q.reference(*case.args, **case.kwargs)
        with pytest.raises(ValueError, match="received .*expected"):
            func(*case.args, **case.kwargs)


# ---------------------------------------------------------------------------
# The reference answers agree with OpenCV
# ---------------------------------------------------------------------------


@pytest.mark.parametrize("seed", [1214, 5])
def test_reference_pose_and_world2cam_match_opencv(seed):
    for case in valid_cases("03.pose_matrix", seed):
        R, t, s = case.args
        M = QUESTIONS["03.pose_matrix"].reference(R, t, s)
        # T S R applied to points, by OpenCV, equals the matrix applied by hand
        pts = np.random.default_rng(seed).normal(size=(6, 3))
        by_cv = cv2.transform(pts.reshape(-1, 1, 3), M[:3]).reshape(-1, 3)
        np.testing.assert_allclose(by_cv, pts @ (np.diag(s) @ R).T + np.ravel(t), rtol=1e-12, atol=1e-12)
        np.testing.assert_array_equal(M[3], [0, 0, 0, 1])
    for case in valid_cases("03.world2cam", seed):
        p, R, t = case.args
        Rt = np.hstack([R, np.reshape(t, (3, 1))])
        want = cv2.transform(p.reshape(-1, 1, 3), Rt).reshape(-1, 3).reshape(p.shape)
        got = QUESTIONS["03.world2cam"].reference(p, R, t)
        np.testing.assert_allclose(got, want, rtol=1e-12, atol=1e-9 * max(1.0, np.abs(p).max()))


@pytest.mark.parametrize("seed", [1214, 5])
def test_reference_collinearity_matches_opencv_projectpoints(seed):
    n_nan = 0
    for case in valid_cases("04.collinearity", seed):
        p, fx, fy, cx, cy, R, t = case.args
        flat = p.reshape(-1, 3)
        K = np.array([[fx, 0, cx], [0, fy, cy], [0, 0, 1.0]])
        rvec = cv2.Rodrigues(R)[0]
        img = cv2.projectPoints(flat, rvec, np.reshape(t, (3, 1)), K, None)[0].reshape(-1, 2)
        depth = flat @ R[2] + np.ravel(t)[2]
        img[depth <= 0] = np.nan  # OpenCV projects points behind the camera anyway
        n_nan += int(np.sum(depth <= 0))
        got = QUESTIONS["04.collinearity"].reference(p, fx, fy, cx, cy, R, t).reshape(-1, 2)
        np.testing.assert_allclose(got, img, rtol=1e-9, atol=1e-9)
    assert n_nan >= 1  # the hidden case behind the camera is there


@pytest.mark.parametrize("seed", [1214, 5])
def test_reference_homography_matches_opencv(seed):
    noisy = 0
    for case in valid_cases("05.homography_dlt", seed):
        src, dst = case.args
        H = QUESTIONS["05.homography_dlt"].reference(src, dst)
        H_cv = cv2.findHomography(src, dst, 0)[0]
        err = rms(H, src, dst)
        if "noisy" in case.label:
            noisy += 1
            # OpenCV refines the fit; the DLT is within a hair of it
            assert rms(H_cv, src, dst) <= err <= 1.01 * rms(H_cv, src, dst)
            assert err > 0.1
        else:
            assert err < 1e-8
            assert H[2, 2] == 1
            # OpenCV stops its refinement near 1e-6 (relative): compare where the two send the points
            grid = np.column_stack([np.linspace(src[:, 0].min(), src[:, 0].max(), 7),
                                    np.linspace(src[:, 1].max(), src[:, 1].min(), 7)])
            np.testing.assert_allclose(apply(H, grid), apply(H_cv, grid), rtol=0, atol=1e-3)
    assert noisy == 2


def apply(H, points):
    h = np.column_stack([points, np.ones(len(points))]) @ np.asarray(H).T
    return h[:, :2] / h[:, 2:]


def rms(H, src, dst) -> float:
    return float(np.sqrt(np.mean(np.sum((apply(H, src) - dst) ** 2, axis=1))))


# ---------------------------------------------------------------------------
# Classic mistakes, written here: less than full marks, and their hint
# ---------------------------------------------------------------------------


def _pose_parts(R, t, scale):
    R = np.asarray(R, float)
    if R.shape != (3, 3):
        raise ValueError("R: received a bad shape, expected (3, 3)")
    t = np.asarray(t, float).reshape(3)
    s = np.asarray(scale, float)
    if s.shape != (3,) or np.any(s <= 0):
        raise ValueError("scale: received bad numbers, expected three > 0")
    return R, t, s


def pose_r_diag_s(R, t, scale):
    R, t, s = _pose_parts(R, t, scale)
    M = np.eye(4)
    M[:3, :3] = R @ np.diag(s)
    M[:3, 3] = t
    return M


def pose_s_t_r(R, t, scale):
    R, t, s = _pose_parts(R, t, scale)
    return np.diag([*s, 1.0]) @ np.vstack([np.column_stack([R, t]), [0, 0, 0, 1]])  # S T R: t scaled


def w2c_without_transpose(points_world, R, t):
    return np.asarray(points_world, float) @ np.asarray(R, float) + np.ravel(t)


def w2c_without_t(points_world, R, t):
    return np.asarray(points_world, float) @ np.asarray(R, float).T


def w2c_columns(points_world, R, t):
    p = np.asarray(points_world, float)
    return np.asarray(R, float) @ p.reshape(-1, 3).T + np.reshape(t, (3, 1))


def _coll(points_world, f_x, f_y, c_x, c_y, R, t, num_v=1, den=2, pp=True, transpose=False, cx=True):
    p = np.asarray(points_world, float)
    if p.ndim < 2 or p.shape[-1] != 3:
        raise ValueError("points_world: received a bad shape, expected (..., N, 3)")
    R = np.asarray(R, float)
    R = R.T if transpose else R
    t = np.asarray(t, float).reshape(3)
    rows = [p @ R[i] + t[i] for i in range(3)]
    with np.errstate(all="ignore"):
        u = f_x * rows[0] / rows[den] + (c_x if pp and cx else 0.0)
        v = f_y * rows[num_v] / rows[den] + (c_y if pp else 0.0)
    out = np.stack([u, v], axis=-1)
    out[rows[den] <= 0] = np.nan
    return out


def coll_rows_swapped(*a):
    return _coll(*a, num_v=2, den=1)


def coll_forgot_principal_point(*a):
    return _coll(*a, pp=False)


def coll_forgot_c_x(*a):
    return _coll(*a, cx=False)


def coll_divided_by_first_row(*a):
    return _coll(*a, den=0)


def coll_columns_of_r(*a):
    return _coll(*a, transpose=True)


def dlt(points_src, points_dst, *, normalise=True, pick="last", undo=True, scale_to_one=True, first=None):
    """A DLT written for these tests, with switches for the classic mistakes."""
    src, dst = np.asarray(points_src, float), np.asarray(points_dst, float)
    if src.ndim != 2 or src.shape[1] != 2 or src.shape != dst.shape or len(src) < 4:
        raise ValueError("points: received bad shapes, expected two (N, 2) arrays, N >= 4")
    if first is not None:
        src, dst = src[:first], dst[:first]

    def T(p):
        c = p.mean(axis=0)
        k = math.sqrt(2) / np.linalg.norm(p - c, axis=1).mean()
        return np.array([[k, 0, -k * c[0]], [0, k, -k * c[1]], [0, 0, 1.0]])

    Ts, Td = (T(src), T(dst)) if normalise else (np.eye(3), np.eye(3))
    a = np.column_stack([src, np.ones(len(src))]) @ Ts.T
    b = np.column_stack([dst, np.ones(len(dst))]) @ Td.T
    rows = []
    for (x, y, w), (u, v, _) in zip(a, b):
        rows.append([x, y, w, 0, 0, 0, -u * x, -u * y, -u * w])
        rows.append([0, 0, 0, x, y, w, -v * x, -v * y, -v * w])
    Vt = np.linalg.svd(np.array(rows))[2]
    h = {"last": Vt[-1], "first": Vt[0], "column": Vt[:, -1]}[pick]
    H = h.reshape(3, 3)
    if undo:
        H = np.linalg.inv(Td) @ H @ Ts
    return H / H[2, 2] if scale_to_one else H / np.linalg.norm(H)


@pytest.mark.parametrize(
    "name, wrong, hint",
    [
        ("03.pose_matrix", pose_r_diag_s, "your 3x3 block is R diag(s)"),
        ("03.pose_matrix", pose_s_t_r, "the translation is not scaled"),
        ("03.world2cam", w2c_without_transpose, "you computed p @ R + t"),
        ("03.world2cam", w2c_without_t, "add the translation"),
        ("03.world2cam", w2c_columns, "you returned columns"),
        ("04.collinearity", coll_rows_swapped, "rows 2 and 3 of R are swapped"),
        ("04.collinearity", coll_forgot_principal_point, "add the principal point"),
        ("04.collinearity", coll_forgot_c_x, "you forgot c_x"),
        ("04.collinearity", coll_divided_by_first_row, "divide by the third row"),
        ("04.collinearity", coll_columns_of_r, "you used its columns (R^T)"),
        ("05.homography_dlt", lambda s, d: dlt(d, s), "your H maps points_dst to points_src"),
        ("05.homography_dlt", lambda s, d: dlt(s, d).T / dlt(s, d)[2, 2], "not its transpose"),
        ("05.homography_dlt", lambda s, d: dlt(s, d, pick="column"), "not its last column"),
        ("05.homography_dlt", lambda s, d: dlt(s, d, pick="first"), "not Vt[0]"),
        ("05.homography_dlt", lambda s, d: dlt(s, d, undo=False), "undo the normalisation"),
        ("05.homography_dlt", lambda s, d: dlt(s, d, scale_to_one=False), "divide by H[2, 2]"),
    ],
)
def test_classic_mistake_scores_less_with_its_hint(name, wrong, hint):
    result = evaluate(name, wrong, hidden=True)
    assert result.score < QUESTIONS[name].points
    failed = [c for c in result.cases if not c.passed]
    assert failed and all(c.message for c in failed)
    assert any(hint in c.hint for c in failed), result.report(show_passed=False)
    # the visible cases already show the hint, in the student's check cell
    visible = evaluate(name, wrong)
    assert any(hint in c.hint for c in visible.cases if not c.passed), visible.report(show_passed=False)


def test_a_function_that_checks_nothing_loses_the_bad_input_cases():
    def no_checks(points_src, points_dst):
        return dlt(np.asarray(points_src)[:, :2], np.asarray(points_dst)[:, :2]) if len(points_src) >= 4 else np.eye(3)

    result = evaluate("05.homography_dlt", no_checks, hidden=True)
    failed = [c for c in result.cases if not c.passed]
    assert failed and all(c.label.startswith("bad input") for c in failed)
    assert any("expected a ValueError" in c.message for c in failed)
    assert result.score < 3


# ---------------------------------------------------------------------------
# The homography's judge: up to the algorithm, not up to the scale
# ---------------------------------------------------------------------------


def test_any_homography_that_fits_as_well_passes():
    unnormalised = evaluate("05.homography_dlt", lambda s, d: dlt(s, d, normalise=False), hidden=True)
    assert unnormalised.score == 3, unnormalised.report(show_passed=False)

    def opencv(points_src, points_dst):
        s, d = np.asarray(points_src, float), np.asarray(points_dst, float)
        if s.ndim != 2 or s.shape[1] != 2 or s.shape != d.shape or len(s) < 4:
            raise ValueError("points: received bad shapes, expected two (N, 2) arrays, N >= 4")
        return cv2.findHomography(s, d, 0)[0]  # refined: fits noisy points better than the DLT

    result = evaluate("05.homography_dlt", opencv, hidden=True)
    assert result.score == 3, result.report(show_passed=False)


def test_a_worse_fit_of_noisy_points_fails_those_cases_only():
    result = evaluate("05.homography_dlt", lambda s, d: dlt(s, d, first=4), hidden=True)
    failed = [c for c in result.cases if not c.passed]
    assert [c.label for c in failed] == [c.label for c in cases_for("05.homography_dlt", hidden=True)
                                        if "noisy" in c.label]
    assert all("RMS reprojection error of your H" in c.message and "allowed up to" in c.message for c in failed)


def test_judge_messages_for_scale_nan_and_shape():
    q = get_question("05.homography_dlt")
    case = cases_for("05.homography_dlt")[1]
    H = q.reference(*case.args)
    passed, message, hint = compare(q, case, Outcome(value=-2.5 * H))
    assert not passed and "expected H[2, 2] = 1, got H[2, 2] = -2.5" in message and "H / H[2, 2]" in hint
    bad = H.copy()
    bad[0, 1] = np.nan
    passed, message, _ = compare(q, case, Outcome(value=bad))
    assert not passed and "NaN or infinite" in message
    passed, message, _ = compare(q, case, Outcome(value=H[:2]))
    assert not passed and "expected an array of shape (3, 3), got shape (2, 3)" in message
    off = H.copy()
    off[0, 2] += 1e-3 * abs(off[0, 2])
    passed, message, _ = compare(q, case, Outcome(value=off))
    assert not passed and "H[0, 2]: expected" in message and "in normalised coordinates" in message
    assert compare(q, case, Outcome(value=H.copy())) == (True, "", "")


def test_collinearity_without_nan_rows_gets_the_nan_hint():
    def no_nan(points_world, f_x, f_y, c_x, c_y, R, t):
        p = np.asarray(points_world, float)
        R = np.asarray(R, float)
        q = p @ R.T + np.ravel(t)
        return np.stack([f_x * q[..., 0] / q[..., 2] + c_x, f_y * q[..., 1] / q[..., 2] + c_y], axis=-1)

    q = get_question("04.collinearity")
    case = next(c for c in cases_for("04.collinearity", hidden=True) if "behind" in c.label)
    passed, _, hint = compare(q, case, Outcome(value=no_nan(*case.args)))
    assert not passed and "NaN" in hint


# ---------------------------------------------------------------------------
# Graded in the sandbox, through the JSON round trip
# ---------------------------------------------------------------------------


def test_solution_notebooks_get_full_marks_when_graded(tmp_path):
    from grader.grade import Submission, grade_notebook
    from grader.sandbox import Limits

    for number in ("03", "04", "05"):
        ex = EXERCISES[number]
        path = tmp_path / ex.filename
        path.write_text((SOLUTIONS / ex.filename).read_text())
        grade = grade_notebook(Submission("ann", number, path), limits=Limits(timeout=20.0))
        assert grade.score == ex.points, {n: r.report(show_passed=False) for n, r in grade.results.items()}
        assert not grade.notes
