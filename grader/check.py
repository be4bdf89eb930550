"""The questions of the graded exercises and the check that scores one answer.

Each question of an exercise notebook is a :class:`Question`: its name
(``"01.cam2plane"``: exercise number, then the function the student writes),
its points, the camlib function that is the reference answer, and the inputs
it is tried on. The inputs come in two sets, drawn from seeded generators:

- the *visible* cases, run by :func:`check` in the student's notebook (the
  check cell after each question), always the same;
- the *hidden* cases, added by the autograder: other shapes, other values and
  bad input that must raise :class:`ValueError`. Their seed is a parameter,
  so that an instructor can draw cases the students have never seen
  (``camlib-grade grade --seed``).

A case passes when the student's function returns an array of the reference's
shape whose values agree with it (NaN where the reference has NaN), or raises
a ``ValueError`` when the reference does (a question whose answer is not
unique gives its own ``judge``: the homography of exercise 05, fitted to
noisy points, passes on its reprojection error). A question scores

    points x (value cases passed / value cases)
           x (1 - BAD_INPUT_SHARE + BAD_INPUT_SHARE x bad-input cases passed / bad-input cases)

with ``BAD_INPUT_SHARE = 0.2``: the right answers earn 80 % of the points, and
rejecting bad input earns the other 20 % only as far as the answers are
right, so that a function that computes nothing (it only raises, or returns
None) scores 0, and a right one that checks nothing loses 20 %. When a wrong answer matches a classic
mistake (the focal length forgotten, P1 and P2 swapped, OpenCV's pixel
convention instead of the slides'...), the feedback names the mistake.

The comparison takes the student's answer as an :class:`Outcome`, so that the
same code scores a function called in this process (:func:`evaluate`, used by
:func:`check`) and the answers that a sandboxed grading run reports
(:mod:`grader.grade`).

>>> import numpy as np
>>> def cam2plane(points_cam, f):  # forgets the focal length
...     p = np.asarray(points_cam, dtype=float)
...     return np.concatenate([p[..., :2] / p[..., 2:], np.ones_like(p[..., 2:])], axis=-1)
>>> result = evaluate("01.cam2plane", cam2plane)
>>> result.score < result.points
True
>>> any("multiply by f" in c.hint for c in result.cases)
True
"""

from __future__ import annotations

import io
import math
import warnings
import zlib
from dataclasses import dataclass, field
from typing import Any, Callable

import numpy as np

__all__ = [
    "Case",
    "Mistake",
    "Question",
    "Exercise",
    "Outcome",
    "CaseResult",
    "Result",
    "QUESTIONS",
    "EXERCISES",
    "VISIBLE_SEED",
    "HIDDEN_SEED",
    "BAD_INPUT_SHARE",
    "SCORING_RULE",
    "get_question",
    "cases_for",
    "evaluate",
    "score_outcomes",
    "check",
]

#: Seed of the visible cases: the same for every student and every run.
VISIBLE_SEED = 2026
#: Default seed of the hidden cases (``camlib-grade grade --seed`` changes it).
HIDDEN_SEED = 1214

#: Relative and absolute tolerances of the comparison with the reference.
RTOL = 1e-9
ATOL = 1e-12

#: Share of a question's points for rejecting bad input; it is awarded in
#: proportion to the value cases passed (see :attr:`Result.score`).
BAD_INPUT_SHARE = 0.2
#: The rule, as the check cells print it.
SCORING_RULE = (f"Scoring: the right answers earn {100 - round(100 * BAD_INPUT_SHARE)} % of the points; rejecting "
                f"bad input earns the other {round(100 * BAD_INPUT_SHARE)} %, only as far as the answers are right.")


# ---------------------------------------------------------------------------
# Data model
# ---------------------------------------------------------------------------


@dataclass(frozen=True)
class Case:
    """One call of the student's function: ``func(*args, **kwargs)``.

    ``raises`` is True when the input is bad and a ``ValueError`` is expected.
    """

    label: str
    args: tuple
    kwargs: dict = field(default_factory=dict)
    raises: bool = False


@dataclass(frozen=True)
class Mistake:
    """A classic wrong answer: ``wrong`` computes it, ``hint`` explains it."""

    hint: str
    wrong: Callable[..., Any]


@dataclass(frozen=True)
class Question:
    """One graded function of an exercise notebook."""

    name: str
    function: str
    points: float
    params: tuple[str, ...]
    reference: Callable[..., Any]
    visible: Callable[[np.random.Generator], list[Case]]
    hidden: Callable[[np.random.Generator], list[Case]]
    mistakes: tuple[Mistake, ...] = ()
    nan_hint: str = ""
    #: Optional verdict on an answer of the right shape, for questions whose
    #: answer is not unique (a homography fitted to noisy points):
    #: ``judge(case, expected, got) -> (passed, message, hint)``. None compares
    #: the values with the reference, as every question of exercises 01 to 04
    #: and 06 does.
    judge: Callable[[Case, np.ndarray, np.ndarray], tuple[bool, str, str]] | None = None
    #: Optional test that an answer reproduces a classic mistake's wrong answer,
    #: ``resembles(case, got, wrong) -> bool``; None compares the values.
    resembles: Callable[[Case, np.ndarray, Any], bool] | None = None

    @property
    def exercise(self) -> str:
        """The exercise number, ``"01"`` for ``"01.cam2plane"``."""
        return self.name.split(".", 1)[0]


@dataclass(frozen=True)
class Exercise:
    """An exercise notebook: ``NN_topic.ipynb`` and its questions, in order."""

    number: str
    stem: str
    title: str
    questions: tuple[str, ...]

    @property
    def filename(self) -> str:
        return f"{self.stem}.ipynb"

    @property
    def points(self) -> float:
        return float(sum(QUESTIONS[q].points for q in self.questions))


@dataclass(frozen=True)
class Outcome:
    """What one call of a student's function gave.

    Either ``value`` (the returned object as a float64 array) or ``error``
    (the exception's type name and message, with ``value_error`` telling
    whether it is a ``ValueError``). ``returned`` names the type of what was
    returned and ``dtype`` its numpy dtype, when it had one (``"float32"``);
    ``problem`` explains a value that is not an array of numbers.
    """

    value: np.ndarray | None = None
    returned: str = ""
    dtype: str = ""
    error: tuple[str, str] | None = None
    value_error: bool = False
    problem: str = ""


@dataclass
class CaseResult:
    """The verdict on one case."""

    number: int
    label: str
    inputs: str
    passed: bool
    message: str = ""
    hint: str = ""
    #: True for a bad-input case (a ValueError is expected).
    bad_input: bool = False


def _fraction(cases: list[CaseResult]) -> tuple[int, int]:
    return sum(c.passed for c in cases), len(cases)


@dataclass
class Result:
    """The verdict on one question: per-case results and the score."""

    question: str
    points: float
    cases: list[CaseResult]
    reason: str = ""

    @property
    def passed(self) -> int:
        return sum(c.passed for c in self.cases)

    @property
    def score(self) -> float:
        """``points x v x (1 - BAD_INPUT_SHARE + BAD_INPUT_SHARE x b)``, rounded to 0.01.

        ``v`` is the fraction of the value cases passed, ``b`` that of the
        bad-input cases (1 when the question has none): rejecting bad input
        counts only as far as the answers are right.
        """
        v_passed, v_total = _fraction([c for c in self.cases if not c.bad_input])
        b_passed, b_total = _fraction([c for c in self.cases if c.bad_input])
        if not v_total:  # only bad-input cases (no question is like this)
            return round(self.points * b_passed / b_total, 2) if b_total else 0.0
        b = b_passed / b_total if b_total else 1.0
        return round(self.points * v_passed / v_total * (1.0 - BAD_INPUT_SHARE + BAD_INPUT_SHARE * b), 2)

    def scoring(self) -> str:
        """How the score is made, for the report: ``points: 2 x 3/4 answers right x (0.8 + 0.2 x 1/2 ...)``."""
        v_passed, v_total = _fraction([c for c in self.cases if not c.bad_input])
        b_passed, b_total = _fraction([c for c in self.cases if c.bad_input])
        text = f"points: {_fmt_points(self.points)} x {v_passed}/{v_total} answers right"
        if b_total:
            keep = _fmt_points(round(1.0 - BAD_INPUT_SHARE, 6))
            text += f" x ({keep} + {_fmt_points(BAD_INPUT_SHARE)} x {b_passed}/{b_total} bad inputs rejected)"
        return text

    def report(self, *, show_passed: bool = True, which: str = "") -> str:
        """The feedback as text, one line per case, details under failures."""
        out = io.StringIO()
        which = f"{which} " if which else ""
        out.write(
            f"{self.question}: {self.passed}/{len(self.cases)} {which}cases passed, "
            f"{_fmt_points(self.score)}/{_fmt_points(self.points)} points\n"
        )
        out.write(_indent(self.scoring(), 2))
        if self.reason:
            out.write(_indent(self.reason, 2))
        not_run = bool(self.reason) and all(not c.passed and c.message == self.reason for c in self.cases)
        for c in [] if not_run else self.cases:
            if c.passed and not show_passed:
                continue
            mark = "ok  " if c.passed else "FAIL"
            out.write(f"  {mark} {c.number:2d}. {c.label}\n")
            if not c.passed:
                out.write(_indent(f"input: {c.inputs}", 10))
                out.write(_indent(c.message, 10))
                if c.hint:
                    out.write(_indent(f"hint: {c.hint}", 10))
        return out.getvalue()


