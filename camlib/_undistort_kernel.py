r"""The fast passes of :mod:`camlib.undistortion`, compiled: one loop over the points.

:func:`camlib.undistortion._fast_passes` runs its fixed sequence (first guess,
Newton, a chord step, the residual) as about 116 numpy calls on whole arrays.
Each call reads and writes arrays of the size of the input, so on 1e4 points
the time goes into moving a working set of 1.7 MB through the caches, not into
arithmetic (BENCHMARKS.md, Undistortion). :func:`fast_passes` is the same
sequence written per point, which touches only its input and output; where
numba is installed, :func:`compiled` compiles it once (machine code, cached on
disk next to this file when that is writable) and :mod:`camlib.undistortion`
uses it for inputs of at least :data:`MIN_POINTS` points.

Nothing depends on it: without numba, with ``CAMLIB_JIT=0`` in the
environment, or for fewer points, the numpy passes run instead, and both feed
the same acceptance rule and the same fallbacks. The kernel only proposes a
solution per point and says whether it is certainly acceptable; a point it
does not vouch for is checked and, if need be, solved again by the numpy code.
The arithmetic is IEEE double precision, operation by operation (no
``fastmath``), in the order written here.

The model (as :func:`camlib.undistortion._newton_increment`): with
:math:`g = 1 + k_1 r^2 + k_2 r^4 + k_3 r^6`, :math:`g' = dg/d(r^2)` and
:math:`h = g + 2 p_2 x + 2 p_1 y`,

.. math::

    x_d = x h + p_2 r^2, \quad y_d = y h + p_1 r^2, \quad
    J = \begin{pmatrix} h + 2 g' x^2 + 4 p_2 x & 2 g' x y + 2 p_1 x + 2 p_2 y \\
                        2 g' x y + 2 p_1 x + 2 p_2 y & h + 2 g' y^2 + 4 p_1 y \end{pmatrix}.
"""

from __future__ import annotations

import os
import threading
import warnings

#: Smallest number of points for which :mod:`camlib.undistortion` uses the
#: compiled kernel. Below it the numpy passes cost less than a millisecond,
#: and a process that never undistorts more points never imports numba (its
#: import and the load of the cached machine code take about half a second).
MIN_POINTS = 4096

#: Environment variable that turns the compiled kernel off when set to ``0``.
ENV = "CAMLIB_JIT"

# numba's signature: xd, yd (contiguous), k1, k2, k3, p1, p2, h (7 coefficients),
# tol, r_inner^2, out (2 n values, x and y interleaved), ok (n booleans)
_SIGNATURE = "void(f8[::1], f8[::1], f8, f8, f8, f8, f8, f8[::1], f8, f8, f8[::1], b1[::1])"


