"""Input checks shared by every public entry point of camlib.

One convention holds everywhere: points are rows, ``(..., N, 3)`` for 3D points
and ``(..., N, 2)`` for 2D points, stored as float64. Every public function
passes its arguments through one of the functions below, which return a
float64 array or raise a :class:`ValueError` naming the argument, what was
received and what was expected. Nothing is broadcast silently: shapes must
match exactly what the function documents.
"""

from __future__ import annotations

import numpy as np

__all__ = [
    "ConvergenceError",
    "as_points",
    "as_matrix",
    "as_vector",
    "as_intrinsics",
    "as_rotation",
    "as_dist",
    "as_positive",
    "DIST_LENGTHS",
]

#: Lengths of an OpenCV-ordered distortion vector that camlib accepts:
#: (k1, k2, p1, p2), (k1, k2, p1, p2, k3) and (k1, k2, p1, p2, k3, k4, k5, k6).
DIST_LENGTHS = (4, 5, 8)


class ConvergenceError(ValueError):
    """An iterative method did not reach its tolerance.

    A subclass of :class:`ValueError`, so that ``except ValueError`` catches it
    along with every other bad-input error of camlib.
    """


def _describe(x) -> str:
    """A short description of what was received, for error messages."""
    if isinstance(x, np.ndarray):
        return f"an array of shape {x.shape} and dtype {x.dtype}"
    if isinstance(x, (list, tuple)):
        try:
            return f"a {type(x).__name__} of shape {np.shape(x)}"
        except ValueError:
            return f"a ragged {type(x).__name__} of length {len(x)}"
    return f"{type(x).__name__} {x!r}"


