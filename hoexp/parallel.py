"""Where batch work runs: a Dask cluster (extra ``cluster``) or a local process pool.

``hoexp analyze`` and ``hoexp montecarlo`` hand their tasks to a *client* with the small part
of the ``dask.distributed.Client`` interface they use (``submit``, ``map``, ``gather``,
``cancel``, ``close``). With the ``cluster`` extra installed that is a Dask client of a
loopback-only local cluster or of a scheduler given by its address; without it, a
:class:`LocalPool` of worker processes on this machine. Results are the same either way.
"""

from __future__ import annotations

import concurrent.futures as cf
import logging
import multiprocessing
import os

from hoexp.errors import HoexpError

__all__ = ["have_dask", "open_client", "close_client", "as_completed", "LocalPool"]

SINGLE_THREAD_VARS = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "NUMBA_NUM_THREADS")
"""Set to 1 for worker processes: the ARX kernels and the batched simulation are single-threaded."""


def have_dask() -> bool:
    """True if ``dask.distributed`` can be imported (the ``cluster`` extra)."""
    try:
        import distributed  # noqa: F401
    except ImportError:
        return False
    return True


class LocalPool:
    """A process pool with the part of the Dask client interface hoexp uses.

    Workers are started with the ``spawn`` method (no state forked from the parent) and one
    thread each.
    """

    cluster = None

    def __init__(self, n_workers: int | None = None):
        for var in SINGLE_THREAD_VARS:
            os.environ.setdefault(var, "1")
        self._pool = cf.ProcessPoolExecutor(
            max_workers=n_workers or os.cpu_count() or 1, mp_context=multiprocessing.get_context("spawn")
        )

    def submit(self, fn, *args, pure: bool = True, **kwargs) -> cf.Future:  # noqa: ARG002  (Dask's signature)
        return self._pool.submit(fn, *args, **kwargs)

    def map(self, fn, items, pure: bool = True, **kwargs) -> list[cf.Future]:  # noqa: ARG002
        return [self._pool.submit(fn, item, **kwargs) for item in items]

    @staticmethod
    def gather(futures) -> list:
        return [f.result() for f in futures]

    @staticmethod
    def cancel(futures) -> None:
        for f in futures:
            f.cancel()

    def close(self) -> None:
        self._pool.shutdown(wait=True, cancel_futures=True)


def open_client(scheduler: str | None = None, n_workers: int | None = None):
    """A client for batch work.

    Parameters
    ----------
    scheduler : str, optional
        Address of an existing Dask scheduler (needs the ``cluster`` extra).
    n_workers : int, optional
        Local workers (default: all cores).

    Returns
    -------
    dask.distributed.Client or LocalPool
        A Dask client when the ``cluster`` extra is installed, else a :class:`LocalPool`.
    """
    if scheduler and not have_dask():
        raise HoexpError("--scheduler needs the optional part 'cluster' (Dask): pip install 'hoexp[cluster]'")
    if not have_dask():
        return LocalPool(n_workers)
    from dask.distributed import Client, LocalCluster

    if scheduler:
        try:
            return Client(scheduler, timeout="10s")
        except (OSError, TimeoutError) as exc:
            raise HoexpError(f"--scheduler {scheduler}: cannot reach the Dask scheduler ({exc})") from None
    for var in SINGLE_THREAD_VARS:
        os.environ.setdefault(var, "1")
    cluster = LocalCluster(
        n_workers=n_workers or os.cpu_count() or 1,
        threads_per_worker=1,
        processes=True,
        host="127.0.0.1",
        dashboard_address=None,
        silence_logs=logging.ERROR,
    )
    return Client(cluster)


def close_client(client) -> None:
    """Close a client and, if it started one, its local cluster or pool."""
    cluster = getattr(client, "cluster", None)
    client.close()
    if cluster is not None:
        cluster.close()


def as_completed(futures):
    """Iterate over `futures` (Dask or local) as they finish."""
    futures = list(futures)
    if futures and not isinstance(futures[0], cf.Future):
        from dask.distributed import as_completed as dask_as_completed

        return dask_as_completed(futures)
    return cf.as_completed(futures)
