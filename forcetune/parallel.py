"""Independent work items mapped over workers: in this process, on local processes, or on Dask.

Many of forcetune's jobs are the same function applied to independent items: the runs of
a test campaign, the perturbed rigs of ``verify --perturb N``, the seeded runs of a
benchmark.  :func:`run_map` is the one place they are spread over workers::

    from forcetune.parallel import ExecutorOptions, run_map

    result = run_map(simulate_one, items, executor=ExecutorOptions(), progress=progress)
    for outcome in result.outcomes:          # in the order of ``items``
        if outcome.ok:
            use(outcome.value)
        else:
            print(outcome.error)            # one line: why this item failed

Three backends (:class:`ExecutorOptions`):

``serial``
    every item in this process, one after the other;
``local`` (the default)
    a pool of worker processes on this machine (``concurrent.futures`` with the
    ``forkserver`` start method: no setup, no extra package), one per core unless told;
``dask``
    an existing Dask cluster, given by its scheduler's address (``tcp://host:8786``);
    needs ``dask[distributed]`` (``pip install 'forcetune[cluster]'``), and forcetune of
    the same version on the workers, which must see the files the items name at the
    same paths.

The rules every backend keeps:

- ``fn`` must be a module-level function and each item picklable (``local`` and ``dask``
  send them to other processes); ``fn(item)`` must depend on the item only, never on
  which worker runs it or in what order.  A script that calls :func:`run_map` needs the
  usual ``if __name__ == "__main__":`` guard of multiprocessing programs (the workers
  import the main module).  A seed belongs in the item (one per item),
  not in the worker, so the results are the same, bit for bit, on every backend and with
  any number of workers.
- Every item runs with the same BLAS/OpenMP thread limit (:mod:`forcetune.threads`;
  ``ExecutorOptions.threads``, default 1), in this process as on a worker, so no result
  depends on where it ran.
- An item that raises does not stop the others: its outcome holds a one-line reason
  (:attr:`ItemOutcome.error`).  A worker process that dies (killed, out of memory) loses
  only the items it was running: the others are run again on a fresh pool, and an item
  that kills a worker twice, the second time alone, is reported as the cause.
- Progress is reported through the stages' callback (:mod:`forcetune.progress`):
  ``progress(step, "start")``, ``progress(step, Counts(done, total, failed).event())``
  after every item, ``progress(step, "done")``.

A scheduler that cannot be reached, or ``dask`` asked for without the package, is an
:class:`~forcetune.errors.InputError` (one line) raised before any item runs.
"""

from __future__ import annotations

import math
import multiprocessing
import os
import sys
import time
from collections.abc import Callable, Sequence
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass, field
from typing import Any

from forcetune import __version__
from forcetune.errors import ForcetuneError, InputError
from forcetune.progress import Counts, Progress

#: The backends, in the order of :class:`ExecutorOptions` documentation.
BACKENDS = ("serial", "local", "dask")

#: Seconds to wait for a Dask scheduler to answer before giving up.
CONNECT_TIMEOUT_S = 10.0

#: The extra that brings the Dask client (``pip install 'forcetune[cluster]'``).
CLUSTER_EXTRA = "forcetune[cluster]"


