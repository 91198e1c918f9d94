"""Render settings, each declared once: type, default, valid range, unit, help.

The common settings are :class:`Settings`' fields; each method declares its
own as a :class:`MethodSettings` dataclass in its package
(``deltafield/methods/<name>/__init__.py``) and registers it with the method
(``deltafield.methods.registry.register``), which calls
:func:`register_method_settings`. This module imports nothing from
``methods/``: the methods come to it.

From those declarations alone come the scene file's ``[settings]`` schema (flat
keys such as ``dvct_cones`` and the per-method tables such as
``[settings.dvct] cones``, :mod:`.settings_schema`), the command line's
overrides (``deltafield.commands.common``) and the table of
docs/scene-format.md (:func:`markdown_table`; ``python -m
deltafield.scene.settings`` prints it).
"""

from __future__ import annotations

import dataclasses
import typing
from dataclasses import dataclass
from typing import Literal

_META = "deltafield.setting"


def setting(default, help: str, *, unit: str = "", ge=None, gt=None, le=None, valid: str = "", flat: str = ""):
    """A settings field with what the schema, the CLI and the docs need.
    ``flat``: its key in ``[settings]`` and its ``--flag`` when that differs from
    the field's name (a method's ``cones`` is ``dvct_cones``)."""
    return dataclasses.field(default=default, metadata={_META: {
        "help": help, "unit": unit, "ge": ge, "gt": gt, "le": le, "valid": valid, "flat": flat}})


@dataclass(frozen=True)
class Declaration:
    """One setting as declared: ``name`` in its dataclass, ``flat`` in
    ``[settings]`` and on the command line; ``methods`` None for a common one."""

    name: str
    flat: str
    kind: object
    default: object
    help: str
    unit: str
    ge: object
    gt: object
    le: object
    valid: str
    methods: tuple[str, ...] | None

    def same_setting(self, other: "Declaration") -> bool:
        """Two methods' declarations of one flat key must agree but for who reads it."""
        return dataclasses.replace(self, methods=None) == dataclasses.replace(other, methods=None)


def declarations_of(cls, methods: tuple[str, ...] | None) -> list[Declaration]:
    hints = typing.get_type_hints(cls)
    found = []
    for f in dataclasses.fields(cls):
        if _META not in f.metadata:
            continue
        meta = f.metadata[_META]
        found.append(Declaration(f.name, meta["flat"] or f.name, hints[f.name], f.default, meta["help"],
                                 meta["unit"], meta["ge"], meta["gt"], meta["le"], meta["valid"], methods))
    return found


@dataclass(frozen=True)
class MethodSettings:
    """A method's own settings: subclass it as a frozen dataclass of
    :func:`setting` fields, in the method's package."""

    def check(self) -> None:
        """Rules between this method's settings: ValueError with the reason."""


@dataclass(frozen=True)
class NoSettings(MethodSettings):
    """A method with no settings of its own."""


# Method name -> its settings dataclass, in registration order (the order of --method's choices).
_METHOD_SETTINGS: dict[str, type[MethodSettings]] = {}
_GENERATION = [0]  # bumped on every change, so that what is derived from the registry is made again


def register_method_settings(method: str, model: type[MethodSettings]) -> None:
    """Make ``method``'s settings known (``deltafield.methods.registry.register`` calls it)."""
    if not (isinstance(model, type) and issubclass(model, MethodSettings) and dataclasses.is_dataclass(model)):
        raise TypeError(f"method {method}: its settings must be a MethodSettings dataclass, not {model!r}")
    for new in declarations_of(model, (method,)):
        if new.flat in _COMMON_NAMES or new.name in _COMMON_NAMES:
            raise TypeError(f"method {method}: {new.name} is a common setting (scene/settings.py)")
        for other in flat_declarations().get(new.flat, ()):
            if not other.same_setting(new):
                raise TypeError(f"method {method}: {new.flat} is declared otherwise by {other.methods[0]}")
    _METHOD_SETTINGS[method] = model
    _GENERATION[0] += 1


def unregister_method_settings(method: str) -> None:
    _METHOD_SETTINGS.pop(method, None)
    _GENERATION[0] += 1


def registry_generation() -> int:
    return _GENERATION[0]


