"""File locks between pfm-benchmark processes sharing one --output-dir: the record's save (one
writer at a time), a sub-run (one runner), a task's demos (one recorder)."""

from __future__ import annotations

import contextlib
import fcntl
from collections.abc import Iterator
from pathlib import Path


@contextlib.contextmanager
def claimed(lock_file: Path, wait: bool = False) -> Iterator[bool]:
    """Hold ``lock_file`` (created) exclusively while the block runs; yields True once held, False
    at once when another process holds it and not ``wait``. Several pfm-benchmark processes may
    share one --output-dir with overlapping --tasks: a sub-run is run by one of them, never two
    (two once wrote into one log). The OS drops the lock when its holder dies, so a killed run
    leaves no stale claim."""
    lock_file.parent.mkdir(parents=True, exist_ok=True)
    with open(lock_file, "w") as handle:
        try:
            fcntl.flock(handle, fcntl.LOCK_EX if wait else fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            yield False
            return
        try:
            yield True
        finally:
            fcntl.flock(handle, fcntl.LOCK_UN)
