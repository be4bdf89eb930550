"""The book: it builds with zero warnings, publishes only its chapters, renders
math offline, and every chapter says which slide statements it derives.

The site is built once per session into a temporary folder with the same
command as ``make book`` (``jupyter-book build . -W -n --keep-going``), with
the output path moved out of the repository.
"""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

import nbformat
import pytest
import yaml

from camlib import notation

# One worker builds the site once (make test runs pytest -n 2 --dist loadgroup).
pytestmark = pytest.mark.xdist_group("book")

ROOT = Path(__file__).resolve().parents[1]
JUPYTER_BOOK = Path(sys.executable).parent / "jupyter-book"

# The slides' index numbers the statements S1 ... S11 and the equations E1 ... E22.
ALL_SLIDES = {f"S{i}" for i in range(1, 12)} | {f"E{i}" for i in range(1, 23)}

# What chapters 1-4 derive (their parts of the slides: Parts 1-4).
EXPECTED = {
    "01_perspective_projection": {"S1", "S2", "E1", "E2"},
    "02_sensor_and_image": {"S3", "S4", "S5", "S6", "E3", "E4", "E5", "E6", "E7", "E8"},
    "03_terrain_and_pose": {"S7", "E9", "E10", "E11"},
    "04_collinearity": {"E12", "S8"},
    "05_calibration": {"S9", "E12", "S8"},
    "06_distortion": {"S10", "S11", "E13", "E14", "E15"},
    "07_image_projection": {"E16", "E20", "E1", "E2"},
    "08_frame_projection": {"E17", "E18", "E19", "E21", "E22"},
}

SLIDES_LINE = re.compile(r"Slides derived here:(.*?)(?:\n\s*\n|$)", re.S)
SLIDE_ID = re.compile(r"\b([SE]\d+)\b")


def toc_files() -> list[str]:
    """Every file of _toc.yml (root and chapters), without extension."""
    toc = yaml.safe_load((ROOT / "_toc.yml").read_text())
    files = [toc["root"]]
    for part in toc.get("parts", []):
        files += [ch["file"] for ch in part["chapters"]]
    return files


def chapters() -> list[Path]:
    return [ROOT / f"{f}.ipynb" for f in toc_files() if re.match(r"book/\d\d_", f)]


def slides_named(nb_path: Path) -> set[str]:
    """The slide numbers on a chapter's "Slides derived here:" line (in its first cells)."""
    nb = nbformat.read(nb_path, as_version=4)
    text = "\n\n".join(c.source for c in nb.cells[:3] if c.cell_type == "markdown")
    m = SLIDES_LINE.search(text)
    assert m, f"{nb_path.name}: no 'Slides derived here:' line near the top"
    return set(SLIDE_ID.findall(m.group(1)))


