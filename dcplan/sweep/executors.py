"""Executors: run tasks on a local process pool or on a Ray cluster; nothing else differs.

Both take ``submit_all(fn, payloads)`` and yield ``(index, result)`` as tasks finish, in completion
order. ``fn`` must be a module-level function (picklable by reference).
"""

from __future__ import annotations

import multiprocessing as mp
from collections.abc import Callable, Iterator, Sequence
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from typing import Any

from ..errors import DcplanError


class LocalExecutor:
    """A pool of ``workers`` spawned processes on this machine."""

    name = "local"

    def __init__(self, workers: int) -> None:
        self.workers = workers

    def run(self, fn: Callable[..., Any], payloads: Sequence[tuple[Any, ...]]) -> Iterator[tuple[int, Any]]:
        if not payloads:
            return
        with ProcessPoolExecutor(self.workers, mp_context=mp.get_context("spawn")) as pool:
            pending = {pool.submit(fn, *p): i for i, p in enumerate(payloads)}
            try:
                while pending:
                    done, _ = wait(pending, return_when=FIRST_COMPLETED)
                    for fut in done:
                        i = pending.pop(fut)
                        yield i, fut.result()
            finally:
                for fut in pending:
                    fut.cancel()

    def close(self) -> None:
        pass


class RayExecutor:
    """Tasks as Ray remote functions, ``threads`` CPUs each.

    ``address`` connects to an existing cluster (``ray start --head`` elsewhere, or ``auto``);
    without it a local Ray instance with ``workers`` CPUs is started and stopped by :meth:`close`.
    """

    name = "ray"

    def __init__(self, workers: int, threads: int = 1, address: str | None = None) -> None:
        try:
            import ray
        except ImportError:
            raise DcplanError("the ray executor needs Ray: pip install 'dcplan[ray]'") from None
        self.ray = ray
        self.threads = threads
        self._started = False
        if not ray.is_initialized():
            if address:
                ray.init(address=address, logging_level="ERROR", log_to_driver=False)
            else:
                ray.init(num_cpus=workers, include_dashboard=False, logging_level="ERROR", log_to_driver=False)
                self._started = True

    def run(self, fn: Callable[..., Any], payloads: Sequence[tuple[Any, ...]]) -> Iterator[tuple[int, Any]]:
        if not payloads:
            return
        ray = self.ray
        remote = ray.remote(num_cpus=self.threads, max_retries=0)(fn)
        refs = {remote.remote(*p): i for i, p in enumerate(payloads)}
        try:
            while refs:
                done, _ = ray.wait(list(refs), num_returns=1)
                for ref in done:
                    i = refs.pop(ref)
                    yield i, ray.get(ref)
        finally:
            for ref in refs:
                ray.cancel(ref, force=True)

    def close(self) -> None:
        if self._started:
            self.ray.shutdown()
            self._started = False
