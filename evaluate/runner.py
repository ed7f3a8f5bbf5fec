"""Run estimators over a dataset's scenes in isolated worker processes, resumably: the worker pool.

Each base estimator runs in its own worker processes (``multiprocessing``
spawn, or Ray actors), which fit once per object and then estimate scene after
scene through :mod:`evaluate.protocols` (which decides what one scene asks of
the estimator). A change-inference job (``kind: change``) runs the same way,
one task per (before, after) pair of frames (:mod:`evaluate.change_tasks`). A worker that raises records ``error`` for that scene; one that
crashes or exceeds the timeout is killed, the scene records ``error``/``timeout``,
and a fresh worker carries on, so one bad scene costs one scene. A fit that
raises or exceeds the timeout ends the run with one line naming the estimator
(its workers killed); workers end with the process that started them. Every finished
scene is appended as a JSON line to ``<out>/<estimator>.progress.jsonl`` at
once; a rerun with ``resume`` skips those scenes.
"""

import json
import multiprocessing
import os
import time
import traceback
from multiprocessing.connection import wait
from pathlib import Path

from binsim import dataset as ds_mod
from binsim.errors import UsageError
from binsim.parallel import exit_with_parent, starting_workers

from . import change_tasks, protocols
from .results import write_json

# What a worker does per job kind: fit once, then one task per index (a scene, or a pair of frames).
KINDS = {"pose": (protocols.fit_job, protocols.estimate_index), "change": (change_tasks.fit_job, change_tasks.infer_pair)}


def _failure(task, status, message, **extra):
    """The result of a task that produced no estimates."""
    return {**_key_fields(task), "status": status, "error": message, **extra, "time": 0.0, "icp_time": 0.0,
            "hyps": [], "icp_hyps": []}


def _key_fields(task):
    """A result's identifying fields: ``index``, and ``point`` unless None (a one-job run)."""
    point, index = task
    return {"index": index} if point is None else {"point": point, "index": index}


def _task(result):
    return result.get("point"), result["index"]


class _Server:
    """What a worker holds: the open dataset and the fitted estimators of the job it last ran.

    With one job the estimators are fitted at once (a failing fit stops the run); with several
    (grid points) each task fits its job's estimators unless they are the ones fitted last, and a
    failing fit costs that task. Grid points are compared by their time per scene, so there the
    worker's first task is estimated twice and timed the second time: the first call of a process
    also pays for imports and compilation.
    """

    def __init__(self, jobs):
        self.jobs = jobs
        self.data = ds_mod.open(next(iter(jobs.values()))["data"])
        self.point, self.fitted, self.fit_time = None, None, {}
        self.cold = len(jobs) > 1
        if len(jobs) == 1:
            self._load(next(iter(jobs)))

    def _load(self, point):
        if self.fitted is None or point != self.point:
            fit, _ = KINDS[self.jobs[point].get("kind", "pose")]
            self.fitted, self.fit_time = fit(self.jobs[point], self.data.objects)
            self.point = point

    def ready(self):
        return {"fit_time": self.fit_time}

    def estimate(self, task):
        point, index = task
        try:
            self._load(point)
            _, estimate = KINDS[self.jobs[point].get("kind", "pose")]
            if self.cold:
                estimate(self.jobs[point], self.fitted, self.data, index)
                self.cold = False
            return {**estimate(self.jobs[point], self.fitted, self.data, index), **_key_fields(task)}
        except Exception as e:
            return _failure(task, "error", f"{type(e).__name__}: {e}", traceback=traceback.format_exc(limit=5))


def _serve(conn, jobs):
    """Worker process: fit, then answer tasks until told to stop (None)."""
    exit_with_parent()
    conn.send({"fitting": True})  # the fit's timeout starts now, after the process start and imports
    try:
        server = _Server(jobs)
    except Exception as e:  # a refused parameter (the user's error) or a failing fit: told as one line
        message = ({"usage_error": str(e)} if isinstance(e, UsageError)
                   else {"fit_error": f"{type(e).__name__}: {e}"})
        try:
            conn.send(message)
        except OSError:  # the run already stopped on another worker's message
            pass
        return
    conn.send(server.ready())
    while (task := conn.recv()) is not None:
        conn.send(server.estimate(task))


class _Died(Exception):
    """A worker ended without answering."""


