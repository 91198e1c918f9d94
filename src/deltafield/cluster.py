"""Batch jobs on a Ray cluster (``--ray`` of ``sequence``, ``reference``, ``video`` and
``scripts/evaluate.py``; docs/cluster.md).

Ray is an optional extra (``pip install 'deltafield[cluster]'``); nothing here imports it
before :func:`import_ray`, so the rest of deltafield runs without. The command-line options
(``--ray``, ``--resume``, ...) and their checks are :mod:`deltafield.commands.cluster_args`.

One scheduler serves every job (:func:`run_tasks`): a job is a list of :class:`Task`, each
run as a Ray task calling a module-level function of deltafield with the job's shared
arguments (put in the object store once) and its own; a bounded number are in flight and
the results come in task order, so the caller writes the same bytes as a single process.
Rendering tasks share one GL context per worker process (:func:`worker_context`). A worker
that dies mid-task makes the driver submit the task again (up to ``MAX_RETRIES`` times, each
failed attempt listed by :class:`JobProgress`); a task's own error stops the job in one line.
"""

from __future__ import annotations

import logging
import os
import socket
import statistics
import time
import warnings
from contextlib import closing, contextmanager
from dataclasses import dataclass, replace
from typing import TYPE_CHECKING, Callable, Iterable, Iterator

from .errors import GPUError, InputError
from .progress import Progress

if TYPE_CHECKING:
    from .sequence import SequenceFrame

RAY_MISSING = "--ray: Ray is not installed; pip install 'deltafield[cluster]'"
MAX_RETRIES = 3  # a task whose worker died is submitted again up to this many times
CONNECT_TIMEOUT_S = 5.0  # for a cluster address to accept a connection

_worker_ctx = None  # this worker process's GL context, made by its first task


def import_ray():
    """The ``ray`` module, or the one-line error naming the extra to install."""
    try:
        import ray
    except ImportError:
        raise InputError(RAY_MISSING) from None
    return ray


def worker_context():
    """This worker process's GL context (made once), current."""
    from .gpu.context import activate, create_context

    global _worker_ctx
    if _worker_ctx is None:
        _worker_ctx = create_context()
    activate(_worker_ctx)  # the renderer of an earlier task may have left another current
    return _worker_ctx


# -- connecting -----------------------------------------------------------------------------

@contextmanager
def connect(address: str | None, num_cpus: int | None = None):
    """Ray, started (``address`` None: a local instance of ``num_cpus``
    workers, all cores by default, shut down on leaving) or joined (``auto``,
    ``ray://host:port``, ``host:port``: disconnected on leaving). An instance
    the caller started already (``ray.is_initialized()``) is used as it is
    and left running."""
    ray = import_ray()
    if address is not None and address != "auto":
        check_reachable(address)
    if ray.is_initialized():
        yield ray
        return
    quiet = {"log_to_driver": False, "logging_level": logging.ERROR}
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        try:
            if address is None:
                ray.init(num_cpus=num_cpus, include_dashboard=False, **quiet)
            else:
                ray.init(address=address, **quiet)
        except Exception as exc:  # Ray raises ConnectionError, ValueError, RuntimeError ... for a cluster not there
            # Its warnings then (a client timeout's advice) say again what the one error line says.
            where = "could not start a local Ray instance" if address is None else f"could not join {address}"
            raise InputError(f"--ray: {where} ({_first_line(exc)})") from None
    for warning in caught:  # joined: the warnings are the user's to see
        warnings.warn_explicit(warning.message, warning.category, warning.filename, warning.lineno)
    try:
        yield ray
    finally:
        ray.shutdown()


def host_port(address: str) -> tuple[str, int]:
    """(host, port) of ``host:port`` or ``ray://host:port``, or the one-line error."""
    host, sep, port = address.removeprefix("ray://").rpartition(":")
    if not sep or not host or not port.isdigit() or not 0 < int(port) < 65536:
        raise InputError(f"--ray: {address!r} is no cluster address (auto, host:port or ray://host:port)")
    return host.strip("[]"), int(port)


def check_reachable(address: str, timeout_s: float = CONNECT_TIMEOUT_S) -> None:
    """``host:port`` or ``ray://host:port`` that accepts a connection within
    ``timeout_s``, else the one-line error: Ray itself retries an address
    that is not there for minutes (a GCS address) or half a minute (ray://)."""
    try:
        socket.create_connection(host_port(address), timeout=timeout_s).close()
    except OSError as exc:
        raise InputError(f"--ray: could not join {address} ({exc.strerror or type(exc).__name__})") from None


