"""One BLAS thread per TLI process, unless the user says otherwise.

TLI's linear algebra is small (plane fits on a few hundred points, covariances of tens of
features), where OpenBLAS's worker threads buy nothing: after each call they spin, waiting for
the next one, and that spinning takes CPU from every other process of the graph
(docs/measurements.md has the figures). numpy and scipy each bring an OpenBLAS of their own;
both are limited. A user who sets ``OPENBLAS_NUM_THREADS``, ``OMP_NUM_THREADS`` or
``MKL_NUM_THREADS`` keeps what they set.
"""

from __future__ import annotations

import os

USER_SETTINGS = ('OPENBLAS_NUM_THREADS', 'OMP_NUM_THREADS', 'MKL_NUM_THREADS')

_limiter = None


def limit_blas_threads() -> bool:
    """Limit every loaded BLAS to one thread (numpy's and scipy's loaded first); False when the
    environment sets a thread count itself (then nothing is changed)."""
    global _limiter
    if any(os.environ.get(name) for name in USER_SETTINGS):
        return False
    import numpy  # noqa: F401 - load its BLAS before limiting
    import scipy.linalg  # noqa: F401 - and scipy's own
    from threadpoolctl import threadpool_limits

    _limiter = threadpool_limits(limits=1, user_api='blas')
    return True