def _fmt_points(x: float) -> str:
    return f"{x:g}"


def _indent(text: str, n: int) -> str:
    pad = " " * n
    return "".join(pad + line + "\n" for line in text.splitlines())


# ---------------------------------------------------------------------------
# Describing inputs and comparing arrays
# ---------------------------------------------------------------------------


def _show(x) -> str:
    """A short text for one argument: values when small, the shape otherwise."""
    if isinstance(x, np.ndarray):
        if x.size <= 12:
            return np.array2string(x, precision=6, separator=", ", suppress_small=False).replace("\n", "")
        return f"<array of shape {x.shape}>"
    if isinstance(x, (float, np.floating)):
        return f"{float(x):.6g}"
    if isinstance(x, (tuple, list)) and all(isinstance(v, (int, float, np.number)) for v in x):
        inner = ", ".join(_show(v) for v in x)
        return f"({inner})" if isinstance(x, tuple) else f"[{inner}]"
    return repr(x)


def describe_inputs(params: tuple[str, ...], case: Case) -> str:
    """``"points_cam = [[0.2, -0.1, 2. ]], f = 0.01"`` for a case."""
    parts = [f"{name} = {_show(value)}" for name, value in zip(params, case.args)]
    parts += [f"{name} = {_show(value)}" for name, value in case.kwargs.items()]
    return ", ".join(parts)


def to_outcome(value) -> Outcome:
    """The :class:`Outcome` of a returned object."""
    returned = type(value).__name__
    dtype = str(value.dtype) if isinstance(value, (np.ndarray, np.generic)) else ""
    try:
        arr = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        return Outcome(returned=returned, problem=f"it returned a {returned}, not an array of numbers ({exc})")
    return Outcome(value=arr, returned=returned, dtype=dtype)


#: Float types too narrow for the comparison (float64 is expected).
_NARROW_FLOATS = ("float16", "float32")


def _dtype_hint(outcome: Outcome) -> str:
    if outcome.dtype in _NARROW_FLOATS:
        return (f"your result is {outcome.dtype}; return float64 ({outcome.dtype} keeps about "
                f"{7 if outcome.dtype == 'float32' else 3} significant digits, the comparison asks for 9)")
    return ""


def call_outcome(func: Callable, case: Case) -> Outcome:
    """Call ``func`` on a case (in this process) and record what happened."""
    args = tuple(a.copy() if isinstance(a, np.ndarray) else a for a in case.args)
    try:
        with warnings.catch_warnings(), np.errstate(all="ignore"):
            warnings.simplefilter("ignore")
            value = func(*args, **case.kwargs)
    except (Exception, SystemExit) as exc:  # the student's code may raise anything
        return Outcome(
            error=(type(exc).__name__, str(exc)),
            value_error=isinstance(exc, ValueError),
        )
    return to_outcome(value)


def _reference(question: Question, case: Case) -> np.ndarray:
    with warnings.catch_warnings(), np.errstate(all="ignore"):
        warnings.simplefilter("ignore")
        return np.asarray(question.reference(*case.args, **case.kwargs), dtype=np.float64)


