r"""Undistortion: the exact inverse of the lens distortion; whole images.

:mod:`camlib.distortion` moves an ideal normalised point ``(x, y)`` to its
distorted position ``(x_d, y_d)`` with Brown's model (slides E13, E14; OpenCV's
4, 5 or 8 terms). A photograph only gives distorted points, so to back-project
a pixel, or to calibrate, the model has to be run backwards: given
``(x_d, y_d)``, find the ``(x, y)`` with

.. math::

    x \, g(r^2) + 2 p_1 x y + p_2 (r^2 + 2 x^2) &= x_d \\
    y \, g(r^2) + p_1 (r^2 + 2 y^2) + 2 p_2 x y &= y_d,
    \qquad r^2 = x^2 + y^2,
    \qquad g = \frac{1 + k_1 r^2 + k_2 r^4 + k_3 r^6}{1 + k_4 r^2 + k_5 r^4 + k_6 r^6}.

The equations have no closed-form solution. OpenCV's ``cv2.undistortPoints``
runs a fixed number (5) of fixed-point steps
:math:`x \leftarrow (x_d - \text{tangential}(x)) / g(r^2)`, which stops short
of the solution on a strongly distorted lens (0.3 px off with ``k1 = -0.35``).
:func:`undistort` instead runs Newton's method with the analytic Jacobian of
the distortion and stops only when the residual
:math:`\max(|x_d(x) - x_d|, |y_d(x) - y_d|)` of *every* point is below a
tolerance (``1e-14`` by default, in normalised units): the result is the exact
inverse, to rounding.

**Where the inverse exists.** The distortion folds the plane onto itself
where the determinant of its Jacobian :math:`J` changes sign; beyond a fold,
a distorted point has two preimages (or none). camlib's domain is the
star-shaped region around the centre on which :math:`\det J > 0` along the
whole segment from the centre: a point :math:`r\,\mathbf{u}` (unit direction
:math:`\mathbf{u} = (\cos\theta, \sin\theta)`) belongs to it when
:math:`\det J(t\,\mathbf{u}) > 0` for every :math:`0 \le t \le r`. The full
model (radial and tangential) decides it. Writing :math:`g' = dg/d(r^2)`,
:math:`\rho(r) = r\, g(r^2)` (the radial map along a ray, :math:`\rho' = g + 2 r^2 g'`)
and expanding :math:`\det J = J_{xx} J_{yy} - J_{xy}^2` in polar coordinates
(the :math:`g'^2` terms cancel), the determinant depends on the direction
only through the component :math:`\sigma` of the tangential vector
:math:`(p_2, p_1)` along :math:`\mathbf{u}`:

.. math::

    \det J = g\,\rho' + 4 \sigma r\,(2 g + r^2 g') + 4 r^2 (4 \sigma^2 - p_1^2 - p_2^2),
    \qquad \sigma = p_2 \cos\theta + p_1 \sin\theta.

Without tangential terms this is :math:`g \rho'`: the lens folds where
:math:`\rho` stops increasing, at the same radius :math:`r_{max}` in every
direction, and distorted radii beyond :math:`\rho(r_{max})` have no preimage.
With them, the fold radius :math:`r_f(\sigma)` differs from one direction to
the next (for k1 = -0.35, p1 = 0.002, p2 = -0.003 from 0.9657 to 0.9863
against the radial 0.9759), and so does how far the lens reaches. Multiplied
by :math:`D^3` (the rational model's denominator cubed, positive before its
first pole), :math:`\det J` is a polynomial in :math:`r` for each
:math:`\sigma`, so :math:`r_f(\sigma)` is its smallest positive root (or the
pole), found exactly from the companion matrix. A solution is accepted when
it lies inside the fold radius of its own direction; a radius
:math:`r_{inner}` below which every direction is inside (the first root of
:math:`q_0 \mp |p| q_1`, see :func:`_domain`) accepts the bulk of the points
by one comparison. Points that cannot be undistorted raise
:class:`camlib.ConvergenceError` (saying where, in their direction, the
fold's image lies), or become NaN with ``on_failure="nan"``.

**How it is computed.** All points are iterated at once, as numpy arrays. The
first guess inverts the radial part with a polynomial in :math:`r_d^2`, fitted
once per lens and range from the forward model and cached, then removes the
tangential shift of that guess once,
:math:`\mathbf{x}_0 = R^{-1}(\mathbf{x}_d - t(R^{-1}(\mathbf{x}_d)))`
(about 3e-5 off on the benchmark's lens); near the fold, where the inverse is
not smooth, it is one fixed-point step of the radial part,
:math:`\mathbf{x}_d / g(r_d^2)`. Every pass then evaluates the residual and,
for the points not yet converged, the Jacobian of the distortion (the model
of :mod:`camlib.distortion`, in one fused in-place kernel, checked against
that module's kernels by the tests) and takes the step
:math:`\mathbf{x} \leftarrow \mathbf{x} - J^{-1} (\mathbf{x}_d(\mathbf{x}) - \mathbf{x}_d)`.
Converged points leave the iteration; a step that makes a residual grow,
lands where :math:`\det J \le 0`, or goes beyond every direction's fold, is
halved. Points that still fail get a second chance from the exact solution
of the radial part (found by bisection inside the fold), which rescues
strongly distorted points next to the fold.

Where the data lie well inside the fold, the lens has no rational part and
the tolerance is absolute (the usual case), a fixed sequence runs first,
without bookkeeping (:func:`_fast_passes`): the first guess, one Newton step,
a chord step with the same Jacobian, and the residual. Its points are
accepted by the same rule (residual within the tolerance, in the invertible
region); the others get one more Newton step, then the general iteration
above. On the benchmark's lens (k1 = -0.35, ``bench/bench_undistort.py``)
that takes every point from 66 px of distortion to a residual below 1e-14,
about 1e-11 px, with no fallback.

Those passes are about 116 numpy calls, each moving arrays of the input's size
through the caches. Where numba is installed, inputs of at least
:data:`camlib._undistort_kernel.MIN_POINTS` points run them instead as one
compiled loop over the points (:mod:`camlib._undistort_kernel`, the same
sequence, with the exact square of the radial inverse in the tangential
correction). The kernel vouches for a point only when its residual is within
the tolerance and it lies inside ``r_inner``; every other point is checked and,
if need be, solved again exactly as after the numpy passes. ``CAMLIB_JIT=0``
in the environment turns the kernel off.
"""

from __future__ import annotations

import functools
import threading
from typing import NamedTuple

import numpy as np

from camlib._validate import (
    ConvergenceError,
    _describe,
    _to_float_array,
    as_dist,
    as_intrinsics,
    as_matrix,
    as_points,
    as_positive,
)
from camlib import _undistort_kernel
from camlib.distortion import _coefficients, _distort_xy

__all__ = ["undistort", "undistort_points", "undistort_image"]

#: Default tolerance of :func:`undistort` on the residual, in normalised units
#: (a distorted point with |x_d| + |y_d| > 1 gets ``tol * (|x_d| + |y_d|)``).
DEFAULT_TOL = 1e-14
#: Default largest number of Newton steps of :func:`undistort`.
DEFAULT_MAX_ITER = 30

# Why a point failed (internal status codes).
_OK, _NOT_CONVERGED, _SINGULAR, _FOLDED = 0, 1, 2, 3

_INTERPOLATIONS = ("nearest", "linear", "cubic", "lanczos4")


# ---------------------------------------------------------------------------
# The invertible radius of a lens
# ---------------------------------------------------------------------------


@functools.lru_cache(maxsize=64)
def _fold_radius(coeffs: tuple[float, ...]) -> tuple[float, float]:
    r"""Undistorted radius where the radial distortion folds, and its image.

    Returns ``(r_max, rho_max)``: the smallest radius ``r > 0`` at which
    :math:`\rho(r) = r\, N(r^2) / D(r^2)` stops increasing (a root of the
    numerator of :math:`d\rho/dr`, :math:`N D + 2 s (N' D - N D')` with
    :math:`s = r^2`) or hits a pole (a root of :math:`D`), and
    :math:`\rho(r_{max})`. Both are ``inf`` when the radial distortion is
    monotonic for all radii. Tangential terms are not taken into account:
    this is the radial fold, used for the first guess and the messages of a
    radial lens; the invertible region of the full model is :func:`_domain`.
    """
    d = np.asarray(coeffs, dtype=np.float64)
    k1, k2 = d[0], d[1]
    k3 = d[4] if d.size >= 5 else 0.0
    k4, k5, k6 = (d[5], d[6], d[7]) if d.size == 8 else (0.0, 0.0, 0.0)
    P = np.polynomial.polynomial
    num = np.array([1.0, k1, k2, k3])
    den = np.array([1.0, k4, k5, k6])
    dnum = P.polyder(num)
    dden = P.polyder(den)
    # d rho / dr = [N D + 2 s (N' D - N D')] / D^2
    cross = P.polysub(P.polymul(dnum, den), P.polymul(num, dden))
    slope = P.polyadd(P.polymul(num, den), 2.0 * P.polymulx(cross))

    def smallest_positive_root(c):
        c = np.asarray(c, dtype=np.float64)
        # Drop leading (highest-degree) coefficients that are negligible next to
        # the others: dividing by them (a denormal k3, say) overflows the
        # companion matrix, and the roots they would add lie beyond s ~ 1e4,
        # far outside any lens's field of view.
        while c.size > 1 and abs(c[-1]) <= 1e-13 * np.max(np.abs(c[:-1])):
            c = c[:-1]
        if c.size <= 1:
            return np.inf
        roots = P.polyroots(c)
        roots = roots[np.isfinite(roots)]
        real = roots.real[(np.abs(roots.imag) <= 1e-9 * np.maximum(1.0, np.abs(roots))) & (roots.real > 0)]
        return float(real.min()) if real.size else np.inf

    with np.errstate(all="ignore"):
        s_fold = smallest_positive_root(slope)
        s_pole = smallest_positive_root(den)
        s = min(s_fold, s_pole)
        if not np.isfinite(s):
            return np.inf, np.inf
        r = float(np.sqrt(s))
        # At a pole (before any fold) r g(r^2) grows without bound.
        rho = np.inf if s_pole <= s_fold else float(r * P.polyval(s, num) / P.polyval(s, den))
    return r, float(rho) if np.isfinite(rho) else np.inf


