"""One retrain at a time: an advisory lock on `.aerofdi/retrain.lock` that names its holder.

The lock is the kernel's `flock`, not the file's existence: the kernel drops it when its process dies
(`kill -9`, a crash), so a lock left by a dead retrain is free by construction, with no PID check that a
reused PID could fool and no race between two processes taking over the same stale file. The file holds
the holder's PID, host and start time, for the message of a refused retrain and for the one that takes
over; it is emptied, not deleted, on release (deleting a flock'ed file lets two processes lock two files).
"""

from __future__ import annotations

import fcntl
import json
import os
import socket
from collections.abc import Iterator
from contextlib import contextmanager
from datetime import datetime, timezone
from pathlib import Path


class RetrainLocked(RuntimeError):
    """Another retrain holds the lock; the message names it."""

    def __init__(self, path: Path, holder: dict | None) -> None:
        who = describe(holder) if holder else "a process that has not written its name yet"
        super().__init__(f"another retrain is running: {who} holds {path}; this one exits without changes")


def describe(holder: dict) -> str:
    return f"PID {holder.get('pid')} on {holder.get('host')}, started {holder.get('started')}"


def _read(fd: int) -> dict | None:
    os.lseek(fd, 0, os.SEEK_SET)
    text = os.read(fd, 4096).decode(errors="replace").strip()
    try:
        return json.loads(text) if text else None
    except json.JSONDecodeError:
        return {"pid": "?", "host": "?", "started": f"? (unreadable lock content {text[:40]!r})"}


@contextmanager
def retrain_lock(path: Path) -> Iterator[dict | None]:
    """Hold the lock for the block; yields what a dead holder left in the file (None if it was clean).

    Raises:
        RetrainLocked: at once, if a live process holds it.
    """
    path.parent.mkdir(parents=True, exist_ok=True)
    fd = os.open(path, os.O_RDWR | os.O_CREAT, 0o644)
    try:
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            raise RetrainLocked(path, _read(fd)) from None
        stale = _read(fd)
        me = {
            "pid": os.getpid(),
            "host": socket.gethostname(),
            "started": datetime.now(timezone.utc).isoformat(timespec="seconds"),
        }
        os.ftruncate(fd, 0)
        os.pwrite(fd, (json.dumps(me) + "\n").encode(), 0)
        os.fsync(fd)
        try:
            yield stale
        finally:
            os.ftruncate(fd, 0)
    finally:
        os.close(fd)  # closing releases the flock


def lock_holder(path: Path) -> dict | None:
    """Who holds the lock now (None if nobody), without taking it: for a dry run."""
    if not path.exists():
        return None
    fd = os.open(path, os.O_RDONLY)
    try:
        try:
            fcntl.flock(fd, fcntl.LOCK_SH | fcntl.LOCK_NB)
        except BlockingIOError:
            return _read(fd) or {}
        return None
    finally:
        os.close(fd)