class _Worker:
    """One worker process and the task it is working on."""

    def __init__(self, jobs):
        ctx = multiprocessing.get_context("spawn")
        self.conn, child = ctx.Pipe()
        self.proc = ctx.Process(target=_serve, args=(child, jobs), daemon=True)
        with starting_workers():
            self.proc.start()
        child.close()
        # Until it is ready, ``started`` times the fit (from the worker's "fitting" message).
        self.task, self.started, self.ready, self.fit_time = None, None, False, None

    @staticmethod
    def wait(workers, timeout):
        wait([h for w in workers for h in (w.conn, w.proc.sentinel)], timeout=timeout)

    def submit(self, task):
        self.conn.send(task)
        self.task, self.started = task, time.monotonic()

    def answered(self):
        return self.conn.poll()

    def receive(self):
        try:
            return self.conn.recv()
        except (EOFError, OSError):
            self.proc.join(timeout=5)  # the pipe closes just before the process ends: wait for its exit code
            raise _Died(f"worker died (exit code {self.proc.exitcode})") from None

    def alive(self):
        return self.proc.is_alive()

    def stop(self):
        if self.proc.is_alive():
            try:
                self.conn.send(None)
            except OSError:
                pass
            self.proc.join(timeout=5)
        self.kill()

    def kill(self):
        self.proc.kill()
        self.proc.join()
        self.conn.close()


class _RayWorker:
    """One Ray actor (one CPU) and the task it is working on; same protocol as :class:`_Worker`."""

    def __init__(self, jobs):
        import ray

        self.actor = ray.remote(num_cpus=1, max_restarts=0)(_Server).remote(jobs)
        self.pending = self.actor.ready.remote()
        # An actor fits in its constructor and cannot say when the fit starts: from its creation on, the
        # time would include Ray's scheduling, the process start and the imports (tens of seconds on a
        # busy machine), so under Ray the fit is not timed; estimates are.
        self.task, self.started, self.ready, self.fit_time = None, None, False, None

    @staticmethod
    def wait(workers, timeout):
        import ray

        ray.wait([w.pending for w in workers], num_returns=1, timeout=timeout)

    def submit(self, task):
        self.pending = self.actor.estimate.remote(task)
        self.task, self.started = task, time.monotonic()

    def answered(self):
        import ray

        return bool(ray.wait([self.pending], timeout=0)[0])

    def receive(self):
        import ray

        try:
            return ray.get(self.pending)
        except (ray.exceptions.RayActorError, ray.exceptions.WorkerCrashedError) as e:
            raise _Died(f"worker died ({type(e).__name__})") from None

    def alive(self):
        return True  # a dead actor shows as a failed answer in receive()

    def stop(self):
        self.kill()

    def kill(self):
        import ray

        ray.kill(self.actor)


def open_run_folder(out_dir, resume=False, overwrite=False):
    """Make a run folder ready: refuse an earlier run's progress unless resuming, clear it when overwriting."""
    out_dir = Path(out_dir)
    if out_dir.exists() and any(out_dir.glob("*.progress.jsonl")) and not (resume or overwrite):
        raise UsageError(f"{out_dir} holds an earlier run; pass --resume to finish it or --overwrite")
    out_dir.mkdir(parents=True, exist_ok=True)
    if overwrite:
        for p in out_dir.glob("*.progress.jsonl"):
            p.unlink()


def record_job(path, job, dataset_sha256, resume=False):
    """Write ``<name>.job.json``; on resume, refuse a job or dataset other than the stored one."""
    path = Path(path)
    if path.exists() and resume:
        old = json.loads(path.read_text())
        if old["job"] != job or old["dataset_sha256"] != dataset_sha256:
            raise UsageError(f"--resume: {path.parent} was run with other parameters or another dataset; "
                             "use --overwrite to start again")
    write_json(path, {"job": job, "dataset_sha256": dataset_sha256})


def read_progress(path):
    """Finished tasks of a progress file: {(point, index): result}, point None in a one-job run.

    A torn last line is ignored.
    """
    done = {}
    if Path(path).exists():
        for line in Path(path).read_text().splitlines():
            try:
                r = json.loads(line)
            except json.JSONDecodeError:
                continue
            done[_task(r)] = r
    return done


