"""Light-orbit sequences on a Ray cluster (``deltafield sequence ... --ray``).

Ray is an optional extra (``pip install 'deltafield[cluster]'``); nothing here
imports it before :func:`import_ray`, so the rest of deltafield runs without.

The work is split into tasks of consecutive frames (:func:`chunks`). A task
(:func:`render_chunk`) renders its frames with :func:`sequence.orbit_frames`
for that frame range, the very code path of a single-process run, on its
worker process's own GL context (made once per worker, EGL: a GPU where the
worker has one, llvmpipe otherwise), and returns them with the composite
already PNG-encoded (the encoding runs in parallel too, and PNG bytes are
smaller to send than float32 images). No frame depends on the one before
(every frame is rendered from scratch), so a chunk's frames are the same
bytes as the same frames of a whole run.

The driver (:func:`cluster_frames`) keeps a bounded number of tasks in flight,
takes results in the order they complete, buffers chunks that arrive early and
yields frames strictly in frame order: the caller writes each file and feeds
the running flicker statistics (``FlickerStats``, which need consecutive
frames) exactly as in a single-process run, so the output folder is the same.

Faults: a worker process that dies mid-task (crash, killed, node lost) makes
Ray run the task again (``max_retries``); its frames are delivered once, since
the driver keeps only the first result of each chunk and writes nothing until
a chunk's turn comes. A task's own error (bad input found in a frame, no GL
context on a worker) is not retried: it comes back as a message and stops the
run with one line.
"""

from __future__ import annotations

import logging
import socket
import warnings
from contextlib import closing, contextmanager
from dataclasses import replace
from typing import Callable, Iterator

from .errors import GPUError, InputError
from .imageio import encode_png, srgb8
from .sequence import SequenceFrame, orbit_frames

RAY_MISSING = "--ray: Ray is not installed; pip install 'deltafield[cluster]'"
MAX_RETRIES = 3  # a task whose worker died is run again up to this many times

_worker_ctx = None  # this worker process's GL context, made by its first task


def import_ray():
    """The ``ray`` module, or the one-line error naming the extra to install."""
    try:
        import ray
    except ImportError:
        raise InputError(RAY_MISSING) from None
    return ray


def _worker_context():
    from .gpu.context import activate, create_context

    global _worker_ctx
    if _worker_ctx is None:
        _worker_ctx = create_context()
    activate(_worker_ctx)  # the renderer of an earlier task may have left another current
    return _worker_ctx


def render_chunk(scene, degrees: float, frames: int, start: int, stop: int, reference_spp: int | None = None,
                 reference_max_depth: int = 3) -> list[SequenceFrame] | str:
    """Frames ``start``..``stop - 1`` of the orbit, each with its PNG and
    without its float composite; or the message of a user's error (a string,
    so that Ray does not wrap it in a traceback)."""
    try:
        with closing(orbit_frames(scene, degrees, frames, _worker_context(), reference_spp, reference_max_depth,
                                  start, stop)) as stream:
            return [replace(frame, composite=None, png=encode_png(srgb8(frame.composite))) for frame in stream]
    except InputError as exc:
        return str(exc)
    except GPUError as exc:
        return f"worker on {socket.gethostname()}: {exc}"


def chunks(indices: list[int], size: int) -> list[tuple[int, int]]:
    """(start, stop) ranges of at most ``size`` consecutive frames covering
    ``indices`` (sorted), none spanning a gap (a frame already on disk)."""
    out: list[tuple[int, int]] = []
    for i in indices:
        if out and out[-1][1] == i and i - out[-1][0] < size:
            out[-1] = (out[-1][0], i + 1)
        else:
            out.append((i, i + 1))
    return out


@contextmanager
def connect(address: str | None, num_cpus: int | None = None):
    """Ray, started (``address`` None: a local instance of ``num_cpus``
    workers, all cores by default, shut down on leaving) or joined (``auto``,
    ``ray://host:port``, ``host:port``: disconnected on leaving). An instance
    the caller started already (``ray.is_initialized()``) is used as it is
    and left running."""
    ray = import_ray()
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
            text = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
            raise InputError(f"--ray: {where} ({text})") from None
    for warning in caught:  # joined: the warnings are the user's to see
        warnings.warn_explicit(warning.message, warning.category, warning.filename, warning.lineno)
    try:
        yield ray
    finally:
        ray.shutdown()


def cluster_frames(ray, scene, degrees: float, frames: int, indices: list[int], chunk_frames: int,
                   reference_spp: int | None = None, reference_max_depth: int = 3,
                   task: Callable = render_chunk) -> Iterator[SequenceFrame]:
    """The frames ``indices`` (sorted) rendered by the cluster, yielded in
    frame order. ``task`` is :func:`render_chunk` (tests pass one that
    kills its worker once). Closed early, the tasks still out are cancelled."""
    remote = ray.remote(num_cpus=1, max_retries=MAX_RETRIES)(task)
    scene_ref = ray.put(scene)  # sent to the object store once, not once per task
    todo = chunks(indices, chunk_frames)
    # Enough tasks out to keep every worker busy while the driver writes, few
    # enough that chunks waiting for an earlier one stay a small buffer.
    in_flight = max(2, 2 * int(ray.cluster_resources().get("CPU", 1)))
    pending: dict = {}  # object ref -> (start, stop)
    arrived: dict[int, list[SequenceFrame]] = {}  # start -> frames of a chunk not yet due
    submitted = 0
    try:
        for start, stop in todo:  # the chunks in frame order: wait for each in turn
            while start not in arrived:
                while submitted < len(todo) and len(pending) < in_flight:
                    s, e = todo[submitted]
                    pending[remote.remote(scene_ref, degrees, frames, s, e, reference_spp,
                                          reference_max_depth)] = (s, e)
                    submitted += 1
                [done], _ = ray.wait(list(pending), num_returns=1)
                s, e = pending.pop(done)
                try:
                    result = ray.get(done)
                except ray.exceptions.RayError as exc:
                    text = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
                    raise InputError(f"--ray: frames {s}..{e - 1} failed after {MAX_RETRIES} retries "
                                     f"({type(exc).__name__}: {text})") from None
                if isinstance(result, str):
                    raise InputError(result)
                arrived[s] = result
            yield from arrived.pop(start)
    finally:
        for ref in pending:
            ray.cancel(ref, force=True)
