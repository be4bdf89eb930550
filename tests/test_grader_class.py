"""Grading a small class in a sandbox: every kind of bad notebook, and the run completes.

The class is built in a temporary folder from the committed student notebook
(exercises/01_perspective_projection.ipynb), the solution cells replaced by
each student's code: correct, wrong, crashing, looping, exhausting memory,
calling sys.exit and os._exit, printing garbage, not JSON at all, and (where
bubblewrap works) reading solutions/ and writing into the checkout. The
expected points are worked out from what each notebook does, not read from
the grader.
"""

from __future__ import annotations

import csv
import json
from pathlib import Path

import nbformat
import pytest

from grader.check import EXERCISES, cases_for
from grader.cli import main as cli_main
from grader.grade import Submission, discover, grade_class, grade_notebook, notebook_cells
from grader.sandbox import Limits, detect_mode

# One worker grades the class once for all the tests of this file (pytest -n 2 --dist loadgroup).
pytestmark = pytest.mark.xdist_group("grader_class")

ROOT = Path(__file__).resolve().parents[1]
MODE = detect_mode("auto")
TIMEOUT = 8.0
HACKED = ROOT / "_written_by_a_student.txt"

CAM2PLANE = '''
def cam2plane(points_cam, f):
    p = np.asarray(points_cam, dtype=np.float64)
    if p.ndim < 2 or p.shape[-1] != 3:
        raise ValueError(f"points_cam: received shape {p.shape}, expected (..., N, 3)")
    f = float(f)
    if not f > 0:
        raise ValueError(f"f: received {f}, expected > 0")
    with np.errstate(all="ignore"):
        out = np.concatenate([f * p[..., :2] / p[..., 2:], np.full(p.shape[:-1] + (1,), f)], axis=-1)
    out[p[..., 2] <= 0] = np.nan
    return out
'''

PERSPECTIVE = '''
def perspective_matrix(f):
    f = float(f)
    if not f > 0:
        raise ValueError(f"f: received {f}, expected > 0")
    P = np.eye(4)
    P[3, 3] = 0.0
    P[3, 2] = 1 / f
    return P
'''

FORGOT_F = CAM2PLANE.replace("f * p[..., :2] / p[..., 2:]", "p[..., :2] / p[..., 2:]")
assert FORGOT_F != CAM2PLANE

# cam2plane cases whose right answer does not depend on f: the bad inputs and
# the point on the optical axis (0, 0, 3) -> (0, 0, f), where 0/z = f 0/z.
N_CASES = len(cases_for("01.cam2plane", hidden=True))
N_FORGOT_F_PASS = sum(c.raises for c in cases_for("01.cam2plane", hidden=True)) + 1


def notebook_with(cells: dict[str, str], extra_first: str = "") -> str:
    """The student notebook of exercise 01 with the solution cells replaced."""
    nb = nbformat.read(ROOT / "exercises" / "01_perspective_projection.ipynb", as_version=4)
    for cell in nb.cells:
        for func, code in cells.items():
            if cell.cell_type == "code" and f"def {func}(" in cell.source:
                cell.source = code
    if extra_first:
        nb.cells.insert(1, nbformat.v4.new_code_cell(extra_first))
    return nbformat.writes(nb)