def _smallest_positive_root(c) -> float:
    """The smallest positive real root of the polynomial ``c`` (ascending powers), or ``inf``."""
    c = np.asarray(c, dtype=np.float64)
    P = np.polynomial.polynomial
    # Drop leading (highest-degree) coefficients that are negligible next to the
    # others (a denormal k3, say): dividing by them overflows the companion
    # matrix, and the roots they would add lie far outside any field of view.
    while c.size > 1 and abs(c[-1]) <= 1e-13 * np.max(np.abs(c[:-1])):
        c = c[:-1]
    if c.size <= 1:
        return np.inf
    with np.errstate(all="ignore"):
        roots = P.polyroots(c)
    roots = roots[np.isfinite(roots)]
    real = roots.real[(np.abs(roots.imag) <= 1e-9 * np.maximum(1.0, np.abs(roots))) & (roots.real > 0)]
    return float(real.min()) if real.size else np.inf


class _Domain(NamedTuple):
    """Where the full distortion (radial and tangential) is invertible; see :func:`_domain`."""

    p: float  # |(p2, p1)|, the size of the tangential distortion
    q0: np.ndarray  # det J D^3 along a ray = q0(r) + sigma q1(r) + sigma^2 q2(r) (ascending powers of r)
    q1: np.ndarray
    q2: np.ndarray
    r_pole: float  # the first pole of the rational model (inf: none)
    r_inner: float  # every |x| < r_inner is in the domain, in every direction
    r_guard: float  # beyond it no direction is in the domain (the iteration's guard; inf: no fold)


def _in_r(c: np.ndarray) -> np.ndarray:
    """A polynomial in s = r^2 (ascending) as a polynomial in r."""
    out = np.zeros(2 * c.size - 1)
    out[::2] = c
    return out


@functools.lru_cache(maxsize=64)
def _domain(coeffs: tuple[float, ...]) -> _Domain:
    r"""The invertible region of a lens: the fold of the full model along each ray.

    Along the ray :math:`\mathbf{x} = r\,(\cos\theta, \sin\theta)` the
    determinant of the Jacobian of the distortion is (derived in the module's
    text, checked in ``tests/test_undistortion.py``)

    .. math::

        \det J = g\,\rho' + 4 \sigma r\,(2 g + r^2 g') + 4 r^2 (4 \sigma^2 - |p|^2),
        \qquad \sigma = p_2 \cos\theta + p_1 \sin\theta,

    with :math:`\rho' = g + 2 r^2 g'` and :math:`g' = dg/d(r^2)`. With
    :math:`g = N/D`, :math:`\det J\, D^3 = q_0(r) + \sigma q_1(r) + \sigma^2 q_2(r)`,
    polynomials in ``r``:

    .. math::

        q_0 = N (N D + 2 r^2 M) - 4 r^2 D^3 |p|^2, \quad
        q_1 = 4 r D (2 N D + r^2 M), \quad
        q_2 = 16 r^2 D^3, \qquad M = N' D - N D'.

    Returns the three polynomials, the first pole of ``D`` and two radii:
    ``r_inner``, below which :math:`\det J > 0` in *every* direction (the
    first positive root of :math:`q_0 \mp |p| q_1`: for
    :math:`|\sigma| \le |p|` the determinant is at least the smaller of the
    two, as :math:`q_2 \ge 0`), and ``r_guard``, the largest fold radius over
    33 directions, 1 % enlarged (a guard for Newton's iterates only; the
    acceptance of a solution uses the exact fold of its own direction,
    :func:`_fold_radii`).
    """
    d = np.asarray(coeffs, dtype=np.float64)
    k1, k2 = d[0], d[1]
    p1, p2 = d[2], d[3]
    k3 = d[4] if d.size >= 5 else 0.0
    k4, k5, k6 = (d[5], d[6], d[7]) if d.size == 8 else (0.0, 0.0, 0.0)
    P = np.polynomial.polynomial
    N = np.array([1.0, k1, k2, k3])
    D = np.array([1.0, k4, k5, k6])
    M = P.polysub(P.polymul(P.polyder(N), D), P.polymul(N, P.polyder(D)))
    s = np.array([0.0, 1.0])  # s = r^2, in powers of s
    pp = float(np.hypot(p1, p2))
    D3 = P.polymul(P.polymul(D, D), D)
    q0 = _in_r(P.polysub(P.polymul(N, P.polyadd(P.polymul(N, D), 2.0 * P.polymul(s, M))),
                         4.0 * pp * pp * P.polymul(s, D3)))
    q1 = 4.0 * P.polymulx(_in_r(P.polymul(D, P.polyadd(2.0 * P.polymul(N, D), P.polymul(s, M)))))
    q2 = 16.0 * _in_r(P.polymul(s, D3))
    r_pole = _smallest_positive_root(_in_r(D))
    r_inner = min(_smallest_positive_root(P.polysub(q0, pp * q1)),
                  _smallest_positive_root(P.polyadd(q0, pp * q1)), r_pole)
    dom = _Domain(pp, q0, q1, q2, r_pole, r_inner, np.inf)
    folds = _fold_radii(dom, np.linspace(-pp, pp, 33))
    r_guard = float(folds.max()) * 1.01 if np.all(np.isfinite(folds)) else np.inf
    return dom._replace(r_guard=r_guard)


def _fold_radii(dom: _Domain, sigma) -> np.ndarray:
    r"""The fold radius of each direction ``sigma`` (:math:`p_2 \cos\theta + p_1 \sin\theta`).

    The smallest positive root of :math:`q_0 + \sigma q_1 + \sigma^2 q_2`
    (:func:`_domain`), or the pole if nearer, or ``inf``: the points
    :math:`r (\cos\theta, \sin\theta)` with ``r`` below it are exactly those
    with :math:`\det J > 0` on the whole segment from the centre. The roots
    are the eigenvalues of the polynomials' companion matrices, all at once.
    """
    sigma = np.atleast_1d(np.asarray(sigma, dtype=np.float64))
    n = max(dom.q0.size, dom.q1.size, dom.q2.size)
    C = np.zeros((sigma.size, n))
    C[:, : dom.q0.size] += dom.q0
    C[:, : dom.q1.size] += sigma[:, None] * dom.q1
    C[:, : dom.q2.size] += (sigma * sigma)[:, None] * dom.q2
    # Trim the leading coefficients negligible for every direction (see _smallest_positive_root).
    while n > 1 and np.all(np.abs(C[:, n - 1]) <= 1e-13 * np.max(np.abs(C[:, : n - 1]), axis=1)):
        n -= 1
    out = np.full(sigma.size, dom.r_pole)
    if n <= 1:
        return out
    deg = n - 1
    lead = C[:, deg]
    ok = lead != 0.0
    comp = np.zeros((int(ok.sum()), deg, deg))
    comp[:, 1:, :-1] = np.eye(deg - 1) if deg > 1 else 0.0
    comp[:, :, -1] = -C[ok, :deg] / lead[ok, None]
    with np.errstate(all="ignore"):
        roots = np.linalg.eigvals(comp) if comp.shape[0] else np.zeros((0, deg))
    real = (np.abs(roots.imag) <= 1e-9 * np.maximum(1.0, np.abs(roots))) & (roots.real > 0)
    smallest = np.where(real, roots.real, np.inf).min(axis=1, initial=np.inf)
    out[ok] = np.minimum(smallest, dom.r_pole)
    return out


def _in_domain(x, y, dom: _Domain, c) -> np.ndarray:
    """Whether each ``(x, y)`` lies in the lens's invertible region (:func:`_domain`)."""
    r2 = x * x + y * y
    ok = r2 < dom.r_inner * dom.r_inner
    j = np.flatnonzero(~ok)
    if j.size:
        r = np.sqrt(r2[j])
        p1, p2 = c[3], c[4]
        with np.errstate(invalid="ignore", divide="ignore"):
            sigma = np.where(r > 0, (p2 * x[j] + p1 * y[j]) / r, 0.0)
        fin = np.isfinite(sigma)
        folds = np.zeros(j.size)
        folds[fin] = _fold_radii(dom, sigma[fin])
        ok[j] = r < folds
    return ok


# ---------------------------------------------------------------------------
# The kernel: vectorised Newton on flat arrays, unchecked
# ---------------------------------------------------------------------------

#: Points per block of the kernel: bounds the workspace (22 rows of float64, 11 MB).
_BLOCK = 1 << 16
_N_TMP = 14  # rows of the workspace used by _newton_increment
_RETIRE = 2  # converged points leave the working set once they are >= 1 / _RETIRE of it


def _residual(W, m, x, y, xd, yd, c):
    """The residual ``distort(x, y) - (x_d, y_d)`` in place: the first half of :func:`_newton_increment`.

    Returns views into ``W``: ``(fx, fy, r2)``; leaves ``x^2, y^2, x y, g, 2 g'``
    (and ``h`` with tangential terms) in ``W`` for :func:`_jacobian_step`.
    """
    k1, k2, k3, p1, p2, k4, k5, k6, rational = c
    xx, yy, xy, r2, g, gp, fx, fy, a, b, d, t, det = (W[i, :m] for i in range(13))
    np.multiply(x, x, out=xx)
    np.multiply(y, y, out=yy)
    np.multiply(x, y, out=xy)
    np.add(xx, yy, out=r2)
    # g = N(r^2) = 1 + k1 r^2 + k2 r^4 + k3 r^6 and gp = 2 N'(r^2), by Horner's rule
    np.multiply(r2, k3, out=g)
    g += k2
    g *= r2
    g += k1
    g *= r2
    g += 1.0
    np.multiply(r2, 6.0 * k3, out=gp)
    gp += 4.0 * k2
    gp *= r2
    gp += 2.0 * k1
    if rational:
        # g = N / D and g' = (N' D - N D') / D^2
        D, Dp = W[13, :m], t
        np.multiply(r2, k6, out=D)
        D += k5
        D *= r2
        D += k4
        D *= r2
        D += 1.0
        g /= D
        np.multiply(r2, 6.0 * k6, out=Dp)
        Dp += 4.0 * k5
        Dp *= r2
        Dp += 2.0 * k4
        Dp *= g
        gp -= Dp
        gp /= D
    tangential = p1 != 0.0 or p2 != 0.0
    if tangential:
        # h = g + u, u = 2 p1 y + 2 p2 x
        h = W[13, :m]
        np.multiply(y, 2.0 * p1, out=h)
        np.multiply(x, 2.0 * p2, out=t)
        h += t
        h += g
    else:
        h = g
    # residual: x h + p2 r^2 - x_d and y h + p1 r^2 - y_d
    np.multiply(x, h, out=fx)
    np.multiply(y, h, out=fy)
    if tangential:
        np.multiply(r2, p2, out=t)
        fx += t
        np.multiply(r2, p1, out=t)
        fy += t
    fx -= xd
    fy -= yd
    return fx, fy, r2