def _first_line(exc: BaseException) -> str:
    text = str(exc).strip()
    return text.splitlines()[0] if text else type(exc).__name__


# -- progress -------------------------------------------------------------------------------

class JobProgress(Progress):
    """The progress line of a ``--ray`` job: ``Progress``'s (items done, rate,
    time left) and ``; tasks D/T, F in flight; W workers R unit/s`` (each
    worker's items over its own task time; min-max and median beyond four
    workers). The caller advances it by the items it writes; :func:`run_tasks`
    keeps the task counts. Closed, it lists each failed attempt on a line."""

    SHOWN_WORKERS = 4

    def __init__(self, total: int, unit: str = "frames", label: str = "", **kwargs):
        super().__init__(total, unit, label, **kwargs)
        self.tasks_total = 0
        self.tasks_done = 0
        self.in_flight = 0
        self.workers: dict[str, list[float]] = {}  # worker -> [items, task seconds]
        self.failures: list[str] = []

    def task_done(self, worker: str, units: int, seconds: float) -> None:
        items_s = self.workers.setdefault(worker, [0, 0.0])
        items_s[0] += units
        items_s[1] += seconds
        self.tasks_done += 1

    def line(self) -> str:
        text = f"{super().line()}; tasks {self.tasks_done}/{self.tasks_total}, {self.in_flight} in flight"
        rates = sorted(n / s for n, s in self.workers.values() if s > 0)
        if rates:
            if len(rates) <= self.SHOWN_WORKERS:
                each = ", ".join(f"{r:.2f}" for r in rates)
            else:
                each = f"{rates[0]:.2f}-{rates[-1]:.2f} (median {statistics.median(rates):.2f})"
            text += f"; {len(rates)} worker{'s' if len(rates) > 1 else ''} {each} {self.unit}/s"
        return text

    def close(self) -> None:
        super().close()
        if self.enabled and self.failures:
            for failure in self.failures:
                self.stream.write(f"{self.label or 'ray'}: failed: {failure}\n")
            self.stream.flush()
            self.failures = []  # listed once


# -- the scheduler --------------------------------------------------------------------------

@dataclass(frozen=True)
class Task:
    """One Ray task: ``function(*shared, *args)``; ``label`` names it in
    messages ("frames 4..7"), ``units`` is its items (for the throughput)."""

    label: str
    args: tuple
    units: int = 1


def _timed(function: Callable, *args):
    """What a worker runs: (its name, the task's seconds, ``function(*args)``,
    None) or, for a user's error, (..., None, its message: a string, so that
    Ray does not wrap it in a traceback; a worker without GL names its host)."""
    start = time.perf_counter()
    result, error = None, None
    try:
        result = function(*args)
    except InputError as exc:
        error = str(exc)
    except GPUError as exc:
        error = f"worker on {socket.gethostname()}: {exc}"
    return f"{socket.gethostname()}:{os.getpid()}", time.perf_counter() - start, result, error


def _retryable(ray, exc: BaseException) -> bool:
    """The failures of the worker, not of the task: a run elsewhere may succeed."""
    kinds = tuple(getattr(ray.exceptions, name) for name in (
        "WorkerCrashedError", "NodeDiedError", "ObjectLostError", "OutOfMemoryError", "LocalRayletDiedError")
        if hasattr(ray.exceptions, name))
    return isinstance(exc, kinds)


