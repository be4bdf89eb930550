"""The exercises' questions (grader.check) and the generator (grader.generate).

The checks: the solutions in solutions/ score full marks on the visible and
hidden cases; camlib, the reference, raises ValueError on every bad-input
case (so those cases test what they claim); classic wrong answers score less
and get the hint that names their mistake; and the reference itself is
checked against independent formulas (OpenCV for the distortion); the
scoring rule (a function that computes nothing scores 0, one that checks
nothing loses the 20 % of bad input); the feedback's worst difference, the
float32 hint. The generator: no solution left, stubs in place, hidden cells gone, check cells
kept, output deterministic and equal to the committed exercises/.
"""

from __future__ import annotations

import contextlib
import io
import json
import re
import subprocess
import sys
from pathlib import Path

import cv2
import nbformat
import numpy as np
import pytest

from grader.check import EXERCISES, QUESTIONS, Outcome, cases_for, compare, evaluate, get_question
from grader.generate import BEGIN, END, exercise_notebook, generate, strip_solution

ROOT = Path(__file__).resolve().parents[1]
SOLUTIONS = ROOT / "solutions"
EXERCISES_DIR = ROOT / "exercises"


def solution_namespace(stem: str) -> dict:
    """Run the code cells of a solution notebook (not its check cells) and return its names."""
    nb = nbformat.read(SOLUTIONS / f"{stem}.ipynb", as_version=4)
    ns: dict = {}
    for cell in nb.cells:
        if cell.cell_type == "code" and "grader" not in cell.source and not cell.source.startswith("# HIDDEN"):
            exec(cell.source, ns)  # noqa: S102 - our own notebooks
    return ns


# ---------------------------------------------------------------------------
# The questions
# ---------------------------------------------------------------------------


@pytest.mark.parametrize("name", sorted(QUESTIONS))
def test_solution_scores_full_marks(name):
    q = QUESTIONS[name]
    ns = solution_namespace(EXERCISES[q.exercise].stem)
    result = evaluate(name, ns[q.function], hidden=True)
    assert result.passed == len(result.cases), result.report()
    assert result.score == q.points


@pytest.mark.parametrize("name", sorted(QUESTIONS))
def test_reference_raises_on_every_bad_input(name):
    q = QUESTIONS[name]
    bad = [c for c in cases_for(name, hidden=True) if c.raises]
    assert len(bad) >= 2
    for case in bad:
        with pytest.raises(ValueError):
            q.reference(*case.args, **case.kwargs)


def test_each_question_belongs_to_one_exercise():
    listed = [q for e in EXERCISES.values() for q in e.questions]
    assert sorted(listed) == sorted(QUESTIONS)
    for number, ex in EXERCISES.items():
        assert ex.stem.startswith(number + "_")
        assert (SOLUTIONS / ex.filename).exists()


def test_cases_are_deterministic_and_the_seed_changes_hidden_ones():
    a = cases_for("02.norm2image", hidden=True, seed=1)
    b = cases_for("02.norm2image", hidden=True, seed=1)
    c = cases_for("02.norm2image", hidden=True, seed=2)
    n_visible = len(cases_for("02.norm2image"))
    for x, y in zip(a, b):
        assert all(np.array_equal(u, v) for u, v in zip(x.args, y.args))
    for x, y in zip(a[:n_visible], c[:n_visible]):  # visible cases never change
        assert all(np.array_equal(u, v) for u, v in zip(x.args, y.args))
    assert not np.array_equal(a[n_visible].args[0], c[n_visible].args[0])


def test_reference_cam2plane_matches_formula():
    for case in cases_for("01.cam2plane", hidden=True):
        if case.raises:
            continue
        p, f = case.args
        with np.errstate(all="ignore"):
            want = np.concatenate([f * p[..., :2] / p[..., 2:], np.full(p.shape[:-1] + (1,), f)], axis=-1)
        want[p[..., 2] <= 0] = np.nan
        np.testing.assert_allclose(QUESTIONS["01.cam2plane"].reference(p, f), want, rtol=1e-12)


def test_reference_distortion_matches_opencv():
    """The slides' order [K1 K2 K3 P1 P2] through cv2.projectPoints (OpenCV's own order)."""
    for case in cases_for("06.distort_slides", hidden=True):
        if case.raises:
            continue
        pts, d = case.args
        flat = pts.reshape(-1, 2)
        obj = np.concatenate([flat, np.ones((len(flat), 1))], axis=1)
        k1, k2, k3, p1, p2 = d
        img, _ = cv2.projectPoints(obj, np.zeros(3), np.zeros(3), np.eye(3), np.array([k1, k2, p1, p2, k3]))
        got = QUESTIONS["06.distort_slides"].reference(pts, d)
        np.testing.assert_allclose(got.reshape(-1, 2), img.reshape(-1, 2), rtol=1e-9, atol=1e-12)