def _jacobian_step(W, m, x, y, c):
    """Newton's increment after :func:`_residual` (which left ``x^2``, ``g``, ``g'``, ``h`` in ``W``).

    Returns views into ``W``: ``(dx, dy, det)``, see :func:`_newton_increment`.
    """
    _, _, _, p1, p2, _, _, _, _ = c
    xx, yy, xy, r2, g, gp, fx, fy, a, b, d, t, det = (W[i, :m] for i in range(13))
    tangential = p1 != 0.0 or p2 != 0.0
    h = W[13, :m] if tangential else g
    # Jacobian: a = dxd/dx, b = dxd/dy = dyd/dx, d = dyd/dy
    np.multiply(gp, xx, out=a)
    a += h
    np.multiply(gp, yy, out=d)
    d += h
    np.multiply(gp, xy, out=b)
    if tangential:
        np.multiply(x, 4.0 * p2, out=t)
        a += t
        np.multiply(y, 4.0 * p1, out=t)
        d += t
        np.multiply(x, 2.0 * p1, out=t)
        b += t
        np.multiply(y, 2.0 * p2, out=t)
        b += t
    np.multiply(a, d, out=det)
    np.multiply(b, b, out=t)
    det -= t
    # Cramer's rule: dx = (d fx - b fy) / det, dy = (a fy - b fx) / det
    dx, dy = xx, yy
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        np.multiply(d, fx, out=dx)
        np.multiply(b, fy, out=t)
        dx -= t
        dx /= det
        np.multiply(a, fy, out=dy)
        np.multiply(b, fx, out=t)
        dy -= t
        dy /= det
    return dx, dy, det


def _newton_increment(W, m, x, y, xd, yd, c):
    r"""The residual at ``(x, y)`` and Newton's increment, fused and in place.

    ``c = (k1, k2, k3, p1, p2, k4, k5, k6, rational)`` as unpacked by
    :func:`camlib.distortion._coefficients`; ``W`` a workspace of at least
    ``_N_TMP`` rows of length ``>= m``. Returns views into ``W``:
    ``(fx, fy, dx, dy, det, r2)`` with ``(fx, fy) = distort(x, y) - (x_d, y_d)``,
    ``det`` the determinant of the Jacobian ``J`` of the distortion at
    ``(x, y)``, ``(dx, dy) = J^{-1} (fx, fy)`` and ``r2 = x^2 + y^2``: the two
    halves :func:`_residual` and :func:`_jacobian_step`.

    The model is that of :func:`camlib.distortion._distort_xy` and
    :func:`camlib.distortion._distort_jacobian_xy`, computed once for both (they
    share ``r^2``, ``g`` and ``g'``) and without temporary arrays, which makes
    a Newton step several times faster than calling the two kernels. With
    :math:`u = 2 p_1 y + 2 p_2 x` and :math:`h = g + u`:

    .. math::

        x_d = x h + p_2 r^2, \quad y_d = y h + p_1 r^2, \quad
        J = \begin{pmatrix} h + 2 g' x^2 + 4 p_2 x & 2 g' x y + 2 p_1 x + 2 p_2 y \\
                            2 g' x y + 2 p_1 x + 2 p_2 y & h + 2 g' y^2 + 4 p_1 y \end{pmatrix}

    ``tests/test_undistortion.py`` checks it against the two kernels.
    """
    fx, fy, r2 = _residual(W, m, x, y, xd, yd, c)
    dx, dy, det = _jacobian_step(W, m, x, y, c)
    return fx, fy, dx, dy, det, r2


def _radial_factor(r2, c):
    """``g(r^2)`` of OpenCV's model, a new array (``c`` as for :func:`_newton_increment`)."""
    k1, k2, k3, _, _, k4, k5, k6, rational = c
    g = r2 * k3
    g += k2
    g *= r2
    g += k1
    g *= r2
    g += 1.0
    if rational:
        h = r2 * k6
        h += k5
        h *= r2
        h += k4
        h *= r2
        h += 1.0
        g /= h
    return g


def _radial_inverse(rd, c, r_max, steps=60):
    """Solve ``r g(r^2) = r_d`` for ``r`` in ``[0, r_max]`` by bisection (``r_max`` if out of reach)."""
    lo = np.zeros_like(rd)
    hi = np.full_like(rd, r_max if np.isfinite(r_max) else max(1.0, float(rd.max(initial=0.0))) * 4.0)
    for _ in range(steps):
        mid = 0.5 * (lo + hi)
        below = mid * _radial_factor(mid * mid, c) < rd
        lo = np.where(below, mid, lo)
        hi = np.where(below, hi, mid)
    return 0.5 * (lo + hi)


#: Degree of the cached polynomial inverse of the radial part (in rho^2, on [0, T]).
_FIT_DEGREE = 6
#: Tangential fixed-point corrections of the polynomial first guess.
_FIT_CORRECTIONS = 1


@functools.lru_cache(maxsize=64)
def _radial_inverse_fit(c, T: float):
    r"""A polynomial first guess for the inverse of the radial part, on :math:`\rho^2 \le T`.

    Returns power-series coefficients ``a`` (highest first, for Horner's rule)
    of :math:`h(u)`, :math:`u = 2 \rho^2 / T - 1`, such that
    :math:`r = \rho\, h(u)` solves :math:`r\, g(r^2) = \rho` to 1e-5 or better (a start for Newton);
    or None when ``T`` comes within 5 % of the lens's radial fold image (where
    the inverse is not smooth) or the fit is not that accurate. Fitted once per
    lens and range (cached) through 48 Chebyshev nodes in ``r``, where the
    forward model gives :math:`\rho` exactly: no inverse is needed to build it.
    """
    k1, k2, k3, p1, p2, k4, k5, k6, _ = c
    key = (k1, k2, p1, p2, k3, k4, k5, k6)
    r_max, rho_max = _fold_radius(key)
    if np.isfinite(rho_max) and T >= (0.95 * rho_max) ** 2:
        return None
    if not np.isfinite(r_max) and not np.isfinite(rho_max):
        r_max = np.inf
    rho_hi = np.sqrt(T)
    r_hi = float(_radial_inverse(np.array([rho_hi]), c, r_max)[0]) * (1.0 + 1e-9)
    r = 0.5 * r_hi * (1.0 - np.cos(np.linspace(0.0, np.pi, 48)))
    rho = r * _radial_factor(r * r, c)
    if not (np.all(np.isfinite(rho)) and np.all(np.diff(rho) > 0)):
        return None
    h = np.ones_like(r)
    h[1:] = r[1:] / rho[1:]
    u = 2.0 * rho * rho / T - 1.0
    try:
        with np.errstate(all="ignore"):
            cheb = np.polynomial.chebyshev.chebfit(u, h, _FIT_DEGREE)
    except np.linalg.LinAlgError:
        return None
    a = np.polynomial.chebyshev.cheb2poly(cheb)[::-1]
    if not np.all(np.isfinite(a)):
        return None
    # Check on points between the nodes.
    rv = 0.5 * r_hi * (1.0 - np.cos(np.linspace(0.0, np.pi, 301)[1:-1]))
    rhov = rv * _radial_factor(rv * rv, c)
    uv = 2.0 * rhov * rhov / T - 1.0
    err = np.abs(rhov * np.polyval(a, uv) - rv)
    return a if float(err.max()) <= 1e-5 * max(1.0, r_hi) else None


def _fit_start(xd, yd, rd2, c, a, T, x, y, tmp):
    r"""First guess from the polynomial radial inverse ``a``, with tangential fixed-point corrections.

    ``x = x_d h(u)``; then, ``_FIT_CORRECTIONS`` times, the tangential shift
    :math:`t(\mathbf{x})` of the current guess is removed from the distorted
    point and the radial part inverted again:
    :math:`\mathbf{x} \leftarrow R^{-1}(\mathbf{x}_d - t(\mathbf{x}))`. Each
    correction divides the error by about 100 on an ordinary lens. Written
    into ``x, y``; ``tmp`` is a workspace of 5 rows.
    """
    p1, p2 = c[3], c[4]
    scale = 2.0 / T
    u, hh, wx, wy, q = tmp[0], tmp[1], tmp[2], tmp[3], tmp[4]

    def radial_inverse(px, py, p2sum):
        # x = p h(u), u = 2 |p|^2 / T - 1, h by Horner's rule (in place: no augmented names here)
        np.multiply(p2sum, scale, out=u)
        np.subtract(u, 1.0, out=u)
        hh.fill(a[0])
        for coef in a[1:]:
            np.multiply(hh, u, out=hh)
            np.add(hh, coef, out=hh)
        np.multiply(px, hh, out=x)
        np.multiply(py, hh, out=y)

    radial_inverse(xd, yd, rd2)
    if p1 == 0.0 and p2 == 0.0:
        return
    for _ in range(_FIT_CORRECTIONS):
        # t_x = 2 p1 x y + p2 (r^2 + 2 x^2), t_y = p1 (r^2 + 2 y^2) + 2 p2 x y
        np.multiply(x, y, out=q)
        q *= 2.0  # 2 x y
        np.multiply(x, x, out=wx)
        np.multiply(y, y, out=wy)
        np.add(wx, wy, out=u)  # r^2
        wx *= 2.0
        wx += u
        wx *= p2
        np.multiply(q, p1, out=hh)
        wx += hh  # t_x
        wy *= 2.0
        wy += u
        wy *= p1
        q *= p2
        wy += q  # t_y
        np.subtract(xd, wx, out=wx)
        np.subtract(yd, wy, out=wy)
        np.multiply(wx, wx, out=q)
        np.multiply(wy, wy, out=hh)
        q += hh
        radial_inverse(wx, wy, q)


def _fit_range(rd2_max: float) -> float:
    """The cached fit's range ``T`` for data up to ``rd2_max``: rounded up to 2^(k/8) (NaN: no fit)."""
    if not np.isfinite(rd2_max) or rd2_max > 1e6:
        return np.nan
    # at least 2^-16 (rho = 0.004): a range of a few pixels needs no finer fit
    return float(2.0 ** (np.ceil(8.0 * np.log2(max(rd2_max, 2.0**-16))) / 8.0))


