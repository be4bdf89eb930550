r"""The image frame in pixels, and the camera matrix K (the slides' S6, E4-E8).

The image frame ``<O_i, u, v>`` counts pixels, ``u`` along X_s and ``v``
along Y_s, for an image of ``i_w x i_h`` pixels. The slides put O_i at the
sensor's top-left *corner* (``pixel_origin="corner"``, the default here); camlib's
``K`` elsewhere, like OpenCV's, puts pixel *centres* at whole numbers
(``pixel_origin="centre"``), which moves the principal point by half a pixel:

.. math::

    c_u^{\mathrm{corner}} = i_w (c_x + 1/2), \qquad
    c_u^{\mathrm{centre}} = i_w (c_x + 1/2) - 1/2

The camera matrix, with the skew ``gamma`` that calibration may estimate
(zero on the slides)::

    K = [[f_u, gamma, c_u],
         [0,   f_v,   c_v],
         [0,   0,     1  ]]

Sizes are ``(width, height)`` pairs: the sensor in metres, the image in pixels.
"""

from __future__ import annotations

import numpy as np

from camlib._validate import _as_size, as_intrinsics, as_points, as_positive, as_vector
from camlib.perspective import _apply_homogeneous, cam2norm, normalised_projection_matrix

__all__ = [
    "sensor2image",
    "pixel_size",
    "focal_lengths",
    "intrinsics_from_physical",
    "physical_from_intrinsics",
    "norm2image",
    "image2norm",
    "cam2image",
    "cam2image_homogeneous",
    "intrinsics_3x4",
]

_ORIGINS = {"corner": 0.0, "centre": 0.5, "center": 0.5}


def _origin_shift(pixel_origin) -> float:
    """Half a pixel for OpenCV's convention (``"centre"``), 0 for the slides' (``"corner"``)."""
    try:
        return _ORIGINS[pixel_origin]
    except (KeyError, TypeError):
        raise ValueError(
            f"pixel_origin: received {pixel_origin!r}, expected 'corner' (the slides: O_i at the "
            "top-left corner of the sensor) or 'centre' (OpenCV: pixel centres at whole numbers)"
        ) from None


def sensor2image(points_sensor, image_size, *, pixel_origin: str = "corner") -> np.ndarray:
    r"""Normalised sensor coordinates to pixels (E4).

    Parameters
    ----------
    points_sensor : array_like, shape (..., N, 2)
        ``(x_s, y_s)`` in sensor widths and heights (0 at the sensor's centre).
    image_size : (float, float)
        ``(i_w, i_h)``, the image width and height (pixels), ``> 0``.
    pixel_origin : {"corner", "centre"}
        ``"corner"``: the slides' O_i at the top-left corner of the sensor, so
        the top-left pixel spans ``[0, 1] x [0, 1]``. ``"centre"``: OpenCV's
        convention, the top-left pixel's centre at ``(0, 0)`` (half a pixel less).
        ``"center"`` is accepted too.

    Returns
    -------
    ndarray, shape (..., N, 2)
        ``(u, v)`` in pixels.

    Notes
    -----
    .. math::

        (u, v) = \left(i_w x_s + \frac{i_w}{2},\ i_h y_s + \frac{i_h}{2}\right)

    Examples
    --------
    >>> sensor2image([[0.0, 0.0], [-0.5, -0.5]], (640, 480))
    array([[320., 240.],
           [  0.,   0.]])
    >>> sensor2image([[0.0, 0.0]], (640, 480), pixel_origin="centre")
    array([[319.5, 239.5]])
    """
    shift = _origin_shift(pixel_origin)
    p = as_points(points_sensor, 2, "points_sensor")
    i_w, i_h = _as_size(image_size, "image_size")
    size = np.array([i_w, i_h])
    out = p * size
    out += size / 2 - shift
    return out


def pixel_size(sensor_size, image_size) -> tuple[float, float]:
    r"""The pixel width and height ``(p_w, p_h)`` in metres (E6).

    Parameters
    ----------
    sensor_size : (float, float)
        ``(s_w, s_h)`` (metres).
    image_size : (float, float)
        ``(i_w, i_h)`` (pixels).

    Returns
    -------
    (float, float)
        ``(p_w, p_h)`` (metres per pixel).

    Notes
    -----
    .. math::

        p_w = \frac{s_w}{i_w}, \qquad p_h = \frac{s_h}{i_h}

    The pixels are square (``p_w = p_h``) exactly when ``i_w / i_h = s_w / s_h``.

    Examples
    --------
    >>> pixel_size((0.0064, 0.0048), (640, 480))
    (1e-05, 1e-05)
    """
    s_w, s_h = _as_size(sensor_size, "sensor_size")
    i_w, i_h = _as_size(image_size, "image_size")
    return s_w / i_w, s_h / i_h


