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

**Where the inverse exists.** Along a ray from the principal point the
distortion maps the radius ``r`` to :math:`\rho(r) = r\, g(r^2)`. A barrel lens
(``k1 < 0``) makes :math:`\rho` increase, reach a maximum at some radius
:math:`r_{max}` and then decrease: the distortion folds the plane onto itself,
and distorted points beyond :math:`\rho(r_{max})` have no preimage at all.
camlib finds :math:`r_{max}` exactly, as the smallest positive root of the
polynomial numerator of :math:`d\rho/dr` (or of the rational model's
denominator, a pole), and accepts only solutions inside that radius where the
Jacobian's determinant is positive (the distortion does not fold there).
Points that cannot be undistorted raise :class:`camlib.ConvergenceError`, or
become NaN with ``on_failure="nan"``.

**How it is computed.** All points are iterated at once, as numpy arrays. The
first guess is one fixed-point step of the radial part,
:math:`\mathbf{x}_0 = \mathbf{x}_d / g(r_d^2)`; every pass then evaluates the
residual and the Jacobian of the distortion (the model of
:mod:`camlib.distortion`, in one fused in-place kernel, checked against that
module's kernels by the tests) and takes the step
:math:`\mathbf{x} \leftarrow \mathbf{x} - J^{-1} (\mathbf{x}_d(\mathbf{x}) - \mathbf{x}_d)`.
Converged points leave the iteration; a step that makes a residual grow, or
crosses the fold radius, is halved. Points that still fail get a second
chance from the exact solution of the radial part (found by bisection inside
the fold), which rescues strongly distorted points next to the fold. On the
benchmark's lens (k1 = -0.35, ``bench/bench_undistort.py``) 4 to 5 passes
take every point from 66 px of distortion to a residual below 1e-14, about
1e-11 px, in about 1.4 times the time of OpenCV's five fixed-point steps.
"""

from __future__ import annotations

import functools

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
    monotonic for all radii. Tangential terms are not taken into account.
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


# ---------------------------------------------------------------------------
# The kernel: vectorised Newton on flat arrays, unchecked
# ---------------------------------------------------------------------------

#: Points per block of the kernel: bounds the workspace (22 rows of float64, 11 MB).
_BLOCK = 1 << 16
_N_TMP = 14  # rows of the workspace used by _newton_increment
_RETIRE = 2  # converged points leave the working set once they are >= 1 / _RETIRE of it


def _newton_increment(W, m, x, y, xd, yd, c):
    r"""The residual at ``(x, y)`` and Newton's increment, fused and in place.

    ``c = (k1, k2, k3, p1, p2, k4, k5, k6, rational)`` as unpacked by
    :func:`camlib.distortion._coefficients`; ``W`` a workspace of at least
    ``_N_TMP`` rows of length ``>= m``. Returns views into ``W``:
    ``(fx, fy, dx, dy, det, r2)`` with ``(fx, fy) = distort(x, y) - (x_d, y_d)``,
    ``det`` the determinant of the Jacobian ``J`` of the distortion at
    ``(x, y)``, ``(dx, dy) = J^{-1} (fx, fy)`` and ``r2 = x^2 + y^2``.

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


def _undistort_xy(xd, yd, dist, tol=DEFAULT_TOL, max_iter=DEFAULT_MAX_ITER, X=None, Y=None):
    """Newton's method on 1-D float64 arrays (any strides); unchecked.

    ``dist`` is a validated, non-empty OpenCV-ordered vector. The undistorted
    coordinates are written into ``X`` and ``Y`` (new arrays if None, or
    views, such as the columns of an output array). Returns ``(X, Y, status,
    residual, r_max, rho_max)``: a status per point (``_OK``,
    ``_NOT_CONVERGED``, ``_SINGULAR``, ``_FOLDED``) and the final residual per
    point (both ``None`` when every point converged), and the lens's fold
    radius and its image (:func:`_fold_radius`).
    """
    n = xd.shape[0]
    c = _coefficients(dist)
    r_max, rho_max = _fold_radius(tuple(float(v) for v in dist))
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
    _newton_blocks(xd, yd, c, r_max, thr, max_iter, X, Y, RES, DET, R2)

    # Accept converged points on the invertible side of the fold only: inside
    # r_max, with a positive Jacobian determinant. Checked first by reductions.
    r_max2 = r_max * r_max
    if (
        np.isscalar(thr)
        and RES.max(initial=0.0) <= thr
        and DET.min(initial=1.0) > 0.0
        and R2.max(initial=0.0) < r_max2
    ):
        return X, Y, None, None, r_max, rho_max
    converged = RES <= thr
    good = converged & (DET > 0.0) & (R2 < r_max2)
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
        _newton_blocks(xd[j], yd[j], c, r_max, tj, max_iter, Xj, Yj, Rj, Dj, R2j, radial_start=True)
        better = (Rj <= tj) & (Dj > 0.0) & (R2j < r_max2)
        jb = j[better]
        X[jb], Y[jb], RES[jb], DET[jb], R2[jb] = Xj[better], Yj[better], Rj[better], Dj[better], R2j[better]
        good[jb] = True
        converged[jb] = True
    if good.all():
        return X, Y, None, None, r_max, rho_max
    status = np.full(n, _NOT_CONVERGED, dtype=np.int8)
    status[good] = _OK
    status[converged & ~good] = _FOLDED
    singular = ~converged & ~(np.abs(DET) > 0.0)
    status[singular | ~(np.isfinite(X) & np.isfinite(Y))] = _SINGULAR
    return X, Y, status, RES, r_max, rho_max


def _newton_blocks(xd, yd, c, r_max, thr, max_iter, X, Y, RES, DET, R2, radial_start=False):
    """:func:`_newton_block` over blocks of at most ``_BLOCK`` points, with one workspace."""
    n = xd.shape[0]
    W = np.empty((_N_TMP + 8, min(n, _BLOCK)))
    # Points that cannot converge may overflow on the way; their status says so.
    with np.errstate(over="ignore", invalid="ignore", divide="ignore"):
        for s in range(0, n, _BLOCK):
            e = min(n, s + _BLOCK)
            t = thr if np.isscalar(thr) else thr[s:e]
            out = (X[s:e], Y[s:e], RES[s:e], DET[s:e], R2[s:e])
            _newton_block(W, xd[s:e], yd[s:e], c, r_max, t, max_iter, *out, radial_start)


def _newton_block(W, xd, yd, c, r_max, thr, max_iter, X, Y, RES, DET, R2, radial_start=False):
    """Undistort one block of points; results into the views ``X, Y, RES, DET, R2``.

    ``thr`` is the tolerance, a number or one per point. Every pass evaluates
    the residual and the Newton increment of all working points at once.
    Converged points leave the working set once at least half of it has
    converged (compacting the arrays costs about as much as a pass, so it is
    not done for a few points); the others take a Newton step. A point whose
    residual grew (or became NaN), or which stepped across the fold radius
    ``r_max``, is moved half-way back towards its previous iterate
    (backtracking) before the next pass.

    The first guess is one fixed-point step of the radial part, or with
    ``radial_start`` (slower, for the points that failed from that guess) the
    exact solution of the radial part, found by bisection inside the fold.
    """
    n = xd.shape[0]
    folds = bool(np.isfinite(r_max))
    r_max2 = r_max * r_max
    w = W[:, :n]
    xa, ya, xb, yb, xdw, ydw, res_prev, rbuf = (w[_N_TMP + i] for i in range(8))
    np.copyto(xdw, xd)
    np.copyto(ydw, yd)
    scalar_thr = np.isscalar(thr)

    # First guess: one fixed-point step of the radial part, x = x_d / g(r_d^2)
    # (checked by reductions: g > 0 and the guess inside the fold radius).
    rd2 = np.multiply(xdw, xdw, out=w[0])
    rd2 += np.multiply(ydw, ydw, out=w[1])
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
            bad = ~(g > 0.0)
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
    for it in range(max_iter + 1):
        fx, fy, dx, dy, det, r2 = _newton_increment(w, m, x[:m], y[:m], xdw[:m], ydw[:m], c)
        r = np.abs(fx, out=rbuf[:m])
        np.maximum(r, np.abs(fy, out=w[11, :m]), out=r)
        r_hi = float(r.max())  # NaN if any residual is NaN
        if 0 < it < max_iter and (
            r_hi != r_hi or bool((r > res_prev[:m]).any()) or (folds and float(r2.max()) >= r_max2)
        ):
            # Backtracking: res_prev holds max(previous residual, tol), so only
            # unconverged points that got worse, NaN, or crossed the fold qualify.
            worse = np.less_equal(r, res_prev[:m])
            np.logical_not(worse, out=worse)
            if folds:
                worse |= r2 >= r_max2
            _backtrack(np.flatnonzero(worse), x, y, xp, yp, xdw, ydw, r, res_prev, dx, dy, det, r2, c, r_max2)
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
            continue
        # The Newton step, into the other pair of buffers.
        np.subtract(x[:m], dx, out=xp[:m])
        np.subtract(y[:m], dy, out=yp[:m])
        np.maximum(r, t, out=res_prev[:m])
        x, y, xp, yp = xp, yp, x, y


def _backtrack(j, x, y, xp, yp, xd, yd, r, r_prev, dx, dy, det, r2, c, r_max2, tries=10):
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
        still = ~((rt < r_prev[todo]) & (tx * tx + ty * ty < r_max2))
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


def _failure_message(status, resid, shape, xd, yd, r_max, rho_max, tol, max_iter, what):
    failed = np.flatnonzero(status)
    first = int(failed[0])
    index = tuple(int(i) for i in np.unravel_index(first, shape))
    index_text = str(index[0]) if len(index) == 1 else str(index)
    rd = float(np.hypot(xd[first], yd[first]))
    code = int(status[first])
    if np.isfinite(rho_max) and rd >= rho_max:
        why = (
            f"it lies outside the invertible radius of this lens: its distorted radius is "
            f"r_d = {rd:.6g}, and the distortion never produces a radius beyond "
            f"r_d = {rho_max:.6g} (reached at the undistorted radius r = {r_max:.6g}, where "
            "r g(r^2) stops increasing and the lens folds the image onto itself)"
        )
    elif code == _FOLDED:
        why = (
            f"the only solution found lies beyond the fold of this lens (undistorted radius "
            f"r >= {r_max:.6g}, or a negative Jacobian determinant), where the distortion is not "
            "invertible"
        )
    elif code == _SINGULAR:
        why = "the Jacobian of the distortion is singular there (zero determinant or overflow)"
    else:
        why = f"the residual was still above tol = {tol:g} after max_iter = {max_iter} Newton steps"
    res = float(resid[first])
    return (
        f"{what}: {failed.size} of {status.size} point(s) could not be undistorted, the first "
        f"at index {index_text}, the distorted point ({float(xd[first]):.6g}, {float(yd[first]):.6g}) "
        f"in normalised units, residual {res:.3g}: {why}. Pass on_failure='nan' to get NaN for "
        "such points instead."
    )


def _undistort_checked(pts, d, tol, max_iter, on_failure, what):
    """Undistort validated normalised points ``pts`` (..., N, 2) with validated ``d``."""
    if d.size == 0 or not d.any():
        return pts.copy()
    flat = pts.reshape(-1, 2)
    return _undistort_columns(flat[:, 0], flat[:, 1], pts.shape, d, tol, max_iter, on_failure, what)


def _undistort_columns(xd, yd, shape, d, tol, max_iter, on_failure, what):
    """Undistort the 1-D columns ``xd, yd`` into a new array of ``shape`` (..., N, 2)."""
    out = np.empty(shape)
    flat = out.reshape(-1, 2)
    x, y, status, resid, r_max, rho_max = _undistort_xy(xd, yd, d, tol, max_iter, flat[:, 0], flat[:, 1])
    if status is not None:
        if on_failure == "raise":
            raise ConvergenceError(
                _failure_message(status, resid, shape[:-1], xd, yd, r_max, rho_max, tol, max_iter, what)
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

    Raises
    ------
    ValueError
        Points not of shape (..., N, 2) or not finite; ``dist`` not of length
        4, 5 or 8; bad ``tol``, ``max_iter`` or ``on_failure``.
    camlib.ConvergenceError
        (a ``ValueError``) When some points cannot be undistorted and
        ``on_failure="raise"``: beyond the radius where the lens folds (see
        the module's text), at a singular Jacobian, or not within
        ``max_iter`` steps. The message gives how many, the first index, the
        residual reached and why.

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
    yd = flat[:, 1] - K[1, 2]
    yd /= K[1, 1]
    xd = flat[:, 0] - K[0, 2]
    if K[0, 1] != 0:
        xd -= K[0, 1] * yd
    xd /= K[0, 0]
    if d.size == 0 or not d.any():
        out = np.empty(pix.shape)
        of = out.reshape(-1, 2)
        of[:, 0] = xd
        of[:, 1] = yd
    else:
        out = _undistort_columns(xd, yd, pix.shape, d, tol, max_iter, on_failure, "undistort_points")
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