def test_reference_intrinsics_matches_slides_e5():
    for case in cases_for("02.intrinsics_from_physical", hidden=True):
        if case.raises:
            continue
        f, (s_w, s_h), (i_w, i_h), (c_x, c_y) = (case.args + ((0.0, 0.0),))[:4]
        want = np.array([[i_w * f / s_w, 0, i_w * (c_x + 0.5)], [0, i_h * f / s_h, i_h * (c_y + 0.5)], [0, 0, 1]])
        np.testing.assert_allclose(QUESTIONS["02.intrinsics_from_physical"].reference(*case.args), want, rtol=1e-12)


def _solution(name):
    q = QUESTIONS[name]
    return solution_namespace(EXERCISES[q.exercise].stem)[q.function]


def _wrong_cam2plane_forgot_f(points_cam, f):
    p = np.asarray(points_cam, dtype=float)
    if p.ndim < 2 or p.shape[-1] != 3:
        raise ValueError("bad shape")
    out = np.concatenate([p[..., :2] / p[..., 2:], np.full(p.shape[:-1] + (1,), float(f))], axis=-1)
    out[p[..., 2] <= 0] = np.nan
    return out


def _wrong_distort_swapped(points_norm, dist_slides):
    k1, k2, k3, p1, p2 = dist_slides
    return _solution("06.distort_slides")(points_norm, [k1, k2, k3, p2, p1])


def _wrong_distort_opencv_order(points_norm, dist_slides):
    k1, k2, p1, p2, k3 = dist_slides  # read as OpenCV's (k1, k2, p1, p2, k3)
    return _solution("06.distort_slides")(points_norm, [k1, k2, k3, p1, p2])


def _wrong_intrinsics_centre(f, sensor_size, image_size, principal_point=(0, 0)):
    K = _solution("02.intrinsics_from_physical")(f, sensor_size, image_size, principal_point)
    K[:2, 2] -= 0.5
    return K


def _wrong_norm2image_columns(points_norm, K):
    return np.concatenate([np.asarray(points_norm, float), np.ones(np.shape(points_norm)[:-1] + (1,))], -1) @ np.asarray(K).T


def _wrong_norm2image_k_left_divided(points_norm, K):
    """[x y 1] K (K on the wrong side), then divided by its third coordinate."""
    p = np.asarray(points_norm, dtype=float)
    K = np.asarray(K, dtype=float)
    u = p[..., 0] * K[0, 0] + p[..., 1] * K[1, 0] + K[2, 0]
    v = p[..., 0] * K[0, 1] + p[..., 1] * K[1, 1] + K[2, 1]
    w = p[..., 0] * K[0, 2] + p[..., 1] * K[1, 2] + K[2, 2]
    return np.stack([u / w, v / w], axis=-1)


def _wrong_norm2image_no_skew(points_norm, K):
    K = np.array(K, dtype=float)
    K[0, 1] = 0
    return _solution("02.norm2image")(points_norm, K)


def _wrong_pm_f(f):
    P = _solution("01.perspective_matrix")(f)
    P[3, 2] = f
    return P


@pytest.mark.parametrize(
    "name, wrong, hint",
    [
        ("01.cam2plane", _wrong_cam2plane_forgot_f, "multiply by f"),
        ("06.distort_slides", _wrong_distort_swapped, "P1 and P2 are swapped"),
        ("06.distort_slides", _wrong_distort_opencv_order, "OpenCV's order"),
        ("02.intrinsics_from_physical", _wrong_intrinsics_centre, "half a pixel"),
        ("02.norm2image", _wrong_norm2image_columns, "drop the homogeneous 1"),
        ("02.norm2image", _wrong_norm2image_no_skew, "skew"),
        ("02.norm2image", _wrong_norm2image_k_left_divided, "instead of K^T (and divided by the third coordinate)"),
        ("01.perspective_matrix", _wrong_pm_f, "1/f"),
    ],
)
def test_wrong_answer_scores_less_with_a_hint(name, wrong, hint):
    result = evaluate(name, wrong, hidden=True)
    assert result.score < QUESTIONS[name].points
    failed = [c for c in result.cases if not c.passed]
    assert failed
    assert any(hint in c.hint for c in failed), result.report()
    assert all(c.inputs and c.message for c in failed)


