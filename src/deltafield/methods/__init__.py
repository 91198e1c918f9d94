"""The relighting methods: one module each, registered by name
(:mod:`deltafield.methods.registry`); their common frame and interface in
:mod:`deltafield.methods.base`.

Importing this package registers them, in the order below (the order of
``--method``'s choices and of the docs' tables).
"""

from __future__ import annotations

from ..limits import check_fits
from . import dr, dlpv, dir, dvct  # noqa: F401  (registration)
from .base import STAGES, FrameImages, Renderer
from .registry import MethodSpec, all_methods, get_method, method_names

__all__ = ["STAGES", "FrameImages", "MethodSpec", "Renderer", "all_methods", "get_method", "method_names",
           "open_renderer"]


def open_renderer(scene, ctx=None) -> Renderer:
    """The renderer of ``scene.settings.method``, set up and ready for frames
    (``ctx``: a context to share; by default the renderer makes its own and
    releases it with itself)."""
    check_fits(scene, ctx)  # refuse, with the estimate and the limit, what cannot fit: before allocating
    return get_method(scene.settings.method).renderer(scene, ctx)
