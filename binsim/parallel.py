"""Run independent tasks in this process, in local worker processes or on Ray, yielding results as they finish.

Tasks are ``fn(shared, item)``: ``shared`` (the parts, the camera) is sent to
each worker once, ``item`` (a scene index) per task. Results come back to the
caller, which stays the single owner of any output file; the order of
completion varies with the worker count, so a task's result must depend on
its item alone (binsim seeds each scene from (dataset seed, index)).
"""

import contextlib
import importlib.util
import logging
import multiprocessing
import multiprocessing.connection
import os
import signal
import threading
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait

from .errors import UsageError

EXECUTORS = ("local", "ray")
_INFLIGHT_PER_WORKER = 2  # enough to keep workers busy; bounds memory held by finished, unwritten results


def add_arguments(parser, workers_help):
    """The ``--workers``, ``--executor`` and ``--address`` options of a command line."""
    parser.add_argument("--workers", type=int, help=workers_help)
    parser.add_argument("--executor", choices=EXECUTORS, default="local",
                        help="local processes (default) or ray (optional extra: pip install 'binsim[ray]')")
    parser.add_argument("--address", metavar="ADDR", help="Ray cluster to join, e.g. ray://head:10001 "
                                                           "(default: start a local Ray instance)")


def available_cpus():
    """CPUs this process may run on (its affinity mask, e.g. a cluster job's allocation)."""
    return len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count() or 1


def check_executor(executor, workers, address=None):
    """Validate the executor options at the edge; a one-line UsageError otherwise."""
    if executor not in EXECUTORS:
        raise UsageError(f"--executor {executor!r}: must be one of {', '.join(EXECUTORS)}")
    if workers is not None and workers < 1:
        raise UsageError(f"--workers {workers}: must be >= 1")
    if address and executor != "ray":
        raise UsageError(f"--address {address!r}: only used with --executor ray")
    if str(address or "").startswith("ray://") and importlib.util.find_spec("grpc") is None:
        # Ray itself would fail only when connecting, with a ValueError and a traceback.
        raise UsageError(f"--address {address!r}: a ray:// address needs the Ray Client extra: "
                         "pip install 'ray[client]'")


def import_ray():
    """The ``ray`` module, or a UsageError saying how to install it."""
    try:
        import ray
    except ImportError:
        raise UsageError("--executor ray needs Ray, an optional extra: pip install 'binsim[ray]'") from None
    return ray


@contextlib.contextmanager
def session(executor, workers=None, address=None):
    """Within the block, Ray is connected when ``executor`` is "ray" (started locally if no ``address``).

    A local instance gets ``workers`` CPUs (None: all) and is shut down at the end;
    an existing connection or cluster is left as it was.
    """
    if executor != "ray":
        yield
        return
    ray = import_ray()
    if ray.is_initialized():
        yield
        return
    kwargs = dict(address=address) if address else dict(num_cpus=workers, include_dashboard=False)
    try:
        ray.init(**kwargs, logging_level=logging.WARNING, log_to_driver=False)
    except ConnectionError as e:
        raise UsageError(f"--address {address!r}: no Ray cluster there ({e})") from None
    try:
        yield
    finally:
        ray.shutdown()


def imap_unordered(fn, shared, items, workers=1, executor="local", address=None):
    """Apply ``fn(shared, item)`` to every item; yield ``(item, result)`` as each finishes.

    Parameters
    ----------
    fn : callable
        A module-level function (it is pickled by reference).
    shared : object
        Picklable; sent to every worker once.
    items : iterable
    workers : int or None
        Parallel tasks; 1 with the local executor runs in this process; None
        with Ray uses every CPU of the cluster.
    executor : {"local", "ray"}
    address : str or None
        Ray cluster address (``ray://host:10001`` or ``host:6379``); None starts a local Ray.

    Yields
    ------
    item, result
    """
    items = list(items)
    if executor == "ray":
        yield from _ray(fn, shared, items, workers, address)
        return
    workers = min(workers or 1, max(len(items), 1))  # no process starts only to find nothing to do
    if workers == 1:
        for item in items:
            yield item, fn(shared, item)
    else:
        yield from _processes(fn, shared, items, workers)