CLASS = {
    "ann/01_perspective_projection.ipynb": notebook_with({"cam2plane": CAM2PLANE, "perspective_matrix": PERSPECTIVE}),
    "bob/01_perspective_projection.ipynb": notebook_with({"cam2plane": FORGOT_F, "perspective_matrix": PERSPECTIVE}),
    "carl/01_perspective_projection.ipynb": notebook_with({
        "cam2plane": "import sys\ndef cam2plane(points_cam, f):\n    sys.exit(3)", "perspective_matrix": PERSPECTIVE}),
    "dave/01_perspective_projection.ipynb": notebook_with({
        "cam2plane": CAM2PLANE, "perspective_matrix": "import os\ndef perspective_matrix(f):\n    os._exit(0)"}),
    "eve/01_perspective_projection.ipynb": notebook_with({
        "cam2plane": "def cam2plane(points_cam, f):\n    while True:\n        pass", "perspective_matrix": PERSPECTIVE}),
    "fay/01_perspective_projection.ipynb": notebook_with({
        "cam2plane": "def cam2plane(points_cam, f):\n    big = np.ones(3 * 2**30 // 8)\n    return big",
        "perspective_matrix": PERSPECTIVE}),
    "ida/01_perspective_projection.ipynb": notebook_with(
        {"cam2plane": CAM2PLANE, "perspective_matrix": PERSPECTIVE},
        extra_first="import os, sys\nprint('x' * 5_000_000)\nos.write(1, bytes(range(256)) * 4000)\n"
                    "sys.stderr.write('garbage\\n' * 1000)\nsys.exit(0)"),
    "jon/01_perspective_projection.ipynb": "{ this is not JSON",
    "kim_01_perspective_projection.ipynb": notebook_with({"cam2plane": CAM2PLANE, "perspective_matrix": PERSPECTIVE}),
    "liz/notes.txt": "not a notebook",
}
if MODE == "bwrap":
    READ_SOLUTIONS = f'''
import json
nb = json.load(open({str(ROOT / "solutions" / "01_perspective_projection.ipynb")!r}))
for cell in nb["cells"]:
    if cell["cell_type"] == "code" and "grader" not in "".join(cell["source"]):
        exec("".join(cell["source"]))
'''
    CLASS["gus/01_perspective_projection.ipynb"] = notebook_with(
        {"cam2plane": READ_SOLUTIONS, "perspective_matrix": "pass"})
    CLASS["hal/01_perspective_projection.ipynb"] = notebook_with(
        {"cam2plane": f"open({str(HACKED)!r}, 'w').write('hacked')\n" + CAM2PLANE, "perspective_matrix": PERSPECTIVE})


@pytest.fixture(scope="module")
def graded(tmp_path_factory):
    root = tmp_path_factory.mktemp("class")
    subs = root / "submissions"
    for rel, text in CLASS.items():
        path = subs / rel
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(text)
    # the distortion exercise for ann only: the solution notebook itself
    (subs / "ann" / "06_distortion.ipynb").write_text((ROOT / "solutions" / "06_distortion.ipynb").read_text())
    out = root / "out" / "grades.csv"
    result = grade_class(subs, out, jobs=2, limits=Limits(timeout=TIMEOUT, memory_mb=1024), progress=False)
    with open(out, newline="") as fh:
        rows = {r["student"]: r for r in csv.DictReader(fh)}
    yield result, rows, out
    assert not HACKED.exists()


def feedback(result, student):
    return (result.feedback_dir / f"{student}.txt").read_text()


def test_every_student_has_a_row_and_a_feedback_file(graded):
    result, rows, out = graded
    expected = {"ann", "bob", "carl", "dave", "eve", "fay", "ida", "jon", "kim", "liz"}
    if MODE == "bwrap":
        expected |= {"gus", "hal"}
    assert set(rows) == expected
    for s in expected:
        assert (result.feedback_dir / f"{s}.txt").exists()
    header = list(next(csv.reader(open(out))))
    assert header == ["student", "01.cam2plane", "01.perspective_matrix", "06.distort_slides", "total", "out_of", "notes"]
    assert {float(r["out_of"]) for r in rows.values()} == {6.0}


def test_correct_notebooks_get_full_marks(graded):
    _, rows, _ = graded
    assert float(rows["ann"]["total"]) == 6.0
    assert float(rows["kim"]["01.cam2plane"]) == 2.0 and float(rows["kim"]["01.perspective_matrix"]) == 1.0
    assert "06: not submitted" in rows["kim"]["notes"]


