"""One BLAS thread around the discovery fits (issue #10, item 8).

``least_squares(method="trf")`` takes an SVD of the small dense Jacobian
(about 1800 x 17 for three flights) at every step.  On a machine with few
cores OpenBLAS's worker threads spin against the CVODES integration and
each other: measured on 2 shared cores, the SVD costs 0.75 ms on one thread
and ~100 ms inside the fit with two.  :func:`single_blas_thread` caps BLAS
to one thread for the duration of a fit with :mod:`threadpoolctl` (the
optional extra ``samara-ctrl[fast]``); without it the fit runs as before.
"""

from __future__ import annotations

from contextlib import nullcontext

__all__ = ["single_blas_thread", "HAVE_THREADPOOLCTL"]

try:
    from threadpoolctl import threadpool_limits
    HAVE_THREADPOOLCTL = True
except ImportError:                      # the optional extra is not installed
    threadpool_limits = None
    HAVE_THREADPOOLCTL = False


def single_blas_thread():
    """A context manager that limits BLAS to one thread (a no-op without threadpoolctl).

    Returns
    -------
    contextlib.AbstractContextManager
        ``threadpoolctl.threadpool_limits(1, "blas")``, or
        :func:`contextlib.nullcontext` when :mod:`threadpoolctl` is missing.
    """
    if threadpool_limits is None:
        return nullcontext()
    return threadpool_limits(limits=1, user_api="blas")