def run(job, indices, progress_path, workers=1, timeout=None, on_result=None, executor="local"):
    """Estimate every scene in ``indices`` not already in the progress file.

    Parameters
    ----------
    job : dict
        ``data`` (dataset path), ``estimator`` (base name), ``params``
        ({object: params}), ``with_icp`` bool, ``icp`` ({object: ICP params}).
    indices : list of int
        Scenes to run.
    progress_path : path
        JSON-lines file of finished scenes (appended).
    workers : int
        Worker processes (or Ray actors).
    timeout : float or None
        Seconds one scene may take before its worker is killed.
    on_result : callable or None
        Called with each new result (progress bars).
    executor : {"local", "ray"}
        Local processes, or actors on the Ray instance the caller initialised.

    Returns
    -------
    results : dict
        ``{index: result}`` of all scenes in ``indices``.
    fit_time : dict
        Seconds to fit each object (first worker).
    """
    found, fit_time = run_tasks({None: job}, [(None, i) for i in indices], progress_path, workers, timeout,
                                on_result, executor)
    return {i: found[None, i] for i in indices}, fit_time


def run_tasks(jobs, tasks, progress_path, workers=1, timeout=None, on_result=None, executor="local"):
    """Run every ``(point, scene index)`` task not already in the progress file, on one worker pool.

    Parameters
    ----------
    jobs : dict
        ``{point: job}`` (see :func:`run`), all on one dataset; point None for a one-job run.
    tasks : list of (point, int)
        In the order to start them.
    progress_path, workers, timeout, on_result, executor
        As :func:`run`.

    Returns
    -------
    results : dict
        ``{(point, index): result}`` of all ``tasks``; results carry ``point`` unless it is None.
    fit_time : dict
        Seconds to fit each object (first worker; {} with several jobs, which fit per task).
    """
    done = read_progress(progress_path)
    todo = [t for t in tasks if t not in done]
    make_worker = _RayWorker if executor == "ray" else _Worker
    fit_time = {}
    pool = [make_worker(jobs) for _ in range(min(workers, len(todo)))]
    with open(progress_path, "a") as log:
        if log.tell() and Path(progress_path).read_bytes()[-1:] != b"\n":
            log.write("\n")  # end a line torn by a kill, so the next result is a line of its own
        def record(result):
            done[_task(result)] = result
            log.write(json.dumps(result) + "\n")
            log.flush()
            os.fsync(log.fileno())
            if on_result:
                on_result(result)

        def failed(w, status, message):
            record(_failure(w.task, status, message))
            w.kill()
            pool[pool.index(w)] = make_worker(jobs)

        first = next(iter(jobs.values()))
        name = first.get("estimator") or first["method"]  # a pose job's estimator, a change job's method
        queue = list(todo)
        try:
            while pool and (queue or any(w.task is not None for w in pool)):
                for w in pool:
                    if w.ready and w.task is None and queue:
                        w.submit(queue.pop(0))
                busy = [w for w in pool if w.task is not None or not w.ready]
                if not busy:
                    break
                make_worker.wait(busy, 0.2)
                for w in list(busy):
                    if w.answered():
                        try:
                            msg = w.receive()
                        except _Died as e:
                            if not w.ready:
                                raise UsageError(f"estimator {name!r} could not be fitted: {e}") from None
                            failed(w, "error", str(e))
                            continue
                        if not w.ready:
                            if "fitting" in msg:
                                w.started = time.monotonic()
                                continue
                            if "usage_error" in msg:
                                raise UsageError(msg["usage_error"])
                            if "fit_error" in msg:
                                raise UsageError(f"estimator {name!r} could not be fitted: {msg['fit_error']}")
                            w.ready, w.fit_time = True, msg["fit_time"]
                            fit_time = fit_time or msg["fit_time"]
                            continue
                        w.task = None
                        record(msg)
                    elif not w.alive():
                        if not w.ready:
                            raise UsageError(f"estimator {name!r} could not be fitted: worker died "
                                             f"(exit code {w.proc.exitcode})")
                        failed(w, "error", f"worker died (exit code {w.proc.exitcode})")
                    elif timeout and w.started is not None and time.monotonic() - w.started > timeout:
                        if not w.ready:
                            raise UsageError(f"estimator {name!r} could not be fitted within the timeout, "
                                             f"{timeout:g} s (--timeout)")
                        failed(w, "timeout", f"no answer within {timeout:g} s")
        except BaseException:  # a failed fit, Ctrl-C: no worker outlives the run
            for w in pool:
                w.kill()
            raise
        for w in pool:
            w.stop()
    return {t: done[t] for t in tasks}, fit_time
