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

CPU_QUOTA = Path("/sys/fs/cgroup/cpu.max")  # cgroup v2: "<quota> <period>" in microseconds, or "max ..."


def available_cores() -> int:
    """The cores this process may run on: its affinity where the system has one, within a container's CPU
    quota (a container may see all of the host's cores and be allowed two), at least 1."""
    cores = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count() or 1
    try:
        quota, period = CPU_QUOTA.read_text().split()[:2]
        if quota != "max":
            cores = min(cores, int(quota) // int(period))
    except (OSError, ValueError):
        pass
    return max(1, cores)


@contextmanager
def process_pool(workers: int, initializer=None, initargs: tuple = ()) -> Iterator[ProcessPoolExecutor]:
    """A pool of `workers` processes that run the code this process runs.

    Started by spawn, not fork: the caller may hold threads (an MLflow run's, torch's), which a forked
    child would inherit mid-lock. A spawned child imports afresh along the parent's sys.path, and a model
    loaded from the registry puts its own copy of this package first there (MLflow's code paths): while
    the pool is open (its workers start at the first task), the package this process imported goes
    first, so a worker never runs other code. On an error, or Ctrl-C, the tasks not yet started are
    cancelled rather than run to the end.
    """
    root = str(Path(aerofdi.__file__).resolve().parents[1])
    sys.path.insert(0, root)
    try:
        context = multiprocessing.get_context("spawn")
        with ProcessPoolExecutor(
            workers, mp_context=context, initializer=initializer, initargs=initargs
        ) as pool:
            try:
                yield pool
            except BaseException:
                pool.shutdown(wait=False, cancel_futures=True)
                raise
    finally:
        sys.path.remove(root)  # its first occurrence: the one inserted