def _undistort_xy(xd, yd, dist, tol=DEFAULT_TOL, max_iter=DEFAULT_MAX_ITER, X=None, Y=None, W=None, out=None):
    """Undistort 1-D float64 arrays (any strides); unchecked: the fast path, else :func:`_undistort_xy_general`.

    Same arguments and results as :func:`_undistort_xy_general`; ``W``, if
    given, is a workspace of 18 rows of ``len(xd)`` whose rows 2 and 3 are
    ``xd`` and ``yd`` (filled by the caller). Where the tolerance is absolute
    (every ``|x_d| + |y_d| <= 1``), ``max_iter >= 2`` (the fast path takes two
    steps), the lens has no rational part and the cached polynomial first
    guess covers the data, the fixed passes of :func:`_fast_passes` run first,
    without any bookkeeping; their result is accepted point by point by the
    same rule as the general path's (residual within ``tol``, in the
    invertible region), and the points it does not accept (none on the
    benchmark's lens) are undistorted again by :func:`_undistort_xy_general`,
    from their distorted positions. For ``n >= MIN_POINTS`` the compiled
    kernel of :mod:`camlib._undistort_kernel` replaces the numpy passes where
    it is available; ``out``, if given, is the C-contiguous ``(n, 2)`` array
    whose columns are ``X`` and ``Y``, which the kernel then fills directly.
    """
    n = xd.shape[0]
    c = _coefficients(dist)
    if not n or c[8] or max_iter < 2:
        return _undistort_xy_general(xd, yd, dist, tol, max_iter, X, Y)
    if W is None:
        W = _workspace(18, n)
        np.copyto(W[2], xd)
        np.copyto(W[3], yd)
    XD, XX, rd2 = W[2:4], W[4:6], W[14]
    np.multiply(XD, XD, out=XX)
    np.add(XX[0], XX[1], out=rd2)
    rd2_max = float(rd2.max())
    # |x_d| + |y_d| <= sqrt(2 (x_d^2 + y_d^2)): most data need no other reduction
    if not 2.0 * rd2_max <= 1.0:
        mx = max(float(xd.max(initial=0.0)), float(-xd.min(initial=0.0)))
        my = max(float(yd.max(initial=0.0)), float(-yd.min(initial=0.0)))
        if not mx + my <= 1.0:
            return _undistort_xy_general(xd, yd, dist, tol, max_iter, X, Y)
    T = _fit_range(rd2_max)
    fits = _radial_inverse_power(c, T) if T == T else None
    if fits is None:
        return _undistort_xy_general(xd, yd, dist, tol, max_iter, X, Y)
    dom = _domain(tuple(float(v) for v in dist))
    X = np.empty(n) if X is None else X
    Y = np.empty(n) if Y is None else Y
    kernel = _undistort_kernel.compiled() if n >= _undistort_kernel.MIN_POINTS else None
    if kernel is not None:
        # The same passes, compiled (camlib._undistort_kernel): they vouch for a point
        # only inside r_inner; the others are checked below as the numpy passes' are.
        direct = out is not None and out.shape == (n, 2) and out.flags.c_contiguous
        buf = out if direct else np.empty((n, 2))
        ok = np.empty(n, dtype=bool)
        kernel(W[2], W[3], c[0], c[1], c[2], c[3], c[4], _padded(fits[0], 7), tol,
               dom.r_inner * dom.r_inner, buf.reshape(-1), ok)
        if not direct:
            np.copyto(X, buf[:, 0])
            np.copyto(Y, buf[:, 1])
        if ok.all():
            return X, Y, None, None
    else:
        with np.errstate(all="ignore"):
            x, y, fx, fy, r2 = _fast_passes(c, *fits, W)
        F = W[8:10]
        np.copyto(X, x)
        np.copyto(Y, y)
        # Two reductions decide for all points at once (NaN fails both comparisons).
        if float(F.max()) <= tol and -float(F.min()) <= tol and float(r2.max()) < dom.r_inner * dom.r_inner:
            return X, Y, None, None
        np.abs(F, out=F)
        ok = np.maximum(F[0], F[1]) <= tol
        ok &= r2 < dom.r_inner * dom.r_inner
    return _finish_fast(np.flatnonzero(~ok), xd, yd, dist, c, dom, tol, max_iter, X, Y)


def _padded(coefs, size: int) -> np.ndarray:
    """Polynomial coefficients (highest first) with leading zeros up to ``size`` (the same polynomial)."""
    a = np.zeros(size)
    a[size - len(coefs):] = coefs
    return a


def _finish_fast(j, xd, yd, dist, c, dom, tol, max_iter, X, Y):
    """Decide for the points ``j`` that the fast passes left undecided, and solve again those that fail.

    ``X, Y`` hold the passes' result for every point. A point of ``j`` is
    accepted by the general path's rule (residual within ``tol``, in the
    invertible region by the exact fold radius of its direction). A few
    points short of the tolerance (the chord step's error is the product of
    the start's and of Newton's) get one more Newton step from where they are;
    what is left goes through :func:`_undistort_xy_general` from the distorted
    positions. Returns ``(X, Y, status, residual)`` as :func:`_undistort_xy`.
    """
    n = xd.shape[0]
    k = j.size
    xj, yj, xdj, ydj = X[j], Y[j], xd[j], yd[j]
    Wj = np.empty((_N_TMP, k))
    with np.errstate(all="ignore"):
        fxj, fyj, _ = _residual(Wj, k, xj, yj, xdj, ydj, c)
        rj = np.maximum(np.abs(fxj), np.abs(fyj))
    okj = rj <= tol
    okj[okj] = _in_domain(xj[okj], yj[okj], dom, c)
    j, xj, yj, xdj, ydj = j[~okj], xj[~okj], yj[~okj], xdj[~okj], ydj[~okj]
    if not j.size:
        return X, Y, None, None
    if j.size * 8 <= n and max_iter >= 3:
        k = j.size
        with np.errstate(all="ignore"):
            _, _, dx, dy, _, _ = _newton_increment(Wj, k, xj, yj, xdj, ydj, c)
            xj -= dx
            yj -= dy
            fxj, fyj, _ = _residual(Wj, k, xj, yj, xdj, ydj, c)
            rj = np.maximum(np.abs(fxj), np.abs(fyj))
        okj = rj <= tol
        okj[okj] = _in_domain(xj[okj], yj[okj], dom, c)
        X[j[okj]] = xj[okj]
        Y[j[okj]] = yj[okj]
        j = j[~okj]
        if not j.size:
            return X, Y, None, None
    Xj, Yj, sj, rj = _undistort_xy_general(xd[j], yd[j], dist, tol, max_iter)
    X[j] = Xj
    Y[j] = Yj
    if sj is None:
        return X, Y, None, None
    status = np.full(n, _OK, dtype=np.int8)
    status[j] = sj
    res = np.zeros(n)
    res[j] = rj
    return X, Y, status, res


def _undistort_xy_general(xd, yd, dist, tol=DEFAULT_TOL, max_iter=DEFAULT_MAX_ITER, X=None, Y=None):
    """Newton's method on 1-D float64 arrays (any strides); unchecked.

    ``dist`` is a validated, non-empty OpenCV-ordered vector. The undistorted
    coordinates are written into ``X`` and ``Y`` (new arrays if None, or
    views, such as the columns of an output array). Returns ``(X, Y, status,
    residual)``: a status per point (``_OK``, ``_NOT_CONVERGED``,
    ``_SINGULAR``, ``_FOLDED``) and the final residual per point (both
    ``None`` when every point converged).

    A converged point is accepted when it lies in the lens's invertible
    region (:func:`_domain`): inside ``r_inner`` at once, else by the exact
    fold radius of its own direction (:func:`_in_domain`).
    """
    n = xd.shape[0]
    c = _coefficients(dist)
    key = tuple(float(v) for v in dist)
    r_max, rho_max = _fold_radius(key)
    dom = _domain(key)
    lims = (r_max, dom.r_guard)
    X = np.empty(n) if X is None else X
    Y = np.empty(n) if Y is None else Y
    RES = np.empty(n)
    DET = np.empty(n)
    R2 = np.empty(n)
    # Tolerance: absolute in normalised units, relative beyond |x_d| + |y_d| = 1
    # (where rounding alone can exceed an absolute 1e-14).
    big = max(float(xd.max(initial=0.0)), float(-xd.min(initial=0.0))) + max(
        float(yd.max(initial=0.0)), float(-yd.min(initial=0.0))
    )
    thr = tol if big <= 1.0 else tol * np.maximum(1.0, np.abs(xd) + np.abs(yd))
    _newton_blocks(xd, yd, c, lims, thr, max_iter, X, Y, RES, DET, R2)

    # Accept converged points in the invertible region only: checked first by
    # reductions (every point inside r_inner, where det J > 0 in every direction).
    r_in2 = dom.r_inner * dom.r_inner
    if np.isscalar(thr) and RES.max(initial=0.0) <= thr and R2.max(initial=0.0) < r_in2:
        return X, Y, None, None
    converged = RES <= thr
    good = converged.copy()
    good[good] = _in_domain(X[good], Y[good], dom, c)
    if not good.all():
        # A second chance for the points that failed, from the exact solution
        # of the radial part (strong distortion near the fold).
        retry = ~good
        if c[3] == 0.0 and c[4] == 0.0 and np.isfinite(rho_max):
            # Without tangential terms nothing distorts beyond rho_max: no retry there.
            retry &= xd * xd + yd * yd < rho_max * rho_max
        j = np.flatnonzero(retry)
        k = j.shape[0]
        Xj, Yj, Rj, Dj, R2j = (np.empty(k) for _ in range(5))
        tj = thr if np.isscalar(thr) else thr[j]
        _newton_blocks(xd[j], yd[j], c, lims, tj, max_iter, Xj, Yj, Rj, Dj, R2j, radial_start=True)
        better = Rj <= tj
        better[better] = _in_domain(Xj[better], Yj[better], dom, c)
        jb = j[better]
        X[jb], Y[jb], RES[jb], DET[jb], R2[jb] = Xj[better], Yj[better], Rj[better], Dj[better], R2j[better]
        good[jb] = True
        converged[jb] = True
    if good.all():
        return X, Y, None, None
    status = np.full(n, _NOT_CONVERGED, dtype=np.int8)
    status[good] = _OK
    status[converged & ~good] = _FOLDED
    singular = ~converged & ~(np.abs(DET) > 0.0)
    status[singular | ~(np.isfinite(X) & np.isfinite(Y))] = _SINGULAR
    return X, Y, status, RES


