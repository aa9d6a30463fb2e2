"""The store's writer lock: one store commit (frames, stats, clips) at a time.

Delta makes each table's commit atomic, but a store version spans three tables. Serialising
writers makes the three commits one unit: no writer can mistake another's half-finished commit for
debris of a crashed one. ``flock`` is released by the kernel when its holder dies (even by
SIGKILL), so a crashed writer never leaves a stale lock. Readers never take it.

Scope: local filesystems and NFS with working ``flock``; an object store needs an external lock
service (for example DynamoDB for S3) instead.
"""

from __future__ import annotations

import fcntl
import json
import os
import random
import socket
import time
from pathlib import Path
from types import TracebackType

LOCK_NAME = "_writer.lock"


class StoreLockTimeout(TimeoutError):
    """Another writer held the store lock for longer than the timeout."""


class StoreLock:
    def __init__(self, root: Path, timeout_s: float):
        self.path = Path(root) / LOCK_NAME
        self.timeout_s = timeout_s
        self._fd: int | None = None

    def holder(self) -> str:
        try:
            return self.path.read_text().strip() or "unknown"
        except OSError:
            return "unknown"

    def acquire(self) -> None:
        self.path.parent.mkdir(parents=True, exist_ok=True)
        fd = os.open(self.path, os.O_RDWR | os.O_CREAT, 0o644)
        deadline = time.monotonic() + self.timeout_s
        wait = 0.005
        while True:
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
                break
            except BlockingIOError:
                if time.monotonic() > deadline:
                    os.close(fd)
                    raise StoreLockTimeout(
                        f"{self.path}: another writer ({self.holder()}) held the store lock for "
                        f"more than {self.timeout_s:.0f} s; wait for it, or raise "
                        "[concurrency] lock_timeout_s in assets/store.toml"
                    ) from None
                time.sleep(random.uniform(0, wait))
                wait = min(wait * 2, 0.25)
        os.ftruncate(fd, 0)
        info = {"pid": os.getpid(), "host": socket.gethostname(), "since": time.time()}
        os.write(fd, json.dumps(info).encode())
        self._fd = fd

    def release(self) -> None:
        if self._fd is not None:
            fcntl.flock(self._fd, fcntl.LOCK_UN)
            os.close(self._fd)
            self._fd = None

    def __enter__(self) -> StoreLock:
        self.acquire()
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.release()
