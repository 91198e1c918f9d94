"""Tiles of a reference image: a window each (:class:`Tile`, :func:`image_tiles`),
rendered on its own with a seed of its own (:func:`tile_seed`), and what a tile's
render holds (:class:`TileRender`). Rendered by :func:`deltafield.reference.render.iter_tiles`,
kept on disk for ``--resume`` by :mod:`.tile_store`."""

from __future__ import annotations

import hashlib
from dataclasses import dataclass, field

import numpy as np

from ..errors import InputError


@dataclass(frozen=True)
class Tile:
    """A window of the image, rendered on its own with its own seed."""

    index: int  # in row-major order over the image
    x0: int
    y0: int
    width: int
    height: int

    @property
    def crop(self) -> tuple[int, int, int, int]:
        return self.x0, self.y0, self.width, self.height


@dataclass
class TileRender:
    """mu, rho, mask and coverage of one tile (float32 / bool, (h, w[, 3]))."""

    tile: Tile
    mu: np.ndarray
    rho: np.ndarray
    object_mask: np.ndarray
    coverage: np.ndarray
    variant: str
    seconds: dict[str, float] = field(default_factory=dict)


def image_tiles(width: int, height: int, tile_px: int) -> list[Tile]:
    """Tiles of at most ``tile_px`` x ``tile_px`` pixels covering the image, row
    by row (the last column and row narrower where the size is no multiple)."""
    if isinstance(tile_px, bool) or not isinstance(tile_px, (int, np.integer)) or tile_px < 1:
        raise InputError(f"--tile: must be a positive number of pixels, got {tile_px}")
    return [Tile(i, x, y, min(tile_px, width - x), min(tile_px, height - y))
            for i, (y, x) in enumerate((y, x) for y in range(0, height, tile_px) for x in range(0, width, tile_px))]


def tile_seed(seed: int, index: int) -> int:
    """The seed of tile ``index``: a hash of (seed, index), so the tiles' random
    numbers are unrelated and do not depend on which process renders which."""
    digest = hashlib.blake2b(f"deltafield-tile:{int(seed)}:{int(index)}".encode(), digest_size=4).digest()
    return int.from_bytes(digest, "little")
