"""Path-traced mu, rho and object mask of a Scene, whole or tile by tile.

mu (real objects only) and rho (real + synthetic) are rendered with the same sampler
seed and pass layout (common random numbers, SCHEMA.md), so ``rho - mu`` is exactly 0
where no light path touches a synthetic object and the delta carries little noise.
The images and their differential composite are :mod:`.images`, the tiles :mod:`.tiles`.
"""

from __future__ import annotations

import glob
import os
import re
import sys
import time
from pathlib import Path
from typing import Iterable, Iterator

import numpy as np

from ..errors import InputError
from ..scene.model import Scene
# Re-exported: imported from here (commands/reference_cmd.py, the tests).
from .images import REFERENCE_FILES, ReferenceRender, differential_composite, reference_files  # noqa: F401
from .mitsuba_scene import DEFAULT_MAX_DEPTH, is_synthetic_shape_id, mitsuba_scene_dict, sensor_dict
from .tiles import Tile, TileRender, image_tiles, tile_seed

PREFERRED_VARIANT = "llvm_ad_rgb"
FALLBACK_VARIANT = "scalar_rgb"
# Dr.Jit's LLVM backend aborts the process (an LLVM fatal error, not an exception)
# with the LLVM 14/15 of Debian 12; 17 and newer work.
MIN_LLVM_MAJOR = 17
# Overrides the variant choice, e.g. to test the scalar fallback.
VARIANT_ENV = "DELTAFIELD_MITSUBA_VARIANT"

# Samples in flight per pass of the vectorised (LLVM) renderer: each lane holds a
# path's state. With 2^22 lanes a whole reference run peaks near 200 MB (measured).
_MAX_LANES_PER_PASS = 1 << 22

# SCHEMA.md: a pixel is an object pixel when any ray of a 4x4 sub-pixel grid
# has a synthetic object as its first hit.
MASK_SUBPIXEL_GRID = 4

_MITSUBA_MISSING = "mitsuba is not installed: pip install 'deltafield[reference]'"

_LLVM_DIRS = (
    "/usr/lib/x86_64-linux-gnu",
    "/usr/lib/aarch64-linux-gnu",
    "/usr/lib64",
    "/usr/lib",
    "/usr/local/lib",
    "/usr/lib/llvm-*/lib",
)
_LLVM_NAME = re.compile(r"^libLLVM(?:-(\d+)[.\d]*\.so[.\d]*|\.so\.(\d+)[.\d]*)$")

_chosen_variant: str | None = None


def find_libllvm(min_major: int = MIN_LLVM_MAJOR) -> Path | None:
    """The newest libLLVM shared library of at least ``min_major`` in the usual places."""
    best: tuple[int, Path] | None = None
    for pattern in _LLVM_DIRS:
        for folder in glob.glob(pattern):
            for candidate in Path(folder).glob("libLLVM*.so*"):
                m = _LLVM_NAME.match(candidate.name)
                if not m or not candidate.exists():
                    continue
                major = int(m.group(1) or m.group(2))
                if major >= min_major and (best is None or major > best[0]):
                    best = (major, candidate)
    return None if best is None else best[1]


def configure_llvm_library() -> str | None:
    """Point Dr.Jit at a libLLVM >= 17 unless ``DRJIT_LIBLLVM_PATH`` is set already.

    Dr.Jit reads the variable when it is imported, so this must run before the first
    ``import drjit`` / ``import mitsuba`` of the process (:func:`select_variant` does).
    Returns why the LLVM variant cannot be used, or None.
    """
    if os.environ.get("DRJIT_LIBLLVM_PATH"):
        return None  # the user's choice
    lib = find_libllvm()
    if lib is None:
        return f"no libLLVM >= {MIN_LLVM_MAJOR} found (Debian 12: apt-get install libllvm19)"
    # Left alone, Dr.Jit may pick an older libLLVM that aborts the process.
    os.environ["DRJIT_LIBLLVM_PATH"] = str(lib)
    return None