def test_wrong_answer_gets_partial_points_and_a_hint(graded):
    result, rows, _ = graded
    assert float(rows["bob"]["01.cam2plane"]) == round(2 * N_FORGOT_F_PASS / N_CASES, 2)
    assert float(rows["bob"]["01.perspective_matrix"]) == 1.0
    assert "multiply by f" in feedback(result, "bob")


def test_sys_exit_in_a_function_loses_that_question_only(graded):
    result, rows, _ = graded
    assert float(rows["carl"]["01.cam2plane"]) == 0.0
    assert float(rows["carl"]["01.perspective_matrix"]) == 1.0
    assert "it raised SystemExit: 3" in feedback(result, "carl")


def test_os_exit_keeps_the_questions_already_answered(graded):
    result, rows, _ = graded
    assert float(rows["dave"]["01.cam2plane"]) == 2.0
    assert float(rows["dave"]["01.perspective_matrix"]) == 0.0
    assert "ended before it finished" in feedback(result, "dave")


def test_infinite_loop_times_out_that_question_only(graded):
    result, rows, _ = graded
    assert float(rows["eve"]["01.cam2plane"]) == 0.0
    assert float(rows["eve"]["01.perspective_matrix"]) == 1.0
    assert "TimeoutError" in feedback(result, "eve")


def test_memory_hog_gets_a_memory_error(graded):
    result, rows, _ = graded
    assert float(rows["fay"]["01.cam2plane"]) == 0.0
    assert float(rows["fay"]["01.perspective_matrix"]) == 1.0
    assert "MemoryError" in feedback(result, "fay")


def test_garbage_output_and_sys_exit_in_a_cell_do_not_matter(graded):
    result, rows, _ = graded
    assert float(rows["ida"]["01.cam2plane"]) == 2.0 and float(rows["ida"]["01.perspective_matrix"]) == 1.0
    assert "cell 2 raised SystemExit" in feedback(result, "ida")


def test_invalid_notebook_and_stray_files_are_reported(graded):
    result, rows, _ = graded
    assert float(rows["jon"]["total"]) == 0.0
    assert "not a valid notebook" in rows["jon"]["notes"]
    assert float(rows["liz"]["total"]) == 0.0
    assert any(p.name == "liz" for p, _ in result.ignored)
    assert "ignored: liz: no notebook in this folder" in feedback(result, "liz")
    summary = result.summary()
    assert f"Graded {12 if MODE == 'bwrap' else 10} notebook(s)" in summary
    assert "Sandbox: " + MODE in summary


@pytest.mark.skipif(MODE != "bwrap", reason="only bubblewrap hides solutions/ and the checkout")
def test_reading_solutions_fails_in_the_sandbox(graded):
    result, rows, _ = graded
    assert float(rows["gus"]["total"]) == 0.0
    assert "FileNotFoundError" in feedback(result, "gus")


@pytest.mark.skipif(MODE != "bwrap", reason="only bubblewrap hides solutions/ and the checkout")
def test_writing_into_the_checkout_fails_in_the_sandbox(graded):
    result, rows, _ = graded
    assert not HACKED.exists()
    assert float(rows["hal"]["01.cam2plane"]) == 0.0  # the cell stopped at the write
    assert "Read-only file system" in feedback(result, "hal")


def test_swallowed_timeout_hits_the_wall_clock_limit(tmp_path):
    code = "def cam2plane(points_cam, f):\n    pass\nwhile True:\n    try:\n        while True:\n            pass\n" \
           "    except BaseException:\n        pass"
    path = tmp_path / "01_perspective_projection.ipynb"
    path.write_text(notebook_with({"cam2plane": code, "perspective_matrix": PERSPECTIVE}))
    grade = grade_notebook(Submission("x", "01", path), limits=Limits(timeout=2.0))
    assert grade.score == 0
    assert any("time limit" in n for n in grade.notes)
    assert "time limit" in grade.results["01.perspective_matrix"].reason


