"""The finished tiles of a tiled reference, kept on disk while it renders, so that
an interrupted run can go on where it stopped (``deltafield reference --tile N
--resume``, with or without ``--ray``).

They live in ``OUT/.reference-tiles/``: ``job.json`` says which render they belong
to (scene, size, spp, depth, seed, tile size); each tile is one ``tile_<index>.npz``
written atomically. A tile's bytes depend only on the job and its index
(``reference.tiles.tile_seed``), so tiles kept from an earlier run are the ones
this run would render. The folder is removed once the outputs are written.
"""

from __future__ import annotations

import io
import json
import os
import shutil
from pathlib import Path

import numpy as np

from ..errors import InputError
from .tiles import Tile, TileRender

FOLDER = ".reference-tiles"


class TileStore:
    def __init__(self, out_dir: str | Path, job: dict):
        self.out_dir = Path(out_dir)
        self.folder = self.out_dir / FOLDER
        self.job = {key: job[key] for key in sorted(job)}
        self._made_out_dir = not self.out_dir.exists()  # removed again if nothing comes of it
        self._opened = False

    def start(self, resume: bool) -> dict[int, TileRender]:
        """The tiles kept from an earlier run of the same job (``resume``), or none
        (a fresh start: anything kept is dropped). A folder of another job is an
        InputError naming what differs."""
        manifest = self.folder / "job.json"
        if resume and manifest.is_file():
            try:
                kept_job = json.loads(manifest.read_text(encoding="utf-8"))
            except (OSError, ValueError) as exc:
                raise InputError(f"{manifest}: unreadable ({exc}); remove {self.folder} to start again") from None
            differ = [f"{key} {kept_job.get(key)!r}, not {value!r}" for key, value in self.job.items()
                      if kept_job.get(key) != value]
            if differ:
                raise InputError(f"--resume: {self.folder} holds the tiles of another render ({'; '.join(differ)}); "
                                 "run without --resume to start again")
            self._opened = True
            return self._load()
        if self.folder.exists():
            shutil.rmtree(self.folder, ignore_errors=True)
        return {}

    def _open(self) -> None:
        """The folder and its job.json, with the first tile (nothing before one is done)."""
        try:
            self.folder.mkdir(parents=True, exist_ok=True)
            self._write(self.folder / "job.json", json.dumps(self.job, indent=1).encode())
        except OSError as exc:
            raise InputError(f"{self.folder}: cannot keep the tiles there ({exc.strerror})") from None
        self._opened = True

    def _load(self) -> dict[int, TileRender]:
        kept = {}
        for path in sorted(self.folder.glob("tile_*.npz")):
            try:
                with np.load(path, allow_pickle=False) as data:
                    box = [int(v) for v in data["tile"]]
                    kept[box[0]] = TileRender(Tile(*box), data["mu"], data["rho"], data["object_mask"],
                                              data["coverage"], str(data["variant"]), {})
            except (OSError, ValueError, KeyError):
                path.unlink(missing_ok=True)  # a tile cut short: rendered again
        return kept

    def save(self, part: TileRender) -> None:
        if not self._opened:
            self._open()
        t = part.tile
        buffer = io.BytesIO()
        np.savez(buffer, tile=np.array([t.index, t.x0, t.y0, t.width, t.height]), mu=part.mu, rho=part.rho,
                 object_mask=part.object_mask, coverage=part.coverage, variant=np.array(part.variant))
        try:
            self._write(self.folder / f"tile_{t.index:06d}.npz", buffer.getvalue())
        except OSError as exc:
            raise InputError(f"{self.folder}: cannot keep tile {t.index} ({exc.strerror})") from None

    def remove(self) -> None:
        """The folder gone (and the output folder, where this run made it and left it empty)."""
        shutil.rmtree(self.folder, ignore_errors=True)
        if self._made_out_dir and self.out_dir.is_dir() and not any(self.out_dir.iterdir()):
            self.out_dir.rmdir()

    @staticmethod
    def _write(path: Path, data: bytes) -> None:
        temporary = path.with_name(path.name + ".tmp")
        temporary.write_bytes(data)
        os.replace(temporary, path)