def _newton_blocks(xd, yd, c, lims, thr, max_iter, X, Y, RES, DET, R2, radial_start=False):
    """:func:`_newton_block` over blocks of at most ``_BLOCK`` points, with one workspace."""
    n = xd.shape[0]
    W = np.empty((_N_TMP + 8, min(n, _BLOCK)))
    # Points that cannot converge may overflow on the way; their status says so.
    with np.errstate(over="ignore", invalid="ignore", divide="ignore"):
        for s in range(0, n, _BLOCK):
            e = min(n, s + _BLOCK)
            t = thr if np.isscalar(thr) else thr[s:e]
            out = (X[s:e], Y[s:e], RES[s:e], DET[s:e], R2[s:e])
            _newton_block(W, xd[s:e], yd[s:e], c, lims, t, max_iter, *out, radial_start)



def _store_converged(act, m, x, y, r, r2, X, Y, RES, DET, R2) -> None:
    """Store the first ``m`` working points (at rows ``act`` of the outputs, or all rows) as converged.

    Their determinant is left NaN: acceptance is decided by ``_in_domain``.
    """
    if act is None:
        np.copyto(X, x[:m])
        np.copyto(Y, y[:m])
        np.copyto(RES, r)
        DET.fill(np.nan)
        np.copyto(R2, r2)
    else:
        X[act] = x[:m]
        Y[act] = y[:m]
        RES[act] = r
        DET[act] = np.nan
        R2[act] = r2

def _newton_block(W, xd, yd, c, lims, thr, max_iter, X, Y, RES, DET, R2, radial_start=False):
    """Undistort one block of points; results into the views ``X, Y, RES, DET, R2``.

    ``thr`` is the tolerance, a number or one per point. Every pass evaluates
    the residual and the Newton increment of all working points at once.
    Converged points leave the working set once at least half of it has
    converged (compacting the arrays costs about as much as a pass, so it is
    not done for a few points); the others take a Newton step. A point whose
    residual grew (or became NaN), which stepped where the Jacobian's
    determinant is not positive, or beyond the guard radius ``r_guard`` of
    ``lims = (r_max, r_guard)`` (outside the invertible region in every
    direction, :func:`_domain`), is moved half-way back towards its previous
    iterate (backtracking) before the next pass.

    The first guess is one fixed-point step of the radial part, or with
    ``radial_start`` (slower, for the points that failed from that guess) the
    exact solution of the radial part, found by bisection inside its fold
    radius ``r_max``.
    """
    n = xd.shape[0]
    r_max, r_guard = lims
    folds = bool(np.isfinite(r_max))
    r_max2 = r_max * r_max
    guarded = bool(np.isfinite(r_guard))
    r_guard2 = r_guard * r_guard
    w = W[:, :n]
    xa, ya, xb, yb, xdw, ydw, res_prev, rbuf = (w[_N_TMP + i] for i in range(8))
    np.copyto(xdw, xd)
    np.copyto(ydw, yd)
    scalar_thr = np.isscalar(thr)

    rd2 = np.multiply(xdw, xdw, out=w[0])
    rd2 += np.multiply(ydw, ydw, out=w[1])
    # First guess: the cached polynomial inverse of the radial part, corrected
    # for the tangential terms (_fit_start), where the data lie well inside the
    # fold; else one fixed-point step of the radial part, x = x_d / g(r_d^2)
    # (checked by reductions: g > 0 and the guess inside the fold radius).
    T = _fit_range(float(rd2.max())) if not radial_start else np.nan
    a = _radial_inverse_fit(c, T) if T == T else None
    if a is not None:
        _fit_start(xdw, ydw, rd2, c, a, T, xa, ya, w[2:7])
        suspicious = False
    else:
        g = _radial_factor(rd2, c)
        with np.errstate(divide="ignore", invalid="ignore"):
            np.divide(xdw, g, out=xa)
            np.divide(ydw, g, out=ya)
            g_min = float(g.min())
            suspicious = not g_min > 0.0 or (folds and float(rd2.max()) / (g_min * g_min) >= r_max2)
    if suspicious or radial_start:
        # There, solve the radial part r g(r^2) = r_d by bisection inside the
        # fold radius instead: a start on the invertible side of the fold.
        if radial_start:
            bad = np.ones(n, dtype=bool)
        else:
            bad = ~(g > 0.0)  # suspicious is only set on the fixed-point path, where g exists
            if folds:
                bad |= (xa * xa + ya * ya) >= r_max2
        j = np.flatnonzero(bad)
        rd = np.sqrt(rd2[j])
        r = _radial_inverse(rd, c, r_max)
        with np.errstate(divide="ignore", invalid="ignore"):
            scale = np.where(rd > 0.0, r / rd, 1.0)
        xa[j] = xdw[j] * scale
        ya[j] = ydw[j] * scale

    act = None  # block indices of the working points; None: all of them, in order
    m = n
    x, y, xp, yp = xa, ya, xb, yb
    it = 0  # Newton steps taken
    while True:
        fx, fy, r2 = _residual(w, m, x[:m], y[:m], xdw[:m], ydw[:m], c)
        r = np.abs(fx, out=rbuf[:m])
        np.maximum(r, np.abs(fy, out=w[11, :m]), out=r)
        r_hi = float(r.max())  # NaN if any residual is NaN
        if scalar_thr and r_hi <= thr:
            # Every working point has converged: store them; no Jacobian is needed
            # (their determinant is left NaN: acceptance is decided by _in_domain).
            _store_converged(act, m, x, y, r, r2, X, Y, RES, DET, R2)
            break
        if it < max_iter:
            ok = r <= (thr if scalar_thr else thr[:m])
            nok = int(np.count_nonzero(ok))
            if 0 < nok < m and nok * _RETIRE >= m:
                # Most points have converged: retire them before computing any
                # Jacobian, compact the others (at their current iterate) and
                # evaluate them again, alone (not a step).
                _store_converged(act, m, x, y, r, r2, X, Y, RES, DET, R2)
                keep = np.flatnonzero(~ok)
                act = keep if act is None else act[keep]
                m_old, m = m, keep.shape[0]
                np.take(x[:m_old], keep, out=xp[:m], mode="clip")
                np.take(y[:m_old], keep, out=yp[:m], mode="clip")
                np.take(res_prev[:m_old], keep, out=w[12, :m], mode="clip")
                np.take(xdw[:m_old], keep, out=w[9, :m], mode="clip")
                np.take(ydw[:m_old], keep, out=w[10, :m], mode="clip")
                np.copyto(xdw[:m], w[9, :m])
                np.copyto(ydw[:m], w[10, :m])
                np.copyto(res_prev[:m], w[12, :m])
                if not scalar_thr:
                    thr = thr[:m_old][keep]
                x, y, xp, yp = xp, yp, x, y
                continue
        dx, dy, det = _jacobian_step(w, m, x[:m], y[:m], c)
        if 0 < it < max_iter and (
            r_hi != r_hi
            or bool((r > res_prev[:m]).any())
            or not float(det.min()) > 0.0
            or (guarded and float(r2.max()) >= r_guard2)
        ):
            # Backtracking: res_prev holds max(previous residual, tol), so only
            # unconverged points that got worse, NaN, or left the invertible side qualify.
            worse = np.less_equal(r, res_prev[:m])
            np.logical_not(worse, out=worse)
            worse |= ~(det > 0.0)
            if guarded:
                worse |= r2 >= r_guard2
            _backtrack(np.flatnonzero(worse), x, y, xp, yp, xdw, ydw, r, res_prev, dx, dy, det, r2, c, r_guard2)
            r_hi = float(r.max())
        t = thr if scalar_thr else thr[:m]
        if scalar_thr:
            all_ok = r_hi <= t
            ok = None if all_ok or float(np.fmin.reduce(r)) > t else r <= t
        else:
            ok = r <= t
            all_ok = bool(ok.all())
        last = all_ok or it == max_iter
        nok = 0 if ok is None else int(np.count_nonzero(ok))
        if last or nok * _RETIRE >= m:
            # Retire: store every working point's current state, so that only
            # the remaining ones need writing later.
            if act is None:
                np.copyto(X, x[:m])
                np.copyto(Y, y[:m])
                np.copyto(RES, r)
                np.copyto(DET, det)
                np.copyto(R2, r2)
            else:
                X[act] = x[:m]
                Y[act] = y[:m]
                RES[act] = r
                DET[act] = det
                R2[act] = r2
            if last:
                break
            keep = np.flatnonzero(~ok)
            act = keep if act is None else act[keep]
            m_old, m = m, keep.shape[0]
            # Compact the remaining points (their current state into xp, yp)
            # and step them: x = xp - dx, as after a swap.
            np.take(x[:m_old], keep, out=xp[:m], mode="clip")
            np.take(y[:m_old], keep, out=yp[:m], mode="clip")
            np.take(dx, keep, out=w[12, :m], mode="clip")
            np.take(dy, keep, out=w[13, :m], mode="clip")
            np.take(r, keep, out=res_prev[:m], mode="clip")
            np.take(xdw[:m_old], keep, out=w[9, :m], mode="clip")
            np.take(ydw[:m_old], keep, out=w[10, :m], mode="clip")
            np.copyto(xdw[:m], w[9, :m])
            np.copyto(ydw[:m], w[10, :m])
            if not scalar_thr:
                thr = thr[:m_old][keep]
            np.subtract(xp[:m], w[12, :m], out=x[:m])
            np.subtract(yp[:m], w[13, :m], out=y[:m])
            np.maximum(res_prev[:m], thr, out=res_prev[:m])
            it += 1
            continue
        # The Newton step, into the other pair of buffers.
        np.subtract(x[:m], dx, out=xp[:m])
        np.subtract(y[:m], dy, out=yp[:m])
        np.maximum(r, t, out=res_prev[:m])
        x, y, xp, yp = xp, yp, x, y
        it += 1


# ---------------------------------------------------------------------------
# The fast path: a fixed sequence of passes, then the same acceptance
# ---------------------------------------------------------------------------


#: Largest workspace kept between calls (float64 values): 18 rows of 16384 points, 2.4 MB.
_KEEP_WORKSPACE = 18 * 16384
_workspaces = threading.local()


def _workspace(rows: int, n: int) -> np.ndarray:
    """A ``(rows, n)`` float64 workspace, reused between calls of one thread when small.

    A fresh array of a few MB on every call costs page faults whenever the
    allocator has returned the memory to the system in between (as it does
    after another library's large allocations): on 1e4 points, about 20
    faults and a quarter of the time of an undistortion. Up to
    ``_KEEP_WORKSPACE`` values are kept per thread; larger ones are allocated.
    """
    size = rows * n
    if size > _KEEP_WORKSPACE:
        return np.empty((rows, n))
    buf = getattr(_workspaces, "buf", None)
    if buf is None:
        buf = _workspaces.buf = np.empty(_KEEP_WORKSPACE)
    return buf[:size].reshape(rows, n)


