"""Timing and environment helpers shared by the benchmarks in bench/."""

from __future__ import annotations

import os
import platform
import time

import cv2
import numpy as np

import camlib


def best_times(fns, repeats: int) -> list[float]:
    """Best wall time of each function over ``repeats`` rounds, the functions interleaved.

    Interleaving puts camlib and OpenCV under the same load on a shared machine;
    the best of several rounds is the least disturbed measurement.
    """
    best = [float("inf")] * len(fns)
    for _ in range(repeats):
        for i, fn in enumerate(fns):
            t0 = time.perf_counter()
            fn()
            best[i] = min(best[i], time.perf_counter() - t0)
    return best


def print_environment() -> None:
    """Versions, CPUs and the BLAS settings the run used (changed by nothing here)."""
    print(
        f"python {platform.python_version()}, numpy {np.__version__}, OpenCV {cv2.__version__}, "
        f"camlib {camlib.__version__}, {os.cpu_count()} CPU(s), "
        f"OpenCV threads {cv2.getNumThreads()}"
    )
    for var in ("OPENBLAS_CORETYPE", "OPENBLAS_L2_SIZE", "OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS"):
        if var in os.environ:
            print(f"  {var}={os.environ[var]} (left as it is)")
    try:
        from threadpoolctl import threadpool_info
    except ImportError:
        print("  threadpoolctl is not installed: BLAS kernel not reported")
    else:
        for pool in threadpool_info():
            print(
                f"  {pool.get('internal_api')}: {pool.get('num_threads')} thread(s), "
                f"architecture {pool.get('architecture')}, {pool.get('version')}"
            )
