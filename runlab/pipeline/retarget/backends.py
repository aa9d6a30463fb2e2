"""Where per-clip work runs: in this process, in a spawn process pool, or on a Ray cluster.

Every backend maps the same picklable function over jobs and yields results as they finish; the
caller never knows which one ran. A job whose worker dies (killed, out of memory) is handed to
``on_lost`` with the reason instead of failing the others.
"""

from __future__ import annotations

import multiprocessing
import os
import signal
import threading
import time
from collections import deque
from collections.abc import Callable, Iterable, Iterator
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool
from typing import Any, Protocol

LostJob = Callable[[Any, str], Any]  # (job, reason) -> the result that stands for it

WORKER_DIED = (
    "the worker process retargeting this clip died (killed, or out of memory), also when the "
    "clip was run again alone"
)


def _raise(job: Any, reason: str) -> Any:
    raise RuntimeError(f"{job}: {reason}")


class Backend(Protocol):
    name: str

    def map_unordered(
        self, fn: Callable[[Any], Any], jobs: Iterable[Any], on_lost: LostJob = _raise
    ) -> Iterator[Any]: ...


class LocalBackend:
    name = "local"

    def map_unordered(
        self, fn: Callable[[Any], Any], jobs: Iterable[Any], on_lost: LostJob = _raise
    ) -> Iterator[Any]:
        for job in jobs:
            yield fn(job)


def _watch_parent(parent: int) -> None:
    while True:
        time.sleep(0.5)
        if os.getppid() != parent:
            os._exit(1)


def _worker_init(parent: int) -> None:
    """Ctrl-C is the parent's to handle (it commits what is done); a worker whose parent died
    (kill -9) exits instead of retargeting on for nobody."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    threading.Thread(target=_watch_parent, args=(parent,), daemon=True).start()


class ProcessPoolBackend:
    """A ``spawn`` pool: deltalake (and MuJoCo's threads) must never see a forked process.

    At most ``workers`` jobs are in flight. When a worker dies, the pool is rebuilt and the jobs
    that were in flight run again, each alone: one that kills its worker when alone is the cause,
    and goes to ``on_lost``; the others were bystanders and finish normally."""

    name = "process"

    def __init__(self, workers: int):
        self.workers = max(1, int(workers))

    def _pool(self) -> ProcessPoolExecutor:
        context = multiprocessing.get_context("spawn")
        return ProcessPoolExecutor(
            max_workers=self.workers, mp_context=context,
            initializer=_worker_init, initargs=(os.getpid(),),
        )  # fmt: skip

    def map_unordered(
        self, fn: Callable[[Any], Any], jobs: Iterable[Any], on_lost: LostJob = _raise
    ) -> Iterator[Any]:
        queue: deque[Any] = deque(jobs)
        suspects: set[int] = set()  # ids of jobs that were in flight when a worker died
        inflight: dict[Future[Any], Any] = {}
        pool = self._pool()
        try:
            while queue or inflight:
                while queue and len(inflight) < self.workers:
                    if id(queue[0]) in suspects and inflight:
                        break  # a suspect runs alone
                    job = queue.popleft()
                    inflight[pool.submit(fn, job)] = job
                    if id(job) in suspects:
                        break
                done, _ = wait(inflight, return_when=FIRST_COMPLETED)
                died: list[Any] = []
                for future in done:
                    job = inflight.pop(future)
                    try:
                        result = future.result()
                    except BrokenProcessPool:
                        died.append(job)
                        continue
                    yield result
                if not died:
                    continue
                died.extend(inflight.values())  # a broken pool fails every job it held
                inflight.clear()
                pool.shutdown(wait=False, cancel_futures=True)
                pool = self._pool()
                for job in reversed(died):
                    if id(job) in suspects and len(died) == 1:
                        yield on_lost(job, WORKER_DIED)
                    else:
                        suspects.add(id(job))
                        queue.appendleft(job)
        finally:
            _stop(pool)


def _stop(pool: ProcessPoolExecutor) -> None:
    """Cancel what has not started and end the workers now (an interrupted run keeps no work)."""
    processes = list(getattr(pool, "_processes", {}).values())
    pool.shutdown(wait=False, cancel_futures=True)
    for process in processes:
        if process.is_alive():
            process.terminate()
    for process in processes:
        process.join(timeout=5)


class RayBackend:
    """The same function as Ray tasks (``pip install 'runlab[ray]'``); ``address=None`` starts a
    local instance with ``num_cpus`` CPUs, otherwise connects to a running cluster."""

    name = "ray"

    def __init__(self, address: str | None = None, num_cpus: int | None = None):
        try:
            import ray
        except ImportError as exc:
            raise RuntimeError(
                "the Ray backend needs the optional extra: pip install 'runlab[ray]'"
            ) from exc
        self._ray = ray
        if not ray.is_initialized():
            kwargs: dict[str, Any] = {"include_dashboard": False, "log_to_driver": False}
            if address:
                kwargs["address"] = address
            else:
                kwargs["num_cpus"] = num_cpus
            ray.init(**kwargs)

    def map_unordered(
        self, fn: Callable[[Any], Any], jobs: Iterable[Any], on_lost: LostJob = _raise
    ) -> Iterator[Any]:
        remote = self._ray.remote(num_cpus=1)(fn)
        pending = {remote.remote(job): job for job in jobs}
        crashed = self._ray.exceptions.WorkerCrashedError
        while pending:
            done, _ = self._ray.wait(list(pending), num_returns=1)
            job = pending.pop(done[0])
            try:
                yield self._ray.get(done[0])
            except crashed:  # Ray already retried the task on a fresh worker
                yield on_lost(job, WORKER_DIED)


def make_backend(name: str, workers: int = 1, address: str | None = None) -> Backend:
    if name == "ray":
        return RayBackend(address, num_cpus=workers)
    if name == "process" and workers > 1:
        return ProcessPoolBackend(workers)
    if name in ("process", "local"):
        return LocalBackend()
    raise ValueError(f"unknown backend {name!r}: expected local, process or ray")