@functools.lru_cache(maxsize=64)
def _radial_inverse_power(c, T: float):
    r"""The cached radial inverse :func:`_radial_inverse_fit` as polynomials in :math:`s = \rho^2`.

    Returns ``(hs, gs)`` (highest power first, for Horner's rule): ``hs``
    is ``h(u)``, :math:`u = 2 s / T - 1`, rewritten in powers of ``s`` (the
    same polynomial, two operations fewer per evaluation); ``gs`` a
    polynomial of lower degree for :math:`h^2` to 2e-3 relative, which is all
    the tangential correction of the first guess needs (it scales a shift of
    a few 1e-3: the guess moves by a few 1e-6, against the 3e-5 the correction
    leaves), or None when no degree up to 4 reaches that (then ``hs``
    is evaluated and squared). None where :func:`_radial_inverse_fit` is None.
    """
    a = _radial_inverse_fit(c, T)
    if a is None:
        return None
    P = np.polynomial.Polynomial
    hp = P(a[::-1])(P([-1.0, 2.0 / T]))
    hs = tuple(float(v) for v in hp.coef[::-1])
    sv = np.linspace(0.0, T, 201)
    h2 = hp(sv) ** 2
    gs = None
    for deg in range(1, 5):
        g = P.fit(sv, h2, deg).convert()
        if float(np.max(np.abs(g(sv) - h2) / h2)) <= 2e-3:
            gs = tuple(float(v) for v in g.coef[::-1])
            break
    return hs, gs


def _horner(s, coefs, out):
    """``sum(coefs[i] s^(deg - i))`` into ``out`` (``coefs`` highest first, at least two)."""
    np.multiply(s, coefs[0], out=out)
    np.add(out, coefs[1], out=out)
    for v in coefs[2:]:
        np.multiply(out, s, out=out)
        np.add(out, v, out=out)
    return out


def _fast_passes(c, hs, gs, W):
    r"""Undistort ``x_d, y_d`` (in ``W``) by a fixed sequence: first guess, Newton, chord step, residual.

    For a lens without a rational part (``c`` as for :func:`_newton_increment`)
    and data well inside the fold, where :func:`_radial_inverse_power` gives
    ``hs`` and ``gs``. ``W`` is a workspace of 18 rows, whose rows 2 and 3 hold
    ``x_d, y_d``, 4 and 5 their squares and 14 :math:`\rho_d^2 = x_d^2 + y_d^2`.
    The passes, all in place (about 116 numpy calls on the whole arrays, many
    of them on the x and y rows at once):

    1. the first guess of :func:`_fit_start` (one tangential correction;
       the tangential shift at :math:`\mathbf{x}_d h(\rho_d^2)` is
       :math:`h^2\, t(\mathbf{x}_d)`, as :math:`t` is quadratic, with
       :math:`h^2` from the low-degree ``gs``);
    2. the residual and the Jacobian :math:`J_0` there, and Newton's step;
    3. the residual again and a chord step with the same :math:`J_0^{-1}`
       (from a start 3e-5 off, Newton then chord leave about 1e-14: the
       error after the pair is of the order of the cube of the start's);
    4. the residual at the result, which decides: the caller accepts only
       the points whose residual is within the tolerance, in the invertible
       region; the others get one more Newton step, then the general path
       (:func:`_undistort_xy`).

    Returns views into ``W``: ``(x, y, fx, fy, r2)``, the result, its
    residual ``distort(x, y) - (x_d, y_d)`` and ``x^2 + y^2``.
    """
    k1, k2, k3, p1, p2 = c[0], c[1], c[2], c[3], c[4]
    mul, add, sub = np.multiply, np.add, np.subtract
    # Pairs of rows (x and y components side by side) take one call for both.
    Z, XD, XX, U, F, T2, AD = W[0:2], W[2:4], W[4:6], W[6:8], W[8:10], W[10:12], W[12:14]
    x, y = Z
    xx, yy = XX
    u1, u2 = U
    fx, fy = F
    a, d = AD
    s, g, h, q = W[14], W[15], W[16], W[17]
    gp = g  # 2 g', needed only once h = g + 2 p2 x + 2 p1 y holds g
    b = q  # dxd/dy at the first guess; q is needed only before it
    ta, tb = T2  # temporaries of the determinant and of the steps
    P = np.array([[p2], [p1]])  # the tangential shift is t = P s + x (2 p2 x + 2 p1 y)
    PU = 2.0 * P  # u1 = 2 p2 x, u2 = 2 p1 y
    PB = 2.0 * P[::-1]  # 2 p1 x, 2 p2 y (in dxd/dy)

    # 1. First guess: w = x_d - h^2 t(x_d), x0 = w h(|w|^2)
    if gs is None:
        _horner(s, hs, g)
        mul(g, g, out=g)
    else:
        _horner(s, gs, g)  # h(rho_d^2)^2 to 2e-3
    mul(XD, PU, out=U)
    add(u1, u2, out=q)
    mul(XD, q, out=T2)
    mul(P, s, out=F)
    add(T2, F, out=T2)  # t(x_d)
    mul(T2, g, out=T2)
    sub(XD, T2, out=Z)  # w
    mul(Z, Z, out=XX)
    add(xx, yy, out=s)
    _horner(s, hs, h)
    mul(Z, h, out=Z)

    def residual():
        # x_d(x) - x_d = x h + P s - x_d, h = g + 2 p2 x + 2 p1 y
        mul(Z, Z, out=XX)
        add(xx, yy, out=s)
        mul(s, k3, out=g)
        add(g, k2, out=g)
        mul(g, s, out=g)
        add(g, k1, out=g)
        mul(g, s, out=g)
        add(g, 1.0, out=g)
        mul(Z, PU, out=U)
        add(g, u1, out=h)
        add(h, u2, out=h)
        mul(Z, h, out=F)
        mul(P, s, out=T2)
        add(F, T2, out=F)
        sub(F, XD, out=F)

    def step():
        # x -= ia fx + ib fy, y -= ib fx + id fy with J0^-1 = [[ia, ib], [ib, id]] = [[d, -b], [-b, a]] / det
        mul(d, fx, out=ta)
        mul(b, fy, out=tb)
        sub(ta, tb, out=ta)
        sub(x, ta, out=x)
        mul(a, fy, out=ta)
        mul(b, fx, out=tb)
        sub(ta, tb, out=ta)
        sub(y, ta, out=y)

    # 2. Newton's step; J0 = [[a, b], [b, d]] is kept (scaled by 1 / det) for the chord step
    residual()
    mul(s, 6.0 * k3, out=gp)
    add(gp, 4.0 * k2, out=gp)
    mul(gp, s, out=gp)
    add(gp, 2.0 * k1, out=gp)  # 2 g'
    mul(XX, gp, out=AD)  # a = h + gp x^2 + 4 p2 x, d = h + gp y^2 + 4 p1 y
    add(AD, h, out=AD)
    add(AD, U, out=AD)
    add(AD, U, out=AD)
    mul(x, y, out=b)  # b = gp x y + 2 p1 x + 2 p2 y
    mul(b, gp, out=b)
    mul(Z, PB, out=T2)
    add(b, T2[0], out=b)
    add(b, T2[1], out=b)
    mul(a, d, out=ta)
    mul(b, b, out=tb)
    sub(ta, tb, out=ta)
    np.divide(1.0, ta, out=ta)  # 1 / det
    mul(AD, ta, out=AD)
    mul(b, ta, out=b)
    step()
    # 3. The chord step, with J0
    residual()
    step()
    # 4. The residual at the result
    residual()
    return x, y, fx, fy, s


def _backtrack(j, x, y, xp, yp, xd, yd, r, r_prev, dx, dy, det, r2, c, r_guard2, tries=10):
    """Move the points ``j`` half-way back towards their previous iterate until their residual drops.

    The search uses the canonical :func:`camlib.distortion._distort_xy`. The
    points' ``x, y`` are updated in place, and so are their residual ``r``,
    Newton increment ``dx, dy``, determinant ``det`` and ``r2``, recomputed at
    the new point so that the pass goes on from there.
    """
    dist = _coefficients_vector(c)
    todo = j
    for _ in range(tries):
        tx = 0.5 * (xp[todo] + x[todo])
        ty = 0.5 * (yp[todo] + y[todo])
        gx, gy = _distort_xy(tx, ty, dist)
        rt = np.maximum(np.abs(gx - xd[todo]), np.abs(gy - yd[todo]))
        x[todo], y[todo] = tx, ty
        still = ~((rt < r_prev[todo]) & (tx * tx + ty * ty < r_guard2))
        if not still.any():
            break
        todo = todo[still]
    k = j.shape[0]
    fx, fy, sx, sy, dj, rj = _newton_increment(np.empty((_N_TMP, k)), k, x[j], y[j], xd[j], yd[j], c)
    r[j] = np.maximum(np.abs(fx), np.abs(fy))
    dx[j], dy[j], det[j], r2[j] = sx, sy, dj, rj


def _coefficients_vector(c):
    """The 8-term OpenCV vector of unpacked coefficients ``c``."""
    k1, k2, k3, p1, p2, k4, k5, k6, _ = c
    return np.array([k1, k2, p1, p2, k3, k4, k5, k6])


# ---------------------------------------------------------------------------
# Public functions, checked
# ---------------------------------------------------------------------------


def _check_options(tol, max_iter, on_failure):
    tol = as_positive(tol, "tol")
    if isinstance(max_iter, bool) or not isinstance(max_iter, (int, np.integer)) or max_iter < 1:
        raise ValueError(f"max_iter: received {_describe(max_iter)}, expected an integer >= 1")
    if on_failure not in ("raise", "nan"):
        raise ValueError(f"on_failure: received {on_failure!r}, expected 'raise' or 'nan'")
    return tol, int(max_iter)