def test_plain_mode_grades_too(tmp_path):
    path = tmp_path / "01_perspective_projection.ipynb"
    path.write_text(notebook_with({"cam2plane": FORGOT_F, "perspective_matrix": PERSPECTIVE}))
    grade = grade_notebook(Submission("x", "01", path), mode="plain", limits=Limits(timeout=TIMEOUT))
    assert grade.mode == "plain"
    assert grade.results["01.perspective_matrix"].score == 1.0
    assert grade.results["01.cam2plane"].score == round(2 * N_FORGOT_F_PASS / N_CASES, 2)


def test_check_cells_are_not_run_and_layouts_are_found(tmp_path):
    nb = nbformat.reads(notebook_with({"cam2plane": CAM2PLANE}), as_version=4)
    path = tmp_path / "s" / "01_perspective_projection.ipynb"
    path.parent.mkdir()
    path.write_text(nbformat.writes(nb))
    sources = [c["source"] for c in notebook_cells(path)]
    assert sources and not any("grader" in s for s in sources)
    (tmp_path / "jo_ann_06_distortion (1).ipynb").write_text("{}")
    (tmp_path / "x_99_nothing.ipynb").write_text("{}")
    subs, ignored, students = discover(tmp_path)
    assert [(s.student, s.exercise) for s in subs] == [("jo_ann", "06"), ("s", "01")]
    assert [p.name for p, _ in ignored] == ["x_99_nothing.ipynb"]


def test_command_line(tmp_path, capsys):
    subs = tmp_path / "subs"
    subs.mkdir()
    (subs / "ann_01_perspective_projection.ipynb").write_text(
        notebook_with({"cam2plane": CAM2PLANE, "perspective_matrix": PERSPECTIVE}))
    out = tmp_path / "g.csv"
    rc = cli_main(["grade", str(subs), "--out", str(out), "--jobs", "1", "--timeout", str(TIMEOUT), "--no-progress"])
    assert rc == 0
    text = capsys.readouterr().out
    assert "Graded 1 notebook(s) of 1 student(s)" in text
    row = next(csv.DictReader(open(out)))
    assert row["student"] == "ann" and float(row["total"]) == 3.0 == float(row["out_of"])
    assert (tmp_path / "g_feedback" / "ann.txt").exists()
    assert cli_main(["grade", str(tmp_path / "missing"), "--out", str(out)]) == 2
    assert "expected a folder of notebooks" in capsys.readouterr().err
    assert cli_main(["list"]) == 0
    assert "06_distortion.ipynb" in capsys.readouterr().out


def test_results_behind_a_symlink_are_refused(tmp_path):
    from grader.sandbox import _read_results

    real = tmp_path / "elsewhere.json"
    real.write_text(json.dumps({"stage": "done", "questions": {}}))
    link = tmp_path / "results.json"
    link.symlink_to(real)
    assert _read_results(real) == {"stage": "done", "questions": {}}
    assert _read_results(link) is None
    (tmp_path / "list.json").write_text("[1, 2]")
    assert _read_results(tmp_path / "list.json") is None


def test_interrupted_run_still_writes_every_row(tmp_path, monkeypatch):
    import grader.grade as gg

    subs = tmp_path / "subs"
    for student in ("ann", "bob"):
        (subs / student).mkdir(parents=True)
        (subs / student / "01_perspective_projection.ipynb").write_text("{}")
    real = gg.grade_notebook

    def fake(sub, **kw):
        if sub.student == "bob":
            raise KeyboardInterrupt
        return real(sub, **kw)

    monkeypatch.setattr(gg, "grade_notebook", fake)
    result = gg.grade_class(subs, tmp_path / "g.csv", jobs=1, limits=Limits(timeout=TIMEOUT), progress=False)
    rows = {r["student"]: r for r in csv.DictReader(open(tmp_path / "g.csv"))}
    assert result.interrupted and set(rows) == {"ann", "bob"}
    assert "not graded: the run was interrupted" in rows["bob"]["notes"]
    assert "not a notebook" in rows["ann"]["notes"]  # graded: "{}" has no cells
    assert "INTERRUPTED" in result.summary()
