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
a ``ValueError`` when the reference does. A question scores its points times
the fraction of its cases that pass. When a wrong answer matches a classic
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
    returned; ``problem`` explains a value that is not an array of numbers.
    """

    value: np.ndarray | None = None
    returned: str = ""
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
        if not self.cases:
            return 0.0
        return round(self.points * self.passed / len(self.cases), 2)

    def report(self, *, show_passed: bool = True, which: str = "") -> str:
        """The feedback as text, one line per case, details under failures."""
        out = io.StringIO()
        which = f"{which} " if which else ""
        out.write(
            f"{self.question}: {self.passed}/{len(self.cases)} {which}cases passed, "
            f"{_fmt_points(self.score)}/{_fmt_points(self.points)} points\n"
        )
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
    try:
        arr = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        return Outcome(returned=returned, problem=f"it returned a {returned}, not an array of numbers ({exc})")
    return Outcome(value=arr, returned=returned)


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
        except Exception:
            continue
        if _matches(got, wrong):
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
        return False, f"it raised {name}: {msg}", ""
    if outcome.value is None:
        return False, outcome.problem, ""
    got = outcome.value
    hint = _diagnose(question, case, got)
    if got.shape != expected.shape:
        return False, f"expected an array of shape {expected.shape}, got shape {got.shape}", hint
    close = _close(got, expected)
    if np.all(close):
        return True, "", ""
    bad = np.argwhere(~close)
    nan_missing = np.isnan(expected) & ~np.isnan(got)
    if np.any(nan_missing) and not hint:
        hint = question.nan_hint
    with np.errstate(all="ignore"):
        diff = np.abs(np.where(np.isnan(got) | np.isnan(expected), np.inf, got - expected))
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


#: Every question, by name.
QUESTIONS: dict[str, Question] = {
    q.name: q for q in (_CAM2PLANE, _PERSPECTIVE_MATRIX, _INTRINSICS, _NORM2IMAGE, _DISTORT)
}

#: Every exercise notebook, by number, numbered like the book's chapters.
EXERCISES: dict[str, Exercise] = {
    e.number: e
    for e in (
        Exercise("01", "01_perspective_projection", "Perspective projection",
                 ("01.cam2plane", "01.perspective_matrix")),
        Exercise("02", "02_sensor_and_image", "The sensor and the image",
                 ("02.intrinsics_from_physical", "02.norm2image")),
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
    ValueError: question: received '01.cam2norm', expected one of '01.cam2plane', '01.perspective_matrix', '02.intrinsics_from_physical', '02.norm2image', '06.distort_slides'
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
            results.append(CaseResult(i, case.label, inputs, False, reason or "not run"))
            continue
        passed, message, hint = compare(q, case, outcome)
        results.append(CaseResult(i, case.label, inputs, passed, message, hint))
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
      ok    1. f = 1
      ok    2. f = 0.5
      ok    3. f = 0.035
    All visible cases pass. Grading adds hidden cases: other inputs and bad input.
    """
    result = evaluate(name, func, hidden=hidden)
    which = "visible and hidden" if hidden else "visible"
    text = result.report(which=which)
    if result.passed == len(result.cases):
        if hidden:
            text += "All visible and hidden cases pass.\n"
        else:
            text += "All visible cases pass. Grading adds hidden cases: other inputs and bad input.\n"
    print(text, end="")
