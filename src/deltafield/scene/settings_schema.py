"""The ``[settings]`` table of a scene file, checked and read into :class:`Settings`.

:func:`settings_model` is the pydantic model derived from the declarations of
:mod:`.settings` (strict types, the declared ranges, unknown keys rejected):
the common keys, every registered method's flat keys (``dvct_cones``) and one
sub-table per method (``[settings.dvct] cones``). It is made again when a
method is registered. :func:`resolve_settings` turns a validated table into
:class:`Settings`, refusing what the chosen method does not read with a
:class:`SettingsProblem` that names the key (the loader adds the file and line).
"""

from __future__ import annotations

from typing import Annotated, Literal

from pydantic import BeforeValidator, ConfigDict, Field, create_model

from .settings import (Declaration, Settings, choices, common_declarations, flat_declarations, method_declarations,
                       method_names, methods_using, registry_generation, unused_settings)


class SettingsProblem(ValueError):
    """A settings table the chosen method cannot take: ``loc`` the keys under ``settings``."""

    def __init__(self, loc: list, message: str):
        super().__init__(message)
        self.loc, self.message = loc, message


def _own_type_of(options: tuple):
    """A validator passing a value whose type is one of ``options``' types (bool is not int)."""
    kinds = {type(c) for c in options}

    def check(value):
        if type(value) not in kinds:
            shown = ", ".join(f'"{c}"' if isinstance(c, str) else f"{c}" for c in options)
            raise ValueError(f"must be one of {shown}, got {value!r}")
        return value

    return check


def _field(d: Declaration, kind=None):
    kind = d.kind if kind is None else kind
    bounds = {k: getattr(d, k) for k in ("ge", "gt", "le") if getattr(d, k) is not None}
    # Strict numbers and flags: "2.0" or true is not a number, 1 not a flag (an int is a float).
    if kind is int or kind is bool:
        constraint = Field(strict=True, **bounds)
    elif kind is float:
        constraint = Field(strict=True, allow_inf_nan=False, **bounds)
    else:
        constraint = Field()
    if choices(kind):
        # A choice is matched by equality, where true == 1 and 2.0 == 2: only the choice's own type.
        return Annotated[kind, constraint, BeforeValidator(_own_type_of(choices(kind)))], d.default
    return Annotated[kind, constraint], d.default


_MODELS: dict = {}


def settings_model():
    """The pydantic model of ``[settings]`` for the methods registered now."""
    generation = registry_generation()
    if generation not in _MODELS:
        _MODELS.clear()
        _MODELS[generation] = _make_model()
    return _MODELS[generation]


def _make_model():
    forbid = ConfigDict(extra="forbid")
    fields = {}
    for d in common_declarations():
        fields[d.name] = _field(d, Literal[method_names()] if d.name == "method" else None)
    for flat, ds in flat_declarations().items():
        fields[flat] = _field(ds[0])
    for method in method_names():
        table = create_model(f"{method}_settings", __config__=forbid,
                             **{d.name: _field(d) for d in method_declarations(method)})
        fields[method] = (table | None, None)
    return create_model("SettingsSpec", __config__=forbid, **fields)


def resolve_settings(spec) -> Settings:
    """A validated ``[settings]`` (of :func:`settings_model`) as :class:`Settings`."""
    given = spec.model_fields_set
    method = spec.method
    if "method" in given:
        phrase = f"the {method} method"
    else:
        phrase = None  # named per key below: the default, and which method to set
    flat_known = flat_declarations()
    for other in method_names():
        if other in given and other != method and getattr(spec, other) is not None:
            reader = phrase or f'the {method} method (the default; set method = "{other}" to use it)'
            raise SettingsProblem([other], f"{reader} does not read it (the {other} method's own settings)")
    flat_given = sorted(k for k in given if k in flat_known)
    for name in unused_settings(method, flat_given):
        users = methods_using(name)
        reader = phrase or f'the {method} method (the default; set method = "{users[0]}" to use it)'
        raise SettingsProblem([name], f"{reader} does not read it (a setting of {', '.join(users)})")
    values = {k: getattr(spec, k) for k in flat_given}
    table = getattr(spec, method, None) if method in given else None
    if table is not None:
        flat_of = {d.name: d.flat for d in method_declarations(method)}
        for name in sorted(table.model_fields_set):
            if flat_of[name] in values:
                raise SettingsProblem([method, name], f"given twice: as settings.{flat_of[name]} and here")
            values[flat_of[name]] = getattr(table, name)
    common = {d.name: getattr(spec, d.name) for d in common_declarations()}
    try:
        return Settings.of(**common, **values)
    except ValueError as exc:  # a rule between the method's settings (MethodSettings.check)
        raise SettingsProblem([], str(exc)) from None
