"""Sweeps on a Dask distributed cluster (workflow layer; ``pip install 'locad_jax[cluster]'``).

``locad sweep SPEC --scheduler ADDRESS`` sends the sweep's missing chunks
(:func:`locad_jax.workflows.sweep.run_chunk`) as tasks to a running cluster;
``--workers N`` starts a :class:`distributed.LocalCluster` of N worker
processes for the time of the sweep. Dask is imported here only, on demand:
the model layer never imports it.

Resilience is Dask's: a worker that dies (killed, out of memory, its machine
gone) has its task rescheduled on another worker by the scheduler (up to
``distributed.scheduler.allowed-failures`` deaths per task, 3 by default), and
a task that raises is retried ``RETRIES`` times. A chunk is written atomically
by the worker that ran it, so a chunk is either complete on disk or absent,
and a rerun (after the client itself died) runs only the absent ones.
"""

import contextlib

#: Retries of a task that raised (e.g. a transient file-system error); a killed
#: worker's task is rescheduled by the scheduler anyway, without counting here.
RETRIES = 2


def _distributed():
    try:
        import distributed
    except ImportError:
        raise ValueError("--scheduler/--workers need dask.distributed: "
                         "pip install 'locad_jax[cluster]'") from None
    return distributed


@contextlib.contextmanager
def connect(scheduler: str | None = None, workers: int | None = None):
    """A ``distributed.Client``: of the scheduler at ``scheduler``, or of a new local cluster.

    The local cluster has ``workers`` processes of one thread each: a chunk
    is sized to the spec's memory budget for one chunk per process, the JAX
    runtime of a process runs its programs on all cores already (XLA's own
    thread pool), and separate processes let a dying worker lose only its
    own chunk. It listens on the loopback interface, without a dashboard.
    """
    distributed = _distributed()
    if (scheduler is None) == (workers is None):
        raise ValueError("give one of --scheduler ADDRESS or --workers N")
    if scheduler is not None:
        with distributed.Client(scheduler) as client:
            yield client
        return
    if isinstance(workers, bool) or not isinstance(workers, int) or workers < 1:
        raise ValueError(f"--workers {workers!r}: must be an integer >= 1")
    with distributed.LocalCluster(n_workers=workers, threads_per_worker=1, processes=True,
                                  host="127.0.0.1", dashboard_address=None) as cluster, \
            distributed.Client(cluster) as client:
        yield client


def run_tasks(client, fn, args_list, keys):
    """Run ``fn(*args)`` for each args as a task on ``client``'s cluster; yields the
    results as they complete (an error of a task, after its retries, is raised
    here and the other tasks are cancelled)."""
    distributed = _distributed()
    futures = [client.submit(fn, *args, key=key, pure=False, retries=RETRIES)
               for args, key in zip(args_list, keys)]
    try:
        for fut in distributed.as_completed(futures):
            yield fut.result()
    finally:
        client.cancel([f for f in futures if not f.done()])


__all__ = ["RETRIES", "connect", "run_tasks"]
