"""The relighting methods: one package each (``methods/<name>/``: its spec and
settings in ``__init__.py``, its renderer in ``renderer.py``), registered by
name (:mod:`deltafield.methods.registry`); the frame they share and its parts
beside them (``base.py``, ``injection.py``, ``photo_radiance.py``).

Importing this package registers the built-in methods in the order below (the
order of ``--method``'s choices and of the docs' tables); it imports no GL
module: the renderers are imported when a renderer is opened.
"""

from __future__ import annotations

from . import dr, dlpv, dir, dvct  # noqa: F401  (registration)
from .registry import MethodSpec, all_methods, get_method, method_names, register, unregister

__all__ = ["STAGES", "FrameImages", "MethodSpec", "Renderer", "all_methods", "get_method", "method_names",
           "open_renderer", "register", "unregister"]


def open_renderer(scene, ctx=None):
    """The renderer of ``scene.settings.method``, set up and ready for frames
    (``ctx``: a context to share; by default the renderer makes its own and
    releases it with itself)."""
    from ..limits import check_fits

    spec = get_method(scene.settings.method)
    check_fits(scene, ctx)  # refuse, with the estimate and the limit, what cannot fit: before allocating
    return spec.renderer(scene, ctx)


def __getattr__(name: str):  # the frame's names, imported (with GL) when asked for
    if name in ("STAGES", "FrameImages", "Renderer"):
        from . import base

        return getattr(base, name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