def _close(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    scale = np.nanmax(np.abs(b)) if b.size and not np.all(np.isnan(b)) else 1.0
    return np.isclose(a, b, rtol=RTOL, atol=ATOL * max(1.0, float(scale)), equal_nan=True)


def _matches(got: np.ndarray, other) -> bool:
    try:
        other = np.asarray(other, dtype=np.float64)
    except (TypeError, ValueError):
        return False
    return got.shape == other.shape and bool(np.all(_close(got, other)))


def _fmt_value(x: float) -> str:
    return "nan" if math.isnan(x) else f"{x:.10g}"


def _diagnose(question: Question, case: Case, got: np.ndarray) -> str:
    """The hint of the first classic mistake that ``got`` reproduces, or ''."""
    for mistake in question.mistakes:
        try:
            with warnings.catch_warnings(), np.errstate(all="ignore"):
                warnings.simplefilter("ignore")
                wrong = mistake.wrong(*case.args, **case.kwargs)
                same = question.resembles(case, got, wrong) if question.resembles else _matches(got, wrong)
        except Exception:
            continue
        if same:
            return mistake.hint
    return ""


def compare(question: Question, case: Case, outcome: Outcome) -> tuple[bool, str, str]:
    """``(passed, message, hint)`` for one case and what the student's function gave."""
    if case.raises:
        if outcome.error is not None:
            if outcome.value_error:
                return True, "", ""
            name, msg = outcome.error
            return False, f"expected a ValueError (this input is invalid), got {name}: {msg}", (
                "raise ValueError for bad input, with a message naming what was received "
                "and what was expected"
            )
        if outcome.value is not None:
            return False, (
                f"expected a ValueError (this input is invalid), but it returned "
                f"an array of shape {outcome.value.shape}"
            ), "check the shapes and values of the arguments and raise ValueError when they are wrong"
        return False, f"expected a ValueError (this input is invalid); {outcome.problem}", ""

    expected = _reference(question, case)
    if outcome.error is not None:
        name, msg = outcome.error
        if name == "NotImplementedError":
            return False, "not implemented yet (it raised NotImplementedError)", (
                f"write {question.function} in the solution cell, replacing the "
                "`raise NotImplementedError(...)` line"
            )
        hint = ""
        if name in ("ModuleNotFoundError", "ImportError") and "camlib" in msg:
            hint = "camlib is not available to your code when the notebook is graded: use numpy only"
        return False, f"it raised {name}: {msg}", hint
    if outcome.value is None:
        return False, outcome.problem, ""
    got = outcome.value
    hint = _diagnose(question, case, got)
    if got.shape != expected.shape:
        return False, f"expected an array of shape {expected.shape}, got shape {got.shape}", hint
    if question.judge is not None:
        passed, message, judge_hint = question.judge(case, expected, got)
        return (True, "", "") if passed else (False, message, hint or _dtype_hint(outcome) or judge_hint)
    close = _close(got, expected)
    if np.all(close):
        return True, "", ""
    bad = np.argwhere(~close)
    nan_missing = np.isnan(expected) & ~np.isnan(got)
    if np.any(nan_missing) and not hint:
        hint = question.nan_hint
    hint = hint or _dtype_hint(outcome)
    with np.errstate(all="ignore"):
        # 0 where the values agree (both NaN included), inf where exactly one is NaN
        diff = np.abs(got - expected)
        diff = np.where(np.isnan(got) != np.isnan(expected), np.inf, diff)
        diff = np.where(close | np.isnan(diff), 0.0, diff)
    worst = tuple(int(i) for i in np.unravel_index(int(np.argmax(diff)), diff.shape)) if diff.ndim else ()
    lines = [
        f"{bad.shape[0]} of {expected.size} values differ from the reference; "
        f"the worst at index {worst}: expected {_fmt_value(float(expected[worst]))}, "
        f"got {_fmt_value(float(got[worst]))}"
    ]
    if expected.size <= 12:
        lines.append(f"expected {_show(expected)}")
        lines.append(f"got      {_show(got)}")
    return False, "\n".join(lines), hint


# ---------------------------------------------------------------------------
# Generating the cases
# ---------------------------------------------------------------------------


def _rng(seed: int, name: str, which: str) -> np.random.Generator:
    return np.random.default_rng([int(seed), zlib.crc32(f"{name}/{which}".encode())])


def _points_cam(rng, shape) -> np.ndarray:
    p = rng.uniform(-1.0, 1.0, size=tuple(shape) + (3,))
    p[..., 2] = rng.uniform(0.5, 5.0, size=shape)
    return p


def _camlib():
    import camlib  # imported late: the grader's command line starts without it

    return camlib


# --- 01.cam2plane -------------------------------------------------------------


def _ref_cam2plane(points_cam, f):
    return _camlib().cam2plane(points_cam, f)


def _cam2plane_visible(rng):
    return [
        Case("one point in front of the camera", (np.array([[0.2, -0.1, 2.0]]), 0.01)),
        Case("a point on the optical axis", (np.array([[0.0, 0.0, 3.0]]), 0.05)),
        Case("five random points", (_points_cam(rng, (5,)), 0.035)),
        Case("a batch of 2 x 4 points, shape (2, 4, 3)", (_points_cam(rng, (2, 4)), 0.012)),
        Case("a point behind the camera (z < 0) gives a row of NaN",
             (np.array([[0.1, 0.2, 1.0], [0.3, 0.1, -2.0]]), 0.02)),
        Case("bad input: one point written as a vector, shape (3,)", (np.array([0.1, 0.2, 1.0]), 0.02), raises=True),
    ]


def _cam2plane_hidden(rng):
    cases = [
        Case(f"random points, shape {shape + (3,)}", (_points_cam(rng, shape), float(rng.uniform(0.004, 0.1))))
        for shape in [(1,), (7,), (3, 2, 5)]
    ]
    far = _points_cam(rng, (4,)) * 1000.0
    cases += [
        Case("far points (kilometres)", (far, 0.05)),
        Case("a point on the plane z = 0 gives a row of NaN", (np.array([[0.1, 0.1, 0.0], [0.2, 0.3, 1.0]]), 0.01)),
        Case("bad input: points of shape (4, 2)", (rng.uniform(size=(4, 2)), 0.01), raises=True),
        Case("bad input: points as columns, shape (3, 5)", (rng.uniform(1, 2, size=(3, 5)), 0.01), raises=True),
        Case("bad input: f = 0", (_points_cam(rng, (2,)), 0.0), raises=True),
        Case("bad input: f < 0", (_points_cam(rng, (2,)), -0.01), raises=True),
    ]
    return cases


def _cam2plane_forgot_f(points_cam, f):
    out = _ref_cam2plane(points_cam, f)
    out[..., :2] /= f
    return out


def _cam2plane_forgot_f_z1(points_cam, f):
    return _ref_cam2plane(points_cam, 1.0)


def _cam2plane_divided(points_cam, f):
    out = _ref_cam2plane(points_cam, f)
    out[..., :2] /= f * f
    return out


def _cam2plane_two_columns(points_cam, f):
    return _ref_cam2plane(points_cam, f)[..., :2]


def _cam2plane_kept_z(points_cam, f):
    out = _ref_cam2plane(points_cam, f)
    out[..., 2] = np.asarray(points_cam, dtype=float)[..., 2]
    return out


_FORGOT_F = "your x and y are x_c/z_c and y_c/z_c, the projection onto z = 1: multiply by f (E1: x_p = f x_c / z_c)"

_CAM2PLANE = Question(
    name="01.cam2plane",
    function="cam2plane",
    points=2,
    params=("points_cam", "f"),
    reference=_ref_cam2plane,
    visible=_cam2plane_visible,
    hidden=_cam2plane_hidden,
    mistakes=(
        Mistake(_FORGOT_F, _cam2plane_forgot_f),
        Mistake(_FORGOT_F + "; and z_p is f, not 1", _cam2plane_forgot_f_z1),
        Mistake("you divided by f: E1 multiplies, x_p = f x_c / z_c", _cam2plane_divided),
        Mistake("return all three coordinates (x_p, y_p, z_p), shape (..., N, 3), with z_p = f", _cam2plane_two_columns),
        Mistake("z_p is f for every point: the projection lies on the plane z = f", _cam2plane_kept_z),
    ),
    nan_hint="a point with z_c <= 0 has no projection: give its whole row as NaN",
)


# --- 01.perspective_matrix ------------------------------------------------------


def _ref_perspective_matrix(f):
    return _camlib().perspective_matrix(f)


def _pm_visible(rng):
    return [Case(f"f = {f:g}", (f,)) for f in (1.0, 0.5, 0.035)]


def _pm_hidden(rng):
    return [
        Case("f = 2", (2.0,)),
        Case("a random focal length", (float(rng.uniform(0.001, 0.2)),)),
        Case("bad input: f = 0", (0.0,), raises=True),
        Case("bad input: f = -1", (-1.0,), raises=True),
    ]


def _pm_f_not_inverse(f):
    P = _ref_perspective_matrix(f)
    P[3, 2] = f
    return P


def _pm_identity_corner(f):
    P = _ref_perspective_matrix(f)
    P[3, 3] = 1.0
    return P


def _pm_transposed(f):
    return _ref_perspective_matrix(f).T


_PERSPECTIVE_MATRIX = Question(
    name="01.perspective_matrix",
    function="perspective_matrix",
    points=1,
    params=("f",),
    reference=_ref_perspective_matrix,
    visible=_pm_visible,
    hidden=_pm_hidden,
    mistakes=(
        Mistake("P[3, 2] is 1/f, not f: then P X = (z_c/f) [f x_c/z_c, f y_c/z_c, f, 1] (E2)", _pm_f_not_inverse),
        Mistake("P[3, 3] is 0: the last row of P is [0, 0, 1/f, 0] (E2)", _pm_identity_corner),
        Mistake("your matrix is transposed: 1/f goes in the last row, third column", _pm_transposed),
    ),
)


# --- 02.intrinsics_from_physical -----------------------------------------------


def _ref_intrinsics(f, sensor_size, image_size, principal_point=(0.0, 0.0)):
    return _camlib().intrinsics_from_physical(f, sensor_size, image_size, principal_point)


def _random_physical(rng):
    i_w, i_h = int(rng.integers(320, 4000)), int(rng.integers(240, 3000))
    s_w = float(rng.uniform(0.003, 0.036))
    s_h = float(s_w * i_h / i_w * rng.uniform(0.9, 1.1))  # pixels not quite square
    f = float(rng.uniform(0.002, 0.1))
    pp = (float(rng.uniform(-0.05, 0.05)), float(rng.uniform(-0.05, 0.05)))
    return f, (s_w, s_h), (i_w, i_h), pp


def _intrinsics_visible(rng):
    f, s, i, pp = _random_physical(rng)
    return [
        Case("a 640 x 480 camera, principal point at the sensor's centre", (0.008, (0.0064, 0.0048), (640, 480))),
        Case("the principal point off the centre", (0.008, (0.0064, 0.0048), (640, 480), (0.01, -0.02))),
        Case("a random camera with non-square pixels", (f, s, i, pp)),
    ]


def _intrinsics_hidden(rng):
    cases = []
    for _ in range(3):
        f, s, i, pp = _random_physical(rng)
        cases.append(Case("a random camera", (f, s, i, pp)))
    cases += [
        Case("a full-frame sensor (36 x 24 mm), 6000 x 4000 pixels", (0.05, (0.036, 0.024), (6000, 4000), (0.0, 0.0))),
        Case("bad input: f = 0", (0.0, (0.0064, 0.0048), (640, 480)), raises=True),
        Case("bad input: a sensor size with one number", (0.008, (0.0064,), (640, 480)), raises=True),
        Case("bad input: an image 0 pixels high", (0.008, (0.0064, 0.0048), (640, 0)), raises=True),
        Case("bad input: a negative sensor width", (0.008, (-0.0064, 0.0048), (640, 480)), raises=True),
    ]
    return cases


def _intr_parts(f, sensor_size, image_size, principal_point=(0.0, 0.0)):
    (s_w, s_h), (i_w, i_h), (c_x, c_y) = sensor_size, image_size, principal_point
    return float(f), float(s_w), float(s_h), float(i_w), float(i_h), float(c_x), float(c_y)


def _K(f_u, f_v, c_u, c_v):
    return np.array([[f_u, 0.0, c_u], [0.0, f_v, c_v], [0.0, 0.0, 1.0]])


def _intr_centre(*args):
    f, s_w, s_h, i_w, i_h, c_x, c_y = _intr_parts(*args)
    return _K(i_w * f / s_w, i_h * f / s_h, i_w * (c_x + 0.5) - 0.5, i_h * (c_y + 0.5) - 0.5)


def _intr_no_half(*args):
    f, s_w, s_h, i_w, i_h, c_x, c_y = _intr_parts(*args)
    return _K(i_w * f / s_w, i_h * f / s_h, i_w * c_x, i_h * c_y)


def _intr_unscaled_pp(*args):
    f, s_w, s_h, i_w, i_h, c_x, c_y = _intr_parts(*args)
    return _K(i_w * f / s_w, i_h * f / s_h, c_x + i_w / 2, c_y + i_h / 2)


def _intr_inverted(*args):
    f, s_w, s_h, i_w, i_h, c_x, c_y = _intr_parts(*args)
    return _K(s_w * f / i_w, s_h * f / i_h, i_w * (c_x + 0.5), i_h * (c_y + 0.5))


def _intr_swapped(*args):
    f, s_w, s_h, i_w, i_h, c_x, c_y = _intr_parts(*args)
    return _K(i_h * f / s_h, i_w * f / s_w, i_w * (c_x + 0.5), i_h * (c_y + 0.5))


_INTRINSICS = Question(
    name="02.intrinsics_from_physical",
    function="intrinsics_from_physical",
    points=2,
    params=("f", "sensor_size", "image_size", "principal_point"),
    reference=_ref_intrinsics,
    visible=_intrinsics_visible,
    hidden=_intrinsics_hidden,
    mistakes=(
        Mistake("your c_u, c_v are half a pixel too small: that is OpenCV's convention (pixel centres at whole "
                "numbers); the slides put O_i at the sensor's top-left corner, c_u = i_w (c_x + 1/2) (E5)", _intr_centre),
        Mistake("c_u = i_w (c_x + 1/2), not i_w c_x: with c_x = 0 the principal point is the image's centre (E5)",
                _intr_no_half),
        Mistake("c_x, c_y are in sensor widths and heights, not pixels: c_u = i_w (c_x + 1/2) (E5)", _intr_unscaled_pp),
        Mistake("f_u = i_w f / s_w = f / p_w (pixels per metre times metres), not s_w f / i_w (E5, E7)", _intr_inverted),
        Mistake("f_u uses the widths (i_w, s_w), f_v the heights (i_h, s_h): yours are swapped", _intr_swapped),
    ),
)


# --- 02.norm2image ----------------------------------------------------------------


def _ref_norm2image(points_norm, K):
    return _camlib().norm2image(points_norm, K)


def _random_K(rng, skew=0.0):
    f_u = float(rng.uniform(300, 3000))
    return np.array([
        [f_u, skew, float(rng.uniform(200, 1000))],
        [0.0, f_u * float(rng.uniform(0.9, 1.1)), float(rng.uniform(150, 800))],
        [0.0, 0.0, 1.0],
    ])


def _norm2image_visible(rng):
    K0 = np.array([[800.0, 0.0, 320.0], [0.0, 800.0, 240.0], [0.0, 0.0, 1.0]])
    return [
        Case("one point, an ideal 640 x 480 camera", (np.array([[0.05, -0.025]]), K0)),
        Case("six random points, f_u != f_v", (rng.uniform(-0.5, 0.5, size=(6, 2)), _random_K(rng))),
        Case("a batch of 3 x 2 points, shape (3, 2, 2)", (rng.uniform(-0.5, 0.5, size=(3, 2, 2)), _random_K(rng))),
        Case("a camera with skew K[0, 1] = 2", (rng.uniform(-0.5, 0.5, size=(4, 2)), _random_K(rng, skew=2.0))),
        Case("bad input: K of shape (3, 4)", (np.array([[0.1, 0.2]]), np.hstack([K0, np.zeros((3, 1))])), raises=True),
    ]


def _norm2image_hidden(rng):
    K0 = np.array([[800.0, 0.0, 320.0], [0.0, 800.0, 240.0], [0.0, 0.0, 1.0]])
    return [
        Case("a camera with skew K[0, 1] != 0", (rng.uniform(-0.5, 0.5, size=(5, 2)), _random_K(rng, skew=3.5))),
        Case("random points, shape (2, 2, 3, 2)", (rng.uniform(-1, 1, size=(2, 2, 3, 2)), _random_K(rng))),
        Case("the optical axis (0, 0) goes to the principal point", (np.zeros((1, 2)), _random_K(rng))),
        Case("bad input: 3D points, shape (4, 3)", (rng.uniform(size=(4, 3)), K0), raises=True),
        Case("bad input: one point written as a vector, shape (2,)", (np.array([0.1, 0.2]), K0), raises=True),
        Case("bad input: K of shape (2, 2)", (np.array([[0.1, 0.2]]), K0[:2, :2]), raises=True),
    ]


def _n2i_no_skew(points_norm, K):
    K = np.array(K, dtype=float)
    K[0, 1] = 0.0
    return _ref_norm2image(points_norm, K)


def _n2i_transposed(points_norm, K):
    p = np.asarray(points_norm, dtype=float)
    h = np.concatenate([p, np.ones_like(p[..., :1])], axis=-1) @ np.asarray(K, dtype=float)
    return h[..., :2]


def _n2i_transposed_divided(points_norm, K):
    p = np.asarray(points_norm, dtype=float)
    h = np.concatenate([p, np.ones_like(p[..., :1])], axis=-1) @ np.asarray(K, dtype=float)
    return h[..., :2] / h[..., 2:]


def _n2i_no_pp(points_norm, K):
    K = np.array(K, dtype=float)
    K[:2, 2] = 0.0
    return _ref_norm2image(points_norm, K)


def _n2i_homogeneous(points_norm, K):
    p = np.asarray(points_norm, dtype=float)
    return np.concatenate([p, np.ones_like(p[..., :1])], axis=-1) @ np.asarray(K, dtype=float).T


def _n2i_swapped_f(points_norm, K):
    K = np.array(K, dtype=float)
    K[0, 0], K[1, 1] = K[1, 1], K[0, 0]
    return _ref_norm2image(points_norm, K)


_NORM2IMAGE = Question(
    name="02.norm2image",
    function="norm2image",
    points=2,
    params=("points_norm", "K"),
    reference=_ref_norm2image,
    visible=_norm2image_visible,
    hidden=_norm2image_hidden,
    mistakes=(
        Mistake("you ignored the skew K[0, 1]: u = f_u x + K[0, 1] y + c_u", _n2i_no_skew),
        Mistake("you multiplied the rows by K instead of K^T: for points as rows, [u v 1] = [x y 1] K^T", _n2i_transposed),
        Mistake("you multiplied the rows by K instead of K^T (and divided by the third coordinate): for points as "
                "rows, [u v 1] = [x y 1] K^T", _n2i_transposed_divided),
        Mistake("add the principal point: u = f_u x + c_u, v = f_v y + c_v (E5)", _n2i_no_pp),
        Mistake("return (u, v) only, shape (..., N, 2): drop the homogeneous 1", _n2i_homogeneous),
        Mistake("f_u = K[0, 0] scales x and f_v = K[1, 1] scales y: yours are swapped", _n2i_swapped_f),
    ),
)


# --- 06.distort_slides --------------------------------------------------------------


def _ref_distort_slides(points_norm, dist_slides):
    cl = _camlib()
    return cl.distort(points_norm, cl.dist_slides2opencv(dist_slides))


def _random_dist(rng):
    return np.array([
        rng.uniform(-0.3, 0.3), rng.uniform(-0.1, 0.1), rng.uniform(-0.02, 0.02),
        rng.uniform(-0.01, 0.01), rng.uniform(-0.01, 0.01),
    ])


def _distort_visible(rng):
    return [
        Case("radial only, K1 = -0.2", (np.array([[0.5, 0.0], [0.1, -0.3]]), np.array([-0.2, 0.0, 0.0, 0.0, 0.0]))),
        Case("tangential only, P1 = 0.01, P2 = 0.03", (np.array([[0.3, 0.2], [-0.1, 0.4]]),
                                                         np.array([0.0, 0.0, 0.0, 0.01, 0.03]))),
        Case("all five terms, random points", (rng.uniform(-0.6, 0.6, size=(6, 2)), _random_dist(rng))),
        Case("a batch of 2 x 3 points, shape (2, 3, 2)", (rng.uniform(-0.6, 0.6, size=(2, 3, 2)), _random_dist(rng))),
        Case("bad input: 4 coefficients", (np.array([[0.1, 0.2]]), np.array([0.1, 0.01, 0.0, 0.0])), raises=True),
    ]


def _distort_hidden(rng):
    return [
        Case("the centre (0, 0) does not move", (np.zeros((1, 2)), _random_dist(rng))),
        Case("K3 alone, far from the centre", (np.array([[0.9, -0.8], [1.2, 0.3]]), np.array([0.0, 0.0, 0.05, 0.0, 0.0]))),
        Case("random points, shape (3, 4, 2)", (rng.uniform(-0.8, 0.8, size=(3, 4, 2)), _random_dist(rng))),
        Case("a strong barrel lens", (rng.uniform(-0.7, 0.7, size=(8, 2)), np.array([-0.35, 0.12, -0.02, 0.001, -0.002]))),
        Case("bad input: 3D points, shape (3, 3)", (rng.uniform(size=(3, 3)), _random_dist(rng)), raises=True),
        Case("bad input: 8 coefficients (OpenCV's rational model)", (np.array([[0.1, 0.2]]), np.zeros(8)), raises=True),
    ]


def _brown5(points_norm, k1, k2, k3, p1, p2, power=2):
    p = np.asarray(points_norm, dtype=float)
    x, y = p[..., 0], p[..., 1]
    r2 = (x * x + y * y) if power == 2 else np.sqrt(x * x + y * y)
    radial = 1 + k1 * r2 + k2 * r2**2 + k3 * r2**3
    rr = x * x + y * y
    xd = x * radial + 2 * p1 * x * y + p2 * (rr + 2 * x * x)
    yd = y * radial + p1 * (rr + 2 * y * y) + 2 * p2 * x * y
    return np.stack([xd, yd], axis=-1)


def _dist_opencv_order(points_norm, d):
    k1, k2, p1, p2, k3 = np.asarray(d, dtype=float)
    return _brown5(points_norm, k1, k2, k3, p1, p2)


def _dist_swapped_p(points_norm, d):
    k1, k2, k3, p1, p2 = np.asarray(d, dtype=float)
    return _brown5(points_norm, k1, k2, k3, p2, p1)


def _dist_radial_only(points_norm, d):
    k1, k2, k3, _, _ = np.asarray(d, dtype=float)
    return _brown5(points_norm, k1, k2, k3, 0.0, 0.0)


def _dist_r_not_r2(points_norm, d):
    k1, k2, k3, p1, p2 = np.asarray(d, dtype=float)
    return _brown5(points_norm, k1, k2, k3, p1, p2, power=1)


_DISTORT = Question(
    name="06.distort_slides",
    function="distort_slides",
    points=3,
    params=("points_norm", "dist_slides"),
    reference=_ref_distort_slides,
    visible=_distort_visible,
    hidden=_distort_hidden,
    mistakes=(
        Mistake("P1 and P2 are swapped: x_d gets 2 P1 x y + P2 (r^2 + 2 x^2), y_d gets P1 (r^2 + 2 y^2) + 2 P2 x y (E14)",
                _dist_swapped_p),
        Mistake("you read the coefficients in OpenCV's order (k1, k2, p1, p2, k3); the slides' order is "
                "[K1 K2 K3 P1 P2] (E15)", _dist_opencv_order),
        Mistake("the tangential terms are missing: add 2 P1 x y + P2 (r^2 + 2 x^2) to x_d and "
                "P1 (r^2 + 2 y^2) + 2 P2 x y to y_d (E14)", _dist_radial_only),
        Mistake("K1 multiplies r^2, K2 r^4 and K3 r^6, with r^2 = x^2 + y^2; you used r, r^2, r^3", _dist_r_not_r2),
    ),
)


# --- 03.pose_matrix -----------------------------------------------------------------


def _ref_pose_matrix(R, t, scale):
    return _camlib().pose_matrix(R, t, scale)


def _random_rotation(rng, spread=1.0):
    """A rotation matrix by Rodrigues' formula, from a random axis-angle vector (numpy only)."""
    w = rng.normal(scale=spread, size=3)
    theta = float(np.linalg.norm(w))
    k = w / theta
    Kx = np.array([[0.0, -k[2], k[1]], [k[2], 0.0, -k[0]], [-k[1], k[0], 0.0]])
    return np.eye(3) + math.sin(theta) * Kx + (1.0 - math.cos(theta)) * (Kx @ Kx)


def _random_scale(rng):
    return rng.uniform(0.5, 3.0, size=3)


def _pose_visible(rng):
    return [
        Case("no rotation, a uniform scale 2, the world origin 5 m ahead",
             (np.eye(3), np.array([0.0, 0.0, 5.0]), np.array([2.0, 2.0, 2.0]))),
        Case("a random rotation, no scale (a rigid pose)",
             (_random_rotation(rng), rng.normal(size=3), np.ones(3))),
        Case("a random rotation and a different scale on each axis",
             (_random_rotation(rng), rng.normal(size=3), _random_scale(rng))),
        Case("bad input: a scale of 0", (np.eye(3), np.zeros(3), np.array([1.0, 0.0, 1.0])), raises=True),
    ]


def _pose_hidden(rng):
    return [
        Case("a random pose with a scale", (_random_rotation(rng), rng.normal(size=3) * 3, _random_scale(rng))),
        Case("another random pose with a scale", (_random_rotation(rng), rng.normal(size=3), _random_scale(rng))),
        Case("t as a column, shape (3, 1), as OpenCV's tvec",
             (_random_rotation(rng), rng.normal(size=(3, 1)), _random_scale(rng))),
        Case("bad input: R is not a rotation (2 R)", (2.0 * _random_rotation(rng), np.zeros(3), np.ones(3)),
             raises=True),
        Case("bad input: R of shape (3, 4)", (np.hstack([np.eye(3), np.zeros((3, 1))]), np.zeros(3), np.ones(3)),
             raises=True),
        Case("bad input: t with two numbers", (np.eye(3), np.array([1.0, 2.0]), np.ones(3)), raises=True),
        Case("bad input: a negative scale", (np.eye(3), np.zeros(3), np.array([1.0, -2.0, 1.0])), raises=True),
        Case("bad input: a scale with two numbers", (np.eye(3), np.zeros(3), np.array([1.0, 2.0])), raises=True),
    ]


def _pose_parts(R, t, scale):
    return (np.asarray(R, dtype=float), np.asarray(t, dtype=float).reshape(3),
            np.asarray(scale, dtype=float).reshape(3))


def _pose_of(block, t):
    M = np.eye(4)
    M[:3, :3] = block
    M[:3, 3] = t
    return M


def _pose_r_s(R, t, scale):
    R, t, s = _pose_parts(R, t, scale)
    return _pose_of(R @ np.diag(s), t)


def _pose_scaled_t(R, t, scale):
    R, t, s = _pose_parts(R, t, scale)
    return _pose_of(np.diag(s) @ R, s * t)


def _pose_no_scale(R, t, scale):
    R, t, s = _pose_parts(R, t, scale)
    return _pose_of(R, t)


def _pose_transposed(R, t, scale):
    return _ref_pose_matrix(R, t, scale).T


def _pose_r_transposed(R, t, scale):
    R, t, s = _pose_parts(R, t, scale)
    return _pose_of(np.diag(s) @ R.T, t)


_POSE_MATRIX = Question(
    name="03.pose_matrix",
    function="pose_matrix",
    points=2,
    params=("R", "t", "scale"),
    reference=_ref_pose_matrix,
    visible=_pose_visible,
    hidden=_pose_hidden,
    mistakes=(
        Mistake("your 3x3 block is R diag(s): that scales the columns of R (the world's axes) and means R first "
                "scaled, T R S. In T S R the scale acts after the rotation, on the camera's axes: the block is "
                "diag(s) R, row i of R times s_i (E9)", _pose_r_s),
        Mistake("the translation is not scaled: T S R applies T last, so the last column is (t_x, t_y, t_z), "
                "not (s_x t_x, s_y t_y, s_z t_z) (that would be S T R) (E9)", _pose_scaled_t),
        Mistake("apply the scale: the 3x3 block is diag(s) R, row i of R times s_i (E9)", _pose_no_scale),
        Mistake("your matrix is transposed: t goes in the last column and the last row is [0, 0, 0, 1]",
                _pose_transposed),
        Mistake("use R, not R^T: R takes world coordinates to camera coordinates, block diag(s) R (E9)",
                _pose_r_transposed),
    ),
)


# --- 03.world2cam ------------------------------------------------------------------------


def _ref_world2cam(points_world, R, t):
    return _camlib().world2cam(points_world, R, t)


def _points_world(rng, shape, spread=2.0):
    return rng.uniform(-spread, spread, size=tuple(shape) + (3,))


def _w2c_visible(rng):
    quarter = np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])  # 90 degrees about z
    return [
        Case("one point, R a quarter turn about z, t = (0, 0, 5)",
             (np.array([[1.0, 0.0, 0.0]]), quarter, np.array([0.0, 0.0, 5.0]))),
        Case("five random points, a random pose",
             (_points_world(rng, (5,)), _random_rotation(rng), rng.normal(size=3))),
        Case("a batch of 2 x 4 points, shape (2, 4, 3)",
             (_points_world(rng, (2, 4)), _random_rotation(rng), rng.normal(size=3))),
        Case("bad input: one point written as a vector, shape (3,)",
             (np.array([1.0, 2.0, 3.0]), np.eye(3), np.zeros(3)), raises=True),
    ]