def select_variant(verbose: bool = True) -> str:
    """Set and return the Mitsuba variant: ``llvm_ad_rgb`` where a usable libLLVM
    exists, else ``scalar_rgb`` (with a notice on stderr). Chosen once per process."""
    global _chosen_variant
    reason = configure_llvm_library() if _chosen_variant is None else None
    try:
        import mitsuba as mi
    except ImportError:
        raise InputError(_MITSUBA_MISSING) from None
    if _chosen_variant is not None:
        mi.set_variant(_chosen_variant)
        return _chosen_variant

    forced = os.environ.get(VARIANT_ENV)
    if forced:
        try:
            mi.set_variant(forced)
        except (ImportError, AttributeError, ValueError) as exc:
            raise InputError(f"{VARIANT_ENV}={forced}: Mitsuba variant unavailable ({exc})") from None
        _chosen_variant = forced
        return forced

    if reason is None:
        try:
            mi.set_variant(PREFERRED_VARIANT)
            _chosen_variant = PREFERRED_VARIANT
            return _chosen_variant
        except (ImportError, AttributeError) as exc:
            reason = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
    if verbose:
        print(
            f"deltafield: notice: Mitsuba variant {PREFERRED_VARIANT} unavailable ({reason}); "
            f"using {FALLBACK_VARIANT} (much slower)",
            file=sys.stderr,
        )
    mi.set_variant(FALLBACK_VARIANT)
    _chosen_variant = FALLBACK_VARIANT
    return _chosen_variant


def _check_render_args(scene: Scene, spp: int, max_depth: int) -> None:
    if not isinstance(spp, (int, np.integer)) or spp <= 0:
        raise InputError(f"--spp must be a positive number of samples per pixel, got {spp}")
    if max_depth == 0 or max_depth < -1:
        raise InputError(f"--max-depth must be -1 (unlimited) or >= 1, got {max_depth}")
    if scene.camera.width <= 0 or scene.camera.height <= 0:
        raise InputError(f"{scene.source}: camera size must be positive")