def focal_lengths(f, sensor_size, image_size) -> tuple[float, float]:
    r"""The horizontal and vertical focal lengths ``(f_u, f_v)`` in pixels (E5, E7).

    Parameters
    ----------
    f : float
        Focal length (metres), ``> 0``.
    sensor_size : (float, float)
        ``(s_w, s_h)`` (metres).
    image_size : (float, float)
        ``(i_w, i_h)`` (pixels).

    Returns
    -------
    (float, float)
        ``(f_u, f_v)`` (pixels).

    Notes
    -----
    .. math::

        f_u = \frac{i_w}{s_w} f = \frac{f}{p_w}, \qquad f_v = \frac{i_h}{s_h} f = \frac{f}{p_h}

    Examples
    --------
    >>> focal_lengths(0.008, (0.0064, 0.0048), (640, 480))
    (800.0, 800.0)
    """
    f = as_positive(f, "f")
    s_w, s_h = _as_size(sensor_size, "sensor_size")
    i_w, i_h = _as_size(image_size, "image_size")
    return i_w * f / s_w, i_h * f / s_h


def intrinsics_from_physical(
    f, sensor_size, image_size, principal_point=(0.0, 0.0), *, pixel_origin: str = "corner"
) -> np.ndarray:
    r"""The camera matrix K from the physical camera (E5).

    Parameters
    ----------
    f : float
        Focal length (metres), ``> 0``.
    sensor_size : (float, float)
        ``(s_w, s_h)`` (metres).
    image_size : (float, float)
        ``(i_w, i_h)`` (pixels).
    principal_point : (float, float)
        ``(c_x, c_y)`` in the normalised sensor frame (sensor widths and
        heights, 0 at the sensor's centre).
    pixel_origin : {"corner", "centre"}
        ``"corner"`` (default) follows the slides; ``"centre"`` gives OpenCV's
        ``K``, whose ``c_u, c_v`` are half a pixel smaller.

    Returns
    -------
    ndarray, shape (3, 3)
        ``K = [[f_u, 0, c_u], [0, f_v, c_v], [0, 0, 1]]`` (pixels).

    Notes
    -----
    .. math::

        f_u = \frac{i_w f}{s_w}, \quad f_v = \frac{i_h f}{s_h}, \quad
        c_u = i_w \left(c_x + \tfrac12\right), \quad c_v = i_h \left(c_y + \tfrac12\right)

    with ``1/2`` subtracted from ``c_u, c_v`` for ``pixel_origin="centre"``.

    Examples
    --------
    >>> intrinsics_from_physical(0.008, (0.0064, 0.0048), (640, 480))
    array([[800.,   0., 320.],
           [  0., 800., 240.],
           [  0.,   0.,   1.]])
    """
    shift = _origin_shift(pixel_origin)
    f_u, f_v = focal_lengths(f, sensor_size, image_size)
    i_w, i_h = _as_size(image_size, "image_size")
    c_x, c_y = as_vector(principal_point, 2, "principal_point", column_ok=False)
    K = np.eye(3)
    K[0, 0], K[1, 1] = f_u, f_v
    K[0, 2] = i_w * (c_x + 0.5) - shift
    K[1, 2] = i_h * (c_y + 0.5) - shift
    return K


