r"""The collinearity equations, written out (the slides' Part 4, E12, S8).

The object point, the focal point and the image point lie on one line. With
the rotation ``R = [r_ij]`` and translation ``t`` world -> camera, and the
pixel intrinsics ``f_x, f_y, c_x, c_y`` (the pinhole chapters' ``f_u, f_v,
c_u, c_v``: here, as on these slides and in OpenCV, ``c_x, c_y`` are in pixels):

.. math::

    u = f_x \frac{r_{11} x + r_{12} y + r_{13} z + t_x}{r_{31} x + r_{32} y + r_{33} z + t_z} + c_x,
    \qquad
    v = f_y \frac{r_{21} x + r_{22} y + r_{23} z + t_y}{r_{31} x + r_{32} y + r_{33} z + t_z} + c_y

The symbols of E12 are ``u, v``, the point's ``x, y, z``, the four
intrinsics, the nine ``r_ij`` and the three ``t``: 21 in all, 15 independent
once ``R`` is a rotation (3 degrees of freedom). The slides' S8 counts 18
variables (16 with ``(u, v)`` known, 13 with ``(x, y, z)`` known too); the
book checks that count.

This module writes the equations term by term, independently of the
projection pipeline ``norm2image(cam2norm(world2cam(...)))``, so that the two
can be compared.
"""

from __future__ import annotations

import numpy as np

from camlib._validate import _behind_mask, _check_behind, as_points, as_positive, as_rotation, as_vector

__all__ = ["collinearity"]


def _as_finite(x, name: str) -> float:
    try:
        if np.ndim(x) != 0:
            raise TypeError
        v = float(x)
    except (TypeError, ValueError):
        raise ValueError(f"{name}: received {x!r}, expected a finite number (pixels)") from None
    if not np.isfinite(v):
        raise ValueError(f"{name}: received {v!r}, expected a finite number (pixels)")
    return v


def collinearity(points_world, f_x, f_y, c_x, c_y, R, t, *, behind: str = "nan") -> np.ndarray:
    r"""Pixels of world points by the collinearity equations (E12).

    Parameters
    ----------
    points_world : array_like, shape (..., N, 3)
        Points ``(x, y, z)`` in the world (terrain) frame (metres).
    f_x, f_y : float
        Focal lengths (pixels), ``> 0``.
    c_x, c_y : float
        Principal point (pixels).
    R : array_like, shape (3, 3)
        Rotation world -> camera (checked).
    t : array_like, shape (3,) or (3, 1)
        Translation world -> camera (metres).
    behind : {"nan", "raise"}
        Points whose denominator ``r_31 x + r_32 y + r_33 z + t_z`` (their
        depth ``z_c``) is ``<= 0``: NaN rows (default) or a ValueError.

    Returns
    -------
    ndarray, shape (..., N, 2)
        ``(u, v)`` in pixels.

    Notes
    -----
    .. math::

        u = f_x \frac{r_{11} x + r_{12} y + r_{13} z + t_x}{r_{31} x + r_{32} y + r_{33} z + t_z} + c_x,
        \qquad
        v = f_y \frac{r_{21} x + r_{22} y + r_{23} z + t_y}{r_{31} x + r_{32} y + r_{33} z + t_z} + c_y

    Examples
    --------
    >>> collinearity([[0.1, -0.05, 0.0]], 800.0, 800.0, 320.0, 240.0, np.eye(3), [0.0, 0.0, 2.0])
    array([[360., 220.]])
    """
    _check_behind(behind)
    p = as_points(points_world, 3, "points_world")
    f_x = as_positive(f_x, "f_x")
    f_y = as_positive(f_y, "f_y")
    c_x = _as_finite(c_x, "c_x")
    c_y = _as_finite(c_y, "c_y")
    (r11, r12, r13), (r21, r22, r23), (r31, r32, r33) = as_rotation(R)
    t_x, t_y, t_z = as_vector(t, 3, "t")
    x, y, z = p[..., 0], p[..., 1], p[..., 2]

    denominator = r31 * x + r32 * y + r33 * z + t_z
    mask = _behind_mask(denominator, behind, "points_world")
    out = np.empty(p.shape[:-1] + (2,))
    with np.errstate(divide="ignore", invalid="ignore"):
        out[..., 0] = f_x * (r11 * x + r12 * y + r13 * z + t_x) / denominator + c_x
        out[..., 1] = f_y * (r21 * x + r22 * y + r23 * z + t_y) / denominator + c_y
    if mask is not None:
        out[mask] = np.nan
    return out
