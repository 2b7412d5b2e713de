"""Running many jobs: in worker processes on this machine, or on a Dask cluster.

A job is any picklable object with

* ``line`` (its row in the job file; 0 for a job made in code),
* ``outputs`` (the files or folders it writes, each published only when complete),
* ``affinity`` (jobs with the same key reuse what a worker loaded for the first of them, such as
  a compiled rig; None for none), and
* ``run(control)`` returning a dict of details, or raising; it calls ``control()`` now and then
  (between frames, between targets), which raises `Stopped` when the batch is being stopped,
  and may say how far it is with ``control.tell(text)`` (see `Control`).

`run_jobs` returns a `JobResult` for every job, in the jobs' order: a failed job is recorded
with its error and the others go on. With ``resume``, jobs whose outputs are all complete are
skipped. Ctrl-C (`KeyboardInterrupt`) stops the workers, removes what the running jobs had
half-written, and raises `Interrupted` carrying the results so far.

Local workers are processes started once (spawned, so that no OpenGL or thread state is
inherited) that each run one job at a time; a worker that dies (a crash in a native library, the
out-of-memory killer) fails only its own job and is replaced. The parent hands an idle worker
a job of a model it already has when there is one, so each worker compiles each model once.
"""

from __future__ import annotations

import contextlib
import ctypes
import multiprocessing
import os
import shutil
import signal
import sys
import threading
import time
import traceback
import uuid
from collections import OrderedDict, deque
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from multiprocessing.connection import wait
from pathlib import Path
from typing import Any

from afm.batch.complete import is_complete

DONE, SKIPPED, FAILED, INTERRUPTED, NOT_RUN = "done", "skipped", "failed", "interrupted", "not run"
STOP_GRACE = 15.0  # seconds a stopped worker gets to clean up before it is killed
STOP_POLL = 0.5  # seconds between a Dask job's looks at the batch's stop flag
TELL_EVERY = 0.25  # seconds between a job's progress messages at most


class Control:
    """What a running job is handed. Calling it raises `Stopped` if the batch is being stopped
    (``check``); ``tell(text)`` passes a line on how far the job is to ``tell`` (the progress
    bar), at most every `TELL_EVERY` seconds."""

    def __init__(
        self,
        check: Callable[[], None] | None = None,
        tell: Callable[[str], None] | None = None,
    ) -> None:
        self._check, self._tell, self._told = check, tell, 0.0

    def __call__(self) -> None:
        if self._check is not None:
            self._check()

    def tell(self, text: str) -> None:
        now = time.monotonic()
        if self._tell is not None and now - self._told >= TELL_EVERY:
            self._told = now
            self._tell(text)


class Stopped(BaseException):
    """Raised inside a job when its batch is stopped (a BaseException, like KeyboardInterrupt, so
    that a job's own ``except Exception`` does not swallow it)."""


@dataclass
class JobResult:
    """What became of one job: ``status`` is done, skipped, failed, interrupted or not run."""

    job: Any
    status: str
    seconds: float = 0.0
    error: str | None = None
    details: dict = field(default_factory=dict)

    def as_dict(self) -> dict:
        return {
            "line": self.job.line,
            "outputs": [str(p) for p in self.job.outputs],
            "status": self.status,
            "seconds": round(self.seconds, 3),
            "error": self.error,
            **({"details": self.details} if self.details else {}),
        }


class Interrupted(KeyboardInterrupt):
    """The batch was stopped by Ctrl-C; ``results`` says what became of each job."""

    def __init__(self, results: list[JobResult]) -> None:
        super().__init__("interrupted")
        self.results = results


