"""Running the jobs: serially, in local worker processes (spawned), or on a dask.distributed cluster.

Workers return data only; the parent process writes every file, so a remote cluster needs no shared
file system. Results come back in job order whatever order they finish in.
"""

from __future__ import annotations

import re
import signal
import time
from typing import Callable

from ..scene import print_scene_warnings_as_lines
from .jobs import Job, RecordError
from .variant import Result, run_job

CONNECT_TIMEOUT_S = 3.0  # seconds to reach a Dask scheduler


class WorkerFailed(RuntimeError):
    """A worker process or a Dask worker died or raised: one line, exit status 1."""


def _job_in_worker(job: Job) -> Result:
    """The entry point in a local worker process: progress goes back through the queue."""
    q = _WORKER.get("queue")
    last = [0.0]

    def progress(fraction: float) -> None:
        now = time.perf_counter()
        if q is not None and (now - last[0] > 0.2 or fraction >= 1.0):
            last[0] = now
            q.put((job.index, fraction))

    return run_job(job, progress=progress)


_WORKER: dict = {}


def _init_worker(queue) -> None:
    # Ctrl-C reaches the whole process group; the parent handles it and ends the workers.
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    print_scene_warnings_as_lines()  # a scene's warnings as the command line prints them, once per worker
    _WORKER["queue"] = queue


def run_jobs(jobs: list[Job], *, workers: int = 1, client=None,
             on_progress: Callable[[int, float], None] | None = None,
             on_result: Callable[[Result], None] | None = None) -> list[Result]:
    """Run jobs serially (workers 1), in local processes, or on a dask.distributed ``client``.

    Results come back in job order whatever order they finish in.
    """
    results: dict[int, Result] = {}

    def done(r: Result) -> None:
        results[r.index] = r
        if on_progress is not None:
            on_progress(r.index, 1.0)
        if on_result is not None:
            on_result(r)

    if client is not None:
        from distributed import as_completed

        futures = client.map(run_job, jobs, pure=False)
        try:
            for fut in as_completed(futures, loop=client.loop):
                try:
                    r = fut.result()
                except Exception as e:  # noqa: BLE001 - e.g. wetcloth missing on a worker
                    raise WorkerFailed(f"a Dask worker failed: {type(e).__name__}: {_first_line(e)} "
                                       "(every worker needs the same wetcloth installed)") from e
                done(r)
        except BaseException:
            client.cancel(futures)
            raise
    elif workers <= 1 or len(jobs) == 1:
        for job in jobs:
            done(run_job(job, progress=(lambda f, i=job.index: on_progress(i, f)) if on_progress else None))
    else:
        _run_local(jobs, min(workers, len(jobs)), on_progress, done)
    return [results[j.index] for j in jobs]


def _run_local(jobs, workers, on_progress, done) -> None:
    import concurrent.futures as cf
    import multiprocessing as mp
    import queue as queue_mod

    # spawn, not fork: a worker starts from a fresh interpreter, so nothing it computes can
    # depend on what this process had set up (the same as a Dask worker).
    ctx = mp.get_context("spawn")
    q = ctx.Queue()
    pool = cf.ProcessPoolExecutor(max_workers=workers, mp_context=ctx, initializer=_init_worker, initargs=(q,))
    try:
        pending = {pool.submit(_job_in_worker, j) for j in jobs}
        while pending:
            finished, pending = cf.wait(pending, timeout=0.2, return_when=cf.FIRST_COMPLETED)
            while True:
                try:
                    i, f = q.get_nowait()
                except queue_mod.Empty:
                    break
                if on_progress is not None:
                    on_progress(i, f)
            for fut in finished:
                try:
                    r = fut.result()
                except cf.process.BrokenProcessPool as e:
                    raise WorkerFailed(f"a worker process died ({_first_line(e)}); a script that calls "
                                       "run_jobs needs `if __name__ == '__main__':`") from e
                done(r)
    except BaseException:
        for p in list(getattr(pool, "_processes", {}).values()):
            p.terminate()
        pool.shutdown(wait=False, cancel_futures=True)
        raise
    else:
        pool.shutdown(wait=True)
    finally:
        q.close()
        q.join_thread()


def connect(address: str):
    """A dask.distributed Client for ``address``, or one line saying why not.

    The scheduler is probed first (a TCP connection, then Dask's handshake, each within
    CONNECT_TIMEOUT_S): a Client that fails to connect hangs for seconds in its clean-up.
    """
    try:
        from distributed import Client
    except ImportError:
        raise RecordError("--scheduler needs dask.distributed: pip install 'wetcloth[cluster]' "
                          "(or pip install 'dask[distributed]')") from None
    import logging

    # distributed logs each failed connection attempt; the one line below says it all.
    logging.getLogger("distributed").setLevel(logging.CRITICAL)
    _probe(address)
    try:
        return Client(address, timeout=CONNECT_TIMEOUT_S, set_as_default=False)
    except Exception as e:  # noqa: BLE001 - any failure here is the scheduler's, told in one line
        raise RecordError(f"--scheduler {address}: cannot reach the Dask scheduler ({_first_line(e)})") from None


def _probe(address: str) -> None:
    import asyncio
    import socket

    from distributed.comm import connect as comm_connect

    def fail(reason: str) -> RecordError:
        return RecordError(f"--scheduler {address}: cannot reach the Dask scheduler ({reason}); "
                           "expected the address of a running scheduler, e.g. tcp://HOST:8786")

    m = re.fullmatch(r"tcp://\[?([^\]]+?)\]?:(\d+)", address.strip())
    if m:
        try:
            socket.create_connection((m.group(1), int(m.group(2))), timeout=CONNECT_TIMEOUT_S).close()
        except (OSError, OverflowError, ValueError) as e:
            raise fail(getattr(e, "strerror", None) or _first_line(e)) from None

    async def handshake():
        comm = await comm_connect(address, timeout=CONNECT_TIMEOUT_S)
        await comm.close()

    try:
        asyncio.run(handshake())
    except (OSError, ValueError, TypeError) as e:
        raise fail(_first_line(e)) from None
    except Exception:  # noqa: BLE001 - something answered, but not a Dask scheduler
        raise fail("something answered, but not a Dask scheduler") from None


def _first_line(e: BaseException) -> str:
    return (str(e).strip().splitlines() or [type(e).__name__])[0]
