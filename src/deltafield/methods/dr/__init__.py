"""``dr``: differential rendering restricted to direct light (shadows only).

Real surfaces get the photo plus albedo * (E_rho - E_mu) / pi, both irradiances
shadow-mapped (rho's maps hold O, mu's do not); O is lit directly. No volume,
no bounce: the bound a perfect shadows-only renderer gives. The smallest
method (``renderer.py``), with no settings of its own: docs/design.md,
"Adding a method", walks through it.
"""

from __future__ import annotations

from ..registry import MethodSpec, register, renderer_attribute

SPEC = register(MethodSpec(
    "dr", "deltafield.methods.dr.renderer:DRRenderer",
    help="differential rendering: the direct delta from shadow maps only (shadows, no bounce)"))


def __getattr__(name: str):  # the renderer module's names, imported (with GL) when asked for
    return renderer_attribute(__name__, name)
