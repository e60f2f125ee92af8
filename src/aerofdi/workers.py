"""Work spread over processes: how many cores this process may use, and a pool whose workers start clean."""

from __future__ import annotations

import multiprocessing
import os
import sys
from collections.abc import Iterator
from concurrent.futures import ProcessPoolExecutor
from contextlib import contextmanager
from pathlib import Path

import aerofdi


def available_cores() -> int:
    """The cores this process may run on (its affinity where the system has one), at least 1."""
    if hasattr(os, "sched_getaffinity"):
        return max(1, len(os.sched_getaffinity(0)))
    return os.cpu_count() or 1


@contextmanager
def process_pool(workers: int, initializer=None, initargs: tuple = ()) -> Iterator[ProcessPoolExecutor]:
    """A pool of `workers` processes that run the code this process runs.

    Started by spawn, not fork: the caller may hold threads (an MLflow run's, torch's), which a forked
    child would inherit mid-lock. A spawned child imports afresh along the parent's sys.path, and a model
    loaded from the registry puts its own copy of this package first there (MLflow's code paths): while
    the pool starts, the package this process imported goes first, so a worker never runs other code.
    """
    saved = list(sys.path)
    sys.path.insert(0, str(Path(aerofdi.__file__).resolve().parents[1]))
    try:
        context = multiprocessing.get_context("spawn")
        with ProcessPoolExecutor(
            workers, mp_context=context, initializer=initializer, initargs=initargs
        ) as pool:
            yield pool
    finally:
        sys.path[:] = saved
