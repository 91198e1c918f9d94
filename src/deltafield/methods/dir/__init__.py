"""``dir``: Differential Instant Radiosity (Knecht et al. 2010), the baseline
the DLPV paper argues against: ``dr``'s shadows plus VPLs sampled from the
RSMs on the CPU and gathered per pixel, without visibility or (``visibility =
"object"``) with O's visibility; its settings and spec (the renderer:
``renderer.py``; docs/evaluation.md measures it, converged and not).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

from ...scene.settings import MethodSettings, setting
from ..registry import MethodSpec, register, renderer_attribute

# The most VPLs a set holds (gpu/passes/dir_gather.py sizes its buffer by it).
MAX_VPLS = 4096


@dataclass(frozen=True)
class DIRSettings(MethodSettings):
    vpls: int = setting(256, "VPLs per set (delta and object)", ge=1, le=MAX_VPLS, flat="dir_vpls")
    visibility: Literal["none", "object"] = setting(
        "none", "VPL visibility: `none` lets every VPL light its whole hemisphere; `object` weights each VPL's "
        "light by its transmittance through O (a march through O's opacity volume on the volume's grid) and adds "
        "a third set of `dir_vpls` VPLs, the real bounce O blocks", flat="dir_visibility")


def preview(settings, common) -> dict:
    """A quarter of the VPLs."""
    return {"dir_vpls": max(1, settings.method_settings.vpls // 4)}


SPEC = register(MethodSpec(
    "dir", "deltafield.methods.dir.renderer:DIRRenderer", settings=DIRSettings, preview=preview,
    page_settings=("dir_vpls",), variants={"visibility": {"dir_visibility": "object"}},
    help="differential instant radiosity (Knecht et al. 2010): dr's shadows plus dir_vpls VPLs sampled from the "
         "RSMs, gathered per pixel, without VPL visibility or (dir_visibility) with visibility against O"))


def __getattr__(name: str):  # the renderer module's names, imported (with GL) when asked for
    return renderer_attribute(__name__, name)