def physical_from_intrinsics(
    K,
    sensor_size,
    image_size,
    *,
    pixel_origin: str = "corner",
    both: bool = False,
    rtol: float = 1e-9,
):
    r"""The focal length (metres) and principal point of K, for a given sensor: E5 inverted.

    Parameters
    ----------
    K : array_like, shape (3, 3)
        Camera matrix with zero skew and positive focal lengths (pixels).
    sensor_size : (float, float)
        ``(s_w, s_h)`` (metres).
    image_size : (float, float)
        ``(i_w, i_h)`` (pixels).
    pixel_origin : {"corner", "centre"}
        The convention ``K`` was written in (see :func:`intrinsics_from_physical`).
    both : bool
        Return the two focal lengths that ``f_u`` and ``f_v`` imply, as a pair
        ``(f_from_u, f_from_v)``, instead of raising when they differ.
    rtol : float
        Relative tolerance within which the two focal lengths must agree.

    Returns
    -------
    f : float, or (float, float) if ``both``
        Focal length (metres): ``f = f_u s_w / i_w = f_v s_h / i_h``.
    principal_point : (float, float)
        ``(c_x, c_y)`` in sensor widths and heights.

    Raises
    ------
    ValueError
        If ``K`` has a skew (the physical model has none), a non-positive focal
        length, or (unless ``both``) if ``f_u`` and ``f_v`` imply different
        focal lengths for this sensor: the pixels' aspect ratio does not match
        ``(s_w / i_w) / (s_h / i_h)``.

    Notes
    -----
    .. math::

        f = \frac{f_u s_w}{i_w} = \frac{f_v s_h}{i_h}, \qquad
        c_x = \frac{c_u}{i_w} - \frac12, \qquad c_y = \frac{c_v}{i_h} - \frac12

    (with ``c_u + 1/2`` and ``c_v + 1/2`` for ``pixel_origin="centre"``).

    Examples
    --------
    >>> K = [[800.0, 0, 336], [0, 800, 240], [0, 0, 1]]
    >>> f, (c_x, c_y) = physical_from_intrinsics(K, (0.0064, 0.0048), (640, 480))
    >>> round(f, 12), round(c_x, 12), round(c_y, 12)
    (0.008, 0.025, 0.0)
    """
    shift = _origin_shift(pixel_origin)
    K = as_intrinsics(K)
    s_w, s_h = _as_size(sensor_size, "sensor_size")
    i_w, i_h = _as_size(image_size, "image_size")
    f_u, f_v, skew = float(K[0, 0]), float(K[1, 1]), float(K[0, 1])
    if f_u <= 0 or f_v <= 0:
        raise ValueError(f"K: received focal lengths f_u = {f_u!r}, f_v = {f_v!r}, expected both > 0")
    if abs(skew) > rtol * f_u:
        raise ValueError(
            f"K: received a skew K[0, 1] = {skew!r}, expected 0: the physical camera of the "
            "slides has no skew"
        )
    f_from_u = f_u * s_w / i_w
    f_from_v = f_v * s_h / i_h
    c_x = (float(K[0, 2]) + shift) / i_w - 0.5
    c_y = (float(K[1, 2]) + shift) / i_h - 0.5
    if both:
        return (f_from_u, f_from_v), (c_x, c_y)
    if abs(f_from_u - f_from_v) > rtol * max(f_from_u, f_from_v):
        raise ValueError(
            f"K: received f_u = {f_u!r} and f_v = {f_v!r} px, which imply focal lengths "
            f"{f_from_u!r} m and {f_from_v!r} m for the sensor {s_w!r} x {s_h!r} m of "
            f"{i_w!r} x {i_h!r} px; expected one focal length (f_u / f_v = {i_w * s_h / (i_h * s_w)!r}); "
            "pass both=True to get the two"
        )
    return 0.5 * (f_from_u + f_from_v), (c_x, c_y)


def _norm2image(p: np.ndarray, K: np.ndarray) -> np.ndarray:
    """norm2image without input checks (NaN rows pass through)."""
    # one column at a time, in the order of the formula (faster than p @ K[:2, :2].T here)
    out = np.empty(p.shape[:-1] + (2,))
    u, v = out[..., 0], out[..., 1]
    np.multiply(p[..., 0], K[0, 0], out=u)
    if K[0, 1] != 0:
        u += K[0, 1] * p[..., 1]
    u += K[0, 2]
    np.multiply(p[..., 1], K[1, 1], out=v)
    v += K[1, 2]
    return out


def norm2image(points_norm, K) -> np.ndarray:
    r"""Normalised image coordinates to pixels: apply the camera matrix K.

    Parameters
    ----------
    points_norm : array_like, shape (..., N, 2)
        ``(x, y) = (x_c / z_c, y_c / z_c)``, on the plane ``z = 1`` (dimensionless).
    K : array_like, shape (3, 3)
        Camera matrix (pixels), skew ``K[0, 1]`` allowed.

    Returns
    -------
    ndarray, shape (..., N, 2)
        ``(u, v)`` in pixels, in the convention ``K`` was written in.

    Notes
    -----
    E5, with the skew ``gamma = K[0, 1]``:

    .. math::

        u = f_u x + \gamma y + c_u, \qquad v = f_v y + c_v

    Examples
    --------
    >>> K = [[800.0, 0, 320], [0, 800, 240], [0, 0, 1]]
    >>> norm2image([[0.05, -0.025]], K)
    array([[360., 220.]])
    """
    p = as_points(points_norm, 2, "points_norm")
    return _norm2image(p, as_intrinsics(K))


