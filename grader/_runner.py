"""Runs one student notebook inside the sandbox and records what its functions return.

This file is copied into the job folder and run as ``python -I -S runner.py
JOB_DIR`` by :mod:`grader.sandbox`; it imports nothing from the course (the
sandbox hides the checkout, camlib and the grader included) and only numpy
from the site view it is given (``job["site"]``, which holds only the
exercise's allowed packages); before any student code it puts an import gate
first on ``sys.meta_path`` that refuses, and records, every other module
that is not in the standard library. It reads ``job.json`` (the code cells, the functions to
call and their inputs), deletes it, runs the cells, calls each function on
each input and writes ``results.json`` after every step, so that a notebook
that crashes or hangs half-way keeps what it had already done. The parent
compares the results with camlib: nothing here decides a score, and the
student's code never sees the reference answers.
"""

import json
import os
import signal
import sys
import time


class _Budget(BaseException):
    """Raised by the timer when a cell or a question uses up its time."""


def _on_alarm(signum, frame):
    raise _Budget()


class _CappedText:
    """A stand-in for sys.stdout/stderr that keeps the first ``limit`` characters."""

    def __init__(self, limit):
        self.limit = limit
        self.parts = []
        self.size = 0
        self.dropped = 0

    def write(self, s):
        s = str(s)
        room = self.limit - self.size
        if room > 0:
            self.parts.append(s[:room])
            self.size += min(len(s), room)
        self.dropped += max(0, len(s) - max(room, 0))
        return len(s)

    def flush(self):
        pass

    def isatty(self):
        return False

    def text(self):
        extra = f"\n[... {self.dropped} more characters not kept]" if self.dropped else ""
        return "".join(self.parts) + extra


def _clean(source):
    """Replace IPython magics and shell escapes (``%...``, ``!...``) by ``pass``."""
    lines = []
    for line in source.splitlines():
        stripped = line.lstrip()
        if stripped.startswith(("%", "!")):
            lines.append(line[: len(line) - len(stripped)] + "pass  # skipped by the grader: " + stripped[:40])
        else:
            lines.append(line)
    return "\n".join(lines) + "\n"


def _decode(x, np):
    if isinstance(x, dict) and "__u8__" in x:  # images (uint8), sent as their bytes in base64
        import base64

        return np.frombuffer(base64.b64decode(x["__u8__"]), dtype=np.uint8).reshape(x["shape"]).copy()
    if isinstance(x, dict) and "__nd__" in x:
        return np.array(x["__nd__"], dtype=np.float64).reshape(x["shape"])
    if isinstance(x, dict) and "__tuple__" in x:
        return tuple(_decode(v, np) for v in x["__tuple__"])
    if isinstance(x, list):
        return [_decode(v, np) for v in x]
    return x


def _encode_value(value, np, max_values):
    returned = type(value).__name__
    try:
        arr = np.asarray(value, dtype=np.float64)
    except BaseException as exc:  # noqa: BLE001 - anything the student returned
        return {"problem": f"it returned a {returned}, not an array of numbers ({str(exc)[:200]})"}
    if arr.size > max_values:
        return {"problem": f"it returned an array of {arr.size} values (shape {arr.shape}), far more than expected"}
    dtype = ""
    if isinstance(value, (np.ndarray, np.generic)):
        dtype = str(value.dtype)[:20]
    return {"value": {"shape": list(arr.shape), "data": arr.ravel().tolist()}, "returned": returned, "dtype": dtype}


def _message(exc, where=""):
    try:
        text = str(exc)
    except BaseException:  # noqa: BLE001 - a hostile __str__
        text = "<unprintable message>"
    text = text[:400]
    return f"{text} (at {where})" if where else text


