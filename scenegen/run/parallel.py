"""Where independent tasks run: a local process pool, or a Dask distributed cluster.

Frames (render), images and image pairs (match) and Monte-Carlo seeds (estimators) are
independent tasks: a module-level function and picklable arguments that read their inputs
from the dataset folder and return a small picklable result (or write their own files
atomically). :func:`pool` gives a :class:`concurrent.futures.Executor` for them:

- ``scheduler=None``: a local ``ProcessPoolExecutor`` (``spawn``: every worker starts clean,
  so OpenGL and BLAS state are never inherited), ``workers`` processes (default one per core);
- ``scheduler="tcp://host:8786"`` (or a ``distributed.LocalCluster``): the cluster's
  ``Client.get_executor()``. Its workers must see the dataset folder at the same path
  (one machine, or a shared file system) and have this package installed.

A task never depends on which executor runs it, so both give identical results.

Reaching a cluster is bounded: the address is checked first (an unknown scheme or a missing
port is one line at once), then a handshake with the scheduler must complete within
:data:`CONNECT_TIMEOUT_S` (a port that accepts and never answers is refused then, instead of
hanging), and the cluster's connections count as dead after :data:`COMM_TIMEOUT_S` without data.
"""

from __future__ import annotations

import contextlib
import os
from collections.abc import Iterator
from concurrent.futures import Executor, ProcessPoolExecutor, as_completed

from ..errors import UavBenchError

CONNECT_TIMEOUT_S = 20.0  # the scheduler's handshake must complete within this (s)
COMM_TIMEOUT_S = 60.0  # a cluster connection without data for this long is dead (s)


def _probe_scheduler(address: str, timeout_s: float) -> None:
    """Complete Dask's comm handshake with the scheduler at ``address`` within ``timeout_s``,
    or raise: ``ValueError`` for an address Dask cannot parse, ``OSError``/``TimeoutError`` for
    one that does not answer (``distributed.Client`` alone waits without bound on a port that
    accepts the connection and sends nothing)."""
    import asyncio

    from distributed.comm import connect

    async def handshake():
        comm = await asyncio.wait_for(connect(address, timeout=timeout_s), timeout_s)
        comm.abort()

    asyncio.run(handshake())


def _init_worker(parent_pid: int | None = None) -> None:
    """Set up a worker process; a local pool's worker also ends itself within a second
    when its parent dies (a killed ``uavbench`` must not leave workers running)."""
    os.environ.setdefault("PYOPENGL_PLATFORM", "osmesa")
    if parent_pid is not None:
        import threading
        import time

        def watch():
            while os.getppid() == parent_pid:
                time.sleep(1.0)
            os._exit(1)

        threading.Thread(target=watch, name="uavbench-parent-watch", daemon=True).start()


def cores() -> int:
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # pragma: no cover - not Linux
        return os.cpu_count() or 1


@contextlib.contextmanager
def pool(workers: int | None = None, scheduler=None) -> Iterator[Executor]:
    """An executor for independent tasks (see the module docstring); closed on exit."""
    if workers is not None and workers < 1:
        raise ValueError(f"workers: expected >= 1, got {workers}")
    if scheduler is None:
        import multiprocessing as mp

        ex = ProcessPoolExecutor(
            workers or cores(), mp_context=mp.get_context("spawn"), initializer=_init_worker, initargs=(os.getpid(),)
        )
        try:
            yield ex
        finally:
            ex.shutdown(wait=True, cancel_futures=True)
        return
    try:
        from distributed import Client
    except ImportError:
        raise UavBenchError(
            "--scheduler: needs the optional dependency dask[distributed] (pip install uavbench[dask])"
        ) from None
    import dask

    if isinstance(scheduler, str):
        try:
            _probe_scheduler(scheduler, CONNECT_TIMEOUT_S)
        except (ValueError, TypeError) as e:
            raise UavBenchError(f"--scheduler: {scheduler!r} is not a Dask scheduler address ({e})") from None
        except (OSError, TimeoutError) as e:
            why = str(e) or f"no handshake within {CONNECT_TIMEOUT_S:.0f} s"
            raise UavBenchError(f"--scheduler: cannot reach the Dask scheduler {scheduler!r} ({why})") from None
    timeouts = {
        "distributed.comm.timeouts.connect": f"{CONNECT_TIMEOUT_S}s",
        "distributed.comm.timeouts.tcp": f"{COMM_TIMEOUT_S}s",
    }
    with dask.config.set(timeouts):
        try:
            client = Client(scheduler, timeout=f"{CONNECT_TIMEOUT_S}s", set_as_default=False)
        except (OSError, TimeoutError, ValueError, TypeError) as e:
            raise UavBenchError(f"--scheduler: cannot reach the Dask scheduler {scheduler!r} ({e})") from None
        try:
            client.run(_init_worker)
            yield client.get_executor(pure=False)
        finally:
            client.close()


def each(fn, tasks: list[tuple], executor: Executor | None = None) -> Iterator[tuple[tuple, object]]:
    """``(args, fn(*args))`` for every argument tuple of ``tasks``, in completion order: on
    ``executor``; without one in this process for a single task (no pool to start), else on
    a local pool of up to one process per core."""
    if executor is None and len(tasks) <= 1:
        for t in tasks:
            yield t, fn(*t)
        return
    with contextlib.ExitStack() as stack:
        ex = executor or stack.enter_context(pool(min(len(tasks), cores())))
        futs = {ex.submit(fn, *t): t for t in tasks}
        for f in as_completed(futs):
            yield futs[f], f.result()


def is_local(ex: Executor) -> bool:
    """True for the local process pool (its workers are this process's children)."""
    return isinstance(ex, ProcessPoolExecutor)
