"""The cluster options of the batch commands (``sequence``, ``reference``,
``video``, ``scripts/evaluate.py``): ``--ray [ADDRESS]``, ``--ray-workers``,
``--ray-chunk``, ``--resume``, checked before anything is written, each bad
one a one-line error (docs/cluster.md). The cluster work they lead to
(connecting, the scheduler) is :mod:`deltafield.cluster`.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from ..cluster import connect, host_port, import_ray
from ..errors import InputError

LOCAL_RAY = ""  # --ray without an address
EXTRA = "cluster (Ray, pip install 'deltafield[cluster]')"
_PNG_END = b"IEND\xaeB`\x82"  # the last 8 bytes of every whole PNG


def add_ray_arguments(parser: argparse.ArgumentParser, chunk_unit: str | None, default_chunk: int = 1,
                      resume_help: str | None = None) -> None:
    """``--ray [ADDRESS]``, ``--ray-workers N``, ``--ray-chunk`` (of ``chunk_unit``;
    none where it is None) and, where ``resume_help`` is given, ``--resume``."""
    group = parser.add_argument_group(EXTRA)
    group.add_argument("--ray", metavar="ADDRESS", nargs="?", const=LOCAL_RAY,
                       help="run on Ray: a local instance without ADDRESS, else the cluster at ADDRESS "
                            "(auto, ray://host:port); put it after the positional arguments, or write --ray=ADDRESS")
    group.add_argument("--ray-workers", metavar="N", type=int,
                       help="workers of the local Ray instance (default: one per core)")
    if chunk_unit is not None:
        group.add_argument("--ray-chunk", metavar=chunk_unit.upper(), type=int, default=default_chunk,
                           help=f"{chunk_unit} per task (default {default_chunk})")
    if resume_help is not None:
        group.add_argument("--resume", action="store_true", help=resume_help)
    parser.set_defaults(ray_default_chunk=default_chunk, ray_chunk_unit=chunk_unit)


def check_ray_arguments(args: argparse.Namespace) -> bool:
    """Whether ``--ray`` was given; the cluster options checked (one-line
    errors), and Ray's presence when it was, before anything is written."""
    if args.ray is None:
        for given, option in ((getattr(args, "resume", False), "--resume"),
                              (args.ray_workers is not None, "--ray-workers"),
                              (getattr(args, "ray_chunk", None) not in (None, args.ray_default_chunk),
                               "--ray-chunk")):
            if given:
                raise InputError(f"{option}: only with --ray")
        return False
    if getattr(args, "ray_chunk", 1) < 1:
        raise InputError(f"--ray-chunk: must be at least 1 {args.ray_chunk_unit.rstrip('s')}, got {args.ray_chunk}")
    if args.ray_workers is not None and (args.ray_workers < 1 or args.ray != LOCAL_RAY):
        raise InputError(f"--ray-workers: a positive count, for a local instance only (--ray without an "
                         f"address), got {args.ray_workers}" + (f" with --ray {args.ray}" if args.ray else ""))
    if args.ray not in (LOCAL_RAY, "auto"):
        host_port(args.ray)
    import_ray()  # not installed: one line, before anything is looked at or written
    return True


def connect_args(args: argparse.Namespace):
    """:func:`deltafield.cluster.connect` for the parsed ``--ray`` / ``--ray-workers``."""
    return connect(args.ray or None, args.ray_workers)


def complete_png(path: Path) -> bool:
    """A PNG written whole (renames make a partial one impossible, but a file
    of that name from elsewhere may be anything): PNG start and end (--resume)."""
    try:
        with open(path, "rb") as f:
            head = f.read(8)
            f.seek(0, 2)
            if f.tell() < 16:
                return False
            f.seek(-8, 2)
            return head == b"\x89PNG\r\n\x1a\n" and f.read(8) == _PNG_END
    except OSError:
        return False
