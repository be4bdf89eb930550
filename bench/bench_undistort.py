"""Benchmark: camlib.undistort_points against cv2.undistortPoints on a strongly distorted lens.

A script, not a test (``make bench``). In one run it draws ideal points
uniformly over the image of a 640 x 480 camera (seeded), distorts them with
the lens below, maps them to pixels, then undistorts the pixels with camlib and
with OpenCV and compares both with the known ideal points. The target (issue
10): camlib's largest error <= 1e-6 px, at a median time <= 1.0 x the median
of ``cv2.undistortPoints`` with its defaults (which leaves about 0.3 px of
error on this lens), quiet and with ``--busy 1`` or ``--busy 2``. OpenCV
iterated to convergence (a ``criteria`` with EPS) is printed for comparison,
off target, and so is camlib with its compiled kernel turned off
(``CAMLIB_JIT=0``: the numpy passes alone). The first call's time (numba's
import and the compilation, or the load of the cached machine code) is
printed apart; it is not in the medians.

The lens (OpenCV's order k1, k2, p1, p2, k3): k1 = -0.35 (strong barrel),
k2 = 0.08, p1 = 0.001, p2 = -0.0005, k3 = -0.01; K has f = 540 px and the
principal point at the image centre, (319.5, 239.5) in OpenCV's pixel-centre
convention. The image corners are at the normalised radius 0.74, where this
lens moves points by 66 px.

Errors are measured in pixels: ``|result - truth|`` in normalised units, times
the focal lengths (the largest Euclidean distance over all points), and as a
reprojection check, the distance between the input pixels and the result
distorted again and mapped to pixels (camlib's forward model). Timings:
``--repeats`` rounds (``time.perf_counter``), camlib and OpenCV alternating so
that both see the same load; medians (the target) and bests are printed.
``--busy N`` keeps N cores busy with spinning processes while measuring.

    python bench/bench_undistort.py [--n 10000] [--repeats 200] [--busy N] [--strict]

Exit status: 1 with ``--strict`` if a target is missed, else 0.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import cv2  # noqa: E402

import camlib  # noqa: E402
from camlib import _undistort_kernel  # noqa: E402
from _common import add_load_arguments, best, busy, load_line, median, print_environment, timings, verdict  # noqa: E402

TARGET_ERROR_PX = 1e-6
TARGET_RATIO = 1.0  # camlib median / cv2.undistortPoints (defaults) median

WIDTH, HEIGHT = 640, 480
F = 540.0
K = np.array([[F, 0.0, 319.5], [0.0, F, 239.5], [0.0, 0.0, 1.0]])
DIST = np.array([-0.35, 0.08, 0.001, -0.0005, -0.01])
CV_CONVERGED = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 100, 1e-12)


def make_points(n: int, seed: int = 20261214):
    """``n`` ideal normalised points over the image, and their distorted pixels."""
    rng = np.random.default_rng(seed)
    ideal_pixels = rng.uniform([-0.5, -0.5], [WIDTH - 0.5, HEIGHT - 0.5], (n, 2))
    truth = (ideal_pixels - K[:2, 2]) / [K[0, 0], K[1, 1]]
    pixels = camlib.norm2image(camlib.distort(truth, DIST), K)
    return truth, np.ascontiguousarray(pixels)


def error_px(points_norm: np.ndarray, truth: np.ndarray) -> float:
    """Largest distance, in pixels, between normalised points and the truth."""
    d = (points_norm - truth) * [K[0, 0], K[1, 1]]
    return float(np.max(np.hypot(d[:, 0], d[:, 1])))


def reprojection_px(points_norm: np.ndarray, pixels: np.ndarray) -> float:
    """Largest distance, in pixels, between the re-distorted result and the input pixels."""
    again = camlib.norm2image(camlib.distort(points_norm, DIST), K)
    return float(np.max(np.hypot(*(again - pixels).T)))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=10_000, help="number of points (default 1e4)")
    add_load_arguments(ap, repeats=200)
    ap.add_argument("--seed", type=int, default=20261214, help="seed of the points")
    ap.add_argument("--strict", action="store_true", help="exit 1 if a target is missed")
    args = ap.parse_args(argv)

    print_environment()
    truth, pixels = make_points(args.n, args.seed)
    pixels_cv = pixels.reshape(-1, 1, 2)
    print(
        f"undistort {args.n:.0e} points of a {WIDTH}x{HEIGHT} camera, f = {F:g} px, "
        f"dist (k1, k2, p1, p2, k3) = {tuple(float(c) for c in DIST)}"
    )
    shift = error_px(camlib.image2norm(pixels, K), truth)
    print(f"largest distortion: {shift:.1f} px; {args.repeats} rounds")

    def run_camlib():
        return camlib.undistort_points(pixels, K, DIST)

    def run_camlib_numpy():
        # the same call with the compiled kernel turned off (CAMLIB_JIT=0): camlib's numpy passes
        os.environ[_undistort_kernel.ENV] = "0"
        try:
            return camlib.undistort_points(pixels, K, DIST)
        finally:
            del os.environ[_undistort_kernel.ENV]

    def run_cv2():
        return cv2.undistortPoints(pixels_cv, K, DIST)

    def run_cv2_converged():
        return cv2.undistortPoints(pixels_cv, K, DIST, criteria=CV_CONVERGED)

    t0 = time.perf_counter()
    ours = run_camlib()
    first = time.perf_counter() - t0
    kernel = _undistort_kernel.compiled() is not None and args.n >= _undistort_kernel.MIN_POINTS
    print(
        f"camlib's passes: {'compiled (numba)' if kernel else 'numpy'}; its first call in this process "
        f"took {first:.3f} s (numba's import and the compilation or the load of its cached code)"
    )
    ours_numpy = run_camlib_numpy()
    theirs = run_cv2().reshape(-1, 2)
    converged = run_cv2_converged().reshape(-1, 2)
    with busy(args.busy):
        print(load_line(args.busy))
        ts = timings([run_camlib, run_cv2, run_cv2_converged, run_camlib_numpy], args.repeats)
        print(load_line(args.busy))
    t_cv = median(ts[1])
    b_cv = best(ts[1])

    rows = [
        ("camlib.undistort_points", ts[0], ours),
        ("cv2.undistortPoints (defaults: 5 iterations)", ts[1], theirs),
        ("cv2.undistortPoints (EPS 1e-12, <= 100 it.)", ts[2], converged),
        ("camlib, numpy passes only (CAMLIB_JIT=0)", ts[3], ours_numpy),
    ]
    print(f"{'':<46} {'median (ms)':>11} {'/ cv2':>6} {'best (ms)':>9} {'/ cv2':>6} "
          f"{'max error (px)':>15} {'reprojection (px)':>18}")
    for label, t, result in rows:
        print(
            f"{label:<46} {median(t) * 1e3:>11.3f} {median(t) / t_cv:>6.2f} {best(t) * 1e3:>9.3f} "
            f"{best(t) / b_cv:>6.2f} {error_px(result, truth):>15.2e} {reprojection_px(result, pixels):>18.2e}"
        )

    err = error_px(ours, truth)
    ratio = median(ts[0]) / t_cv
    ok_error = err <= TARGET_ERROR_PX
    ok_time = ratio <= TARGET_RATIO
    print(
        f"TARGET undistortion (1e4 points, k1 = -0.35, busy {args.busy}): error <= {TARGET_ERROR_PX:g} px: "
        f"{verdict(ok_error)} ({err:.2e} px); ratio of medians {ratio:.2f} <= {TARGET_RATIO:g} x "
        f"cv2.undistortPoints (defaults): {verdict(ok_time)}"
    )
    if args.strict and not (ok_error and ok_time):
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
