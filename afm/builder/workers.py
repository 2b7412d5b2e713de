"""Targets built side by side in worker processes, with the same results as one after another.

Every target of a build is a few nonlinear equilibria of the same anatomy, independent of the
other targets; their sparse solves hold the GIL (scipy's SuperLU), so threads would not help,
but processes forked from the built anatomy do: each inherits the model as it is, builds some
targets and sends them back, in order. Each target starts from the same state of the anatomy
(`Anatomy.forget_systems`): its result does not depend on which targets came before it or on how
many workers there are, so ``--jobs 1`` and ``--jobs 4`` write the same model.
"""

from __future__ import annotations

import multiprocessing
import os
from collections.abc import Callable, Iterator, Sequence
from concurrent.futures import ProcessPoolExecutor
from concurrent.futures.process import BrokenProcessPool
from typing import Any

from afm.errors import AFMError

# The most workers a build starts unasked: each holds its own copy of the model and its
# factorisations.
MAX_DEFAULT_JOBS = 4

#: What a forked worker runs: (the work function, its shared first argument), set before forking.
_WORK: tuple[Callable, Any] | None = None


def default_jobs() -> int:
    """The CPUs this process may use, up to `MAX_DEFAULT_JOBS`."""
    try:
        cpus = len(os.sched_getaffinity(0))
    except AttributeError:  # not on Linux
        cpus = os.cpu_count() or 1
    return max(1, min(cpus, MAX_DEFAULT_JOBS))


def in_order(
    work: Callable[[Any, Any], Any], shared: Any, items: Sequence, jobs: int
) -> Iterator[Any]:
    """``work(shared, item)`` for each item, yielded in the items' order; with ``jobs`` > 1 in
    that many forked processes (where the platform forks; else one after another). ``shared``
    (a `Synthesizer`) is forgotten back to its anatomy's starting state before each item."""
    if jobs <= 1 or len(items) <= 1 or "fork" not in multiprocessing.get_all_start_methods():
        for item in items:
            yield _fresh(work, shared, item)
        return
    global _WORK
    _WORK = (work, shared)
    pool = ProcessPoolExecutor(
        min(jobs, len(items)), mp_context=multiprocessing.get_context("fork")
    )
    finished = False
    try:
        yield from pool.map(_run, items)
        finished = True
    except BrokenProcessPool:
        raise AFMError(
            f"a worker process of the build died (out of memory?): try fewer --jobs than {jobs}"
        ) from None
    finally:
        if not finished:
            # An error or an interrupt (Ctrl-C): the workers stop now, not after their targets.
            # (ProcessPoolExecutor has no public way to do so before Python 3.14.)
            workers = getattr(pool, "_processes", None) or {}
            for process in list(workers.values()):
                process.terminate()
        pool.shutdown(wait=finished, cancel_futures=True)
        _WORK = None


def _run(item: Any) -> Any:
    work, shared = _WORK
    return _fresh(work, shared, item)


def _fresh(work: Callable, shared: Any, item: Any) -> Any:
    shared.anatomy.forget_systems()
    return work(shared, item)