def default_workers() -> int:
    """The CPUs this process may use."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # not on Linux
        return max(1, os.cpu_count() or 1)


def run_jobs(
    jobs: Sequence,
    *,
    workers: int | None = None,
    client: Any = None,
    resume: bool = False,
    on_result: Callable[[JobResult], None] | None = None,
    on_progress: Callable[[Any, str], None] | None = None,
) -> list[JobResult]:
    """Run ``jobs`` in ``workers`` local processes (default: the CPUs), or on the Dask
    ``client``'s cluster when one is given; returns one `JobResult` a job, in their order.

    ``on_result`` is called as each job ends (or is skipped), in the order they end;
    ``on_progress(job, text)`` with what a running local job tells of its progress.
    """
    results: list[JobResult | None] = [None] * len(jobs)

    def record(index: int, result: JobResult) -> None:
        if results[index] is not None:  # a job's first result stands (see `_run_on_dask`)
            return
        results[index] = result
        if on_result is not None:
            on_result(result)

    todo = []
    for index, job in enumerate(jobs):
        if resume and job.outputs and all(is_complete(p) for p in job.outputs):
            record(index, JobResult(job, SKIPPED, details={"why": "its outputs are complete"}))
            continue
        try:
            for output in job.outputs:
                Path(output).parent.mkdir(parents=True, exist_ok=True)
        except OSError as error:  # a folder that cannot be made fails this job, not the batch
            record(index, JobResult(job, FAILED, error=describe_error(error)))
            continue
        todo.append(index)
    try:
        if client is not None:
            _run_on_dask(client, jobs, todo, record)
        elif todo:
            count = max(1, min(workers or default_workers(), len(todo)))
            with _LocalPool(count) as pool:
                pool.run(jobs, todo, record, on_progress or (lambda job, text: None))
    except KeyboardInterrupt:
        raise Interrupted(_filled(jobs, results, NOT_RUN)) from None
    return _filled(jobs, results, NOT_RUN)


def _filled(jobs, results, status) -> list[JobResult]:
    return [
        r if r is not None else JobResult(j, status) for j, r in zip(jobs, results, strict=True)
    ]


# -- running one job (in a worker) -----------------------------------------------------------------


def attempt(job, control: Control) -> JobResult:
    """``job.run(control)`` as a `JobResult`: its error, if any, is the result, not an
    exception."""
    started = time.perf_counter()
    try:
        details = job.run(control) or {}
    except Exception as error:
        result = JobResult(job, FAILED, error=describe_error(error))
        if not _is_expected(error):
            result.details["traceback"] = traceback.format_exc(limit=8)
    else:
        result = JobResult(job, DONE, details=details)
    result.seconds = time.perf_counter() - started
    return result


#: Errors that say what is wrong with the job's inputs in a sentence (no traceback needed).
_EXPECTED_MODULES = ("afm.", "fapstream.", "player.")


def _is_expected(error: BaseException) -> bool:
    """The project's own error classes (FapFormatError, AFMError, VideoError, SpeechError...)
    and the system's (a missing file, a full disk); anything else is a bug to report whole."""
    return isinstance(error, OSError) or type(error).__module__.startswith(_EXPECTED_MODULES)


def describe_error(error: BaseException) -> str:
    """One line for a job's error: the library's own message, or the type and message."""
    if isinstance(error, OSError) and error.strerror:
        where = f"{error.filename}: " if error.filename else ""
        return f"{where}{error.strerror}"
    if _is_expected(error):
        return str(error)
    return f"{type(error).__name__}: {error}"


# -- local workers ---------------------------------------------------------------------------------


def _worker_main(connection) -> None:
    """A local worker: jobs in, results out, until told to stop (None) or the parent goes.

    Ctrl-C reaches the whole terminal's process group; the worker ignores it and lets the parent
    decide. The parent stops a worker with SIGTERM, which becomes `Stopped` here, so that the
    job's writers remove their partial files on the way out.
    """
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, _raise_stopped)
    _die_with_parent()
    with contextlib.suppress(Stopped, EOFError, OSError):
        while (message := connection.recv()) is not None:
            index, job = message

            def tell(text: str, index: int = index) -> None:
                connection.send(("progress", index, text))

            # no check: a local worker is stopped by a signal, so its job need not look
            result = attempt(job, Control(tell=tell))
            connection.send(("result", index, result))


def _raise_stopped(signum, frame) -> None:
    raise Stopped()


def _die_with_parent() -> None:
    """Linux: a SIGTERM when the parent dies, so that no worker outlives its batch."""
    if sys.platform.startswith("linux"):
        with contextlib.suppress(OSError, AttributeError):
            ctypes.CDLL(None, use_errno=True).prctl(1, signal.SIGTERM)  # PR_SET_PDEATHSIG