def method_names() -> tuple[str, ...]:
    return tuple(_METHOD_SETTINGS)


def method_settings_model(method: str) -> type[MethodSettings]:
    if method not in _METHOD_SETTINGS:
        raise ValueError(f"unknown method {method!r} (one of {', '.join(_METHOD_SETTINGS)})")
    return _METHOD_SETTINGS[method]


@dataclass(frozen=True)
class Settings:
    """Render settings: the common ones, and ``method_settings``, the chosen
    method's own (its registered dataclass; its defaults when not given).
    ``Settings.of(**flat)`` and ``settings.replace(**flat)`` take the flat keys
    of scene files (``dvct_cones=16``)."""

    method: str = setting(
        "dvct", "the relighting method (the registry in deltafield.methods; docs/design.md): by default delta cone "
        "tracing; `dlpv` is the paper's")
    lpv_resolution: int = setting(
        32, "cells per edge of the cubic volume (N^3 cells); every method fits the lights' maps to the volume's box, "
        "which is snapped to whole cells", unit="cells", ge=4, le=256)
    rsm_resolution: int = setting(
        512, "side of each light's square reflective shadow map", unit="texels", ge=16, le=4096)
    volume_scale: float = setting(
        4.0, "edge of the default volume in units of O's largest extent (below); O outside the volume takes "
        "no part", gt=1.0, le=100.0)
    environment_lights: int = setting(
        16, "an environment light median-cut into this many directional lights, each with its own shadow maps: "
        "what the methods that need point lights draw, and what lights the photo a scene renders of its real scene "
        "(`render_real_scene`)", ge=1, le=4096)
    coverage_samples: Literal[1, 2, 4, 8, 16] = setting(
        16, "samples per pixel of O's coverage: O's edges are blended over the delta-lit photo by the share of a "
        "pixel's samples O covers, and `mask.png` holds that share; multisampled as far as the GL holds "
        "(GL_MAX_SAMPLES), the rest by drawing the coverage at 2 or 4 times the pixels per side, so at least "
        "this many; 1: no antialiasing, O's pixels replace the photo's whole", unit="samples")
    light_registration: Literal["off", "scale", "scale_and_white_balance"] = setting(
        "off", "scale (and white-balance) the lights so that the render of the real scene matches the photo in "
        "a least-squares sense (needs a background image; reported in `timings.json`)")
    exposure: float = setting(
        1.0, "the only global knob: multiplies every output radiance (the photo's pixels included)", gt=0.0,
        le=1e9, valid="(0, 1e9]")
    method_settings: MethodSettings | None = None  # not a setting: where the method's own are held

    def __post_init__(self):
        model = method_settings_model(self.method)
        given = self.method_settings
        if type(given) is not model:
            # Another method's (the method changed): keep what both read, by flat key.
            kept = {} if given is None else flat_values(given)
            object.__setattr__(self, "method_settings", _method_settings_from_flat(model, kept, keep_unknown=True))
        self.method_settings.check()

    @classmethod
    def of(cls, **flat) -> "Settings":
        """Settings from flat keys (``method="dir", dir_vpls=64``); ValueError
        naming a key the method does not read."""
        return cls().replace(**flat)

    def replace(self, **flat) -> "Settings":
        """A copy with flat keys changed; a key the (resulting) method does not read is a ValueError."""
        common = {k: flat.pop(k) for k in list(flat) if k in _COMMON_NAMES}
        result = dataclasses.replace(self, **common)
        if not flat:
            return result
        values = flat_values(result.method_settings) | flat
        model = method_settings_model(result.method)
        return dataclasses.replace(result, method_settings=_method_settings_from_flat(model, values))

    def flat(self) -> dict:
        """Every setting the method reads, by flat key: the common ones, then its own."""
        common = {d.name: getattr(self, d.name) for d in common_declarations()}
        return common | flat_values(self.method_settings)


def flat_values(method_settings: MethodSettings) -> dict:
    """A method's settings by flat key."""
    return {d.flat: getattr(method_settings, d.name) for d in declarations_of(type(method_settings), None)}