def fast_passes(xd, yd, k1, k2, k3, p1, p2, h, tol, r_inner2, out, ok):
    r"""Undistort each point ``(xd[i], yd[i])`` by a first guess, one Newton step and one chord step.

    Parameters
    ----------
    xd, yd : ndarray, shape (n,), float64, contiguous
        Distorted normalised coordinates.
    k1, k2, k3, p1, p2 : float
        The lens (OpenCV's five terms; no rational part).
    h : ndarray, shape (7,)
        The radial inverse :math:`r = \rho\, h(\rho^2)` of
        :func:`camlib.undistortion._radial_inverse_power`, highest power first.
    tol : float
        Absolute tolerance on each component of the residual.
    r_inner2 : float
        :math:`r_{inner}^2` of :func:`camlib.undistortion._domain`: inside it
        the lens is invertible in every direction.
    out : ndarray, shape (2 n,), float64, contiguous
        Receives ``x0, y0, x1, y1, ...``, the rows of an ``(n, 2)`` array.
    ok : ndarray, shape (n,), bool
        Receives True where the point is certainly acceptable: both
        components of its residual within ``tol`` and :math:`x^2 + y^2 <
        r_{inner}^2` (NaN gives False).

    Notes
    -----
    The first guess removes the tangential shift of the radial inverse once,
    :math:`\mathbf{w} = \mathbf{x}_d - h(\rho_d^2)^2\, t(\mathbf{x}_d)`,
    :math:`\mathbf{x}_0 = \mathbf{w}\, h(|\mathbf{w}|^2)`; then
    :math:`\mathbf{x}_1 = \mathbf{x}_0 - J_0^{-1} F(\mathbf{x}_0)` and
    :math:`\mathbf{x}_2 = \mathbf{x}_1 - J_0^{-1} F(\mathbf{x}_1)`, with
    :math:`F(\mathbf{x}) = \mathrm{distort}(\mathbf{x}) - \mathbf{x}_d` and
    the Jacobian :math:`J_0` at the first guess; ``ok`` is decided on
    :math:`F(\mathbf{x}_2)`. Run uncompiled, this is plain Python (the tests
    compare the two).
    """
    n = xd.shape[0]
    h0, h1, h2, h3, h4, h5, h6 = h[0], h[1], h[2], h[3], h[4], h[5], h[6]
    for i in range(n):
        xdi = xd[i]
        ydi = yd[i]
        # First guess: w = x_d - h(rho_d^2)^2 t(x_d), x0 = w h(|w|^2)
        s = xdi * xdi + ydi * ydi
        hv = (((((h0 * s + h1) * s + h2) * s + h3) * s + h4) * s + h5) * s + h6
        hh = hv * hv
        xy2 = 2.0 * xdi * ydi
        wx = xdi - hh * (p1 * xy2 + p2 * (s + 2.0 * xdi * xdi))
        wy = ydi - hh * (p1 * (s + 2.0 * ydi * ydi) + p2 * xy2)
        s = wx * wx + wy * wy
        hv = (((((h0 * s + h1) * s + h2) * s + h3) * s + h4) * s + h5) * s + h6
        x = wx * hv
        y = wy * hv
        # Three evaluations of the residual: at the first guess (with the Jacobian
        # J0 there, and Newton's step), after it (the chord step, with J0), and at
        # the result, which decides.
        a = b = d = 0.0
        for k in range(3):
            xx = x * x
            yy = y * y
            r2 = xx + yy
            g = ((k3 * r2 + k2) * r2 + k1) * r2 + 1.0
            hx = g + 2.0 * p2 * x + 2.0 * p1 * y
            fx = x * hx + p2 * r2 - xdi
            fy = y * hx + p1 * r2 - ydi
            if k == 0:
                gp = (6.0 * k3 * r2 + 4.0 * k2) * r2 + 2.0 * k1  # 2 g'
                a = hx + gp * xx + 4.0 * p2 * x
                d = hx + gp * yy + 4.0 * p1 * y
                b = gp * x * y + 2.0 * p1 * x + 2.0 * p2 * y
                idet = 1.0 / (a * d - b * b)
                a *= idet
                b *= idet
                d *= idet
            if k < 2:
                x -= d * fx - b * fy
                y -= a * fy - b * fx
        out[2 * i] = x
        out[2 * i + 1] = y
        ok[i] = (abs(fx) <= tol) & (abs(fy) <= tol) & (r2 < r_inner2)


_lock = threading.Lock()
_state: dict = {}  # "kernel": the compiled function, or None once it is known to be unavailable


def enabled() -> bool:
    """Whether the environment allows the compiled kernel (``CAMLIB_JIT`` is not ``0``)."""
    return os.environ.get(ENV, "1").strip() != "0"


def compiled():
    """The compiled :func:`fast_passes`, or None where it is not available.

    None when ``CAMLIB_JIT=0``, when numba is not installed or cannot be
    imported (an incompatible numpy, a sandbox that does not allow it), and
    when compiling fails, which is a defect and warns once. Compiled on the
    first call, under a lock; the machine code is cached on disk next to this
    module, or in numba's user-wide cache where that folder is read-only, or
    not at all where neither can be written.
    """
    if not enabled():
        return None
    try:
        return _state["kernel"]
    except KeyError:
        pass
    with _lock:
        if "kernel" not in _state:
            _state["kernel"] = _compile()
    return _state["kernel"]


def _compile():
    try:
        import numba
    except Exception:  # not installed, or refused (ImportError and whatever an import hook raises)
        return None
    options = dict(nogil=True, error_model="numpy")
    try:
        try:
            return numba.njit(_SIGNATURE, cache=True, **options)(fast_passes)
        except RuntimeError as exc:
            # numba finds no writable place for its cache ("no locator available")
            if "cache" not in str(exc):
                raise
            return numba.njit(_SIGNATURE, cache=False, **options)(fast_passes)
    except Exception as exc:
        warnings.warn(
            f"camlib: the compiled undistortion kernel failed to compile with numba "
            f"{getattr(numba, '__version__', '?')} ({type(exc).__name__}: {exc}); "
            "undistortion uses its numpy passes instead",
            RuntimeWarning,
            stacklevel=3,
        )
        return None
