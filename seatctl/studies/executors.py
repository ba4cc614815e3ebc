"""Where campaign tasks run: this machine's cores, or a Dask cluster.

Both executors offer the same two calls: :meth:`~Executor.imap_unordered` (results as
they finish, with a bounded number of tasks in flight, for campaigns) and
:meth:`~Executor.map` (ordered, the ``workers`` map scipy's ``differential_evolution``
accepts). The local one is a :class:`concurrent.futures.ProcessPoolExecutor`; the Dask
one is ``dask.distributed``'s own :class:`~distributed.Client`, connected to a scheduler
address or to a :class:`~distributed.LocalCluster` it starts. Dask reschedules the tasks
of a worker that dies, so a lost worker loses no row.
"""

from __future__ import annotations

import concurrent.futures as cf
import logging
import multiprocessing
import os
import signal
from collections.abc import Callable, Generator, Iterable, Iterator
from types import TracebackType
from typing import Any, Protocol, TypeVar

from hal.resource import Resource
from seatctl.errors import UsageError

T = TypeVar("T")
R = TypeVar("R")

EXECUTORS = ("local", "dask")


def available_cores() -> int:
    """Cores this process may run on (the affinity mask, not the machine's total)."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # pragma: no cover - not Linux
        return max(1, os.cpu_count() or 1)


class Executor(Protocol):
    """What a campaign or a tune needs from an executor."""

    description: str

    @property
    def workers(self) -> int:
        """Worker processes currently available."""
        ...

    def imap_unordered(self, fn: Callable[[T], R], items: Iterable[T]) -> Iterator[R]:
        """``fn(item)`` for every item, yielded as each finishes."""
        ...

    def map(self, fn: Callable[[T], R], items: Iterable[T]) -> list[R]:
        """``[fn(item) for item in items]`` computed in parallel, in order."""
        ...

    def close(self) -> None:
        """Stop the workers (pending tasks are cancelled)."""
        ...

    def __enter__(self) -> Executor: ...

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None: ...


def _campaign_warm_up() -> None:
    from seatctl.studies.campaign.runner import warm_up

    warm_up()


def _local_worker_init(warm_up: Callable[[], None]) -> None:
    # Ctrl-C in a terminal reaches the whole process group; only the parent must act on
    # it (flush the journal, cancel the rest), a worker dying of it would break the pool.
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    warm_up()


class LocalExecutor(Resource):
    """This machine's cores through a process pool.

    Parameters
    ----------
    workers
        Worker processes (default: the cores this process may use).
    in_flight_per_worker
        Tasks queued per worker; enough to keep each busy, few enough that an
        interrupt cancels almost everything not yet started.
    start_method
        :mod:`multiprocessing` start method of the workers.
    warm_up
        Run once in each worker as it starts, after it has set SIGINT aside (default:
        load the kernels a campaign run uses). Module-level, so that it pickles.
    """

    def __init__(
        self,
        workers: int | None = None,
        *,
        in_flight_per_worker: int = 4,
        start_method: str = "forkserver",
        warm_up: Callable[[], None] = _campaign_warm_up,
    ) -> None:
        n = available_cores() if workers is None else workers
        if n < 1:
            raise UsageError(f"--workers must be >= 1, got {n}")
        self._workers = n
        self._window = max(2, in_flight_per_worker * n)
        # forkserver by default: workers start from a clean interpreter, not a fork of a
        # parent that may hold threads (progress, Dask) or locks.
        self._pool = cf.ProcessPoolExecutor(
            max_workers=n,
            mp_context=multiprocessing.get_context(start_method),
            initializer=_local_worker_init,
            initargs=(warm_up,),
        )
        self.description = f"local process pool, {n} worker(s)"

    @property
    def workers(self) -> int:
        """Worker processes of the pool."""
        return self._workers

    def imap_unordered(self, fn: Callable[[T], R], items: Iterable[T]) -> Generator[R, None, None]:
        """Results as they finish, at most ``in_flight_per_worker × workers`` queued;
        closing the generator cancels the tasks not yet started."""
        source = iter(items)
        pending: set[cf.Future[R]] = set()

        def fill() -> None:
            while len(pending) < self._window:
                try:
                    item = next(source)
                except StopIteration:
                    return
                pending.add(self._pool.submit(fn, item))

        try:
            fill()
            while pending:
                done, _ = cf.wait(pending, return_when=cf.FIRST_COMPLETED)
                for future in done:
                    pending.discard(future)
                    yield future.result()
                fill()
        finally:
            for future in pending:
                future.cancel()

    def map(self, fn: Callable[[T], R], items: Iterable[T]) -> list[R]:
        """Ordered parallel map (scipy's ``workers`` protocol)."""
        return list(self._pool.map(fn, items))

    def close(self) -> None:
        """Cancel what has not started and wait for the running tasks."""
        self._pool.shutdown(wait=True, cancel_futures=True)

    def __getstate__(self) -> Any:
        # scipy may pickle its map along with the solver; the pool itself never travels.
        raise TypeError("LocalExecutor cannot be pickled")


class DaskExecutor(Resource):
    """A Dask cluster through ``dask.distributed``'s Client.

    Parameters
    ----------
    scheduler
        Scheduler address (``tcp://host:8786``); ``None`` starts a ``LocalCluster``
        of ``workers`` single-threaded worker processes.
    workers
        With a scheduler: wait until this many workers have joined. Without: the
        LocalCluster's size (default: the cores this process may use).
    retries
        Times a task that raised is retried (a worker that *dies* is handled by the
        scheduler itself, which reschedules its tasks elsewhere).
    timeout_s
        How long to wait for the scheduler and the workers.
    """

    def __init__(
        self,
        scheduler: str | None = None,
        workers: int | None = None,
        *,
        retries: int = 2,
        timeout_s: float = 60.0,
    ) -> None:
        try:
            from distributed import Client, LocalCluster
        except ImportError as exc:  # pragma: no cover - optional dependency
            raise UsageError(
                "--executor dask needs dask[distributed] (pip install 'seatctl[campaign]')"
            ) from exc
        if workers is not None and workers < 1:
            raise UsageError(f"--workers must be >= 1, got {workers}")
        self._cluster: Any = None
        self._retries = retries
        if scheduler:
            try:
                self._client = Client(scheduler, timeout=f"{timeout_s}s")
            except OSError as exc:
                raise UsageError(f"--scheduler {scheduler}: cannot connect: {exc}") from exc
            if workers:
                self._client.wait_for_workers(workers, timeout=timeout_s)
            where = scheduler
        else:
            n = available_cores() if workers is None else workers
            # One thread per worker: the simulation is compiled single-threaded code, so
            # processes, not threads, are what scale.
            self._cluster = LocalCluster(
                n_workers=n,
                threads_per_worker=1,
                processes=True,
                dashboard_address=None,
                silence_logs=logging.ERROR,
            )
            self._client = Client(self._cluster)
            where = f"LocalCluster {self._cluster.scheduler_address}"
        from seatctl.studies.campaign.runner import warm_up

        self._client.run(warm_up)
        self.description = f"dask ({where}), {self.workers} worker(s)"

    @property
    def client(self) -> Any:
        """The ``distributed.Client`` (tests use it to find and kill workers)."""
        return self._client

    @property
    def workers(self) -> int:
        """Workers the scheduler knows now."""
        return len(self._client.scheduler_info(n_workers=-1)["workers"])

    def imap_unordered(self, fn: Callable[[T], R], items: Iterable[T]) -> Iterator[R]:
        """Results as they finish; a window of tasks in flight keeps memory bounded."""
        from distributed import as_completed

        window = max(32, 8 * max(1, self.workers))
        source = iter(items)
        queue = as_completed()
        pending: set[Any] = set()

        def fill() -> None:
            while len(pending) < window:
                try:
                    item = next(source)
                except StopIteration:
                    return
                future = self._client.submit(fn, item, pure=False, retries=self._retries)
                pending.add(future)
                queue.add(future)

        try:
            fill()
            while pending:
                future = next(queue)
                pending.discard(future)
                result = future.result()
                future.release()
                yield result
                fill()
        finally:
            for future in pending:
                future.cancel()

    def map(self, fn: Callable[[T], R], items: Iterable[T]) -> list[R]:
        """Ordered parallel map (scipy's ``workers`` protocol)."""
        futures = self._client.map(fn, list(items), pure=False, retries=self._retries)
        return list(self._client.gather(futures))

    def close(self) -> None:
        """Disconnect, and stop the LocalCluster if this executor started it."""
        self._client.close()
        if self._cluster is not None:
            self._cluster.close()

    def __getstate__(self) -> Any:
        raise TypeError("DaskExecutor cannot be pickled")


def make_executor(
    kind: str, *, workers: int | None = None, scheduler: str | None = None
) -> LocalExecutor | DaskExecutor:
    """The executor a command line asks for (``--executor --workers --scheduler``)."""
    if kind == "local":
        if scheduler:
            raise UsageError("--scheduler needs --executor dask")
        return LocalExecutor(workers)
    if kind == "dask":
        return DaskExecutor(scheduler, workers)
    raise UsageError(f"--executor {kind!r}: unknown (allowed: {', '.join(EXECUTORS)})")
