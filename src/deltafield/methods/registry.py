"""The methods, by name: each is a :class:`MethodSpec` registered from its
package (``deltafield/methods/<name>/__init__.py``). The CLI's ``--method``
choices, the scene schema, the docs' settings tables, the limits, the viewer,
``sequence``, the evaluation and the tests all read this one list.

A spec holds what can be known without a GL context: the method's settings
dataclass, its help, its viewer preview and page controls, the variants that
make other GL objects; its renderer class is named by path and imported on
first use, so that reading a scene file imports no GL module. docs/design.md,
"Adding a method", walks through one.
"""

from __future__ import annotations

import importlib
from dataclasses import dataclass, field
from typing import Callable, Mapping

from ..errors import InputError
from ..scene import settings as settings_module
from ..scene.settings import MethodSettings, NoSettings, Settings


def _no_preview(settings: Settings, common: Settings) -> dict:
    return {}


@dataclass(frozen=True)
class MethodSpec:
    """A method: ``renderer`` a Renderer subclass or ``"module:Class"``; ``settings``
    its own settings' dataclass; ``preview(settings, common)`` the flat settings the
    viewer changes while a control is dragged, beyond the common preview ``common``;
    ``page_settings`` the flat keys of its own that the viewer shows; ``variants``
    named flat settings that make other GL objects or shaders (the limits' test and
    the goldens take each)."""

    name: str
    renderer_path: str | type
    help: str
    settings: type[MethodSettings] = NoSettings
    preview: Callable[[Settings, Settings], dict] = _no_preview
    page_settings: tuple[str, ...] = ()
    variants: Mapping[str, Mapping[str, object]] = field(default_factory=dict)

    @property
    def renderer(self) -> type:
        """The Renderer subclass (its module imported now, with GL)."""
        if isinstance(self.renderer_path, type):
            return self.renderer_path
        module, _, name = self.renderer_path.partition(":")
        return getattr(importlib.import_module(module), name)

    @property
    def setting_names(self) -> tuple[str, ...]:
        """Its own settings' flat keys (``dvct_cones``)."""
        return tuple(d.flat for d in settings_module.declarations_of(self.settings, None))


_REGISTRY: dict[str, MethodSpec] = {}


def register(spec: MethodSpec) -> MethodSpec:
    """Make ``spec`` a method: its name a ``--method`` choice, its settings part
    of the schema. Returns it."""
    taken = {d.name for d in settings_module.common_declarations()} | set(settings_module.flat_declarations())
    if spec.name in _REGISTRY:
        raise TypeError(f"method {spec.name} is registered twice")
    if not spec.name.isidentifier() or spec.name in taken:
        raise TypeError(f"method {spec.name!r}: a method's name is an identifier and no setting's key")
    unknown = set(spec.page_settings) - set(spec.setting_names)
    if unknown:
        raise TypeError(f"method {spec.name}: page_settings {sorted(unknown)} are not its settings")
    settings_module.register_method_settings(spec.name, spec.settings)
    _REGISTRY[spec.name] = spec
    return spec


def unregister(name: str) -> None:
    """Forget a method (a test's or a plugin's)."""
    _REGISTRY.pop(name, None)
    settings_module.unregister_method_settings(name)


def method_names() -> tuple[str, ...]:
    return tuple(_REGISTRY)


def all_methods() -> tuple[MethodSpec, ...]:
    return tuple(_REGISTRY.values())


def get_method(name: str) -> MethodSpec:
    if name not in _REGISTRY:
        raise InputError(f"--method: unknown method {name!r} (one of {', '.join(_REGISTRY)})")
    return _REGISTRY[name]


methods_using = settings_module.methods_using
unused_settings = settings_module.unused_settings


def renderer_attribute(package: str, name: str):
    """A name of ``package``'s renderer module (a method package's ``__getattr__``:
    ``from deltafield.methods.dvct import gather_scale`` imports the renderer then)."""
    if name.startswith("__"):
        raise AttributeError(f"module {package!r} has no attribute {name!r}")
    renderer = importlib.import_module(".renderer", package)
    try:
        return getattr(renderer, name)
    except AttributeError:
        raise AttributeError(f"module {package!r} has no attribute {name!r}") from None
