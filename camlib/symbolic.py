"""The stages of the course as sympy expressions, for the book to derive from.

Each function here is the symbolic twin of a numeric camlib function with the
same name (``cam2plane`` of :mod:`camlib.perspective`, ``plane2sensor`` of
:mod:`camlib.sensor`, ``pose_matrix`` of :mod:`camlib.pose`, ...). They take
sympy symbols or expressions (plain numbers work too) and return sympy
matrices or tuples of expressions, written exactly as the slides write them.
The chapters simplify, compare and ``lambdify`` them; ``tests/test_symbolic.py``
checks every one against its numeric counterpart.

:func:`symbols` returns the standard symbols of the slides, with assumptions
(lengths and scales positive, the depth ``z_c`` positive, everything else
real), so that ``sp.simplify`` can cancel what it should.

>>> import sympy as sp
>>> from camlib import symbolic as cs
>>> S = cs.symbols()
>>> cs.cam2plane(S.x_c, S.y_c, S.z_c, S.f)
(f*x_c/z_c, f*y_c/z_c, f)
>>> cs.perspective_matrix(S.f) * sp.Matrix([S.x_c, S.y_c, S.z_c, 1])
Matrix([
[  x_c],
[  y_c],
[  z_c],
[z_c/f]])
"""

from __future__ import annotations

from types import SimpleNamespace
from typing import Sequence

import sympy as sp

__all__ = [
    "symbols",
    "rotation_symbols",
    "euclidean2homogeneous",
    "homogeneous2euclidean",
    "perspective_matrix",
    "cam2plane",
    "cam2norm",
    "normalised_projection_matrix",
    "plane2sensor",
    "sensor2image",
    "pixel_size",
    "focal_lengths",
    "intrinsics_from_physical",
    "intrinsics_matrix",
    "intrinsics_matrix_3x4",
    "norm2image",
    "cam2image",
    "translation_matrix",
    "scale_matrix",
    "rotation_matrix",
    "pose_matrix",
    "world2cam",
    "rotation_x",
    "rotation_y",
    "rotation_z",
    "euler2matrix",
    "skew_matrix",
    "axis_angle2matrix",
    "global_projection_matrix",
    "collinearity",
    "brown_distort",
    "distort_opencv",
    "distort",
    "dist_slides2opencv",
    "dist_opencv2slides",
    "project",
]

_PIXEL_ORIGINS = ("corner", "centre")


# --------------------------------------------------------------------------
# symbols
# --------------------------------------------------------------------------


def rotation_symbols(name: str = "r") -> sp.Matrix:
    """The 3 x 3 matrix of real symbols ``r11 ... r33`` (the slides' R = [r_ij]).

    >>> rotation_symbols()
    Matrix([
    [r11, r12, r13],
    [r21, r22, r23],
    [r31, r32, r33]])
    """
    return sp.Matrix(3, 3, lambda i, j: sp.Symbol(f"{name}{i + 1}{j + 1}", real=True))


