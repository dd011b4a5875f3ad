"""How many of numba's threads a compiled kernel may spread over when called from here.

The large tables of the density selection, MCTS's neighbourhoods and the rebalancing's sort
have threaded twins (``parallel=True``) that give the serial results to the bit; their callers
take them only on large problems, and only from the main thread. Numba's own thread pool
(``workqueue``, what numba uses where neither TBB nor OpenMP is installed) aborts the process
when two Python threads enter parallel code at once, so a kernel called from any other thread
(an API caller running simulations in a thread pool) runs serially instead: the same numbers.
The encounter tracker's rows (:func:`atnp_sumo.air.conflicts_kernel.track_step_threaded`) run
in Python threads instead, a compiled kernel that releases the GIL; they take the same count.
"""

from __future__ import annotations

import threading
from collections.abc import Iterator
from contextlib import contextmanager


def kernel_threads() -> int:
    """numba's thread count in the main thread (``NUMBA_NUM_THREADS``, default one per core),
    1 in any other thread."""
    if threading.current_thread() is not threading.main_thread():
        return 1
    import numba

    return numba.get_num_threads()


def may_thread() -> bool:
    """Whether a threaded kernel may be entered from here (the main thread only; see above)."""
    return threading.current_thread() is threading.main_thread()


@contextmanager
def numba_threads(count: int) -> Iterator[None]:
    """numba's thread count set to ``count`` for the calls inside, as it was after (a call of
    ``numba.set_num_threads`` costs about a microsecond)."""
    import numba

    before = numba.get_num_threads()
    numba.set_num_threads(max(1, min(int(count), numba.config.NUMBA_NUM_THREADS)))
    try:
        yield
    finally:
        numba.set_num_threads(before)