def test_wrong_shape_message_names_both_shapes():
    def two_columns(points_cam, f):
        return _solution("01.cam2plane")(points_cam, f)[..., :2]

    result = evaluate("01.cam2plane", two_columns)
    first = result.cases[0]
    assert not first.passed
    assert "expected an array of shape (1, 3), got shape (1, 2)" in first.message
    assert "points_cam = [[ 0.2, -0.1,  2. ]], f = 0.01" in first.inputs


def test_values_message_shows_expected_and_got():
    def off(points_cam, f):
        return _solution("01.cam2plane")(points_cam, f) + 1e-3

    case = cases_for("01.cam2plane")[0]
    passed, message, _ = compare(get_question("01.cam2plane"), case, Outcome(value=off(*case.args)))
    assert not passed
    assert "3 of 3 values differ" in message and "expected" in message and "got" in message


def test_missing_nan_and_wrong_error_type():
    q = get_question("01.cam2plane")
    behind = cases_for("01.cam2plane")[4]
    p, f = behind.args
    no_nan = np.concatenate([f * p[:, :2] / p[:, 2:], np.full((2, 1), f)], axis=1)
    passed, _, hint = compare(q, behind, Outcome(value=no_nan))
    assert not passed and "NaN" in hint
    bad = cases_for("01.cam2plane")[5]
    passed, message, _ = compare(q, bad, Outcome(error=("IndexError", "boom"), value_error=False))
    assert not passed and "expected a ValueError" in message and "IndexError" in message


def test_stub_and_non_function_get_zero_with_reason():
    def stub(points_cam, f):
        raise NotImplementedError("cam2plane: write your code here")

    result = evaluate("01.cam2plane", stub)
    assert result.score == 0
    value_cases = [c for c in result.cases if "bad input" not in c.label]
    assert all("not implemented yet" in c.message for c in value_cases)
    result = evaluate("01.cam2plane", 42)
    assert result.score == 0 and "expected the function you wrote" in result.reason


def test_check_prints_the_report():
    out = io.StringIO()
    with contextlib.redirect_stdout(out):
        from grader import check

        check("06.distort_slides", _wrong_distort_swapped)
    text = out.getvalue()
    # the swap does not matter for the radial-only case (P1 = P2 = 0): 1 of the 4 value cases is right and the
    # one bad input is rejected: 3 points x 1/4 x (0.8 + 0.2 x 1/1) = 0.75
    assert text.startswith("06.distort_slides: 2/5 visible cases passed, 0.75/3 points\n"
                           "  points: 3 x 1/4 answers right x (0.8 + 0.2 x 1/1 bad inputs rejected)\n")
    assert "FAIL" in text and "hint: P1 and P2 are swapped" in text
    assert text.rstrip().endswith("rejecting bad input earns the other 20 %, only as far as the answers are right.")


# ---------------------------------------------------------------------------
# Scoring: bad input counts only as far as the answers are right
# ---------------------------------------------------------------------------


def _raise_only(*args, **kwargs):
    raise ValueError("no")


def _return_none(*args, **kwargs):
    return None


@pytest.mark.parametrize("func", [_raise_only, _return_none])
@pytest.mark.parametrize("name", sorted(QUESTIONS))
def test_a_function_that_computes_nothing_scores_zero(name, func):
    hidden = evaluate(name, func, hidden=True)
    assert hidden.score == 0, hidden.report(show_passed=False)
    assert evaluate(name, func).score == 0
    if func is _raise_only:  # it does reject every bad input: that alone earns nothing
        assert all(c.passed for c in hidden.cases if c.bad_input)


@pytest.mark.parametrize("name", sorted(QUESTIONS))
def test_right_answers_without_validation_lose_only_the_bad_input_share(name):
    solution = _solution(name)

    def no_validation(*args, **kwargs):
        try:
            return solution(*args, **kwargs)
        except ValueError:
            return np.zeros(3)  # returns something for bad input instead of raising

    result = evaluate(name, no_validation, hidden=True)
    assert all(c.passed != c.bad_input for c in result.cases), result.report(show_passed=False)
    assert result.score == round(0.8 * QUESTIONS[name].points, 2)
    assert evaluate(name, solution, hidden=True).score == QUESTIONS[name].points