def symbols(n_radial: int = 3, n_tangential: int = 2) -> SimpleNamespace:
    """The standard symbols of the slides, with sensible assumptions.

    Positive: the depth ``z_c``, the focal length ``f``, the sensor size
    ``s_w, s_h``, the image size ``i_w, i_h``, the focal lengths in pixels
    ``f_u, f_v`` (and the collinearity slides' ``f_x, f_y``), the scales
    ``s_x, s_y, s_z``, the pixel size ``p_w, p_h``. Real: everything else.

    Parameters
    ----------
    n_radial, n_tangential : int
        How many of Brown's coefficients ``K_1 ... K_n`` and ``P_1 ... P_m``
        to create (attributes ``K`` and ``P``, tuples).

    Returns
    -------
    types.SimpleNamespace
        Attributes ``x_c, y_c, z_c, f, x_p, y_p, z_p, s_w, s_h, c_x, c_y,
        x_s, y_s, i_w, i_h, p_w, p_h, u, v, f_u, f_v, c_u, c_v, gamma, f_x,
        f_y, x_n, y_n, x_t, y_t, z_t, x, y, z, t_x, t_y, t_z, s_x, s_y, s_z,
        alpha``, ``r11 ... r33``, ``R`` (the matrix of ``r_ij``), ``t`` and
        ``s`` (3 x 1 matrices), ``K`` (radial), ``P`` (tangential), and
        OpenCV's ``k1 ... k6, p1, p2``.

    Examples
    --------
    >>> S = symbols()
    >>> S.z_c.is_positive, S.c_x.is_real, S.K
    (True, True, (K_1, K_2, K_3))
    """
    real = dict(real=True)
    pos = dict(positive=True)
    S = SimpleNamespace()
    # camera frame, image plane, normalised plane
    S.x_c, S.y_c = sp.symbols("x_c y_c", **real)
    S.z_c = sp.Symbol("z_c", **pos)
    S.f = sp.Symbol("f", **pos)
    S.x_p, S.y_p, S.z_p = sp.symbols("x_p y_p z_p", **real)
    S.x_n, S.y_n = sp.symbols("x_n y_n", **real)
    S.alpha = sp.Symbol("alpha", **real)
    # sensor and image
    S.s_w, S.s_h = sp.symbols("s_w s_h", **pos)
    S.c_x, S.c_y = sp.symbols("c_x c_y", **real)
    S.x_s, S.y_s = sp.symbols("x_s y_s", **real)
    S.i_w, S.i_h = sp.symbols("i_w i_h", **pos)
    S.p_w, S.p_h = sp.symbols("p_w p_h", **pos)
    S.u, S.v = sp.symbols("u v", **real)
    S.f_u, S.f_v = sp.symbols("f_u f_v", **pos)
    S.c_u, S.c_v = sp.symbols("c_u c_v", **real)
    S.gamma = sp.Symbol("gamma", **real)
    S.f_x, S.f_y = sp.symbols("f_x f_y", **pos)
    # terrain frame and pose
    S.x_t, S.y_t, S.z_t = sp.symbols("x_t y_t z_t", **real)
    S.x, S.y, S.z = sp.symbols("x y z", **real)
    S.t_x, S.t_y, S.t_z = sp.symbols("t_x t_y t_z", **real)
    S.s_x, S.s_y, S.s_z = sp.symbols("s_x s_y s_z", **pos)
    S.R = rotation_symbols()
    for i in range(3):
        for j in range(3):
            setattr(S, f"r{i + 1}{j + 1}", S.R[i, j])
    S.t = sp.Matrix([S.t_x, S.t_y, S.t_z])
    S.s = sp.Matrix([S.s_x, S.s_y, S.s_z])
    # distortion: the slides' K_i, P_j and OpenCV's names
    S.K = tuple(sp.Symbol(f"K_{i}", **real) for i in range(1, n_radial + 1))
    S.P = tuple(sp.Symbol(f"P_{j}", **real) for j in range(1, n_tangential + 1))
    S.k1, S.k2, S.k3, S.k4, S.k5, S.k6 = sp.symbols("k_1:7", **real)
    S.p1, S.p2 = sp.symbols("p_1:3", **real)
    return S


def _col(v, n: int, name: str) -> sp.Matrix:
    m = sp.Matrix(v)
    if m.shape == (1, n):
        m = m.T
    if m.shape != (n, 1):
        raise ValueError(f"{name}: received a matrix of shape {m.shape}, expected {n} entries")
    return m


def _square(M, n: int, name: str) -> sp.Matrix:
    m = sp.Matrix(M)
    if m.shape != (n, n):
        raise ValueError(f"{name}: received a matrix of shape {m.shape}, expected shape ({n}, {n})")
    return m


def _origin(pixel_origin: str) -> None:
    if pixel_origin not in _PIXEL_ORIGINS:
        raise ValueError(f"pixel_origin: received {pixel_origin!r}, expected one of {_PIXEL_ORIGINS}")


# --------------------------------------------------------------------------
# homogeneous coordinates
# --------------------------------------------------------------------------


def euclidean2homogeneous(p) -> sp.Matrix:
    """Append a 1: ``(x, y, z) -> [x, y, z, 1]^T`` (a column matrix).

    >>> euclidean2homogeneous([1, 2])
    Matrix([
    [1],
    [2],
    [1]])
    """
    m = sp.Matrix(p)
    if m.cols != 1:
        m = m.T
    return m.col_join(sp.Matrix([1]))


