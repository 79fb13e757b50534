"""The BLAS thread count every job runs with, fixed through threadpoolctl.

OpenBLAS splits a product or factorisation over its threads, so the summation order, and the last
bits of every result, depend on the thread count (and on the kernel OpenBLAS picked for the CPU).
A launcher that starts jobs in worker processes (joblib, submitit) would otherwise run them with
another count than the basic launcher. :func:`fixed_blas_threads` pins the count for the duration
of a job; :func:`blas_state` says what the job actually ran with, for ``metrics.json`` and the
provenance of every results file.

Guarantee (docs/method.md, "Reproducibility"): the same config on the same machine (same BLAS
library and kernel) with the same thread count gives bit-identical results, whichever launcher
ran it; across thread counts or kernels results agree to floating-point round-off (tested to
1e-9 m on positions), not bit for bit.
"""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import contextmanager
from typing import Any

DEFAULT_BLAS_THREADS = 1


def _blas_libs() -> list[dict[str, Any]]:
    import numpy  # noqa: F401  (loads the BLAS so that it can be inspected)
    import scipy.linalg  # noqa: F401  (scipy may ship its own BLAS)
    from threadpoolctl import threadpool_info

    return [i for i in threadpool_info() if i.get("user_api") == "blas"]


def blas_state() -> dict[str, Any]:
    """What the BLAS libraries of this process run with now.

    ``blas_threads_actual``: the thread count (the largest over the loaded libraries; -1 if no
    BLAS is found); ``blas_kernel``: library, version and kernel of each.
    """
    libs = _blas_libs()
    return {
        "blas_threads_actual": max((int(i.get("num_threads", -1)) for i in libs), default=-1),
        "blas_kernel": "; ".join(
            sorted(
                f"{i.get('internal_api')} {i.get('version')} {i.get('architecture') or ''}".strip()
                for i in libs
            )
        )
        or "none found",
    }


@contextmanager
def fixed_blas_threads(n: int) -> Iterator[dict[str, Any]]:
    """Run the body with every BLAS library limited to ``n`` threads.

    Yields :func:`blas_state` as seen inside the limit, plus ``blas_threads`` (``n``).
    """
    from threadpoolctl import threadpool_limits

    with threadpool_limits(limits=int(n), user_api="blas"):
        yield {"blas_threads": int(n), **blas_state()}