def _method_settings_from_flat(model, values: dict, keep_unknown: bool = False) -> MethodSettings:
    by_flat = {d.flat: d.name for d in declarations_of(model, None)}
    unknown = [k for k in values if k not in by_flat]
    if unknown and not keep_unknown:
        method = next((m for m, cls in _METHOD_SETTINGS.items() if cls is model), model.__name__)
        raise ValueError(f"the {method} method does not read {', '.join(unknown)}")
    return model(**{by_flat[k]: v for k, v in values.items() if k in by_flat})


def common_declarations() -> list[Declaration]:
    return declarations_of(Settings, None)


_COMMON_NAMES = frozenset(d.name for d in common_declarations())


def method_declarations(method: str) -> list[Declaration]:
    """``method``'s own settings, in declaration order."""
    return declarations_of(method_settings_model(method), (method,))


def flat_declarations() -> dict[str, tuple[Declaration, ...]]:
    """Flat key -> its declaration by each method that reads it, over every registered method."""
    found: dict[str, list[Declaration]] = {}
    for method in _METHOD_SETTINGS:
        for d in method_declarations(method):
            found.setdefault(d.flat, []).append(d)
    return {k: tuple(v) for k, v in found.items()}


def declarations() -> list[Declaration]:
    """Every setting once, by flat key: the common ones, then the methods' (the
    readers of a flat key several methods declare joined in ``methods``)."""
    joined = [dataclasses.replace(ds[0], methods=tuple(d.methods[0] for d in ds))
              for ds in flat_declarations().values()]
    return common_declarations() + joined


def methods_using(flat: str) -> tuple[str, ...]:
    """The methods that read the flat key ``flat`` (every method for a common one)."""
    if flat in _COMMON_NAMES:
        return method_names()
    return tuple(d.methods[0] for d in flat_declarations().get(flat, ()))


def unused_settings(method: str, names) -> list[str]:
    """Those of the flat keys ``names`` that ``method`` does not read."""
    own = {d.flat for d in method_declarations(method)}
    return [n for n in names if n not in own and n not in _COMMON_NAMES]


def choices(kind) -> tuple | None:
    return typing.get_args(kind) if typing.get_origin(kind) is Literal else None


def _type_name(kind) -> str:
    if choices(kind):
        kinds = {type(c) for c in choices(kind)}
        if kinds == {int, str}:
            return "integer or string"
        return "integer" if isinstance(choices(kind)[0], int) else "string"
    return {int: "integer", float: "float", bool: "bool", str: "string"}[kind]


def _valid(d: Declaration) -> str:
    if d.name == "method" and d.methods is None:
        return ", ".join(f'`"{m}"`' for m in method_names())
    if d.valid:
        return d.valid
    if choices(d.kind):
        return ", ".join(f'`"{c}"`' if isinstance(c, str) else f"{c}" for c in choices(d.kind))
    lo = d.ge if d.ge is not None else d.gt
    if lo is not None and d.le is not None:
        return f"{lo:g}..{d.le:g}" if d.ge is not None else f"({lo:g}, {d.le:g}]"
    return ""


def _shown_default(value) -> str:
    if isinstance(value, str):
        return f'`"{value}"`'
    return str(value).lower() if isinstance(value, bool) else f"{value:g}"


def markdown_table() -> str:
    """The ``[settings]`` tables of docs/scene-format.md: the common settings,
    then each method's, with the key of its ``[settings.<method>]`` table and
    its flat key."""
    rows = ["| key | type | unit | default | valid | meaning |", "| --- | --- | --- | --- | --- | --- |"]
    for d in common_declarations():
        rows.append(f"| `{d.name}` | {_type_name(d.kind)} | {d.unit} | {_shown_default(d.default)} | {_valid(d)} "
                    f"| {d.help} |")
    for method in method_names():
        own = method_declarations(method)
        rows += ["", f"`[settings.{method}]`" + ("" if own else ": no settings of its own")]
        if not own:
            continue
        rows += ["", "| key | flat key | type | unit | default | valid | meaning |",
                 "| --- | --- | --- | --- | --- | --- | --- |"]
        for d in own:
            rows.append(f"| `{d.name}` | `{d.flat}` | {_type_name(d.kind)} | {d.unit} | {_shown_default(d.default)} "
                        f"| {_valid(d)} | {d.help} |")
    return "\n".join(rows) + "\n"


if __name__ == "__main__":  # pragma: no cover - regenerates the docs table (the package registers the methods)
    print(markdown_table(), end="")
