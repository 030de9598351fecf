"""Where runs fly: in this process, on an embedded Dask LocalCluster, or on a running Dask cluster.

Tasks are submitted in a window of a few per worker and their results consumed as they
finish, and each future is released at once, so a worker that dies takes no finished result
with it (Dask would otherwise recompute it). A Python exception never reaches Dask (run.py
records it); a worker process that dies is replaced by its nanny and the task retried, at most
MAX_WORKER_DEATHS times, then every run of the task is recorded as failed.
"""

from __future__ import annotations

import logging
import os
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass

from .run import Task, one_line, run_batch

MAX_WORKER_DEATHS = 2  # distributed.scheduler.allowed-failures for the embedded cluster (Dask's default is 3)
WINDOW_PER_WORKER = 3


@dataclass
class EngineInfo:
    workers: int
    start_s: float  # time to start (or reach) the cluster and warm its workers
    where: str


def batches(tasks: list[Task], size: int) -> Iterator[list[Task]]:
    for i in range(0, len(tasks), size):
        yield tasks[i:i + size]


def failed_rows(batch: list[Task], error: str) -> list[dict]:
    return [{"index": t.index, "key": t.key, "status": "error", "error": error} for t in batch]


def run_in_process(tasks: list[Task], batch: int, on_rows: Callable[[list[dict]], None]) -> EngineInfo:
    """--workers 1: every run in this process, in order (easy to debug and to profile)."""
    from .run import warm_up

    t0 = time.perf_counter()
    warm_up()
    info = EngineInfo(1, time.perf_counter() - t0, "in-process")
    for b in batches(tasks, batch):
        on_rows(run_batch(b))
    return info


def run_on_dask(tasks: list[Task], batch: int, on_rows: Callable[[list[dict]], None],
                workers: int | None = None, scheduler: str | None = None,
                connect_timeout: float = 30.0) -> EngineInfo:
    """Run the tasks on an embedded LocalCluster (`workers` processes) or on the cluster at `scheduler`
    (tcp://HOST:PORT, or a scheduler JSON file)."""
    t0 = time.perf_counter()  # (Dask's imports, ~0.5 s, are start-up too; --workers 1 never loads them)
    import dask
    from distributed import Client, LocalCluster, as_completed

    from .plugin import WarmUp

    plugin = WarmUp()
    cluster = None
    # worker-saturation 1.0: a worker holds only the task it flies, so a worker that dies is held against
    # that task alone, not against the next one queued on it (Dask counts a death against every task
    # assigned to the worker; its default 1.1 queues a second one on each 1-thread worker)
    quiet = {"distributed.scheduler.allowed-failures": MAX_WORKER_DEATHS,
             "distributed.scheduler.worker-saturation": 1.0,
             "distributed.admin.system-monitor.gil.enabled": False,
             # no statistical profiler in the workers: it takes the GIL to walk the flying thread's stack
             # every 10 ms (the dashboard's profile page is all it feeds, and the sweep has no dashboard)
             "distributed.worker.profile.enabled": False,
             # the nannies' memory checks and every process's system monitor (psutil, for the dashboard) run
             # on event loops that share the GIL or the cores with the flights: a few times a second is enough
             "distributed.worker.memory.monitor-interval": "1s",
             "distributed.admin.system-monitor.interval": "2s"}
    with dask.config.set(quiet):
        if scheduler:
            kw = ({"scheduler_file": scheduler} if scheduler.endswith(".json") else {"address": scheduler})
            try:
                client = Client(timeout=connect_timeout, **kw)
            except (OSError, TimeoutError) as exc:
                raise ConnectionError(f"--scheduler {scheduler}: cannot reach the scheduler "
                                      f"({one_line(exc)})") from None
            where = f"cluster at {client.scheduler.address}"
        else:
            n = workers or os.cpu_count() or 1
            cluster = LocalCluster(n_workers=n, threads_per_worker=1, processes=True, host="127.0.0.1",
                                   dashboard_address=None, silence_logs=logging.ERROR)
            client = Client(cluster)
            where = f"embedded LocalCluster, {n} worker processes"
        try:
            if scheduler:
                try:
                    client.wait_for_workers(1, timeout=connect_timeout)
                except TimeoutError:
                    raise ConnectionError(f"--scheduler {scheduler}: no worker joined within "
                                          f"{connect_timeout:g} s") from None
            client.register_plugin(plugin)

            def worker_count() -> int:
                return max(1, len(client.scheduler_info(n_workers=-1)["workers"]))

            n_workers = worker_count()
            info = EngineInfo(n_workers, time.perf_counter() - t0, where)
            todo = batches(tasks, batch)
            pending: dict = {}
            ac = as_completed()

            def submit() -> bool:
                b = next(todo, None)
                if b is None:
                    return False
                fut = client.submit(run_batch, b, pure=False, key=f"vfc-run-{b[0].key}")
                pending[fut.key] = b
                ac.add(fut)
                return True

            def top_up() -> None:  # a few tasks per worker in flight, more when a cluster grows
                while len(pending) < WINDOW_PER_WORKER * n_workers and submit():
                    pass

            top_up()
            counted = time.monotonic()
            for fut in ac:
                b = pending.pop(fut.key)
                try:
                    rows = fut.result()
                except Exception as exc:  # KilledWorker: the runs killed their worker again and again
                    rows = failed_rows(b, f"worker process died running this ({one_line(exc)})")
                fut.release()
                on_rows(rows)
                if scheduler and time.monotonic() - counted > 5.0:
                    n_workers, counted = worker_count(), time.monotonic()
                top_up()
        finally:
            client.close()
            if cluster is not None:
                cluster.close()
    return info
