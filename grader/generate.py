"""Generate the student notebooks (``exercises/``) from the instructor's (``solutions/``).

``python -m grader.generate solutions exercises`` (``make exercises``) reads
every ``solutions/NN_topic.ipynb`` and writes ``exercises/NN_topic.ipynb``:

- in code cells, the lines between ``### BEGIN SOLUTION`` and
  ``### END SOLUTION`` (markers included) become one line,
  ``raise NotImplementedError("<function>: write your code here")``, indented
  like the marker, ``<function>`` being the enclosing ``def``;
- in markdown cells, ``<!-- BEGIN SOLUTION -->`` ... ``<!-- END SOLUTION -->``
  becomes ``*Write your answer here.*``;
- hidden-test cells (tagged ``hidden``, or starting with ``# HIDDEN``) are
  dropped; the check cells are kept;
- outputs, execution counts and cell metadata other than tags are cleared,
  and the notebook's metadata is reduced to the kernel and the source's name.

The output depends only on the solutions: running it twice changes nothing
(``--check`` exits with status 1, and lists the notebooks, if the exercises
are not what the solutions generate). Notebooks in the target folder that an
earlier run generated from a solution that no longer exists are removed.

>>> lines = ["def f(x):", "    ### BEGIN SOLUTION", "    return 2 * x", "    ### END SOLUTION"]
>>> print(strip_solution("\\n".join(lines)))
def f(x):
    raise NotImplementedError("f: write your code here")
"""

from __future__ import annotations

import argparse
import re
import sys
from pathlib import Path

import nbformat

__all__ = ["strip_solution", "exercise_notebook", "generate", "main", "BEGIN", "END"]

BEGIN = "### BEGIN SOLUTION"
END = "### END SOLUTION"
MD_BEGIN = "<!-- BEGIN SOLUTION -->"
MD_END = "<!-- END SOLUTION -->"
_DEF = re.compile(r"^\s*def\s+(\w+)\s*\(")


def strip_solution(source: str, where: str = "cell") -> str:
    """Replace each solution block of a code cell by a ``NotImplementedError`` stub.

    Raises ValueError, naming ``where``, for a BEGIN without END or the reverse.
    """
    out: list[str] = []
    inside = False
    current_def = None
    for line in source.split("\n"):
        m = _DEF.match(line)
        stripped = line.strip()
        if stripped == BEGIN:
            if inside:
                raise ValueError(f"{where}: received a second {BEGIN!r} before {END!r}, expected them in pairs")
            inside = True
            indent = line[: len(line) - len(line.lstrip())]
            what = f"{current_def}: write your code here" if current_def else "write your code here"
            out.append(f'{indent}raise NotImplementedError("{what}")')
            continue
        if stripped == END:
            if not inside:
                raise ValueError(f"{where}: received {END!r} without {BEGIN!r}, expected them in pairs")
            inside = False
            continue
        if not inside:
            if m:
                current_def = m.group(1)
            out.append(line)
    if inside:
        raise ValueError(f"{where}: received {BEGIN!r} without {END!r}, expected them in pairs")
    return "\n".join(out)


def _strip_markdown(source: str, where: str) -> str:
    pattern = re.compile(re.escape(MD_BEGIN) + r".*?" + re.escape(MD_END), re.DOTALL)
    text = pattern.sub("*Write your answer here.*", source)
    if MD_BEGIN in text or MD_END in text:
        raise ValueError(f"{where}: received unpaired solution markers in markdown, expected them in pairs")
    return text


def _is_hidden(cell) -> bool:
    tags = cell.get("metadata", {}).get("tags", [])
    return "hidden" in tags or cell.get("source", "").lstrip().startswith("# HIDDEN")


def exercise_notebook(solution: nbformat.NotebookNode, name: str) -> nbformat.NotebookNode:
    """The student's notebook made from one solution notebook (``name``: its file name)."""
    nb = nbformat.v4.new_notebook()
    kernelspec = solution.get("metadata", {}).get("kernelspec", {
        "display_name": "Python 3 (ipykernel)", "language": "python", "name": "python3"})
    nb.metadata = nbformat.from_dict({
        "kernelspec": kernelspec,
        "language_info": {"name": "python"},
        "grader": {"generated_from": f"solutions/{name}", "exercise": name[:2]},
    })
    nb.nbformat, nb.nbformat_minor = 4, 5
    for i, cell in enumerate(solution.cells, start=1):
        if _is_hidden(cell):
            continue
        where = f"{name}, cell {i}"
        tags = [t for t in cell.get("metadata", {}).get("tags", []) if t != "solution"]
        meta = {"tags": tags} if tags else {}
        if cell.cell_type == "code":
            new = nbformat.v4.new_code_cell(strip_solution(cell.source, where), metadata=meta)
        elif cell.cell_type == "markdown":
            new = nbformat.v4.new_markdown_cell(_strip_markdown(cell.source, where), metadata=meta)
        else:
            new = nbformat.v4.new_raw_cell(cell.source, metadata=meta)
        new["id"] = cell.get("id") or f"cell-{i}"
        nb.cells.append(new)
    return nb


def _render(nb: nbformat.NotebookNode) -> str:
    text = nbformat.writes(nb, version=4)
    return text if text.endswith("\n") else text + "\n"


def generate(src: Path, dst: Path, *, check: bool = False) -> list[Path]:
    """Write ``dst/NN_topic.ipynb`` for every ``src/NN_topic.ipynb``.

    Returns the notebooks that were (or, with ``check=True``, would be)
    written or removed; with ``check=True`` nothing is written.
    """
    src, dst = Path(src), Path(dst)
    if not src.is_dir():
        raise ValueError(f"src: received {str(src)!r}, expected the folder of solution notebooks")
    changed: list[Path] = []
    names = []
    for path in sorted(src.glob("[0-9][0-9]_*.ipynb")):
        names.append(path.name)
        solution = nbformat.read(path, as_version=4)
        text = _render(exercise_notebook(solution, path.name))
        target = dst / path.name
        if not target.exists() or target.read_text(encoding="utf-8") != text:
            changed.append(target)
            if not check:
                dst.mkdir(parents=True, exist_ok=True)
                target.write_text(text, encoding="utf-8")
    for old in sorted(dst.glob("*.ipynb")) if dst.is_dir() else []:
        if old.name in names:
            continue
        try:
            meta = nbformat.read(old, as_version=4).metadata.get("grader", {})
        except Exception:  # not a notebook we made: leave it alone
            continue
        if str(meta.get("generated_from", "")).startswith("solutions/"):
            changed.append(old)
            if not check:
                old.unlink()
    return changed


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m grader.generate", description=__doc__.split("\n\n")[0])
    parser.add_argument("src", type=Path, help="folder of the solution notebooks (solutions)")
    parser.add_argument("dst", type=Path, help="folder of the student notebooks (exercises)")
    parser.add_argument("--check", action="store_true",
                        help="write nothing; exit 1 if the exercises are not what the solutions generate")
    args = parser.parse_args(argv)
    try:
        changed = generate(args.src, args.dst, check=args.check)
    except ValueError as exc:
        print(f"grader.generate: {exc}", file=sys.stderr)
        return 2
    if args.check:
        for p in changed:
            print(f"out of date: {p}")
        return 1 if changed else 0
    for p in changed:
        print(f"wrote {p}" if p.exists() else f"removed {p}")
    if not changed:
        print(f"{args.dst}: up to date")
    return 0


if __name__ == "__main__":
    sys.exit(main())
