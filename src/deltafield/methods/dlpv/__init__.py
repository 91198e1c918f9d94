"""``dlpv``, the Delta Light Propagation Volume (Franke 2013), and ``dlpv_sm``,
the same volume for the indirect delta with the direct delta from shadow maps:
their settings and specs (the renderers: ``renderer.py``).

Per frame the texels that differ between rho and mu are injected into the delta
volume, propagated (never clamped; O's cells block it) and published; the LPV
of mu, which lights O, is built once with the lights (docs/design.md, §5;
docs/radiometry.md has the two readings of the direct delta).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

from ...scene.settings import setting
from ..injection_settings import InjectionSettings
from ..registry import MethodSpec, register, renderer_attribute


@dataclass(frozen=True)
class VolumeSettings(InjectionSettings):
    """What both volume methods read (``dlpv_sm``'s whole settings)."""

    propagation_steps: int = setting(32, "propagation iterations", ge=0, le=1024)
    lookup_offset_cells: float = setting(
        0.5, "receivers read the volume this far along their normal; direct light is injected at the same "
        "distance in front of its surface, where that surface's own lookup reads it", unit="cells",
        ge=0.0, le=4.0)
    object_occlusion: bool = setting(
        True, "O blocks the delta crossing its cells (a geometry volume of O); false: the paper's unoccluded "
        "propagation")
    blocked_bounce: bool = setting(
        False, "the delta also holds the real scene's bounce light that O blocks between real surfaces: mu's "
        "VPLs propagated through O's occlusion minus their free propagation, in the same single propagation "
        "(docs/evaluation.md measures it)", valid="needs `object_occlusion = true`")

    def check(self) -> None:
        if self.blocked_bounce and not self.object_occlusion:
            raise ValueError("blocked_bounce = true needs object_occlusion = true (O's occlusion is what blocks)")


@dataclass(frozen=True)
class DLPVSettings(VolumeSettings):
    direct_injection: Literal["two_step", "mu_only"] = setting(
        "two_step", "`two_step`: direct light injected + at rho's texels and - at mu's (the paper); `mu_only`: "
        "only the - at mu's texels, i.e. the light O takes from the real surfaces, without re-emitting it "
        "around O")
    propagate_direct: bool = setting(
        False, "false: the direct delta (light arriving at surfaces) joins the DLPV without propagating, since "
        "it has arrived; true: it propagates with the bounce light (the other reading of the paper; a second "
        "propagated field; docs/radiometry.md)")


def preview(settings, common) -> dict:
    """Steps in proportion to the cells: light travels as far in metres."""
    own = settings.method_settings
    return {"propagation_steps": round(own.propagation_steps * common.lpv_resolution / settings.lpv_resolution)}


DLPV = register(MethodSpec(
    "dlpv", "deltafield.methods.dlpv.renderer:DLPVRenderer", settings=DLPVSettings, preview=preview,
    page_settings=("propagation_steps",),
    variants={"propagate_direct": {"propagate_direct": True}, "blocked_bounce": {"blocked_bounce": True}},
    help="the Delta Light Propagation Volume (the paper): direct and indirect delta from the volume"))
DLPV_SM = register(MethodSpec(
    "dlpv_sm", "deltafield.methods.dlpv.renderer:DLPVSMRenderer", settings=VolumeSettings, preview=preview,
    page_settings=("propagation_steps",),
    help="the DLPV's indirect delta with the direct delta from shadow maps (crisp shadows)"))


def __getattr__(name: str):  # the renderer module's names, imported (with GL) when asked for
    return renderer_attribute(__name__, name)