@dataclass
class _Worker:
    process: Any
    connection: Any
    seen: set = field(default_factory=set)  # affinities it has run
    job: int | None = None  # the index of the job it is running


class _LocalPool:
    def __init__(self, count: int) -> None:
        self._context = multiprocessing.get_context("spawn")
        self._workers = [self._start() for _ in range(count)]

    def _start(self) -> _Worker:
        ours, theirs = self._context.Pipe()
        process = self._context.Process(target=_worker_main, args=(theirs,), daemon=True)
        process.start()
        theirs.close()
        return _Worker(process, ours)

    def run(self, jobs: Sequence, todo: list[int], record: Callable[[int, JobResult], None],
            progress: Callable[[Any, str], None]) -> None:  # fmt: skip
        queues: OrderedDict[Any, deque[int]] = OrderedDict()
        for index in todo:
            queues.setdefault(jobs[index].affinity, deque()).append(index)
        try:
            while True:
                for worker in self._workers:
                    if worker.job is None and queues:
                        self._give(worker, self._choose(worker, queues), jobs)
                busy = [w for w in self._workers if w.job is not None]
                if not busy:
                    return
                ready = wait([w.connection for w in busy] + [w.process.sentinel for w in busy])
                for worker in busy:
                    if worker.connection in ready:
                        self._receive(worker, jobs, record, progress)
                    elif worker.process.sentinel in ready:
                        self._lost(worker, jobs, record)
        except KeyboardInterrupt:
            running = [w for w in self._workers if w.job is not None]
            self._stop_all()
            for worker in running:
                job = jobs[worker.job]
                remove_partials(job, worker.process.pid)
                record(worker.job, JobResult(job, INTERRUPTED, error="stopped by Ctrl-C"))
            raise

    def _choose(self, worker: _Worker, queues: OrderedDict) -> int:
        """A job of a model this worker has; else of one no other worker has; else the next."""
        others = set().union(*(w.seen for w in self._workers if w is not worker))
        keys = [k for k in queues if k in worker.seen and k is not None]
        keys = keys or [k for k in queues if k not in others] or list(queues)
        key = keys[0]
        index = queues[key].popleft()
        if not queues[key]:
            del queues[key]
        return index

    def _give(self, worker: _Worker, index: int, jobs: Sequence) -> None:
        worker.job = index
        worker.seen.add(jobs[index].affinity)
        worker.connection.send((index, jobs[index]))

    def _receive(self, worker: _Worker, jobs, record, progress) -> None:
        try:
            kind, index, what = worker.connection.recv()
        except (EOFError, OSError):
            self._lost(worker, jobs, record)
            return
        if kind == "progress":
            progress(jobs[index], what)
            return
        worker.job = None
        record(index, what)

    def _lost(self, worker: _Worker, jobs, record) -> None:
        """The worker died during its job: that job fails, a fresh worker takes its place."""
        index = worker.job
        worker.process.join(1)
        code = worker.process.exitcode
        how = f"signal {-code}" if code is not None and code < 0 else f"exit status {code}"
        if code is not None and -code == signal.SIGKILL:
            how += ", perhaps the out-of-memory killer"
        job = jobs[index]
        remove_partials(job, worker.process.pid)
        record(index, JobResult(job, FAILED, error=f"its worker process died ({how})"))
        self._workers[self._workers.index(worker)] = self._start()

    def __enter__(self) -> _LocalPool:
        return self

    def __exit__(self, kind, error, trace) -> None:
        if kind is None:
            for worker in self._workers:
                with contextlib.suppress(OSError):
                    worker.connection.send(None)
            for worker in self._workers:
                worker.process.join(STOP_GRACE)
        self._stop_all()

    def _stop_all(self) -> None:
        """SIGTERM (the job cleans up), then SIGKILL after the grace time; partials removed."""
        for worker in self._workers:
            if worker.process.is_alive():
                worker.process.terminate()
        deadline = time.monotonic() + STOP_GRACE
        for worker in self._workers:
            worker.process.join(max(0.0, deadline - time.monotonic()))
            if worker.process.is_alive():
                worker.process.kill()
                worker.process.join()
            worker.connection.close()


