"""Homogeneous <-> Euclidean coordinates.

A Euclidean point ``(x_1, ..., x_d)`` is the homogeneous point
``(x_1, ..., x_d, 1)``, and every non-zero multiple ``alpha (x_1, ..., x_d, 1)``
is the same homogeneous point. The slides use this in E2, E8 and E10: a 4x4 or
3x4 matrix acts on ``[x y z 1]^T`` and the result is divided by its last
coordinate ("alpha X = X").

Points are rows: ``(..., N, d)`` in, ``(..., N, d + 1)`` out, and back.
"""

from __future__ import annotations

import numpy as np

from camlib._validate import _to_float_array, as_points

__all__ = ["euclidean2homogeneous", "homogeneous2euclidean"]


def _as_rows(points, name: str, min_dim: int) -> np.ndarray:
    """``points`` as float64 rows ``(..., N, d)`` with ``d >= min_dim``, finite."""
    a = _to_float_array(points, name)
    if a.ndim < 2:
        raise ValueError(
            f"{name}: received an array of shape {a.shape}, expected shape (..., N, d): "
            "points are rows; write a single point as [[x, y, ...]]"
        )
    if a.shape[-1] < min_dim:
        raise ValueError(
            f"{name}: received an array of shape {a.shape}, expected shape (..., N, d) "
            f"with d >= {min_dim}"
        )
    return as_points(a, a.shape[-1], name)


def euclidean2homogeneous(points, *, dim: int | None = None) -> np.ndarray:
    r"""Append a coordinate 1 to every point.

    Parameters
    ----------
    points : array_like, shape (..., N, d)
        Euclidean points as rows, any unit.
    dim : int, optional
        If given, ``d`` must equal ``dim`` (for example 3 for 3D points).

    Returns
    -------
    ndarray, shape (..., N, d + 1)
        The same points in homogeneous coordinates, last coordinate 1.

    Notes
    -----
    .. math::

        (x_1, \dots, x_d) \mapsto [x_1\ \cdots\ x_d\ 1]^T

    This is what ``cv2.convertPointsToHomogeneous`` does, on rows.

    Examples
    --------
    >>> euclidean2homogeneous([[1.0, 2.0, 3.0]])
    array([[1., 2., 3., 1.]])
    """
    a = _as_rows(points, "points", 1) if dim is None else as_points(points, dim, "points")
    out = np.empty(a.shape[:-1] + (a.shape[-1] + 1,))
    out[..., :-1] = a
    out[..., -1] = 1.0
    return out


def homogeneous2euclidean(points, *, dim: int | None = None) -> np.ndarray:
    r"""Divide every point by its last coordinate and drop it.

    Parameters
    ----------
    points : array_like, shape (..., N, d + 1)
        Homogeneous points as rows, ``d + 1 >= 2``.
    dim : int, optional
        If given, ``d + 1`` must equal ``dim`` (for example 4 for 3D points).

    Returns
    -------
    ndarray, shape (..., N, d)
        The Euclidean points.

    Raises
    ------
    ValueError
        If a point is at infinity (its last coordinate is exactly 0): the
        message gives how many such points and the index of the first.

    Notes
    -----
    .. math::

        [x_1\ \cdots\ x_d\ w]^T \mapsto (x_1 / w, \dots, x_d / w),
        \qquad w \neq 0

    Examples
    --------
    >>> homogeneous2euclidean([[2.0, 4.0, 6.0, 2.0]])
    array([[1., 2., 3.]])
    >>> homogeneous2euclidean([[1.0, 0.0, 0.0]])
    Traceback (most recent call last):
    ...
    ValueError: points: received 1 point(s) at infinity (last coordinate w = 0), the first at index (0,); expected w != 0
    """
    a = _as_rows(points, "points", 2) if dim is None else as_points(points, dim, "points")
    w = a[..., -1:]
    at_infinity = w[..., 0] == 0
    if np.any(at_infinity):
        bad = np.argwhere(at_infinity)
        first = tuple(int(i) for i in bad[0])
        raise ValueError(
            f"points: received {bad.shape[0]} point(s) at infinity (last coordinate w = 0), "
            f"the first at index {first}; expected w != 0"
        )
    return a[..., :-1] / w