def run_tasks(ray, function: Callable, tasks: list[Task], shared: tuple = (), progress: JobProgress | None = None,
              prepare: Callable[[Task], tuple] | None = None) -> Iterator[tuple[Task, object]]:
    """(task, result) of every task, in the order of ``tasks``: ``function(*shared,
    *task.args)`` on a worker. Its InputError (or GPUError) stops the job with
    its message (an InputError here). ``prepare(task)``, where given, makes the
    task's arguments when it is submitted (in task order: e.g. a clip's
    frames, decoded as they are needed). Closed early, the tasks still out
    are cancelled."""
    remote = ray.remote(num_cpus=1, max_retries=0)(_timed)
    function_ref = ray.put(function)
    shared_refs = [ray.put(value) for value in shared]  # to the object store once, not once per task
    # Enough tasks out to keep every worker busy while the driver writes, few
    # enough that results waiting for an earlier one stay a small buffer.
    limit = max(2, 2 * int(ray.cluster_resources().get("CPU", 1)))
    if progress is not None:
        progress.tasks_total = len(tasks)
    pending: dict = {}  # object ref -> (task index, attempt, arguments)
    arrived: dict[int, object] = {}  # task index -> result not yet due
    submitted = 0

    def submit(index: int, attempt: int, args: tuple) -> None:
        pending[remote.remote(function_ref, *shared_refs, *args)] = (index, attempt, args)

    try:
        for due in range(len(tasks)):
            while due not in arrived:
                while submitted < len(tasks) and len(pending) < limit:
                    task = tasks[submitted]
                    submit(submitted, 0, task.args if prepare is None else prepare(task))
                    submitted += 1
                if progress is not None:
                    progress.in_flight = len(pending)
                [done], _ = ray.wait(list(pending), num_returns=1)
                index, attempt, args = pending.pop(done)
                task = tasks[index]
                if progress is not None:
                    progress.in_flight = len(pending)
                try:
                    worker, seconds, result, error = ray.get(done)
                except ray.exceptions.RayError as exc:
                    failure = f"{task.label} (attempt {attempt + 1} of {MAX_RETRIES + 1}): " \
                              f"{type(exc).__name__}: {_first_line(exc)}"
                    if _retryable(ray, exc) and attempt < MAX_RETRIES:
                        if progress is not None:
                            progress.failures.append(failure + "; retried")
                        submit(index, attempt + 1, args)
                        continue
                    raise InputError(f"--ray: {failure}") from None
                if error is not None:
                    raise InputError(error)
                if progress is not None:
                    progress.task_done(worker, task.units, seconds)
                arrived[index] = result
            yield tasks[due], arrived.pop(due)
    finally:
        if progress is not None:
            progress.in_flight = 0
        for ref in pending:
            ray.cancel(ref, force=True)


def chunks(indices: list[int], size: int) -> list[tuple[int, int]]:
    """(start, stop) ranges of at most ``size`` consecutive items covering
    ``indices`` (sorted), none spanning a gap (an item already on disk)."""
    out: list[tuple[int, int]] = []
    for i in indices:
        if out and out[-1][1] == i and i - out[-1][0] < size:
            out[-1] = (out[-1][0], i + 1)
        else:
            out.append((i, i + 1))
    return out


def range_tasks(indices: list[int], size: int, noun: str = "frames", extra: tuple = ()) -> list[Task]:
    """A task per :func:`chunks` range, its arguments (start, stop, *extra)."""
    return [Task(f"{noun} {s}..{e - 1}", (s, e, *extra), e - s) for s, e in chunks(indices, size)]


def flatten(results: Iterable[tuple[Task, list]], progress: Progress | None = None) -> Iterator:
    """The items of each task's list result, in order (closing it cancels the
    tasks still out); ``progress``, where given, advanced by each task's units
    as it comes (for a job whose output is written at the end)."""
    with closing(iter(results)) as stream:
        for task, items in stream:
            if progress is not None:
                progress.advance(task.units)
            yield from items


# -- sequences ------------------------------------------------------------------------------

def render_chunk(scene, degrees: float, frames: int, start: int, stop: int, reference_spp: int | None = None,
                 reference_max_depth: int = 3) -> list[SequenceFrame]:
    """Frames ``start``..``stop - 1`` of the orbit (``sequence.orbit_frames``
    for that range, the code of a single-process run: no frame depends on the
    one before), each with its PNG and without its float composite."""
    from .imageio import encode_png, srgb8
    from .sequence import orbit_frames

    with closing(orbit_frames(scene, degrees, frames, worker_context(), reference_spp, reference_max_depth,
                              start, stop)) as stream:
        return [replace(frame, composite=None, png=encode_png(srgb8(frame.composite))) for frame in stream]


def cluster_frames(ray, scene, degrees: float, frames: int, indices: list[int], chunk_frames: int,
                   reference_spp: int | None = None, reference_max_depth: int = 3,
                   task: Callable = render_chunk, progress: JobProgress | None = None) -> Iterator[SequenceFrame]:
    """The orbit's frames ``indices`` (sorted) rendered by the cluster, in
    frame order. ``task`` is :func:`render_chunk` (tests pass one that kills
    its worker once)."""
    tasks = range_tasks(indices, chunk_frames, extra=(reference_spp, reference_max_depth))
    return flatten(run_tasks(ray, task, tasks, (scene, degrees, frames), progress))
