"""``dvct``: delta voxel cone tracing, the default method: ``dr``'s shadows
plus the indirect delta gathered by cones through voxel volumes of the real
scene and of O; its settings and spec (the renderer: ``renderer.py``;
docs/radiometry.md, "Delta cone tracing", has its radiometry, and
docs/evaluation.md measures every setting below).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal, get_args

from ...scene.settings import setting
from ..injection_settings import InjectionSettings
from ..registry import MethodSpec, register, renderer_attribute

Cones = Literal[6, 9, 16, 32, 64]
CONE_COUNTS = get_args(Cones)


@dataclass(frozen=True)
class DVCTSettings(InjectionSettings):
    cones: Cones = setting(
        32, "cones per receiver, tiling the hemisphere (equal solid angles 2 pi / count, docs/radiometry.md); "
        "more cones cost more and blur less", flat="dvct_cones")
    start_cells: float = setting(
        2.0, "where the cones start, in cells along the receiver's normal: a trilinear sample reads cells up to "
        "one cell from where it is taken and a surface lies anywhere in its cell, so nearer than two cells a cone "
        "reads its own surface's opacity and emission", unit="cells", ge=0.5, le=4.0, flat="dvct_start_cells")
    gather_scale: Literal["auto", 1, 2, 4, 8, 16] = setting(
        "auto", "one gather pixel per scale x scale pixels, brought to every pixel by a depth- and normal-aware "
        "upsampling; `auto`: about one gather per volume cell on screen (the cell's size in pixels at the far side "
        "of the volume, 1 to 16), the finest the volume's light varies at", unit="pixels", flat="dvct_gather_scale")
    environment_sources: int = setting(
        4, "up to this many compact bright sources (lamps, windows, the sun: patches of the environment brighter "
        "than 4x the cone-averaged radiance about them, or than 4x the radiance within 60° of them) are taken out "
        "of an environment light as shadow-mapped directional lights, whose crisp shadows and bounce the cones "
        "would blur; the rest of the environment stays with the cones (scene/environment.py: compact_sources)",
        ge=0, le=16, flat="dvct_environment_sources")
    real_bounces: Literal[1, 2] = setting(
        2, "bounces of the real scene's own light in the model of it (`dvct_real_radiance = \"model\"`): 1, the "
        "lights' first bounce (their RSMs); 2, that light gathered once more by the cones at surfels on the real "
        "surfaces and sent on (built once with the lights); the bounce O blocks between real surfaces is the real "
        "scene's whole light, so 2 holds more of it", flat="dvct_real_bounces")
    real_radiance: Literal["model", "photo"] = setting(
        "model", "where the real scene's outgoing light comes from: `model`, the lights' first bounce on the "
        "modelled albedos (their RSMs); `photo`, the photo's radiance on the surfaces the camera sees (every bounce "
        "and every light the photo caught) and the model elsewhere (methods/photo_radiance.py)",
        valid="`photo` needs a photo (background.image)", flat="dvct_real_radiance")
    object_opacity: Literal["coverage", "extinction"] = setting(
        "coverage", "how the cones read O's cells (filled inside): `coverage` lets a footprint through by the "
        "share O leaves open, which holds for a solid O but lets a one-cell-thin O leak; `extinction` averages O's "
        "extinction over the footprint, which keeps a thin sheet opaque but over-darkens a solid O",
        flat="dvct_object_opacity")


def preview(settings, common) -> dict:
    """The next smaller tiling of cones."""
    cones = settings.method_settings.cones
    fewer = [c for c in CONE_COUNTS if c < cones]
    return {"dvct_cones": fewer[-1] if fewer else cones}


SPEC = register(MethodSpec(
    "dvct", "deltafield.methods.dvct.renderer:DVCTRenderer", settings=DVCTSettings, preview=preview,
    page_settings=("dvct_cones",),
    variants={"full_resolution_gather": {"dvct_gather_scale": 1}, "one_real_bounce": {"dvct_real_bounces": 1},
              "extinction": {"dvct_object_opacity": "extinction"}},
    help="delta voxel cone tracing: dr's shadows plus the indirect delta (O's bounce, the bounce it removes and "
         "the bounce it blocks) gathered by cones through the real scene's and the delta's volumes"))


def __getattr__(name: str):  # the renderer module's names, imported (with GL) when asked for
    return renderer_attribute(__name__, name)
