"""A light's pair of reflective shadow maps (:class:`LightMaps`, the pair the
hooks are given) and the renderer's part that holds them (:class:`ShadowMaps`):
one pair every light is drawn into in turn (the scratch pair: set-up and the
panels draw into it) and, for a method that keeps its light side, each light's
own depth maps, which share the scratch pair's colour textures (a texel's colour
is needed only while its light injects; docs/design.md §2).
"""

from __future__ import annotations

from typing import NamedTuple

from ..gpu.passes.rsm import RSMPass, RSMTargets


class LightMaps(NamedTuple):
    """One light's RSMs: of rho (the real scene and O) and of mu (the real scene alone)."""

    rho: RSMTargets
    mu: RSMTargets


class ShadowMaps:
    def __init__(self, rsm_pass: RSMPass, resolution: int, kept_lights: int = 0):
        """The scratch pair at ``resolution``, and the kept maps of the first ``kept_lights`` lights."""
        self.rsm_pass = rsm_pass
        self.scratch = LightMaps(rsm_pass.make_targets(resolution, "rho"), rsm_pass.make_targets(resolution, "mu"))
        self._kept: list[LightMaps] = []
        for index in range(kept_lights):
            self.of_light(index)

    def of_light(self, index: int) -> LightMaps:
        """Light ``index``'s own pair (the scratch pair's colour, its own depth), made when first asked for."""
        while len(self._kept) <= index:
            k = len(self._kept)
            self._kept.append(LightMaps(*(self.rsm_pass.make_targets_sharing_colour(rsm, f"{label}.light{k}")
                                          for rsm, label in zip(self.scratch, ("rho", "mu")))))
        return self._kept[index]

    def draw(self, maps: LightMaps, light, view, real: list, synthetic: list) -> None:
        """One light's RSM of rho (``real`` and ``synthetic`` meshes) and of mu (``real``) into ``maps``."""
        self.rsm_pass.run(meshes=real + synthetic, light=light, view=view, rsm=maps.rho)
        self.rsm_pass.run(meshes=real, light=light, view=view, rsm=maps.mu)

    def release(self) -> None:
        for rsm in (*self.scratch, *(rsm for pair in self._kept for rsm in pair)):
            rsm.release()
        self._kept = []