def homogeneous2euclidean(p) -> sp.Matrix:
    """Divide by the last entry and drop it: ``[X, Y, W]^T -> [X/W, Y/W]^T``.

    >>> import sympy as sp
    >>> a, x = sp.symbols("a x", positive=True)
    >>> homogeneous2euclidean([a * x, a])
    Matrix([[x]])
    """
    m = sp.Matrix(p)
    if m.cols != 1:
        m = m.T
    return sp.Matrix([sp.cancel(e / m[-1]) for e in m[:-1]])


# --------------------------------------------------------------------------
# Part 1: perspective projection (E1, E2)
# --------------------------------------------------------------------------


def perspective_matrix(f) -> sp.Matrix:
    r"""The slides' 4 x 4 perspective matrix P of E2.

    .. math:: P = \begin{bmatrix}1&0&0&0\\0&1&0&0\\0&0&1&0\\0&0&1/f&0\end{bmatrix}

    >>> import sympy as sp
    >>> perspective_matrix(sp.Symbol("f"))[3, 2]
    1/f
    """
    f = sp.sympify(f)
    return sp.Matrix([[1, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, 0], [0, 0, 1 / f, 0]])


def cam2plane(x, y, z, f) -> tuple:
    r"""E1: the projection onto the image plane at distance f.

    .. math:: (x_p, y_p, z_p) = (f x_c / z_c,\ f y_c / z_c,\ f)

    Parameters
    ----------
    x, y, z : sympy expression
        The point in the camera frame (metres), ``z > 0``.
    f : sympy expression
        The focal length (metres).

    Returns
    -------
    tuple of 3 expressions
        ``(x_p, y_p, z_p)`` (metres).

    >>> import sympy as sp
    >>> cam2plane(*sp.symbols("x y"), 2, 1)
    (x/2, y/2, 1)
    """
    x, y, z, f = map(sp.sympify, (x, y, z, f))
    return (f * x / z, f * y / z, f)


def cam2norm(x, y, z) -> tuple:
    """The projection onto the plane z = 1: ``(x_c / z_c, y_c / z_c)``."""
    x, y, z = map(sp.sympify, (x, y, z))
    return (x / z, y / z)


def normalised_projection_matrix() -> sp.Matrix:
    r"""The middle matrix of E8: the perspective matrix with f = 1.

    .. math:: \begin{bmatrix}1&0&0&0\\0&1&0&0\\0&0&1&0\\0&0&1&0\end{bmatrix}

    >>> normalised_projection_matrix() == perspective_matrix(1)
    True
    """
    return sp.Matrix([[1, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, 0], [0, 0, 1, 0]])


# --------------------------------------------------------------------------
# Part 2: sensor and image frames (E3 - E8)
# --------------------------------------------------------------------------


def plane2sensor(x_p, y_p, s_w, s_h, c_x, c_y) -> tuple:
    r"""E3: image-plane coordinates (metres) -> normalised sensor coordinates.

    .. math:: (x_s, y_s) = (x_p / s_w + c_x,\ y_p / s_h + c_y)

    Returns ``(x_s, y_s)`` in sensor widths and heights. The optical axis
    (``x_p = y_p = 0``) lands on the principal point:

    >>> import sympy as sp
    >>> plane2sensor(0, 0, *sp.symbols("s_w s_h c_x c_y"))
    (c_x, c_y)
    """
    x_p, y_p, s_w, s_h, c_x, c_y = map(sp.sympify, (x_p, y_p, s_w, s_h, c_x, c_y))
    return (x_p / s_w + c_x, y_p / s_h + c_y)


def sensor2image(x_s, y_s, i_w, i_h, pixel_origin: str = "corner") -> tuple:
    r"""E4: normalised sensor coordinates -> pixels.

    .. math:: (u, v) = (i_w x_s + i_w / 2,\ i_h y_s + i_h / 2)

    With ``pixel_origin="corner"`` (the slides) the origin O_i is the top-left
    corner of the sensor; with ``"centre"`` (OpenCV, camlib's K) it is the
    centre of the top-left pixel, half a pixel further in, so both
    coordinates are 1/2 smaller.

    >>> sensor2image(-0.5, -0.5, 640, 480)
    (0, 0)
    >>> sensor2image(-0.5, -0.5, 640, 480, pixel_origin="centre")
    (-1/2, -1/2)
    """
    _origin(pixel_origin)
    x_s, y_s, i_w, i_h = map(sp.sympify, (x_s, y_s, i_w, i_h))
    half = sp.Rational(1, 2) if pixel_origin == "centre" else 0
    return (i_w * x_s + i_w / 2 - half, i_h * y_s + i_h / 2 - half)