def _fold_image_radius(dom: _Domain, dist, phi: float):
    r"""Where the fold curve of the lens distorts to, in the direction ``phi`` (radians).

    The fold curve is the boundary of the invertible region,
    :math:`r_f(\theta) (\cos\theta, \sin\theta)` (:func:`_fold_radii`), on
    3600 directions; its image under the distortion is followed to the
    directions whose image has the angle ``phi``. Returns ``(rho, x, y)``: the
    smallest distorted radius of the fold's image in that direction, and the
    undistorted fold point that maps there (interpolated between the two
    nearest directions), or None when the lens does not fold.
    """
    theta = np.linspace(-np.pi, np.pi, 3601)[:-1]
    c, s = np.cos(theta), np.sin(theta)
    p1, p2 = float(dist[2]), float(dist[3])
    rf = _fold_radii(dom, p2 * c + p1 * s)
    fin = np.isfinite(rf)
    if not fin.any():
        return None
    bx, by = rf * c, rf * s
    with np.errstate(all="ignore"):
        gx, gy = _distort_xy(np.where(fin, bx, 0.0), np.where(fin, by, 0.0), dist)
    delta = np.angle(np.exp(1j * (np.arctan2(gy, gx) - phi)))
    rho = np.hypot(gx, gy)
    nxt = np.roll(np.arange(theta.size), -1)
    cross = fin & fin[nxt] & (np.sign(delta) != np.sign(delta[nxt])) & (np.abs(delta - delta[nxt]) < np.pi)
    best = None
    for i in np.flatnonzero(cross):
        j = nxt[i]
        w = delta[i] / (delta[i] - delta[j]) if delta[i] != delta[j] else 0.0
        cand = (float(rho[i] + w * (rho[j] - rho[i])), float(bx[i] + w * (bx[j] - bx[i])),
                float(by[i] + w * (by[j] - by[i])))
        if best is None or cand[0] < best[0]:
            best = cand
    return best


def _failure_message(status, resid, shape, xd, yd, dist, x, y, tol, max_iter, what):
    failed = np.flatnonzero(status)
    first = int(failed[0])
    index = tuple(int(i) for i in np.unravel_index(first, shape))
    index_text = str(index[0]) if len(index) == 1 else str(index)
    key = tuple(float(v) for v in dist)
    r_max, rho_max = _fold_radius(key)
    dom = _domain(key)
    c = _coefficients(dist)
    xf, yf = float(xd[first]), float(yd[first])
    rd = float(np.hypot(xf, yf))
    code = int(status[first])
    region = (
        "the lens's invertible region, the points x whose Jacobian determinant det J stays "
        "positive on the whole segment from the centre to x"
    )
    fold = None
    if dom.p == 0.0:
        if np.isfinite(rho_max):
            fold = (rho_max, r_max, 0.0)
    elif code != _FOLDED and np.isfinite(dom.r_guard) and rd > 0:
        fold = _fold_image_radius(dom, dist, float(np.arctan2(yf, xf)))
    if dom.p == 0.0 and fold is not None and rd >= rho_max:
        why = (
            f"it lies outside the invertible radius of this lens: its distorted radius is "
            f"r_d = {rd:.6g}, and the distortion never produces a radius beyond "
            f"r_d = {rho_max:.6g} (reached at the undistorted radius r = {r_max:.6g}, where "
            "r g(r^2) stops increasing and the lens folds the image onto itself)"
        )
    elif dom.p != 0.0 and fold is not None and rd >= fold[0] and code != _FOLDED:
        rf = float(np.hypot(fold[1], fold[2]))
        why = (
            f"it lies beyond the image of the fold: {region} ends, in the direction of the point, "
            f"at the fold point ({fold[1]:.6g}, {fold[2]:.6g}) (undistorted radius {rf:.6g}, "
            f"det J = 0), which the lens distorts to the radius {fold[0]:.6g}, less than this "
            f"point's r_d = {rd:.6g}"
        )
    elif code == _FOLDED:
        xs, ys = float(x[first]), float(y[first])
        r = float(np.hypot(xs, ys))
        sigma = (c[4] * xs + c[3] * ys) / r if r > 0 else 0.0
        rf = float(_fold_radii(dom, [sigma])[0])
        why = (
            f"the only solution found, ({xs:.6g}, {ys:.6g}) at the undistorted radius {r:.6g}, lies "
            f"outside {region}: in its direction the lens folds at the radius {rf:.6g} "
            "(det J = 0 there), where the distortion is not invertible"
        )
    elif code == _SINGULAR:
        why = "the Jacobian of the distortion is singular there (zero determinant or overflow)"
    else:
        why = f"the residual was still above tol = {tol:g} after max_iter = {max_iter} Newton steps"
    res = float(resid[first])
    return (
        f"{what}: {failed.size} of {status.size} point(s) could not be undistorted, the first "
        f"at index {index_text}, the distorted point ({xf:.6g}, {yf:.6g}) "
        f"in normalised units, residual {res:.3g}: {why}. Pass on_failure='nan' to get NaN for "
        "such points instead."
    )


def _undistort_checked(pts, d, tol, max_iter, on_failure, what):
    """Undistort validated normalised points ``pts`` (..., N, 2) with validated ``d``."""
    if d.size == 0 or not d.any():
        return pts.copy()
    flat = pts.reshape(-1, 2)
    return _undistort_columns(flat[:, 0], flat[:, 1], pts.shape, d, tol, max_iter, on_failure, what)


def _undistort_columns(xd, yd, shape, d, tol, max_iter, on_failure, what, W=None):
    """Undistort the 1-D columns ``xd, yd`` into a new array of ``shape`` (..., N, 2).

    ``W``: an optional workspace for :func:`_undistort_xy` holding ``xd, yd`` in its rows 2 and 3.
    """
    out = np.empty(shape)
    flat = out.reshape(-1, 2)
    x, y, status, resid = _undistort_xy(xd, yd, d, tol, max_iter, flat[:, 0], flat[:, 1], W, flat)
    if status is not None:
        if on_failure == "raise":
            raise ConvergenceError(
                _failure_message(status, resid, shape[:-1], xd, yd, d, x, y, tol, max_iter, what)
            )
        flat[status != _OK] = np.nan
    return out


def undistort(
    points_distorted,
    dist,
    *,
    tol: float = DEFAULT_TOL,
    max_iter: int = DEFAULT_MAX_ITER,
    on_failure: str = "raise",
) -> np.ndarray:
    r"""Undistort normalised image coordinates: the exact inverse of :func:`camlib.distort`.

    Parameters
    ----------
    points_distorted : array_like, shape (..., N, 2)
        Distorted normalised coordinates ``(x_d, y_d)`` (dimensionless; the
        plane z = 1, origin at the principal point).
    dist : array_like or None
        ``(k1, k2, p1, p2[, k3[, k4, k5, k6]])``: 4, 5 or 8 terms in OpenCV's
        order, or None. None or all zeros return a copy of the input.
    tol : float, optional
        Tolerance on the residual :math:`\max(|x_d(x, y) - x_d|, |y_d(x, y) - y_d|)`
        of every point, in normalised units (multiplied by
        :math:`|x_d| + |y_d|` for points farther than that from the centre).
        Default ``1e-14``: about 1e-11 px on a camera with f = 1000 px.
    max_iter : int, optional
        Largest number of Newton steps (default 30; 4 to 6 are typical).
    on_failure : {"raise", "nan"}, optional
        What to do with points that cannot be undistorted: raise
        :class:`camlib.ConvergenceError` (default), or return NaN for them.

    Returns
    -------
    ndarray, shape (..., N, 2)
        Undistorted (ideal) normalised coordinates ``(x, y)``, the solution of
        the slides' E14 (OpenCV's model, E13 truncated) read backwards:

    .. math::

        x\, g(r^2) + 2 p_1 x y + p_2 (r^2 + 2 x^2) = x_d, \qquad
        y\, g(r^2) + p_1 (r^2 + 2 y^2) + 2 p_2 x y = y_d,

    with :math:`g = (1 + k_1 r^2 + k_2 r^4 + k_3 r^6) / (1 + k_4 r^2 + k_5 r^4 + k_6 r^6)`,
    found by Newton's method,
    :math:`\mathbf{x} \leftarrow \mathbf{x} - J^{-1} (\mathbf{x}_d(\mathbf{x}) - \mathbf{x}_d)`,
    from the first guess :math:`\mathbf{x}_d / g(r_d^2)`.

    Notes
    -----
    Where numba is installed, inputs of at least 4096 points whose lens has
    no rational part run the first passes as one compiled loop
    (:mod:`camlib._undistort_kernel`); the acceptance of every point and the
    fallbacks are the same, and so are the results, to 1e-13.
    ``CAMLIB_JIT=0`` in the environment turns the kernel off.

    Raises
    ------
    ValueError
        Points not of shape (..., N, 2) or not finite; ``dist`` not of length
        4, 5 or 8; bad ``tol``, ``max_iter`` or ``on_failure``.
    camlib.ConvergenceError
        (a ``ValueError``) When some points cannot be undistorted and
        ``on_failure="raise"``: no solution in the lens's invertible region
        (where :math:`\det J > 0` on the segment from the centre, see the
        module's text), a singular Jacobian, or not within ``max_iter``
        steps. The message gives how many, the first index, the residual
        reached and why (beyond a fold: where the fold lies in that
        direction, and the radius its image reaches).

    Examples
    --------
    A barrel lens pulled the point (0.5, 0) in to 0.475; undistorting brings it back:

    >>> undistort([[0.475, 0.0]], [-0.2, 0.0, 0.0, 0.0])
    array([[0.5, 0. ]])

    With k1 = -0.35 the lens folds at r = 0.976, whose image is r_d = 0.65;
    nothing distorts to r_d = 0.7:

    >>> undistort([[0.7, 0.0]], [-0.35, 0, 0, 0], on_failure="nan")
    array([[nan, nan]])
    """
    pts = as_points(points_distorted, 2, "points_distorted")
    d = as_dist(dist)
    tol, max_iter = _check_options(tol, max_iter, on_failure)
    return _undistort_checked(pts, d, tol, max_iter, on_failure, "undistort")


def _as_new_camera(P, name: str) -> np.ndarray:
    """``P`` as a (3, 3) matrix: a (3, 4) projection matrix keeps its left 3 x 3, as OpenCV does."""
    a = _to_float_array(P, name)
    if a.shape not in ((3, 3), (3, 4)):
        raise ValueError(f"{name}: received an array of shape {a.shape}, expected shape (3, 3) or (3, 4)")
    return as_matrix(a[:, :3], (3, 3), name)


