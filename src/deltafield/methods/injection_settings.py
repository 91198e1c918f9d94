"""The settings of the RSM injection (``injection.py``), which every volume
method holds: declared here, apart from its GL code, so that a method's
settings can be read without a GL context."""

from __future__ import annotations

from dataclasses import dataclass

from ..scene.settings import MethodSettings, setting


@dataclass(frozen=True)
class InjectionSettings(MethodSettings):
    vpl_offset_cells: float = setting(
        0.5, "VPLs are injected this far along their surface normal, so that a surface does not light "
        "(or darken) itself through the cell it lies in", unit="cells", ge=0.0, le=4.0)