def _pass_sizes(spp: int, pixels: int, vectorised: bool) -> list[int]:
    """Split spp into passes that keep the number of lanes in flight bounded."""
    if not vectorised:
        return [spp]  # the scalar renderer works block by block already
    per_pass = max(1, min(spp, _MAX_LANES_PER_PASS // max(pixels, 1)))
    sizes = [per_pass] * (spp // per_pass)
    if spp % per_pass:
        sizes.append(spp % per_pass)
    return sizes


def _pass_seed(seed: int, index: int) -> int:
    # Each pass needs its own stream; mu and rho take the same seed for the same
    # pass, which is what makes their random numbers common.
    return (int(seed) * 1_000_003 + index) % (1 << 32)


def render_radiance(
    scene: Scene, include_synthetic: bool, spp: int, max_depth: int = DEFAULT_MAX_DEPTH, seed: int = 0
) -> np.ndarray:
    """Path-traced linear radiance (H, W, 3) float32 of mu (``include_synthetic=False``)
    or rho (``True``)."""
    _check_render_args(scene, spp, max_depth)
    select_variant()
    import mitsuba as mi

    mscene = mi.load_dict(mitsuba_scene_dict(scene, include_synthetic, max_depth=max_depth))
    return _render_passes(mscene, scene, spp, seed)


def _render_passes(mscene, scene: Scene, spp: int, seed: int, tile: "Tile | None" = None) -> np.ndarray:
    """The image (``tile``: that window of it, through a sensor cropped to it)."""
    import mitsuba as mi

    cam = scene.camera
    width, height = (cam.width, cam.height) if tile is None else (tile.width, tile.height)
    sensor = None if tile is None else mi.load_dict(sensor_dict(cam, tile.crop))
    sizes = _pass_sizes(spp, width * height, vectorised=not mi.variant().startswith("scalar"))
    total = np.zeros((height, width, 3), dtype=np.float64)
    for index, n in enumerate(sizes):
        img = mi.render(mscene, spp=n, seed=_pass_seed(seed, index), sensor=sensor if sensor is not None else 0)
        total += np.asarray(img, dtype=np.float64)[:, :, :3] * (n / spp)
    return total.astype(np.float32)


def object_mask(scene: Scene, mitsuba_rho=None, tile: "Tile | None" = None) -> tuple[np.ndarray, np.ndarray]:
    """(mask bool (H, W), coverage float32 (H, W)) of the synthetic objects
    (``tile``: of its pixels only, the same values as there in the whole).

    Casts a 4x4 grid of rays through each pixel with the scene's own sensor and
    records whether the first hit is a synthetic shape (SCHEMA.md).
    """
    variant = select_variant()
    import mitsuba as mi

    if mitsuba_rho is None:
        mitsuba_rho = mi.load_dict(mitsuba_scene_dict(scene, include_synthetic=True))
    cam = scene.camera
    width, height, g = cam.width, cam.height, MASK_SUBPIXEL_GRID
    x0, y0, tile_w, tile_h = (0, 0, width, height) if tile is None else tile.crop
    columns = np.arange(x0, x0 + tile_w)
    synthetic = [s for s in mitsuba_rho.shapes() if is_synthetic_shape_id(s.id())]
    if not synthetic:
        zeros = np.zeros((tile_h, tile_w), dtype=np.float32)
        return zeros.astype(bool), zeros

    sensor = mitsuba_rho.sensors()[0]
    ids = {s.id() for s in synthetic}
    vectorised = not variant.startswith("scalar")
    # Rows per batch, so that the rays in flight stay bounded on large images.
    rows_per_batch = max(1, _MAX_LANES_PER_PASS // (tile_w * g * g)) if vectorised else tile_h
    hits = np.zeros((tile_h, tile_w, g * g), dtype=bool)
    for row0 in range(0, tile_h, rows_per_batch):
        rows = np.arange(row0, min(row0 + rows_per_batch, tile_h))
        fx, fy = _subpixel_film_positions(rows + y0, columns, width, height, g)
        if vectorised:
            import drjit as dr

            position = mi.Point2f(mi.Float(fx.astype(np.float32)), mi.Float(fy.astype(np.float32)))
            ray, _ = sensor.sample_ray(mi.Float(0.0), mi.Float(0.5), position, mi.Point2f(0.5, 0.5))
            si = mitsuba_rho.ray_intersect(ray)
            hit = mi.Bool(False)
            for shape in synthetic:
                hit |= si.shape == mi.ShapePtr(shape)
            hit &= si.is_valid()
            dr.eval(hit)
            batch = np.asarray(hit, dtype=bool)
        else:
            centre = mi.ScalarPoint2f(0.5, 0.5)
            batch = np.zeros(fx.size, dtype=bool)
            for k in range(fx.size):
                ray, _ = sensor.sample_ray(0.0, 0.5, mi.ScalarPoint2f(float(fx[k]), float(fy[k])), centre)
                si = mitsuba_rho.ray_intersect(ray)
                batch[k] = bool(si.is_valid()) and si.shape.id() in ids
        hits[rows] = batch.reshape(len(rows), tile_w, g * g)
    coverage = hits.mean(axis=2).astype(np.float32)
    return coverage > 0.0, coverage


def _subpixel_film_positions(rows: np.ndarray, columns: np.ndarray, width: int, height: int, g: int):
    """Film fractions (x, y) of a g x g grid of cell centres in each pixel of ``rows``
    x ``columns`` (of a ``width`` x ``height`` film), ordered (row, column, sub-row,
    sub-column)."""
    offsets = (np.arange(g) + 0.5) / g
    y = (rows[:, None, None, None] + offsets[None, None, :, None]) / height
    x = (columns[None, :, None, None] + offsets[None, None, None, :]) / width
    shape = (len(rows), len(columns), g, g)
    return np.broadcast_to(x, shape).ravel(), np.broadcast_to(y, shape).ravel()



def render_tiles(scene: Scene, tiles: list[Tile], spp: int, max_depth: int = DEFAULT_MAX_DEPTH,
                 seed: int = 0) -> list[TileRender]:
    """mu, rho (each tile's mu and rho with the tile's seed: common random
    numbers) and the mask of each of ``tiles``: the same bytes in any process
    and with any grouping of the tiles (a ``--ray`` task's)."""
    return list(iter_tiles(scene, tiles, spp, max_depth, seed))


def iter_tiles(scene: Scene, tiles: list[Tile], spp: int, max_depth: int = DEFAULT_MAX_DEPTH,
               seed: int = 0) -> Iterator[TileRender]:
    """:func:`render_tiles`, each tile as soon as it is done (the scenes built once)."""
    _check_render_args(scene, spp, max_depth)
    variant = select_variant()
    import mitsuba as mi

    t0 = time.perf_counter()
    mitsuba_mu = mi.load_dict(mitsuba_scene_dict(scene, include_synthetic=False, max_depth=max_depth))
    mitsuba_rho = mi.load_dict(mitsuba_scene_dict(scene, include_synthetic=True, max_depth=max_depth))
    build_s = time.perf_counter() - t0
    for tile in tiles:
        seconds = {"build_scenes": build_s}
        build_s = 0.0  # counted with the first tile
        t0 = time.perf_counter()
        mu = _render_passes(mitsuba_mu, scene, spp, tile_seed(seed, tile.index), tile)
        seconds["render_mu"] = time.perf_counter() - t0
        t0 = time.perf_counter()
        rho = _render_passes(mitsuba_rho, scene, spp, tile_seed(seed, tile.index), tile)
        seconds["render_rho"] = time.perf_counter() - t0
        t0 = time.perf_counter()
        mask, coverage = object_mask(scene, mitsuba_rho, tile)
        seconds["object_mask"] = time.perf_counter() - t0
        yield TileRender(tile, mu, rho, mask, coverage, variant, seconds)


def render_reference(
    scene: Scene, spp: int, max_depth: int = DEFAULT_MAX_DEPTH, seed: int = 0, tile_px: int | None = None,
    tile_renders: Iterable[TileRender] | None = None,
) -> ReferenceRender:
    """mu, rho (same seed: common random numbers) and the object mask of ``scene``.

    ``tile_px`` None: the whole image at once (what the evaluation's cached
    references are). Else the image in tiles of ``tile_px`` pixels
    (:func:`image_tiles`), each with its own seed (:func:`tile_seed`): other
    random numbers than the whole image's, the same statistics; rendered here,
    or taken from ``tile_renders`` (the same tiles, in order: a cluster's),
    the same bytes either way."""
    if tile_px is not None:
        return _assemble_tiles(scene, spp, max_depth, seed, tile_px, tile_renders)
    _check_render_args(scene, spp, max_depth)
    variant = select_variant()
    import mitsuba as mi

    seconds: dict[str, float] = {}
    t0 = time.perf_counter()
    mitsuba_mu = mi.load_dict(mitsuba_scene_dict(scene, include_synthetic=False, max_depth=max_depth))
    mitsuba_rho = mi.load_dict(mitsuba_scene_dict(scene, include_synthetic=True, max_depth=max_depth))
    seconds["build_scenes"] = time.perf_counter() - t0

    t0 = time.perf_counter()
    mu = _render_passes(mitsuba_mu, scene, spp, seed)
    seconds["render_mu"] = time.perf_counter() - t0
    t0 = time.perf_counter()
    rho = _render_passes(mitsuba_rho, scene, spp, seed)
    seconds["render_rho"] = time.perf_counter() - t0
    t0 = time.perf_counter()
    mask, coverage = object_mask(scene, mitsuba_rho)
    seconds["object_mask"] = time.perf_counter() - t0
    return ReferenceRender(
        mu=mu,
        rho=rho,
        object_mask=mask,
        coverage=coverage,
        variant=variant,
        spp=int(spp),
        max_depth=int(max_depth),
        seed=int(seed),
        seconds=seconds,
    )


def _assemble_tiles(scene: Scene, spp: int, max_depth: int, seed: int, tile_px: int,
                    tile_renders: Iterable[TileRender] | None) -> ReferenceRender:
    _check_render_args(scene, spp, max_depth)
    cam = scene.camera
    tiles = image_tiles(cam.width, cam.height, tile_px)
    if tile_renders is None:
        tile_renders = render_tiles(scene, tiles, spp, max_depth, seed)
    mu = np.zeros((cam.height, cam.width, 3), np.float32)
    rho = np.zeros_like(mu)
    mask = np.zeros((cam.height, cam.width), bool)
    coverage = np.zeros((cam.height, cam.width), np.float32)
    seconds: dict[str, float] = {}
    count, variant = 0, ""
    for tile, part in zip(tiles, tile_renders):
        if part.tile != tile:
            raise ValueError(f"tile {part.tile} where {tile} was due")
        window = np.s_[tile.y0:tile.y0 + tile.height, tile.x0:tile.x0 + tile.width]
        mu[window], rho[window], mask[window], coverage[window] = part.mu, part.rho, part.object_mask, part.coverage
        for key, value in part.seconds.items():
            seconds[key] = seconds.get(key, 0.0) + value
        count, variant = count + 1, part.variant
    if count != len(tiles):
        raise ValueError(f"{count} tiles rendered of {len(tiles)}")
    return ReferenceRender(mu=mu, rho=rho, object_mask=mask, coverage=coverage, variant=variant,
                           spp=int(spp), max_depth=int(max_depth), seed=int(seed), seconds=seconds)