def _to_float_array(x, name: str) -> np.ndarray:
    if x is None:
        raise ValueError(f"{name}: received None, expected an array of numbers")
    try:
        complex_input = np.iscomplexobj(x)
    except (TypeError, ValueError):  # ragged input: reported below
        complex_input = False
    if complex_input:
        raise ValueError(f"{name}: received {_describe(x)} of complex numbers, expected real numbers")
    try:
        a = np.asarray(x, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise ValueError(
            f"{name}: received {_describe(x)}, expected an array of real numbers ({exc})"
        ) from None
    return a


def _check_finite(a: np.ndarray, name: str) -> None:
    if not np.all(np.isfinite(a)):
        bad = np.argwhere(~np.isfinite(a))
        first = tuple(int(i) for i in bad[0])
        raise ValueError(
            f"{name}: received {bad.shape[0]} non-finite value(s) (NaN or inf), "
            f"the first at index {first}; expected finite numbers"
        )


def as_points(x, dim: int, name: str = "points", *, finite: bool = True) -> np.ndarray:
    """Return ``x`` as a float64 array of shape ``(..., N, dim)``.

    Parameters
    ----------
    x : array_like
        Points as rows.
    dim : int
        The length of one point: 2 or 3 (4 for homogeneous 3D points).
    name : str
        The argument's name, used in error messages.
    finite : bool
        Reject NaN and infinity (default).

    Raises
    ------
    ValueError
        If ``x`` has fewer than two dimensions, its last axis is not ``dim``
        long, or it holds non-finite values.

    Examples
    --------
    >>> as_points([[1, 2, 3]], 3).dtype
    dtype('float64')
    >>> as_points([1, 2, 3], 3)
    Traceback (most recent call last):
    ...
    ValueError: points: received an array of shape (3,), expected shape (..., N, 3): points are rows; write a single point as [[x, y, z]]
    """
    a = _to_float_array(x, name)
    if a.ndim < 2 or a.shape[-1] != dim:
        hint = ""
        if a.ndim == 1 and a.shape[0] == dim:
            coords = ", ".join("xyzw"[:dim])
            hint = f": points are rows; write a single point as [[{coords}]]"
        elif a.ndim >= 2 and a.shape[-2] == dim and a.shape[-1] != dim:
            hint = ": points are rows, not columns; transpose the array"
        raise ValueError(
            f"{name}: received an array of shape {a.shape}, expected shape (..., N, {dim}){hint}"
        )
    if finite:
        _check_finite(a, name)
    return a


def as_matrix(x, shape: tuple[int, ...], name: str, *, finite: bool = True) -> np.ndarray:
    """Return ``x`` as a float64 array of exactly ``shape``.

    >>> as_matrix(np.eye(3), (3, 3), "R").shape
    (3, 3)
    >>> as_matrix(np.eye(4), (3, 3), "R")
    Traceback (most recent call last):
    ...
    ValueError: R: received an array of shape (4, 4), expected shape (3, 3)
    """
    a = _to_float_array(x, name)
    if a.shape != tuple(shape):
        raise ValueError(f"{name}: received an array of shape {a.shape}, expected shape {tuple(shape)}")
    if finite:
        _check_finite(a, name)
    return a


def as_vector(x, n: int, name: str, *, column_ok: bool = True, finite: bool = True) -> np.ndarray:
    """Return ``x`` as a float64 vector of shape ``(n,)``.

    A column ``(n, 1)``, as OpenCV returns ``rvec`` and ``tvec``, is accepted
    and flattened when ``column_ok``; any other shape is an error.

    >>> as_vector([[1.0], [2.0], [3.0]], 3, "t")
    array([1., 2., 3.])
    >>> as_vector([1.0, 2.0], 3, "t")
    Traceback (most recent call last):
    ...
    ValueError: t: received an array of shape (2,), expected shape (3,) or (3, 1)
    """
    a = _to_float_array(x, name)
    ok = a.shape == (n,) or (column_ok and a.shape == (n, 1))
    if not ok:
        alt = f" or ({n}, 1)" if column_ok else ""
        raise ValueError(f"{name}: received an array of shape {a.shape}, expected shape ({n},){alt}")
    a = a.reshape(n)
    if finite:
        _check_finite(a, name)
    return a


def as_positive(x, name: str) -> float:
    """Return ``x`` as a float that must be finite and strictly positive.

    >>> as_positive(2, "f")
    2.0
    >>> as_positive(0, "f")
    Traceback (most recent call last):
    ...
    ValueError: f: received 0.0, expected a finite number > 0
    """
    try:
        v = float(x)
    except (TypeError, ValueError):
        raise ValueError(f"{name}: received {_describe(x)}, expected a finite number > 0") from None
    if not np.isfinite(v) or v <= 0:
        raise ValueError(f"{name}: received {v!r}, expected a finite number > 0")
    return v


def as_intrinsics(K, name: str = "K") -> np.ndarray:
    """Return the camera matrix ``K`` as a float64 (3, 3) array, checked.

    ``K`` must be upper triangular with a last row ``[0, 0, 1]`` and non-zero
    focal lengths ``K[0, 0]`` and ``K[1, 1]``. The skew ``K[0, 1]`` may be
    non-zero.

    >>> float(as_intrinsics([[800, 0, 320], [0, 800, 240], [0, 0, 1]])[0, 0])
    800.0
    >>> as_intrinsics([[0, 0, 320], [0, 800, 240], [0, 0, 1]])
    Traceback (most recent call last):
    ...
    ValueError: K: received a focal length K[0, 0] = 0.0, expected a non-zero focal length
    """
    a = as_matrix(K, (3, 3), name)
    for i in (0, 1):
        if a[i, i] == 0:
            raise ValueError(
                f"{name}: received a focal length {name}[{i}, {i}] = {float(a[i, i])!r}, "
                "expected a non-zero focal length"
            )
    if a[1, 0] != 0 or a[2, 0] != 0 or a[2, 1] != 0 or a[2, 2] != 1:
        raise ValueError(
            f"{name}: received {a.tolist()}, expected an upper-triangular camera matrix "
            "[[f_u, skew, c_u], [0, f_v, c_v], [0, 0, 1]]"
        )
    return a


def as_rotation(R, name: str = "R", *, atol: float = 1e-6) -> np.ndarray:
    """Return ``R`` as a float64 (3, 3) rotation matrix, checked.

    ``R`` must be orthonormal (``R.T @ R = I`` within ``atol``) with
    determinant +1: a reflection is rejected.

    >>> as_rotation(np.eye(3)).shape
    (3, 3)
    >>> as_rotation(np.diag([1.0, 1.0, -1.0]))
    Traceback (most recent call last):
    ...
    ValueError: R: received a matrix with determinant -1, expected a rotation (determinant +1); this one is a reflection
    """
    a = as_matrix(R, (3, 3), name)
    err = float(np.max(np.abs(a.T @ a - np.eye(3))))
    if err > atol:
        raise ValueError(
            f"{name}: received a matrix with max |R^T R - I| = {err:.3g}, "
            f"expected a rotation matrix (orthonormal within {atol:g})"
        )
    det = float(np.linalg.det(a))
    if det < 0:
        raise ValueError(
            f"{name}: received a matrix with determinant {det:.3g}, "
            "expected a rotation (determinant +1); this one is a reflection"
        )
    return a


def as_dist(dist, name: str = "dist") -> np.ndarray:
    """Return an OpenCV-ordered distortion vector as float64 of length 0, 4, 5 or 8.

    ``None`` means no distortion and gives an empty array. Accepted shapes are
    ``(n,)``, ``(n, 1)`` and ``(1, n)`` with n in 4, 5, 8 (OpenCV's order:
    k1, k2, p1, p2[, k3[, k4, k5, k6]]).

    >>> as_dist(None).shape
    (0,)
    >>> as_dist([0.1, 0.01, 0, 0, 0.001]).shape
    (5,)
    >>> as_dist([0.1, 0.01, 0])
    Traceback (most recent call last):
    ...
    ValueError: dist: received 3 coefficients, expected 4, 5 or 8 in OpenCV's order (k1, k2, p1, p2[, k3[, k4, k5, k6]]) or None
    """
    if dist is None:
        return np.zeros(0)
    a = _to_float_array(dist, name)
    if a.ndim == 2 and 1 in a.shape:
        a = a.reshape(-1)
    if a.ndim != 1:
        raise ValueError(
            f"{name}: received an array of shape {a.shape}, expected a vector of "
            "4, 5 or 8 coefficients in OpenCV's order"
        )
    if a.size == 0:
        return a
    if a.size not in DIST_LENGTHS:
        raise ValueError(
            f"{name}: received {a.size} coefficients, expected 4, 5 or 8 in OpenCV's order "
            "(k1, k2, p1, p2[, k3[, k4, k5, k6]]) or None"
        )
    _check_finite(a, name)
    return a


def _as_size(x, name: str) -> tuple[float, float]:
    """A ``(width, height)`` pair of finite numbers > 0."""
    a = _to_float_array(x, name)
    if a.shape != (2,):
        raise ValueError(f"{name}: received {_describe_size(x, a)}, expected a (width, height) pair")
    return as_positive(a[0], f"{name}[0] (width)"), as_positive(a[1], f"{name}[1] (height)")


def _describe_size(x, a: np.ndarray) -> str:
    if a.ndim == 0:
        return f"the scalar {x!r}"
    return f"an array of shape {a.shape}"


_BEHIND = ("nan", "raise")


def _check_behind(behind) -> None:
    if behind not in _BEHIND:
        raise ValueError(f"behind: received {behind!r}, expected 'nan' or 'raise'")


def _behind_mask(z: np.ndarray, behind: str, name: str = "points_cam") -> np.ndarray | None:
    """Mask of points with ``z <= 0``, or None if there are none.

    Raises the documented ValueError when ``behind == "raise"``.
    """
    mask = z <= 0
    if not mask.any():
        return None
    if behind == "raise":
        bad = np.argwhere(mask)
        first = tuple(int(i) for i in bad[0])
        raise ValueError(
            f"{name}: received {bad.shape[0]} point(s) on or behind the camera (z <= 0), "
            f"the first at index {first}; expected z > 0 (pass behind='nan' to get NaN rows)"
        )
    return mask
