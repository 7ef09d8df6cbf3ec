"""
A Dask client for sweeps: a local cluster on loopback, or an existing scheduler.

The local cluster is ``distributed.LocalCluster`` with N worker processes of one thread each
(pybullet and the controller are single-threaded Python), the scheduler, nannies and
workers listening on 127.0.0.1 only (ports chosen by the OS), no dashboard (the
scheduler's and workers' HTTP endpoints, health and metrics only, are on 127.0.0.1 as
well). Worker processes inherit the niceness of the command (``nice -n 19 trampoline
sweep ...``). With ``scheduler`` the client only
connects (it listens on nothing); the workers there need this package installed
(docs/SCALING.md).

:func:`run_tasks` submits one task per item, reports each result as it completes (in
completion order) and on Ctrl-C cancels whatever has not finished.
"""
from contextlib import contextmanager
import logging
import os
import re
from typing import Any, Callable, Dict, Iterator, Optional, Sequence

#: ``tcp://host:port`` (or ``host:port``, tcp implied); tls:// and ws(s):// as Dask has them.
ADDRESS = re.compile(r'^((tcp|tls|ws|wss)://)?(\[[0-9a-fA-F:]+\]|[A-Za-z0-9_.-]+):\d{1,5}$')


class ClusterError(RuntimeError):
    """The cluster cannot be used (unreachable scheduler, no workers, missing package)."""


def default_workers() -> int:
    """Worker count of a local cluster when none is given: the cores this process may use."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # not Linux
        return max(1, os.cpu_count() or 1)


def _probe() -> str:
    """Run on each worker: the package must import there (returns its version)."""
    import trampoline_quadruped.sim.closed_loop  # noqa: F401
    import pybullet  # noqa: F401
    return 'ok'


@contextmanager
def dask_client(workers: Optional[int] = None, scheduler: Optional[str] = None,
                timeout_s: float = 10.0) -> Iterator[Any]:
    """
    Yield a ``distributed.Client``; close it (and the local cluster) on exit.

    :param workers: local cluster size (None = :func:`default_workers`); ignored with
        ``scheduler``.
    :param scheduler: address of an existing scheduler (``tcp://HOST:PORT``).
    :param timeout_s: connecting, and waiting for a first worker, s.
    :raises ClusterError: one line: bad address, unreachable scheduler, no worker, or a
        worker that cannot import this package.
    """
    from distributed import Client, LocalCluster
    for name in ('distributed', 'distributed.nanny', 'distributed.scheduler',
                 'distributed.worker', 'distributed.core', 'distributed.comm'):
        logging.getLogger(name).setLevel(logging.ERROR)
    cluster = None
    if scheduler:
        if not ADDRESS.match(scheduler):
            raise ClusterError(f'--scheduler {scheduler!r}: expected tcp://HOST:PORT')
        try:
            client = Client(scheduler, timeout=f'{timeout_s}s', set_as_default=False)
        except (OSError, TimeoutError, ValueError) as exc:
            raise ClusterError(f'cannot reach the Dask scheduler at {scheduler}: '
                               f'{str(exc).splitlines()[0] if str(exc) else type(exc).__name__}'
                               ) from None
    else:
        n = int(workers) if workers else default_workers()
        if n < 1:
            raise ClusterError(f'--workers must be >= 1, got {workers}')
        cluster = LocalCluster(n_workers=n, threads_per_worker=1, processes=True,
                               host='127.0.0.1', scheduler_port=0, dashboard_address=None,
                               worker_dashboard_address=None, silence_logs=logging.ERROR,
                               # the scheduler's HTTP routes (health, metrics; no dashboard)
                               # on a free loopback port, not 8787
                               scheduler_kwargs={'dashboard_address': '127.0.0.1:0'})
        client = Client(cluster, set_as_default=False)
    try:
        if scheduler:
            try:
                client.wait_for_workers(1, timeout=timeout_s)
            except (TimeoutError, OSError):
                raise ClusterError(f'the Dask scheduler at {scheduler} has no worker '
                                   f'(waited {timeout_s:g} s)') from None
            try:
                client.run(_probe)
            except Exception as exc:  # noqa: B902 - any worker-side failure is reported
                raise ClusterError(f'a worker of {scheduler} cannot run sweeps: '
                                   f'{type(exc).__name__}: {exc} (install this package and '
                                   'its requirements there, docs/SCALING.md)') from None
        yield client
    finally:
        client.close()
        if cluster is not None:
            cluster.close()


def worker_count(client) -> int:
    """Workers the scheduler has now."""
    return len(client.scheduler_info().get('workers', {}))


def run_tasks(client, fn: Callable, items: Sequence, keys: Sequence[str],
              on_result: Callable[[int, Dict], None]) -> int:
    """
    Run ``fn(item)`` for every item on the cluster; call ``on_result(index, result)``.

    ``fn`` should catch its own errors and return them; a task that still fails (its worker
    died, it was cancelled) is reported as ``{'error': ...}``.

    :param keys: one unique Dask key per item (re-running with the same keys on a shared
        scheduler reuses nothing: tasks are impure).
    :returns: the number of tasks cancelled by Ctrl-C (0 = all finished); KeyboardInterrupt
        is not re-raised.
    """
    from distributed import as_completed
    futures = [client.submit(fn, item, key=key, pure=False) for item, key in zip(items, keys)]
    index = {f.key: i for i, f in enumerate(futures)}
    done = set()
    try:
        for fut in as_completed(futures, loop=client.loop):
            i = index[fut.key]
            try:
                res = fut.result()
            except Exception as exc:  # noqa: B902 - worker death, cancellation
                res = {'error': f'{type(exc).__name__}: {exc}'}
            done.add(i)
            on_result(i, res)
    except KeyboardInterrupt:
        pending = [f for i, f in enumerate(futures) if i not in done]
        client.cancel(pending)
        return len(pending)
    return 0