def test_score_is_proportional_to_the_answers_then_to_the_bad_input():
    """cam2plane, visible and hidden cases: right on 3 value cases, rejecting 1 bad input."""
    cases = cases_for("01.cam2plane", hidden=True)
    values = [c for c in cases if not c.raises]
    bad = [c for c in cases if c.raises]
    assert len(values) >= 4 and len(bad) >= 2
    solution = _solution("01.cam2plane")

    def partly(points_cam, f):
        c = next(c for c in cases if np.array_equal(c.args[0], points_cam, equal_nan=True) and c.args[1] == f)
        if c.raises:
            if c is bad[0]:
                raise ValueError("bad")
            return np.zeros((1, 3))
        return solution(points_cam, f) + (0.0 if c in values[:3] else 1.0)

    result = evaluate("01.cam2plane", partly, hidden=True)
    assert [c.passed for c in result.cases] == [c in values[:3] or c is bad[0] for c in cases]
    want = round(2 * 3 / len(values) * (0.8 + 0.2 * 1 / len(bad)), 2)
    assert result.score == want
    assert (f"points: 2 x 3/{len(values)} answers right x (0.8 + 0.2 x 1/{len(bad)} bad inputs rejected)"
            in result.report())


# ---------------------------------------------------------------------------
# Feedback details
# ---------------------------------------------------------------------------


def test_worst_difference_ignores_values_that_agree_even_nan():
    q = get_question("01.cam2plane")
    case = next(c for c in cases_for("01.cam2plane", hidden=True) if "z = 0" in c.label)
    p, f = case.args
    expected = np.array([[np.nan] * 3, [f * p[1, 0] / p[1, 2], f * p[1, 1] / p[1, 2], f]])
    got = expected.copy()
    got[1, 1] += 0.5  # one real difference, the NaN row right
    passed, message, _ = compare(q, case, Outcome(value=got))
    assert not passed
    assert f"1 of 6 values differ from the reference; the worst at index (1, 1): expected {expected[1, 1]:.10g}, " \
           f"got {got[1, 1]:.10g}" in message
    assert "expected nan, got nan" not in message
    got = expected.copy()
    got[0] = 0.0  # NaN expected, a number given: that is the worst
    got[1, 0] += 1e-3
    passed, message, _ = compare(q, case, Outcome(value=got))
    assert not passed and "4 of 6 values differ" in message and "the worst at index (0, 0): expected nan, got 0" in message


@pytest.mark.parametrize("name", ["01.cam2plane", "02.norm2image", "03.world2cam", "06.distort_slides"])
def test_a_float32_answer_gets_the_dtype_hint(name):
    solution = _solution(name)

    def single(*args):
        return solution(*args).astype(np.float32)

    result = evaluate(name, single)
    failed = [c for c in result.cases if not c.passed]
    assert failed
    assert all("your result is float32; return float64" in c.hint for c in failed), result.report()
    # float64 of the same values (rounded to float32) fails too, but it is not told about dtypes
    result = evaluate(name, lambda *a: single(*a).astype(np.float64))
    assert not any("float32" in c.hint for c in result.cases)


def test_norm2image_ignoring_the_skew_fails_a_visible_case():
    result = evaluate("02.norm2image", _wrong_norm2image_no_skew)
    failed = [c for c in result.cases if not c.passed]
    assert failed and all("skew" in c.label for c in failed)
    assert all("you ignored the skew" in c.hint for c in failed)
    K = next(c.args[1] for c in cases_for("02.norm2image") if "skew" in c.label)
    assert K[0, 1] != 0


def test_unknown_question_is_a_value_error():
    with pytest.raises(ValueError, match="received '03.nothing', expected one of"):
        evaluate("03.nothing", print)


# ---------------------------------------------------------------------------
# The generator
# ---------------------------------------------------------------------------


def test_strip_solution_keeps_indent_and_names_the_function():
    src = "import numpy as np\n\ndef g(x):\n    y = 1\n    ### BEGIN SOLUTION\n    return x + y\n    ### END SOLUTION\n"
    out = strip_solution(src)
    assert "return x + y" not in out and BEGIN not in out and END not in out
    assert '    raise NotImplementedError("g: write your code here")' in out
    assert out.startswith("import numpy as np\n\ndef g(x):\n    y = 1\n")


@pytest.mark.parametrize("src", [f"{BEGIN}\nx = 1\n", f"x = 1\n{END}\n", f"{BEGIN}\n{BEGIN}\n{END}\n"])
def test_strip_solution_rejects_unpaired_markers(src):
    with pytest.raises(ValueError, match="expected them in pairs"):
        strip_solution(src, "nb.ipynb, cell 3")