def _where(exc, labels):
    """Where in the notebook ``exc`` was raised: ``"cell [3], line 4"`` (the innermost frame of a cell), or ''.

    ``labels`` maps the file name each cell was compiled under to the cell's
    label as Jupyter shows it.
    """
    if isinstance(exc, SyntaxError) and exc.filename in labels and exc.lineno:
        return f"{labels[exc.filename]}, line {exc.lineno}"
    found = ""
    try:
        tb = exc.__traceback__
        steps = 0
        while tb is not None and steps < 1000:
            name = tb.tb_frame.f_code.co_filename
            if name in labels:
                found = f"{labels[name]}, line {tb.tb_lineno}"
            tb = tb.tb_next
            steps += 1
    except BaseException:  # noqa: BLE001 - a hostile exception object
        return ""
    return found


class _ImportGate:
    """A meta path finder, first on ``sys.meta_path``: refuses every module not allowed.

    Allowed: the standard library and the top-level modules of the site view
    (the exercise's ``allowed_imports`` and what they need). The site view
    holds nothing else, so removing this gate makes nothing more importable;
    it is here to name the refused import in the feedback.
    """

    def __init__(self, allowed, importable, refused):
        self.allowed = tuple(allowed)
        self.ok = set(importable) | set(sys.stdlib_module_names) | set(sys.builtin_module_names) | {"__main__"}
        self.refused = refused

    def find_spec(self, fullname, path=None, target=None):
        top = fullname.partition(".")[0]
        if top in self.ok or top.startswith("_sysconfigdata_"):  # the interpreter's own build data (sysconfig)
            return None
        if top not in self.refused and len(self.refused) < 20 and self._from_student():
            self.refused.append(top[:80])
        raise ModuleNotFoundError(
            f"No module named {top!r}: the grader refused this import (this exercise allows only the standard "
            f"library and {', '.join(self.allowed) or 'nothing else'})", name=fullname)

    def _from_student(self):
        """Whether the import statement is the notebook's, not an allowed package's optional import."""
        frame = sys._getframe(2)
        while frame is not None and (frame.f_code.co_filename.startswith("<frozen importlib")
                                     or str(frame.f_globals.get("__name__", "")).startswith("importlib")):
            frame = frame.f_back
        if frame is None:
            return True
        importer = str(frame.f_globals.get("__name__", "")).partition(".")[0]
        return importer not in self.ok or importer == "__main__"

    def find_module(self, fullname, path=None):  # pragma: no cover - the old protocol
        return None


def _deny(names, log):
    """Replace each ``module.function`` of ``names`` by one that raises PermissionError (and logs the call).

    The module is imported here, before the notebook's code, so that
    ``import cv2`` and ``from cv2 import calibrateCamera`` both get the
    replacement; OpenCV's package keeps its native module as ``cv2._native``,
    which is patched too. This stops the plain call; a notebook that goes out
    of its way (reloading the module, searching the interpreter's objects) can
    still reach the original, as the exercise's README says.
    """
    import importlib

    for dotted in names:
        top, _, attr = str(dotted).partition(".")
        try:
            module = importlib.import_module(top)
        except Exception:  # noqa: BLE001 - not importable here: nothing to deny
            continue

        def refused(*args, _name=dotted, **kwargs):
            if _name not in log and len(log) < 20:
                log.append(_name)
            raise PermissionError(f"{_name} is not allowed in this exercise: the notebook asks you to write "
                                  "this step yourself")

        for target in (module, getattr(module, "_native", None)):
            if target is not None and hasattr(target, attr):
                setattr(target, attr, refused)