@pytest.fixture(scope="module")
def site(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("site")
    proc = subprocess.run(
        [str(JUPYTER_BOOK), "build", ".", "--path-output", str(out), "-W", "-n", "--keep-going"],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=300,
    )
    log = proc.stdout + proc.stderr
    assert proc.returncode == 0, f"jupyter-book build failed:\n{log[-4000:]}"
    assert "WARNING" not in log, log[-4000:]
    return out / "_build" / "html"


# --------------------------------------------------------------------------
# the sources (no build needed)
# --------------------------------------------------------------------------


def test_toc_lists_existing_files_numbered_in_parts():
    toc = yaml.safe_load((ROOT / "_toc.yml").read_text())
    assert toc["format"] == "jb-book"
    for f in toc_files():
        assert (ROOT / f"{f}.ipynb").exists() or (ROOT / f"{f}.md").exists(), f"{f} is in _toc.yml but missing"
    numbered = [p for p in toc["parts"] if p.get("numbered")]
    assert len(numbered) == 8, "one numbered part per part of the slides"
    names = [Path(f).name for f in toc_files() if re.match(r"book/\d\d_", f)]
    assert [n[:2] for n in names] == [f"{i:02d}" for i in range(1, 9)]


def test_config_keeps_solutions_out_and_math_offline():
    cfg = yaml.safe_load((ROOT / "_config.yml").read_text())
    assert cfg["execute"]["execute_notebooks"] == "off"
    assert "sphinx-mathjax-offline" in cfg["sphinx"]["extra_extensions"]
    assert any(p.startswith("solutions") for p in cfg["exclude_patterns"])
    assert "2026" in str(cfg["copyright"])


@pytest.mark.parametrize("name", sorted(EXPECTED))
def test_chapters_name_the_slides_they_derive(name):
    assert slides_named(ROOT / "book" / f"{name}.ipynb") == EXPECTED[name]


def test_every_chapter_names_slides_and_the_book_covers_all_of_them():
    named = {}
    for nb in chapters():
        ids = slides_named(nb)
        assert ids, f"{nb.name} names no slide"
        assert ids <= ALL_SLIDES, f"{nb.name} names slides that do not exist: {sorted(ids - ALL_SLIDES)}"
        named[nb.stem] = ids
    missing = ALL_SLIDES - set().union(*named.values())
    assert not missing, f"no chapter derives {sorted(missing, key=lambda s: (s[0], int(s[1:])))}"


def test_intro_table_agrees_with_the_chapters():
    rows = re.findall(r"^\| \d \| \[[^]]+\]\((\d\d_\w+)\.ipynb\) \| ([^|]+) \|$",
                      (ROOT / "book" / "intro.md").read_text(), re.M)
    assert [r[0] for r in rows] == [nb.stem for nb in chapters()]
    for stem, ids in rows:
        listed = set(SLIDE_ID.findall(ids))
        assert listed and listed <= slides_named(ROOT / "book" / f"{stem}.ipynb"), stem


@pytest.mark.parametrize("nb_path", chapters(), ids=lambda p: p.stem)
def test_chapters_are_stored_executed_without_machine_paths(nb_path):
    nb = nbformat.read(nb_path, as_version=4)
    code = [c for c in nb.cells if c.cell_type == "code"]
    assert code, f"{nb_path.name} has no code"
    # strict nbval on an unexecuted notebook checks nothing: every cell must have run
    assert all(c.execution_count is not None for c in code), f"{nb_path.name} is not stored executed"
    assert any(c.outputs for c in code)
    text = nbformat.writes(nb)
    assert str(ROOT) not in text, f"{nb_path.name} contains the repository's absolute path"
    assert not re.search(r"at 0x[0-9a-f]{6,}", text), f"{nb_path.name} contains a memory address"
    for c in code:
        for o in c.outputs:
            assert o.output_type != "error", f"{nb_path.name}: a cell is stored with an error"
            size = sum(len(v) for k, v in o.get("data", {}).items() if not k.startswith("image/"))
            assert size + len(o.get("text", "")) < 20_000, f"{nb_path.name}: an output is huge"


def test_notation_page_is_the_notation_table():
    page = (ROOT / "book" / "notation.md").read_text()
    m = re.search(r"<!-- BEGIN camlib.notation.as_markdown\(\) -->\n(.*?)\n<!-- END", page, re.S)
    assert m and m.group(1) == notation.as_markdown()
    for frame, meaning in notation.FRAMES.items():
        assert f"| `{frame}` | {meaning} |" in page


# --------------------------------------------------------------------------
# the built site
# --------------------------------------------------------------------------


def test_every_page_of_the_toc_is_built(site):
    for f in toc_files():
        assert (site / f"{f}.html").is_file(), f"{f}.html is missing from the site"
    assert (site / "index.html").is_file()


def test_no_solution_or_unlisted_page_is_published(site):
    built = {p.relative_to(site).with_suffix("").as_posix() for p in site.rglob("*.html")}
    pages = {b for b in built if not b.startswith("_") and b not in {"index", "search", "genindex"}}
    assert pages == set(toc_files()), f"pages not in _toc.yml were built: {sorted(pages - set(toc_files()))}"
    assert not (site / "solutions").exists() and not (site / "exercises").exists()
    # solutions/ shares its file names with book/ (one exercise per chapter),
    # so look for its content: the solution markers, the hidden grader cells,
    # the exercise titles, or a copy of a solution notebook.
    solutions = {p.read_bytes() for p in (ROOT / "solutions").rglob("*.ipynb")}
    for p in site.rglob("*"):
        if p.is_file() and p.suffix in {".html", ".ipynb", ".txt", ".js", ".md"}:
            data = p.read_bytes()
            assert data not in solutions, f"{p.relative_to(site)} is a copy of a solution notebook"
            text = data.decode("utf-8", errors="replace")
            for marker in ("BEGIN SOLUTION", "# HIDDEN", "hidden=True"):
                assert marker not in text, f"{p.relative_to(site)} contains solution material ({marker!r})"


def test_math_is_served_locally(site):
    for f in toc_files():
        html = (site / f"{f}.html").read_text()
        scripts = re.findall(r'<script[^>]*\bsrc="([^"]+)"', html)
        remote = [s for s in scripts if re.match(r"(https?:)?//", s)]
        assert not remote, f"{f}.html loads scripts from the network: {remote}"
        mathjax = [s for s in scripts if "mathjax" in s.lower()]
        assert len(mathjax) == 1, f"{f}.html: expected one MathJax script, found {mathjax}"
        assert (site / f).parent.joinpath(mathjax[0].split("?")[0]).resolve().is_file()
        assert "cdn.jsdelivr" not in html and "mathjax@" not in html


@pytest.mark.parametrize("name", sorted(EXPECTED))
def test_chapter_pages_show_their_slides_and_typeset_math(site, name):
    html = (site / "book" / f"{name}.html").read_text()
    m = re.search(r"Slides derived here:(.*?)</p>", html, re.S)
    assert m, f"{name}.html does not show its 'Slides derived here' line"
    assert set(SLIDE_ID.findall(re.sub(r"<[^>]+>", " ", m.group(1)))) == EXPECTED[name]
    assert html.count('class="math') > 3, f"{name}.html has no math for MathJax to typeset"