def _w2c_hidden(rng):
    return [
        Case("the world origin goes to t", (np.zeros((1, 3)), _random_rotation(rng), rng.normal(size=3))),
        Case("random points, shape (3, 2, 6, 3)",
             (_points_world(rng, (3, 2, 6)), _random_rotation(rng), rng.normal(size=3) * 4)),
        Case("seven points, t as a column (3, 1)", (_points_world(rng, (7,)), _random_rotation(rng),
                                                     rng.normal(size=(3, 1)))),
        Case("far points (kilometres)", (_points_world(rng, (4,), 2000.0), _random_rotation(rng), rng.normal(size=3))),
        Case("bad input: points as columns, shape (3, 5)", (_points_world(rng, (5,)).T, np.eye(3), np.zeros(3)),
             raises=True),
        Case("bad input: 2D points, shape (4, 2)", (rng.uniform(size=(4, 2)), np.eye(3), np.zeros(3)), raises=True),
        Case("bad input: R is not a rotation", (_points_world(rng, (3,)), rng.normal(size=(3, 3)), np.zeros(3)),
             raises=True),
        Case("bad input: t with four numbers", (_points_world(rng, (3,)), np.eye(3), np.zeros(4)), raises=True),
    ]


def _w2c_parts(points_world, R, t):
    return (np.asarray(points_world, dtype=float), np.asarray(R, dtype=float),
            np.asarray(t, dtype=float).reshape(3))