_shared = {}


def _exit_when_parent_ends():
    multiprocessing.connection.wait([multiprocessing.parent_process().sentinel])
    os._exit(1)


def exit_with_parent():
    """In a spawned worker process: end it as soon as its parent ends, however the parent ends; ignore Ctrl-C.

    A SIGKILLed parent never tells its workers; without this they would wait on their
    queue (or go on with a task) as orphans. A terminal's Ctrl-C reaches the whole
    process group: the parent alone handles it and kills its workers, which would
    otherwise each print a traceback.
    """
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    threading.Thread(target=_exit_when_parent_ends, daemon=True).start()


@contextlib.contextmanager
def starting_workers():
    """Worker processes started in this block begin life with SIGINT blocked, until :func:`exit_with_parent`.

    A spawned child imports for seconds before it can ignore Ctrl-C, and its start-up data
    is written to it meanwhile; a terminal's Ctrl-C then printed a traceback from the
    middle of its imports, or of a half-written start-up. The signal mask survives exec,
    so the child starts with SIGINT blocked, and this process holds its own Ctrl-C until
    the child is started: it is raised when the block ends, never lost.
    """
    held = signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT})
    try:
        yield
    finally:
        signal.pthread_sigmask(signal.SIG_SETMASK, held)


def _init_worker(fn, shared):
    exit_with_parent()
    _shared["call"] = fn, shared


def _call(item):
    fn, shared = _shared["call"]
    return fn(shared, item)


def _bounded(items, limit, submit, first_done, result, cancel):
    """Yield ``(item, result)`` as tasks finish, with at most ``limit`` in flight.

    ``submit(item)`` starts a task and returns its handle, ``first_done(handles)``
    waits for and returns the finished ones, ``result(handle)`` and ``cancel(handle)``
    do what they say; so local processes and Ray share one scheduling loop.
    """
    todo, running = list(reversed(items)), {}
    try:
        while todo or running:
            while todo and len(running) < limit:
                item = todo.pop()
                running[submit(item)] = item
            for handle in first_done(list(running)):
                yield running.pop(handle), result(handle)
    finally:
        for handle in running:
            cancel(handle)


def _submit(pool, item):
    with starting_workers():  # the pool starts its processes on submit
        return pool.submit(_call, item)


def _processes(fn, shared, items, workers):
    ctx = multiprocessing.get_context("spawn")
    with ProcessPoolExecutor(workers, mp_context=ctx, initializer=_init_worker, initargs=(fn, shared)) as pool:
        try:
            yield from _bounded(items, workers * _INFLIGHT_PER_WORKER, lambda item: _submit(pool, item),
                                lambda futures: wait(futures, return_when=FIRST_COMPLETED)[0],
                                lambda future: future.result(), lambda future: future.cancel())
        except BaseException:  # Ctrl-C, a failed task: the workers ignore SIGINT, so stop them here
            # ProcessPoolExecutor (before Python 3.14) can only wait for running tasks to finish.
            for proc in list((pool._processes or {}).values()):
                proc.kill()
            raise


def _ray(fn, shared, items, workers, address):
    ray = import_ray()
    with session("ray", workers, address):
        task = ray.remote(num_cpus=1)(fn)
        shared_ref = ray.put(shared)
        limit = int(workers or ray.cluster_resources().get("CPU", 1)) * _INFLIGHT_PER_WORKER
        yield from _bounded(items, limit, lambda item: task.remote(shared_ref, item),
                            lambda refs: ray.wait(refs, num_returns=1)[0], ray.get,
                            lambda ref: ray.cancel(ref, force=True))
