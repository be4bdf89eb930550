r"""The sensor frame (the slides' S4, S5, E3).

The sensor frame ``<O_s, X_s, Y_s>`` has its origin O_s at the sensor's
centre, X_s along X_c and Y_s along Y_c, and is *normalised*: one unit along
X_s is the sensor width ``s_w``, one unit along Y_s the sensor height ``s_h``.
The sensor therefore spans ``[-1/2, 1/2] x [-1/2, 1/2]``. The principal point
``C = (c_x, c_y)``, the orthogonal projection of the focal point onto the
sensor, is given in these units (0 when the lens is centred on the sensor).

Sizes are ``(width, height)`` pairs, as OpenCV's ``imageSize``.
"""

from __future__ import annotations

import numpy as np

from camlib._validate import _as_size, _to_float_array, as_points, as_vector

__all__ = ["plane2sensor"]


def plane2sensor(points_plane, sensor_size, principal_point=(0.0, 0.0)) -> np.ndarray:
    r"""Image-plane points (metres) to the normalised sensor frame (E3).

    Parameters
    ----------
    points_plane : array_like, shape (..., N, 3) or (..., N, 2)
        Points on the image plane in the camera frame, as :func:`camlib.cam2plane`
        returns them (``z_p = f`` is ignored), or just ``(x_p, y_p)`` (metres).
    sensor_size : (float, float)
        ``(s_w, s_h)``, the sensor width and height (metres), ``> 0``.
    principal_point : (float, float)
        ``(c_x, c_y)``, the principal point in the sensor frame (sensor widths
        and heights; 0 at the sensor's centre).

    Returns
    -------
    ndarray, shape (..., N, 2)
        ``(x_s, y_s)`` in sensor widths and heights.

    Notes
    -----
    .. math::

        (x_s, y_s) = \left(\frac{x_p}{s_w} + c_x,\ \frac{y_p}{s_h} + c_y\right)

    Examples
    --------
    >>> plane2sensor([[0.001, -0.0005, 0.004]], (0.004, 0.003), (0.01, 0.0))
    array([[ 0.26      , -0.16666667]])
    """
    a = _to_float_array(points_plane, "points_plane")
    dim = a.shape[-1] if a.ndim >= 2 and a.shape[-1] in (2, 3) else 3
    p = as_points(a, dim, "points_plane")
    s_w, s_h = _as_size(sensor_size, "sensor_size")
    c = as_vector(principal_point, 2, "principal_point", column_ok=False)
    out = p[..., :2] / np.array([s_w, s_h])
    out += c
    return out