def _w2c_no_transpose(points_world, R, t):
    p, R, t = _w2c_parts(points_world, R, t)
    return p @ R + t


def _w2c_no_t(points_world, R, t):
    p, R, t = _w2c_parts(points_world, R, t)
    return p @ R.T


def _w2c_columns(points_world, R, t):
    p, R, t = _w2c_parts(points_world, R, t)
    if p.ndim != 2:
        raise ValueError("only for (N, 3)")
    return R @ p.T + t[:, None]


def _w2c_inverse(points_world, R, t):
    p, R, t = _w2c_parts(points_world, R, t)
    return (p - t) @ R


def _w2c_minus_t(points_world, R, t):
    p, R, t = _w2c_parts(points_world, R, t)
    return p @ R.T - t


_WORLD2CAM = Question(
    name="03.world2cam",
    function="world2cam",
    points=2,
    params=("points_world", "R", "t"),
    reference=_ref_world2cam,
    visible=_w2c_visible,
    hidden=_w2c_hidden,
    mistakes=(
        Mistake("points are rows: X_cam = R X_world + t becomes x_cam = x_world R^T + t on rows, "
                "p @ R.T + t; you computed p @ R + t", _w2c_no_transpose),
        Mistake("add the translation: X_cam = R X_world + t (E9 with s = 1)", _w2c_no_t),
        Mistake("return the points as rows, shape (..., N, 3), like the input: you returned columns "
                "(R @ p.T + t), shape (3, N); p @ R.T + t gives rows", _w2c_columns),
        Mistake("that is the inverse, camera to world, R^T (X - t): world to camera is X_cam = R X_world + t",
                _w2c_inverse),
        Mistake("X_cam = R X_world + t: add t, do not subtract it", _w2c_minus_t),
    ),
)