def main():
    job_dir = sys.argv[1]
    job_path = os.path.join(job_dir, "job.json")
    with open(job_path, encoding="utf-8") as fh:
        job = json.load(fh)
    os.remove(job_path)  # the notebook's code cannot read the inputs afterwards
    for p in job["site"]:
        if p not in sys.path:
            sys.path.append(p)
    import numpy as np

    refused = []
    sys.meta_path.insert(0, _ImportGate(job.get("allowed_imports", ["numpy"]), job.get("importable", ["numpy"]),
                                        refused))
    out_path = os.path.join(job_dir, "results.json")
    denied = []
    _deny(job.get("denied_calls", []), denied)
    state = {"stage": "starting", "cells": [], "questions": {}, "output": "", "refused_imports": refused,
             "denied_calls": denied}
    real_stdout = sys.stdout
    capture = _CappedText(int(job.get("max_output", 20000)))

    # Space kept for the results: a notebook that fills the job's disk loses its own results
    # only if it also deletes this file.
    reserve = os.path.join(job_dir, ".results-reserve")
    try:
        fd = os.open(reserve, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o600)
        try:
            os.posix_fallocate(fd, 0, 4 << 20)
        finally:
            os.close(fd)
    except OSError:
        pass

    def write(text):
        tmp = out_path + ".tmp"
        try:
            os.remove(tmp)  # whatever the notebook put there (a FIFO would block)
        except OSError:
            pass
        fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL | os.O_NOFOLLOW, 0o644)
        with os.fdopen(fd, "w", encoding="utf-8") as fh:
            fh.write(text)
        os.replace(tmp, out_path)

    def save():
        state["output"] = capture.text()
        text = json.dumps(state)
        try:
            write(text)
        except OSError:  # the disk is full: give up the reserve and try again
            try:
                os.remove(reserve)
            except OSError:
                pass
            write(text)

    signal.signal(signal.SIGALRM, _on_alarm)
    sys.stdout = sys.stderr = capture
    namespace = {"__name__": "__main__", "__builtins__": __builtins__, "display": lambda *a, **k: None}

    # 1. The notebook's code cells, in order, all within one time budget. Each is compiled under a
    # file name of its own, so that an error names the cell and line as Jupyter shows them.
    labels = {}
    deadline = time.monotonic() + float(job["cells_budget"])
    for cell in job["cells"]:
        state["stage"] = f"running cell {cell['number']}"
        save()
        left = deadline - time.monotonic()
        label = str(cell.get("label") or f"cell {cell['number']}")[:40]
        record = {"number": cell["number"], "label": label}
        filename = f"<cell {cell['number']}>"
        labels[filename] = label
        if left <= 0:
            record["error"] = ["TimeoutError", "not run: the cells used up their time budget"]
            state["cells"].append(record)
            continue
        signal.setitimer(signal.ITIMER_REAL, left)
        try:
            code = compile(_clean(cell["source"]), filename, "exec")
            exec(code, namespace)  # noqa: S102 - running the student's code is the point
        except _Budget:
            record["error"] = ["TimeoutError", f"the notebook's cells took more than {job['cells_budget']:g} s"]
        except BaseException as exc:  # noqa: BLE001 - SystemExit, MemoryError, anything
            record["error"] = [type(exc).__name__, _message(exc, _where(exc, labels))]
        finally:
            signal.setitimer(signal.ITIMER_REAL, 0)
        state["cells"].append(record)

    # 2. Each graded function on each input, one time budget per question.
    for q in job["questions"]:
        name, fname = q["name"], q["function"]
        state["stage"] = f"running question {name}"
        save()
        func = namespace.get(fname)
        if not callable(func):
            state["questions"][name] = {"missing": f"{fname} is not defined after running the notebook"
                                        if func is None else f"{fname} is a {type(func).__name__}, not a function"}
            continue
        outcomes = []
        signal.setitimer(signal.ITIMER_REAL, float(q["budget"]))
        try:
            for case in q["cases"]:
                args = _decode(case["args"], np)
                kwargs = {k: _decode(v, np) for k, v in case["kwargs"].items()}
                try:
                    with np.errstate(all="ignore"):
                        value = func(*args, **kwargs)
                    outcomes.append(_encode_value(value, np, int(job["max_values"])))
                except _Budget:
                    raise
                except BaseException as exc:  # noqa: BLE001
                    outcomes.append({"error": [type(exc).__name__, _message(exc, _where(exc, labels))],
                                     "value_error": isinstance(exc, ValueError)})
        except _Budget:
            outcomes.append({"timeout": float(q["budget"])})
        finally:
            signal.setitimer(signal.ITIMER_REAL, 0)
        state["questions"][name] = {"outcomes": outcomes}
    state["stage"] = "done"
    save()
    real_stdout.flush()
    os._exit(0)  # skip the student's atexit handlers and threads


if __name__ == "__main__":
    main()