def pixel_size(s_w, s_h, i_w, i_h) -> tuple:
    """E6: the pixel size ``(p_w, p_h) = (s_w / i_w, s_h / i_h)``."""
    s_w, s_h, i_w, i_h = map(sp.sympify, (s_w, s_h, i_w, i_h))
    return (s_w / i_w, s_h / i_h)


def focal_lengths(f, s_w, s_h, i_w, i_h) -> tuple:
    """E5, E7: the focal lengths in pixels ``(f_u, f_v) = (i_w f / s_w, i_h f / s_h)``."""
    f, s_w, s_h, i_w, i_h = map(sp.sympify, (f, s_w, s_h, i_w, i_h))
    return (i_w * f / s_w, i_h * f / s_h)


def intrinsics_matrix(f_u, f_v, c_u, c_v, skew=0) -> sp.Matrix:
    r"""The 3 x 3 camera matrix K.

    .. math:: K = \begin{bmatrix}f_u&\gamma&c_u\\0&f_v&c_v\\0&0&1\end{bmatrix}
    """
    f_u, f_v, c_u, c_v, skew = map(sp.sympify, (f_u, f_v, c_u, c_v, skew))
    return sp.Matrix([[f_u, skew, c_u], [0, f_v, c_v], [0, 0, 1]])


def intrinsics_matrix_3x4(f_u, f_v, c_u, c_v, skew=0) -> sp.Matrix:
    r"""The slides' 3 x 4 form of K (E8, E10): ``[K | 0]``."""
    return intrinsics_matrix(f_u, f_v, c_u, c_v, skew).row_join(sp.zeros(3, 1))


def intrinsics_from_physical(f, s_w, s_h, c_x, c_y, i_w, i_h, pixel_origin: str = "corner") -> sp.Matrix:
    r"""E5: K from the physical parameters.

    .. math:: f_u = i_w f / s_w,\ f_v = i_h f / s_h,\ c_u = i_w (c_x + 1/2),\ c_v = i_h (c_y + 1/2)

    ``pixel_origin="centre"`` subtracts the half pixel (OpenCV's convention),
    as :func:`sensor2image` does.

    >>> intrinsics_from_physical(4, 8, 6, 0, 0, 640, 480)
    Matrix([
    [320,   0, 320],
    [  0, 320, 240],
    [  0,   0,   1]])
    """
    _origin(pixel_origin)
    f_u, f_v = focal_lengths(f, s_w, s_h, i_w, i_h)
    c_u, c_v = sensor2image(c_x, c_y, i_w, i_h, pixel_origin)
    return intrinsics_matrix(f_u, f_v, c_u, c_v)


def norm2image(x_n, y_n, K) -> tuple:
    r"""Normalised coordinates -> pixels through K: ``u = f_u x_n + \gamma y_n + c_u``, ``v = f_v y_n + c_v``."""
    K = _square(K, 3, "K")
    x_n, y_n = sp.sympify(x_n), sp.sympify(y_n)
    return (K[0, 0] * x_n + K[0, 1] * y_n + K[0, 2], K[1, 1] * y_n + K[1, 2])


def cam2image(x, y, z, K) -> tuple:
    """E5, E8: a point of the camera frame -> pixels, ``(f_u x/z + c_u, f_v y/z + c_v)``."""
    return norm2image(*cam2norm(x, y, z), K)


# --------------------------------------------------------------------------
# Part 3: the pose (E9 - E11)
# --------------------------------------------------------------------------


def translation_matrix(t) -> sp.Matrix:
    """The 4 x 4 translation T(t_x, t_y, t_z)."""
    t = _col(t, 3, "t")
    M = sp.eye(4)
    M[:3, 3] = t
    return M