# --- 04.collinearity ---------------------------------------------------------------------


def _ref_collinearity(points_world, f_x, f_y, c_x, c_y, R, t):
    return _camlib().collinearity(points_world, f_x, f_y, c_x, c_y, R, t)


def _random_view(rng):
    """Intrinsics (pixels) and a rigid pose that sees the points of _points_world(spread=1) in front."""
    f_x = float(rng.uniform(400, 2000))
    f_y = f_x * float(rng.uniform(0.95, 1.05))
    c_x, c_y = float(rng.uniform(250, 700)), float(rng.uniform(200, 500))
    R = _random_rotation(rng)
    t = np.array([rng.uniform(-0.5, 0.5), rng.uniform(-0.5, 0.5), rng.uniform(4.0, 8.0)])
    return f_x, f_y, c_x, c_y, R, t


def _coll_visible(rng):
    quarter = np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])
    return [
        Case("one point, no rotation, the camera 2 m from the world origin",
             (np.array([[0.1, -0.05, 0.0]]), 800.0, 800.0, 320.0, 240.0, np.eye(3), np.array([0.0, 0.0, 2.0]))),
        Case("three points, a quarter turn about z, f_x != f_y",
             (np.array([[0.2, 0.1, 0.5], [-0.3, 0.4, 1.0], [0.0, 0.0, 0.0]]), 820.0, 790.0, 331.5, 245.25,
              quarter, np.array([0.1, -0.2, 3.0]))),
        Case("six random points, a random camera", (_points_world(rng, (6,), 1.0), *_random_view(rng))),
        Case("a batch of 2 x 3 points, shape (2, 3, 3)", (_points_world(rng, (2, 3), 1.0), *_random_view(rng))),
        Case("bad input: f_x = 0", (np.array([[0.1, 0.2, 0.3]]), 0.0, 800.0, 320.0, 240.0, np.eye(3),
                                    np.array([0.0, 0.0, 2.0])), raises=True),
    ]


def _coll_hidden(rng):
    behind = np.array([[0.1, 0.2, 0.0], [0.0, 0.0, -5.0], [0.3, -0.1, 1.0]])
    return [
        Case("random points, shape (2, 2, 5, 3)", (_points_world(rng, (2, 2, 5), 1.0), *_random_view(rng))),
        Case("ten random points, another random camera", (_points_world(rng, (10,), 1.0), *_random_view(rng))),
        Case("t as a column, shape (3, 1)", (_points_world(rng, (4,), 1.0), *_random_view(rng)[:5],
                                             np.array([[0.2], [-0.1], [5.0]]))),
        Case("a point behind the camera (depth r_31 x + r_32 y + r_33 z + t_z < 0) gives a row of NaN",
             (behind, 700.0, 700.0, 320.0, 240.0, np.eye(3), np.array([0.0, 0.0, 2.0]))),
        Case("bad input: f_y < 0", (np.array([[0.1, 0.2, 0.3]]), 800.0, -800.0, 320.0, 240.0, np.eye(3),
                                    np.array([0.0, 0.0, 2.0])), raises=True),
        Case("bad input: 2D points, shape (3, 2)", (rng.uniform(size=(3, 2)), 800.0, 800.0, 320.0, 240.0, np.eye(3),
                                                   np.array([0.0, 0.0, 2.0])), raises=True),
        Case("bad input: R is not a rotation", (np.array([[0.1, 0.2, 0.3]]), 800.0, 800.0, 320.0, 240.0,
                                                np.diag([1.0, 2.0, 1.0]), np.array([0.0, 0.0, 2.0])), raises=True),
        Case("bad input: t with two numbers", (np.array([[0.1, 0.2, 0.3]]), 800.0, 800.0, 320.0, 240.0, np.eye(3),
                                               np.array([0.0, 2.0])), raises=True),
    ]


def _e12(points_world, f_x, f_y, c_x, c_y, R, t, *, rows=(0, 1, 2), transpose=False, principal=(True, True),
         swap_f=False, swap_c=False, t_in_den=True):
    """E12 with one classic mistake switched on (for the hints); NaN where the denominator is <= 0."""
    p = np.asarray(points_world, dtype=float)
    R = np.asarray(R, dtype=float)
    R = R.T if transpose else R
    t = np.asarray(t, dtype=float).reshape(3)
    if swap_f:
        f_x, f_y = f_y, f_x
    if swap_c:
        c_x, c_y = c_y, c_x
    c_x, c_y = (c if keep else 0.0 for c, keep in zip((c_x, c_y), principal))
    lin = p @ R.T + t
    i_u, i_v, i_d = rows
    den = lin[..., i_d] if t_in_den else lin[..., i_d] - t[i_d]
    out = np.stack([f_x * lin[..., i_u] / den + c_x, f_y * lin[..., i_v] / den + c_y], axis=-1)
    out[den <= 0] = np.nan
    return out


_COLL_PP = "add the principal point: u = f_x (...) / (...) + c_x, v = f_y (...) / (...) + c_y (E12)"
_COLL_HINT = "E12: u = f_x (r_11 x + r_12 y + r_13 z + t_x) / (r_31 x + r_32 y + r_33 z + t_z) + c_x"

_COLLINEARITY = Question(
    name="04.collinearity",
    function="collinearity",
    points=3,
    params=("points_world", "f_x", "f_y", "c_x", "c_y", "R", "t"),
    reference=_ref_collinearity,
    visible=_coll_visible,
    hidden=_coll_hidden,
    mistakes=(
        Mistake("rows 2 and 3 of R are swapped in v: its numerator is r_21 x + r_22 y + r_23 z + t_y and its "
                "denominator, the same as u's, the depth r_31 x + r_32 y + r_33 z + t_z (E12)",
                lambda *a: _e12(*a, rows=(0, 2, 1))),
        Mistake("divide by the third row, the depth r_31 x + r_32 y + r_33 z + t_z, in both u and v; " + _COLL_HINT,
                lambda *a: _e12(*a, rows=(0, 1, 0))),
        Mistake("you divided by the second row: the denominator is the depth r_31 x + r_32 y + r_33 z + t_z (E12)",
                lambda *a: _e12(*a, rows=(0, 1, 1))),
        Mistake(_COLL_PP, lambda *a: _e12(*a, principal=(False, False))),
        Mistake(_COLL_PP + ": you forgot c_x", lambda *a: _e12(*a, principal=(False, True))),
        Mistake(_COLL_PP + ": you forgot c_y", lambda *a: _e12(*a, principal=(True, False))),
        Mistake("c_x goes with u and c_y with v: yours are swapped (E12)", lambda *a: _e12(*a, swap_c=True)),
        Mistake("f_x scales u and f_y scales v: yours are swapped (E12)", lambda *a: _e12(*a, swap_f=True)),
        Mistake("r_ij is row i, column j of R: you used its columns (R^T); " + _COLL_HINT,
                lambda *a: _e12(*a, transpose=True)),
        Mistake("the denominator includes t_z: r_31 x + r_32 y + r_33 z + t_z (E12)",
                lambda *a: _e12(*a, t_in_den=False)),
    ),
    nan_hint="a point whose depth r_31 x + r_32 y + r_33 z + t_z is <= 0 (on or behind the camera) has no "
             "pixel: give its whole row as NaN",
)


# --- 05.homography_dlt --------------------------------------------------------------------

#: On exact points, H and camlib's, both taken to Hartley's normalised coordinates and scaled to unit norm,
#: may differ by this much (Frobenius norm): an unnormalised DLT, an eigenvector of A^T A or OpenCV's refined
#: fit all stay below 1e-6 on the cases; a wrong homography is off by 0.1 or more.
HOMOGRAPHY_TOL = 1e-5
#: On noisy points, the RMS reprojection error may exceed camlib's by this fraction.
HOMOGRAPHY_ERROR_RTOL = 0.01


def _ref_homography_dlt(points_src, points_dst):
    from camlib.calibration.homography import homography_dlt

    return homography_dlt(points_src, points_dst)


