"""O's coverage of the camera's pixels (:class:`ObjectCoverage`), the part that
antialiases O's edges: its target (``gpu/passes/coverage.py``), drawn each frame
within the screen box O can cover, which follows the camera; the composite
blends O over the delta-lit photo by it, and the panels' ``coverage`` (hence
``mask.png`` and ``layers.exr``'s alpha) read it back (docs/design.md §4).
"""

from __future__ import annotations

import numpy as np

from ..gpu.passes.coverage import CoveragePass, CoverageTarget, screen_box


class ObjectCoverage:
    @staticmethod
    def wanted(settings, synthetic) -> bool:
        """One sample a pixel is the plain centre test, and without O there is nothing to cover."""
        return settings.coverage_samples > 1 and bool(synthetic)

    def __init__(self, ctx, size: tuple[int, int], samples: int, object_points_world: np.ndarray):
        self.coverage_pass = CoveragePass.shared(ctx)
        self.target: CoverageTarget = self.coverage_pass.make_target(size, samples)
        self.size, self.object_points_world = size, object_points_world
        self.region: tuple[int, int, int, int] | None = None

    def place(self, clip_from_world: np.ndarray) -> None:
        """The pixels O can cover, seen through a new view-projection."""
        points = self.object_points_world
        self.region = screen_box(clip_from_world, points.min(axis=0), points.max(axis=0), self.size)

    def draw(self, meshes, clip_from_world: np.ndarray) -> None:
        self.coverage_pass.run(meshes=meshes, clip_from_world=clip_from_world, region=self.region, target=self.target)

    def read(self) -> np.ndarray:
        """(H, W) float32: O's share of each pixel of the G-buffer's grid."""
        return self.target.read()

    def release(self) -> None:
        self.target.release()