def image2norm(pixels, K) -> np.ndarray:
    r"""Pixels to normalised image coordinates: the exact inverse of :func:`norm2image`.

    Parameters
    ----------
    pixels : array_like, shape (..., N, 2)
        ``(u, v)`` in pixels.
    K : array_like, shape (3, 3)
        Camera matrix (pixels), skew allowed.

    Returns
    -------
    ndarray, shape (..., N, 2)
        ``(x, y)`` on the plane ``z = 1``.

    Notes
    -----
    .. math::

        y = \frac{v - c_v}{f_v}, \qquad x = \frac{u - c_u - \gamma y}{f_u}

    Examples
    --------
    >>> K = [[800.0, 0, 320], [0, 800, 240], [0, 0, 1]]
    >>> image2norm([[360.0, 220.0]], K)
    array([[ 0.05 , -0.025]])
    """
    p = as_points(pixels, 2, "pixels")
    K = as_intrinsics(K)
    out = np.empty_like(p)
    y = out[..., 1]
    np.subtract(p[..., 1], K[1, 2], out=y)
    y /= K[1, 1]
    x = out[..., 0]
    np.subtract(p[..., 0], K[0, 2], out=x)
    if K[0, 1] != 0:
        x -= K[0, 1] * y
    x /= K[0, 0]
    return out


def cam2image(points_cam, K, *, behind: str = "nan") -> np.ndarray:
    r"""Camera-frame points to pixels: the slides' "pinhole relative projection" (E8).

    Parameters
    ----------
    points_cam : array_like, shape (..., N, 3)
        Points in the camera frame (metres).
    K : array_like, shape (3, 3)
        Camera matrix (pixels).
    behind : {"nan", "raise"}
        Points with ``z_c <= 0``: NaN rows (default) or a ValueError.

    Returns
    -------
    ndarray, shape (..., N, 2)
        ``(u, v)`` in pixels.

    Notes
    -----
    .. math::

        (u, v) = \left(f_u \frac{x_c}{z_c} + \gamma \frac{y_c}{z_c} + c_u,\
                       f_v \frac{y_c}{z_c} + c_v\right)

    :func:`cam2image_homogeneous` computes the same through the slides' matrices.

    Examples
    --------
    >>> K = [[800.0, 0, 320], [0, 800, 240], [0, 0, 1]]
    >>> cam2image([[0.1, -0.05, 2.0]], K)
    array([[360., 220.]])
    """
    K = as_intrinsics(K)
    return _norm2image(cam2norm(points_cam, behind=behind), K)


def intrinsics_3x4(K) -> np.ndarray:
    r"""The slides' 3x4 intrinsic matrix ``K_{3x4} = [K | 0]`` (E8, E10).

    Parameters
    ----------
    K : array_like, shape (3, 3)
        Camera matrix (pixels).

    Returns
    -------
    ndarray, shape (3, 4)

    Notes
    -----
    .. math::

        K_{3 \times 4} = \begin{bmatrix} f_u & \gamma & c_u & 0 \\ 0 & f_v & c_v & 0 \\
            0 & 0 & 1 & 0 \end{bmatrix}

    Examples
    --------
    >>> intrinsics_3x4([[800.0, 0, 320], [0, 800, 240], [0, 0, 1]])
    array([[800.,   0., 320.,   0.],
           [  0., 800., 240.,   0.],
           [  0.,   0.,   1.,   0.]])
    """
    K = as_intrinsics(K)
    return np.hstack([K, np.zeros((3, 1))])


def cam2image_homogeneous(points_cam, K, *, behind: str = "nan") -> np.ndarray:
    r"""E8 literally: ``alpha [u v 1]^T = K_{3x4} P_{norm} [x_c y_c z_c 1]^T``.

    The same result as :func:`cam2image`, through the slides' homogeneous
    matrices, for the book and the tests.

    Parameters
    ----------
    points_cam : array_like, shape (..., N, 3)
        Points in the camera frame (metres).
    K : array_like, shape (3, 3)
        Camera matrix (pixels).
    behind : {"nan", "raise"}
        Points with ``z_c <= 0``: NaN rows (default) or a ValueError.

    Returns
    -------
    ndarray, shape (..., N, 2)
        ``(u, v)`` in pixels.

    Notes
    -----
    .. math::

        \alpha \begin{bmatrix} u \\ v \\ 1 \end{bmatrix} =
        \begin{bmatrix} f_u & 0 & c_u & 0 \\ 0 & f_v & c_v & 0 \\ 0 & 0 & 1 & 0 \end{bmatrix}
        \begin{bmatrix} 1 & 0 & 0 & 0 \\ 0 & 1 & 0 & 0 \\ 0 & 0 & 1 & 0 \\ 0 & 0 & 1 & 0 \end{bmatrix}
        \begin{bmatrix} x_c \\ y_c \\ z_c \\ 1 \end{bmatrix}, \qquad \alpha = z_c

    Examples
    --------
    >>> K = [[800.0, 0, 320], [0, 800, 240], [0, 0, 1]]
    >>> cam2image_homogeneous([[0.1, -0.05, 2.0]], K)
    array([[360., 220.]])
    """
    return _apply_homogeneous(intrinsics_3x4(K) @ normalised_projection_matrix(), points_cam, behind)