def _apply_h(H, points):
    """(N, 2) points through a 3x3 homography (numpy only)."""
    p = np.asarray(points, dtype=float)
    h = p @ H[:, :2].T + H[:, 2]
    with np.errstate(all="ignore"):
        return h[..., :2] / h[..., 2:]


def _rms_error(H, src, dst) -> float:
    with np.errstate(all="ignore"):
        d = _apply_h(H, src) - dst
        value = float(np.sqrt(np.mean(np.sum(d * d, axis=-1))))
    return value if math.isfinite(value) else math.inf


def _board_view(rng, n, *, noise=0.0, minimal=False):
    """``n`` points of a board (metres) and their pixels through a random camera, plus Gaussian noise (px)."""
    f = float(rng.uniform(600, 1600))
    K = np.array([[f, 0.0, rng.uniform(280, 680)], [0.0, f * rng.uniform(0.97, 1.03), rng.uniform(200, 480)],
                  [0.0, 0.0, 1.0]])
    R = _random_rotation(rng, spread=0.4)
    t = np.array([rng.uniform(-0.05, 0.05), rng.uniform(-0.05, 0.05), rng.uniform(0.5, 1.2)])
    H = K @ np.column_stack([R[:, 0], R[:, 1], t])
    src = rng.uniform(-0.15, 0.15, size=(n, 2))
    if minimal:  # four points, no three on a line: the corners of a jittered square
        src = np.array([[-0.1, -0.1], [0.1, -0.1], [0.1, 0.1], [-0.1, 0.1]]) + rng.uniform(-0.02, 0.02, size=(4, 2))
    dst = _apply_h(H, src) + rng.normal(scale=noise, size=(len(src), 2)) if noise else _apply_h(H, src)
    return src, dst


def _image_pair(rng, n, *, noise=0.0):
    """``n`` pixels of one image and where a random homography (near the identity) takes them."""
    H = np.eye(3) + np.array([
        [rng.uniform(-0.2, 0.2), rng.uniform(-0.2, 0.2), rng.uniform(-80, 80)],
        [rng.uniform(-0.2, 0.2), rng.uniform(-0.2, 0.2), rng.uniform(-80, 80)],
        [rng.uniform(-3e-4, 3e-4), rng.uniform(-3e-4, 3e-4), 0.0],
    ])
    src = np.column_stack([rng.uniform(0, 640, n), rng.uniform(0, 480, n)])
    dst = _apply_h(H, src)
    if noise:
        dst = dst + rng.normal(scale=noise, size=dst.shape)
    return src, dst


def _hdlt_visible(rng):
    square = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]])
    return [
        Case("four points: the unit square onto a 2 x 3 rectangle at (10, 20)",
             (square, np.array([[10.0, 20.0], [12.0, 20.0], [12.0, 23.0], [10.0, 23.0]]))),
        Case("eight points of a board seen by a camera (no noise)", _board_view(rng, 8)),
        Case("twenty pixels through a random homography (no noise)", _image_pair(rng, 20)),
        Case("bad input: three correspondences", (square[:3], square[:3] * 2.0), raises=True),
    ]


def _hdlt_hidden(rng):
    return [
        Case("four points, a board in perspective (no noise)", _board_view(rng, 4, minimal=True)),
        Case("fifty points of a board (no noise)", _board_view(rng, 50)),
        Case("thirty pixels through a random homography (no noise)", _image_pair(rng, 30)),
        Case("noisy pixels (0.5 px) of a board: the reprojection error is compared with camlib's",
             _board_view(rng, 25, noise=0.5)),
        Case("noisy pixels (1 px), an image-to-image homography: the reprojection error is compared",
             _image_pair(rng, 40, noise=1.0)),
        Case("bad input: 5 source points and 6 image points",
             (rng.uniform(size=(5, 2)), rng.uniform(size=(6, 2))), raises=True),
        Case("bad input: 3D points, shape (6, 3)", (rng.uniform(size=(6, 3)), rng.uniform(size=(6, 3))), raises=True),
        Case("bad input: points as columns, shape (2, 6)", (rng.uniform(size=(2, 6)), rng.uniform(size=(2, 6))),
             raises=True),
    ]


def _hartley(points) -> np.ndarray:
    """Hartley's normalising similarity of (N, 2) points: centroid to 0, mean distance sqrt(2)."""
    p = np.asarray(points, dtype=float)
    c = p.mean(axis=0)
    s = math.sqrt(2.0) / float(np.mean(np.linalg.norm(p - c, axis=1)))
    return np.array([[s, 0.0, -s * c[0]], [0.0, s, -s * c[1]], [0.0, 0.0, 1.0]])


def _conditioned_distance(case: Case, a: np.ndarray, b: np.ndarray) -> float:
    """How far apart two homographies are, seen in the normalised coordinates of the case's points.

    Both become ``T_dst H T_src^-1`` scaled to unit Frobenius norm (same sign);
    there the entries are of order 1 whatever the units of the points.
    """
    src, dst = (np.asarray(x, dtype=float) for x in case.args)
    T_src, T_dst = _hartley(src), _hartley(dst)
    a_n = T_dst @ a @ np.linalg.inv(T_src)
    b_n = T_dst @ b @ np.linalg.inv(T_src)
    a_n, b_n = a_n / np.linalg.norm(a_n), b_n / np.linalg.norm(b_n)
    if float(np.sum(a_n * b_n)) < 0:
        a_n = -a_n
    return float(np.linalg.norm(a_n - b_n))


def _normalised(H: np.ndarray) -> np.ndarray | None:
    if H.shape != (3, 3) or not np.all(np.isfinite(H)) or H[2, 2] == 0:
        return None
    return H / H[2, 2]


def _same_homography(case: Case, a: np.ndarray, b: np.ndarray) -> bool:
    """Two 3x3 matrices that map the case's source points to the same places (up to scale)."""
    a, b = _normalised(np.asarray(a, dtype=float)), _normalised(np.asarray(b, dtype=float))
    if a is None or b is None:
        return False
    src, dst = (np.asarray(x, dtype=float) for x in case.args)
    pa, pb = _apply_h(a, src), _apply_h(b, src)
    if not (np.all(np.isfinite(pa)) and np.all(np.isfinite(pb))):
        return False
    scale = 1.0 + float(np.max(np.abs(dst)))
    return float(np.max(np.abs(pa - pb))) <= 1e-6 * scale


def _resembles_homography(case: Case, got: np.ndarray, wrong) -> bool:
    try:
        return _same_homography(case, got, np.asarray(wrong, dtype=float))
    except (TypeError, ValueError):
        return False


def _judge_homography(case: Case, expected: np.ndarray, got: np.ndarray) -> tuple[bool, str, str]:
    """A homography passes when H[2, 2] = 1 and it fits the points as well as camlib's.

    Noise-free points (camlib's fit is exact): the matrix must equal camlib's,
    within HOMOGRAPHY_TOL in normalised coordinates (:func:`_conditioned_distance`),
    and reproject the points exactly (to 1e-5 of their size).
    Noisy points: any H whose RMS reprojection error is within
    HOMOGRAPHY_ERROR_RTOL of camlib's (or smaller) passes.
    """
    src, dst = (np.asarray(x, dtype=float) for x in case.args)
    if not np.all(np.isfinite(got)):
        return False, "your H holds NaN or infinite values", ""
    scale = 1.0 + float(np.max(np.abs(dst)))
    err_ref, err_got = _rms_error(expected, src, dst), _rms_error(got, src, dst)
    if not math.isclose(float(got[2, 2]), 1.0, rel_tol=0.0, abs_tol=1e-9):
        hint = ""
        rescaled = _normalised(got)
        if rescaled is not None and _judge_homography(case, expected, rescaled)[0]:
            hint = ("divide by H[2, 2]: the SVD gives h up to scale (with norm 1), the question asks for the "
                    "H with H[2, 2] = 1, H / H[2, 2]")
        return False, f"expected H[2, 2] = 1, got H[2, 2] = {_fmt_value(float(got[2, 2]))}", hint
    lines = [f"RMS reprojection error of your H: {err_got:.4g} px; of camlib's: {err_ref:.4g} px"]
    if err_ref <= 1e-8 * scale:  # noise-free: the homography is unique
        distance = _conditioned_distance(case, got, expected)
        if distance <= HOMOGRAPHY_TOL and err_got <= 1e-5 * scale:
            return True, "", ""
        rel = np.abs(got - expected) / np.maximum(np.abs(expected), 1e-300)
        worst = np.unravel_index(int(np.argmax(rel)), (3, 3))
        lines.insert(0, f"the points fit a homography exactly, and yours differs from it by {distance:.3g} (allowed "
                        f"{HOMOGRAPHY_TOL:g}, in normalised coordinates); the worst entry, relatively, "
                        f"H[{worst[0]}, {worst[1]}]: expected {_fmt_value(float(expected[worst]))}, "
                        f"got {_fmt_value(float(got[worst]))}")
        lines.append(f"expected {_show(expected)}")
        lines.append(f"got      {_show(got)}")
        return False, "\n".join(lines), ("on exact points the DLT finds the exact homography: check the two rows "
                                         "of A per point, [x~, 0, -u x~] and [0, x~, -v x~], and H = "
                                         "T_dst^-1 H_n T_src")
    allowed = err_ref * (1.0 + HOMOGRAPHY_ERROR_RTOL) + 1e-9 * scale
    if err_got <= allowed:
        return True, "", ""
    lines[0] += f"; allowed up to {allowed:.4g} px (noisy points: any H that fits them as well passes)"
    return False, "\n".join(lines), ("normalise the points first (Hartley: centroid at 0, mean distance sqrt(2)) "
                                     "and undo it after, H = T_dst^-1 H_n T_src")