def undistort_points(
    pixels,
    K,
    dist=None,
    *,
    R=None,
    P=None,
    tol: float = DEFAULT_TOL,
    max_iter: int = DEFAULT_MAX_ITER,
    on_failure: str = "raise",
) -> np.ndarray:
    r"""Distorted pixels to undistorted normalised coordinates, exactly: ``cv2.undistortPoints``.

    Parameters
    ----------
    pixels : array_like, shape (..., N, 2)
        Observed (distorted) pixel coordinates ``(u, v)``, OpenCV's pixel
        convention (pixel centres at whole numbers).
    K : array_like, shape (3, 3)
        Camera matrix (pixels), skew allowed.
    dist : array_like or None
        ``(k1, k2, p1, p2[, k3[, k4, k5, k6]])`` or None (no distortion).
    R : array_like, shape (3, 3), optional
        A rectifying transformation applied to the undistorted ray
        :math:`(x, y, 1)`, as OpenCV's ``R`` (for stereo rectification).
    P : array_like, shape (3, 3) or (3, 4), optional
        A new camera matrix: when given, the result is in its pixels, as
        ``cv2.undistortPoints(..., P=P)`` (a (3, 4) matrix is used through
        its left 3 x 3 columns, as OpenCV does).
    tol, max_iter, on_failure
        As for :func:`undistort`.

    Returns
    -------
    ndarray, shape (..., N, 2)
        Without ``P``: the ideal normalised coordinates ``(x, y)`` (on the
        plane z = 1) of each pixel, what ``cv2.undistortPoints(pixels, K,
        dist)`` returns (reshaped to rows), but the exact inverse of the
        distortion:

    .. math::

        (x_d, y_d, 1)^\top = K^{-1} (u, v, 1)^\top, \qquad
        (x, y) = \mathrm{undistort}(x_d, y_d),

    then :math:`(x', y', w)^\top = P R (x, y, 1)^\top` and the result
    :math:`(x'/w, y'/w)` when ``R`` or ``P`` is given.

    Notes
    -----
    ``cv2.undistortPoints`` ignores the skew ``K[0, 1]`` (as
    ``cv2.projectPoints`` does); camlib applies it, so that
    ``undistort_points`` inverts :func:`camlib.project` and
    :func:`camlib.intrinsics.norm2image` for every ``K``. With zero skew the
    two agree to rounding once OpenCV is iterated to convergence.

    Inputs of at least 4096 points may run through a compiled kernel, as in
    :func:`undistort` (numba; ``CAMLIB_JIT=0`` turns it off).

    Raises
    ------
    ValueError
        Bad pixels, ``K`` (not upper triangular, zero focal length), ``dist``,
        ``R`` or ``P``.
    camlib.ConvergenceError
        As for :func:`undistort`.

    Examples
    --------
    A pixel 40 px right of the centre of a barrel lens (k1 = -0.2) comes from
    farther out:

    >>> K = [[800.0, 0, 320], [0, 800, 240], [0, 0, 1]]
    >>> undistort_points([[700.0, 240.0]], K, [-0.2, 0, 0, 0])
    array([[0.5, 0. ]])
    >>> undistort_points([[700.0, 240.0]], K, [-0.2, 0, 0, 0], P=K)
    array([[720., 240.]])
    """
    pix = as_points(pixels, 2, "pixels")
    K = as_intrinsics(K)
    d = as_dist(dist)
    tol, max_iter = _check_options(tol, max_iter, on_failure)
    Hm = None if R is None else as_matrix(R, (3, 3), "R")
    if P is not None:
        Pm = _as_new_camera(P, "P")
        Hm = Pm if Hm is None else Pm @ Hm
    # K^-1, as camlib.intrinsics.image2norm: y = (v - c_v) / f_v, x = (u - c_u - skew y) / f_u,
    # computed here straight into the two columns the Newton kernel works on.
    flat = pix.reshape(-1, 2)
    distorted = d.size != 0 and bool(d.any())
    # Rows 2 and 3 of the Newton kernel's workspace (_undistort_xy), both at once.
    W = _workspace(18 if distorted else 4, flat.shape[0])
    XD = W[2:4]
    np.subtract(flat.T, K[:2, 2:3], out=XD)
    if K[0, 1] != 0:
        XD[1] /= K[1, 1]
        XD[0] -= K[0, 1] * XD[1]
        XD[0] /= K[0, 0]
    else:
        np.divide(XD, np.array([[K[0, 0]], [K[1, 1]]]), out=XD)
    xd, yd = XD
    if not distorted:
        out = np.empty(pix.shape)
        of = out.reshape(-1, 2)
        of[:, 0] = xd
        of[:, 1] = yd
    else:
        out = _undistort_columns(xd, yd, pix.shape, d, tol, max_iter, on_failure, "undistort_points", W)
    if Hm is None:
        return out
    H = Hm
    w = out[..., 0] * H[2, 0] + out[..., 1] * H[2, 1] + H[2, 2]
    res = np.empty_like(out)
    with np.errstate(divide="ignore", invalid="ignore"):
        for i in (0, 1):
            res[..., i] = (out[..., 0] * H[i, 0] + out[..., 1] * H[i, 1] + H[i, 2]) / w
    return res


def _as_image(image, name: str = "image") -> np.ndarray:
    """An image for :func:`cv2.remap`: (H, W) or (H, W, C), C in 1..4, a dtype OpenCV samples."""
    if not isinstance(image, np.ndarray):
        raise ValueError(f"{name}: received {_describe(image)}, expected a numpy array (H, W) or (H, W, C)")
    ok_dtypes = (np.uint8, np.uint16, np.int16, np.float32, np.float64)
    if image.dtype.type not in ok_dtypes:
        raise ValueError(
            f"{name}: received {_describe(image)}, expected dtype uint8, uint16, int16, float32 or float64"
        )
    if image.ndim not in (2, 3) or (image.ndim == 3 and not 1 <= image.shape[2] <= 4):
        raise ValueError(
            f"{name}: received {_describe(image)}, expected shape (H, W) (grey) or (H, W, C) "
            "with C = 1 to 4 channels"
        )
    if image.shape[0] < 1 or image.shape[1] < 1:
        raise ValueError(f"{name}: received {_describe(image)}, expected at least one pixel")
    return image


#: The last few maps of :func:`undistort_image`, keyed by image size, K, dist
#: and new_K: undistorting a folder of photos from one camera computes them once.
_MAPS_CACHE: dict = {}
_MAPS_CACHE_SIZE = 4


def _undistort_maps(width: int, height: int, K, dist, new_K) -> tuple[np.ndarray, np.ndarray]:
    """Where each pixel of the undistorted image comes from in the distorted one (float32 maps)."""
    from camlib.intrinsics import image2norm, norm2image

    key = (width, height, K.tobytes(), dist.tobytes(), new_K.tobytes())
    maps = _MAPS_CACHE.get(key)
    if maps is not None:
        return maps
    grid = np.empty((height, width, 2))
    grid[..., 0] = np.arange(width, dtype=np.float64)
    grid[..., 1] = np.arange(height, dtype=np.float64)[:, None]
    norm = image2norm(grid.reshape(-1, 2), new_K)
    xd, yd = _distort_xy(norm[:, 0], norm[:, 1], dist)
    src = norm2image(np.stack([xd, yd], axis=-1), K)
    map_x = src[:, 0].reshape(height, width).astype(np.float32)
    map_y = src[:, 1].reshape(height, width).astype(np.float32)
    map_x.flags.writeable = False
    map_y.flags.writeable = False
    if len(_MAPS_CACHE) >= _MAPS_CACHE_SIZE:
        _MAPS_CACHE.pop(next(iter(_MAPS_CACHE)), None)
    _MAPS_CACHE[key] = (map_x, map_y)
    return map_x, map_y


def undistort_image(
    image,
    K,
    dist,
    *,
    new_K=None,
    interpolation: str = "linear",
    border_value: float = 0.0,
) -> np.ndarray:
    r"""Undistort a whole image: what it would look like through an ideal pinhole.

    Parameters
    ----------
    image : ndarray, shape (H, W) or (H, W, C)
        The distorted photograph, grey or colour (C = 1 to 4 channels), dtype uint8,
        uint16, int16, float32 or float64.
    K : array_like, shape (3, 3)
        Camera matrix of the photograph (pixels).
    dist : array_like or None
        ``(k1, k2, p1, p2[, k3[, k4, k5, k6]])`` or None.
    new_K : array_like, shape (3, 3), optional
        Camera matrix of the undistorted image (default ``K``), as
        ``cv2.undistort``'s ``newCameraMatrix``.
    interpolation : {"nearest", "linear", "cubic", "lanczos4"}, optional
        How to sample the photograph between its pixels (default bilinear).
    border_value : float, optional
        The value of output pixels whose source lies outside the photograph.

    Returns
    -------
    ndarray, same shape and dtype as ``image``
        The undistorted image. No inverse is needed: for every output pixel
        ``(u, v)``, camlib's forward model gives where it comes from,

    .. math::

        (x, y, 1)^\top = K_{new}^{-1} (u, v, 1)^\top, \qquad
        (u_d, v_d, 1)^\top = K\, (\mathrm{distort}(x, y), 1)^\top,

    and the photograph is sampled there with ``cv2.remap`` (OpenCV used only
    as an interpolation library).

    Raises
    ------
    ValueError
        ``image`` not an image array (wrong number of dimensions or channels,
        unsupported dtype); bad ``K``, ``dist``, ``new_K`` or
        ``interpolation``.

    Examples
    --------
    Without distortion the image comes back unchanged:

    >>> img = np.arange(12, dtype=np.uint8).reshape(3, 4)
    >>> K = [[2.0, 0, 1.5], [0, 2, 1], [0, 0, 1]]
    >>> bool((undistort_image(img, K, None) == img).all())
    True
    """
    import cv2

    image = _as_image(image)
    K = as_intrinsics(K)
    d = as_dist(dist)
    new_K = K if new_K is None else as_intrinsics(new_K, "new_K")
    if interpolation not in _INTERPOLATIONS:
        raise ValueError(f"interpolation: received {interpolation!r}, expected one of {_INTERPOLATIONS}")
    try:
        border = float(border_value)
    except (TypeError, ValueError):
        raise ValueError(f"border_value: received {_describe(border_value)}, expected a number") from None
    flags = {
        "nearest": cv2.INTER_NEAREST,
        "linear": cv2.INTER_LINEAR,
        "cubic": cv2.INTER_CUBIC,
        "lanczos4": cv2.INTER_LANCZOS4,
    }[interpolation]
    height, width = image.shape[:2]
    map_x, map_y = _undistort_maps(width, height, K, d, new_K)
    out = cv2.remap(image, map_x, map_y, flags, borderMode=cv2.BORDER_CONSTANT, borderValue=(border,) * 4)
    return out.reshape(image.shape)
