"""Where per-clip work runs: in this process, in a spawn process pool, or on a Ray cluster.

Every backend maps the same picklable function over jobs and yields results as they finish; the
caller never knows which one ran.
"""

from __future__ import annotations

import multiprocessing
from collections.abc import Callable, Iterable, Iterator
from concurrent.futures import ProcessPoolExecutor, as_completed
from typing import Any, Protocol


class Backend(Protocol):
    name: str

    def map_unordered(self, fn: Callable[[Any], Any], jobs: Iterable[Any]) -> Iterator[Any]: ...


class LocalBackend:
    name = "local"

    def map_unordered(self, fn: Callable[[Any], Any], jobs: Iterable[Any]) -> Iterator[Any]:
        for job in jobs:
            yield fn(job)


class ProcessPoolBackend:
    """A ``spawn`` pool: deltalake (and MuJoCo's threads) must never see a forked process."""

    name = "process"

    def __init__(self, workers: int):
        self.workers = max(1, int(workers))

    def map_unordered(self, fn: Callable[[Any], Any], jobs: Iterable[Any]) -> Iterator[Any]:
        context = multiprocessing.get_context("spawn")
        with ProcessPoolExecutor(max_workers=self.workers, mp_context=context) as pool:
            futures = [pool.submit(fn, job) for job in jobs]
            for future in as_completed(futures):
                yield future.result()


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

    def map_unordered(self, fn: Callable[[Any], Any], jobs: Iterable[Any]) -> Iterator[Any]:
        remote = self._ray.remote(num_cpus=1)(fn)
        pending = [remote.remote(job) for job in jobs]
        while pending:
            done, pending = self._ray.wait(pending, num_returns=1)
            yield self._ray.get(done[0])


def make_backend(name: str, workers: int = 1, address: str | None = None) -> Backend:
    if name == "ray":
        return RayBackend(address, num_cpus=workers)
    if name == "process" and workers > 1:
        return ProcessPoolBackend(workers)
    if name in ("process", "local"):
        return LocalBackend()
    raise ValueError(f"unknown backend {name!r}: expected local, process or ray")