def _dlt_variant(points_src, points_dst, *, normalise=True, undo=True, pick="last"):
    """A DLT written here (numpy only) with one classic mistake switched on, for the hints."""
    src, dst = np.asarray(points_src, dtype=float), np.asarray(points_dst, dtype=float)
    if src.ndim != 2 or src.shape != dst.shape or src.shape[-1] != 2 or len(src) < 4:
        raise ValueError("not a valid case for this mistake")

    Ts, Td = (_hartley(src), _hartley(dst)) if normalise else (np.eye(3), np.eye(3))
    s, d = src @ Ts[:2, :2].T + Ts[:2, 2], dst @ Td[:2, :2].T + Td[:2, 2]
    X = np.column_stack([s, np.ones(len(s))])
    A = np.zeros((2 * len(s), 9))
    A[0::2, 0:3], A[0::2, 6:] = X, -d[:, :1] * X
    A[1::2, 3:6], A[1::2, 6:] = X, -d[:, 1:] * X
    _, _, Vt = np.linalg.svd(A)
    h = {"last": Vt[-1], "first": Vt[0], "column": Vt[:, -1]}[pick]
    H = h.reshape(3, 3)
    if undo:
        H = np.linalg.inv(Td) @ H @ Ts
    return H / H[2, 2]


def _hdlt_swapped(points_src, points_dst):
    return _ref_homography_dlt(points_dst, points_src)


def _hdlt_transposed(points_src, points_dst):
    H = _ref_homography_dlt(points_src, points_dst).T
    return H / H[2, 2]


def _hdlt_signs(points_src, points_dst):
    return _ref_homography_dlt(points_src, -np.asarray(points_dst, dtype=float))


_HOMOGRAPHY_DLT = Question(
    name="05.homography_dlt",
    function="homography_dlt",
    points=3,
    params=("points_src", "points_dst"),
    reference=_ref_homography_dlt,
    visible=_hdlt_visible,
    hidden=_hdlt_hidden,
    mistakes=(
        Mistake("your H maps points_dst to points_src: the rows of A use (u, v) from points_dst and x~ = (x, y, 1) "
                "from points_src, [x~, 0, -u x~] and [0, x~, -v x~], so that H [x y 1]^T ~ [u v 1]^T",
                _hdlt_swapped),
        Mistake("h holds H row by row: H = h.reshape(3, 3), not its transpose", _hdlt_transposed),
        Mistake("mind the signs of the rows of A: [x~, 0, -u x~] and [0, x~, -v x~] (your H maps the points to "
                "(-u, -v))", _hdlt_signs),
        Mistake("np.linalg.svd returns V^T: the null vector is its last row, Vt[-1], not its last column "
                "Vt[:, -1]", lambda s, d: _dlt_variant(s, d, pick="column")),
        Mistake("h is the right singular vector of the smallest singular value: numpy sorts them in decreasing "
                "order, so take Vt[-1], not Vt[0]", lambda s, d: _dlt_variant(s, d, pick="first")),
        Mistake("undo the normalisation: the DLT on normalised points gives H_n, and H = T_dst^-1 H_n T_src",
                lambda s, d: _dlt_variant(s, d, undo=False)),
    ),
    judge=_judge_homography,
    resembles=_resembles_homography,
)


#: Every question, by name.
QUESTIONS: dict[str, Question] = {
    q.name: q
    for q in (_CAM2PLANE, _PERSPECTIVE_MATRIX, _INTRINSICS, _NORM2IMAGE, _POSE_MATRIX, _WORLD2CAM,
              _COLLINEARITY, _HOMOGRAPHY_DLT, _DISTORT)
}

#: Every exercise notebook, by number, numbered like the book's chapters.
EXERCISES: dict[str, Exercise] = {
    e.number: e
    for e in (
        Exercise("01", "01_perspective_projection", "Perspective projection",
                 ("01.cam2plane", "01.perspective_matrix")),
        Exercise("02", "02_sensor_and_image", "The sensor and the image",
                 ("02.intrinsics_from_physical", "02.norm2image")),
        Exercise("03", "03_terrain_and_pose", "The terrain frame and the pose",
                 ("03.pose_matrix", "03.world2cam")),
        Exercise("04", "04_collinearity", "The collinearity equations", ("04.collinearity",)),
        Exercise("05", "05_calibration", "Calibration: the homography of a plane", ("05.homography_dlt",)),
        Exercise("06", "06_distortion", "Lens distortion", ("06.distort_slides",)),
    )
}


# ---------------------------------------------------------------------------
# Entry points
# ---------------------------------------------------------------------------


def get_question(name: str) -> Question:
    """The question called ``name``; a ValueError lists the known names otherwise.

    >>> get_question("01.cam2plane").points
    2
    >>> get_question("01.cam2norm")
    Traceback (most recent call last):
    ...
    ValueError: question: received '01.cam2norm', expected one of '01.cam2plane', '01.perspective_matrix', '02.intrinsics_from_physical', '02.norm2image', '03.pose_matrix', '03.world2cam', '04.collinearity', '05.homography_dlt', '06.distort_slides'
    """
    try:
        return QUESTIONS[name]
    except (KeyError, TypeError):
        known = ", ".join(repr(k) for k in QUESTIONS)
        raise ValueError(f"question: received {name!r}, expected one of {known}") from None


def cases_for(name: str, *, hidden: bool = False, seed: int = HIDDEN_SEED) -> list[Case]:
    """The cases of a question: the visible ones, then (``hidden=True``) the hidden ones.

    >>> len(cases_for("01.perspective_matrix")), len(cases_for("01.perspective_matrix", hidden=True))
    (3, 7)
    """
    q = get_question(name)
    cases = list(q.visible(_rng(VISIBLE_SEED, name, "visible")))
    if hidden:
        cases += list(q.hidden(_rng(seed, name, "hidden")))
    return cases


def score_outcomes(name: str, cases: list[Case], outcomes: list[Outcome | None], *, reason: str = "") -> Result:
    """Score the outcomes of a question's cases (``None``: the case was not run)."""
    q = get_question(name)
    results = []
    for i, (case, outcome) in enumerate(zip(cases, outcomes), start=1):
        inputs = describe_inputs(q.params, case)
        if outcome is None:
            results.append(CaseResult(i, case.label, inputs, False, reason or "not run", bad_input=case.raises))
            continue
        passed, message, hint = compare(q, case, outcome)
        results.append(CaseResult(i, case.label, inputs, passed, message, hint, bad_input=case.raises))
    return Result(name, float(q.points), results, reason=reason)


def evaluate(name: str, func: Callable, *, hidden: bool = False, seed: int = HIDDEN_SEED) -> Result:
    """Run a question's cases on ``func`` in this process and score them."""
    q = get_question(name)
    cases = cases_for(name, hidden=hidden, seed=seed)
    if not callable(func):
        return score_outcomes(
            name, cases, [None] * len(cases),
            reason=f"{q.function}: received {type(func).__name__}, expected the function you wrote",
        )
    return score_outcomes(name, cases, [call_outcome(func, c) for c in cases])


def check(name: str, func: Callable, *, hidden: bool = False) -> None:
    """The check cell of a question: try ``func`` and print the feedback.

    Parameters
    ----------
    name : str
        The question, e.g. ``"01.cam2plane"``.
    func : callable
        The function written in the notebook.
    hidden : bool
        Also run the hidden cases, as the grader does (used in the solution
        notebooks, whose hidden-test cells the students do not receive).

    Examples
    --------
    >>> import camlib
    >>> check("01.perspective_matrix", camlib.perspective_matrix)
    01.perspective_matrix: 3/3 visible cases passed, 1/1 points
      points: 1 x 3/3 answers right
      ok    1. f = 1
      ok    2. f = 0.5
      ok    3. f = 0.035
    All visible cases pass. Grading adds hidden cases: other inputs and bad input.
    Scoring: the right answers earn 80 % of the points; rejecting bad input earns the other 20 %, only as far as the answers are right.
    """
    result = evaluate(name, func, hidden=hidden)
    which = "visible and hidden" if hidden else "visible"
    text = result.report(which=which)
    if result.passed == len(result.cases):
        if hidden:
            text += "All visible and hidden cases pass.\n"
        else:
            text += "All visible cases pass. Grading adds hidden cases: other inputs and bad input.\n"
    text += SCORING_RULE + "\n"
    print(text, end="")
