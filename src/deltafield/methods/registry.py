"""The methods, by name: each is a Renderer subclass registered with the
settings it reads and a line of help. The CLI's ``--method`` choices, the
scene schema, the docs' settings table, ``sequence``, the evaluation and the
tests all read this one list.

Adding a method is one module in ``deltafield/methods/`` that defines a
:class:`~deltafield.methods.base.Renderer` subclass and registers it, plus its
import in ``deltafield/methods/__init__.py`` (which fixes the order of the
list). The smallest, ``dr`` (``methods/dr.py``)::

    @register("dr", settings=(), help="differential rendering: the direct delta from shadow maps only")
    class DRRenderer(Renderer):
        composite_variant = CompositeVariant(receiver_volume=False, shadow_mapped_delta=True,
                                             object_volume_light=False)

        def camera_side(self, stage, index, light, view):  # a light's work at the G-buffer
            with stage("composite"):
                self.shade(light, view, self.gbuffer, rho=True, mu=True, clear=index == 0)

``settings`` names the method's own settings (``scene/settings.py``) beyond the
common ones (marked ``common`` there); giving any other is an error for that
method. docs/design.md walks through the frame such a class plugs into.
"""

from __future__ import annotations

from dataclasses import dataclass

from ..errors import InputError


@dataclass(frozen=True)
class MethodSpec:
    name: str
    renderer: type  # a deltafield.methods.base.Renderer subclass
    settings: tuple[str, ...]  # the method's own settings, beyond the common ones
    help: str


_REGISTRY: dict[str, MethodSpec] = {}


def register(name: str, *, settings: tuple[str, ...] = (), help: str):
    """Class decorator: register a Renderer subclass as the method ``name``."""
    def decorate(cls):
        from ..scene.settings import common_settings, declarations

        known = {f.name for f, _, _ in declarations()}
        unknown = [s for s in settings if s not in known or s in common_settings()]
        if unknown:
            raise TypeError(f"method {name}: {unknown} are not method settings of scene/settings.py")
        if name in _REGISTRY:
            raise TypeError(f"method {name} is registered twice")
        cls.method = name
        _REGISTRY[name] = MethodSpec(name, cls, tuple(settings), help)
        return cls
    return decorate


def _loaded() -> dict[str, MethodSpec]:
    from .. import methods  # noqa: F401  (its import registers the methods, in their order)

    return _REGISTRY


def method_names() -> tuple[str, ...]:
    return tuple(_loaded())


def all_methods() -> tuple[MethodSpec, ...]:
    return tuple(_loaded().values())


def get_method(name: str) -> MethodSpec:
    methods = _loaded()
    if name not in methods:
        raise InputError(f"--method: unknown method {name!r} (one of {', '.join(methods)})")
    return methods[name]


def methods_using(setting: str) -> tuple[str, ...]:
    """The methods that read ``setting`` (every method for a common one)."""
    from ..scene.settings import common_settings

    return tuple(m.name for m in _loaded().values() if setting in m.settings or setting in common_settings())


def unused_settings(method: str, names) -> list[str]:
    """Those of ``names`` that ``method`` does not read."""
    from ..scene.settings import common_settings

    used = set(get_method(method).settings) | common_settings()
    return [n for n in names if n not in used]
