"""The volume's placement in the world and its GPU storage."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..scene.model import Scene


@dataclass(frozen=True)
class LPVGrid:
    origin_world: np.ndarray  # min corner, a whole multiple of cell_size_m
    cell_size_m: float
    resolution: int

    @property
    def max_world(self) -> np.ndarray:
        return self.origin_world + self.cell_size_m * self.resolution

    def cell_centres_world(self) -> np.ndarray:
        """(z, y, x, 3) centres, in the order a 3D texture reads back."""
        idx = np.arange(self.resolution) + 0.5
        z, y, x = np.meshgrid(idx, idx, idx, indexing="ij")
        return self.origin_world + self.cell_size_m * np.stack([x, y, z], axis=-1)

    def set_uniforms(self, prog) -> None:
        for name, value in (("u_volume_origin_world", tuple(float(c) for c in self.origin_world)),
                            ("u_cell_size_m", float(self.cell_size_m)),
                            ("u_lpv_resolution", int(self.resolution))):
            if name in prog:
                prog[name].value = value


def scene_bounds(scene: Scene, include_synthetic: bool = True) -> tuple[np.ndarray, np.ndarray]:
    meshes = scene.real + (scene.synthetic if include_synthetic else [])
    los, his = zip(*(m.bounds_world() for m in meshes))
    return np.min(los, axis=0), np.max(his, axis=0)


def grid_for(scene: Scene) -> LPVGrid:
    """Cubic grid covering the scene's volume bounds, snapped to whole cells.

    Default bounds: a cube ``volume_scale`` times O's largest extent, centred on
    O, which covers the bounce light around O (it falls off with distance) and
    the shadow of a light higher than about 30 degrees. The cell size depends
    only on O's size, and the origin is a whole number of cells, so moving O
    moves the grid by whole cells and the field does not swim.
    """
    res = scene.settings.lpv_resolution
    if scene.volume is not None:
        lo = np.asarray(scene.volume.min_world, dtype=np.float64)
        hi = np.asarray(scene.volume.max_world, dtype=np.float64)
        edge = float(np.max(hi - lo))
        centre = 0.5 * (lo + hi)
    else:
        if scene.synthetic:
            los, his = zip(*(m.bounds_world() for m in scene.synthetic))
        else:
            los, his = zip(*(m.bounds_world() for m in scene.real))
        lo, hi = np.min(los, axis=0), np.max(his, axis=0)
        extent = float(np.max(hi - lo))
        if extent <= 0.0:  # a point: no size of its own, a thousandth of the scene's
            scene_lo, scene_hi = scene_bounds(scene)
            extent = max(float(np.max(scene_hi - scene_lo)) * 1e-3, np.finfo(np.float32).tiny)
        edge = extent * scene.settings.volume_scale
        centre = 0.5 * (lo + hi)
    cell = edge / res
    # A millionth of a cell keeps round numbers (a corner exactly on a cell
    # boundary) from snapping either way with the rounding of a scale.
    origin = np.floor((centre - 0.5 * edge) / cell + 1e-6) * cell
    return LPVGrid(origin, cell, res)


def atlas_layout(resolution: int) -> tuple[tuple[int, int], tuple[int, int]]:
    """Tiles (x, y) and atlas size in pixels for the z slices of a volume."""
    tiles_x = math.ceil(math.sqrt(resolution))
    tiles_y = math.ceil(resolution / tiles_x)
    return (tiles_x, tiles_y), (tiles_x * resolution, tiles_y * resolution)


@dataclass
class Atlas:
    """The volume's z slices tiled in 2D, six rgba32f textures: the whole
    injected field (r, g, b) and its indirect part (r, g, b). Injection splats
    into it by blending (a rasteriser sums in a fixed order; compute atomics
    on floats would not)."""

    textures: list  # all_r, all_g, all_b, ind_r, ind_g, ind_b
    fbo: object
    tiles: tuple[int, int]
    size: tuple[int, int]

    @staticmethod
    def make(ctx, resolution: int, label: str) -> "Atlas":
        import moderngl

        tiles, size = atlas_layout(resolution)
        texs = [ctx.texture(size, 4, dtype="f4") for _ in range(6)]
        for name, tex in zip(("all_r", "all_g", "all_b", "ind_r", "ind_g", "ind_b"), texs):
            tex.filter = (moderngl.NEAREST, moderngl.NEAREST)
            tex.label = f"{label}.{name}"
        return Atlas(texs, ctx.framebuffer(color_attachments=texs), tiles, size)

    @property
    def everything(self):
        return self.textures[0:3]

    @property
    def indirect(self):
        return self.textures[3:6]

    def clear(self) -> None:
        self.fbo.clear(0.0, 0.0, 0.0, 0.0)

    def release(self) -> None:
        self.fbo.release()
        for t in self.textures:
            t.release()


class SHVolumes:
    """``count`` SH fields on the GPU, RGB x 4 coefficients per cell, propagated
    together: shader-storage buffers (cell-major: [z][y][x][volume][rgb] vec4)
    for the injected field and a ping-pong pair of accumulations, and, once
    published, three rgba32f 3D textures per field for trilinear lookups.

    The accumulation of N steps, A_N = V + P V + ... + P^N V, is iterated as
    A_{k+1} = V + P A_k from A_0 = V: the same sum, one write a cell a step.
    """

    def __init__(self, ctx, resolution: int, count: int, label: str, outputs: int | None = None,
                 mipmapped: bool = False):
        """``outputs``: texture triples to publish into (default one per field; more
        when a field is published twice, see PublishPass); ``mipmapped``: the
        textures carry a mip chain (DownsamplePass fills it; cone tracing)."""
        import moderngl

        from .passes.downsample import mip_texture

        self.resolution = resolution
        self.count = count
        nbytes = resolution ** 3 * count * 3 * 16
        self.injected = ctx.buffer(reserve=nbytes)
        self.accum = ctx.buffer(reserve=nbytes)
        self.next = ctx.buffer(reserve=nbytes)
        for buf, kind in ((self.injected, "injected"), (self.accum, "accum"), (self.next, "next")):
            buf.label = f"{label}.{kind}"
        self.textures = []
        for v in range(outputs or count):
            if mipmapped:
                triple = [mip_texture(ctx, resolution, 4, f"{label}[{v}].{ch}") for ch in "rgb"]
            else:
                triple = [ctx.texture3d((resolution,) * 3, 4, dtype="f4") for _ in range(3)]
                for ch, tex in zip("rgb", triple):
                    tex.filter = (moderngl.LINEAR, moderngl.LINEAR)
                    tex.repeat_x = tex.repeat_y = tex.repeat_z = False
                    tex.label = f"{label}[{v}].{ch}"
            self.textures.append(triple)

    def swap(self) -> None:
        self.accum, self.next = self.next, self.accum

    def _read(self, buf, index: int) -> np.ndarray:
        n = self.resolution
        data = np.frombuffer(buf.read(), dtype=np.float32).reshape(n, n, n, self.count, 3, 4)
        return data[:, :, :, index].copy()

    def read_accum(self, index: int = 0) -> np.ndarray:
        """Accumulated field ``index`` as (z, y, x, rgb, 4) float32."""
        return self._read(self.accum, index)

    def read_injected(self, index: int = 0) -> np.ndarray:
        return self._read(self.injected, index)

    def read_published(self, index: int = 0) -> np.ndarray:
        """The published 3D textures of field ``index`` as (z, y, x, rgb, 4)."""
        n = self.resolution
        return np.stack([np.frombuffer(t.read(), dtype=np.float32).reshape(n, n, n, 4)
                         for t in self.textures[index]], axis=3)

    def upload(self, fields: list[np.ndarray]) -> None:
        """Set the injected field and the accumulation to the given (z, y, x, rgb, 4) fields (tests)."""
        data = np.ascontiguousarray(np.stack(fields, axis=3), dtype=np.float32).tobytes()
        self.injected.write(data)
        self.accum.write(data)

    def release(self) -> None:
        for obj in (self.injected, self.next, self.accum):
            obj.release()
        for triple in self.textures:
            for tex in triple:
                tex.release()


def boxes_overlap(a, b) -> bool:
    """Whether the boxes ``a`` and ``b``, each (lo, hi) world corners, share a point."""
    return bool(np.all(a[0] <= b[1]) and np.all(b[0] <= a[1]))