@pytest.mark.parametrize("stem", [e.stem for e in EXERCISES.values()])
def test_exercise_has_stubs_checks_and_no_solution(stem):
    solution = nbformat.read(SOLUTIONS / f"{stem}.ipynb", as_version=4)
    ex = exercise_notebook(solution, f"{stem}.ipynb")
    code = [c.source for c in ex.cells if c.cell_type == "code"]
    text = "\n".join(code)
    assert BEGIN not in text and END not in text and "# HIDDEN" not in text
    assert "hidden=True" not in text
    for name in EXERCISES[stem[:2]].questions:
        func = QUESTIONS[name].function
        assert f'raise NotImplementedError("{func}: write your code here")' in text
        assert f'check("{name}", {func})' in text
    # every line of every solution block is gone from the exercise
    for cell in solution.cells:
        block = re.findall(re.escape(BEGIN) + r"(.*?)" + re.escape(END), cell.source, re.DOTALL)
        for body in block:
            for line in body.strip().splitlines():
                if len(line.strip()) > 12:
                    assert line.strip() not in text, line
    assert all(not c.get("outputs") and c.get("execution_count") is None for c in ex.cells if c.cell_type == "code")
    # solution notebooks do hold solutions and hidden cells (so the above is not vacuous)
    assert BEGIN in "\n".join(c.source for c in solution.cells)
    assert any("hidden" in c.metadata.get("tags", []) for c in solution.cells)


def test_generate_is_deterministic_and_matches_committed_exercises(tmp_path):
    out1, out2 = tmp_path / "a", tmp_path / "b"
    generate(SOLUTIONS, out1)
    generate(SOLUTIONS, out2)
    names = sorted(p.name for p in out1.glob("*.ipynb"))
    assert names == sorted(e.filename for e in EXERCISES.values())
    for n in names:
        assert (out1 / n).read_bytes() == (out2 / n).read_bytes()
        assert (out1 / n).read_bytes() == (EXERCISES_DIR / n).read_bytes(), f"exercises/{n} is stale: make exercises"
    assert generate(SOLUTIONS, out1) == []  # regenerating changes nothing
    assert generate(SOLUTIONS, EXERCISES_DIR, check=True) == []


def test_generate_removes_stale_generated_notebooks_only(tmp_path):
    generate(SOLUTIONS, tmp_path)
    stale = tmp_path / "09_gone.ipynb"
    stale.write_text((tmp_path / "06_distortion.ipynb").read_text())
    mine = tmp_path / "my_notes.ipynb"
    mine.write_text(json.dumps(nbformat.v4.new_notebook()))
    assert generate(SOLUTIONS, tmp_path) == [stale]
    assert not stale.exists() and mine.exists()


def test_generate_command_check_flag(tmp_path):
    cmd = [sys.executable, "-m", "grader.generate", "--check", str(SOLUTIONS), str(tmp_path)]
    p = subprocess.run(cmd, capture_output=True, text=True, cwd=ROOT)
    assert p.returncode == 1 and "out of date" in p.stdout
    p = subprocess.run(cmd[:3] + cmd[4:], capture_output=True, text=True, cwd=ROOT)
    assert p.returncode == 0
    p = subprocess.run(cmd, capture_output=True, text=True, cwd=ROOT)
    assert p.returncode == 0, p.stdout + p.stderr


@pytest.mark.parametrize("stem", [e.stem for e in EXERCISES.values()])
def test_exercise_notebook_runs_and_its_checks_report_the_stubs(stem):
    """Run the committed student notebook top to bottom: no error, 0 points, the stub named."""
    nb = nbformat.read(EXERCISES_DIR / f"{stem}.ipynb", as_version=4)
    ns: dict = {}
    out = io.StringIO()
    with contextlib.redirect_stdout(out):
        for cell in nb.cells:
            if cell.cell_type == "code":
                exec(cell.source, ns)  # noqa: S102 - our own notebooks
    text = out.getvalue()
    for name in EXERCISES[stem[:2]].questions:
        assert re.search(rf"^{re.escape(name)}: \d+/\d+ visible cases passed, 0/\d+ points$", text, re.MULTILINE), text
    assert "not implemented yet (it raised NotImplementedError)" in text
    assert "replacing the `raise NotImplementedError(...)` line" in text
