"""Calibration targets: the known 3D points of a chessboard or of a box of boards.

A target's points are given in its own frame, the world frame of the
calibration, in the units of ``square_size`` (metres if the square size is in
metres). The translations that calibration estimates come out in those units.

The chessboard's order is the order of ``cv2.findChessboardCorners``: row
after row (row-major), x increasing along a row (the board's columns), y
increasing from row to row, z = 0. The inner-corner grid is named as OpenCV
names it, ``pattern_size = (columns, rows)``: a "9x6" board has 9 inner
corners along each row and 6 rows.
"""

from __future__ import annotations

import numpy as np

from camlib._validate import as_positive

__all__ = ["chessboard_points", "box_points"]


def _pattern(pattern_size, name: str = "pattern_size") -> tuple[int, int]:
    try:
        cols, rows = (int(v) for v in pattern_size)
        ok = all(float(v) == int(v) for v in pattern_size)
    except (TypeError, ValueError):
        raise ValueError(
            f"{name}: received {pattern_size!r}, expected (columns, rows), two integers >= 2"
        ) from None
    if not ok or cols < 2 or rows < 2:
        raise ValueError(
            f"{name}: received {tuple(pattern_size)!r}, expected (columns, rows), two integers >= 2"
        )
    return cols, rows


def chessboard_points(pattern_size, square_size: float = 1.0) -> np.ndarray:
    """The inner corners of a chessboard, in the board's frame (z = 0).

    Parameters
    ----------
    pattern_size : (int, int)
        ``(columns, rows)`` of inner corners, as OpenCV's ``patternSize``
        (``(9, 6)`` for the usual "9x6" board).
    square_size : float
        The side of one square, in the unit the calibration should use for
        translations (metres, millimetres, or squares with the default 1).

    Returns
    -------
    ndarray, shape (columns * rows, 3)
        Corner ``k = i * columns + j`` (row ``i``, column ``j``) is at

        .. math:: (x, y, z) = (j\\,s,\\ i\\,s,\\ 0),

        the order in which ``cv2.findChessboardCorners`` returns them.

    Examples
    --------
    >>> P = chessboard_points((3, 2), square_size=0.025)
    >>> P.shape
    (6, 3)
    >>> P[:4].tolist()
    [[0.0, 0.0, 0.0], [0.025, 0.0, 0.0], [0.05, 0.0, 0.0], [0.0, 0.025, 0.0]]
    """
    cols, rows = _pattern(pattern_size)
    s = as_positive(square_size, "square_size")
    j, i = np.meshgrid(np.arange(cols), np.arange(rows))
    pts = np.zeros((rows * cols, 3))
    pts[:, 0] = j.ravel() * s
    pts[:, 1] = i.ravel() * s
    return pts


def box_points(pattern_size, square_size: float = 1.0, n_boards: int = 3) -> np.ndarray:
    """A non-planar target: two or three chessboards on orthogonal faces of a box.

    The boards lie on the planes z = 0 (x, y >= 0), y = 0 (x, z >= 0) and
    x = 0 (y, z >= 0), like the inside corner of a box. Each board starts one
    square away from the shared edges, so that no point is repeated and the
    boards do not overlap. Such a target fixes all eleven degrees of freedom
    of a projection matrix from one view (the DLT, :func:`dlt_projection_matrix`).

    Parameters
    ----------
    pattern_size : (int, int)
        ``(columns, rows)`` of inner corners of each board.
    square_size : float
        Side of one square.
    n_boards : {2, 3}
        Two boards (z = 0 and y = 0) or all three.

    Returns
    -------
    ndarray, shape (n_boards * columns * rows, 3)
        The boards' points one after another: first the z = 0 board, then
        y = 0, then x = 0.

    Examples
    --------
    >>> P = box_points((4, 3), 0.02)
    >>> P.shape
    (36, 3)
    >>> bool(np.linalg.matrix_rank(P - P.mean(axis=0)) == 3)
    True
    """
    cols, rows = _pattern(pattern_size)
    s = as_positive(square_size, "square_size")
    if n_boards not in (2, 3):
        raise ValueError(f"n_boards: received {n_boards!r}, expected 2 or 3")
    a = chessboard_points((cols, rows), s)[:, :2] + s  # one square off the edges
    zero = np.zeros(len(a))
    boards = [
        np.column_stack([a[:, 0], a[:, 1], zero]),  # z = 0
        np.column_stack([a[:, 0], zero, a[:, 1]]),  # y = 0
        np.column_stack([zero, a[:, 0], a[:, 1]]),  # x = 0
    ]
    return np.concatenate(boards[:n_boards])