def default_workers() -> int:
    """Cores this process may run on (its CPU affinity), at least 1."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # not on Linux
        return max(1, os.cpu_count() or 1)


@dataclass(frozen=True)
class ExecutorOptions:
    """Where :func:`run_map` runs its items.

    Attributes
    ----------
    backend : {"local", "serial", "dask"}
        ``local``: worker processes on this machine (the default); ``serial``: this
        process; ``dask``: the Dask cluster at ``scheduler``.
    workers : int, optional
        Worker processes of the ``local`` backend (default: one per core this process
        may use, :func:`default_workers`; never more than there are items).  Not used by
        the other backends (a Dask cluster has the workers it has).
    scheduler : str, optional
        Address of the Dask scheduler (``tcp://host:8786``); required by, and only used
        by, the ``dask`` backend.
    threads : int
        BLAS/OpenMP threads each item may use (1: see :mod:`forcetune.threads`).
    connect_timeout_s : float
        How long to wait for the scheduler, s.
    """

    backend: str = "local"
    workers: int | None = None
    scheduler: str | None = None
    threads: int = 1
    connect_timeout_s: float = CONNECT_TIMEOUT_S

    def __post_init__(self) -> None:
        if self.backend not in BACKENDS:
            raise InputError(f"unknown executor {self.backend!r}; choose {', '.join(BACKENDS)}")
        if self.workers is not None and (int(self.workers) != self.workers or self.workers < 1):
            raise InputError(
                f"--workers must be a whole number of at least 1, got {self.workers!r}"
            )
        if self.backend == "dask" and not self.scheduler:
            raise InputError("the dask executor needs a scheduler address (--scheduler ADDRESS)")
        if self.backend != "dask" and self.scheduler:
            raise InputError(f"a scheduler address is for the dask executor, not {self.backend}")
        if self.backend != "local" and self.workers is not None:
            raise InputError(
                "--workers sets the local process pool; a Dask cluster has its own workers"
                if self.backend == "dask"
                else "--workers and --serial exclude each other"
            )
        if int(self.threads) != self.threads or self.threads < 1:
            raise InputError(f"threads per item must be a whole number >= 1, got {self.threads!r}")
        if not (math.isfinite(self.connect_timeout_s) and self.connect_timeout_s > 0):
            raise InputError(f"connect timeout must be positive, got {self.connect_timeout_s!r}")

    @classmethod
    def choose(
        cls,
        *,
        scheduler: str | None = None,
        workers: int | None = None,
        serial: bool = False,
        threads: int = 1,
        connect_timeout_s: float = CONNECT_TIMEOUT_S,
    ) -> ExecutorOptions:
        """The options of the command-line flags ``--scheduler``, ``--workers``, ``--serial``
        and ``--connect-timeout``.

        Raises
        ------
        InputError
            Flags that exclude each other, or a bad value.
        """
        if serial and scheduler:
            raise InputError("--serial and --scheduler exclude each other")
        if scheduler is not None and not str(scheduler).strip():
            raise InputError("--scheduler needs an address, e.g. tcp://127.0.0.1:8786")
        backend = "serial" if serial else ("dask" if scheduler else "local")
        return cls(
            backend=backend,
            workers=workers,
            scheduler=scheduler,
            threads=threads,
            connect_timeout_s=connect_timeout_s,
        )

    def describe(self, items: int | None = None) -> str:
        """What runs where, for people (``2 local worker processes``)."""
        if self.backend == "serial":
            return "serial (this process)"
        if self.backend == "dask":
            return f"Dask cluster at {self.scheduler}"
        n = self.pool_size(items)
        return f"{n} local worker process{'es' if n != 1 else ''}"

    def pool_size(self, items: int | None = None) -> int:
        """Worker processes of the local pool for ``items`` items."""
        n = self.workers or default_workers()
        return max(1, min(n, items)) if items is not None else n

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready form."""
        return {
            "backend": self.backend,
            "workers": self.workers,
            "scheduler": self.scheduler,
            "threads": self.threads,
        }


@dataclass(frozen=True)
class ItemOutcome:
    """What one item gave.

    Attributes
    ----------
    index : int
        Position of the item in the sequence given.
    value : object
        ``fn(item)`` (None when it failed).
    error : str, optional
        Why it failed, one line (None: it did not).
    wall_s : float
        Wall time of ``fn(item)`` where it ran, s (NaN if it never ran to the end).
    """

    index: int
    value: Any = None
    error: str | None = None
    wall_s: float = float("nan")

    @property
    def ok(self) -> bool:
        """The item ran without an error."""
        return self.error is None


@dataclass(frozen=True)
class MapResult:
    """The outcomes of :func:`run_map`, in the order of the items.

    Attributes
    ----------
    outcomes : list of ItemOutcome
    executor : str
        Where they ran (:meth:`ExecutorOptions.describe`).
    wall_s : float
        Wall time of the whole map, s.
    """

    outcomes: list[ItemOutcome] = field(default_factory=list)
    executor: str = ""
    wall_s: float = 0.0

    @property
    def failures(self) -> list[ItemOutcome]:
        """The outcomes that failed."""
        return [o for o in self.outcomes if not o.ok]

    def values(self) -> list[Any]:
        """Every value, in item order (None for a failed item)."""
        return [o.value for o in self.outcomes]


def one_line(text: str) -> str:
    """``text`` with its whitespace (newlines included) folded to single spaces."""
    return " ".join(str(text).split())


def _reason(exc: BaseException) -> str:
    """One line saying why an item failed: forcetune's own message, else the exception."""
    if isinstance(exc, ForcetuneError):
        return one_line(str(exc))
    if isinstance(exc, MemoryError):
        return "out of memory"
    if isinstance(exc, OSError) and exc.strerror:
        return one_line(f"{exc.strerror}" + (f": {exc.filename}" if exc.filename else ""))
    return one_line(f"{type(exc).__name__}: {exc}")


def run_item(
    fn: Callable[[Any], Any], item: Any, threads: int
) -> tuple[str, Any, str | None, float]:
    """Run ``fn(item)`` within the thread limit; never raises for what ``fn`` raises.

    Returns
    -------
    (version, value, error, wall_s)
        forcetune's version where it ran, the value (None on error), the one-line
        reason (None without one) and the wall time, s.
    """
    from forcetune.threads import thread_limit

    t0 = time.perf_counter()
    try:
        with thread_limit(threads):
            value = fn(item)
    except Exception as exc:  # an item's failure is data, not a crash
        return __version__, None, _reason(exc), time.perf_counter() - t0
    return __version__, value, None, time.perf_counter() - t0


class _Tally:
    """Counts finished items and reports them through the progress callback."""

    def __init__(self, progress: Progress | None, step: str, total: int) -> None:
        self.progress, self.step, self.total = progress, step, total
        self.done = self.failed = 0
        if progress is not None:
            progress(step, "start")
            progress(step, Counts(0, total, 0).event())

    def add(self, outcome: ItemOutcome) -> ItemOutcome:
        self.done += 1
        self.failed += 0 if outcome.ok else 1
        if self.progress is not None:
            self.progress(self.step, Counts(self.done, self.total, self.failed).event())
        return outcome

    def close(self) -> None:
        if self.progress is not None:
            self.progress(self.step, "done")


def _outcome(index: int, ran: tuple[str, Any, str | None, float]) -> ItemOutcome:
    version, value, error, wall = ran
    if version != __version__:
        return ItemOutcome(
            index, error=f"the worker runs forcetune {version}, this machine {__version__}"
        )
    return ItemOutcome(index, value, error, wall)


def run_map(
    fn: Callable[[Any], Any],
    items: Sequence[Any],
    *,
    executor: ExecutorOptions | None = None,
    progress: Progress | None = None,
    step: str = "items",
) -> MapResult:
    """``fn(item)`` for every item, on the executor's backend.

    Parameters
    ----------
    fn : callable
        A module-level function of one argument (picklable); its result must be
        picklable too.
    items : sequence
        The work items (each picklable, each holding its own seed if ``fn`` draws).
    executor : ExecutorOptions, optional
        Where to run (default: the local process pool).
    progress : callable, optional
        The stage's progress callback; ``step`` is reported started, with
        :class:`~forcetune.progress.Counts` after every item, and done.
    step : str
        The progress step's name.

    Returns
    -------
    MapResult
        One outcome per item, in the order of ``items``.

    Raises
    ------
    InputError
        The Dask backend without ``dask[distributed]`` installed, or its scheduler not
        reachable (before any item runs).
    """
    executor = executor or ExecutorOptions()
    items = list(items)
    t0 = time.perf_counter()
    where = executor.describe(len(items))
    if executor.backend == "dask":
        client = _dask_client(executor)  # refused here, before the tally starts
        tally = _Tally(progress, step, len(items))
        try:
            outcomes = _on_dask(client, fn, items, executor, tally)
        finally:
            client.close()
            tally.close()
    else:
        tally = _Tally(progress, step, len(items))
        try:
            if executor.backend == "serial" or executor.pool_size(len(items)) == 1:
                outcomes = [
                    tally.add(_outcome(i, run_item(fn, x, executor.threads)))
                    for i, x in enumerate(items)
                ]
            else:
                outcomes = _on_pool(fn, items, executor, tally)
        finally:
            tally.close()
    return MapResult(outcomes, where, time.perf_counter() - t0)


def check_reachable(executor: ExecutorOptions | None) -> None:
    """Refuse a Dask executor whose package is missing or scheduler unreachable, now.

    A stage calls this before its long work, so that a wrong ``--scheduler`` is one line
    at once, not after the parts that run locally.  Nothing to check for the others.

    Raises
    ------
    InputError
    """
    if executor is not None and executor.backend == "dask":
        _dask_client(executor).close()


def add_arguments(parser) -> None:
    """``--scheduler``, ``--workers`` and ``--serial`` on an :mod:`argparse` parser (the
    benchmarks' command lines; :func:`from_arguments` reads them back)."""
    g = parser.add_argument_group("where the independent work runs (default: a local process pool)")
    g.add_argument("--scheduler", metavar="ADDRESS", help="a Dask scheduler (tcp://host:8786)")
    g.add_argument(
        "--workers", type=int, help="processes of the local pool (default: one per core)"
    )
    g.add_argument("--serial", action="store_true", help="in this process, one item after another")


def from_arguments(args) -> ExecutorOptions:
    """The :class:`ExecutorOptions` of :func:`add_arguments`'s flags."""
    return ExecutorOptions.choose(
        scheduler=args.scheduler, workers=args.workers, serial=args.serial
    )


# -- the local process pool ------------------------------------------------------------


def _pool(fn: Callable[[Any], Any], workers: int, threads: int) -> ProcessPoolExecutor:
    ctx = multiprocessing.get_context("forkserver")
    # The fork server imports these once, and every worker forked from it has them: the
    # forcetune modules this process has loaded and the work function's (a worker would
    # otherwise import numpy, scipy and forcetune itself, seconds on a busy machine).
    # The server starts once per process, so the first pool's list is the one that counts.
    preload = sorted(m for m in sys.modules if m == "forcetune" or m.startswith("forcetune."))
    if fn.__module__ != "__main__":
        preload.append(fn.__module__)
    ctx.set_forkserver_preload(preload)
    return ProcessPoolExecutor(
        max_workers=workers, mp_context=ctx, initializer=_init_worker, initargs=(threads,)
    )


def _init_worker(threads: int) -> None:
    """A new worker: its libraries' thread count before numpy or scipy are imported."""
    from forcetune.threads import LIBRARY_ENV

    os.environ.update({name: str(threads) for name in LIBRARY_ENV})


def _on_pool(
    fn: Callable[[Any], Any], items: list[Any], executor: ExecutorOptions, tally: _Tally
) -> list[ItemOutcome]:
    """Run the items on a local pool; survive workers that die (see the module docstring)."""
    results: dict[int, ItemOutcome] = {}
    strikes: dict[int, int] = {}
    pending = list(range(len(items)))
    alone: list[int] = []
    while pending or alone:
        if alone:  # an item that broke a pool twice runs by itself: does it break it again?
            i = alone.pop(0)
            broken = _pool_round(fn, items, [i], 1, executor.threads, results, tally)
            if broken:
                results[i] = tally.add(
                    ItemOutcome(i, error="its worker process died (killed, or out of memory)")
                )
            continue
        workers = executor.pool_size(len(pending))
        broken = _pool_round(fn, items, pending, workers, executor.threads, results, tally)
        pending = [i for i in pending if i not in results]
        for i in broken:
            strikes[i] = strikes.get(i, 0) + 1
            if strikes[i] >= 2:
                alone.append(i)
                pending.remove(i)
    return [results[i] for i in range(len(items))]


def _pool_round(
    fn: Callable[[Any], Any],
    items: list[Any],
    indices: list[int],
    workers: int,
    threads: int,
    results: dict[int, ItemOutcome],
    tally: _Tally,
) -> list[int]:
    """Run ``indices`` on one pool until done or broken; the items running when it broke.

    At most ``workers`` items are in flight at a time, so when a worker dies the items
    it may have been running are known: those in flight.
    """
    queue = list(indices)
    with _pool(fn, workers, threads) as pool:
        flight: dict[Any, int] = {}
        while queue or flight:
            while queue and len(flight) < workers:
                i = queue.pop(0)
                flight[pool.submit(run_item, fn, items[i], threads)] = i
            done, _ = wait(flight, return_when=FIRST_COMPLETED)
            for fut in done:
                i = flight.pop(fut)
                try:
                    ran = fut.result()
                except BrokenProcessPool:
                    return sorted({i, *flight.values()})
                results[i] = tally.add(_outcome(i, ran))
    return []


# -- Dask ------------------------------------------------------------------------------


def _dask_client(executor: ExecutorOptions):
    """A client of the scheduler at ``executor.scheduler``; refused in one line if not."""
    try:
        from distributed import Client
    except ImportError:
        raise InputError(
            f"--scheduler {executor.scheduler} needs the Dask client, which is not installed:"
            f" pip install '{CLUSTER_EXTRA}' (the local process pool needs nothing)"
        ) from None
    try:
        return Client(
            executor.scheduler,
            timeout=executor.connect_timeout_s,
            set_as_default=False,
        )
    except (OSError, TimeoutError, ValueError, TypeError) as exc:
        raise InputError(
            f"cannot reach the Dask scheduler at {executor.scheduler}: {_reason(exc)}"
        ) from None


def _on_dask(
    client, fn: Callable[[Any], Any], items: list[Any], executor: ExecutorOptions, tally: _Tally
) -> list[ItemOutcome]:
    """Run the items on the cluster; a task the cluster loses fails that item only."""
    from distributed import as_completed

    n = len(items)
    futures = client.map(run_item, [fn] * n, items, [executor.threads] * n, pure=False)
    index = {f.key: i for i, f in enumerate(futures)}
    results: dict[int, ItemOutcome] = {}
    for fut in as_completed(futures, loop=client.loop):
        i = index[fut.key]
        try:
            results[i] = tally.add(_outcome(i, fut.result()))
        except Exception as exc:  # a lost task (KilledWorker, ...) is data
            results[i] = tally.add(ItemOutcome(i, error=f"the cluster lost it: {_reason(exc)}"))
    return [results[i] for i in range(n)]