def scale_matrix(s) -> sp.Matrix:
    """The 4 x 4 scale S(s_x, s_y, s_z)."""
    s = _col(s, 3, "s")
    return sp.diag(s[0], s[1], s[2], 1)


def rotation_matrix(R) -> sp.Matrix:
    """The 4 x 4 homogeneous form of a 3 x 3 rotation R."""
    R = _square(R, 3, "R")
    M = sp.eye(4)
    M[:3, :3] = R
    return M


def pose_matrix(R, t, s=(1, 1, 1)) -> sp.Matrix:
    r"""E9: the slides' pose, the 4 x 4 product T S R.

    .. math:: T S R = \begin{bmatrix} s_x r_{11} & s_x r_{12} & s_x r_{13} & t_x\\
              s_y r_{21} & \dots & & t_y\\ s_z r_{31} & \dots & & t_z\\ 0&0&0&1\end{bmatrix}

    With ``s = (1, 1, 1)`` (the default) it is the rigid pose ``[R | t]``.

    >>> S = symbols()
    >>> pose_matrix(S.R, S.t, S.s)[0, :]
    Matrix([[r11*s_x, r12*s_x, r13*s_x, t_x]])
    """
    return translation_matrix(t) * scale_matrix(s) * rotation_matrix(R)


def world2cam(x, y, z, R, t, s=(1, 1, 1)) -> sp.Matrix:
    """Terrain (world) -> camera: the first three rows of ``T S R [x y z 1]^T`` (3 x 1)."""
    X = pose_matrix(R, t, s) * sp.Matrix([x, y, z, 1])
    return X[:3, :]


def rotation_x(a) -> sp.Matrix:
    """Rotation by the angle a (radians) about the x axis."""
    c, s = sp.cos(a), sp.sin(a)
    return sp.Matrix([[1, 0, 0], [0, c, -s], [0, s, c]])


def rotation_y(a) -> sp.Matrix:
    """Rotation by the angle a (radians) about the y axis."""
    c, s = sp.cos(a), sp.sin(a)
    return sp.Matrix([[c, 0, s], [0, 1, 0], [-s, 0, c]])


def rotation_z(a) -> sp.Matrix:
    """Rotation by the angle a (radians) about the z axis."""
    c, s = sp.cos(a), sp.sin(a)
    return sp.Matrix([[c, -s, 0], [s, c, 0], [0, 0, 1]])


_ELEMENTARY = {"x": rotation_x, "y": rotation_y, "z": rotation_z}


def euler2matrix(angles: Sequence, order: str = "xyz") -> sp.Matrix:
    """The rotation matrix of three Euler angles (radians) in a named axis order.

    The convention is scipy's ``Rotation.from_euler``: lower-case axes
    (``"xyz"``) are extrinsic, rotations about the fixed axes applied in that
    order, ``R = R_z(a_3) R_y(a_2) R_x(a_1)``; upper-case (``"XYZ"``) are
    intrinsic, about the moving axes, ``R = R_X(a_1) R_Y(a_2) R_Z(a_3)``.

    >>> import sympy as sp
    >>> a, b, c = sp.symbols("a b c")
    >>> euler2matrix((a, b, c), "xyz") == rotation_z(c) * rotation_y(b) * rotation_x(a)
    True
    """
    angles = list(angles)
    if len(angles) != 3:
        raise ValueError(f"angles: received {len(angles)} angles, expected 3")
    o = order.lower() if isinstance(order, str) else ""
    if (
        len(o) != 3
        or not (order.islower() or order.isupper())
        or set(o) - set("xyz")
        or o[0] == o[1]
        or o[1] == o[2]
    ):
        raise ValueError(
            f"order: received {order!r}, expected three of x, y, z with no axis twice in a row, "
            "all lower case (extrinsic) or all upper case (intrinsic)"
        )
    mats = [_ELEMENTARY[axis](a) for axis, a in zip(order.lower(), angles)]
    if order.islower():
        return mats[2] * mats[1] * mats[0]
    return mats[0] * mats[1] * mats[2]


def skew_matrix(k) -> sp.Matrix:
    """The cross-product matrix ``[k]_x``, with ``[k]_x v = k x v``."""
    k = _col(k, 3, "k")
    return sp.Matrix([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])


