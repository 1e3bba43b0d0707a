"""Page size of the relief pipeline's big arrays.

numpy asks Linux for transparent huge pages (2 MiB) on every array of at least 4 MiB
(``madvise(MADV_HUGEPAGE)``, numpy >= 1.16); with the kernel's usual setting
(``/sys/kernel/mm/transparent_hugepage/enabled`` = ``madvise``) the first write into such an
array then maps and zeroes a whole 2 MiB page. The voxel grids of the smoothing
(:mod:`stelaevis.relief.smoothing`) rely on the opposite: they are fresh ``np.zeros`` grids
(calloc) of which only the pages near the surface are written (a scanned face is a thin shell
in its bounding box), the rest read as the shared zero page. With huge pages every written
voxel zeroed 2 MiB of memory around it: on the 1 M vertex stela of ``bench/relief_family.py
--big`` the kernel's share of the defaults' CPU time was 16-19 s of 47-49 s, 5 s with 4 KiB
pages (docs/relief.md, "Branch relief-speed6"). Inside :func:`small_pages` numpy's advice is
off; the arithmetic is the same (only the pages differ).
"""

from __future__ import annotations

import contextlib

#: :func:`small_pages` turns numpy's huge-page advice off; False: numpy's own setting is kept
SMALL_PAGES = True


def _setter():
    """The switch ``_set_madvise_hugepage`` of numpy (returns the previous value), or None."""
    for name in ("numpy._core.multiarray", "numpy.core.multiarray"):
        try:
            mod = __import__(name, fromlist=["_set_madvise_hugepage"])
        except ImportError:
            continue
        fn = getattr(mod, "_set_madvise_hugepage", None)
        if fn is not None:
            return fn
    return None


@contextlib.contextmanager
def small_pages():
    """Context manager: numpy allocates without the huge-page advice; the old setting after.

    Does nothing where numpy lacks the switch (another platform or version) or with
    :data:`SMALL_PAGES` off.
    """
    fn = _setter() if SMALL_PAGES else None
    if fn is None:
        yield
        return
    prev = bool(fn(False))
    try:
        yield
    finally:
        fn(prev)
