"""Thread limits of the relief pipeline's library calls.

The pipeline's BLAS work is vector-sized (the dot products and norms of the conjugate gradients,
the mixture's small matrices): a second BLAS thread gains nothing there, and on a machine whose
cores are busy a threaded BLAS waits for its threads (a 1 M-element dot product took 20-40 ms
instead of 1 ms, the SVD of a 479 x 479 matrix 1.4 s instead of 0.07 s). The limits apply to
the calls inside the ``with`` only (``threadpoolctl``, installed with scikit-learn; without it
they do nothing). The numba kernels of :mod:`stelaevis.relief._kernels` keep their threads.
"""

from __future__ import annotations

import contextlib


def one_thread(user_api: str | None = "blas"):
    """Context manager: the libraries of ``user_api`` ("blas", "openmp", None: all) on 1 thread."""
    try:
        from threadpoolctl import threadpool_limits
    except ImportError:  # pragma: no cover - threadpoolctl comes with scikit-learn
        return contextlib.nullcontext()
    return threadpool_limits(1, user_api=user_api)