def axis_angle2matrix(axis, angle) -> sp.Matrix:
    r"""Rodrigues' formula: the rotation by ``angle`` about ``axis``.

    .. math:: R = I + \sin\theta\,[k]_\times + (1 - \cos\theta)\,[k]_\times^2,\quad k = \mathrm{axis} / \lVert\mathrm{axis}\rVert

    The axis need not be a unit vector: it is divided by its norm.
    """
    k = _col(axis, 3, "axis")
    k = k / sp.sqrt(k.dot(k))
    Kx = skew_matrix(k)
    return sp.eye(3) + sp.sin(angle) * Kx + (1 - sp.cos(angle)) * Kx * Kx


def global_projection_matrix(K, R, t, s=(1, 1, 1)) -> sp.Matrix:
    r"""E10: the 3 x 4 product ``[K | 0] P_norm (T S R)``.

    ``alpha [u v 1]^T = global_projection_matrix(K, R, t, s) [x_t y_t z_t 1]^T``.
    """
    K = _square(K, 3, "K")
    K34 = K.row_join(sp.zeros(3, 1))
    return K34 * normalised_projection_matrix() * pose_matrix(R, t, s)


# --------------------------------------------------------------------------
# Part 4: the collinearity equations (E12)
# --------------------------------------------------------------------------


def collinearity(x, y, z, f_x, f_y, c_x, c_y, R, t) -> tuple:
    r"""E12: the collinearity equations, with R = [r_ij] and t = (t_x, t_y, t_z).

    .. math::
        u = f_x \frac{r_{11} x + r_{12} y + r_{13} z + t_x}{r_{31} x + r_{32} y + r_{33} z + t_z} + c_x,\quad
        v = f_y \frac{r_{21} x + r_{22} y + r_{23} z + t_y}{r_{31} x + r_{32} y + r_{33} z + t_z} + c_y

    Here ``f_x, f_y, c_x, c_y`` are pixels (OpenCV's names), as on that slide.
    Returns ``(u, v)``.

    >>> import sympy as sp
    >>> collinearity(0, 0, 2, 800, 800, 320, 240, sp.eye(3), [0, 0, 0])
    (320, 240)
    """
    R = _square(R, 3, "R")
    t = _col(t, 3, "t")
    X = sp.Matrix([x, y, z])
    num = R * X + t
    return (f_x * num[0] / num[2] + c_x, f_y * num[1] / num[2] + c_y)


# --------------------------------------------------------------------------
# Part 6: distortion (E13, E14)
# --------------------------------------------------------------------------


def brown_distort(x, y, radial: Sequence = (), tangential: Sequence = ()) -> tuple:
    r"""E13: Brown's model in the slides' general form.

    .. math::
        x_d = x (1 + \sum_i K_i r^{2i}) + (P_2 (r^2 + 2x^2) + 2 P_1 x y)(1 + \sum_{j \ge 3} P_j r^{2(j-2)})

        y_d = y (1 + \sum_i K_i r^{2i}) + (P_1 (r^2 + 2y^2) + 2 P_2 x y)(1 + \sum_{j \ge 3} P_j r^{2(j-2)})

    with ``r^2 = x^2 + y^2`` and (x, y) normalised coordinates. ``radial`` is
    ``(K_1, ..., K_n)`` (any n >= 0); ``tangential`` is ``(P_1, ..., P_m)``
    with m = 0 or m >= 2.

    >>> import sympy as sp
    >>> x, y, K1 = sp.symbols("x y K_1")
    >>> brown_distort(x, y, [K1])
    (x*(K_1*(x**2 + y**2) + 1), y*(K_1*(x**2 + y**2) + 1))
    """
    x, y = sp.sympify(x), sp.sympify(y)
    radial, tangential = list(radial), list(tangential)
    if len(tangential) == 1:
        raise ValueError("tangential: received 1 coefficient, expected none or at least 2 (P_1, P_2, ...)")
    r2 = x**2 + y**2
    radial_factor = 1 + sum((k * r2 ** (i + 1) for i, k in enumerate(radial)), sp.S.Zero)
    xd, yd = x * radial_factor, y * radial_factor
    if tangential:
        p1, p2 = tangential[:2]
        higher = 1 + sum((p * r2 ** (j + 1) for j, p in enumerate(tangential[2:])), sp.S.Zero)
        xd += (p2 * (r2 + 2 * x**2) + 2 * p1 * x * y) * higher
        yd += (p1 * (r2 + 2 * y**2) + 2 * p2 * x * y) * higher
    return (xd, yd)