def remove_partials(job, pid: int) -> None:
    """What a job killed outright left half-written: the project's writers name their temporary
    files ``.NAME.PID.partial...`` beside the output."""
    for output in job.outputs:
        output = Path(output)
        with contextlib.suppress(OSError):
            for leftover in output.parent.glob(f".{output.name}.{pid}.partial*"):
                if leftover.is_dir():
                    shutil.rmtree(leftover, ignore_errors=True)
                else:
                    leftover.unlink(missing_ok=True)


# -- Dask ------------------------------------------------------------------------------------------

#: One job at a time per Dask worker process: VTK and the caches are not for threads at once.
_DASK_LOCK = threading.Lock()


def _dask_attempt(job, stop_name: str) -> JobResult:
    """On a Dask worker: run the job, looking at the batch's stop flag every `STOP_POLL` s."""
    from distributed import Event

    flag = Event(stop_name)
    last = [0.0]

    def stop() -> None:
        now = time.monotonic()
        if now - last[0] >= STOP_POLL:
            last[0] = now
            if flag.is_set():
                raise Stopped()

    with _DASK_LOCK:
        try:
            stop()
            return attempt(job, Control(check=stop))
        except Stopped:
            return JobResult(job, INTERRUPTED, error="the batch was stopped")


def _preferred_workers(client, affinities: list) -> dict[Any, list[str]]:
    """Affinity -> [a worker's address], round robin from the largest group, when there are at
    least as many groups as workers (else every worker may need every model anyway). The
    restriction is loose: Dask still moves a job to an idle worker when the preferred one is
    busy (work stealing), but a model's jobs mostly stay where its rig is compiled."""
    groups: dict[Any, int] = {}
    for key in affinities:
        if key is not None:
            groups[key] = groups.get(key, 0) + 1
    try:
        workers = sorted(client.scheduler_info()["workers"])
    except Exception:  # an old or unusual scheduler: no preference, Dask decides
        return {}
    if not workers or len(groups) < len(workers):
        return {}
    order = sorted(groups, key=lambda k: -groups[k])
    return {key: [workers[n % len(workers)]] for n, key in enumerate(order)}


def _outcome(future, job) -> JobResult:
    try:
        return future.result()
    except Exception as error:  # the cluster lost it (KilledWorker, a worker gone...)
        return JobResult(job, FAILED, error=f"on the cluster: {describe_error(error)}")


def _run_on_dask(client, jobs: Sequence, todo: list[int], record) -> None:
    from distributed import Event, as_completed

    stop_name = f"afm-batch-stop-{uuid.uuid4().hex}"
    flag = Event(stop_name, client=client)
    preferred = _preferred_workers(client, [jobs[i].affinity for i in todo])
    futures = {}
    for i in todo:
        where = preferred.get(jobs[i].affinity)
        future = client.submit(
            _dask_attempt, jobs[i], stop_name, pure=False, key=f"job-{i}-{stop_name}",
            workers=where, allow_other_workers=where is not None,
        )  # fmt: skip
        futures[future] = i
    try:
        for future in as_completed(futures):
            record(futures[future], _outcome(future, jobs[futures[future]]))
    except KeyboardInterrupt:
        # The client cannot tell a running job from a queued one: with the flag set, a running
        # job stops at its next look at it and cleans up, a queued one stops as it starts.
        # Waiting for them all means nothing is half-written when this returns. Every job
        # done is recorded, whether or not the loop above got to it (the interrupt may come
        # between a result and its recording; `record` keeps a job's first result).
        flag.set()
        from distributed import wait as dask_wait

        with contextlib.suppress(Exception):
            dask_wait([f for f in futures if not f.done()], timeout=STOP_GRACE + 5)
        for future, index in futures.items():
            if future.done():
                record(index, _outcome(future, jobs[index]))
        client.cancel([f for f in futures if not f.done()])
        raise
    finally:
        with contextlib.suppress(Exception):
            flag.clear()
