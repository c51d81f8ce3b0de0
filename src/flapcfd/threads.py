"""The one thread policy of the project.

The pool is numba's: ``NUMBA_NUM_THREADS`` threads (numba's default: every
core), fixed when the process starts (:func:`pool_size`).  Whoever starts
work decides how many of them it runs on and passes that number down
explicitly as the most threads it may use: ``flapcfd run --threads N``, or
the pipeline's share per evaluation
(:func:`derivs.parallel.evaluation_threads`), reaches the solver as
``SolverSettings.threads`` (0: the whole pool).  The solver runs its kernels
on :func:`resolve` of it and its grid size (:func:`using`), and the run's log
says how many threads that was.  Nothing else sets numba's thread count.
"""

from __future__ import annotations

import contextlib
from collections.abc import Iterator

__all__ = ["SMALL_GRID_CELLS", "pool_size", "resolve", "using"]


def pool_size() -> int:
    """Threads in numba's pool (``NUMBA_NUM_THREADS``)."""
    import numba

    return int(numba.config.NUMBA_NUM_THREADS)


#: Grids below this many cells run on one thread: they gain nothing from
#: threads and lose much to the sweeps' barriers on a busy machine.
SMALL_GRID_CELLS = 16384


def resolve(cap: int, cells: int) -> int:
    """The threads a solver of ``cells`` cells runs on when it may use at
    most ``cap`` (0: the whole pool): one below :data:`SMALL_GRID_CELLS`
    cells, else ``cap`` (cut to the pool).

    Raises
    ------
    ValueError
        For a negative ``cap``.
    """
    if cap < 0:
        raise ValueError(f"threads = {cap}: must be >= 0 (0: all {pool_size()} threads)")
    if cells < SMALL_GRID_CELLS:
        return 1
    pool = pool_size()
    return pool if cap == 0 else min(cap, pool)


@contextlib.contextmanager
def using(n: int) -> Iterator[None]:
    """Run the body on ``n`` numba threads (``1 <= n <= pool_size()``),
    restoring the count before it after."""
    import numba

    previous = numba.get_num_threads()
    numba.set_num_threads(n)
    try:
        yield
    finally:
        numba.set_num_threads(previous)