def distort_opencv(x, y, dist: Sequence) -> tuple:
    r"""OpenCV's distortion of normalised coordinates, ``dist = (k1, k2, p1, p2[, k3[, k4, k5, k6]])``.

    .. math::
        x_d = x \frac{1 + k_1 r^2 + k_2 r^4 + k_3 r^6}{1 + k_4 r^2 + k_5 r^4 + k_6 r^6} + 2 p_1 x y + p_2 (r^2 + 2 x^2)

    and ``y_d`` likewise with ``p_1 (r^2 + 2 y^2) + 2 p_2 x y``.

    >>> distort_opencv(sp.Rational(1, 2), 0, [-sp.Rational(1, 5), 0, 0, 0])
    (19/40, 0)
    """
    dist = list(dist)
    if len(dist) not in (4, 5, 8):
        raise ValueError(f"dist: received {len(dist)} coefficients, expected 4, 5 or 8 (OpenCV's order)")
    dist = dist + [0] * (8 - len(dist))
    k1, k2, p1, p2, k3, k4, k5, k6 = map(sp.sympify, dist)
    x, y = sp.sympify(x), sp.sympify(y)
    r2 = x**2 + y**2
    radial = (1 + k1 * r2 + k2 * r2**2 + k3 * r2**3) / (1 + k4 * r2 + k5 * r2**2 + k6 * r2**3)
    return (
        x * radial + 2 * p1 * x * y + p2 * (r2 + 2 * x**2),
        y * radial + p1 * (r2 + 2 * y**2) + 2 * p2 * x * y,
    )


#: The same function under the numeric module's name (:func:`camlib.distort`).
distort = distort_opencv


def dist_slides2opencv(dist_slides: Sequence) -> tuple:
    """The slides' ``[K1 K2 K3 P1 P2]`` -> OpenCV's ``(k1, k2, p1, p2, k3)``."""
    d = list(dist_slides)
    if len(d) != 5:
        raise ValueError(f"dist_slides: received {len(d)} coefficients, expected 5 ([K1 K2 K3 P1 P2])")
    return (d[0], d[1], d[3], d[4], d[2])


def dist_opencv2slides(dist: Sequence) -> tuple:
    """OpenCV's ``(k1, k2, p1, p2, k3)`` -> the slides' ``[K1 K2 K3 P1 P2]``."""
    d = list(dist)
    if len(d) != 5:
        raise ValueError(f"dist: received {len(d)} coefficients, expected 5 (k1, k2, p1, p2, k3)")
    return (d[0], d[1], d[4], d[2], d[3])


# --------------------------------------------------------------------------
# the whole pipeline
# --------------------------------------------------------------------------


def project(x, y, z, K, dist=None, R=None, t=None) -> tuple:
    """The whole pipeline: a world point -> camera -> normalised -> distorted -> pixels.

    The symbolic twin of :func:`camlib.project`: ``R`` (3 x 3) and ``t`` (3)
    take the point from the world frame to the camera frame (identity and
    zero when omitted), ``dist`` is in OpenCV's order (4, 5 or 8 terms, or
    None), ``K`` the 3 x 3 camera matrix. Returns ``(u, v)``.

    >>> import sympy as sp
    >>> K = intrinsics_matrix(800, 800, 320, 240)
    >>> project(sp.Rational(1, 10), -sp.Rational(1, 20), 2, K)
    (360, 220)
    """
    R = sp.eye(3) if R is None else _square(R, 3, "R")
    t = sp.zeros(3, 1) if t is None else _col(t, 3, "t")
    Xc = R * sp.Matrix([x, y, z]) + t
    xn, yn = cam2norm(*Xc)
    if dist is not None:
        xn, yn = distort_opencv(xn, yn, dist)
    return norm2image(xn, yn, K)
